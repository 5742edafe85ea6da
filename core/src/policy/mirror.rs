//! A mirror symmetry of the policy's mean: one network for both halves of a symmetric gait.
//!
//! A biped's two legs swap roles every step. With a [`Mirror`], the network always sees the
//! state with the stance leg first: where the state's `switch` entry is > 0, the state is
//! permuted by `state` before it enters the network, and the network's output is permuted by
//! `action` before it leaves as μπ(x). Elsewhere the network sees the state as it is. Both
//! permutations are involutions (mirroring twice is the identity), so
//!
//!   μπ(x) = P_a net(P_x x)  where x[switch] > 0,  net(x) elsewhere,
//!   ∂μπ/∂x = P_a (∂net/∂x)(P_x x) P_x,
//!
//! and the fit's squared error (y − P_a o)ᵀ A⁻¹ (y − P_a o) equals (P_a y − o)ᵀ (P_a A⁻¹ P_a)
//! (P_a y − o): fitting the network to the mirrored samples, targets and weights is exact
//! (`fit::network_data`). Σπ stays diagonal in the state's own frame.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};

/// The state entry that selects the frame and the two permutations (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mirror {
    /// The state entry that selects the mirrored frame where it is > 0.
    pub switch: usize,
    /// The mirrored state: x'[i] = x[state[i]], an involution of 0..n.
    pub state: Vec<usize>,
    /// The mirrored action: u[j] = o[action[j]], an involution of 0..m.
    pub action: Vec<usize>,
}

impl Mirror {
    /// Checks that `state` is an involution of 0..n, `action` one of 0..m, and that `switch`
    /// is a state entry that the mirror leaves in place.
    pub fn validate(&self, state_dim: usize, action_dim: usize) -> Result<()> {
        involution("policy mirror.state", &self.state, state_dim)?;
        involution("policy mirror.action", &self.action, action_dim)?;
        if self.switch >= state_dim || self.state[self.switch] != self.switch {
            return Err(CoreError::InvalidParameter {
                name: "policy mirror.switch".into(),
                reason: format!(
                    "{} must be a state entry below {state_dim} that the mirror keeps in place",
                    self.switch
                ),
            });
        }
        Ok(())
    }

    /// Whether the state `x` is seen mirrored.
    pub fn applies(&self, x: &[f64]) -> bool {
        x[self.switch] > 0.0
    }

    /// x as the network sees it.
    pub fn state_of(&self, x: &DVector<f64>) -> DVector<f64> {
        if self.applies(x.as_slice()) {
            DVector::from_fn(x.len(), |i, _| x[self.state[i]])
        } else {
            x.clone()
        }
    }

    /// The action for `x` from the network's output `o` at [`Self::state_of`]`(x)`.
    pub fn action_of(&self, x: &DVector<f64>, o: DVector<f64>) -> DVector<f64> {
        if self.applies(x.as_slice()) {
            DVector::from_fn(o.len(), |j, _| o[self.action[j]])
        } else {
            o
        }
    }

    /// ∂μπ/∂x from the network's Jacobian `j` (m×n) at [`Self::state_of`]`(x)`.
    pub fn jacobian_of(&self, x: &DVector<f64>, j: DMatrix<f64>) -> DMatrix<f64> {
        if self.applies(x.as_slice()) {
            DMatrix::from_fn(j.nrows(), j.ncols(), |a, k| j[(self.action[a], self.state[k])])
        } else {
            j
        }
    }

    /// Every row of `states` (N×n) as the network sees it.
    pub fn states_of(&self, states: &DMatrix<f64>) -> DMatrix<f64> {
        let mut out = states.clone();
        for (r, row) in states.row_iter().enumerate() {
            if row[self.switch] > 0.0 {
                for (i, &from) in self.state.iter().enumerate() {
                    out[(r, i)] = row[from];
                }
            }
        }
        out
    }
}

/// Checks that `p` is an involution of 0..len.
fn involution(name: &str, p: &[usize], len: usize) -> Result<()> {
    let bad = |reason: String| CoreError::InvalidParameter { name: name.into(), reason };
    if p.len() != len {
        return Err(bad(format!("has {} entries, expected {len}", p.len())));
    }
    for (i, &j) in p.iter().enumerate() {
        if j >= len || p[j] != i {
            return Err(bad(format!("is not an involution of 0..{len}: entry {i} is {j}")));
        }
    }
    Ok(())
}
