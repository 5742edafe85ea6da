//! The second-order expansion of the cost along a trajectory.

use serde::{Deserialize, Serialize};

use crate::check;
use crate::cost::CostDerivatives;
use crate::error::{CoreError, Result};

/// ℓ_xu,t and ℓ_xu,xu,t for every time step t = 0..T, in absolute coordinates at the
/// expansion point (x̂_t, û_t): ℓ_t(x̂ + δx, û + δu) ≈ l + l_xᵀδx + l_uᵀδu + ½δxᵀl_xx δx +
/// δuᵀl_ux δx + ½δuᵀl_uu δu.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuadraticCost {
    terms: Vec<CostDerivatives>,
}

impl QuadraticCost {
    /// Checks that every term has the same n and m, finite entries and symmetric Hessians.
    pub fn new(terms: Vec<CostDerivatives>) -> Result<Self> {
        let Some(first) = terms.first() else {
            return Err(CoreError::Empty { what: "quadratic cost (T = 0)".into() });
        };
        let (n, m) = (first.l_x.len(), first.l_u.len());
        for (t, d) in terms.iter().enumerate() {
            check::finite(|| format!("l[{t}]"), &[d.l])?;
            check::vector(|| format!("l_x[{t}]"), &d.l_x, n)?;
            check::vector(|| format!("l_u[{t}]"), &d.l_u, m)?;
            check::matrix(|| format!("l_xx[{t}]"), &d.l_xx, n, n)?;
            check::matrix(|| format!("l_uu[{t}]"), &d.l_uu, m, m)?;
            check::matrix(|| format!("l_ux[{t}]"), &d.l_ux, m, n)?;
        }
        Ok(Self { terms })
    }

    /// The horizon T.
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// Always false: a cost has at least one step.
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// The terms, one per time step.
    pub fn terms(&self) -> &[CostDerivatives] {
        &self.terms
    }
}
