//! Seeded random search over the SIMBICON targets: scores each candidate by how many of
//! flat ground and eight seeded 10° terrains it walks 10 s on without falling, then by
//! distance. This is how the defaults of `SimbiconParams` were found.
//!
//! `SEED=2 cargo run --release -p cgps-sim --example tune_demo`
use cgps_core::Split;
use cgps_sim::*;
use rand::{Rng, SeedableRng};

/// (conditions walked, capped distance).
fn score(spec: &TaskSpec, task: &Task) -> (usize, f64) {
    let mut ok = 0;
    let mut dist = 0.0;
    for i in 0..spec.train.len() {
        let Ok(r) = demo::demo_rollout(task, Split::Train, i, 1000) else { continue };
        let Ok(rep) = task.success(Split::Train, i, &r.x, &r.u) else { continue };
        if !rep.fell && rep.mean_forward_velocity > 0.3 {
            ok += 1;
        }
        dist += r.x.last().expect("a rollout has a state")[0].min(10.0)
            * if rep.fell { 0.3 } else { 1.0 };
    }
    (ok, dist)
}

fn main() {
    let seeds: Vec<u64> = (0..8).collect();
    let mut spec = TaskSpec::walker_terrain(&seeds, &[]);
    spec.train.insert(0, ConditionSpec::default());
    spec.horizon = Some(1000);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
        std::env::var("SEED").map(|s| s.parse().expect("SEED is an integer")).unwrap_or(1),
    );
    let mut best = (0usize, 0.0f64);
    let base = spec.demo.clone();
    let mut best_p = base.clone();
    for it in 0..400 {
        let mut d = if it < 200 { base.clone() } else { best_p.clone() };
        let s = if it < 200 { 1.0 } else { 0.3 };
        let mut j = |v: &mut f64, lo: f64, hi: f64| {
            let r = rng.random_range(lo..hi);
            *v = if it < 200 { r } else { (*v + s * (r - *v)).clamp(lo, hi) };
        };
        j(&mut d.torso_angle, -0.3, 0.0);
        j(&mut d.lift.swing_hip, 0.2, 0.8);
        j(&mut d.lift.c_v, 0.0, 0.6);
        j(&mut d.lift.c_d, 0.0, 1.5);
        j(&mut d.strike.swing_hip, -0.3, 0.3);
        j(&mut d.strike.c_d, 0.0, 3.0);
        j(&mut d.strike.c_v, 0.0, 0.6);
        j(&mut d.lift.swing_knee, -1.5, -0.7);
        j(&mut d.strike_distance, 0.1, 0.7);
        j(&mut d.blend_width, 0.02, 0.4);
        j(&mut d.capture_time, 0.1, 0.5);
        j(&mut d.lift.stance_knee, -0.3, 0.0);
        j(&mut d.strike.stance_knee, -0.3, 0.0);
        j(&mut d.lift.swing_ankle, -0.2, 0.6);
        j(&mut d.strike.swing_ankle, -0.2, 0.4);
        j(&mut d.kp_ankle, 20.0, 120.0);
        j(&mut d.lift.stance_ankle, -0.3, 0.3);
        j(&mut d.strike.stance_ankle, -0.3, 0.3);
        spec.demo = d.clone();
        let Ok(task) = spec.build() else { continue };
        let sc = score(&spec, &task);
        if sc.0 > best.0 || (sc.0 == best.0 && sc.1 > best.1) {
            best = sc;
            best_p = d;
            println!(
                "it {it} score {sc:?}\n{}",
                toml::to_string(&best_p).expect("the parameters serialize")
            );
        }
    }
}
