//! The Gaussian MLP policy π_θ(u | x) = N(μπ(x), Σπ) (Section 3.2).
//!
//! | file | what it holds |
//! |---|---|
//! | `config.rs` | [`PolicyConfig`]: widths, initial and minimum σ |
//! | `softplus.rs` | the overflow-free softplus and its slope |
//! | `mirror.rs` | [`Mirror`]: one network for both halves of a symmetric gait |
//! | `mlp.rs` | [`GaussianMlpPolicy`]: parameters, normalization, μπ, ∂μπ/∂x |
//! | `batch.rs` | the batched forward/backward pass used by the fit |
//! | `format.rs` | [`PolicyParts`], checked by `GaussianMlpPolicy::from_parts`, and the versioned save format, [`POLICY_FORMAT`] version [`POLICY_FORMAT_VERSION`] |

pub(crate) mod batch;
mod config;
mod format;
mod mirror;
mod mlp;
pub mod softplus;

pub(crate) use batch::BatchPass;
pub use config::{MAX_HIDDEN_WIDTH, PolicyConfig};
pub use format::{LayerParts, POLICY_FORMAT, POLICY_FORMAT_VERSION, PolicyParts};
pub use mirror::Mirror;
pub use mlp::GaussianMlpPolicy;
