//! Finite-difference Jacobians are stable away from contact events and joint limits: the
//! relative change between step sizes ε and 10ε is below 1e-4 (with f32 it was 100×).

use cgps_core::linearize::{FdMethod, FdParams, linearize};
use cgps_sim::robots::Robot;
use cgps_sim::{RobotDynamics, SwimmerParams, Terrain, WalkerParams};
use nalgebra::{DMatrix, DVector};

fn jacobians(
    d: &RobotDynamics,
    x: &DVector<f64>,
    u: &DVector<f64>,
    method: FdMethod,
    epsilon: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = x.len();
    let xs = vec![x.clone(), x.clone()];
    let us = vec![u.clone(), u.clone()];
    let lin = linearize(d, &xs, &us, &FdParams { method, epsilon }, &DMatrix::zeros(n, n))
        .expect("linearize");
    (lin.f_x()[0].clone(), lin.f_u()[0].clone())
}

fn relative_change(
    d: &RobotDynamics,
    x: &DVector<f64>,
    u: &DVector<f64>,
    method: FdMethod,
    eps: f64,
) -> f64 {
    let (ax, au) = jacobians(d, x, u, method, eps);
    let (bx, bu) = jacobians(d, x, u, method, 10.0 * eps);
    let diff = ((&ax - &bx).norm_squared() + (&au - &bu).norm_squared()).sqrt();
    let size = (ax.norm_squared() + au.norm_squared()).sqrt();
    diff / size
}

#[test]
fn swimmer_jacobians_are_stable() {
    let d = RobotDynamics::new(SwimmerParams::default().model(), Terrain::flat(), None, 0.05)
        .expect("swimmer");
    let x = DVector::from_vec(vec![0.3, -0.2, 0.4, 0.5, -0.6, 0.2, -0.1, 0.3, 0.4, -0.5]);
    let u = DVector::from_vec(vec![1.5, -2.0]);
    let central = relative_change(&d, &x, &u, FdMethod::Central, 1e-6);
    let forward = relative_change(&d, &x, &u, FdMethod::Forward, 1e-7);
    assert!(central < 1e-4, "central: {central:e}");
    assert!(forward < 1e-4, "forward: {forward:e}");
}

#[test]
fn airborne_walker_jacobians_are_stable() {
    // In the air (no contact) with every joint away from its limits.
    let p = WalkerParams::default();
    let d = RobotDynamics::new(p.model(), Terrain::flat(), None, 0.01).expect("walker");
    let mut x = DVector::zeros(18);
    x[1] = 3.0;
    x[2] = 0.1;
    let q = [0.4, -0.6, 0.2, -0.3, -0.4, -0.1];
    let qd = [0.5, -1.0, 0.3, -0.4, 0.8, -0.2];
    for k in 0..6 {
        x[3 + k] = q[k];
        x[12 + k] = qd[k];
    }
    x[9] = 0.8;
    x[10] = -0.5;
    let u = DVector::from_vec(vec![20.0, -10.0, 5.0, -15.0, 12.0, -4.0]);
    let central = relative_change(&d, &x, &u, FdMethod::Central, 1e-6);
    let forward = relative_change(&d, &x, &u, FdMethod::Forward, 1e-7);
    assert!(central < 1e-4, "central: {central:e}");
    assert!(forward < 1e-4, "forward: {forward:e}");
}

#[test]
fn standing_walker_jacobians_are_stable_in_steady_contact() {
    // Both feet flat on the ground (in steady contact), knees bent away from their limit.
    let p = WalkerParams::default();
    let d = RobotDynamics::new(p.model(), Terrain::flat(), None, 0.01).expect("walker");
    let mut x = DVector::zeros(18);
    let (hip, knee): (f64, f64) = (0.3, -0.6);
    // thigh at +hip, shin at hip + knee: vertical extent of each leg
    let leg = p.thigh_length * hip.cos() + p.shin_length * (hip + knee).cos();
    x[1] =
        p.torso_length / 2.0 + leg + p.ankle_height + cgps_sim::robots::walker::FOOT_RADIUS - 1e-3;
    for leg in 0..2 {
        x[3 + 3 * leg] = hip;
        x[4 + 3 * leg] = knee;
        x[5 + 3 * leg] = -(hip + knee);
    }
    let u = DVector::from_vec(vec![10.0, -40.0, 5.0, 10.0, -40.0, 5.0]);
    let central = relative_change(&d, &x, &u, FdMethod::Central, 1e-6);
    assert!(central < 1e-4, "central: {central:e}");
}
