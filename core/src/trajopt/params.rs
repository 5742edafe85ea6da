//! The parameters of one trajectory optimization iteration (Algorithm 2).

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::linearize::FdParams;

/// How the policy terms μπ_t and μπ_x,t of the Lagrangian are evaluated (Section 3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PolicyTermsMode {
    /// Linearize the policy at the nominal state x̂_t (the Laplace approximation). The default.
    #[default]
    Laplace,
    /// Average μπ(x_ti) and μπ_x(x_ti) over `samples` draws x_ti ~ N(x̂_t, S_t) and substitute
    /// the averages, which follows the policy's real shape where q(x_t) has mass.
    MonteCarlo {
        /// Draws per time step (≥ 1).
        samples: usize,
    },
}

/// Settings of [`super::optimize_iteration`] and [`super::max_entropy_distribution`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajOptParams {
    /// Laplace or Monte-Carlo policy terms. Default Laplace.
    pub policy_terms: PolicyTermsMode,
    /// Finite differences for dynamics without analytic Jacobians.
    pub fd: FdParams,
    /// The dynamics noise F_t = `noise_variance` · I of the local model (state units², per
    /// step). It keeps S_t from collapsing where the feedback contracts the state. Default 1e-6.
    pub noise_variance: f64,
    /// The first Levenberg–Marquardt regularization ν tried on H = Q_uu + λA⁻¹ when it is not
    /// positive definite (cost units per action unit²); the mean pass starts at ν = 0.
    /// Default 1e-6.
    pub damping_init: f64,
    /// The largest ν: beyond it the iteration fails with [`CoreError::IndefiniteQuu`] naming
    /// the time step. Default 1e10.
    pub damping_max: f64,
    /// ν grows by this factor (> 1) after each failure. Default 10.
    pub damping_factor: f64,
    /// The step sizes α of the line search on the Lagrangian, tried in order, each in (0, 1].
    /// If none improves the Lagrangian, the nominal is kept (α = 0). Default 1, 1/2, …, 1/1024.
    pub alphas: Vec<f64>,
    /// Levenberg–Marquardt retries of the mean pass when no α improves the Lagrangian: each
    /// retry adds ν·I to H = Q_uu + λA⁻¹, starting at 10⁻³ times the mean diagonal of the
    /// cost's ℓ_uu and growing ×10, which shortens the step and softens the feedback where the
    /// local model is poor (a nominal at a kink of the dynamics, or a step far outside the
    /// model's validity). 0 keeps the nominal at the first failed line search. Default 6.
    pub line_search_retries: usize,
    /// K/A iterations per time step in the covariance pass (Eq. 7 then Eq. 8), at most.
    /// Default 5.
    pub k_a_iterations: usize,
    /// The inner loop stops when K_t and A_t change by less than this (max-abs). Default 1e-9.
    pub k_a_tolerance: f64,
    /// Whole covariance passes (S_t forward, then K_t, A_t backward), at most. Default 2.
    pub outer_iterations: usize,
    /// The passes stop when S_t and A_t change by less than this (max-abs). Default 1e-8.
    pub outer_tolerance: f64,
    /// The eigenvalues of Σπ are floored at this value (action units²), so that Eq. 8 stays
    /// nonsingular for λ > 1. Default 1e-6.
    pub sigma_floor: f64,
}

impl Default for TrajOptParams {
    fn default() -> Self {
        Self {
            policy_terms: PolicyTermsMode::Laplace,
            fd: FdParams::default(),
            noise_variance: 1e-6,
            damping_init: 1e-6,
            damping_max: 1e10,
            damping_factor: 10.0,
            alphas: (0..=10).map(|i| 0.5f64.powi(i)).collect(),
            line_search_retries: 6,
            k_a_iterations: 5,
            k_a_tolerance: 1e-9,
            outer_iterations: 2,
            outer_tolerance: 1e-8,
            sigma_floor: 1e-6,
        }
    }
}

impl TrajOptParams {
    /// The Levenberg–Marquardt damping to try after `damping` failed: `damping_init` after 0,
    /// then ×`damping_factor` up to `damping_max`; `None` once `damping_max` itself failed.
    pub fn next_damping(&self, damping: f64) -> Option<f64> {
        if damping >= self.damping_max {
            None
        } else if damping == 0.0 {
            Some(self.damping_init)
        } else {
            Some((damping * self.damping_factor).min(self.damping_max))
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: String| {
            Err(CoreError::InvalidParameter { name: format!("traj_opt.{name}"), reason })
        };
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if let PolicyTermsMode::MonteCarlo { samples: 0 } = self.policy_terms {
            return bad("policy_terms.samples", "must be at least 1".into());
        }
        if !non_negative(self.noise_variance) {
            return bad(
                "noise_variance",
                format!("must be finite and >= 0, got {}", self.noise_variance),
            );
        }
        if !(self.damping_init.is_finite() && self.damping_init > 0.0) {
            return bad(
                "damping_init",
                format!("must be finite and > 0, got {}", self.damping_init),
            );
        }
        check_damping_growth("traj_opt", self.damping_init, self.damping_max, self.damping_factor)?;
        if self.alphas.is_empty() || self.alphas.iter().any(|a| !(*a > 0.0 && *a <= 1.0)) {
            return bad("alphas", "must be a non-empty list of values in (0, 1]".into());
        }
        if self.k_a_iterations == 0 {
            return bad("k_a_iterations", "must be at least 1".into());
        }
        if self.outer_iterations == 0 {
            return bad("outer_iterations", "must be at least 1".into());
        }
        if !non_negative(self.k_a_tolerance) {
            return bad(
                "k_a_tolerance",
                format!("must be finite and >= 0, got {}", self.k_a_tolerance),
            );
        }
        if !non_negative(self.outer_tolerance) {
            return bad(
                "outer_tolerance",
                format!("must be finite and >= 0, got {}", self.outer_tolerance),
            );
        }
        if !(self.sigma_floor.is_finite() && self.sigma_floor > 0.0) {
            return bad("sigma_floor", format!("must be finite and > 0, got {}", self.sigma_floor));
        }
        self.fd.validate()
    }
}

/// Checks the growth of a Levenberg–Marquardt damping schedule (the trajectory optimization's
/// and iLQG's): `max` finite and ≥ `init`, `factor` finite and > 1. Errors name
/// `{prefix}.damping_max` or `{prefix}.damping_factor`.
pub(crate) fn check_damping_growth(prefix: &str, init: f64, max: f64, factor: f64) -> Result<()> {
    let bad = |name: &str, reason: String| {
        Err(CoreError::InvalidParameter { name: format!("{prefix}.{name}"), reason })
    };
    if !(max.is_finite() && max >= init) {
        return bad("damping_max", format!("must be finite and >= damping_init, got {max}"));
    }
    if !(factor.is_finite() && factor > 1.0) {
        return bad("damping_factor", format!("must be > 1, got {factor}"));
    }
    Ok(())
}
