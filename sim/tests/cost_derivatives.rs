//! The task cost's exact derivatives against central finite differences, on flat ground and
//! on terrain (where the height term depends on root x through the slope).

mod common;

use cgps_sim::init::TrackingCost;
use cgps_sim::{CostParams, TaskCost, TerrainSpec, UnevenTerrainParams};
use common::check_cost_derivatives as check;
use nalgebra::DVector;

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
