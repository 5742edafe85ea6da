//! # cgps-sim
//!
//! The paper's robots and tasks on rapier2d (f64), behind `cgps_core`'s `Dynamics`, `Cost`
//! and `Problem` traits. The trajectory optimizer differentiates this simulator by finite
//! differences, so its first duty is to be an exact, deterministic, Markov function of
//! (t, x, u): every step starts from a fresh copy of a template world.
//!
//! | module | what it holds |
//! |---|---|
//! | [`robots`] | robot descriptions ([`RobotModel`]), the swimmer and the 7-link walker |
//! | `world`, `articulation` | the template world, per-thread scratch worlds, state write/read |
//! | [`dynamics`] | [`RobotDynamics`]: one condition's dynamics as a `cgps_core::Dynamics` |
//! | [`terrain`] | flat and seeded piecewise-linear ground |
//! | [`push`] | horizontal pushes on the torso |
//! | [`cost`] | the task cost ℓ(x, u) with exact derivatives |
//! | [`spec`] | [`TaskSpec`]: the serde task description and its validation |
//! | [`task`] | [`Task`]: a built task, a `cgps_core::Problem`, with its success test |
//! | `verdict` | `Task::verdict`: the success test of a policy on every condition |
//! | [`init`] | initial trajectory distributions (iLQG for the swimmer, tracked demos for the walker) |
//! | [`demo`] | the SIMBICON-style walking controller |
//! | [`render`] | SVG stills and animations of rollouts |
//! | [`convert`] | the one place glam and nalgebra meet |
//! | [`error`] | [`SimError`] |

mod articulation;
pub mod convert;
pub mod cost;
pub mod demo;
pub mod dynamics;
pub mod error;
pub mod init;
pub mod push;
pub mod render;
pub mod robots;
mod simbicon;
pub mod spec;
pub mod start;
mod success;
pub mod task;
pub mod terrain;
mod verdict;
mod world;

pub use cost::{CostParams, TaskCost};
pub use dynamics::RobotDynamics;
pub use error::{Result, SimError};
pub use push::PushSpec;
pub use robots::{RobotModel, SwimmerParams, WalkerParams};
pub use spec::{ConditionSpec, RobotSpec, TaskSpec};
pub use task::{SuccessReport, Task};
pub use terrain::{Terrain, TerrainSpec, UnevenTerrainParams};
