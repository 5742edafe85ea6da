//! The dual step λ_t ← max(0, λ_t + η·KL_t) on hand-computed cases, the clamp, the adaptive
//! η, statistics, and the cost-scale schedule.

use cgps_core::CoreError;
use cgps_core::duals::{AdaptiveEta, DualParams, Duals, LambdaStats};
use cgps_core::schedule::CostSchedule;

fn params(eta: f64) -> DualParams {
    DualParams { initial_lambda: 0.5, eta, adaptive_eta: None, max_lambda: 10.0 }
}

#[test]
fn dual_step_matches_hand_computed_values_with_clipping_and_clamp() {
    let p = params(2.0);
    let mut duals = Duals::new(2, 4, &p).expect("duals");
    assert_eq!(duals.lambda(0), &[0.5; 4]);
    // 0.5 + 2·0.25 = 1; 0.5 + 2·(−1) = −1.5 → 0 (a slightly negative estimate);
    // 0.5 + 2·10 = 20.5 → 10 (clamp); 0.5 + 0 = 0.5.
    duals.update(0, &[0.25, -1.0, 10.0, 0.0], &p).expect("update");
    assert_eq!(duals.lambda(0), &[1.0, 0.0, 10.0, 0.5]);
    assert_eq!(duals.lambda(1), &[0.5; 4], "other conditions are untouched");
    // From 0 the step is η·KL again: 0 + 2·0.75 = 1.5.
    duals.update(0, &[0.0, 0.75, 0.0, 0.0], &p).expect("update");
    assert_eq!(duals.lambda(0), &[1.0, 1.5, 10.0, 0.5]);
    let stats = duals.stats();
    assert_eq!(
        stats,
        LambdaStats { min: 0.5, mean: (1.0 + 1.5 + 10.0 + 0.5 + 4.0 * 0.5) / 8.0, max: 10.0 }
    );
    assert_eq!(duals.lambda(5), &[] as &[f64]);
}

#[test]
fn adaptive_eta_grows_while_the_kl_does_not_fall_and_shrinks_when_it_does() {
    let adaptive = AdaptiveEta { increase: 2.0, decrease: 0.5, min_eta: 0.1, max_eta: 3.0 };
    let p =
        DualParams { initial_lambda: 0.0, eta: 1.0, adaptive_eta: Some(adaptive), max_lambda: 1e6 };
    let mut duals = Duals::new(1, 2, &p).expect("duals");
    duals.update(0, &[1.0, 1.0], &p).expect("update"); // first step: η = 1
    assert_eq!(duals.lambda(0), &[1.0, 1.0]);
    duals.update(0, &[1.0, 1.0], &p).expect("update"); // no decrease: η = 2
    assert_eq!(duals.eta(0), Some(2.0));
    assert_eq!(duals.lambda(0), &[3.0, 3.0]);
    duals.update(0, &[2.0, 2.0], &p).expect("update"); // increase: η = 4 → clamped to 3
    assert_eq!(duals.eta(0), Some(3.0));
    assert_eq!(duals.lambda(0), &[9.0, 9.0]);
    duals.update(0, &[0.5, 0.5], &p).expect("update"); // decrease: η = 1.5
    assert_eq!(duals.eta(0), Some(1.5));
    assert_eq!(duals.lambda(0), &[9.75, 9.75]);
}

#[test]
fn duals_reject_bad_input_and_survive_serde() {
    let p = params(1.0);
    assert!(matches!(Duals::new(0, 3, &p), Err(CoreError::Empty { .. })));
    assert!(matches!(Duals::new(2, 0, &p), Err(CoreError::Empty { .. })));
    for bad in [
        DualParams { eta: -1.0, ..params(1.0) },
        DualParams { initial_lambda: f64::NAN, ..params(1.0) },
        DualParams { initial_lambda: 20.0, ..params(1.0) },
        DualParams {
            adaptive_eta: Some(AdaptiveEta { increase: 0.5, ..AdaptiveEta::default() }),
            ..params(1.0)
        },
        DualParams {
            adaptive_eta: Some(AdaptiveEta { decrease: 0.0, ..AdaptiveEta::default() }),
            ..params(1.0)
        },
        DualParams {
            adaptive_eta: Some(AdaptiveEta {
                min_eta: 5.0,
                max_eta: 1.0,
                ..AdaptiveEta::default()
            }),
            ..params(1.0)
        },
    ] {
        assert!(matches!(bad.validate(), Err(CoreError::InvalidParameter { .. })), "{bad:?}");
    }
    let mut duals = Duals::new(2, 3, &p).expect("duals");
    let before = duals.clone();
    assert!(matches!(duals.update(2, &[0.0; 3], &p), Err(CoreError::InvalidParameter { .. })));
    assert!(matches!(duals.update(0, &[0.0; 2], &p), Err(CoreError::DimensionMismatch { .. })));
    assert!(matches!(duals.update(0, &[0.0, f64::NAN, 0.0], &p), Err(CoreError::NonFinite { .. })));
    assert_eq!(duals, before, "failed updates change nothing");

    duals.update(1, &[0.1, 0.2, 0.3], &p).expect("update");
    let json = serde_json::to_string(&duals).expect("serialize");
    let back: Duals = serde_json::from_str(&json).expect("deserialize");
    assert_eq!(back, duals);
    let negative = json.replacen("0.5", "-0.5", 1);
    assert!(serde_json::from_str::<Duals>(&negative).is_err());
    assert!(serde_json::from_str::<DualParams>(r#"{"etaa": 1.0}"#).is_err());
    let parsed: DualParams =
        serde_json::from_str(r#"{"adaptive_eta": {"increase": 3.0}}"#).expect("params");
    assert_eq!(parsed.adaptive_eta.map(|a| a.increase), Some(3.0));
}

#[test]
fn cost_schedule_rises_geometrically_then_stays() {
    let s = CostSchedule::default();
    assert_eq!((s.initial_scale, s.factor, s.ramp_iterations), (1.0, 10.0, 50));
    assert_eq!(s.scale(0), 1.0);
    assert!((s.scale(25) - 10f64.sqrt()).abs() < 1e-14, "geometric midpoint: {}", s.scale(25));
    assert!((s.scale(50) - 10.0).abs() < 1e-14);
    assert!((s.scale(10_000) - 10.0).abs() < 1e-14);
    // Equal ratios between equal steps.
    let r1 = s.scale(11) / s.scale(10);
    let r2 = s.scale(41) / s.scale(40);
    assert!((r1 - r2).abs() < 1e-14 && (r1 - 10f64.powf(1.0 / 50.0)).abs() < 1e-14);

    let custom = CostSchedule { initial_scale: 2.0, factor: 0.25, ramp_iterations: 4 };
    assert_eq!(custom.scale(0), 2.0);
    assert!((custom.scale(2) - 1.0).abs() < 1e-15);
    assert!((custom.scale(9) - 0.5).abs() < 1e-15);
    let immediate = CostSchedule { ramp_iterations: 0, ..CostSchedule::default() };
    assert_eq!(immediate.scale(0), 10.0);

    assert!(CostSchedule { factor: 0.0, ..s }.validate().is_err());
    assert!(CostSchedule { initial_scale: f64::INFINITY, ..s }.validate().is_err());
    assert!(s.validate().is_ok());
    assert!(serde_json::from_str::<CostSchedule>(r#"{"ramp": 5}"#).is_err());
}
