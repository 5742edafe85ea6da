//! q's tube (`[cgps.tube]`): which samples stay in the policy fit and the KL estimates,
//! checked on hand-computed distances, and its effect on a CGPS run.

use cgps_core::cgps::methods::tube::{TubeParams, in_tube};
use cgps_core::cgps::{Cgps, CgpsConfig, run_in_process};
use cgps_core::error::CoreError;
use cgps_core::sampling::SampleSource;
use cgps_core::trajectory::{InitialState, TrajectoryDistribution, TrajectoryParts};
use cgps_testkit::point_mass::{PointMassTask, initial_trajectories};
use nalgebra::{DMatrix, DVector, dvector};

/// n = 2, m = 1, T = 3; x̂_t = (t, 0) and S_t = diag(1, 4) at every step.
fn q() -> TrajectoryDistribution {
    let s = DMatrix::from_diagonal(&dvector![1.0, 4.0]);
    TrajectoryDistribution::new(TrajectoryParts {
        x_hat: (0..3).map(|t| dvector![t as f64, 0.0]).collect(),
        u_hat: vec![dvector![0.0]; 3],
        big_k: vec![DMatrix::zeros(1, 2); 3],
        a_cov: vec![DMatrix::identity(1, 1); 3],
        s_cov: vec![s.clone(); 3],
        initial: InitialState::new(dvector![0.0, 0.0], s).expect("initial"),
    })
    .expect("q")
}

/// Three samples per step, given as deviations from x̂_t.
fn samples(deviations: [[(f64, f64); 3]; 3]) -> Vec<DMatrix<f64>> {
    deviations
        .iter()
        .enumerate()
        .map(|(t, step)| {
            DMatrix::from_fn(2, 3, |r, c| {
                let (a, b) = step[c];
                if r == 0 { t as f64 + a } else { b }
            })
        })
        .collect()
}

/// r = 1 and a negligible floor: a sample at x̂_t + (a, b) is inside while |a| ≤ 1 and |b| ≤ 2.
fn params() -> TubeParams {
    TubeParams { radius: 1.0, std_floor: 1e-9 }
}

fn columns(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.column_iter().map(|c| c.iter().copied().collect()).collect()
}

#[test]
fn rollouts_are_cut_where_they_leave_the_tube_and_marginals_are_tested_per_step() {
    // Rollout 2 leaves at t = 0 (|a| = 2), and rollout 1 at t = 1 (|b| = 2.24 > 2, although
    // a² + b²/4 = 2.25 is close to its value at t = 0); back inside at t = 2, both stay cut.
    let xs = samples([
        [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)],
        [(1.0, 1.0), (1.0, 5f64.sqrt()), (0.0, 4.0)],
        [(0.0, 0.0), (0.0, 0.0), (0.0, 0.0)],
    ]);
    let q = q();
    let (kept, count) = in_tube(&q, &xs, SampleSource::Rollouts, &params()).expect("tube");
    assert_eq!(count, 4);
    assert_eq!(columns(&kept[0]), vec![vec![0.0, 0.0], vec![1.0, 0.0]]);
    assert_eq!(columns(&kept[1]), vec![vec![2.0, 1.0]]);
    assert_eq!(columns(&kept[2]), vec![vec![2.0, 0.0]]);

    let (kept, count) = in_tube(&q, &xs, SampleSource::Marginals, &params()).expect("tube");
    assert_eq!(count, 6);
    assert_eq!(columns(&kept[0]), vec![vec![0.0, 0.0], vec![1.0, 0.0]]);
    assert_eq!(columns(&kept[1]), vec![vec![2.0, 1.0]]);
    assert_eq!(columns(&kept[2]), vec![vec![2.0, 0.0], vec![2.0, 0.0], vec![2.0, 0.0]]);
}

#[test]
fn a_step_with_no_sample_left_keeps_the_nominal_and_the_floor_bounds_a_held_entry() {
    let q = q();
    let far = samples([[(5.0, 0.0); 3]; 3]);
    let (kept, count) = in_tube(&q, &far, SampleSource::Rollouts, &params()).expect("tube");
    assert_eq!(count, 0);
    for (t, k) in kept.iter().enumerate() {
        assert_eq!(columns(k), vec![vec![t as f64, 0.0]], "t = {t}");
    }

    // An entry q holds exactly: S_t = 0. With s = 0.5 and r = 1 a deviation of 0.45 stays and
    // 0.55 leaves.
    let mut parts: TrajectoryParts = q.into_parts();
    parts.s_cov = vec![DMatrix::zeros(2, 2); 3];
    parts.initial = InitialState::deterministic(dvector![0.0, 0.0]).expect("initial");
    let held = TrajectoryDistribution::new(parts).expect("q");
    let xs = samples([[(0.45, 0.0), (0.55, 0.0), (0.0, 0.0)]; 3]);
    let tube = TubeParams { radius: 1.0, std_floor: 0.5 };
    let (kept, count) = in_tube(&held, &xs, SampleSource::Marginals, &tube).expect("tube");
    assert_eq!(count, 6);
    assert_eq!(columns(&kept[1]), vec![vec![1.45, 0.0], vec![1.0, 0.0]]);
}

#[test]
fn bad_tube_parameters_and_shapes_are_errors() {
    let mut config = CgpsConfig {
        tube: Some(TubeParams { radius: 0.0, std_floor: 1e-3 }),
        ..CgpsConfig::default()
    };
    let err = config.validate().expect_err("radius 0");
    assert!(err.to_string().contains("tube.radius"), "{err}");
    config.tube = Some(TubeParams { radius: 3.0, std_floor: f64::NAN });
    let err = config.validate().expect_err("NaN floor");
    assert!(err.to_string().contains("tube.std_floor"), "{err}");

    let q = q();
    let short = samples([[(0.0, 0.0); 3]; 3])[..2].to_vec();
    assert!(matches!(
        in_tube(&q, &short, SampleSource::Rollouts, &params()),
        Err(CoreError::DimensionMismatch { .. })
    ));
    let mut ragged = samples([[(0.0, 0.0); 3]; 3]);
    ragged[2] = DMatrix::zeros(2, 2);
    assert!(matches!(
        in_tube(&q, &ragged, SampleSource::Rollouts, &params()),
        Err(CoreError::DimensionMismatch { .. })
    ));
}

/// A short CGPS run on the point mass, with or without a tube; returns the final θ and the
/// last record's mean KL.
fn run(tube: Option<TubeParams>) -> (DVector<f64>, f64) {
    let task = PointMassTask::new();
    let mut config = CgpsConfig {
        seed: 7,
        iterations: 3,
        samples_per_condition: 8,
        tube,
        ..CgpsConfig::default()
    };
    config.policy.hidden = vec![12];
    config.duals.initial_lambda = 0.1;
    let q0 = initial_trajectories(&task, &config);
    let mut cgps = Cgps::new(config, q0, 4, 2, vec![0, 1, 2, 3]).expect("valid run");
    let mut kl = 0.0;
    run_in_process(&mut cgps, &task, &mut |r| kl = r.kl.iter().sum::<f64>() / r.kl.len() as f64)
        .expect("training runs");
    (cgps.policy().expect("policy").params(), kl)
}

#[test]
fn a_tube_wider_than_every_sample_changes_nothing_and_a_narrow_one_changes_the_fit() {
    let (plain, plain_kl) = run(None);
    let (wide, wide_kl) = run(Some(TubeParams { radius: 1e6, std_floor: 1e-3 }));
    assert_eq!(plain, wide);
    assert_eq!(plain_kl, wide_kl);
    // Every sample outside: the fit and the KL see only the nominals.
    let (narrow, narrow_kl) = run(Some(TubeParams { radius: 1e-9, std_floor: 1e-9 }));
    assert_ne!(plain, narrow);
    assert!(narrow_kl.is_finite() && narrow_kl != plain_kl);
}
