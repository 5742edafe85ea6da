//! Demonstrations: the hand-made walking controller whose rollouts initialize the walker.
//!
//! | file | what |
//! |---|---|
//! | `simbicon.rs` | [`Simbicon`]: the SIMBICON-style controller, its gait read from the state, with PD targets and balance feedback |
//! | `rollout.rs` | [`demo_rollout`]: a controller rollout on one condition |
//! | `cloning.rs` | [`demo_policy_data`]: the controller's actions on its noisy rollouts, to fit the policy to before the first iteration |

mod cloning;
mod rollout;
mod simbicon;

pub use cloning::{DemoPolicyParams, demo_policy_data};
pub use rollout::{DemoRollout, demo_rollout};
pub use simbicon::{Gait, PhaseTargets, Simbicon, SimbiconParams};
