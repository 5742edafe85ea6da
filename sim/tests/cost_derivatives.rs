//! The task cost's exact derivatives against central finite differences, on flat ground and
//! on terrain (where the height term depends on root x through the slope).

use cgps_core::{Cost, CostDerivatives};
use cgps_sim::init::TrackingCost;
use cgps_sim::{CostParams, TaskCost, TerrainSpec, UnevenTerrainParams};
use nalgebra::{DMatrix, DVector};

fn check(cost: &dyn Cost, x: &DVector<f64>, u: &DVector<f64>) {
    let (n, m) = (x.len(), u.len());
    let d: CostDerivatives = cost.derivatives(3, x, u);
    assert!((d.l - cost.value(3, x, u)).abs() < 1e-12);
    let h = 1e-5;
    let z: DVector<f64> = DVector::from_iterator(n + m, x.iter().chain(u.iter()).copied());
    let split = |z: &DVector<f64>| (z.rows(0, n).into_owned(), z.rows(n, m).into_owned());
    let grad = |z: &DVector<f64>| {
        let (x, u) = split(z);
        let d = cost.derivatives(3, &x, &u);
        DVector::from_iterator(n + m, d.l_x.iter().chain(d.l_u.iter()).copied())
    };
    let mut fd_grad = DVector::zeros(n + m);
    let mut fd_hess = DMatrix::zeros(n + m, n + m);
    for i in 0..n + m {
        let (mut zp, mut zm) = (z.clone(), z.clone());
        zp[i] += h;
        zm[i] -= h;
        let ((xp, up), (xm, um)) = (split(&zp), split(&zm));
        fd_grad[i] = (cost.value(3, &xp, &up) - cost.value(3, &xm, &um)) / (2.0 * h);
        fd_hess.set_column(i, &((grad(&zp) - grad(&zm)) / (2.0 * h)));
    }
    let g = grad(&z);
    let mut hess = DMatrix::zeros(n + m, n + m);
    hess.view_mut((0, 0), (n, n)).copy_from(&d.l_xx);
    hess.view_mut((n, n), (m, m)).copy_from(&d.l_uu);
    hess.view_mut((n, 0), (m, n)).copy_from(&d.l_ux);
    hess.view_mut((0, n), (n, m)).copy_from(&d.l_ux.transpose());
    assert!((&g - &fd_grad).amax() < 1e-6 * (1.0 + g.amax()), "gradient: {g} vs {fd_grad}");
    assert!((&hess - &fd_hess).amax() < 1e-6 * (1.0 + hess.amax()), "hessian differs");
    assert!((&hess - hess.transpose()).amax() < 1e-12);
}

fn state(n: usize, seed: f64) -> DVector<f64> {
    DVector::from_fn(n, |i, _| ((i as f64 + 1.0) * seed).sin())
}

#[test]
fn walker_cost_derivatives_match_finite_differences() {
    let flat = TaskCost::new(CostParams::walker_default(), 18, 6, TerrainSpec::Flat.build());
    let terrain =
        TerrainSpec::Uneven(UnevenTerrainParams { seed: 4, ..UnevenTerrainParams::default() })
            .build();
    let hilly = TaskCost::new(CostParams::walker_default(), 18, 6, terrain.clone());
    let u = DVector::from_vec(vec![10.0, -20.0, 5.0, 3.0, -7.0, 1.0]);
    for k in 0..5 {
        let mut x = state(18, 0.7 + k as f64);
        x[0] = 2.3 + 1.7 * k as f64; // mid-segment: the slope is constant around it
        x[1] += 1.1;
        check(&flat, &x, &u);
        check(&hilly, &x, &u);
        assert!(terrain.slope(x[0]) != 0.0);
    }
}

#[test]
fn swimmer_and_tracking_cost_derivatives_match_finite_differences() {
    let cost = TaskCost::new(CostParams::swimmer_default(), 10, 2, TerrainSpec::Flat.build());
    let u = DVector::from_vec(vec![1.0, -2.0]);
    let x = state(10, 0.3);
    check(&cost, &x, &u);
    let x_ref = vec![state(10, 1.3); 5];
    let u_ref = vec![DVector::from_vec(vec![0.5, 0.5]); 5];
    let tracking = TrackingCost { base: &cost, x_ref: &x_ref, u_ref: &u_ref, w_x: 2.0, w_u: 0.1 };
    check(&tracking, &x, &u);
}
