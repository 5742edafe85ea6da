//! A line-search candidate is stopped once its cost so far exceeds the merit to beat, when the
//! cost is non-negative; every decision, and so the result, is the one of whole rollouts.

use cgps_core::rng::{self, StreamPurpose};
use cgps_core::trajopt::{self, TrajOptParams};
use cgps_core::{Cost, CostDerivatives};
use cgps_testkit::costs::QuadCost;
use cgps_testkit::systems::Stiff;
use cgps_testkit::trajectories::open_loop_q;
use nalgebra::{DMatrix, DVector};

/// The same cost, declared non-negative (it is: ½x² + ½u²).
struct NonNegative(QuadCost);

impl Cost for NonNegative {
    fn state_dim(&self) -> usize {
        self.0.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        self.0.value(t, x, u)
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        self.0.derivatives(t, x, u)
    }
    fn non_negative(&self) -> bool {
        true
    }
}

#[test]
fn stopping_rejected_candidates_early_changes_no_decision() {
    let dynamics = Stiff { c: 1e8 };
    let quad =
        || QuadCost::new(DMatrix::zeros(1, 1), DMatrix::identity(1, 1), DMatrix::identity(1, 1), 3);
    let x0 = DVector::from_element(1, 1.0);
    let cov0 = DMatrix::identity(1, 1) * 1e-6;
    let u = vec![DVector::zeros(1); 3];
    let q = open_loop_q(&dynamics, &x0, &u, &cov0, 1.0);
    let run = |cost: &dyn Cost| {
        let mut rng = rng::stream(1, 0, 0, StreamPurpose::TrajectorySamples);
        let params = TrajOptParams::default();
        trajopt::optimize_iteration(&q, &dynamics, cost, None, &[], &params, &mut rng)
            .expect("iteration")
    };
    let (whole, whole_report) = run(&quad());
    let (early, early_report) = run(&NonNegative(quad()));
    assert_eq!(whole_report.counts.line_search_rejected_early, 0);
    assert!(early_report.counts.line_search_rejected_early > 0, "{:?}", early_report.counts);
    assert!(
        early_report.counts.line_search_rollout_steps
            < whole_report.counts.line_search_rollout_steps,
        "{:?} vs {:?}",
        early_report.counts,
        whole_report.counts
    );
    assert!(early_report.alpha > 0.0, "a step is accepted in the end");
    assert_eq!(early_report.alpha, whole_report.alpha);
    assert_eq!(early_report.line_search_trials, whole_report.line_search_trials);
    assert_eq!(early_report.merit_after, whole_report.merit_after);
    assert_eq!(early, whole, "the same distribution, bit for bit");
}
