//! A `TrajectoryDistribution` shares its fields between clones: a clone costs a reference
//! count (one per job and condition), while the serialized form, equality and taking a value
//! apart are those of the fields themselves.

use cgps_core::{InitialState, TrajectoryDistribution, TrajectoryParts};
use nalgebra::{DMatrix, DVector};

fn parts(t: usize, n: usize, m: usize) -> TrajectoryParts {
    let spd = |k: usize, s: f64| {
        DMatrix::from_fn(k, k, |a, b| if a == b { s } else { s * 0.01 / (1 + a + b) as f64 })
    };
    TrajectoryParts {
        x_hat: (0..t).map(|k| DVector::from_fn(n, |a, _| (k + a) as f64 * 1e-3)).collect(),
        u_hat: (0..t).map(|k| DVector::from_fn(m, |a, _| (k * a) as f64 * 1e-4)).collect(),
        big_k: (0..t).map(|k| DMatrix::from_fn(m, n, |a, b| (k + a + b) as f64 * 0.1)).collect(),
        a_cov: (0..t).map(|k| spd(m, 0.5 + k as f64)).collect(),
        s_cov: (0..t).map(|k| spd(n, 0.1 + k as f64)).collect(),
        initial: InitialState::new(DVector::from_element(n, 0.3), spd(n, 1e-3)).expect("valid"),
    }
}

#[test]
fn clones_share_the_fields() {
    let q = TrajectoryDistribution::new(parts(7, 4, 2)).expect("valid");
    let c = q.clone();
    assert!(std::ptr::eq(q.s_cov().as_ptr(), c.s_cov().as_ptr()), "a clone copied S_t");
    assert!(std::ptr::eq(q.x_hat().as_ptr(), c.x_hat().as_ptr()), "a clone copied x̂_t");
    assert_eq!(q, c);
}

#[test]
fn taking_a_shared_value_apart_copies_and_leaves_the_other_unchanged() {
    let p = parts(7, 4, 2);
    let q = TrajectoryDistribution::new(p.clone()).expect("valid");
    let mut taken = q.clone().into_parts();
    assert_eq!(taken, p);
    taken.u_hat[3][1] = 42.0;
    let changed = TrajectoryDistribution::new(taken).expect("valid");
    assert_eq!(q.u_hat()[3][1], p.u_hat[3][1], "the other handle saw the change");
    assert_ne!(changed, q);
    // The last handle moves its fields out.
    let only = TrajectoryDistribution::new(p.clone()).expect("valid");
    let ptr = only.s_cov().as_ptr();
    assert!(std::ptr::eq(only.into_parts().s_cov.as_ptr(), ptr), "the only handle copied");
}

#[test]
fn serializes_exactly_as_its_parts_and_checks_on_the_way_back() {
    let p = parts(5, 3, 2);
    let q = TrajectoryDistribution::new(p.clone()).expect("valid");
    let json = serde_json::to_string(&q).expect("serializes");
    assert_eq!(json, serde_json::to_string(&p).expect("serializes"));
    let back: TrajectoryDistribution = serde_json::from_str(&json).expect("deserializes");
    assert_eq!(back, q);
    // A bad field is refused by deserialization, as by `new`.
    let mut bad = p;
    bad.a_cov[2][(0, 0)] = -1.0;
    let bad_json = serde_json::to_string(&bad).expect("serializes");
    assert!(serde_json::from_str::<TrajectoryDistribution>(&bad_json).is_err());
}
