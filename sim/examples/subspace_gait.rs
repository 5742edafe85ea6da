//! Is there a walking gait whose torques keep to an h-dimensional affine subspace?
//!
//! A network of h hidden units with a linear output layer takes every action in one fixed
//! h-dimensional affine subspace of the torques. This runs `cgps_sim::subspace` stage by stage
//! on each training condition: the subspace that best fits the demonstration's torques, DDP on
//! the tracking cost with a growing penalty on the torque outside it, the last stage's tracking
//! controller projected onto it, and DDP restricted to it exactly. It prints, per condition and
//! stage, the verdict, the mean forward velocity, the task cost and the rms scaled torque
//! outside the subspace.
//!
//! `K=5 cargo run --release -p cgps-sim --example subspace_gait [config.toml]`
//!
//! - `K`: the subspace's dimension (default 5).
//! - `WEIGHTS`: the penalty weights of the stages, comma-separated (default 10,100,1000,10000).
//! - `W_X`: the weight of ‖x − x_demo‖² in the tracking cost (default: the config's).
//! - `ITERS`: iLQG iterations per stage (default: the config's).
//! - `CONDITIONS`: which training conditions, comma-separated (default all).
use cgps_core::ilqg::{IlqgParams, IlqgSolution};
use cgps_core::{Cost, Split};
use cgps_sim::init::TrackingCost;
use cgps_sim::subspace::*;
use cgps_sim::*;
use nalgebra::DVector;

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

fn list<T: std::str::FromStr>(name: &str, default: &str) -> Vec<T> {
    std::env::var(name)
        .unwrap_or(default.into())
        .split(',')
        .map(|w| w.trim().parse().ok().unwrap_or_else(|| panic!("{name}: a comma-separated list")))
        .collect()
}

fn main() {
    let path = std::env::args().nth(1).unwrap_or("configs/walker-5.toml".into());
    let text = std::fs::read_to_string(&path).expect("read config");
    let table: toml::Table = toml::from_str(&text).expect("parse config");
    let spec: TaskSpec = table["task"].clone().try_into().expect("task spec");
    let task = spec.build().expect("build task");
    let horizon = spec.horizon();
    let k: usize = env("K", 5);
    let weights: Vec<f64> = list("WEIGHTS", "10,100,1000,10000");
    let all = (0..spec.train.len()).map(|i| i.to_string()).collect::<Vec<_>>().join(",");
    let conditions: Vec<usize> = list("CONDITIONS", &all);
    let w_x: f64 = env("W_X", spec.init.tracking_state_weight);
    let params = IlqgParams {
        max_iterations: env("ITERS", spec.init.ilqg.max_iterations),
        ..spec.init.ilqg.clone()
    };
    let sub = task.demo_subspace(k).expect("subspace");
    let left: Vec<String> = sub.left_out_variance.iter().map(|v| format!("{v:.3e}")).collect();
    println!("subspace of {k} dimensions; variance left out (scaled): {}", left.join(", "));

    let report = |i: usize, stage: &str, x: &[DVector<f64>], u: &[DVector<f64>], note: String| {
        let cost = task.cost(Split::Train, i).expect("cost");
        let task_cost: f64 = (0..horizon).map(|t| cost.value(t, &x[t], &u[t])).sum();
        let outside = (u.iter().map(|u| sub.distance2(u)).sum::<f64>() / horizon as f64).sqrt();
        let verdict = task.success(Split::Train, i, x, u).expect("verdict");
        println!(
            "condition {i} {stage}: {} {:.2} m/s, task cost {task_cost:.1}, outside {outside:.4}{note}",
            if verdict.fell { "FELL" } else { "walks" },
            verdict.mean_forward_velocity,
        );
    };
    let iterations = |s: &IlqgSolution| {
        format!(
            ", {} iterations{}",
            s.iterations,
            if s.converged { "" } else { " (not converged)" }
        )
    };
    let run = |i: usize| {
        let dynamics = task.dynamics(Split::Train, i).expect("dynamics");
        let x0 = task.initial(Split::Train, i).expect("initial").mean().clone();
        let demo = demo::demo_rollout(&task, Split::Train, i, horizon).expect("demonstration");
        let tracking = TrackingCost {
            base: task.cost(Split::Train, i).expect("cost"),
            x_ref: &demo.x,
            u_ref: &demo.u,
            w_x,
            w_u: spec.init.tracking_action_weight,
        };
        report(i, "demonstration", &demo.x, &demo.u, String::new());
        let stage = penalty_stages(
            dynamics,
            &tracking,
            &x0,
            &demo.u,
            &sub,
            &weights,
            &params,
            |weight, sol| {
                report(i, &format!("penalty {weight:e}"), &sol.x, &sol.u, iterations(sol))
            },
        )
        .expect("penalty stages");
        let stage = &stage;
        let rollout = projected_tracking(dynamics, &sub, stage, &x0).expect("projected rollout");
        let u: Vec<_> = rollout.v.iter().map(|v| sub.action(v)).collect();
        report(i, "projected tracking", &rollout.x, &u, String::new());
        match restrict(dynamics, &tracking, &x0, &sub, stage, &params) {
            Ok(sol) => report(i, "restricted", &sol.x, &sol.u, iterations(&sol)),
            Err(e) => println!("condition {i} restricted: {e}"),
        }
    };
    std::thread::scope(|scope| {
        let (run, conditions) = (&run, &conditions);
        let handles: Vec<_> = (0..2)
            .map(|w| {
                scope.spawn(move || conditions.iter().skip(w).step_by(2).for_each(|&i| run(i)))
            })
            .collect();
        handles.into_iter().for_each(|h| h.join().expect("condition thread"));
    });
}
