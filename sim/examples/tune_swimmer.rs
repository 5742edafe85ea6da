//! Explores the swimmer: open-loop travelling waves (what the body can do) and iLQG from the
//! task's initialization (what the optimizer finds), for a task given as TOML.
//!
//! `cargo run --release -p cgps-sim --example tune_swimmer -- [task.toml] [waves]`

use std::time::Instant;

use cgps_core::Split;
use cgps_sim::TaskSpec;
use nalgebra::DVector;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let spec = match args.get(1) {
        Some(path) if !path.is_empty() => {
            let text = std::fs::read_to_string(path).expect("read task");
            TaskSpec::from_toml(&text).expect("task")
        }
        _ => TaskSpec::swimmer_default(),
    };
    let task = spec.build().expect("build");
    let d = task.dynamics(Split::Train, 0).expect("dynamics");
    let m = task.model().action_dim();
    let n = task.model().state_dim();
    let horizon = task.spec().horizon();
    let dt = task.dt();
    if args.get(2).map(String::as_str) == Some("waves") {
        // PD tracking of a kinematic travelling wave q_k = a sin(ω t − k φ): what gait speed
        // each joint amplitude and frequency gives, and at what torque.
        for amp in [0.3, 0.5, 0.7, 0.9, 1.1] {
            for period in [0.4, 0.6, 0.8, 1.0, 1.5] {
                for lag in [0.5, 1.0, 1.5, 2.0] {
                    let omega = 2.0 * std::f64::consts::PI / period;
                    let (kp, kd): (f64, f64) = (
                        std::env::var("KP").map_or(10.0, |v| v.parse().expect("KP")),
                        std::env::var("KD").map_or(1.0, |v| v.parse().expect("KD")),
                    );
                    let mut x = DVector::zeros(n);
                    let mut xs = vec![x.clone()];
                    let mut usum = 0.0;
                    let mut umax: f64 = 0.0;
                    for t in 0..horizon - 1 {
                        let time = t as f64 * dt;
                        let u = DVector::from_fn(m, |k, _| {
                            let ph = omega * time - k as f64 * lag;
                            let q = amp * ph.sin() * (1.0 - (-time / 0.2f64).exp());
                            let qd = amp * omega * ph.cos();
                            kp * (q - x[3 + k]) + kd * (qd - x[n / 2 + 3 + k])
                        });
                        usum += u.norm_squared();
                        umax = umax.max(u.amax());
                        x = d.try_step(t, &x, &u).expect("step");
                        xs.push(x.clone());
                    }
                    let last = xs.len() - 1;
                    let v = (xs[last][0] - xs[0][0]) / (last as f64 * dt);
                    let h = last / 2;
                    let vl = (xs[last][0] - xs[h][0]) / ((last - h) as f64 * dt);
                    let qmax = xs[h..].iter().map(|x| x.rows(3, m).amax()).fold(0.0, f64::max);
                    println!(
                        "amp {amp:4.1} period {period:3.1} lag {lag:4.2}: v {v:+.3} late {vl:+.3} |u|^2 {:.1} max|u| {umax:.1} max|q| {qmax:.2}",
                        usum / last as f64
                    );
                }
            }
        }
        return;
    }
    if args.get(2).map(String::as_str) == Some("dtcheck") {
        // The same PD gait's torques, held over each step, replayed with `k` times finer steps:
        // how much the explicit drag's step size changes the swimming speed.
        let (amp, period, lag) = (1.0, 1.0, 1.5);
        let omega = 2.0 * std::f64::consts::PI / period;
        let mut x = DVector::zeros(n);
        let mut us = vec![];
        let mut xs = vec![x.clone()];
        for t in 0..horizon - 1 {
            let time = t as f64 * dt;
            let u = DVector::from_fn(m, |k, _| {
                let ph = omega * time - k as f64 * lag;
                let q = amp * ph.sin() * (1.0 - (-time / 0.2f64).exp());
                let qd = amp * omega * ph.cos();
                10.0 * (q - x[3 + k]) + 1.0 * (qd - x[n / 2 + 3 + k])
            });
            x = d.try_step(t, &x, &u).expect("step");
            us.push(u);
            xs.push(x.clone());
        }
        let v =
            |xs: &[DVector<f64>]| (xs[xs.len() - 1][0] - xs[0][0]) / ((horizon - 1) as f64 * dt);
        println!("dt {dt}: v {:.4}", v(&xs));
        for k in [2usize, 4, 8] {
            let fine = cgps_sim::RobotDynamics::new(
                task.model().clone(),
                cgps_sim::Terrain::flat(),
                None,
                dt / k as f64,
            )
            .expect("fine");
            let ufine: Vec<DVector<f64>> =
                us.iter().flat_map(|u| std::iter::repeat_n(u.clone(), k)).collect();
            let xf = fine.rollout(&DVector::zeros(n), &ufine).expect("fine rollout");
            let xf: Vec<DVector<f64>> = xf.into_iter().step_by(k).collect();
            let err = xs.iter().zip(&xf).map(|(a, b)| (a - b).amax()).fold(0.0, f64::max);
            println!("dt {}: v {:.4}, max state difference {err:.3}", dt / k as f64, v(&xf));
        }
        return;
    }
    for i in 0..task.spec().train.len() {
        let start = Instant::now();
        let init = task.initial_trajectory(i).expect("init");
        let sol = &init.solution;
        let last = sol.x.len() - 1;
        let rep = task.success(Split::Train, i, &sol.x, &sol.u).expect("report");
        let h = last / 2;
        let vl = (sol.x[last][0] - sol.x[h][0]) / ((last - h) as f64 * dt);
        let maxu = sol.u.iter().map(|u| u.amax()).fold(0.0, f64::max);
        let maxq = sol.x.iter().map(|x| x.rows(3, m).amax()).fold(0.0, f64::max);
        println!(
            "condition {i} iLQG: {} it, converged {}, cost {:.4} -> {:.4}, v {:.3} (late {vl:.3}), max|u| {maxu:.2}, max|q| {maxq:.2}, success {}, {:.1} s",
            sol.iterations,
            sol.converged,
            sol.cost_history[0],
            sol.cost,
            rep.mean_forward_velocity,
            rep.success,
            start.elapsed().as_secs_f64()
        );
        if args.get(2).map(String::as_str) == Some("trace") {
            for t in (0..=last).step_by(5) {
                let q: Vec<f64> =
                    sol.x[t].rows(2, m + 1).iter().map(|v| (v * 100.0).round() / 100.0).collect();
                let u: Vec<f64> = sol.u[t].iter().map(|v| (v * 100.0).round() / 100.0).collect();
                println!(
                    "t {t:3} x {:+.3} vx {:+.3} q {q:?} u {u:?}",
                    sol.x[t][0],
                    sol.x[t][n / 2]
                );
            }
        }
    }
}
