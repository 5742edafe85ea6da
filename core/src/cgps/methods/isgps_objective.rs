//! Φ(θ), the importance-sampled objective of ISGPS (guided policy search, Levine & Koltun,
//! ICML 2013), its gradient, and its minimization by L-BFGS.
//!
//! Per condition a pool of N sample paths ζ^j with per-step costs ℓ_t^j and the log density
//! log q(ζ^j_{0:t}) of the sampling mixture of every path prefix. For π(u|x) = N(μ_θ(x),
//! diag(σ²)) with s_k = ln σ_k:
//!
//!   log w_t^j = Σ_{t'≤t} log π(u_{t'}^j | x_{t'}^j) − log q(ζ^j_{0:t}),
//!   Z_t = Σ_j w_t^j,   ŵ_t^j = w_t^j / Z_t,
//!   Φ(θ, s) = Σ_c Σ_t [ Σ_j ŵ_t^j ℓ_t^j − w_r log Z_t ] + ½·l2·‖W‖²,
//!
//! with the L2 term on the weight matrices only. The weights span hundreds of orders of
//! magnitude, so ŵ and log Z are computed from log w (a softmax shifted by its maximum).
//!
//! The gradient: ∂Φ/∂(log w_t^j) = g_t^j = ŵ_t^j (ℓ_t^j − Σ_i ŵ_t^i ℓ_t^i − w_r), and log w_t^j
//! holds log π at every t' ≤ t, so the row (j, t') enters with c_{t'}^j = Σ_{t≥t'} g_t^j:
//!
//!   ∂Φ/∂(θ, s) = Σ_rows c · ∂ log π(u | x)/∂(θ, s)   (+ the L2 term),
//!   ∂ log π/∂μ_k = (u_k − μ_k)/σ_k²,   ∂ log π/∂s_k = (u_k − μ_k)²/σ_k² − 1.
//!
//! One evaluation is a forward pass over every (path, step) row, the weights and c per
//! condition, then one backward pass. The c of a row depends on every row of its condition,
//! so each chunk keeps its own pass buffers from the forward to the backward pass (a buffer
//! per thread would have been overwritten by the chunks after it). As in `fit/objective.rs`,
//! the rows are cut into fixed chunks, each computed by one rayon task into its own buffers,
//! and summed in index order: the result is the same bits for any number of threads.
//!
//! With a [`Mirror`](crate::policy::Mirror), a row whose switch entry is > 0 enters the network
//! as P_x x and μ = P_a o. Since P_a is an involution, Σ_k (u_k − μ_k)²/σ_k² = Σ_k (u_{a[k]} −
//! o_k)²/σ_{a[k]}²: in the network's frame such a row's target is u'_k = u_{a[k]} with
//! precision 1/σ_{a[k]}², and output k's ∂/∂s goes to s_{a[k]}. σ stays in the world frame.

use std::sync::Mutex;

use argmin::core::{CostFunction, Error as ArgminError, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::check;
use crate::error::{CoreError, Result};
use crate::policy::{BatchPass, GaussianMlpPolicy};
use crate::policy_linearization::PolicyLinearization;

/// Rows per chunk: large enough for efficient matrix products in the hidden layers, small
/// enough that a chunk's activations stay in a core's cache (the fit's choice).
const CHUNK: usize = 1024;

/// ½ ln 2π.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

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
    fn check(&self) -> Result<()> {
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

/// Rows of one pool in the batched pass's layout, at most [`CHUNK`] of them (a chunk never
/// spans two pools).
struct Chunk {
    /// Normalized network inputs of the rows in the network's frame, d × c.
    x: DMatrix<f64>,
    /// u' (u'_k = u_{a[k]} on a mirrored row, u elsewhere), m × c column-major.
    target: Vec<f64>,
    /// Whether each row is seen mirrored.
    mirrored: Vec<bool>,
}

/// A chunk's buffers, kept from the forward to the backward pass.
struct ChunkWork {
    pass: BatchPass,
    /// r' = u' − o, the residuals in the network's frame, m × c column-major.
    res: Vec<f64>,
    /// log π of every row.
    log_pi: Vec<f64>,
    /// The chunk's part of ∂Φ/∂(θ, s).
    grad: Vec<f64>,
}

impl ChunkWork {
    /// Buffers for `chunk` and a gradient of `variables` entries (0 when only log π is needed).
    fn new(policy: &GaussianMlpPolicy, chunk: &Chunk, variables: usize) -> Self {
        let c = chunk.mirrored.len();
        Self {
            pass: BatchPass::new(policy, c),
            res: vec![0.0; chunk.target.len()],
            log_pi: vec![0.0; c],
            grad: vec![0.0; variables],
        }
    }
}

/// The σ-dependent constants of one evaluation, from s = ln σ.
struct Noise {
    /// 1/σ_k² = e^{−2 s_k}.
    prec: Vec<f64>,
    /// −Σ_k s_k − (m/2) ln 2π, the part of log π that does not depend on the row.
    log_norm: f64,
}

impl Noise {
    /// The constants for s = ln σ (m entries).
    fn new(s: &[f64]) -> Self {
        let prec = s.iter().map(|v| (-2.0 * v).exp()).collect();
        let log_norm = -s.iter().sum::<f64>() - s.len() as f64 * HALF_LN_2PI;
        Self { prec, log_norm }
    }
}

/// The action permutation a of the policy's mirror; the identity without one.
fn action_perm(policy: &GaussianMlpPolicy) -> Vec<usize> {
    match policy.mirror() {
        Some(mirror) => mirror.action.clone(),
        None => (0..policy.action_dim()).collect(),
    }
}

/// The rows of `states` and `actions` in chunks of the network's frame.
fn chunks_of(
    policy: &GaussianMlpPolicy,
    perm: &[usize],
    states: &DMatrix<f64>,
    actions: &DMatrix<f64>,
) -> Vec<Chunk> {
    let rows = states.nrows();
    let m = actions.ncols();
    let mirrored_states = policy.mirror().map(|mirror| mirror.states_of(states));
    let network_states = mirrored_states.as_ref().unwrap_or(states);
    (0..rows)
        .step_by(CHUNK)
        .map(|start| {
            let c = CHUNK.min(rows - start);
            let mirrored: Vec<bool> = (start..start + c)
                .map(|r| policy.mirror().is_some_and(|mirror| states[(r, mirror.switch)] > 0.0))
                .collect();
            let mut target = Vec::with_capacity(m * c);
            for (r, &flip) in (start..).zip(&mirrored) {
                target.extend((0..m).map(|k| actions[(r, if flip { perm[k] } else { k })]));
            }
            let x = policy.normalized_inputs(&network_states.rows(start, c).into_owned());
            Chunk { x, target, mirrored }
        })
        .collect()
}

/// The forward pass of one chunk: the residuals r' and log π of every row.
fn forward(
    policy: &GaussianMlpPolicy,
    noise: &Noise,
    perm: &[usize],
    chunk: &Chunk,
    work: &mut ChunkWork,
) {
    work.pass.forward_hidden(policy, &chunk.x);
    let last = policy.output_layer();
    let (m, h) = last.weight.shape();
    // W is column-major: column i (the weights of hidden unit i) at [i*m .. (i+1)*m].
    let w = last.weight.as_slice();
    let b = last.bias.as_slice();
    let hidden = work.pass.last_hidden();
    let rows = hidden
        .act
        .chunks_exact(h)
        .zip(&chunk.mirrored)
        .zip(chunk.target.chunks_exact(m))
        .zip(work.res.chunks_exact_mut(m))
        .zip(work.log_pi.iter_mut());
    for ((((a, &flip), u), res), log_pi) in rows {
        for ((r_k, &u_k), &b_k) in res.iter_mut().zip(u).zip(b) {
            *r_k = u_k - b_k;
        }
        for (w_i, &a_i) in w.chunks_exact(m).zip(a) {
            for (r_k, &w_ki) in res.iter_mut().zip(w_i) {
                *r_k -= w_ki * a_i;
            }
        }
        let mut lp = noise.log_norm;
        for (k, &r_k) in res.iter().enumerate() {
            lp -= 0.5 * r_k * r_k * noise.prec[if flip { perm[k] } else { k }];
        }
        *log_pi = lp;
    }
}

/// The backward pass of one chunk after its [`forward`]: ∂/∂(θ, s) of Σ_rows c · log π into
/// `work.grad`, with `c` the chunk's rows' coefficients.
fn backward(
    policy: &GaussianMlpPolicy,
    noise: &Noise,
    perm: &[usize],
    chunk: &Chunk,
    c: &[f64],
    work: &mut ChunkWork,
) {
    let last = policy.output_layer();
    let (m, h) = last.weight.shape();
    let w = last.weight.as_slice();
    let ChunkWork { pass, res, grad, .. } = work;
    let (g_theta, g_s) = grad.split_at_mut(policy.num_params());
    let offset = g_theta.len() - w.len() - m;
    let (g_w, g_b) = g_theta[offset..].split_at_mut(w.len());
    g_w.fill(0.0);
    g_b.fill(0.0);
    g_s.fill(0.0);
    // d = ∂(c log π)/∂o of one row.
    let mut d = vec![0.0; m];
    let hidden = pass.last_hidden();
    let rows = hidden
        .act
        .chunks_exact(h)
        .zip(hidden.slope.chunks_exact(h))
        .zip(hidden.delta.chunks_exact_mut(h))
        .zip(&chunk.mirrored)
        .zip(res.chunks_exact(m))
        .zip(c);
    for (((((a, slope), delta), &flip), r), &c_row) in rows {
        for (k, (d_k, &r_k)) in d.iter_mut().zip(r).enumerate() {
            let j = if flip { perm[k] } else { k };
            let scaled = r_k * noise.prec[j];
            *d_k = c_row * scaled;
            g_s[j] += c_row * (r_k * scaled - 1.0);
            g_b[k] += *d_k;
        }
        let columns = w.chunks_exact(m).zip(g_w.chunks_exact_mut(m));
        for ((((w_i, g_i), &a_i), &s_i), delta_i) in columns.zip(a).zip(slope).zip(delta.iter_mut())
        {
            let mut back = 0.0;
            for ((g, &w_ki), &d_k) in g_i.iter_mut().zip(w_i).zip(&d) {
                *g += d_k * a_i;
                back += w_ki * d_k;
            }
            *delta_i = back * s_i;
        }
    }
    pass.backward_hidden(policy, &chunk.x, g_theta);
}

/// ŵ = softmax(log w) into `w_hat`, returning log Z = log Σ_j e^{log w_j}. Shifted by the
/// largest log w, so that neither e^{log w} nor Z overflows or underflows to 0.
fn softmax(log_w: &[f64], w_hat: &mut [f64]) -> f64 {
    let max = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut sum = 0.0;
    for (w, &l) in w_hat.iter_mut().zip(log_w) {
        *w = (l - max).exp();
        sum += *w;
    }
    for w in w_hat.iter_mut() {
        *w /= sum;
    }
    max + sum.ln()
}

/// One condition's pool without the rows the chunks hold.
struct Condition {
    /// T.
    horizon: usize,
    /// N.
    paths: usize,
    /// ℓ_t^j at row j·T + t.
    costs: Vec<f64>,
    /// log q(ζ^j_{0:t}) at row j·T + t.
    log_q: Vec<f64>,
}

impl Condition {
    /// Calls `f(t, ŵ_t, log Z_t)` for every step, from the condition's rows' log π.
    fn for_each_step(&self, log_pi: &[f64], mut f: impl FnMut(usize, &[f64], f64)) {
        let (n, big_t) = (self.paths, self.horizon);
        let mut cum = vec![0.0; n];
        let mut log_w = vec![0.0; n];
        let mut w_hat = vec![0.0; n];
        for t in 0..big_t {
            for (j, (cum_j, log_w_j)) in cum.iter_mut().zip(&mut log_w).enumerate() {
                let row = j * big_t + t;
                *cum_j += log_pi[row];
                *log_w_j = *cum_j - self.log_q[row];
            }
            let log_z = softmax(&log_w, &mut w_hat);
            f(t, &w_hat, log_z);
        }
    }

    /// The condition's Σ_t [Σ_j ŵ ℓ − w_r log Z_t], with every row's c written into `c`.
    fn phi(&self, log_pi: &[f64], w_r: f64, c: &mut [f64]) -> f64 {
        let big_t = self.horizon;
        let mut phi = 0.0;
        self.for_each_step(log_pi, |t, w_hat, log_z| {
            let ell = |j: usize| self.costs[j * big_t + t];
            let ell_bar: f64 = w_hat.iter().enumerate().map(|(j, w)| w * ell(j)).sum();
            phi += ell_bar - w_r * log_z;
            for (j, w) in w_hat.iter().enumerate() {
                c[j * big_t + t] = w * (ell(j) - ell_bar - w_r);
            }
        });
        // c_{t'} = Σ_{t≥t'} g_t along each path.
        for path in c.chunks_exact_mut(big_t) {
            let mut acc = 0.0;
            for v in path.iter_mut().rev() {
                acc += *v;
                *v = acc;
            }
        }
        phi
    }

    /// The effective sample size 1 / Σ_j ŵ_t^j² = (Σ_j w)² / Σ_j w² of every step.
    fn ess(&self, log_pi: &[f64]) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.horizon);
        self.for_each_step(log_pi, |_, w_hat, _| {
            out.push(1.0 / w_hat.iter().map(|w| w * w).sum::<f64>());
        });
        out
    }
}

/// The mutable part of the objective: the working policy, the chunk buffers, the last
/// evaluation.
struct WorkState {
    policy: GaussianMlpPolicy,
    works: Vec<ChunkWork>,
    /// (params, Φ, ∇Φ) of the last [`PhiObjective::evaluate`].
    last: Option<(Vec<f64>, f64, Vec<f64>)>,
}

/// Φ of a set of pools for a fixed architecture and input normalization, with its gradient in
/// (θ, s = ln σ).
///
/// argmin asks for the cost and the gradient at the same point in separate calls; one pass
/// gives both, so the last evaluation is cached (keyed by the parameters' bits). argmin's
/// traits take `&self`, hence the mutex around the mutable state; it is never contended (one
/// solver thread).
pub(crate) struct PhiObjective {
    chunks: Vec<Chunk>,
    conditions: Vec<Condition>,
    /// The mirror's action permutation a (the identity without a mirror).
    perm: Vec<usize>,
    /// The entries of θ; s follows them.
    num_theta: usize,
    /// w_r, the weight of −log Z_t.
    w_r: f64,
    /// The L2 weight on the weight matrices.
    l2: f64,
    /// `true` at the θ entries that are weights (penalized by L2), `false` at biases.
    is_weight: Vec<bool>,
    state: Mutex<WorkState>,
}

impl PhiObjective {
    /// Prepares the pools for `policy`'s architecture, normalization and mirror (its θ and σ
    /// are only the starting point), with w_r and l2 finite and ≥ 0.
    pub(crate) fn new(
        policy: &GaussianMlpPolicy,
        pools: Vec<PathPool>,
        w_r: f64,
        l2: f64,
    ) -> Result<Self> {
        check::non_negative(|| "isgps w_r".into(), w_r)?;
        check::non_negative(|| "isgps l2".into(), l2)?;
        if pools.is_empty() {
            return Err(CoreError::Empty { what: "ISGPS path pools".into() });
        }
        let (n, m) = (policy.state_dim(), policy.action_dim());
        let perm = action_perm(policy);
        let mut chunks = Vec::new();
        let mut conditions = Vec::with_capacity(pools.len());
        for (i, pool) in pools.into_iter().enumerate() {
            pool.check()?;
            let (got_n, got_m) = (pool.states.ncols(), pool.actions.ncols());
            if got_n != n || got_m != m {
                return Err(CoreError::DimensionMismatch {
                    what: format!("path pool {i} (states x actions columns)"),
                    expected: format!("{n} x {m}"),
                    got: format!("{got_n} x {got_m}"),
                });
            }
            chunks.extend(chunks_of(policy, &perm, &pool.states, &pool.actions));
            let paths = pool.paths();
            conditions.push(Condition {
                horizon: pool.horizon,
                paths,
                costs: pool.costs,
                log_q: pool.log_q,
            });
        }
        let num_theta = policy.num_params();
        let mut is_weight = Vec::with_capacity(num_theta);
        for w in policy.widths().windows(2) {
            is_weight.extend(std::iter::repeat_n(true, w[0] * w[1]));
            is_weight.extend(std::iter::repeat_n(false, w[1]));
        }
        let works = chunks.iter().map(|c| ChunkWork::new(policy, c, num_theta + m)).collect();
        let state = WorkState { policy: policy.clone(), works, last: None };
        Ok(Self {
            chunks,
            conditions,
            perm,
            num_theta,
            w_r,
            l2,
            is_weight,
            state: Mutex::new(state),
        })
    }

    /// The number of variables: θ's entries and then m entries of s.
    pub(crate) fn num_variables(&self) -> usize {
        self.num_theta + self.perm.len()
    }

    /// `(Φ, ∇Φ)` at `params` = θ ++ s (see [`phi_params`]; length [`Self::num_variables`]).
    pub(crate) fn evaluate(&self, params: &[f64]) -> (f64, Vec<f64>) {
        debug_assert_eq!(params.len(), self.num_variables());
        let mut guard = self.lock();
        let state = &mut *guard;
        if let Some((last, phi, grad)) = &state.last
            && same_bits(last, params)
        {
            return (*phi, grad.clone());
        }
        let (noise, log_pi) = self.forward_all(state, params);
        let mut c = vec![0.0; log_pi.len()];
        let mut phi = 0.0;
        let mut start = 0;
        for cond in &self.conditions {
            let rows = cond.paths * cond.horizon;
            let range = start..start + rows;
            phi += cond.phi(&log_pi[range.clone()], self.w_r, &mut c[range]);
            start += rows;
        }
        let mut c_of_chunk = Vec::with_capacity(self.chunks.len());
        let mut rest = c.as_slice();
        for chunk in &self.chunks {
            let (here, after) = rest.split_at(chunk.mirrored.len());
            c_of_chunk.push(here);
            rest = after;
        }
        let policy = &state.policy;
        let perm = &self.perm;
        state
            .works
            .par_iter_mut()
            .zip(self.chunks.par_iter())
            .zip(c_of_chunk.par_iter())
            .for_each(|((work, chunk), c)| backward(policy, &noise, perm, chunk, c, work));
        let mut grad = vec![0.0; params.len()];
        for work in &state.works {
            for (g, w) in grad.iter_mut().zip(&work.grad) {
                *g += w;
            }
        }
        for ((g, &theta), &is_w) in grad.iter_mut().zip(params).zip(&self.is_weight) {
            if is_w {
                phi += 0.5 * self.l2 * theta * theta;
                *g += self.l2 * theta;
            }
        }
        state.last = Some((params.to_vec(), phi, grad.clone()));
        (phi, grad)
    }

    /// The effective sample size (Σ_j w)² / Σ_j w² per condition and time step at `params`,
    /// computed from the log weights.
    pub(crate) fn effective_sample_sizes(&self, params: &[f64]) -> Vec<Vec<f64>> {
        let mut guard = self.lock();
        let (_, log_pi) = self.forward_all(&mut guard, params);
        let mut start = 0;
        self.conditions
            .iter()
            .map(|cond| {
                let rows = cond.paths * cond.horizon;
                let ess = cond.ess(&log_pi[start..start + rows]);
                start += rows;
                ess
            })
            .collect()
    }

    /// The state, also after a panic elsewhere: it is rebuilt from `params` on every pass.
    fn lock(&self) -> std::sync::MutexGuard<'_, WorkState> {
        match self.state.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        }
    }

    /// Sets θ, runs the forward pass of every chunk, and returns the σ constants and log π of
    /// every row (pools in order, rows j·T + t within a pool).
    fn forward_all(&self, state: &mut WorkState, params: &[f64]) -> (Noise, Vec<f64>) {
        let (theta, s) = params.split_at(self.num_theta);
        state.policy.set_params_slice(theta);
        let noise = Noise::new(s);
        let policy = &state.policy;
        let perm = &self.perm;
        state.works.par_iter_mut().zip(self.chunks.par_iter()).for_each(|(work, chunk)| {
            forward(policy, &noise, perm, chunk, work);
        });
        let log_pi = state.works.iter().flat_map(|w| w.log_pi.iter().copied()).collect();
        (noise, log_pi)
    }
}

/// Whether `a` and `b` hold the same values to the bit (the cache key).
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Φ as a function of θ alone, with s held at `s`: what L-BFGS minimizes. argmin takes its
/// problem by value; this lends it the objective, which the caller keeps.
///
/// A non-finite value or gradient is an error rather than a number: argmin's Moré–Thuente line
/// search never terminates on NaN (every comparison is false), while an error ends the L-BFGS
/// run with its best point so far.
struct Borrowed<'a> {
    objective: &'a PhiObjective,
    s: &'a [f64],
}

impl Borrowed<'_> {
    fn at(&self, theta: &[f64]) -> (f64, Vec<f64>) {
        let mut params = theta.to_vec();
        params.extend_from_slice(self.s);
        let (phi, mut grad) = self.objective.evaluate(&params);
        grad.truncate(theta.len());
        (phi, grad)
    }
}

impl CostFunction for Borrowed<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, theta: &Vec<f64>) -> Result<f64, ArgminError> {
        let (phi, _) = self.at(theta);
        if !phi.is_finite() {
            return Err(argmin::core::ArgminError::InvalidParameter {
                text: "Φ is not finite at this step".into(),
            }
            .into());
        }
        Ok(phi)
    }
}

impl Gradient for Borrowed<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, theta: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
        let (_, grad) = self.at(theta);
        if grad.iter().any(|g| !g.is_finite()) {
            return Err(argmin::core::ArgminError::InvalidParameter {
                text: "∇Φ is not finite at this step".into(),
            }
            .into());
        }
        Ok(grad)
    }
}

/// Parameters of the Φ minimization.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct PhiSolve {
    /// The most L-BFGS iterations. Default 100.
    pub(crate) max_iterations: u64,
    /// The number of (s, y) pairs L-BFGS keeps. Default 10.
    pub(crate) lbfgs_memory: usize,
    /// Stop when the Euclidean norm of ∇Φ falls below this; 0 disables the test. Default 1e-6.
    pub(crate) tolerance: f64,
    /// L2 regularization ½·l2·‖W‖² on every weight matrix (biases and s are not penalized).
    /// Default 1e-6.
    pub(crate) l2: f64,
}

impl Default for PhiSolve {
    fn default() -> Self {
        Self { max_iterations: 100, lbfgs_memory: 10, tolerance: 1e-6, l2: 1e-6 }
    }
}

impl PhiSolve {
    /// Checks: `tolerance` and `l2` finite and ≥ 0, `lbfgs_memory` ≥ 1.
    pub(crate) fn validate(&self) -> Result<()> {
        check::non_negative(|| "isgps phi tolerance".into(), self.tolerance)?;
        check::non_negative(|| "isgps phi l2".into(), self.l2)?;
        if self.lbfgs_memory == 0 {
            return Err(CoreError::InvalidParameter {
                name: "isgps phi lbfgs_memory".into(),
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// What a minimization of Φ did.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PhiReport {
    /// Φ at the starting policy.
    pub(crate) phi_before: f64,
    /// Φ at the returned policy.
    pub(crate) phi_after: f64,
    /// L-BFGS iterations run.
    pub(crate) iterations: u64,
    /// The effective sample size per condition and time step at the returned policy.
    pub(crate) ess: Vec<Vec<f64>>,
}

/// Minimizes Φ over θ, with Σπ held at `policy`'s, from `policy`'s θ with argmin's L-BFGS
/// (Moré–Thuente line search), keeping the best point it saw. Returns the policy with the new
/// θ, and what happened.
///
/// Σπ is not a variable of the minimization: Φ is unbounded below as σ → 0 on a pool that the
/// mean can follow (log Z_t grows without bound), so a free σ runs to its floor or out of the
/// finite numbers rather than to an optimum. A non-finite Φ at the start or at the result is a
/// [`CoreError::NonFinite`].
pub(crate) fn minimize_phi(
    policy: &GaussianMlpPolicy,
    pools: Vec<PathPool>,
    w_r: f64,
    solve: &PhiSolve,
) -> Result<(GaussianMlpPolicy, PhiReport)> {
    solve.validate()?;
    let objective = PhiObjective::new(policy, pools, w_r, solve.l2)?;
    let start = phi_params(policy);
    let (phi_before, _) = objective.evaluate(&start);
    if !phi_before.is_finite() {
        return Err(CoreError::NonFinite { what: "ISGPS Φ at the starting policy".into() });
    }
    let (theta0, s) = start.split_at(objective.num_theta);
    let (best, iterations) = if solve.max_iterations == 0 {
        (theta0.to_vec(), 0)
    } else {
        let solver = LBFGS::new(MoreThuenteLineSearch::new(), solve.lbfgs_memory)
            .with_tolerance_grad(solve.tolerance)
            .map_err(solver_error)?;
        let result = Executor::new(Borrowed { objective: &objective, s }, solver)
            .configure(|c| c.param(theta0.to_vec()).max_iters(solve.max_iterations))
            .timer(false)
            .run()
            .map_err(solver_error)?;
        let state = result.state();
        (state.get_best_param().cloned().unwrap_or_else(|| theta0.to_vec()), state.get_iter())
    };
    if best.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::NonFinite { what: "ISGPS Φ minimization result θ".into() });
    }
    let mut out = policy.clone();
    out.set_params_slice(&best);
    let result = phi_params(&out);
    let (phi_after, _) = objective.evaluate(&result);
    if !phi_after.is_finite() {
        return Err(CoreError::NonFinite { what: "ISGPS Φ at the minimization result".into() });
    }
    let ess = objective.effective_sample_sizes(&result);
    Ok((out, PhiReport { phi_before, phi_after, iterations, ess }))
}

/// An argmin failure as the crate's error.
fn solver_error(e: ArgminError) -> CoreError {
    CoreError::NoConvergence { solver: "ISGPS Φ L-BFGS".into(), reason: e.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::{Mirror, PolicyConfig};
    use crate::rng::{Rng, StreamPurpose, stream};
    use rand::Rng as _;

    /// n: entries 0..3 are the network's inputs, entry 3 the mirror's switch.
    const N: usize = 4;
    /// m.
    const M: usize = 2;

    /// Swaps state entries 0 ↔ 1 and the two actions; the switch is entry 3.
    fn mirror() -> Mirror {
        Mirror { switch: 3, state: vec![1, 0, 2, 3], action: vec![1, 0] }
    }

    /// A policy with one hidden layer of 4, non-zero biases, unequal σ (so that the mirror's
    /// permuted precisions matter) and a normalization that is not the identity.
    fn policy_with(config: PolicyConfig, seed: u64) -> GaussianMlpPolicy {
        let config = PolicyConfig { hidden: vec![4], ..config };
        let mut rng = stream(seed, 0, 0, StreamPurpose::PolicyInit);
        let mut p =
            GaussianMlpPolicy::new(&config, N, M, vec![0, 1, 2], &mut rng).expect("valid policy");
        let theta = p.params().map(|v| v + 0.3 * rng.random_range(-1.0..1.0));
        p.set_params(&theta).expect("finite params");
        p.set_sigma_diag(nalgebra::DVector::from_vec(vec![0.8, 1.3])).expect("positive σ");
        let states = DMatrix::from_fn(50, N, |_, _| rng.random_range(-2.0..1.0));
        p.refit_normalization(&states).expect("normalization");
        p
    }

    /// [`policy_with`] the default config and `mirror`.
    fn policy(seed: u64, mirror: Option<Mirror>) -> GaussianMlpPolicy {
        policy_with(PolicyConfig { mirror, ..PolicyConfig::default() }, seed)
    }

    /// Random paths, costs and log q; the switch entry takes both signs.
    fn pool(rng: &mut Rng, paths: usize, horizon: usize) -> PathPool {
        let rows = paths * horizon;
        let states = DMatrix::from_fn(rows, N, |_, _| rng.random_range(-1.5..1.5));
        let actions = DMatrix::from_fn(rows, M, |_, _| rng.random_range(-1.5..1.5));
        let costs = (0..rows).map(|_| rng.random_range(0.0..3.0)).collect();
        // About the size of the policy's own log density of a prefix, so that the weights
        // spread without one path taking all of them.
        let log_q = (0..rows)
            .map(|r| -2.5 * (r % horizon + 1) as f64 + rng.random_range(-1.0..1.0))
            .collect();
        PathPool::new(horizon, states, actions, costs, log_q).expect("valid pool")
    }

    /// Σ_{t'≤t} log π along every path (row j·T + t).
    fn cumulative(log_pi: &[f64], horizon: usize) -> Vec<f64> {
        let mut cum = log_pi.to_vec();
        for path in cum.chunks_exact_mut(horizon) {
            for t in 1..horizon {
                path[t] += path[t - 1];
            }
        }
        cum
    }

    /// A copy of `base` whose log q makes log w_t^j = −a_t for every path j, with a_t = t/2.
    fn equal_weights(p: &GaussianMlpPolicy, base: &PathPool) -> PathPool {
        let cum = cumulative(&log_likelihood(p, &base.states, &base.actions), base.horizon);
        let log_q = cum.iter().enumerate().map(|(r, c)| c + 0.5 * (r % base.horizon) as f64);
        PathPool { log_q: log_q.collect(), ..base.clone() }
    }

    /// ∇Φ against central differences at a random point of two random pools.
    fn gradient_matches_central_differences(mirror: Option<Mirror>) {
        let mirrored = mirror.is_some();
        let p = policy(1, mirror);
        let mut rng = stream(2, 0, 0, StreamPurpose::Baseline);
        let pools = vec![pool(&mut rng, 5, 4), pool(&mut rng, 3, 6)];
        if mirrored {
            let sides: Vec<bool> = pools
                .iter()
                .flat_map(|p| p.states.column(3).iter().map(|&v| v > 0.0).collect::<Vec<_>>())
                .collect();
            assert!(sides.contains(&true) && sides.contains(&false), "both frames are tested");
        }
        let objective = PhiObjective::new(&p, pools, 0.3, 0.05).expect("objective");
        let mut x = phi_params(&p);
        assert_eq!(x.len(), objective.num_variables());
        for v in &mut x {
            *v += 0.1 * rng.random_range(-1.0..1.0);
        }
        let (phi, grad) = objective.evaluate(&x);
        assert!(phi.is_finite());
        let h = 1e-5;
        let at = |i: usize, step: f64| {
            let mut y = x.clone();
            y[i] += step;
            objective.evaluate(&y).0
        };
        let fd: Vec<f64> = (0..x.len()).map(|i| (at(i, h) - at(i, -h)) / (2.0 * h)).collect();
        let err = grad.iter().zip(&fd).map(|(g, f)| (g - f).abs()).fold(0.0, f64::max);
        let scale = grad.iter().map(|g| g.abs()).fold(0.0, f64::max);
        assert!(scale > 1e-3, "a gradient that is not trivially zero: {scale}");
        assert!(err < 1e-6 * scale, "max error {err} against max |∇Φ| {scale}");
        // The cached evaluation answers for the same point.
        assert_eq!(objective.evaluate(&x).1, grad);
    }

    #[test]
    fn phi_gradient_matches_central_differences() {
        gradient_matches_central_differences(None);
    }

    #[test]
    fn phi_gradient_matches_central_differences_with_a_mirror() {
        gradient_matches_central_differences(Some(mirror()));
    }

    #[test]
    fn log_likelihood_matches_the_per_state_mean() {
        let mut rng = stream(3, 0, 0, StreamPurpose::Baseline);
        for mirror in [None, Some(mirror())] {
            let p = policy(3, mirror);
            let states = DMatrix::from_fn(40, N, |_, _| rng.random_range(-1.5..1.5));
            let actions = DMatrix::from_fn(40, M, |_, _| rng.random_range(-1.5..1.5));
            let log_pi = log_likelihood(&p, &states, &actions);
            assert_eq!(log_pi.len(), 40);
            for (r, lp) in log_pi.iter().enumerate() {
                let mu = p.mean(&states.row(r).transpose());
                let expected: f64 = (0..M)
                    .map(|k| {
                        let (z, sigma) = (actions[(r, k)] - mu[k], p.sigma_diag()[k]);
                        -0.5 * z * z / (sigma * sigma) - sigma.ln() - HALF_LN_2PI
                    })
                    .sum();
                assert!((lp - expected).abs() < 1e-12, "row {r}: {lp} vs {expected}");
            }
        }
    }

    #[test]
    fn effective_sample_size_is_n_for_equal_weights_and_one_for_a_dominant_weight() {
        let p = policy(4, None);
        let mut rng = stream(4, 0, 0, StreamPurpose::Baseline);
        let equal = equal_weights(&p, &pool(&mut rng, 6, 5));
        // Path 0's weight is e^800 times the others' at every step: beyond the range of f64
        // unless computed in log space.
        let mut dominant = equal.clone();
        for v in &mut dominant.log_q[..5] {
            *v -= 800.0;
        }
        let objective = PhiObjective::new(&p, vec![equal, dominant], 0.2, 0.0).expect("objective");
        let params = phi_params(&p);
        let ess = objective.effective_sample_sizes(&params);
        assert_eq!(ess.len(), 2);
        assert_eq!(ess[0].len(), 5);
        assert!(ess[0].iter().all(|e| (e - 6.0).abs() < 1e-9), "{:?}", ess[0]);
        assert!(ess[1].iter().all(|e| (e - 1.0).abs() < 1e-9), "{:?}", ess[1]);
        let (phi, grad) = objective.evaluate(&params);
        assert!(phi.is_finite() && grad.iter().all(|g| g.is_finite()));
    }

    #[test]
    fn phi_of_equal_weights_is_the_mean_cost_less_w_r_log_z() {
        let p = policy(5, None);
        let mut rng = stream(5, 0, 0, StreamPurpose::Baseline);
        let first = equal_weights(&p, &pool(&mut rng, 6, 5));
        let pools = vec![first, equal_weights(&p, &pool(&mut rng, 3, 4))];
        let (w_r, l2) = (0.2, 0.1);
        // log w_t = −t/2 for every path: Z_t = N e^{−t/2}, ŵ = 1/N.
        let mut expected = 0.0;
        for pool in &pools {
            let (n, big_t) = (pool.paths(), pool.horizon);
            for t in 0..big_t {
                let mean = (0..n).map(|j| pool.costs[j * big_t + t]).sum::<f64>() / n as f64;
                expected += mean - w_r * ((n as f64).ln() - 0.5 * t as f64);
            }
        }
        expected += 0.5 * l2 * p.layers.iter().map(|l| l.weight.norm_squared()).sum::<f64>();
        let objective = PhiObjective::new(&p, pools, w_r, l2).expect("objective");
        let (phi, _) = objective.evaluate(&phi_params(&p));
        assert!((phi - expected).abs() < 1e-10, "Φ = {phi}, expected {expected}");
    }

    #[test]
    fn minimize_phi_lowers_phi_and_keeps_sigma() {
        let p = policy_with(PolicyConfig::default(), 6);
        let mut rng = stream(6, 0, 0, StreamPurpose::Baseline);
        let pools = vec![pool(&mut rng, 8, 5), pool(&mut rng, 6, 5)];
        let solve = PhiSolve { max_iterations: 40, ..PhiSolve::default() };
        let (out, report) = minimize_phi(&p, pools.clone(), 0.1, &solve).expect("minimizes");
        assert!(report.iterations > 0);
        assert!(report.phi_after < report.phi_before, "{report:?}");
        assert_eq!(out.sigma_diag(), p.sigma_diag());
        assert_ne!(out.params(), p.params());
        assert_eq!(report.ess.len(), 2);
        for (ess, n) in report.ess.iter().zip([8.0, 6.0]) {
            assert_eq!(ess.len(), 5);
            assert!(ess.iter().all(|&e| (1.0 - 1e-12..=n + 1e-12).contains(&e)), "{ess:?}");
        }
        // The reported Φ is that of the returned policy.
        let objective = PhiObjective::new(&out, pools, 0.1, solve.l2).expect("objective");
        assert_eq!(objective.evaluate(&phi_params(&out)).0.to_bits(), report.phi_after.to_bits());
    }

    #[test]
    fn phi_is_bitwise_identical_on_one_and_three_threads() {
        let p = policy(7, Some(mirror()));
        let mut rng = stream(7, 0, 0, StreamPurpose::Baseline);
        // 2400 rows: several chunks in the first pool, so the order of the sums matters.
        let pools = vec![pool(&mut rng, 40, 60), pool(&mut rng, 7, 9)];
        let mut x = phi_params(&p);
        for v in &mut x {
            *v += 0.1 * rng.random_range(-1.0..1.0);
        }
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
            pool.install(|| {
                let objective = PhiObjective::new(&p, pools.clone(), 0.3, 0.01).expect("objective");
                let (phi, grad) = objective.evaluate(&x);
                (phi, grad, objective.effective_sample_sizes(&x))
            })
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (phi_1, grad_1, ess_1) = run(1);
        let (phi_3, grad_3, ess_3) = run(3);
        assert!(phi_1.is_finite());
        assert_eq!(phi_1.to_bits(), phi_3.to_bits());
        assert_eq!(bits(&grad_1), bits(&grad_3));
        assert_eq!(ess_1.len(), ess_3.len());
        for (a, b) in ess_1.iter().zip(&ess_3) {
            assert_eq!(bits(a), bits(b));
        }
    }

    #[test]
    fn path_pools_with_bad_shapes_or_values_are_refused() {
        let rows = |r: usize, c: usize| DMatrix::from_element(r, c, 0.5);
        let ok = PathPool::new(3, rows(6, N), rows(6, M), vec![1.0; 6], vec![0.0; 6]);
        assert_eq!(ok.expect("valid").paths(), 2);
        let bad = [
            PathPool::new(0, rows(6, N), rows(6, M), vec![1.0; 6], vec![0.0; 6]),
            PathPool::new(3, rows(0, N), rows(0, M), vec![], vec![]),
            PathPool::new(4, rows(6, N), rows(6, M), vec![1.0; 6], vec![0.0; 6]),
            PathPool::new(3, rows(6, N), rows(5, M), vec![1.0; 6], vec![0.0; 6]),
            PathPool::new(3, rows(6, N), rows(6, M), vec![1.0; 5], vec![0.0; 6]),
            PathPool::new(3, rows(6, N), rows(6, M), vec![1.0; 6], vec![0.0; 7]),
            PathPool::new(3, rows(6, N), rows(6, M), vec![f64::NAN; 6], vec![0.0; 6]),
            PathPool::new(3, rows(6, N), rows(6, M), vec![1.0; 6], vec![f64::INFINITY; 6]),
        ];
        for (i, b) in bad.into_iter().enumerate() {
            assert!(b.is_err(), "case {i} is refused");
        }
        // A pool of the wrong width for the policy.
        let p = policy(8, None);
        let wide = PathPool::new(3, rows(6, N + 1), rows(6, M), vec![1.0; 6], vec![0.0; 6]);
        let err = PhiObjective::new(&p, vec![wide.expect("valid pool")], 0.1, 0.0);
        assert!(matches!(err, Err(CoreError::DimensionMismatch { .. })));
        assert!(matches!(PhiObjective::new(&p, vec![], 0.1, 0.0), Err(CoreError::Empty { .. })));
    }
}
