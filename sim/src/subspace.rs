//! Walking with torques restricted to an affine subspace.
//!
//! A policy network of h hidden units with a linear output layer takes every action in one
//! fixed h-dimensional affine subspace of the m torques, whatever the state. When h < m, a
//! demonstration whose torques use all m dimensions cannot be reproduced by it, however it is
//! trained (docs/sim.md, "Why 5 units fall"). This module finds initial trajectories that a
//! network of h units can reproduce in that respect:
//!
//! 1. [`ActionSubspace::fit`]: the h-dimensional affine subspace that best fits the
//!    demonstration's torques over every training condition, with each torque scaled by its
//!    limit (the principal directions of the scaled torques).
//! 2. [`track_in_subspace`]: DDP on the tracking cost plus w ‖torque outside the subspace‖²
//!    (scaled), with w raised stage by stage and each stage started from the last, then (with
//!    `exact`, the default) DDP with the actions restricted to the subspace exactly, started
//!    from the last stage's tracking controller projected onto it.
//!
//! On the walker this keeps a gait near the subspace, but the exact restriction is fragile
//! (docs/sim.md has the figures).

use cgps_core::ilqg::{self, IlqgParams, IlqgSolution};
use cgps_core::{Cost, CostDerivatives, Dynamics};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};

/// Settings of the restriction (`[task.init.action_subspace]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubspaceParams {
    /// The subspace's dimension h: the policy's hidden units when its one hidden layer is
    /// narrower than the action. Between 1 and m − 1.
    pub dimension: usize,
    /// The penalty weights w of the stages before the exact restriction, in cost units per
    /// scaled torque² per step, each > 0. Default 10, 100, 1000, 10⁴: each stage starts close
    /// enough to the last one's gait that DDP keeps it walking.
    #[serde(default = "default_weights")]
    pub penalty_weights: Vec<f64>,
    /// Finish with DDP restricted to the subspace exactly (default). If false, the last
    /// penalty stage's trajectory is the result: its torques leave the subspace by about
    /// 1/(2w) in scaled torque² per step.
    #[serde(default = "default_exact")]
    pub exact: bool,
}

fn default_exact() -> bool {
    true
}

fn default_weights() -> Vec<f64> {
    vec![10.0, 100.0, 1000.0, 1e4]
}

impl SubspaceParams {
    /// Checks the dimension against the action dimension `m`, and the weights.
    pub fn validate(&self, m: usize) -> Result<()> {
        if self.dimension == 0 || self.dimension >= m {
            return Err(invalid(
                "init.action_subspace.dimension",
                format!(
                    "must be between 1 and {} (the action has {m}), got {}",
                    m.saturating_sub(1),
                    self.dimension
                ),
            ));
        }
        if self.penalty_weights.is_empty() {
            return Err(invalid(
                "init.action_subspace.penalty_weights",
                "needs at least one weight",
            ));
        }
        if self.penalty_weights.iter().any(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(invalid("init.action_subspace.penalty_weights", "must be finite and > 0"));
        }
        Ok(())
    }
}

/// The affine subspace u = c + B v of the torques, v ∈ ℝʰ.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSubspace {
    /// c, the mean torque (N·m).
    pub offset: DVector<f64>,
    /// B = S P (m×h): S the torque limits on the diagonal, P orthonormal principal directions.
    pub basis: DMatrix<f64>,
    /// Pᵀ S⁻¹ (h×m): v = Pᵀ S⁻¹ (u − c) gives the point of the subspace nearest u in scaled
    /// torques.
    pub coordinates: DMatrix<f64>,
    /// S⁻¹ (I − P Pᵀ) S⁻¹: (u − c)ᵀ R (u − c) is the squared scaled distance from the subspace.
    pub outside: DMatrix<f64>,
    /// The variance (per sample, scaled) of the torques along each direction left out, largest
    /// first.
    pub left_out_variance: Vec<f64>,
}

impl ActionSubspace {
    /// The `dimension`-dimensional affine subspace nearest `torques` (least squares after
    /// dividing each torque by its limit in `limits`).
    pub fn fit(torques: &[DVector<f64>], limits: &DVector<f64>, dimension: usize) -> Result<Self> {
        let m = limits.len();
        if torques.len() < 2 {
            return Err(invalid("action subspace", "needs at least two torque samples"));
        }
        if dimension == 0 || dimension >= m {
            return Err(invalid("action subspace", format!("dimension must be in 1..{m}")));
        }
        if limits.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(invalid("action subspace", "torque limits must be finite and > 0"));
        }
        if let Some(u) = torques.iter().find(|u| u.len() != m) {
            return Err(invalid(
                "action subspace",
                format!("a torque of length {} (m = {m})", u.len()),
            ));
        }
        let scaled: Vec<DVector<f64>> = torques.iter().map(|u| u.component_div(limits)).collect();
        let count = scaled.len() as f64;
        let mean = scaled.iter().fold(DVector::zeros(m), |a, u| a + u) / count;
        let mut cov = DMatrix::zeros(m, m);
        for u in &scaled {
            cov += (u - &mean) * (u - &mean).transpose();
        }
        let eig = (cov / count).symmetric_eigen();
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let p = DMatrix::from_fn(m, dimension, |r, c| eig.eigenvectors[(r, order[c])]);
        let s = DMatrix::from_diagonal(limits);
        let s_inv = DMatrix::from_diagonal(&limits.map(|l| 1.0 / l));
        Ok(Self {
            offset: mean.component_mul(limits),
            basis: &s * &p,
            coordinates: p.transpose() * &s_inv,
            outside: &s_inv * (DMatrix::identity(m, m) - &p * p.transpose()) * &s_inv,
            left_out_variance: order[dimension..]
                .iter()
                .map(|&j| eig.eigenvalues[j].max(0.0))
                .collect(),
        })
    }

    /// The subspace's dimension h.
    pub fn dimension(&self) -> usize {
        self.basis.ncols()
    }

    /// u = c + B v.
    pub fn action(&self, v: &DVector<f64>) -> DVector<f64> {
        &self.offset + &self.basis * v
    }

    /// The coordinates v of the point of the subspace nearest u (scaled).
    pub fn coordinates_of(&self, u: &DVector<f64>) -> DVector<f64> {
        &self.coordinates * (u - &self.offset)
    }

    /// The point of the subspace nearest u (scaled).
    pub fn project(&self, u: &DVector<f64>) -> DVector<f64> {
        self.action(&self.coordinates_of(u))
    }

    /// The squared scaled distance of u from the subspace.
    pub fn distance2(&self, u: &DVector<f64>) -> f64 {
        let d = u - &self.offset;
        d.dot(&(&self.outside * &d)).max(0.0)
    }
}

/// A cost plus w (u − c)ᵀ R (u − c): a penalty on the torque outside the subspace. Exact
/// derivatives.
pub struct PenalizedCost<'a> {
    /// The cost penalized.
    pub base: &'a dyn Cost,
    /// The subspace.
    pub subspace: &'a ActionSubspace,
    /// w.
    pub weight: f64,
}

impl Cost for PenalizedCost<'_> {
    fn state_dim(&self) -> usize {
        self.base.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.base.action_dim()
    }
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        self.base.value(t, x, u) + self.weight * self.subspace.distance2(u)
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let mut d = self.base.derivatives(t, x, u);
        d.l = self.value(t, x, u);
        d.l_u += &self.subspace.outside * (u - &self.subspace.offset) * (2.0 * self.weight);
        d.l_uu += &self.subspace.outside * (2.0 * self.weight);
        d
    }
}

/// Dynamics whose actions are the subspace's coordinates v: f(x, c + B v).
pub struct ReducedDynamics<'a> {
    /// The full dynamics.
    pub inner: &'a dyn Dynamics,
    /// The subspace.
    pub subspace: &'a ActionSubspace,
}

impl Dynamics for ReducedDynamics<'_> {
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.subspace.dimension()
    }
    fn step(
        &self,
        t: usize,
        x: &DVector<f64>,
        v: &DVector<f64>,
    ) -> cgps_core::Result<DVector<f64>> {
        cgps_core::check::vector(|| "v".into(), v, self.subspace.dimension())?;
        self.inner.step(t, x, &self.subspace.action(v))
    }
    fn jacobians(
        &self,
        t: usize,
        x: &DVector<f64>,
        v: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        let (f_x, f_u) = self.inner.jacobians(t, x, &self.subspace.action(v))?;
        Some((f_x, f_u * &self.subspace.basis))
    }
}

/// A cost whose actions are the subspace's coordinates v: ℓ(x, c + B v), with the chain rule's
/// exact derivatives.
pub struct ReducedCost<'a> {
    /// The full cost.
    pub inner: &'a dyn Cost,
    /// The subspace.
    pub subspace: &'a ActionSubspace,
}

impl Cost for ReducedCost<'_> {
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.subspace.dimension()
    }
    fn value(&self, t: usize, x: &DVector<f64>, v: &DVector<f64>) -> f64 {
        self.inner.value(t, x, &self.subspace.action(v))
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, v: &DVector<f64>) -> CostDerivatives {
        let b = &self.subspace.basis;
        let d = self.inner.derivatives(t, x, &self.subspace.action(v));
        CostDerivatives {
            l: d.l,
            l_x: d.l_x,
            l_u: b.transpose() * d.l_u,
            l_xx: d.l_xx,
            l_uu: b.transpose() * d.l_uu * b,
            l_ux: b.transpose() * d.l_ux,
        }
    }
}

/// DDP on `cost` from the open-loop rollout of `u_init`, with the torques driven into
/// `subspace`: one stage per weight of `settings.penalty_weights` on the [`PenalizedCost`]
/// (each from the last stage's actions), then, if `settings.exact`, DDP on the
/// [`ReducedDynamics`] ([`restrict`]). The exact solution is in full torques: u_t = c + B v_t,
/// K_t = B K_v,t, k_t = B k_v,t (every action of it lies in the subspace).
pub fn track_in_subspace(
    dynamics: &dyn Dynamics,
    cost: &dyn Cost,
    x0: &DVector<f64>,
    u_init: &[DVector<f64>],
    subspace: &ActionSubspace,
    settings: &SubspaceParams,
    params: &IlqgParams,
) -> Result<IlqgSolution> {
    let stage = penalty_stages(
        dynamics,
        cost,
        x0,
        u_init,
        subspace,
        &settings.penalty_weights,
        params,
        |_, _| {},
    )?;
    if settings.exact { restrict(dynamics, cost, x0, subspace, &stage, params) } else { Ok(stage) }
}

/// The penalty stages of [`track_in_subspace`]: DDP on the [`PenalizedCost`] for each weight
/// in turn, from the open-loop rollout of `u_init` and then of the last stage's actions,
/// calling `each(weight, solution)` after every stage. Returns the last stage's solution.
#[allow(clippy::too_many_arguments)]
pub fn penalty_stages(
    dynamics: &dyn Dynamics,
    cost: &dyn Cost,
    x0: &DVector<f64>,
    u_init: &[DVector<f64>],
    subspace: &ActionSubspace,
    weights: &[f64],
    params: &IlqgParams,
    mut each: impl FnMut(f64, &IlqgSolution),
) -> Result<IlqgSolution> {
    let mut stage: Option<IlqgSolution> = None;
    for &weight in weights {
        let penalized = PenalizedCost { base: cost, subspace, weight };
        let start = stage.as_ref().map_or(u_init, |s| &s.u);
        let solution = ilqg::optimize(dynamics, &penalized, x0, start, params)?;
        each(weight, &solution);
        stage = Some(solution);
    }
    stage
        .ok_or_else(|| invalid("init.action_subspace.penalty_weights", "needs at least one weight"))
}

/// DDP on `cost` with the actions restricted to `subspace` exactly, started from
/// `stage`'s tracking controller with its torques projected ([`projected_tracking`]). The
/// solution is in full torques, as [`track_in_subspace`]'s.
pub fn restrict(
    dynamics: &dyn Dynamics,
    cost: &dyn Cost,
    x0: &DVector<f64>,
    subspace: &ActionSubspace,
    stage: &IlqgSolution,
    params: &IlqgParams,
) -> Result<IlqgSolution> {
    let v_init = projected_tracking(dynamics, subspace, stage, x0)?.v;
    let reduced = ReducedDynamics { inner: dynamics, subspace };
    let reduced_cost = ReducedCost { inner: cost, subspace };
    let sol = ilqg::optimize(&reduced, &reduced_cost, x0, &v_init, params)?;
    let b = &subspace.basis;
    Ok(IlqgSolution {
        u: sol.u.iter().map(|v| subspace.action(v)).collect(),
        big_k: sol.big_k.iter().map(|k| b * k).collect(),
        k: sol.k.iter().map(|k| b * k).collect(),
        ..sol
    })
}

/// The rollout from `x0` of `solution`'s tracking controller û_t + K_t (x_t − x̂_t) with its
/// torques projected onto `subspace`. (Its open-loop actions, projected, drift off its gait
/// within a stride: the walker is unstable without feedback.)
pub fn projected_tracking(
    dynamics: &dyn Dynamics,
    subspace: &ActionSubspace,
    solution: &IlqgSolution,
    x0: &DVector<f64>,
) -> Result<ProjectedRollout> {
    let horizon = solution.u.len();
    let mut xs = vec![x0.clone()];
    let mut vs = Vec::with_capacity(horizon);
    for t in 0..horizon {
        let u = &solution.u[t] + &solution.big_k[t] * (&xs[t] - &solution.x[t]);
        vs.push(subspace.coordinates_of(&u));
        if t + 1 < horizon {
            xs.push(dynamics.step(t, &xs[t], &subspace.action(&vs[t]))?);
        }
    }
    Ok(ProjectedRollout { x: xs, v: vs })
}

/// A rollout with actions in the subspace's coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectedRollout {
    /// The states x_0..x_{T−1}.
    pub x: Vec<DVector<f64>>,
    /// The actions' coordinates v_0..v_{T−1} (u_t = c + B v_t).
    pub v: Vec<DVector<f64>>,
}
