//! The walker's perturbed starts stand on the ground: the perturbation of the joint angles and
//! the torso height would otherwise leave both feet in the air (or one in the ground), and the
//! demonstration's whole gait then depends on which foot lands first.

use cgps_core::Split;
use cgps_sim::robots::walker::foot_clearance;
use cgps_sim::spec::InitialPerturbation;
use cgps_sim::{ConditionSpec, Task, TaskSpec, TerrainSpec, UnevenTerrainParams};

fn clearances(task: &Task, i: usize) -> [f64; 2] {
    let x0 = task.initial(Split::Train, i).expect("initial").mean().clone();
    let dynamics = task.dynamics(Split::Train, i).expect("dynamics");
    let poses = task.model().link_poses(&x0.as_slice()[..9]);
    [0, 1].map(|leg| foot_clearance(task.model(), dynamics.terrain(), &poses, leg))
}

#[test]
fn perturbed_walker_starts_stand_on_their_lower_foot() {
    let mut spec = TaskSpec::walker_default();
    let perturbed = |seed| ConditionSpec {
        initial: InitialPerturbation {
            seed,
            position_std: 0.02,
            velocity_std: 0.05,
            ..Default::default()
        },
        ..ConditionSpec::default()
    };
    spec.train = (1..=8).map(perturbed).collect();
    spec.train.push(ConditionSpec::default());
    spec.train.push(ConditionSpec {
        terrain: TerrainSpec::Uneven(UnevenTerrainParams { seed: 3, ..Default::default() }),
        ..perturbed(9)
    });
    let task = spec.build().expect("task");
    for i in 0..spec.train.len() {
        let [a, b] = clearances(&task, i);
        assert!(a.min(b).abs() < 1e-12, "condition {i}: foot clearances {a:.2e}, {b:.2e}");
        assert!(a.max(b) < 0.1, "condition {i}: a foot {:.3} m up", a.max(b));
    }
    // The unperturbed double stance already stood on both feet, and is unchanged.
    let [a, b] = clearances(&task, 8);
    assert!(a.abs() < 1e-12 && b.abs() < 1e-12, "nominal start: {a:.2e}, {b:.2e}");
    let nominal = spec.nominal_initial_state();
    assert_eq!(task.initial(Split::Train, 8).expect("initial").mean(), &nominal);
}

/// A start from the gait cycle (`gait_steps`) is the demonstration's own state that many steps
/// into its walk from the standing start, with no push, whatever push the condition holds.
#[test]
fn a_start_from_the_gait_cycle_is_the_walking_demonstrations_state() {
    let mut spec = TaskSpec::walker_default();
    spec.horizon = Some(200);
    let standing = spec.build().expect("task");
    let walk = cgps_sim::demo::demo_rollout(&standing, Split::Train, 0, 121).expect("demo");
    for push in [None, Some(cgps_sim::PushSpec { force: -400.0, duration: 0.1, at_step: 0 })] {
        let mut spec = spec.clone();
        spec.train[0].initial.gait_steps = 120;
        spec.train[0].push = push;
        let task = spec.build().expect("task");
        let x0 = task.initial(Split::Train, 0).expect("initial").mean();
        assert_eq!(x0, &walk.x[120], "push {push:?}");
        assert!(x0[0] > 0.5, "it has walked forward: root x {}", x0[0]);
    }
    let mut swimmer = TaskSpec::swimmer_default();
    swimmer.train[0].initial.gait_steps = 10;
    let e = swimmer.build().err().expect("the swimmer has no gait to start from");
    assert!(e.to_string().contains("train[0].initial.gait_steps"), "{e}");
    let mut too_long = spec.clone();
    too_long.train[0].initial.gait_steps = cgps_sim::spec::MAX_GAIT_STEPS + 1;
    let e = too_long.build().err().expect("too long a walk");
    assert!(e.to_string().contains("at most 10000"), "{e}");
}
