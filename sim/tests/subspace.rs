//! `cgps_sim::subspace`: the fitted subspace against a plane known in closed form, the
//! penalized and reduced costs' derivatives against finite differences, the reduced dynamics
//! against the full ones, restricted DDP on a linear-quadratic problem against the exact
//! minimizer, and the walker's restricted initial trajectories.

mod common;

use cgps_core::ilqg::IlqgParams;
use cgps_core::{Cost, CostDerivatives, Dynamics, Split};
use cgps_sim::TaskSpec;
use cgps_sim::subspace::*;
use common::check_cost_derivatives;
use nalgebra::{DMatrix, DVector};

const LIMITS: [f64; 3] = [2.0, 5.0, 0.5];

/// Torques whose scaled values u/limit lie on the plane c + span{d1, d2} of ℝ³, with d1 ⟂ d2.
fn plane_torques() -> (Vec<DVector<f64>>, DVector<f64>) {
    let c = DVector::from_vec(vec![0.1, -0.2, 0.3]);
    let d1 = DVector::from_vec(vec![1.0, 1.0, 0.0]).normalize();
    let d2 = DVector::from_vec(vec![1.0, -1.0, 1.0]).normalize();
    let limits = DVector::from_row_slice(&LIMITS);
    let torques = (0..40)
        .map(|k| {
            let (a, b) = ((k as f64 * 0.37).sin(), 0.3 * (k as f64 * 0.91).cos());
            (&c + &d1 * a + &d2 * b).component_mul(&limits)
        })
        .collect();
    (torques, limits)
}

#[test]
fn the_fitted_subspace_is_the_plane_the_torques_lie_on() {
    let (torques, limits) = plane_torques();
    let sub = ActionSubspace::fit(&torques, &limits, 2).expect("fit");
    assert_eq!(sub.dimension(), 2);
    assert!(sub.left_out_variance[0] < 1e-20, "{:?}", sub.left_out_variance);
    for u in &torques {
        assert!(sub.distance2(u) < 1e-14);
        assert!((sub.project(u) - u).amax() < 1e-12);
        assert!((sub.action(&sub.coordinates_of(u)) - u).amax() < 1e-12);
    }
    // A point off the plane by e along its scaled normal n = d1 × d2: distance² = e², and the
    // projection removes exactly that offset.
    let normal = DVector::from_vec(vec![1.0, -1.0, -2.0]).normalize();
    let off = &torques[3] + (&normal * 0.25).component_mul(&limits);
    assert!((sub.distance2(&off) - 0.0625).abs() < 1e-12);
    assert!((sub.project(&off) - &torques[3]).amax() < 1e-12);
    // With one dimension, the variance left out is the second direction's: b = 0.3 cos(·).
    let line = ActionSubspace::fit(&torques, &limits, 1).expect("fit");
    let b: Vec<f64> = (0..40).map(|k| 0.3 * (k as f64 * 0.91).cos()).collect();
    let a: Vec<f64> = (0..40).map(|k| (k as f64 * 0.37).sin()).collect();
    let var = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / 40.0;
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 40.0
    };
    let (va, vb) = (var(&a), var(&b));
    // a and b are nearly uncorrelated here, so the left-out variance is close to min(va, vb).
    assert!(va > vb);
    assert!(
        (line.left_out_variance[0] - vb).abs() < 0.05 * vb,
        "{:?} vs {vb}",
        line.left_out_variance
    );
}

#[test]
fn bad_subspaces_are_refused() {
    let (torques, limits) = plane_torques();
    assert!(ActionSubspace::fit(&torques, &limits, 0).is_err());
    assert!(ActionSubspace::fit(&torques, &limits, 3).is_err());
    assert!(ActionSubspace::fit(&torques[..1], &limits, 2).is_err());
    let bad = DVector::from_vec(vec![1.0, 0.0, 1.0]);
    assert!(ActionSubspace::fit(&torques, &bad, 2).is_err());
    let short = vec![DVector::zeros(2); 4];
    assert!(ActionSubspace::fit(&short, &limits, 1).is_err());
    let params = |dimension, weights: Vec<f64>| SubspaceParams {
        dimension,
        penalty_weights: weights,
        exact: true,
    };
    assert!(params(5, vec![10.0]).validate(6).is_ok());
    assert!(params(6, vec![10.0]).validate(6).is_err());
    assert!(params(0, vec![10.0]).validate(6).is_err());
    assert!(params(5, vec![-1.0]).validate(6).is_err());
    assert!(params(5, vec![f64::NAN]).validate(6).is_err());
    assert!(params(5, vec![]).validate(6).is_err());
    // Through the task spec: the walker has six torques, the swimmer no demonstration.
    let walker = r#"
        [robot]
        kind = "walker"
        [[train]]
        [init.action_subspace]
        dimension = 6
    "#;
    let err = TaskSpec::from_toml(walker).and_then(|s| s.build().map(|_| ())).expect_err("6 of 6");
    assert!(err.to_string().contains("init.action_subspace.dimension"), "{err}");
    let swimmer = walker.replace("walker", "swimmer").replace("dimension = 6", "dimension = 2");
    let err =
        TaskSpec::from_toml(&swimmer).and_then(|s| s.build().map(|_| ())).expect_err("swimmer");
    assert!(err.to_string().contains("init.action_subspace"), "{err}");
}

/// ℓ_t = ½ xᵀQx + ½ uᵀRu + uᵀNx + q_tᵀx + r_tᵀu, n = 2, m = 3, with exact derivatives.
struct Quadratic;

impl Quadratic {
    fn terms(t: usize) -> CostDerivatives {
        let s = t as f64;
        CostDerivatives {
            l: 0.0,
            l_x: DVector::from_vec(vec![0.3 - 0.1 * s, -0.2]),
            l_u: DVector::from_vec(vec![0.1, -0.4, 0.2 * s]),
            l_xx: DMatrix::from_row_slice(2, 2, &[2.0, 0.3, 0.3, 1.0]),
            l_uu: DMatrix::from_row_slice(3, 3, &[1.0, 0.2, 0.0, 0.2, 0.5, 0.1, 0.0, 0.1, 2.0]),
            l_ux: DMatrix::from_row_slice(3, 2, &[0.1, 0.0, -0.2, 0.1, 0.0, 0.3]),
        }
    }
}

impl Cost for Quadratic {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        3
    }
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        let c = Self::terms(t);
        0.5 * x.dot(&(&c.l_xx * x))
            + 0.5 * u.dot(&(&c.l_uu * u))
            + u.dot(&(&c.l_ux * x))
            + c.l_x.dot(x)
            + c.l_u.dot(u)
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let c = Self::terms(t);
        CostDerivatives {
            l: self.value(t, x, u),
            l_x: &c.l_xx * x + c.l_ux.transpose() * u + &c.l_x,
            l_u: &c.l_uu * u + &c.l_ux * x + &c.l_u,
            ..c
        }
    }
}

#[test]
fn penalized_and_reduced_costs_have_exact_derivatives() {
    let (torques, limits) = plane_torques();
    let sub = ActionSubspace::fit(&torques, &limits, 2).expect("fit");
    let base = Quadratic;
    let x = DVector::from_vec(vec![0.4, -0.7]);
    let u = DVector::from_vec(vec![0.9, -1.3, 0.2]);
    check_cost_derivatives(&PenalizedCost { base: &base, subspace: &sub, weight: 30.0 }, &x, &u);
    let v = DVector::from_vec(vec![0.5, -0.25]);
    check_cost_derivatives(&ReducedCost { inner: &base, subspace: &sub }, &x, &v);
    let reduced = ReducedCost { inner: &base, subspace: &sub };
    assert_eq!(reduced.action_dim(), 2);
    assert!((reduced.value(3, &x, &v) - base.value(3, &x, &sub.action(&v))).abs() < 1e-12);
}

/// x_{t+1} = A x + B u with a known B (n = 2, m = 3), and its analytic Jacobians.
struct Linear;

impl Linear {
    fn a() -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 2, &[1.0, 0.1, -0.05, 0.95])
    }
    fn b() -> DMatrix<f64> {
        DMatrix::from_row_slice(2, 3, &[0.1, 0.0, 0.3, 0.05, 0.2, -0.1])
    }
}

impl Dynamics for Linear {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        3
    }
    fn step(
        &self,
        _t: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> cgps_core::Result<DVector<f64>> {
        Ok(Self::a() * x + Self::b() * u)
    }
    fn jacobians(
        &self,
        _t: usize,
        _x: &DVector<f64>,
        _u: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        Some((Self::a(), Self::b()))
    }
}

#[test]
fn reduced_dynamics_step_the_full_system_at_the_subspace_torque() {
    let (torques, limits) = plane_torques();
    let sub = ActionSubspace::fit(&torques, &limits, 2).expect("fit");
    let reduced = ReducedDynamics { inner: &Linear, subspace: &sub };
    let x = DVector::from_vec(vec![0.4, -0.7]);
    let v = DVector::from_vec(vec![0.5, -0.25]);
    let full = Linear.step(0, &x, &sub.action(&v)).expect("step");
    assert_eq!(reduced.step(0, &x, &v).expect("step"), full);
    let (f_x, f_v) = reduced.jacobians(0, &x, &v).expect("jacobians");
    assert_eq!(f_x, Linear::a());
    assert!((f_v - Linear::b() * &sub.basis).amax() < 1e-15);
    assert!(reduced.step(0, &x, &DVector::zeros(3)).is_err(), "a full-length action is refused");
}

/// The total cost of the rollout of actions v (the subspace's coordinates) from x0.
fn total(
    cost: &Quadratic,
    sub: &ActionSubspace,
    x0: &DVector<f64>,
    v: &DVector<f64>,
    h: usize,
) -> f64 {
    let mut x = x0.clone();
    let mut sum = 0.0;
    for t in 0..v.len() / h {
        let u = sub.action(&v.rows(t * h, h).into_owned());
        sum += cost.value(t, &x, &u);
        x = Linear.step(t, &x, &u).expect("step");
    }
    sum
}

#[test]
fn restricted_ddp_finds_the_exact_minimizer_of_a_linear_quadratic_problem() {
    let (torques, limits) = plane_torques();
    let sub = ActionSubspace::fit(&torques, &limits, 2).expect("fit");
    let (horizon, h) = (6, 2);
    let cost = Quadratic;
    let x0 = DVector::from_vec(vec![1.0, -0.5]);
    let u_init = vec![DVector::from_vec(vec![0.3, 0.1, -0.2]); horizon];
    let params = IlqgParams { tolerance: 1e-12, ..IlqgParams::default() };
    let settings =
        SubspaceParams { dimension: 2, penalty_weights: vec![10.0, 1000.0], exact: true };
    let sol = track_in_subspace(&Linear, &cost, &x0, &u_init, &sub, &settings, &params)
        .expect("restricted DDP");
    // Every action lies in the subspace, and the gains map into it too.
    for (u, k) in sol.u.iter().zip(&sol.big_k) {
        assert!(sub.distance2(u) < 1e-14);
        let kv = &sub.coordinates * k;
        assert!((&sub.basis * kv - k).amax() < 1e-10);
    }
    // The total cost is exactly quadratic in the stacked v: its minimizer solves H v = −g, with
    // g and H from central differences (exact for a quadratic up to rounding).
    let dim = horizon * h;
    let v0 = DVector::zeros(dim);
    let f = |v: &DVector<f64>| total(&cost, &sub, &x0, v, h);
    let e = 1e-3;
    let unit = |i: usize| DVector::from_fn(dim, |r, _| if r == i { e } else { 0.0 });
    let g = DVector::from_fn(dim, |i, _| (f(&unit(i)) - f(&(-unit(i)))) / (2.0 * e));
    let hess = DMatrix::from_fn(dim, dim, |i, j| {
        let (ui, uj) = (unit(i), unit(j));
        (f(&(&ui + &uj)) - f(&(&ui - &uj)) - f(&(&uj - &ui)) + f(&(-&ui - &uj))) / (4.0 * e * e)
    });
    let best = hess.clone().cholesky().expect("SPD Hessian").solve(&(-&g));
    let found = DVector::from_iterator(
        dim,
        sol.u.iter().flat_map(|u| sub.coordinates_of(u).iter().copied().collect::<Vec<_>>()),
    );
    assert!((&found - &best).amax() < 1e-6, "{found} vs {best}");
    assert!((sol.cost - f(&best)).abs() < 1e-9 * (1.0 + f(&best).abs()));
    assert!((f(&v0) - f(&best)) > 0.0);
}

#[test]
fn the_walker_starts_from_restricted_trajectories_when_asked() {
    // A short walker task with two conditions: every initial action lies in the subspace fitted
    // to the demonstration, and q's mean actions stay there too.
    let spec = r#"
        horizon = 40
        [robot]
        kind = "walker"
        [[train]]
        initial = { seed = 1, position_std = 0.01, velocity_std = 0.05 }
        [[train]]
        initial = { seed = 2, position_std = 0.01, velocity_std = 0.05 }
        [init.action_subspace]
        dimension = 5
    "#;
    let task = TaskSpec::from_toml(spec).expect("spec").build().expect("task");
    let sub = task.demo_subspace(5).expect("subspace");
    assert_eq!(sub.left_out_variance.len(), 1);
    for i in 0..2 {
        let init = task.initial_trajectory(i).expect("initial trajectory");
        for u in &init.solution.u {
            assert!(sub.distance2(u) < 1e-14, "{}", sub.distance2(u));
        }
        // q's nominal actions are the solution's; its gains K_t come from the last stage's
        // penalized cost, so they feed back almost only within the subspace.
        let q = &init.q;
        assert_eq!(q.u_hat(), &init.solution.u[..]);
        let limits = task.model().torque_limits();
        let (mut outside, mut all) = (0.0, 0.0);
        for k in q.big_k() {
            for c in 0..k.ncols() {
                let column = k.column(c).into_owned();
                outside += column.dot(&(&sub.outside * &column));
                all += column.iter().zip(&limits).map(|(g, l)| (g / l).powi(2)).sum::<f64>();
            }
        }
        assert!(outside < 1e-4 * all, "condition {i}: gains outside {outside:.2e} of {all:.2e}");
        let verdict =
            task.success(Split::Train, i, &init.solution.x, &init.solution.u).expect("verdict");
        assert!(!verdict.fell, "condition {i} fell in 40 steps");
    }
}
