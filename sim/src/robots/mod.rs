//! The robots: a shared kinematic-tree description, what the task code asks of a robot, and
//! one file per robot.
//!
//! | file | what |
//! |---|---|
//! | `model.rs` | [`RobotModel`]: links, hinge joints, forward kinematics, the state layout |
//! | `robot.rs` | [`Robot`]: what the task code asks of a robot (defaults, initial state, policy inputs, fall test, initialization) |
//! | `swimmer.rs` | [`SwimmerParams`]: the n-link swimmer in a viscous fluid |
//! | `walker.rs` | [`WalkerParams`]: the 7-link planar biped, with its named state indices |

mod model;
mod robot;
pub mod swimmer;
pub mod walker;

pub use model::{DragModel, JointModel, LinkAxis, LinkModel, LinkPose, RobotModel, root};
pub use robot::{Initialization, Robot, TaskPart};
pub use swimmer::SwimmerParams;
pub use walker::WalkerParams;
