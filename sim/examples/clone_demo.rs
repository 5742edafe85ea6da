//! How well can a small network reproduce the walking demonstration in closed loop?
//!
//! DAGGER against the SIMBICON controller itself, which is a function of the state: start
//! from the demonstration's rollouts on the training conditions, fit the policy to the
//! controller's actions, roll the deterministic policy out, label the states it visits with
//! the controller's actions, refit, and repeat. Prints, per round, each condition's verdict
//! and mean forward velocity, and the rms torque left unexplained on the demonstration.
//!
//! `HIDDEN=10 ROUNDS=10 FEATURES=3 cargo run --release -p cgps-sim --example clone_demo [config.toml]`
//!
//! - `FEATURES`: what the policy sees besides the state (root x left out): 0 nothing; 1 forward
//!   kinematics (ankles and centre of mass relative to the root, foot clearances, centre-of-mass
//!   velocity); 2 those and the gait; 3 the gait alone (stance leg, Strike weight, d: what
//!   `[task] gait_features` adds); 4 the stance frame (the stance leg's joints first, torques
//!   likewise) with the Strike weight and d.
//! - `NOISE`, `NOISY_ROLLOUTS`: add that many rollouts per condition with N(0, NOISE²) torque
//!   noise to the first round's set (what `[task.init.demo_policy]` fits to).
//! - `HIDDEN`, `ROUNDS`, `FIT_ITERS`, `SEED`: hidden units, DAGGER rounds, L-BFGS iterations
//!   per fit, the seed of the initial weights.
//! - `PASSIVE`: 1 or 2 zeroes the swing or the stance ankle's torque in the controller (a
//!   demonstration with one feedback loop fewer).
//! - `COUPLE`, `SIGN`, `D`: with `COUPLE` = 0, 1 or 2 (hip, knee, ankle), the swing leg's torque
//!   at that joint is set so that u_left + SIGN · u_right = D (a fixed 5-dimensional affine
//!   subspace; `COUPLE=2 SIGN=1 D=-10` is `[task.demo] ankle_torque_sum = -10`).
//! - `PROJECT`, `DROP`, `UNSCALED`: project the controller's torques onto a `PROJECT`-dimensional
//!   affine subspace of its own rollouts' torques (scaled by the torque limits unless
//!   `UNSCALED=1`): the principal directions but the `DROP`-th smallest (default 1), which it
//!   prints. A network of `PROJECT` hidden units can only take actions in such a subspace.
//!
//! It prints the least rms torque any network of 1..m − 1 hidden units leaves unexplained on the
//! demonstration (its actions lie in a fixed affine subspace of that dimension). Each round
//! also prints the rms torque left unexplained per output, and a fall's first step
//! (the torso below the success test's height or tilted beyond its angle).
use cgps_core::fit::{FitData, FitGroup, FitParams, fit_policy};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use cgps_core::{PolicyLinearization, Split};
use cgps_sim::*;
use nalgebra::{DMatrix, DVector};

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

fn main() {
    let path = std::env::args().nth(1).unwrap_or("configs/walker-10.toml".into());
    let text = std::fs::read_to_string(&path).expect("read config");
    let table: toml::Table = toml::from_str(&text).expect("parse config");
    let spec: TaskSpec = table["task"].clone().try_into().expect("task spec");
    let task = spec.build().expect("build task");
    let horizon = spec.horizon.unwrap_or(300);
    let hidden: usize = env("HIDDEN", 10);
    let rounds: usize = env("ROUNDS", 10);
    let mode: usize = env("FEATURES", 0);
    let iters: u64 = env("FIT_ITERS", 300);
    let m = task.model().action_dim();
    let conditions = spec.train.len();
    let limits = task.model().torque_limits();

    let mut states: Vec<DVector<f64>> = vec![];
    let mut labels: Vec<DVector<f64>> = vec![];
    let mut demo_pairs = vec![];
    let oracle = |i: usize| -> demo::Simbicon {
        let dynamics = task.dynamics(Split::Train, i).expect("training condition");
        demo::Simbicon::new(spec.demo.clone(), task.model().clone(), dynamics.terrain().clone())
            .expect("controller")
    };
    // PROJECT = k: the controller's torques (scaled by the torque limits) are projected onto
    // the k-dimensional affine subspace that best fits its own rollouts' torques.
    let project: usize = env("PROJECT", 0);
    let projection = (project > 0).then(|| {
        let mut us = vec![];
        for i in 0..conditions {
            us.extend(
                demo::demo_rollout(&task, Split::Train, i, horizon).expect("demonstration").u,
            );
        }
        let scale =
            if env("UNSCALED", 0) == 1 { DVector::from_element(m, 1.0) } else { limits.clone() };
        let scaled: Vec<DVector<f64>> = us.iter().map(|u| u.component_div(&scale)).collect();
        let (mean, cov, _) = torque_moments(&scaled);
        let eig = cov.symmetric_eigen();
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        // DROP = j: the j-th smallest direction takes the smallest one's place (with
        // PROJECT = m − 1 it is the one left out).
        let drop: usize = env("DROP", 1);
        order.swap(m - 1, m - drop);
        let basis = DMatrix::from_fn(m, project, |r, c| eig.eigenvectors[(r, order[c])]);
        let dropped = eig.eigenvectors.column(order[m - 1]).transpose();
        println!("dropped direction {dropped:.2} (variance {:.3e})", eig.eigenvalues[order[m - 1]]);
        (mean, basis, scale)
    });
    let _ = CHANGES.set(Changes {
        passive: env("PASSIVE", 0),
        couple: (env("COUPLE", 9usize) < 3)
            .then(|| (env("COUPLE", 0), env("SIGN", 1.0), env("D", 0.0))),
        projection,
    });
    for i in 0..conditions {
        let r = {
            let dynamics = task.dynamics(Split::Train, i).expect("training condition");
            let mut g = oracle(i);
            let mut xs = vec![task.initial(Split::Train, i).expect("initial state").mean().clone()];
            let mut us = vec![];
            for t in 0..horizon {
                let u = act(&mut g, &xs[t]);
                if t + 1 < horizon {
                    let next = dynamics.try_step(t, &xs[t], &u).expect("demonstration step");
                    xs.push(next);
                }
                us.push(u);
            }
            let verdict = task.success(Split::Train, i, &xs, &us).expect("verdict");
            println!("demo {i}: fell {} {:.2} m/s", verdict.fell, verdict.mean_forward_velocity);
            demo::DemoRollout { x: xs, u: us, steps: g.steps() }
        };
        let g = oracle(i);
        let terrain = task.dynamics(Split::Train, i).expect("training condition").terrain().clone();
        for (x, u) in r.x.iter().zip(&r.u) {
            let flip = mode == 4 && g.gait(x).stance == 1;
            let x = &augment(x, mode, task.model(), &g, &terrain);
            let u = &mirror(u.clone(), flip);
            states.push(x.clone());
            labels.push(u.clone());
            demo_pairs.push((x.clone(), u.clone()));
        }
    }
    // NOISE > 0: also NOISY_ROLLOUTS rollouts per condition of the demonstration with
    // N(0, NOISE²) torque noise added, labelled with the controller's noise-free action.
    let noise: f64 = env("NOISE", 0.0);
    let noisy: usize = env("NOISY_ROLLOUTS", 10);
    if noise > 0.0 {
        use rand::SeedableRng;
        use rand_distr::Distribution;
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for i in 0..conditions {
            let dynamics = task.dynamics(Split::Train, i).expect("training condition");
            let terrain = dynamics.terrain().clone();
            for _ in 0..noisy {
                let mut g = oracle(i);
                let mut x = task.initial(Split::Train, i).expect("initial state").mean().clone();
                for t in 0..horizon {
                    let flip = mode == 4 && g.gait(&x).stance == 1;
                    let label = act(&mut g, &x);
                    let z = DVector::from_fn(m, |_, _| {
                        let z: f64 = rand_distr::StandardNormal.sample(&mut r);
                        noise * z
                    });
                    states.push(augment(&x, mode, task.model(), &g, &terrain));
                    labels.push(mirror(label.clone(), flip));
                    if t + 1 < horizon {
                        match dynamics.try_step(t, &x, &(label + z)) {
                            Ok(next) => x = next,
                            Err(_) => break,
                        }
                    }
                }
            }
        }
    }
    let aug_n = states[0].len();
    // Every action of a network with h < m hidden units lies in one h-dimensional affine
    // subspace, so on the demonstration it leaves at least the torque variance outside the best
    // such subspace (the smallest m − h eigenvalues of the torques' covariance) unexplained.
    {
        let us: Vec<DVector<f64>> = demo_pairs.iter().map(|(_, u)| u.clone()).collect();
        let (_, cov, norm) = torque_moments(&us);
        let mut eig: Vec<f64> = cov.symmetric_eigen().eigenvalues.iter().copied().collect();
        eig.sort_by(f64::total_cmp);
        let bounds: Vec<String> = (1..m)
            .map(|h| {
                let left: f64 = eig[..m - h].iter().sum();
                format!("{h} units ≥ {:.1}%", 100.0 * (left / norm).sqrt())
            })
            .collect();
        println!("least unexplained by any network: {}", bounds.join(", "));
    }
    let config = PolicyConfig { hidden: vec![hidden], ..PolicyConfig::default() };
    let mut rng = stream(env("SEED", 1), 0, 0, StreamPurpose::PolicyInit);
    let mut policy =
        GaussianMlpPolicy::new(&config, aug_n, m, (1..aug_n).collect(), &mut rng).expect("policy");
    // The success test's bounds on the torso: DAGGER labels only upright states.
    let bounds = &spec.success;
    let upright = |terrain: &Terrain, x: &DVector<f64>| {
        x[1] - terrain.height(x[0]) >= bounds.min_height && x[2].abs() <= bounds.max_torso_angle
    };
    let a_inv = DMatrix::from_diagonal(&limits.map(|l| 1.0 / (l * l)));
    let params = FitParams { max_iterations: iters, ..FitParams::default() };
    for round in 0..rounds {
        let count = states.len();
        let xs = DMatrix::from_fn(count, aug_n, |r, c| states[r][c]);
        let ys = DMatrix::from_fn(count, m, |r, c| labels[r][c]);
        let data = FitData::new(
            xs,
            ys,
            vec![0; count],
            vec![FitGroup { lambda: 1.0, a_inv: a_inv.clone() }],
        )
        .expect("fit data");
        let report = fit_policy(&mut policy, &data, &params).expect("fit");
        let (mut err, mut norm) = (0.0, 0.0);
        let (mut err_j, mut norm_j) = (DVector::zeros(m), DVector::zeros(m));
        for (x, u) in &demo_pairs {
            let e = policy.mean(x) - u;
            err += e.norm_squared();
            norm += u.norm_squared();
            err_j += e.component_mul(&e);
            norm_j += u.component_mul(u);
        }
        let per_output: Vec<String> =
            (0..m).map(|j| format!("{:.0}%", 100.0 * (err_j[j] / norm_j[j]).sqrt())).collect();
        println!("round {round}: unexplained per torque {}", per_output.join(" "));
        let mut line = format!(
            "round {round}: {count} samples, loss {:.4}, unexplained {:.1}% |",
            report.loss_after,
            100.0 * (err / norm).sqrt()
        );
        for i in 0..conditions {
            let dynamics = task.dynamics(Split::Train, i).expect("training condition");
            let mut g = oracle(i);
            let terrain = dynamics.terrain().clone();
            let mut x = task.initial(Split::Train, i).expect("initial state").mean().clone();
            let (mut xs, mut us) = (vec![], vec![]);
            for t in 0..horizon {
                let flip = mode == 4 && g.gait(&x).stance == 1;
                let xa = augment(&x, mode, task.model(), &g, &terrain);
                let u = mirror(policy.mean(&xa), flip);
                let label = mirror(act(&mut g, &x), flip);
                if upright(dynamics.terrain(), &x) {
                    states.push(xa);
                    labels.push(label);
                }
                xs.push(x.clone());
                us.push(u.clone());
                if t + 1 < horizon {
                    match dynamics.try_step(t, &x, &u) {
                        Ok(next) => x = next,
                        Err(_) => break,
                    }
                }
            }
            let fall_step = xs.iter().position(|x| !upright(dynamics.terrain(), x));
            let verdict = match task.success(Split::Train, i, &xs, &us) {
                Ok(r) => format!(
                    " {}{:.2}m/s",
                    match (r.fell, fall_step) {
                        (true, Some(t)) => format!("fell@{t} "),
                        (true, None) => "fell ".to_string(),
                        _ => String::new(),
                    },
                    r.mean_forward_velocity
                ),
                Err(e) => format!(" error {e}"),
            };
            line.push_str(&verdict);
        }
        println!("{line}");
    }
}

/// How `act` changes the controller's torques: `PASSIVE` and `PROJECT`'s affine subspace (mean,
/// orthonormal basis and scale of the torques).
struct Changes {
    passive: usize,
    couple: Option<(usize, f64, f64)>,
    projection: Option<(DVector<f64>, DMatrix<f64>, DVector<f64>)>,
}

static CHANGES: std::sync::OnceLock<Changes> = std::sync::OnceLock::new();

/// The controller's torques, with `PASSIVE` = 1 the swing ankle's and 2 the stance ankle's
/// set to zero, then projected onto `PROJECT`'s subspace.
fn act(g: &mut demo::Simbicon, x: &DVector<f64>) -> DVector<f64> {
    let stance = g.gait(x).stance;
    let mut u = g.action(x);
    let Some(changes) = CHANGES.get() else { return u };
    match changes.passive {
        1 => u[2 + 3 * (1 - stance)] = 0.0,
        2 => u[2 + 3 * stance] = 0.0,
        _ => {}
    }
    // COUPLE = k: joint k of the two legs obeys u_left + SIGN · u_right = D, the swing leg's
    // torque set from the stance leg's (a fixed 5-dimensional affine subspace).
    if let Some((k, sign, d)) = changes.couple {
        let (s, w) = (k + 3 * stance, k + 3 * (1 - stance));
        u[w] = if w == k { d - sign * u[s] } else { sign * (d - u[s]) };
    }
    match &changes.projection {
        Some((mean, basis, scale)) => {
            let z = u.component_div(scale) - mean;
            (mean + basis * (basis.transpose() * z)).component_mul(scale)
        }
        None => u,
    }
}

/// The mean and covariance (summed, not divided) of a set of torques, and their summed squared
/// norm.
fn torque_moments(us: &[DVector<f64>]) -> (DVector<f64>, DMatrix<f64>, f64) {
    let m = us[0].len();
    let mean = us.iter().fold(DVector::zeros(m), |a, u| a + u) / us.len() as f64;
    let mut cov = DMatrix::zeros(m, m);
    for u in us {
        cov += (u - &mean) * (u - &mean).transpose();
    }
    (mean, cov, us.iter().map(|u| u.norm_squared()).sum())
}

/// The torques with the legs swapped if `flip`.
fn mirror(mut u: DVector<f64>, flip: bool) -> DVector<f64> {
    if flip {
        for k in 0..3 {
            u.swap_rows(k, k + 3);
        }
    }
    u
}

/// The state with `mode`'s features appended: 0 none; 1 forward kinematics (each ankle and
/// the centre of mass relative to the root, each foot's clearance above the ground, the
/// centre of mass's velocity); 2 those and the demonstration's gait (stance leg ±1, Strike
/// weight, distance d).
fn augment(
    x: &DVector<f64>,
    mode: usize,
    model: &RobotModel,
    g: &demo::Simbicon,
    terrain: &Terrain,
) -> DVector<f64> {
    if mode == 0 {
        return x.clone();
    }
    let s = x.as_slice();
    let poses = model.link_poses(&s[..9]);
    let root = poses[0].position;
    let mut f = s.to_vec();
    if mode == 4 {
        // Stance frame: the stance leg's joints first, then the swing leg's.
        let gait = g.gait(x);
        if gait.stance == 1 {
            for base in [3, 12] {
                for k in 0..3 {
                    f.swap(base + k, base + 3 + k);
                }
            }
        }
        f.extend([gait.strike, gait.d]);
        return DVector::from_vec(f);
    }
    if mode == 3 {
        let gait = g.gait(x);
        f.extend(gait.features());
        return DVector::from_vec(f);
    }
    for leg in 0..2 {
        let shin = 2 + 3 * leg;
        let ankle = poses[shin].point([0.0, -model.links[shin].length / 2.0]);
        f.push(ankle.x - root.x);
        f.push(ankle.y - root.y);
        let foot = 3 + 3 * leg;
        let (a, b) = model.link_segment(foot, &poses[foot]);
        f.push(
            (a.y - terrain.height(a.x)).min(b.y - terrain.height(b.x)) - model.links[foot].radius,
        );
    }
    let com = model.center_of_mass(&s[..9]);
    let v = model.center_of_mass_velocity(s);
    f.extend([com.x - root.x, com.y - root.y, v.x, v.y]);
    if mode >= 2 {
        let gait = g.gait(x);
        f.extend(gait.features());
    }
    DVector::from_vec(f)
}
