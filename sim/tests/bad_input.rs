//! Bad input gives typed errors, never a panic.

use cgps_core::{CoreError, Dynamics, Split};
use cgps_sim::render::{RenderOptions, svg_still};
use cgps_sim::{PushSpec, SimError, SwimmerParams, TaskSpec, TerrainSpec, UnevenTerrainParams};
use nalgebra::DVector;

fn invalid_field(r: Result<impl std::fmt::Debug, SimError>) -> String {
    match r {
        Err(SimError::InvalidParameter { name, .. }) => name,
        other => panic!("expected InvalidParameter, got {other:?}"),
    }
}

#[test]
fn wrong_lengths_and_nan_are_typed_errors() {
    let task = TaskSpec::walker_default().build().expect("walker");
    let d = task.dynamics(Split::Train, 0).expect("dynamics");
    let x = task.initial(Split::Train, 0).expect("initial").mean().clone();
    let u = DVector::zeros(6);
    assert!(matches!(d.step(0, &DVector::zeros(17), &u), Err(CoreError::DimensionMismatch { .. })));
    assert!(matches!(d.step(0, &x, &DVector::zeros(5)), Err(CoreError::DimensionMismatch { .. })));
    let mut nan_u = u.clone();
    nan_u[2] = f64::NAN;
    assert!(matches!(d.try_step(4, &x, &nan_u), Err(SimError::NonFinite { t: 4, .. })));
    let mut inf_x = x.clone();
    inf_x[5] = f64::INFINITY;
    assert!(matches!(d.step(0, &inf_x, &u), Err(CoreError::NonFinite { .. })));
    // Torques far beyond the limits are clamped, not an error.
    assert!(d.step(0, &x, &DVector::from_element(6, 1e9)).is_ok());
    assert!(task.success(Split::Train, 0, std::slice::from_ref(&x), &[]).is_err());
    assert!(task.success(Split::Train, 5, &[x.clone(), x.clone()], &[]).is_err());
    assert!(task.success(Split::Train, 0, &[x.clone(), DVector::zeros(3)], &[]).is_err());
    let model = task.model();
    assert!(svg_still(model, &cgps_sim::Terrain::flat(), &[], &RenderOptions::default()).is_err());
    assert!(
        svg_still(
            model,
            &cgps_sim::Terrain::flat(),
            &[&[DVector::zeros(4)]],
            &RenderOptions::default()
        )
        .is_err()
    );
}

#[test]
fn impossible_parameters_name_their_field() {
    let mut spec = TaskSpec::swimmer_default();
    spec.robot =
        cgps_sim::RobotSpec::Swimmer(SwimmerParams { links: 1, ..SwimmerParams::default() });
    assert_eq!(invalid_field(spec.build().map(|_| ())), "robot.links");

    let mut spec = TaskSpec::walker_default();
    spec.dt = Some(0.0);
    assert_eq!(invalid_field(spec.build().map(|_| ())), "dt");

    let spec = TaskSpec::walker_terrain(&[], &[1]);
    assert_eq!(invalid_field(spec.build().map(|_| ())), "train");

    let mut spec = TaskSpec::walker_default();
    spec.train[0].terrain = TerrainSpec::Uneven(UnevenTerrainParams {
        max_slope_deg: 15.0,
        ..UnevenTerrainParams::default()
    });
    assert_eq!(invalid_field(spec.build().map(|_| ())), "train[0].terrain.max_slope_deg");

    let mut spec = TaskSpec::walker_default();
    spec.train[0].push = Some(PushSpec { force: 100.0, ..PushSpec::default() });
    assert_eq!(invalid_field(spec.build().map(|_| ())), "train[0].push.force");

    let mut spec = TaskSpec::walker_default();
    spec.test.push(cgps_sim::ConditionSpec {
        push: Some(PushSpec { at_step: 10_000, ..PushSpec::default() }),
        ..Default::default()
    });
    assert_eq!(invalid_field(spec.build().map(|_| ())), "test[0].push.at_step");

    let mut spec = TaskSpec::swimmer_default();
    spec.train[0].push = Some(PushSpec::default());
    assert_eq!(invalid_field(spec.build().map(|_| ())), "train[0].push");

    let mut spec = TaskSpec::walker_default();
    spec.cost = Some(cgps_sim::CostParams { w_u: -1.0, ..cgps_sim::CostParams::walker_default() });
    assert_eq!(invalid_field(spec.build().map(|_| ())), "cost.w_u");

    let mut spec = TaskSpec::walker_default();
    spec.demo.kp_hip = f64::NAN;
    assert_eq!(invalid_field(spec.build().map(|_| ())), "demo.kp_hip");
}

#[test]
fn typos_in_toml_are_errors() {
    let good = "horizon = 50\n[robot]\nkind = \"walker\"\n[[train]]\nterrain = { kind = \"uneven\", seed = 3 }\n";
    let spec = TaskSpec::from_toml(good).expect("good spec parses");
    assert_eq!(spec.horizon(), 50);
    assert!(matches!(
        spec.train[0].terrain,
        TerrainSpec::Uneven(UnevenTerrainParams { seed: 3, .. })
    ));
    for bad in [
        "horizon = 50\nhorizn = 4\n[robot]\nkind = \"walker\"\n",
        "[robot]\nkind = \"walkr\"\n",
        "[robot]\nkind = \"swimmer\"\nlinks = 3\nlink_lenght = 1.0\n",
        "[robot]\nkind = \"walker\"\n[[train]]\nterrain = { kind = \"uneven\", sed = 3 }\n",
        "[robot]\nkind = \"walker\"\n[demo]\nkp_hipp = 3.0\n",
    ] {
        assert!(matches!(TaskSpec::from_toml(bad), Err(SimError::Parse(_))), "accepted: {bad}");
    }
    assert_eq!(
        invalid_field(TaskSpec::from_toml("horizon = 1\n[robot]\nkind = \"walker\"\n")),
        "horizon"
    );
}
