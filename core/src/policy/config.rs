//! The architecture and covariance settings of the Gaussian MLP policy.

use serde::{Deserialize, Serialize};

use super::mirror::Mirror;
use crate::error::{CoreError, Result};

/// The largest hidden width accepted from a config; far above the paper's 50 units, it only
/// keeps a typo from allocating gigabytes.
pub const MAX_HIDDEN_WIDTH: usize = 4096;

/// How a [`GaussianMlpPolicy`](super::GaussianMlpPolicy) is built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// Widths of the softplus hidden layers, input side first. Default `[10]`: one hidden layer
    /// of 10 units (the paper uses one layer of 5, 10 or 50 units).
    pub hidden: Vec<usize>,
    /// The initial standard deviation σ_j of every action dimension, so Σπ = diag(σ_j²)
    /// starts at `init_std²`·I (action units). Default 1.0.
    pub init_std: f64,
    /// The floor on every σ_j (action units), applied by the closed-form Σπ update so that Σπ
    /// stays strictly positive definite (the Eq. 8 closed form needs it for λ > 1).
    /// Default 1e-4.
    pub min_std: f64,
    /// A mirror symmetry of μπ (checked against the state and action dimensions when the
    /// policy is built). Default none. A task can supply it (`[task] stance_frame`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mirror: Option<Mirror>,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self { hidden: vec![10], init_std: 1.0, min_std: 1e-4, mirror: None }
    }
}

impl PolicyConfig {
    /// Checks: at least one hidden layer, widths in 1..=[`MAX_HIDDEN_WIDTH`],
    /// `0 < min_std <= init_std`, both finite.
    pub fn validate(&self) -> Result<()> {
        if self.hidden.is_empty() {
            return Err(invalid("policy.hidden", "at least one hidden layer is required"));
        }
        for (l, &w) in self.hidden.iter().enumerate() {
            if w == 0 || w > MAX_HIDDEN_WIDTH {
                return Err(invalid(
                    "policy.hidden",
                    &format!("layer {l} has width {w}, expected 1..={MAX_HIDDEN_WIDTH}"),
                ));
            }
        }
        if !(self.min_std.is_finite() && self.min_std > 0.0) {
            return Err(invalid("policy.min_std", "must be finite and > 0"));
        }
        if !(self.init_std.is_finite() && self.init_std >= self.min_std) {
            return Err(invalid("policy.init_std", "must be finite and >= policy.min_std"));
        }
        Ok(())
    }
}

fn invalid(name: &str, reason: &str) -> CoreError {
    CoreError::InvalidParameter { name: name.into(), reason: reason.into() }
}
