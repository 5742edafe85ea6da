//! One condition's pool of sample paths as Φ sees it, and the policy's log likelihood of them.

use super::*;

/// One condition's pool as the objective sees it; rows are (path j, step t) at row j·T + t.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PathPool {
    /// T, the steps of every path.
    pub(crate) horizon: usize,
    /// x_t^j in the world frame, N·T × n.
    pub(crate) states: DMatrix<f64>,
    /// u_t^j, N·T × m.
    pub(crate) actions: DMatrix<f64>,
    /// ℓ_t^j, N·T.
    pub(crate) costs: Vec<f64>,
    /// log q(ζ^j_{0:t}), the log density of the sampling mixture of the prefix up to and
    /// including step t (nats), N·T.
    pub(crate) log_q: Vec<f64>,
}

impl PathPool {
    /// A pool of N = rows / T ≥ 1 paths; every row count must be N·T and every value finite.
    pub(crate) fn new(
        horizon: usize,
        states: DMatrix<f64>,
        actions: DMatrix<f64>,
        costs: Vec<f64>,
        log_q: Vec<f64>,
    ) -> Result<Self> {
        let pool = Self { horizon, states, actions, costs, log_q };
        pool.check()?;
        Ok(pool)
    }

    /// N, the number of paths.
    pub(crate) fn paths(&self) -> usize {
        self.states.nrows() / self.horizon.max(1)
    }

    /// The checks of [`Self::new`]; repeated by [`PhiObjective::new`] since the fields are
    /// open to the crate.
    pub(super) fn check(&self) -> Result<()> {
        if self.horizon == 0 {
            return Err(CoreError::InvalidParameter {
                name: "path pool horizon".into(),
                reason: "must be at least 1".into(),
            });
        }
        let rows = self.states.nrows();
        if rows == 0 {
            return Err(CoreError::Empty { what: "path pool (no paths)".into() });
        }
        if !rows.is_multiple_of(self.horizon) {
            return Err(CoreError::DimensionMismatch {
                what: "path pool states rows".into(),
                expected: format!("a multiple of T = {}", self.horizon),
                got: rows.to_string(),
            });
        }
        let per_row = |what: &str, len: usize| {
            if len == rows {
                Ok(())
            } else {
                Err(CoreError::DimensionMismatch {
                    what: format!("path pool {what}"),
                    expected: format!("{rows} rows"),
                    got: format!("{len} rows"),
                })
            }
        };
        per_row("actions", self.actions.nrows())?;
        per_row("costs", self.costs.len())?;
        per_row("log_q", self.log_q.len())?;
        check::finite(|| "path pool states".into(), self.states.as_slice())?;
        check::finite(|| "path pool actions".into(), self.actions.as_slice())?;
        check::finite(|| "path pool costs".into(), &self.costs)?;
        check::finite(|| "path pool log_q".into(), &self.log_q)
    }
}

/// log π(u|x) of every row of `states` (N×n, world frame) and `actions` (N×m), batched over
/// the rows and with the policy's mirror respected.
///
/// The shapes are the caller's to match (n = the policy's state dimension, m its action
/// dimension, the same N); [`PathPool::new`] and [`PhiObjective::new`] check them for a pool.
pub(crate) fn log_likelihood(
    policy: &GaussianMlpPolicy,
    states: &DMatrix<f64>,
    actions: &DMatrix<f64>,
) -> Vec<f64> {
    let perm = action_perm(policy);
    let chunks = chunks_of(policy, &perm, states, actions);
    let s: Vec<f64> = policy.sigma_diag().iter().map(|v| v.ln()).collect();
    let noise = Noise::new(&s);
    let mut works: Vec<ChunkWork> = chunks.iter().map(|c| ChunkWork::new(policy, c, 0)).collect();
    works.par_iter_mut().zip(chunks.par_iter()).for_each(|(work, chunk)| {
        forward(policy, &noise, &perm, chunk, work);
    });
    works.iter().flat_map(|w| w.log_pi.iter().copied()).collect()
}

/// The optimization variables of Φ at `policy`: θ (layout of [`GaussianMlpPolicy::params`])
/// followed by s_k = ln σ_k.
pub(crate) fn phi_params(policy: &GaussianMlpPolicy) -> Vec<f64> {
    let mut params = policy.params().as_slice().to_vec();
    params.extend(policy.sigma_diag().iter().map(|v| v.ln()));
    params
}
