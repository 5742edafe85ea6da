//! `CgpsConfig`: every parameter of a run of Algorithm 1.

use serde::{Deserialize, Serialize};

use super::Algorithm;
use super::methods::TubeParams;
use crate::duals::DualParams;
use crate::error::{CoreError, Result};
use crate::fit::FitParams;
use crate::policy::PolicyConfig;
use crate::sampling::SampleSource;
use crate::schedule::CostSchedule;
use crate::trajopt::TrajOptParams;

/// The parameters of one run of Algorithm 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CgpsConfig {
    /// Which algorithm (default: CGPS).
    pub algorithm: Algorithm,
    /// The run's seed: every random stream derives from it (default 0).
    pub seed: u64,
    /// K, the number of outer iterations of Algorithm 1 (default 50).
    pub iterations: u64,
    /// Iterations of Algorithm 2 per trajectory job and outer iteration (default 1).
    pub inner_iterations: usize,
    /// Samples x_ti ~ q_i(x_t) drawn per condition and time step for the policy fit and the
    /// KL estimates (default 10).
    pub samples_per_condition: usize,
    /// Where those samples come from (default: rollouts of q's controller).
    pub sample_source: SampleSource,
    /// Keep the policy fit and the KL estimates to the samples inside q's tube around its
    /// nominal (`[cgps.tube]`; off by default, see [`tube`](super::tube)).
    pub tube: Option<TubeParams>,
    /// The policy architecture.
    pub policy: PolicyConfig,
    /// Trajectory optimization (Algorithm 2).
    pub traj_opt: TrajOptParams,
    /// The supervised policy fit (Section 3.2).
    pub fit: FitParams,
    /// The dual variables λ and their step size η (Eq. 2).
    pub duals: DualParams,
    /// The cost-scale schedule.
    pub cost_schedule: CostSchedule,
    /// Parameters of the baseline algorithms (unused by CGPS).
    pub baselines: BaselineParams,
    /// Importance-sampled GPS and its adapted variant (`[cgps.isgps]`).
    pub isgps: IsgpsParams,
}

impl Default for CgpsConfig {
    fn default() -> Self {
        Self {
            algorithm: Algorithm::default(),
            seed: 0,
            iterations: 50,
            inner_iterations: 1,
            samples_per_condition: 10,
            sample_source: SampleSource::default(),
            tube: None,
            policy: PolicyConfig::default(),
            traj_opt: TrajOptParams::default(),
            fit: FitParams::default(),
            duals: DualParams::default(),
            cost_schedule: CostSchedule::default(),
            baselines: BaselineParams::default(),
            isgps: IsgpsParams::default(),
        }
    }
}

impl CgpsConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: &str| {
            Err(CoreError::InvalidParameter { name: name.into(), reason: reason.into() })
        };
        if self.iterations == 0 {
            return bad("iterations", "must be at least 1");
        }
        if self.inner_iterations == 0 {
            return bad("inner_iterations", "must be at least 1");
        }
        if self.samples_per_condition == 0 {
            return bad("samples_per_condition", "must be at least 1");
        }
        if let Some(tube) = &self.tube {
            prefixed("tube", tube.validate())?;
        }
        prefixed("policy", self.policy.validate())?;
        prefixed("traj_opt", self.traj_opt.validate())?;
        prefixed("fit", self.fit.validate())?;
        prefixed("duals", self.duals.validate())?;
        prefixed("cost_schedule", self.cost_schedule.validate())?;
        prefixed("baselines", self.baselines.validate())?;
        prefixed("isgps", self.isgps.validate())?;
        Ok(())
    }
}

/// Puts `section.` in front of the parameter name of an `InvalidParameter` error, so that the
/// error names the field by its path in the config file.
pub(crate) fn prefixed(section: &str, r: Result<()>) -> Result<()> {
    r.map_err(|e| match e {
        CoreError::InvalidParameter { name, reason } if !name.starts_with(section) => {
            CoreError::InvalidParameter { name: format!("{section}.{name}"), reason }
        }
        other => other,
    })
}

/// Parameters of the baselines; unused by CGPS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaselineParams {
    /// Cost-weighted regression: on-policy rollouts per iteration, over all conditions
    /// (default 1000, as the paper gave it).
    pub cwr_rollouts: usize,
    /// Cost-weighted regression: the temperature τ as a fraction of each condition's spread
    /// of rollout costs, mean − min (dimensionless, default 0.1). Weights are
    /// exp(−(c − c_min)/τ).
    pub cwr_temperature: f64,
    /// DAGGER: on-policy rollouts per condition and iteration added to the dataset
    /// (default 10).
    pub dagger_rollouts: usize,
    /// DAGGER: the ridge ε·I added to S_t when weighting a state by its probability under
    /// q(x_t), so that a deterministic initial state has a usable density (default 1e-6).
    pub dagger_state_ridge: f64,
}

impl Default for BaselineParams {
    fn default() -> Self {
        Self {
            cwr_rollouts: 1000,
            cwr_temperature: 0.1,
            dagger_rollouts: 10,
            dagger_state_ridge: 1e-6,
        }
    }
}

impl BaselineParams {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: &str| {
            Err(CoreError::InvalidParameter { name: name.into(), reason: reason.into() })
        };
        if self.cwr_rollouts == 0 {
            return bad("cwr_rollouts", "must be at least 1");
        }
        if !(self.cwr_temperature.is_finite() && self.cwr_temperature > 0.0) {
            return bad("cwr_temperature", "must be a finite value > 0");
        }
        if self.dagger_rollouts == 0 {
            return bad("dagger_rollouts", "must be at least 1");
        }
        if !(self.dagger_state_ridge.is_finite() && self.dagger_state_ridge > 0.0) {
            return bad("dagger_state_ridge", "must be a finite value > 0");
        }
        Ok(())
    }
}

/// Parameters of importance-sampled guided policy search (ISGPS, Levine & Koltun 2013) and of
/// its adapted variant; unused by the other methods. docs/baselines.md gives the reason for
/// each default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IsgpsParams {
    /// Guiding samples drawn from each condition's guiding distribution when it is made (and,
    /// for the adapted variant, each time it is re-optimized) (default 20).
    pub guiding_samples: usize,
    /// On-policy samples drawn per condition from each new policy (default 10).
    pub policy_samples: usize,
    /// The on-policy samples kept per condition in the active set: the lowest-cost ones
    /// (default 20). Every guiding sample is kept.
    pub active_policy_samples: usize,
    /// The initial regularizer weight w_r of −w_r log Z_t (default 1e-2).
    pub w_r: f64,
    /// The smallest w_r (default 1e-6).
    pub w_r_min: f64,
    /// The largest w_r (default 1.0).
    pub w_r_max: f64,
    /// The factor w_r is divided by after an accepted policy and multiplied by after a
    /// rejected one (default 10).
    pub w_r_factor: f64,
    /// The most L-BFGS iterations of one minimization of Φ (default 200).
    pub max_iterations: u64,
}

impl Default for IsgpsParams {
    fn default() -> Self {
        Self {
            guiding_samples: 20,
            policy_samples: 10,
            active_policy_samples: 20,
            w_r: 1e-2,
            w_r_min: 1e-6,
            w_r_max: 1.0,
            w_r_factor: 10.0,
            max_iterations: 200,
        }
    }
}

impl IsgpsParams {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: &str| {
            Err(CoreError::InvalidParameter { name: name.into(), reason: reason.into() })
        };
        for (name, count) in [
            ("guiding_samples", self.guiding_samples),
            ("policy_samples", self.policy_samples),
            ("active_policy_samples", self.active_policy_samples),
        ] {
            if count == 0 {
                return bad(name, "must be at least 1");
            }
        }
        for (name, w) in [("w_r", self.w_r), ("w_r_min", self.w_r_min), ("w_r_max", self.w_r_max)] {
            if !(w.is_finite() && w > 0.0) {
                return bad(name, "must be a finite value > 0");
            }
        }
        if !(self.w_r_min <= self.w_r && self.w_r <= self.w_r_max) {
            return bad("w_r", "must lie in [w_r_min, w_r_max]");
        }
        if !(self.w_r_factor.is_finite() && self.w_r_factor > 1.0) {
            return bad("w_r_factor", "must be a finite value > 1");
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1");
        }
        Ok(())
    }
}
