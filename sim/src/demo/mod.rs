//! Demonstrations: the hand-made walking controller whose rollouts initialize the walker.
//!
//! | file | what |
//! |---|---|
//! | `simbicon.rs` | [`Simbicon`]: the SIMBICON-style controller, its gait read from the state, with PD targets and balance feedback |
//! | `rollout.rs` | [`demo_rollout`]: a controller rollout on one condition |

mod rollout;
mod simbicon;

pub use rollout::{DemoRollout, demo_rollout};
pub use simbicon::{Gait, PhaseTargets, Simbicon, SimbiconParams};
