//! iLQG: pendulum swing-up convergence with a monotone cost, exactness on a linear-quadratic
//! problem, and typed errors (bad input, Q_uu indefinite after the maximum regularization).

use cgps_core::CoreError;
use cgps_core::ilqg::{self, IlqgParams};
use cgps_testkit::assert_err;
use cgps_testkit::costs::{QuadCost, SwingUpCost};
use cgps_testkit::random::{random_linear_system, random_spd};
use cgps_testkit::reference::lqr;
use cgps_testkit::systems::{Exploding, LinearSystem, Pendulum};
use nalgebra::{DMatrix, DVector};

#[test]
fn pendulum_swing_up_converges_with_non_increasing_cost() {
    let horizon = 100;
    for analytic in [false, true] {
        let pendulum = Pendulum { analytic, ..Pendulum::default() };
        let cost = SwingUpCost { horizon, r: 0.01, w: 0.1, w_final: 100.0 };
        let x0 = DVector::from_vec(vec![0.0, 0.0]);
        let u_init = vec![DVector::zeros(1); horizon];
        let sol = ilqg::optimize(&pendulum, &cost, &x0, &u_init, &IlqgParams::default())
            .expect("iLQG runs");
        assert!(sol.converged, "not converged after {} iterations", sol.iterations);
        assert!(sol.cost_history.len() >= 3, "a swing-up needs several accepted steps");
        for pair in sol.cost_history.windows(2) {
            assert!(pair[1] < pair[0], "cost increased: {} -> {}", pair[0], pair[1]);
        }
        assert_eq!(sol.cost, *sol.cost_history.last().expect("history"));
        let last = &sol.x[horizon - 1];
        assert!((last[0] - std::f64::consts::PI).abs() < 0.05, "final angle {}", last[0]);
        assert!(last[1].abs() < 0.2, "final velocity {}", last[1]);
        assert!(sol.cost < 0.05 * sol.cost_history[0]);
        // The returned trajectory is a rollout of the returned actions.
        let (x, _) =
            cgps_core::sampling::rollout(&pendulum, &x0, horizon, &mut |t, _| sol.u[t].clone())
                .expect("rollout");
        assert_eq!(x, sol.x);
        assert_eq!(sol.big_k.len(), horizon);
        assert_eq!(sol.big_k[0].shape(), (1, 2));
    }
}

#[test]
fn linear_quadratic_problem_is_solved_in_one_step() {
    let (n, m, horizon) = (4, 2, 30);
    let sys = random_linear_system(n, m, 3, 0.0);
    let cost =
        QuadCost::new(random_spd(n, 5, 0.1), random_spd(m, 6, 0.5), random_spd(n, 7, 1.0), horizon);
    let x0 = DVector::from_vec(vec![1.0, -2.0, 0.5, 3.0]);
    let u_init: Vec<_> = (0..horizon).map(|t| DVector::from_element(m, (t as f64).sin())).collect();
    let sol = ilqg::optimize(&sys, &cost, &x0, &u_init, &IlqgParams::default()).expect("iLQG runs");
    assert!(sol.converged);
    assert!(sol.cost_history.len() <= 3, "took {} steps", sol.cost_history.len());
    let optimal = lqr(&sys, &cost, horizon).cost(&x0);
    assert!((sol.cost - optimal).abs() < 1e-8 * optimal, "{} vs LQR {}", sol.cost, optimal);
}

#[test]
fn indefinite_quu_after_max_regularization_names_the_time_step() {
    let horizon = 8;
    let sys =
        LinearSystem::new(DMatrix::identity(2, 2), DMatrix::from_row_slice(2, 1, &[0.0, 1.0]));
    let mut cost = QuadCost::new(
        DMatrix::identity(2, 2),
        DMatrix::identity(1, 1),
        DMatrix::identity(2, 2),
        horizon,
    );
    cost.r_override = Some((3, DMatrix::from_element(1, 1, -1e8)));
    let params = IlqgParams { damping_max: 1e4, ..IlqgParams::default() };
    let x0 = DVector::from_vec(vec![1.0, 0.0]);
    let result = ilqg::optimize(&sys, &cost, &x0, &vec![DVector::zeros(1); horizon], &params);
    assert_err!(result, CoreError::IndefiniteQuu { t: 3, .. });
}

#[test]
fn bad_inputs_are_typed_errors() {
    let pendulum = Pendulum::default();
    let cost = SwingUpCost { horizon: 10, r: 0.01, w: 0.1, w_final: 100.0 };
    let x0 = DVector::zeros(2);
    let u = vec![DVector::zeros(1); 10];
    let p = IlqgParams::default();
    assert_err!(
        ilqg::optimize(&pendulum, &cost, &DVector::zeros(3), &u, &p),
        CoreError::DimensionMismatch { .. }
    );
    assert_err!(
        ilqg::optimize(&pendulum, &cost, &DVector::from_element(2, f64::NAN), &u, &p),
        CoreError::NonFinite { .. }
    );
    let mut bad_u = u.clone();
    bad_u[4] = DVector::zeros(2);
    assert_err!(
        ilqg::optimize(&pendulum, &cost, &x0, &bad_u, &p),
        CoreError::DimensionMismatch { .. }
    );
    bad_u[4] = DVector::from_element(1, f64::INFINITY);
    assert_err!(ilqg::optimize(&pendulum, &cost, &x0, &bad_u, &p), CoreError::NonFinite { .. });
    assert_err!(ilqg::optimize(&pendulum, &cost, &x0, &[], &p), CoreError::Empty { .. });
    let wrong_cost = QuadCost::new(
        DMatrix::identity(3, 3),
        DMatrix::identity(1, 1),
        DMatrix::identity(3, 3),
        10,
    );
    assert_err!(
        ilqg::optimize(&pendulum, &wrong_cost, &x0, &u, &p),
        CoreError::DimensionMismatch { .. }
    );
    for bad in [
        IlqgParams { max_iterations: 0, ..p.clone() },
        IlqgParams { damping_factor: 1.0, ..p.clone() },
        IlqgParams { alphas: vec![], ..p.clone() },
        IlqgParams { alphas: vec![1.0, 1.5], ..p.clone() },
        IlqgParams { damping_init: f64::NAN, ..p.clone() },
        IlqgParams { tolerance: -1.0, ..p.clone() },
    ] {
        assert_err!(
            ilqg::optimize(&pendulum, &cost, &x0, &u, &bad),
            CoreError::InvalidParameter { .. }
        );
    }
    // A simulator that blows up during the initial rollout.
    let exploding = Exploding { bad_t: 2 };
    assert_err!(ilqg::optimize(&exploding, &cost, &x0, &u, &p), CoreError::Dynamics { t: 2, .. });
}

#[test]
fn params_serde_round_trip_and_reject_unknown_fields() {
    let p = IlqgParams::default();
    let text = serde_json::to_string(&p).expect("serializes");
    let back: IlqgParams = serde_json::from_str(&text).expect("parses");
    assert_eq!(back, p);
    assert!(serde_json::from_str::<IlqgParams>(r#"{"max_iteration": 3}"#).is_err());
}
