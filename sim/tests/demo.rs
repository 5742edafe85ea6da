//! The SIMBICON-style controller walks for 10 s without falling on flat ground and on four
//! seeded 10° terrains, with torques that do not chatter from one control step to the next.

mod common;

use cgps_core::Split;

#[test]
fn demo_walks_ten_seconds_on_flat_ground_and_four_terrains() {
    let seeds = [0, 1, 2, 3];
    let task = common::walker_task(&seeds, 1000);
    for i in 0..=seeds.len() {
        let demo = common::demo(&task, i, 1000);
        let report = task.success(Split::Train, i, &demo.x, &demo.u).expect("report");
        let distance = demo.x[999][0] - demo.x[0][0];
        assert!(!report.fell, "condition {i} fell: {report:?}");
        assert!(distance > 3.0, "condition {i} walked only {distance:.2} m in 10 s");
        assert!(demo.steps >= 10, "condition {i} took only {} steps", demo.steps);
        // A period-two oscillation of the PD loop makes |u_t+1 − u_t| about twice |u_t|; a
        // smooth gait changes its torques by much less than their size, except at the state
        // machine's switches.
        let rms = |v: Vec<f64>| (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt();
        let size = rms(demo.u.iter().map(|u| u.norm()).collect());
        let change = rms(demo.u.windows(2).map(|w| (&w[1] - &w[0]).norm()).collect());
        assert!(
            change < 0.8 * size,
            "condition {i}: rms |u_t+1 - u_t| = {change:.1} against rms |u| = {size:.1} N·m"
        );
    }
}
