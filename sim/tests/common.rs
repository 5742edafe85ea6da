//! Helpers shared by the integration tests (included with `mod common;`).
#![allow(dead_code)]

use cgps_core::Split;
use cgps_sim::{ConditionSpec, PushSpec, Task, TaskSpec};
use nalgebra::DVector;

/// Deterministic pseudo-random actions in [−scale, scale] (xorshift, no extra dependency).
pub fn actions(seed: u64, horizon: usize, m: usize, scale: f64) -> Vec<DVector<f64>> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..horizon)
        .map(|_| {
            DVector::from_fn(m, |_, _| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                ((s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * scale
            })
        })
        .collect()
}

/// The walker on flat ground plus seeded 10° terrains `seeds`, horizon `horizon`.
pub fn walker_task(seeds: &[u64], horizon: usize) -> Task {
    let mut spec = TaskSpec::walker_terrain(seeds, &[]);
    spec.train.insert(0, ConditionSpec::default());
    spec.horizon = Some(horizon);
    spec.build().expect("walker task builds")
}

/// The walker on flat ground with a push.
pub fn pushed_walker(push: PushSpec, horizon: usize) -> Task {
    let mut spec = TaskSpec::walker_default();
    spec.train[0].push = Some(push);
    spec.horizon = Some(horizon);
    spec.build().expect("pushed walker builds")
}

/// Rolls out the demonstration controller of condition `i` (on its ground, without its push:
/// the walk a pushed condition's initialization tracks).
pub fn demo(task: &Task, i: usize, horizon: usize) -> cgps_sim::demo::DemoRollout {
    cgps_sim::demo::demo_rollout(task, Split::Train, i, horizon).expect("demo rollout")
}

/// The demonstration controller on condition `i`'s own dynamics, its push included: what
/// the controller does when pushed.
pub fn pushed_demo(
    task: &Task,
    i: usize,
    horizon: usize,
) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let dynamics = task.dynamics(Split::Train, i).expect("dynamics");
    let model = task.model().clone();
    let mut controller =
        cgps_sim::demo::Simbicon::new(task.spec().demo.clone(), model, dynamics.terrain().clone())
            .expect("controller");
    let mut xs = vec![task.initial(Split::Train, i).expect("initial").mean().clone()];
    let mut us = Vec::with_capacity(horizon);
    for t in 0..horizon {
        us.push(controller.action(&xs[t]));
        if t + 1 < horizon {
            xs.push(dynamics.try_step(t, &xs[t], &us[t]).expect("step"));
        }
    }
    (xs, us)
}

/// FNV-1a over the bits of every state.
pub fn hash_states(xs: &[DVector<f64>]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in xs {
        for v in x.iter() {
            for b in v.to_bits().to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    h
}

/// Checks `cost`'s derivatives at (x, u) (t = 3) against central finite differences.
pub fn check_cost_derivatives(cost: &dyn cgps_core::Cost, x: &DVector<f64>, u: &DVector<f64>) {
    let (n, m) = (x.len(), u.len());
    let d: cgps_core::CostDerivatives = cost.derivatives(3, x, u);
    assert!((d.l - cost.value(3, x, u)).abs() < 1e-12);
    let h = 1e-5;
    let z: DVector<f64> = DVector::from_iterator(n + m, x.iter().chain(u.iter()).copied());
    let split = |z: &DVector<f64>| (z.rows(0, n).into_owned(), z.rows(n, m).into_owned());
    let grad = |z: &DVector<f64>| {
        let (x, u) = split(z);
        let d = cost.derivatives(3, &x, &u);
        DVector::from_iterator(n + m, d.l_x.iter().chain(d.l_u.iter()).copied())
    };
    let mut fd_grad = DVector::zeros(n + m);
    let mut fd_hess = nalgebra::DMatrix::zeros(n + m, n + m);
    for i in 0..n + m {
        let (mut zp, mut zm) = (z.clone(), z.clone());
        zp[i] += h;
        zm[i] -= h;
        let ((xp, up), (xm, um)) = (split(&zp), split(&zm));
        fd_grad[i] = (cost.value(3, &xp, &up) - cost.value(3, &xm, &um)) / (2.0 * h);
        fd_hess.set_column(i, &((grad(&zp) - grad(&zm)) / (2.0 * h)));
    }
    let g = grad(&z);
    let mut hess = nalgebra::DMatrix::zeros(n + m, n + m);
    hess.view_mut((0, 0), (n, n)).copy_from(&d.l_xx);
    hess.view_mut((n, n), (m, m)).copy_from(&d.l_uu);
    hess.view_mut((n, 0), (m, n)).copy_from(&d.l_ux);
    hess.view_mut((0, n), (n, m)).copy_from(&d.l_ux.transpose());
    assert!((&g - &fd_grad).amax() < 1e-6 * (1.0 + g.amax()), "gradient: {g} vs {fd_grad}");
    assert!((&hess - &fd_hess).amax() < 1e-6 * (1.0 + hess.amax()), "hessian differs");
    assert!((&hess - hess.transpose()).amax() < 1e-12);
}

/// The deterministic policy's closed-loop rollout on training condition `i` for the task's
/// horizon, judged by the task's success test.
pub fn policy_verdict(
    task: &Task,
    policy: &impl cgps_core::PolicyLinearization,
    i: usize,
) -> cgps_sim::SuccessReport {
    let horizon = task.spec().horizon();
    let dynamics = task.dynamics(Split::Train, i).expect("dynamics");
    let mut xs = vec![task.initial(Split::Train, i).expect("initial").mean().clone()];
    let mut us = vec![];
    for t in 0..horizon {
        us.push(policy.mean(&xs[t]));
        if t + 1 < horizon {
            xs.push(dynamics.try_step(t, &xs[t], &us[t]).expect("try step"));
        }
    }
    task.success(Split::Train, i, &xs, &us).expect("success")
}
