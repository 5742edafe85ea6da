//! The training set in the network's frame, for a policy with a [`Mirror`].
//!
//! The fit's squared error (y − P_a o)ᵀ A⁻¹ (y − P_a o) of a mirrored sample equals
//! (P_a y − o)ᵀ (P_a A⁻¹ P_a) (P_a y − o), so fitting the network to the mirrored samples,
//! targets and weights is exact (see `policy/mirror.rs` for the mirror itself).

use nalgebra::DMatrix;

use crate::error::Result;
use crate::policy::Mirror;

use super::data::{FitData, FitGroup};

/// The fit data in the network's frame: a mirrored sample's state and target are permuted,
/// and it is weighted by its group's A⁻¹ permuted, P_a A⁻¹ P_a (a new group after the
/// original ones, with the same λ). The objective of the network on this data equals that
/// of the policy on `data`.
pub(crate) fn network_data(mirror: &Mirror, data: &FitData) -> Result<FitData> {
    let groups = data.groups();
    let mut all = groups.to_vec();
    all.extend(groups.iter().map(|g| FitGroup {
        lambda: g.lambda,
        a_inv: DMatrix::from_fn(g.a_inv.nrows(), g.a_inv.ncols(), |i, k| {
            g.a_inv[(mirror.action[i], mirror.action[k])]
        }),
    }));
    let mut targets = data.targets().clone();
    let mut group_of_sample = data.group_of_sample().to_vec();
    for (r, row) in data.states().row_iter().enumerate() {
        if row[mirror.switch] > 0.0 {
            for (j, &from) in mirror.action.iter().enumerate() {
                targets[(r, j)] = data.targets()[(r, from)];
            }
            group_of_sample[r] += groups.len();
        }
    }
    FitData::new(mirror.states_of(data.states()), targets, group_of_sample, all)
}
