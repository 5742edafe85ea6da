//! Demonstrations: the hand-made walking controller whose rollouts initialize the walker.
//!
//! | file | what |
//! |---|---|
//! | `simbicon.rs` | [`Simbicon`]: the SIMBICON-style state machine with PD targets and balance feedback |
//! | `rollout.rs` | [`demo_rollout`]: a controller rollout on one condition |

mod rollout;
mod simbicon;

pub use rollout::{DemoRollout, demo_rollout};
pub use simbicon::{Phase, PhaseTargets, Simbicon, SimbiconParams};
