//! The dual variables λ and their subgradient step (Eq. 2):
//! λ_t ← max(0, λ_t + η·D_KL,t), one λ per condition per time step.

use serde::{Deserialize, Serialize};

use crate::check;
use crate::error::{CoreError, Result};

/// An optional schedule for η, per condition, driven by the mean KL of that condition.
///
/// Before each step the condition's mean KL over t is compared with the one of its previous
/// step: if it did not decrease, the constraint is not being enforced fast enough and η is
/// multiplied by `increase`; if it decreased, η is multiplied by `decrease` so that λ does not
/// overshoot. η stays within `[min_eta, max_eta]`. The first step uses `DualParams::eta`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveEta {
    /// Factor ≥ 1 applied when the mean KL did not decrease. Default 2.
    pub increase: f64,
    /// Factor in (0, 1] applied when the mean KL decreased. Default 0.75.
    pub decrease: f64,
    /// Lower bound on η, > 0. Default 1e-3.
    pub min_eta: f64,
    /// Upper bound on η, ≥ `min_eta`. Default 1e3.
    pub max_eta: f64,
}

impl Default for AdaptiveEta {
    fn default() -> Self {
        Self { increase: 2.0, decrease: 0.75, min_eta: 1e-3, max_eta: 1e3 }
    }
}

/// Parameters of the dual variables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DualParams {
    /// λ_t of every condition and time step before the first step. Default 0.01.
    pub initial_lambda: f64,
    /// The step size η of Eq. 2 (per nat of KL). Default 1.
    pub eta: f64,
    /// Adapt η per condition (see [`AdaptiveEta`]); `None` (the default) keeps η fixed.
    pub adaptive_eta: Option<AdaptiveEta>,
    /// The upper clamp on λ_t, keeping the trajectory optimizer's λA⁻¹ terms bounded.
    /// Default 1e4.
    pub max_lambda: f64,
}

impl Default for DualParams {
    fn default() -> Self {
        Self { initial_lambda: 0.01, eta: 1.0, adaptive_eta: None, max_lambda: 1e4 }
    }
}

impl DualParams {
    /// Checks: every number finite and ≥ 0, `initial_lambda ≤ max_lambda`, and for the
    /// adaptive schedule `increase ≥ 1`, `0 < decrease ≤ 1`, `0 < min_eta ≤ max_eta`.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("duals.initial_lambda", self.initial_lambda),
            ("duals.eta", self.eta),
            ("duals.max_lambda", self.max_lambda),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(name, format!("{v} is not finite and >= 0")));
            }
        }
        if self.initial_lambda > self.max_lambda {
            return Err(invalid("duals.initial_lambda", "exceeds duals.max_lambda".into()));
        }
        if let Some(a) = &self.adaptive_eta {
            let finite =
                [a.increase, a.decrease, a.min_eta, a.max_eta].iter().all(|v| v.is_finite());
            if !finite || a.increase < 1.0 {
                return Err(invalid(
                    "duals.adaptive_eta.increase",
                    format!("{} is not finite and >= 1", a.increase),
                ));
            }
            if !(a.decrease > 0.0 && a.decrease <= 1.0) {
                return Err(invalid(
                    "duals.adaptive_eta.decrease",
                    format!("{} is not in (0, 1]", a.decrease),
                ));
            }
            if !(a.min_eta > 0.0 && a.min_eta <= a.max_eta) {
                return Err(invalid(
                    "duals.adaptive_eta.min_eta",
                    "needs 0 < min_eta <= max_eta".into(),
                ));
            }
        }
        Ok(())
    }
}

/// min, mean and max of λ over every condition and time step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LambdaStats {
    /// Smallest λ_t.
    pub min: f64,
    /// Mean λ_t.
    pub mean: f64,
    /// Largest λ_t.
    pub max: f64,
}

/// λ per condition per time step, with each condition's current η and last mean KL.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "DualsParts", into = "DualsParts")]
pub struct Duals {
    lambda: Vec<Vec<f64>>,
    eta: Vec<f64>,
    previous_mean_kl: Vec<Option<f64>>,
}

/// The serde form of [`Duals`], checked on the way in.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DualsParts {
    lambda: Vec<Vec<f64>>,
    eta: Vec<f64>,
    previous_mean_kl: Vec<Option<f64>>,
}

impl From<Duals> for DualsParts {
    fn from(d: Duals) -> Self {
        Self { lambda: d.lambda, eta: d.eta, previous_mean_kl: d.previous_mean_kl }
    }
}

impl TryFrom<DualsParts> for Duals {
    type Error = CoreError;
    fn try_from(p: DualsParts) -> Result<Self> {
        let horizon = p.lambda.first().map(Vec::len).unwrap_or(0);
        if p.lambda.is_empty() || horizon == 0 {
            return Err(CoreError::Empty { what: "duals lambda".into() });
        }
        check::count("duals eta", &p.eta, p.lambda.len())?;
        check::count("duals previous_mean_kl", &p.previous_mean_kl, p.lambda.len())?;
        for (i, l) in p.lambda.iter().enumerate() {
            check::count(&format!("duals lambda[{i}]"), l, horizon)?;
            if l.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(invalid(
                    "duals lambda",
                    format!("condition {i} has a value that is not finite and >= 0"),
                ));
            }
        }
        if p.eta.iter().chain(p.previous_mean_kl.iter().flatten()).any(|v| !v.is_finite()) {
            return Err(CoreError::NonFinite { what: "duals eta or previous_mean_kl".into() });
        }
        Ok(Self { lambda: p.lambda, eta: p.eta, previous_mean_kl: p.previous_mean_kl })
    }
}

impl Duals {
    /// `initial_lambda` everywhere for `num_conditions` × `horizon` (both ≥ 1), η = `eta`.
    pub fn new(num_conditions: usize, horizon: usize, params: &DualParams) -> Result<Self> {
        params.validate()?;
        if num_conditions == 0 || horizon == 0 {
            return Err(CoreError::Empty {
                what: format!("duals ({num_conditions} conditions, T = {horizon})"),
            });
        }
        Ok(Self {
            lambda: vec![vec![params.initial_lambda; horizon]; num_conditions],
            eta: vec![params.eta; num_conditions],
            previous_mean_kl: vec![None; num_conditions],
        })
    }

    /// The number of conditions.
    pub fn num_conditions(&self) -> usize {
        self.lambda.len()
    }

    /// The horizon T.
    pub fn horizon(&self) -> usize {
        self.lambda[0].len()
    }

    /// λ_t of `condition`, length T (empty for a condition that does not exist).
    pub fn lambda(&self, condition: usize) -> &[f64] {
        self.lambda.get(condition).map(Vec::as_slice).unwrap_or(&[])
    }

    /// The η the next step of `condition` starts from (before adaptation).
    pub fn eta(&self, condition: usize) -> Option<f64> {
        self.eta.get(condition).copied()
    }

    /// One dual step (Eq. 2) for `condition` with its KL_t estimates (length T, finite):
    /// λ_t ← min(max_lambda, max(0, λ_t + η·KL_t)), η adapted first when the schedule is on.
    /// On error nothing changes.
    pub fn update(&mut self, condition: usize, kl: &[f64], params: &DualParams) -> Result<()> {
        params.validate()?;
        let conditions = self.lambda.len();
        if condition >= conditions {
            return Err(invalid(
                "duals condition",
                format!("{condition} is not below {conditions}"),
            ));
        }
        check::count("duals KL estimates", kl, self.horizon())?;
        check::finite(|| format!("KL estimates of condition {condition}"), kl)?;
        let mean_kl = kl.iter().sum::<f64>() / kl.len() as f64;
        let eta = match (&params.adaptive_eta, self.previous_mean_kl[condition]) {
            (Some(a), Some(previous)) => {
                let factor = if mean_kl < previous { a.decrease } else { a.increase };
                (self.eta[condition] * factor).clamp(a.min_eta, a.max_eta)
            }
            (Some(a), None) => params.eta.clamp(a.min_eta, a.max_eta),
            (None, _) => params.eta,
        };
        for (lambda, &k) in self.lambda[condition].iter_mut().zip(kl) {
            *lambda = (*lambda + eta * k).max(0.0).min(params.max_lambda);
        }
        self.eta[condition] = eta;
        self.previous_mean_kl[condition] = Some(mean_kl);
        Ok(())
    }

    /// min, mean and max of λ over every condition and time step.
    pub fn stats(&self) -> LambdaStats {
        let all = self.lambda.iter().flatten();
        let count = self.lambda.len() * self.horizon();
        let (mut min, mut max, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for &v in all {
            min = min.min(v);
            max = max.max(v);
            sum += v;
        }
        LambdaStats { min, mean: sum / count as f64, max }
    }
}

fn invalid(name: &str, reason: String) -> CoreError {
    CoreError::InvalidParameter { name: name.into(), reason }
}
