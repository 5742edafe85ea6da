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

//!
//! | file | what it holds |
//! |---|---|
//! | `pool.rs` | [`PathPool`], [`log_likelihood`], [`phi_params`] |
//! | `mod.rs` | [`PhiObjective`]: the chunked forward and backward passes |
//! | `solve.rs` | [`minimize_phi`] by L-BFGS, its parameters [`PhiSolve`] and its report |

mod pool;
mod solve;
#[cfg(test)]
mod tests;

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

pub(crate) use pool::{PathPool, log_likelihood, phi_params};
pub(crate) use solve::{PhiSolve, minimize_phi};

/// Rows per chunk: large enough for efficient matrix products in the hidden layers, small
/// enough that a chunk's activations stay in a core's cache (the fit's choice).
const CHUNK: usize = 1024;

/// ½ ln 2π.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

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
