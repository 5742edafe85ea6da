//! The same rollouts hash identically in two separate processes: this test binary re-runs
//! itself twice (with an environment variable that makes the child print its hashes) and
//! compares the children's hashes with each other and with its own.

mod common;

use std::process::Command;

use cgps_core::Split;
use cgps_sim::robots::Robot;
use cgps_sim::{RobotDynamics, SwimmerParams, Terrain};
use nalgebra::DVector;

const CHILD_ENV: &str = "CGPS_SIM_DETERMINISM_CHILD";

fn rollout_hashes() -> Vec<u64> {
    let swimmer = RobotDynamics::new(SwimmerParams::default().model(), Terrain::flat(), None, 0.05)
        .expect("swimmer");
    let us = common::actions(3, 300, 2, 5.0);
    let xs = swimmer.rollout(&DVector::zeros(10), &us).expect("swimmer rollout");
    let mut hashes = vec![common::hash_states(&xs)];
    let task = common::walker_task(&[5], 500);
    for i in 0..2 {
        hashes.push(common::hash_states(&common::demo(&task, i, 500).x));
        let d = task.dynamics(Split::Train, i).expect("dynamics");
        let x0 = task.initial(Split::Train, i).expect("initial").mean().clone();
        let xs = d.rollout(&x0, &common::actions(11, 300, 6, 80.0)).expect("walker rollout");
        hashes.push(common::hash_states(&xs));
    }
    hashes
}

#[test]
fn rollout_hashes_child() {
    // Only prints when run as a child of the test below.
    if std::env::var(CHILD_ENV).is_ok() {
        println!("HASHES {:?}", rollout_hashes());
    }
}

fn run_child() -> String {
    let exe = std::env::current_exe().expect("test binary path");
    let out = Command::new(exe)
        .args(["--exact", "rollout_hashes_child", "--nocapture", "--test-threads", "1"])
        .env(CHILD_ENV, "1")
        .output()
        .expect("spawn child");
    assert!(out.status.success(), "child failed: {}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    // libtest prints "test name ... " before the test's own output, on the same line.
    stdout
        .lines()
        .find_map(|l| l.find("HASHES").map(|i| l[i..].to_string()))
        .unwrap_or_else(|| panic!("no hashes in child output: {stdout}"))
}

#[test]
fn rollouts_hash_identically_across_processes() {
    if std::env::var(CHILD_ENV).is_ok() {
        return;
    }
    let first = run_child();
    let second = run_child();
    assert_eq!(first, second, "two processes disagree");
    assert_eq!(first, format!("HASHES {:?}", rollout_hashes()), "child and parent disagree");
}
