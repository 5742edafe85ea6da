//! `FitParams::step_weights = "equal"`: every (condition, t) group weighs A_g⁻¹ / (tr A_g⁻¹ / m)
//! with λ_g = 1, so that no group dominates the mean fit by the size of λ_g or A_g⁻¹.

use cgps_core::fit::{FitData, FitGroup, FitParams, StepWeights, fit_loss};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use nalgebra::DMatrix;

fn data() -> FitData {
    // Group 0: large λ and a tight A (large A⁻¹); group 1: small λ and a broad A.
    let groups = vec![
        FitGroup { lambda: 5.0, a_inv: DMatrix::from_row_slice(2, 2, &[100.0, 20.0, 20.0, 400.0]) },
        FitGroup { lambda: 0.1, a_inv: DMatrix::from_row_slice(2, 2, &[0.5, 0.0, 0.0, 1.5]) },
    ];
    let states = DMatrix::from_row_slice(
        4,
        3,
        &[
            0.1, 0.2, 0.3, //
            -0.4, 0.5, 0.1, //
            0.9, -0.3, 0.2, //
            0.0, 0.7, -0.6,
        ],
    );
    let targets = DMatrix::from_row_slice(4, 2, &[1.0, -2.0, 0.5, 0.3, -1.5, 2.5, 3.0, 0.1]);
    FitData::new(states, targets, vec![0, 0, 1, 1], groups).expect("data")
}

#[test]
fn equal_step_weights_normalize_every_group_to_mean_diagonal_one() {
    let paper = data();
    let equal = paper.with_equal_step_weights().expect("reweighted");
    assert_eq!(equal.states(), paper.states());
    assert_eq!(equal.targets(), paper.targets());
    assert_eq!(equal.group_of_sample(), paper.group_of_sample());
    let expected = [
        DMatrix::from_row_slice(2, 2, &[0.4, 0.08, 0.08, 1.6]),
        DMatrix::from_row_slice(2, 2, &[0.5, 0.0, 0.0, 1.5]),
    ];
    for (g, (group, want)) in equal.groups().iter().zip(&expected).enumerate() {
        assert_eq!(group.lambda, 1.0, "group {g}");
        assert!((&group.a_inv - want).amax() < 1e-12, "group {g}: {}", group.a_inv);
    }
}

#[test]
fn equal_step_weights_change_the_loss_to_the_per_step_average() {
    let config = PolicyConfig { hidden: vec![4], ..PolicyConfig::default() };
    let mut rng = stream(7, 0, 0, StreamPurpose::Baseline);
    let policy = GaussianMlpPolicy::new(&config, 3, 2, vec![0, 1, 2], &mut rng).expect("policy");
    let paper = data();
    let equal = paper.with_equal_step_weights().expect("reweighted");
    let means = policy.mean_batch(paper.states());
    // L = (1/N) Σ_i ½ λ_g rᵢᵀ W_g rᵢ with r = y − μπ(x), for the given weights.
    let by_hand = |d: &FitData| {
        let mut total = 0.0;
        for i in 0..4 {
            let g = &d.groups()[d.group_of_sample()[i]];
            let r = (d.targets().row(i) - means.row(i)).transpose();
            total += 0.5 * g.lambda * (r.transpose() * &g.a_inv * &r)[(0, 0)];
        }
        total / 4.0
    };
    let loss_paper = fit_loss(&policy, &paper, 0.0).expect("loss");
    let loss_equal = fit_loss(&policy, &equal, 0.0).expect("loss");
    assert!((loss_paper - by_hand(&paper)).abs() < 1e-9 * loss_paper);
    assert!((loss_equal - by_hand(&equal)).abs() < 1e-9 * loss_equal);
    assert!(loss_paper > 10.0 * loss_equal, "the tight group dominated: {loss_paper} {loss_equal}");
}

#[test]
fn step_weights_parse_and_default_to_the_paper() {
    assert_eq!(FitParams::default().step_weights, StepWeights::Paper);
    let p: FitParams = serde_json::from_str(r#"{"step_weights": "equal"}"#).expect("parses");
    assert_eq!(p.step_weights, StepWeights::Equal);
    assert!(serde_json::from_str::<FitParams>(r#"{"step_weights": "equals"}"#).is_err());
    assert!(serde_json::from_str::<FitParams>(r#"{"step_weight": "equal"}"#).is_err());
}
