//! Finite-difference linearization against analytic Jacobians, determinism across thread
//! counts, and typed errors on bad input.

use cgps_core::linearize::{self, FdMethod, FdParams};
use cgps_core::{CoreError, Dynamics};
use cgps_testkit::assert_err;
use cgps_testkit::costs::QuadCost;
use cgps_testkit::random::{random_matrix, random_spd};
use cgps_testkit::systems::{Coupled, Exploding, LinearSystem, Pendulum};
use nalgebra::{DMatrix, DVector};

fn trajectory(
    n: usize,
    m: usize,
    horizon: usize,
    seed: u64,
) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let x = (0..horizon).map(|t| random_matrix(n, 1, seed + t as u64).column(0) * 4.0).collect();
    let u =
        (0..horizon).map(|t| random_matrix(m, 1, seed + 1000 + t as u64).column(0) * 4.0).collect();
    (x, u)
}

/// Analytic (f_x, f_u) at (x, u).
type Jacobians<'a> = dyn Fn(&DVector<f64>, &DVector<f64>) -> (DMatrix<f64>, DMatrix<f64>) + 'a;

/// Largest error of the FD linearization of `dynamics` against `analytic`.
fn fd_error(
    dynamics: &dyn Dynamics,
    analytic: &Jacobians<'_>,
    method: FdMethod,
    epsilon: f64,
) -> f64 {
    let (n, m) = (dynamics.state_dim(), dynamics.action_dim());
    let (x, u) = trajectory(n, m, 12, 7);
    let lin = linearize::linearize(
        dynamics,
        &x,
        &u,
        &FdParams { method, epsilon },
        &DMatrix::zeros(n, n),
    )
    .expect("linearization succeeds");
    let mut worst: f64 = 0.0;
    for t in 0..lin.len() {
        let (f_x, f_u) = analytic(&x[t], &u[t]);
        worst = worst.max((&lin.f_x()[t] - f_x).amax()).max((&lin.f_u()[t] - f_u).amax());
    }
    worst
}

#[test]
fn pendulum_fd_matches_analytic_jacobians_forward_and_central() {
    let pendulum = Pendulum::default();
    let analytic = |x: &DVector<f64>, _u: &DVector<f64>| pendulum.analytic_jacobians(x);
    for epsilon in [1e-3, 1e-4, 1e-5] {
        let forward = fd_error(&pendulum, &analytic, FdMethod::Forward, epsilon);
        let central = fd_error(&pendulum, &analytic, FdMethod::Central, epsilon);
        // Forward: error ≈ ½ h |f''| with |f''| ≤ dt g/l · max(1,|x|) ≈ 2; central: O(h²).
        assert!(forward < 5.0 * epsilon * 4.0, "forward eps {epsilon}: {forward}");
        assert!(central < 5.0 * (epsilon * 4.0).powi(2) + 1e-9, "central eps {epsilon}: {central}");
        assert!(central < forward, "central ({central}) should beat forward ({forward})");
    }
}

#[test]
fn coupled_system_fd_matches_analytic_jacobians() {
    let coupled = Coupled { dt: 0.1 };
    let analytic = |x: &DVector<f64>, u: &DVector<f64>| coupled.analytic_jacobians(x, u);
    for epsilon in [1e-4, 1e-5, 1e-6] {
        let central = fd_error(&coupled, &analytic, FdMethod::Central, epsilon);
        assert!(central < 1e-6, "central eps {epsilon}: {central}");
    }
    let forward = fd_error(&coupled, &analytic, FdMethod::Forward, 1e-7);
    assert!(forward < 1e-5, "forward: {forward}");
    // The forward error really is first order: at a large step it is visible.
    let coarse = fd_error(&coupled, &analytic, FdMethod::Forward, 1e-2);
    assert!(coarse > 5e-4, "forward at 1e-2 should show its O(h) bias, got {coarse}");
}

#[test]
fn analytic_jacobians_are_used_and_offset_is_absolute() {
    let sys = LinearSystem {
        a: random_matrix(3, 3, 1),
        b: random_matrix(3, 2, 2),
        c: DVector::from_vec(vec![0.5, -1.0, 2.0]),
    };
    let (x, u) = trajectory(3, 2, 6, 3);
    let lin =
        linearize::linearize(&sys, &x, &u, &FdParams::default(), &(DMatrix::identity(3, 3) * 0.01))
            .expect("linearization succeeds");
    assert_eq!(lin.len(), 5);
    for t in 0..lin.len() {
        assert_eq!(lin.f_x()[t], sys.a);
        assert_eq!(lin.f_u()[t], sys.b);
        assert!((&lin.f_c()[t] - &sys.c).amax() < 1e-12);
        assert_eq!(lin.noise()[t], DMatrix::identity(3, 3) * 0.01);
    }
    // With FD on a nonlinear system, the model reproduces the step at the expansion point.
    let pendulum = Pendulum::default();
    let (x, u) = trajectory(2, 1, 6, 4);
    let lin = linearize::linearize(&pendulum, &x, &u, &FdParams::default(), &DMatrix::zeros(2, 2))
        .expect("linearization succeeds");
    for t in 0..lin.len() {
        let exact = pendulum.step(t, &x[t], &u[t]).expect("step");
        assert!((lin.predict(t, &x[t], &u[t]) - exact).amax() < 1e-12);
    }
}

/// x' = (x0² + 3 u0 + jump·[x0 + u0 > s], x1) with the switch surface s placed exactly at the
/// nominal (as a physics engine's branch can be when an optimizer has pushed the trajectory
/// onto it): the smooth part's Jacobian is [[2 x0, 0], [0, 1]] and f_u = [3, 0].
struct Switching {
    surface: f64,
    jump: f64,
}

impl Dynamics for Switching {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn step(
        &self,
        _t: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> cgps_core::error::Result<DVector<f64>> {
        let switched = if x[0] + u[0] > self.surface { self.jump } else { 0.0 };
        Ok(DVector::from_vec(vec![x[0] * x[0] + 3.0 * u[0] + switched, x[1]]))
    }
}

#[test]
fn central_differences_take_the_smooth_side_of_a_jump_at_the_nominal() {
    let (x0, u0) = (0.7, 0.2);
    let x = vec![DVector::from_vec(vec![x0, -0.4]); 2];
    let u = vec![DVector::from_vec(vec![u0]); 2];
    let expected_fx = DMatrix::from_row_slice(2, 2, &[2.0 * x0, 0.0, 0.0, 1.0]);
    let expected_fu = DMatrix::from_row_slice(2, 1, &[3.0, 0.0]);
    for jump in [0.116, -0.116, 5.0] {
        // The nominal sits exactly on the surface: every +h perturbation crosses it.
        let system = Switching { surface: x0 + u0, jump };
        for epsilon in [1e-4, 1e-5, 1e-6] {
            let fd = FdParams { method: FdMethod::Central, epsilon };
            let lin = linearize::linearize(&system, &x, &u, &fd, &DMatrix::zeros(2, 2))
                .expect("linearization succeeds");
            // The plain central quotient would be jump / 2h here, up to 2.5e6.
            let err_x = (&lin.f_x()[0] - &expected_fx).amax();
            let err_u = (&lin.f_u()[0] - &expected_fu).amax();
            assert!(
                err_x < 10.0 * epsilon && err_u < 10.0 * epsilon,
                "jump {jump} eps {epsilon}: f_x err {err_x}, f_u err {err_u}"
            );
        }
    }
    // Away from the surface nothing changes: the result is the central quotient, O(h²).
    let far = Switching { surface: 10.0, jump: 1.0 };
    let fd = FdParams { method: FdMethod::Central, epsilon: 1e-5 };
    let lin = linearize::linearize(&far, &x, &u, &fd, &DMatrix::zeros(2, 2)).expect("linearizes");
    assert!((&lin.f_x()[0] - &expected_fx).amax() < 1e-9);
}

#[test]
fn linearization_is_bitwise_identical_for_any_thread_count() {
    let coupled = Coupled { dt: 0.1 };
    let (x, u) = trajectory(3, 2, 64, 11);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| {
            let lin =
                linearize::linearize(&coupled, &x, &u, &FdParams::default(), &DMatrix::zeros(3, 3))
                    .expect("linearization succeeds");
            let cost = QuadCost::new(
                random_spd(3, 5, 0.1),
                random_spd(2, 6, 0.1),
                random_spd(3, 7, 0.1),
                64,
            );
            let quad = linearize::expand_cost(&cost, &x, &u).expect("expansion succeeds");
            (lin, quad)
        })
    };
    let (one, quad_one) = run(1);
    let (two, quad_two) = run(2);
    let (four, _) = run(4);
    assert_eq!(one, two);
    assert_eq!(one, four);
    assert_eq!(quad_one, quad_two);
}

#[test]
fn expand_cost_returns_the_cost_derivatives() {
    let mut cost =
        QuadCost::new(random_spd(3, 5, 0.1), random_spd(2, 6, 0.1), random_spd(3, 7, 0.1), 4);
    cost.x_target = DVector::from_vec(vec![1.0, 2.0, 3.0]);
    let (x, u) = trajectory(3, 2, 4, 9);
    let quad = linearize::expand_cost(&cost, &x, &u).expect("expansion succeeds");
    assert_eq!(quad.len(), 4);
    assert_eq!(quad.terms()[3].l_xx, cost.q_final);
    let dx = &x[1] - &cost.x_target;
    assert!((&quad.terms()[1].l_x - &cost.q * dx).amax() < 1e-12);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let pendulum = Pendulum::default();
    let (x, u) = trajectory(2, 1, 5, 1);
    let fd = FdParams::default();
    let zero = DMatrix::zeros(2, 2);
    // A state of the wrong length.
    let mut bad_x = x.clone();
    bad_x[2] = DVector::zeros(3);
    assert_err!(
        linearize::linearize(&pendulum, &bad_x, &u, &fd, &zero),
        CoreError::DimensionMismatch { .. }
    );
    // Fewer actions than states.
    assert_err!(
        linearize::linearize(&pendulum, &x, &u[..4], &fd, &zero),
        CoreError::DimensionMismatch { .. }
    );
    // NaN and infinity.
    let mut bad_u = u.clone();
    bad_u[1][0] = f64::NAN;
    assert_err!(
        linearize::linearize(&pendulum, &x, &bad_u, &fd, &zero),
        CoreError::NonFinite { .. }
    );
    bad_x = x.clone();
    bad_x[0][1] = f64::INFINITY;
    assert_err!(
        linearize::linearize(&pendulum, &bad_x, &u, &fd, &zero),
        CoreError::NonFinite { .. }
    );
    // Noise of the wrong shape, and an indefinite one.
    assert_err!(
        linearize::linearize(&pendulum, &x, &u, &fd, &DMatrix::zeros(3, 3)),
        CoreError::DimensionMismatch { .. }
    );
    let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    assert_err!(
        linearize::linearize(&pendulum, &x, &u, &fd, &indefinite),
        CoreError::NotPositiveDefinite { .. }
    );
    // An invalid step.
    for epsilon in [0.0, -1e-6, f64::NAN, 2.0] {
        let fd = FdParams { method: FdMethod::Forward, epsilon };
        assert_err!(
            linearize::linearize(&pendulum, &x, &u, &fd, &zero),
            CoreError::InvalidParameter { .. }
        );
    }
    // Empty trajectory.
    assert_err!(linearize::linearize(&pendulum, &[], &[], &fd, &zero), CoreError::Empty { .. });
    // A simulator blow-up names the first bad time step, for any thread count.
    let exploding = Exploding { bad_t: 3 };
    assert_err!(
        linearize::linearize(&exploding, &x, &u, &fd, &zero),
        CoreError::Dynamics { t: 3, .. }
    );
    // A cost of the wrong dimension.
    let cost =
        QuadCost::new(random_spd(3, 5, 0.1), random_spd(1, 6, 0.1), random_spd(3, 7, 0.1), 5);
    assert_err!(linearize::expand_cost(&cost, &x, &u), CoreError::DimensionMismatch { .. });
}

#[test]
fn fd_params_serde_rejects_unknown_fields_and_defaults_missing_ones() {
    let parsed: FdParams = serde_json::from_str(r#"{"method":"forward"}"#).expect("parses");
    assert_eq!(parsed.method, FdMethod::Forward);
    assert_eq!(parsed.epsilon, FdParams::default().epsilon);
    assert!(serde_json::from_str::<FdParams>(r#"{"epsilon":1e-6,"eps":1}"#).is_err());
}
