//! Bad training sets and options give typed errors, never a panic.

use cgps_core::CoreError;
use cgps_core::fit::{FitData, FitGroup, FitParams, fit_policy};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use nalgebra::DMatrix;

fn group() -> FitGroup {
    FitGroup { lambda: 1.0, a_inv: DMatrix::identity(2, 2) }
}

fn good() -> (DMatrix<f64>, DMatrix<f64>, Vec<usize>, Vec<FitGroup>) {
    (
        DMatrix::from_element(4, 3, 0.5),
        DMatrix::from_element(4, 2, 1.0),
        vec![0, 0, 1, 1],
        vec![group(), group()],
    )
}

#[test]
fn fit_data_rejects_empty_mismatched_and_non_finite_input() {
    let (s, t, g, groups) = good();
    assert!(FitData::new(s.clone(), t.clone(), g.clone(), groups.clone()).is_ok());

    let empty = FitData::new(DMatrix::zeros(0, 3), DMatrix::zeros(0, 2), vec![], groups.clone());
    assert!(matches!(empty, Err(CoreError::Empty { .. })), "{empty:?}");
    let no_groups = FitData::new(s.clone(), t.clone(), g.clone(), vec![]);
    assert!(matches!(no_groups, Err(CoreError::Empty { .. })), "{no_groups:?}");

    let rows = FitData::new(s.clone(), DMatrix::zeros(3, 2), g.clone(), groups.clone());
    assert!(matches!(rows, Err(CoreError::DimensionMismatch { .. })), "{rows:?}");
    let labels = FitData::new(s.clone(), t.clone(), vec![0, 1], groups.clone());
    assert!(matches!(labels, Err(CoreError::DimensionMismatch { .. })), "{labels:?}");
    let missing = FitData::new(s.clone(), t.clone(), vec![0, 0, 1, 2], groups.clone());
    assert!(matches!(missing, Err(CoreError::InvalidParameter { .. })), "{missing:?}");
    let a_shape = vec![group(), FitGroup { lambda: 1.0, a_inv: DMatrix::identity(3, 3) }];
    let shape = FitData::new(s.clone(), t.clone(), g.clone(), a_shape);
    assert!(matches!(shape, Err(CoreError::DimensionMismatch { .. })), "{shape:?}");

    let mut nan_target = t.clone();
    nan_target[(2, 1)] = f64::NAN;
    let nan = FitData::new(s.clone(), nan_target, g.clone(), groups.clone());
    assert!(matches!(nan, Err(CoreError::NonFinite { .. })), "{nan:?}");
    let mut inf_state = s.clone();
    inf_state[(0, 0)] = f64::INFINITY;
    let inf = FitData::new(inf_state, t.clone(), g.clone(), groups.clone());
    assert!(matches!(inf, Err(CoreError::NonFinite { .. })), "{inf:?}");

    let negative = vec![group(), FitGroup { lambda: -1.0, ..group() }];
    let neg = FitData::new(s.clone(), t.clone(), g.clone(), negative);
    assert!(matches!(neg, Err(CoreError::InvalidParameter { .. })), "{neg:?}");
    let indefinite = vec![
        group(),
        FitGroup { lambda: 1.0, a_inv: DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]) },
    ];
    let indef = FitData::new(s, t, g, indefinite);
    assert!(matches!(indef, Err(CoreError::NotPositiveDefinite { t: 1, .. })), "{indef:?}");
}

#[test]
fn fit_rejects_a_policy_of_other_dimensions_and_bad_options() {
    let (s, t, g, groups) = good();
    let data = FitData::new(s, t, g, groups).expect("data");
    let mut rng = stream(0, 0, 0, StreamPurpose::PolicyInit);
    let mut wrong = GaussianMlpPolicy::new(&PolicyConfig::default(), 4, 2, vec![0, 1], &mut rng)
        .expect("policy");
    let before = wrong.clone();
    let err = fit_policy(&mut wrong, &data, &FitParams::default());
    assert!(matches!(err, Err(CoreError::DimensionMismatch { .. })), "{err:?}");
    assert_eq!(wrong, before, "a failed fit leaves the policy unchanged");

    let mut right = GaussianMlpPolicy::new(&PolicyConfig::default(), 3, 2, vec![0, 2], &mut rng)
        .expect("policy");
    for bad in [
        FitParams { l2: -1.0, ..FitParams::default() },
        FitParams { tolerance: f64::NAN, ..FitParams::default() },
        FitParams { lbfgs_memory: 0, ..FitParams::default() },
    ] {
        let err = fit_policy(&mut right, &data, &bad);
        assert!(matches!(err, Err(CoreError::InvalidParameter { .. })), "{err:?}");
    }
    assert!(fit_policy(&mut right, &data, &FitParams::default()).is_ok());
}

#[test]
fn fit_params_reject_unknown_fields() {
    let ok: FitParams = serde_json::from_str(r#"{"max_iterations": 5, "l2": 0.0}"#).expect("parse");
    assert_eq!(ok.max_iterations, 5);
    assert!(ok.warm_start, "defaults fill the rest");
    assert!(serde_json::from_str::<FitParams>(r#"{"max_iteration": 5}"#).is_err());
}
