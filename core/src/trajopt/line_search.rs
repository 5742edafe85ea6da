//! The line search of Algorithm 2, lines 6–10: rollouts of u_t = û_t + α k_t + K_t (x_t − x̂_t)
//! on the real dynamics, accepted when the Lagrangian improves.
//!
//! The merit is the part of L(q) that the mean changes, with K_t, A_t and S_t held fixed (the
//! paper's L(τ̂', K, A)): Σ_t ℓ_t(x̂'_t, û'_t) + Σ_t λ_t KL_t. In KL_t the policy mean μπ_t is
//! evaluated at the candidate nominal, while the policy Jacobian μπ_x,t of the feedback term
//! ½ tr(A_t⁻¹ (K_t − μπ_x,t) S_t (K_t − μπ_x,t)ᵀ) stays the one of the old nominal, as in the
//! mean pass (Eq. 3–5 hold μπ_x fixed). That term is the covariance pass's to reduce, by
//! choosing K_t at the new nominal; letting the candidate's μπ_x into it rewards a step for
//! reaching states where the policy's gain happens to be closer to the old K_t. With a
//! nonlinear policy that reward can outweigh large increases of the cost and of the mean
//! mismatch, for example where a saturated policy's Jacobian is small (docs/RESULTS.md,
//! "Walker", has a case). The covariance part ½ tr(Σ_t ℓ_xu,xu) and the entropy are
//! left out because they only change through relinearization, which the covariance pass
//! accounts for afterwards.

use std::time::Instant;

use nalgebra::DVector;

use crate::cost::{Cost, trajectory_cost};
use crate::dynamics::Dynamics;
use crate::error::{CoreError, Result};
use crate::sampling::{RolloutEnd, rollout_until};
use crate::trajectory::TrajectoryDistribution;

use super::backward::MeanPass;
use super::lagrangian::{CovarianceFactors, kl_step};
use super::policy_terms::{PolicySource, PolicyTerms};

/// The relative margin above the merit to beat at which a candidate's partial cost rejects it.
const REJECTION_SLACK: f64 = 1e-9;

/// The accepted step, or α = 0 with the old nominal when no step improved the merit.
#[derive(Debug, Clone, PartialEq)]
pub struct LineSearchOutcome {
    /// The accepted α (0 when every trial was rejected).
    pub alpha: f64,
    /// How many rollouts were tried.
    pub trials: usize,
    /// The new nominal states.
    pub x: Vec<DVector<f64>>,
    /// The new nominal actions.
    pub u: Vec<DVector<f64>>,
    /// The merit at the old nominal.
    pub merit_before: f64,
    /// The merit at the accepted nominal.
    pub merit_after: f64,
    /// Physics steps of the rollouts (a failed or rejected rollout counts the steps it ran).
    pub rollout_steps: usize,
    /// Candidates rejected before the end of their rollout, their cost so far being already
    /// above the merit to beat.
    pub rejected_early: usize,
    /// Evaluations of the policy terms along a candidate.
    pub policy_evaluations: usize,
    /// Seconds spent in the candidates' merits.
    pub merit_seconds: f64,
}

/// What the merit needs besides the candidate trajectory.
pub struct Merit<'a> {
    /// The cost.
    pub cost: &'a dyn Cost,
    /// The current distribution (its K_t, A_t, S_t are held fixed).
    pub q: &'a TrajectoryDistribution,
    /// A_t⁻¹ and log|A_t| of q.
    pub factors: &'a CovarianceFactors,
    /// The policy and λ_t, if the iteration is constrained.
    pub policy: Option<(PolicySource<'a>, &'a [f64])>,
}

impl Merit<'_> {
    /// Σ_t ℓ_t(x_t, u_t) + Σ_t λ_t KL_t at the nominal (x, u), with `terms` when already known
    /// (at q's own nominal). For any other nominal, the policy mean is evaluated at (x, u) and
    /// the policy Jacobian is taken from `jacobian_from`, the terms at q's nominal (see the
    /// module documentation); `jacobian_from` is ignored when `terms` is given.
    pub fn evaluate(
        &self,
        x: &[DVector<f64>],
        u: &[DVector<f64>],
        terms: Option<&PolicyTerms>,
        jacobian_from: Option<&PolicyTerms>,
    ) -> Result<f64> {
        let mut total = trajectory_cost(self.cost, x, u);
        if let Some((source, lambda)) = &self.policy {
            let owned;
            let terms = match terms {
                Some(terms) => terms,
                None => {
                    let mut at_candidate = source.evaluate(x, self.q.s_cov())?;
                    if let Some(base) = jacobian_from {
                        at_candidate.mu_x.clone_from(&base.mu_x);
                    }
                    owned = at_candidate;
                    &owned
                }
            };
            for t in 0..x.len() {
                let (a_inv, log_det) = (&self.factors.a_inv[t], self.factors.log_det_a[t]);
                total += lambda[t]
                    * kl_step(
                        &u[t],
                        &self.q.big_k()[t],
                        &self.q.s_cov()[t],
                        a_inv,
                        log_det,
                        terms,
                        t,
                    );
            }
        }
        if !total.is_finite() {
            return Err(CoreError::NonFinite { what: "line-search merit".into() });
        }
        Ok(total)
    }
}

impl Merit<'_> {
    /// Σ_t λ_t KL_t with the action mismatch δ_t = û_t − μπ_t set to zero: the least the
    /// policy part of the merit can be for any candidate. Only δ_t depends on the candidate
    /// (μπ_x,t comes from the old nominal, see the module documentation), and it enters KL_t
    /// as ½ δ_tᵀ A_t⁻¹ δ_t ≥ 0. Zero without a policy.
    fn kl_floor(&self, terms_before: Option<&PolicyTerms>) -> f64 {
        let (Some((_, lambda)), Some(terms)) = (&self.policy, terms_before) else { return 0.0 };
        let q = self.q;
        (0..q.horizon())
            .map(|t| {
                let (a_inv, log_det) = (&self.factors.a_inv[t], self.factors.log_det_a[t]);
                lambda[t]
                    * kl_step(&terms.mu[t], &q.big_k()[t], &q.s_cov()[t], a_inv, log_det, terms, t)
            })
            .sum()
    }
}

/// Tries each α of `alphas` in order from x_0 = the initial mean; accepts the first candidate
/// whose merit is below the old one. A candidate whose rollout fails in the dynamics or whose
/// merit is not finite is rejected, and so is one whose cost so far already exceeds the old
/// merit when the cost is non-negative ([`Cost::non_negative`]): it could not end below it.
pub fn line_search(
    dynamics: &dyn Dynamics,
    merit: &Merit<'_>,
    pass: &MeanPass,
    alphas: &[f64],
    terms_before: Option<&PolicyTerms>,
) -> Result<LineSearchOutcome> {
    let q = merit.q;
    let merit_before = merit.evaluate(q.x_hat(), q.u_hat(), terms_before, None)?;
    let mut outcome = LineSearchOutcome {
        alpha: 0.0,
        trials: 0,
        x: q.x_hat().to_vec(),
        u: q.u_hat().to_vec(),
        merit_before,
        merit_after: merit_before,
        rollout_steps: 0,
        rejected_early: 0,
        policy_evaluations: 0,
        merit_seconds: 0.0,
    };
    // A candidate's merit is bounded from below by the cost of its first steps plus the part
    // of Σ_t λ_t KL_t that no candidate can change, when ℓ_t ≥ 0: once that bound exceeds the
    // merit to beat, the candidate is rejected without simulating the rest. The slack covers
    // the round-off between the bound's KL terms and the merit's, so that every candidate
    // that would be accepted on its whole rollout still is.
    let bound = merit.cost.non_negative().then(|| {
        merit_before - merit.kl_floor(terms_before) + REJECTION_SLACK * (1.0 + merit_before.abs())
    });
    for &alpha in alphas {
        outcome.trials += 1;
        let mut controller = |t: usize, x: &DVector<f64>| {
            &q.u_hat()[t] + &pass.k[t] * alpha + &pass.big_k[t] * (x - &q.x_hat()[t])
        };
        let mut partial = 0.0;
        let mut stop = |t: usize, x: &DVector<f64>, u: &DVector<f64>| match bound {
            Some(bound) => {
                partial += merit.cost.value(t, x, u);
                partial > bound
            }
            None => false,
        };
        let end =
            rollout_until(dynamics, q.initial().mean(), q.horizon(), &mut controller, &mut stop);
        let (x, u) = match end {
            Ok(RolloutEnd::Finished(x, u)) => (x, u),
            Ok(RolloutEnd::Stopped { t }) => {
                outcome.rollout_steps += t;
                outcome.rejected_early += 1;
                continue;
            }
            Err(CoreError::Dynamics { t, .. }) => {
                outcome.rollout_steps += t + 1;
                continue;
            }
            Err(CoreError::NonFinite { .. }) => continue,
            Err(e) => return Err(e),
        };
        outcome.rollout_steps += q.horizon() - 1;
        outcome.policy_evaluations += usize::from(merit.policy.is_some());
        let clock = Instant::now();
        let value = merit.evaluate(&x, &u, None, terms_before);
        outcome.merit_seconds += clock.elapsed().as_secs_f64();
        let value = match value {
            Ok(v) => v,
            Err(CoreError::NonFinite { .. }) => continue,
            Err(e) => return Err(e),
        };
        if value < merit_before {
            outcome.alpha = alpha;
            outcome.x = x;
            outcome.u = u;
            outcome.merit_after = value;
            break;
        }
    }
    Ok(outcome)
}
