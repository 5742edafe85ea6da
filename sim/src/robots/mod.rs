//! The robots: a shared kinematic-tree description and one file per robot.
//!
//! | file | what |
//! |---|---|
//! | `model.rs` | [`RobotModel`]: links, hinge joints, forward kinematics, the state layout |
//! | `swimmer.rs` | [`SwimmerParams`]: the n-link swimmer in a viscous fluid |
//! | `walker.rs` | [`WalkerParams`]: the 7-link planar biped |

mod model;
pub mod swimmer;
pub mod walker;

pub use model::{DragModel, JointModel, LinkAxis, LinkModel, LinkPose, RobotModel};
pub use swimmer::SwimmerParams;
pub use walker::WalkerParams;
