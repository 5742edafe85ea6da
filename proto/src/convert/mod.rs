//! Conversions between wire and core types: `TryFrom<pb::X>` for core types, whose errors name
//! the offending field ([`FieldError`](crate::FieldError)), and `From<core::X>` for `pb::X`.
//!
//! | file | types |
//! |---|---|
//! | [`packing`] | packed `repeated double` ⇄ nalgebra vectors and matrices, with shape checks |
//! | [`trajectory`] | `TrajectoryDistribution`, sampled states |
//! | [`policy`] | `GaussianMlpPolicy` |
//! | [`job`] | `TrajectoryJob` and its work, `TrajectoryResult`, `JobTimings` |
//! | [`record`] | `IterationRecord`, λ summary, iteration timings |
//! | [`verdict`] | `Verdict`, the final policy's task test |

pub mod job;
pub mod packing;
pub mod policy;
pub mod record;
pub mod trajectory;
pub mod verdict;
