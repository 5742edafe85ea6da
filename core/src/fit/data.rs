//! The training set of the policy fit: samples x_ti, targets K_t x_ti + k_t, and weights.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::check;
use crate::error::{CoreError, Result};

/// The samples of one (condition, t): they share the weight W_g = λ_t A_t⁻¹.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitGroup {
    /// λ_t of the condition, ≥ 0 (0 in early iterations is allowed).
    pub lambda: f64,
    /// A_t⁻¹, m×m symmetric positive definite.
    pub a_inv: DMatrix<f64>,
}

/// The checked training set of [`fit_policy`](super::fit_policy).
///
/// The objective it defines (Sec. 3.2, per sample so that tolerances do not depend on N) is
///
///   L(θ) = (1/N) Σ_g λ_g Σ_{i∈g} ½ (y_i − μπ(x_i))ᵀ A_g⁻¹ (y_i − μπ(x_i)) + ½·l2·‖W‖².
///
/// When every λ_g is 0 the data term vanishes and θ would be arbitrary; the fit then uses
/// λ_g = 1 for all groups (behaviour cloning of q, weighted by A_g⁻¹) and says so in its
/// report. The same fallback applies to the closed-form Σπ.
#[derive(Debug, Clone, PartialEq)]
pub struct FitData {
    pub(crate) states: DMatrix<f64>,
    pub(crate) targets: DMatrix<f64>,
    pub(crate) group_of_sample: Vec<usize>,
    pub(crate) groups: Vec<FitGroup>,
}

impl FitData {
    /// Checks that `states` is N×n and `targets` N×m with N ≥ 1, all finite; that every sample
    /// names an existing group; and that every group has a finite λ ≥ 0 and an m×m finite
    /// symmetric positive definite `a_inv` (errors carry the group index as `t`).
    pub fn new(
        states: DMatrix<f64>,
        targets: DMatrix<f64>,
        group_of_sample: Vec<usize>,
        groups: Vec<FitGroup>,
    ) -> Result<Self> {
        let count = states.nrows();
        if count == 0 {
            return Err(CoreError::Empty { what: "policy fit samples".into() });
        }
        if groups.is_empty() {
            return Err(CoreError::Empty { what: "policy fit groups".into() });
        }
        let (n, m) = (states.ncols(), targets.ncols());
        if n == 0 || m == 0 {
            return Err(CoreError::DimensionMismatch {
                what: "policy fit states/targets".into(),
                expected: "at least one column".into(),
                got: format!("{n} state and {m} target columns"),
            });
        }
        check::matrix(|| "fit states".into(), &states, count, n)?;
        check::matrix(|| "fit targets".into(), &targets, count, m)?;
        if group_of_sample.len() != count {
            return Err(CoreError::DimensionMismatch {
                what: "fit group_of_sample".into(),
                expected: format!("{count} samples"),
                got: group_of_sample.len().to_string(),
            });
        }
        if let Some(i) = group_of_sample.iter().position(|&g| g >= groups.len()) {
            return Err(CoreError::InvalidParameter {
                name: format!("fit group_of_sample[{i}]"),
                reason: format!(
                    "group {} does not exist ({} groups)",
                    group_of_sample[i],
                    groups.len()
                ),
            });
        }
        for (g, group) in groups.iter().enumerate() {
            check::non_negative(|| format!("fit groups[{g}].lambda"), group.lambda)?;
            check::matrix(|| format!("fit groups[{g}].a_inv"), &group.a_inv, m, m)?;
            check::spd("fit group a_inv", g, &group.a_inv)?;
        }
        Ok(Self { states, targets, group_of_sample, groups })
    }

    /// N, the number of samples.
    pub fn len(&self) -> usize {
        self.states.nrows()
    }

    /// Always false: construction rejects an empty set.
    pub fn is_empty(&self) -> bool {
        self.states.nrows() == 0
    }

    /// n, the state dimension.
    pub fn state_dim(&self) -> usize {
        self.states.ncols()
    }

    /// m, the action dimension.
    pub fn action_dim(&self) -> usize {
        self.targets.ncols()
    }

    /// The states x_i, N×n.
    pub fn states(&self) -> &DMatrix<f64> {
        &self.states
    }

    /// The targets y_i = K_t x_i + k_t, N×m.
    pub fn targets(&self) -> &DMatrix<f64> {
        &self.targets
    }

    /// The group of every sample.
    pub fn group_of_sample(&self) -> &[usize] {
        &self.group_of_sample
    }

    /// The groups.
    pub fn groups(&self) -> &[FitGroup] {
        &self.groups
    }

    /// The λ_g actually used: the given ones, or all 1 when every λ_g is 0 (see the type's
    /// documentation). The flag says whether the fallback applied.
    pub(crate) fn effective_lambdas(&self) -> (Vec<f64>, bool) {
        let counts = self.group_counts();
        let total: f64 = self.groups.iter().zip(&counts).map(|(g, &c)| g.lambda * c as f64).sum();
        if total > 0.0 {
            (self.groups.iter().map(|g| g.lambda).collect(), false)
        } else {
            (vec![1.0; self.groups.len()], true)
        }
    }

    /// n_g, the number of samples of every group.
    pub(crate) fn group_counts(&self) -> Vec<usize> {
        let mut counts = vec![0; self.groups.len()];
        for &g in &self.group_of_sample {
            counts[g] += 1;
        }
        counts
    }
}
