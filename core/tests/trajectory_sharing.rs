//! A `TrajectoryDistribution` shares its fields between clones: a clone costs a reference
//! count (one per job and condition), while the serialized form, equality and taking a value
//! apart are those of the fields themselves.

use cgps_core::TrajectoryDistribution;
use cgps_testkit::trajectories::smooth_parts;

#[test]
fn clones_share_the_fields() {
    let q = TrajectoryDistribution::new(smooth_parts(7, 4, 2, 0.3)).expect("valid");
    let c = q.clone();
    assert!(std::ptr::eq(q.s_cov().as_ptr(), c.s_cov().as_ptr()), "a clone copied S_t");
    assert!(std::ptr::eq(q.x_hat().as_ptr(), c.x_hat().as_ptr()), "a clone copied x̂_t");
    assert_eq!(q, c);
}

#[test]
fn taking_a_shared_value_apart_copies_and_leaves_the_other_unchanged() {
    let p = smooth_parts(7, 4, 2, 0.3);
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
    let p = smooth_parts(5, 3, 2, 0.3);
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
