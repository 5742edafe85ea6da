//! Which finite-difference formula Algorithm 2 can use on the robots.
//!
//! Along a walking gait (the demonstration, contacts starting and ending) and a swimming one
//! (iLQG from rest), each knot's Jacobian [f_x f_u] by forward differences (ε = 1e-7) and by
//! central differences (ε = 1e-5) is compared with a reference: Richardson's extrapolation
//! (4 D(h/2) − D(h)) / 3 of central differences at h = 1e-4, whose error on a smooth step is
//! O(h⁴). Then one iteration of Algorithm 2 runs from the same q(τ) with each formula, and
//! the results are compared.
//!
//! The verdicts, which the defaults follow (docs/perf/sim.md has the figures): on the swimmer,
//! whose dynamics are smooth, both formulas match the reference closely and give the same
//! Algorithm 2 step. On the walker, contacts make a tenth of the knots disagree with any
//! reference, away from them forward differences are far less accurate than central ones,
//! and across a contact event their quotients give feedback gains far outside the central
//! ones; Algorithm 2's step depends on the formula, so central differences stay the default.

use cgps_core::linearize::{FdMethod, FdParams, linearize};
use cgps_core::rng::{StreamPurpose, stream};
use cgps_core::trajopt::{TrajOptParams, max_entropy_distribution, optimize_iteration};
use cgps_core::{Dynamics, LinearDynamics, Problem, Split, trajectory_cost};
use cgps_sim::TaskSpec;
use cgps_sim::demo::demo_rollout;
use nalgebra::{DMatrix, DVector};

fn linearized(
    d: &dyn Dynamics,
    x: &[DVector<f64>],
    u: &[DVector<f64>],
    method: FdMethod,
    epsilon: f64,
) -> LinearDynamics {
    let n = d.state_dim();
    linearize(d, x, u, &FdParams { method, epsilon }, &DMatrix::zeros(n, n)).expect("linearize")
}

/// [f_x f_u] of every knot.
fn jacobians(lin: &LinearDynamics) -> Vec<DMatrix<f64>> {
    lin.f_x()
        .iter()
        .zip(lin.f_u())
        .map(|(f_x, f_u)| {
            let (n, m) = (f_x.ncols(), f_u.ncols());
            let mut j = DMatrix::zeros(n, n + m);
            j.columns_mut(0, n).copy_from(f_x);
            j.columns_mut(n, m).copy_from(f_u);
            j
        })
        .collect()
}

/// ‖J − J_ref‖_F / ‖J_ref‖_F at every knot, sorted.
fn errors(j: &[DMatrix<f64>], reference: &[DMatrix<f64>]) -> Vec<f64> {
    let mut e: Vec<f64> = j.iter().zip(reference).map(|(a, r)| (a - r).norm() / r.norm()).collect();
    e.sort_by(f64::total_cmp);
    e
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

struct Comparison {
    forward: Vec<f64>,
    central: Vec<f64>,
}

fn compare(d: &dyn Dynamics, x: &[DVector<f64>], u: &[DVector<f64>], what: &str) -> Comparison {
    let coarse = jacobians(&linearized(d, x, u, FdMethod::Central, 1e-4));
    let fine = jacobians(&linearized(d, x, u, FdMethod::Central, 5e-5));
    let reference: Vec<_> = coarse.iter().zip(&fine).map(|(c, f)| (f * 4.0 - c) / 3.0).collect();
    let forward = errors(&jacobians(&linearized(d, x, u, FdMethod::Forward, 1e-7)), &reference);
    let central = errors(&jacobians(&linearized(d, x, u, FdMethod::Central, 1e-5)), &reference);
    for (name, e) in [("forward 1e-7", &forward), ("central 1e-5", &central)] {
        eprintln!(
            "{what}, {name}: relative error median {:.2e}, 90% {:.2e}, 99% {:.2e}, max {:.2e} over {} knots",
            quantile(e, 0.5),
            quantile(e, 0.9),
            quantile(e, 0.99),
            quantile(e, 1.0),
            e.len()
        );
    }
    Comparison { forward, central }
}

/// One iteration of Algorithm 2 (λ = 0) from q with each formula: the nominal's cost before,
/// after with forward and with central differences, and the largest change of a feedback gain
/// K_t between the two relative to the largest gain.
fn algorithm2(
    task: &cgps_sim::Task,
    x: &[DVector<f64>],
    u: &[DVector<f64>],
    what: &str,
) -> (f64, f64, f64, f64) {
    let c = task.condition(Split::Train, 0);
    let central = TrajOptParams::default();
    let q = max_entropy_distribution(c.dynamics, c.cost, c.initial, x, u, &central)
        .expect("q from the gait");
    let run = |method: FdMethod, epsilon: f64| {
        let params = TrajOptParams { fd: FdParams { method, epsilon }, ..central.clone() };
        let mut rng = stream(1, 0, 0, StreamPurpose::TrajectorySamples);
        let (q_new, report) =
            optimize_iteration(&q, c.dynamics, c.cost, None, &[], &params, &mut rng)
                .expect("Algorithm 2");
        (q_new, report)
    };
    let (q_f, r_f) = run(FdMethod::Forward, 1e-7);
    let (q_c, r_c) = run(FdMethod::Central, 1e-5);
    let cost = |q: &cgps_core::trajectory::TrajectoryDistribution| {
        trajectory_cost(c.cost, q.x_hat(), q.u_hat())
    };
    let (before, after_f, after_c) = (cost(&q), cost(&q_f), cost(&q_c));
    let largest = q_c.big_k().iter().map(|k| k.amax()).fold(0.0, f64::max);
    let gains =
        q_f.big_k().iter().zip(q_c.big_k()).map(|(a, b)| (a - b).amax()).fold(0.0, f64::max)
            / largest;
    eprintln!(
        "{what}, Algorithm 2: nominal cost {before:.6} -> forward {after_f:.6} (alpha {}), central {after_c:.6} (alpha {}); gains differ by {gains:.2e} of the largest",
        r_f.alpha, r_c.alpha
    );
    (before, after_f, after_c, gains)
}

#[test]
fn walker_forward_and_central_differences_against_richardson() {
    let task = TaskSpec::walker_default().build().expect("walker");
    let demo = demo_rollout(&task, Split::Train, 0, 300).expect("demo");
    let d = task.dynamics(Split::Train, 0).expect("dynamics");
    let cmp = compare(d, &demo.x, &demo.u, "walker");
    let (before, after_f, after_c, gains) = algorithm2(&task, &demo.x, &demo.u, "walker");
    // Away from contact events (the median knot) central differences are far closer to the
    // reference than forward ones.
    let (forward, central) = (quantile(&cmp.forward, 0.5), quantile(&cmp.central, 0.5));
    assert!(central < 1e-5, "central median error {central:e}");
    assert!(forward > 10.0 * central, "forward {forward:e} vs central {central:e}");
    // Both steps improve the cost, and they differ: the formula changes the iteration's
    // result on the walker.
    assert!(after_f < before && after_c < before, "{before} -> {after_f}, {after_c}");
    assert!((after_f - after_c).abs() > 1e-3 * before, "{after_f} vs {after_c}");
    // Forward quotients across a contact event, which central differences' jump test catches
    // (`FdMethod::Central`), give feedback gains far outside the central ones.
    assert!(gains > 1.0, "gains differ by {gains:e} of the largest");
}

#[test]
fn swimmer_forward_and_central_differences_against_richardson() {
    let task = TaskSpec::swimmer_default().build().expect("swimmer");
    let init = task.initial_trajectory(0).expect("iLQG");
    let d = task.dynamics(Split::Train, 0).expect("dynamics");
    let cmp = compare(d, &init.solution.x, &init.solution.u, "swimmer");
    let (before, after_f, after_c, gains) =
        algorithm2(&task, &init.solution.x, &init.solution.u, "swimmer");
    let (forward, central) = (quantile(&cmp.forward, 0.9), quantile(&cmp.central, 0.9));
    assert!(forward < 1e-6, "forward 90% error {forward:e}");
    assert!(central < 1e-8, "central 90% error {central:e}");
    // The formula does not change Algorithm 2's result: the same step (the iLQG solution is
    // a minimum, so neither moves it) and the same feedback gains to 1e-3 of the largest.
    assert!((after_f - after_c).abs() <= 1e-6 * before.abs(), "{after_f} vs {after_c}");
    assert!(gains < 1e-3, "gains differ by {gains:e} of the largest");
}
