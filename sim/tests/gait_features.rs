//! The walker's gait features (`[task] gait_features = true`): the state is the physical
//! state followed by the stance leg (±1), the Strike weight and the distance d, read from
//! the physical state as the demonstration controller reads them. The physics must not change,
//! the features must be recomputed from the new physical state at every step (whatever the
//! incoming feature entries), and the cost, success test and renderer must read only the
//! physical part.

mod common;

use cgps_core::{Cost, Dynamics, Problem, Split};
use cgps_sim::demo::Simbicon;
use cgps_sim::dynamics::GAIT_FEATURES;
use cgps_sim::{ConditionSpec, Task, TaskSpec, render};
use nalgebra::DVector;

const HORIZON: usize = 300;

fn tasks(seeds: &[u64]) -> (Task, Task) {
    let mut spec = TaskSpec::walker_terrain(seeds, &[]);
    spec.train.insert(0, ConditionSpec::default());
    spec.horizon = Some(HORIZON);
    let plain = spec.build().expect("plain walker builds");
    spec.gait_features = true;
    let with = spec.build().expect("walker with gait features builds");
    (plain, with)
}

fn reader(task: &Task, i: usize) -> Simbicon {
    let terrain = task.dynamics(Split::Train, i).expect("dynamics").terrain().clone();
    Simbicon::new(task.spec().demo.clone(), task.model().clone(), terrain).expect("new")
}

fn expected_features(g: &Simbicon, physical: &DVector<f64>) -> [f64; 3] {
    let gait = g.gait(physical);
    [if gait.stance == 0 { -1.0 } else { 1.0 }, gait.strike, gait.d]
}

#[test]
fn features_follow_the_gait_and_leave_the_physics_unchanged() {
    let (plain, with) = tasks(&[3]);
    assert_eq!(Problem::state_dim(&plain), 18);
    assert_eq!(Problem::state_dim(&with), 18 + GAIT_FEATURES);
    assert_eq!(with.policy_inputs(), (1..21).collect::<Vec<_>>());
    for i in 0..2 {
        let demo_plain = common::demo(&plain, i, HORIZON);
        let demo_with = common::demo(&with, i, HORIZON);
        let g = reader(&with, i);
        let mut stances = std::collections::BTreeSet::new();
        for t in 0..HORIZON {
            let (a, b) = (&demo_plain.x[t], &demo_with.x[t]);
            assert_eq!(b.len(), 21);
            // Bit for bit: the features do not feed back into the physics or the controller.
            assert_eq!(a.as_slice(), &b.as_slice()[..18], "condition {i}, t = {t}");
            assert_eq!(demo_plain.u[t], demo_with.u[t], "condition {i}, t = {t}");
            let f = expected_features(&g, a);
            assert_eq!(&b.as_slice()[18..], &f, "condition {i}, t = {t}");
            stances.insert(f[0] as i64);
        }
        // The rollout takes steps, so both legs are read as the stance leg at some time.
        assert_eq!(stances.len(), 2, "condition {i}: stance leg never changed");
        let initial = with.initial(Split::Train, i).expect("initial");
        assert_eq!(initial.mean(), &demo_with.x[0]);
        for k in 18..21 {
            assert!(initial.cov().row(k).iter().all(|&v| v == 0.0));
        }
    }
}

#[test]
fn a_step_reads_only_the_physical_state() {
    let (_, with) = tasks(&[]);
    let dynamics = with.dynamics(Split::Train, 0).expect("dynamics");
    let demo = common::demo(&with, 0, 120);
    let us = common::actions(7, 3, 6, 20.0);
    for t in [0, 60, 119] {
        let mut garbled = demo.x[t].clone();
        garbled[18] = -garbled[18];
        garbled[19] = 7.0;
        garbled[20] = -3.0;
        for u in &us {
            let a = dynamics.step(t, &demo.x[t], u).expect("step");
            let b = dynamics.step(t, &garbled, u).expect("step");
            assert_eq!(a, b, "t = {t}");
            assert_eq!(
                a,
                dynamics.step_in_new_world(t, &garbled, u).expect("step in new world"),
                "t = {t}"
            );
        }
    }
    // A state of the physical length is refused, naming its length.
    let short = DVector::from_column_slice(&demo.x[0].as_slice()[..18]);
    let err = dynamics.try_step(0, &short, &us[0]).expect_err("try step is refused").to_string();
    assert!(err.contains("21") && err.contains("18"), "{err}");
}

#[test]
fn cost_success_and_render_read_the_physical_part() {
    let (plain, with) = tasks(&[]);
    let demo_plain = common::demo(&plain, 0, HORIZON);
    let demo_with = common::demo(&with, 0, HORIZON);
    let (cp, cw) =
        (plain.cost(Split::Train, 0).expect("cost"), with.cost(Split::Train, 0).expect("cost"));
    assert_eq!(cw.state_dim(), 21);
    for t in [0, 100, 299] {
        let (xp, xw, u) = (&demo_plain.x[t], &demo_with.x[t], &demo_plain.u[t]);
        assert_eq!(cp.value(t, xp, u), cw.value(t, xw, u));
        let (dp, dw) = (cp.derivatives(t, xp, u), cw.derivatives(t, xw, u));
        assert_eq!(dp.l_x.as_slice(), &dw.l_x.as_slice()[..18]);
        assert!(dw.l_x.rows(18, 3).iter().all(|&v| v == 0.0));
        assert_eq!(dp.l_xx, dw.l_xx.view((0, 0), (18, 18)));
        assert!(dw.l_xx.rows(18, 3).iter().all(|&v| v == 0.0));
        assert!(dw.l_xx.columns(18, 3).iter().all(|&v| v == 0.0));
        assert_eq!(dp.l_uu, dw.l_uu);
    }
    let rp = plain.success(Split::Train, 0, &demo_plain.x, &demo_plain.u).expect("success");
    let rw = with.success(Split::Train, 0, &demo_with.x, &demo_with.u).expect("success");
    assert_eq!(rp, rw);
    assert!(!rw.fell, "{rw:?}");
    // A rollout of the wrong length for the task is still refused.
    assert!(with.success(Split::Train, 0, &demo_plain.x, &demo_plain.u).is_err());
    let terrain = with.dynamics(Split::Train, 0).expect("dynamics").terrain().clone();
    let options = render::RenderOptions::default();
    let drawn = |xs: &[DVector<f64>]| {
        render::svg_still(with.model(), &terrain, &[xs], &options).expect("still renders")
    };
    assert_eq!(drawn(&demo_with.x), drawn(&demo_plain.x));
}

#[test]
fn the_swimmer_has_no_gait() {
    let mut spec = TaskSpec::swimmer_default();
    spec.gait_features = true;
    let err = spec.build().err().expect("a swimmer with gait features is refused").to_string();
    assert!(err.contains("gait_features"), "{err}");
}
