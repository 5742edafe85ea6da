//! Demonstrations: rollouts of the hand-made walking controller, which initialize the walker.
//!
//! The controller itself, [`Simbicon`] (the SIMBICON-style controller, its gait read from the
//! state, with PD targets and balance feedback), is re-exported here from `src/simbicon.rs`:
//! it sits below the task, since the walker's gait features and the spec need it, and the
//! rollouts here need a built task.
//!
//! | file | what |
//! |---|---|
//! | `rollout.rs` | [`demo_rollout`]: a controller rollout on one condition |
//! | `cloning.rs` | [`demo_policy_data`]: the controller's actions on its noisy rollouts, to fit the policy to before the first iteration (settings: [`DemoPolicyParams`], part of the spec) |

mod cloning;
mod rollout;

pub use crate::simbicon::{Gait, PhaseTargets, Simbicon, SimbiconParams};
pub use crate::spec::DemoPolicyParams;
pub use cloning::demo_policy_data;
pub use rollout::{DemoRollout, demo_rollout};
