//! The weighted least-squares objective of the mean fit and its gradient, batched and chunked.
//!
//! The samples are cut into fixed chunks of [`CHUNK`] columns. Each chunk's loss and gradient
//! are computed by one rayon task into that chunk's own buffer, and the chunks are summed in
//! index order afterwards: the floating-point operations, and so the result, are the same for
//! any number of threads.

use std::sync::Mutex;

use argmin::core::{CostFunction, Error as ArgminError, Gradient};
use nalgebra::DMatrix;
use rayon::prelude::*;

use super::data::FitData;
use super::output::{ChunkRef, OutputLayer, output_pass, padded, padded_targets, padded_weight};
use crate::policy::{BatchPass, GaussianMlpPolicy};

/// Samples per chunk: large enough for efficient matrix products, small enough that a chunk's
/// activations (width × CHUNK f64) stay in the core's cache.
pub(crate) const CHUNK: usize = 1024;

/// One chunk of the training set, in the batched pass's layout (one column per sample).
struct Chunk {
    /// Normalized network inputs, d × c.
    x: DMatrix<f64>,
    /// Targets y_i, m × c, column-major, each padded to whole vectors
    /// ([`super::output::padded_targets`]).
    target: Vec<f64>,
    /// The group of every sample of the chunk.
    group: Vec<usize>,
}

/// A chunk's contribution: Σ_i ½ rᵢᵀ W_g rᵢ / N and its gradient.
struct ChunkOut {
    loss: f64,
    grad: Vec<f64>,
}

/// The mutable part of the objective: the working policy, buffers and the last evaluation.
struct State {
    policy: GaussianMlpPolicy,
    outs: Vec<ChunkOut>,
    last: Option<(Vec<f64>, f64, Vec<f64>)>,
    evaluations: u64,
}

/// L(θ) of [`FitData`] for a fixed architecture and normalization.
///
/// argmin asks for the cost and the gradient at the same θ in separate calls; one pass gives
/// both, so the last evaluation is cached (keyed by θ's bits). argmin's traits take `&self`,
/// hence the mutex around the mutable state; it is never contended (one solver thread).
pub(crate) struct Objective {
    chunks: Vec<Chunk>,
    /// W_g = λ_g A_g⁻¹ per group, in the padded layout of [`super::output::padded_weight`].
    weights: Vec<Vec<f64>>,
    /// 1/N.
    inv_n: f64,
    l2: f64,
    /// `true` at the θ entries that are weights (penalized by L2), `false` at biases.
    is_weight: Vec<bool>,
    /// One batch buffer per rayon thread, indexed by the thread's pool index.
    passes: Vec<Mutex<BatchPass>>,
    state: Mutex<State>,
}

impl Objective {
    /// Prepares the chunks for `policy` (its normalization is used as is) and the λ_g to use.
    pub(crate) fn new(
        policy: &GaussianMlpPolicy,
        data: &FitData,
        lambdas: &[f64],
        l2: f64,
    ) -> Self {
        let count = data.len();
        let m = data.action_dim();
        let chunks: Vec<Chunk> = (0..count)
            .step_by(CHUNK)
            .map(|start| {
                let c = CHUNK.min(count - start);
                let rows = data.states.rows(start, c).into_owned();
                let target = data.targets.rows(start, c).transpose();
                let target = padded_targets(target.as_slice(), m, padded(m));
                let group = data.group_of_sample[start..start + c].to_vec();
                Chunk { x: policy.normalized_inputs(&rows), target, group }
            })
            .collect();
        let weights = data
            .groups
            .iter()
            .zip(lambdas)
            .map(|(g, &lambda)| padded_weight(&(&g.a_inv * lambda), padded(m)))
            .collect();
        let num_params = policy.num_params();
        let mut is_weight = Vec::with_capacity(num_params);
        for w in policy.widths().windows(2) {
            is_weight.extend(std::iter::repeat_n(true, w[0] * w[1]));
            is_weight.extend(std::iter::repeat_n(false, w[1]));
        }
        let threads = rayon::current_num_threads().max(1);
        let capacity = CHUNK.min(count);
        let passes = (0..threads).map(|_| Mutex::new(BatchPass::new(policy, capacity))).collect();
        let outs =
            chunks.iter().map(|_| ChunkOut { loss: 0.0, grad: vec![0.0; num_params] }).collect();
        debug_assert_eq!(m, policy.sigma_diag().len());
        Self {
            chunks,
            weights,
            inv_n: 1.0 / count as f64,
            l2,
            is_weight,
            passes,
            state: Mutex::new(State { policy: policy.clone(), outs, last: None, evaluations: 0 }),
        }
    }

    /// The number of full passes so far.
    pub(crate) fn evaluations(&self) -> u64 {
        self.state.lock().map(|s| s.evaluations).unwrap_or(0)
    }

    /// `(L(θ), ∇L(θ))`.
    pub(crate) fn evaluate(&self, theta: &[f64]) -> (f64, Vec<f64>) {
        let mut guard = match self.state.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        let state = &mut *guard;
        if let Some((last_theta, loss, grad)) = &state.last
            && same_bits(last_theta, theta)
        {
            return (*loss, grad.clone());
        }
        state.policy.set_params_slice(theta);
        let policy = &state.policy;
        let output = OutputLayer::new(policy);
        state.outs.par_iter_mut().zip(self.chunks.par_iter()).for_each(|(out, chunk)| {
            let index = rayon::current_thread_index().unwrap_or(0);
            match self.passes.get(index).map(|p| p.lock()) {
                Some(Ok(mut pass)) => self.chunk_pass(policy, &output, chunk, &mut pass, out),
                // Outside the pool the objective was built in: a private buffer.
                _ => {
                    let mut pass = BatchPass::new(policy, chunk.x.ncols());
                    self.chunk_pass(policy, &output, chunk, &mut pass, out);
                }
            }
        });
        let mut loss = 0.0;
        let mut grad = vec![0.0; theta.len()];
        for out in &state.outs {
            loss += out.loss;
            for (g, o) in grad.iter_mut().zip(&out.grad) {
                *g += o;
            }
        }
        for ((g, &w), &is_w) in grad.iter_mut().zip(theta).zip(&self.is_weight) {
            if is_w {
                loss += 0.5 * self.l2 * w * w;
                *g += self.l2 * w;
            }
        }
        state.evaluations += 1;
        state.last = Some((theta.to_vec(), loss, grad.clone()));
        (loss, grad)
    }

    /// Forward, weighted residuals, backward for one chunk.
    fn chunk_pass(
        &self,
        policy: &GaussianMlpPolicy,
        output: &OutputLayer,
        chunk: &Chunk,
        pass: &mut BatchPass,
        out: &mut ChunkOut,
    ) {
        pass.forward_hidden(policy, &chunk.x);
        let chunk_ref = ChunkRef {
            target: &chunk.target,
            group: &chunk.group,
            weights: &self.weights,
            inv_n: self.inv_n,
        };
        let last = policy.output_layer();
        let offset = out.grad.len() - last.weight.len() - last.bias.len();
        let (grad_w, grad_b) = out.grad[offset..].split_at_mut(last.weight.len());
        out.loss = output_pass(output, &chunk_ref, pass.last_hidden(), grad_w, grad_b);
        pass.backward_hidden(policy, &chunk.x, &mut out.grad);
    }
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// argmin takes its problem by value; this lends it the objective, which the fit keeps.
pub(crate) struct Borrowed<'a>(pub(crate) &'a Objective);

impl CostFunction for Borrowed<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, theta: &Vec<f64>) -> Result<f64, ArgminError> {
        not_cancelled()?;
        Ok(self.0.evaluate(theta).0)
    }
}

impl Gradient for Borrowed<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, theta: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
        not_cancelled()?;
        Ok(self.0.evaluate(theta).1)
    }
}

/// Ends the solve at its next evaluation once the thread's cancel flag is raised
/// ([`crate::cancel`]); the fit reports it as `Cancelled`.
fn not_cancelled() -> Result<(), ArgminError> {
    if crate::cancel::requested() { Err(ArgminError::msg("cancelled")) } else { Ok(()) }
}
