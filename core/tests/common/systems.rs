//! The test kit's systems, costs and builders under the one name that
//! `trajopt_feedback_cost.rs` includes by path; every other test uses `cgps_testkit` directly.

pub use cgps_testkit::costs::QuadCost;
pub use cgps_testkit::random::{random_linear_system, random_matrix, random_spd};
pub use cgps_testkit::systems::LinearSystem;
pub use cgps_testkit::trajectories::open_loop_q;
