//! The policy-search methods, one module each, behind one trait.
//!
//! | module | method |
//! |---|---|
//! | [`constrained`] | constrained guided policy search (Algorithm 1) |
//! | [`no_constraint`] | its ablation with λ held at 0 |
//! | [`cost_weighted_regression`] | the cost-weighted regression baseline (Section 4.1) |
//! | [`dagger`] | the DAGGER baseline (Section 4.1) |
//! | [`isgps`] | importance-sampled GPS and its adapted variant (Levine & Koltun 2013) |
//! | `isgps_objective` | ISGPS's importance-sampled objective Φ(θ), its gradient and minimization |
//! | [`variational`] | variational GPS (Levine & Koltun 2013) |
//! | [`trajectory_set`] | the training set from q_i's samples, shared by the first two |
//! | [`tube`] | q's tube, an option of the first two |
//!
//! A method decides what each iteration's jobs compute ([`Method::work`]), how their results
//! become the policy's training set ([`Method::training_set`]), whether it sets Σπ itself,
//! and whether λ is raised by Eq. 2. The run state ([`super::Cgps`]) does everything else the
//! same for every method: it dispatches the jobs, checks their results, fits the policy,
//! estimates the KL, evaluates and records. Adding a method means a module here, a variant of
//! [`super::Algorithm`] and one arm in [`MethodState`].

pub mod constrained;
pub mod cost_weighted_regression;
pub mod dagger;
pub mod isgps;
pub(crate) mod isgps_objective;
pub mod no_constraint;
pub mod trajectory_set;
pub mod tube;
pub mod variational;

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

pub use tube::TubeParams;

use super::job::{JobWork, TrajectoryResult};
use super::state::RunState;
use super::{Algorithm, CgpsConfig};
use crate::error::Result;
use crate::fit::{self, FitData, FitReport};
use crate::policy::GaussianMlpPolicy;

/// One policy-search method: what it asks of the workers and how it learns from their results.
pub(crate) trait Method {
    /// The work of condition `i`'s job in the run's current iteration.
    fn work(&self, run: &RunState, i: usize) -> JobWork;

    /// Prepares the iteration's results for the fit and the KL estimates; by default they are
    /// used as they came.
    fn prepare(&self, _run: &RunState, _results: &mut [TrajectoryResult]) -> Result<()> {
        Ok(())
    }

    /// The policy's training set from the iteration's (prepared) results. A method that
    /// aggregates data across iterations keeps it in its own state.
    fn training_set(&mut self, run: &RunState, results: &[TrajectoryResult]) -> Result<FitData>;

    /// Σπ's diagonal after the mean is fitted to `data`, for a method that sets it itself;
    /// `None` keeps the fit's own.
    fn sigma(&self, _policy: &GaussianMlpPolicy, _data: &FitData) -> Option<DVector<f64>> {
        None
    }

    /// Whether λ is raised by Eq. 2 after the fit.
    fn raises_duals(&self) -> bool {
        false
    }

    /// Updates the policy from the iteration's (prepared) results. By default this is the
    /// weighted supervised fit of Section 3.2 on [`Self::training_set`], with Σπ from
    /// [`Self::sigma`] when the method sets it; a method that optimizes another objective
    /// (ISGPS's importance-sampled one) replaces it.
    fn update_policy(
        &mut self,
        run: &RunState,
        results: &[TrajectoryResult],
        policy: &mut GaussianMlpPolicy,
    ) -> Result<PolicyUpdate> {
        let data = self.training_set(run, results)?;
        let report = fit::fit_policy(policy, &data, &run.config.fit)?;
        if let Some(sigma) = self.sigma(policy, &data) {
            policy.set_sigma_diag(sigma)?;
        }
        Ok(PolicyUpdate { report, effective_sample_size: Vec::new() })
    }
}

/// What a policy update did.
#[derive(Debug, Clone)]
pub(crate) struct PolicyUpdate {
    /// The optimization's report (for ISGPS, of the minimization of Φ).
    pub(crate) report: FitReport,
    /// The effective sample size of the importance weights per condition and time step at the
    /// new policy; empty for the methods without importance weights.
    pub(crate) effective_sample_size: Vec<Vec<f64>>,
}

/// The method of a run with its own state, as checkpointed with the run.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum MethodState {
    Cgps(constrained::ConstrainedGps),
    NoConstraint(no_constraint::NoConstraint),
    CostWeightedRegression(cost_weighted_regression::CostWeightedRegression),
    Dagger(dagger::Dagger),
    Isgps(isgps::Isgps),
    Vgps(variational::VariationalGps),
}

impl MethodState {
    /// A fresh method for the run's algorithm.
    pub fn new(config: &CgpsConfig) -> Self {
        match config.algorithm {
            Algorithm::Cgps => Self::Cgps(constrained::ConstrainedGps),
            Algorithm::NoConstraint => Self::NoConstraint(no_constraint::NoConstraint),
            Algorithm::CostWeightedRegression => {
                Self::CostWeightedRegression(cost_weighted_regression::CostWeightedRegression)
            }
            Algorithm::Dagger => Self::Dagger(dagger::Dagger::default()),
            Algorithm::Isgps => Self::Isgps(isgps::Isgps::new(false, config)),
            Algorithm::IsgpsAdapted => Self::Isgps(isgps::Isgps::new(true, config)),
            Algorithm::Vgps => Self::Vgps(variational::VariationalGps::default()),
        }
    }

    /// The method.
    pub fn get(&self) -> &dyn Method {
        match self {
            Self::Cgps(m) => m,
            Self::NoConstraint(m) => m,
            Self::CostWeightedRegression(m) => m,
            Self::Dagger(m) => m,
            Self::Isgps(m) => m,
            Self::Vgps(m) => m,
        }
    }

    /// The method, to change its state.
    pub fn get_mut(&mut self) -> &mut dyn Method {
        match self {
            Self::Cgps(m) => m,
            Self::NoConstraint(m) => m,
            Self::CostWeightedRegression(m) => m,
            Self::Dagger(m) => m,
            Self::Isgps(m) => m,
            Self::Vgps(m) => m,
        }
    }
}
