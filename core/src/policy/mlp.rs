//! The Gaussian MLP policy π_θ(u | x) = N(μπ(x), Σπ) of Section 3.2.
//!
//! μπ(x) = W_L a_{L−1} + b_L with a_l = softplus(W_l a_{l−1} + b_l) and a_{−1} = the normalized
//! inputs (x_{idx} − mean) / std over the selected state entries `idx`. Σπ = diag(σ_j²) does
//! not depend on x. With a [`Mirror`] the network sees mirrored states where the mirror applies
//! (see `mirror.rs`).

use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::config::PolicyConfig;
use super::mirror::Mirror;
use super::softplus::softplus_and_slope;
use crate::check;
use crate::error::{CoreError, Result};
use crate::policy_linearization::PolicyLinearization;
use crate::rng::Rng;

/// One affine layer: z = W a + b, with W out×in.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Layer {
    pub(crate) weight: DMatrix<f64>,
    pub(crate) bias: DVector<f64>,
}

/// A conditionally Gaussian policy with an MLP mean and a constant diagonal covariance.
///
/// Every value of this type is consistent: layer shapes chain from the input count to m, every
/// number is finite, input stds and σ are positive. Construction, [`Self::set_params`],
/// [`Self::set_sigma_diag`] and deserialization (see [`super::format`]) all check this.
///
/// The parameter vector θ ([`Self::params`]) is the layers in order, each as its weight W_l
/// (column-major, out×in) followed by its bias b_l. The normalization and σ are not part of θ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "super::format::PolicyFile", into = "super::format::PolicyFile")]
pub struct GaussianMlpPolicy {
    pub(crate) state_dim: usize,
    pub(crate) input_indices: Vec<usize>,
    pub(crate) input_mean: DVector<f64>,
    pub(crate) input_std: DVector<f64>,
    pub(crate) layers: Vec<Layer>,
    pub(crate) sigma: DVector<f64>,
    pub(crate) min_std: f64,
    pub(crate) mirror: Option<Mirror>,
}

impl GaussianMlpPolicy {
    /// A fresh policy: weights drawn N(0, 1/fan_in) (keeps unit-scale pre-activations for
    /// normalized inputs), zero biases, identity normalization, σ_j = `config.init_std`.
    ///
    /// `input_indices` selects, in order, the state entries the network sees (e.g. the walker
    /// omits root x); they must be distinct and below `state_dim`.
    pub fn new(
        config: &PolicyConfig,
        state_dim: usize,
        action_dim: usize,
        input_indices: Vec<usize>,
        rng: &mut Rng,
    ) -> Result<Self> {
        config.validate()?;
        if action_dim == 0 {
            return Err(CoreError::InvalidParameter {
                name: "action_dim".into(),
                reason: "must be at least 1".into(),
            });
        }
        check_indices(&input_indices, state_dim)?;
        if let Some(mirror) = &config.mirror {
            mirror.validate(state_dim, action_dim)?;
        }
        let d = input_indices.len();
        let mut widths = vec![d];
        widths.extend_from_slice(&config.hidden);
        widths.push(action_dim);
        let layers = draw_layers(&widths, rng);
        Ok(Self {
            state_dim,
            input_indices,
            input_mean: DVector::zeros(d),
            input_std: DVector::from_element(d, 1.0),
            layers,
            sigma: DVector::from_element(action_dim, config.init_std),
            min_std: config.min_std,
            mirror: config.mirror.clone(),
        })
    }

    /// Draws a fresh θ as [`Self::new`] does, keeping the architecture, normalization and σ.
    pub fn reinitialize(&mut self, rng: &mut Rng) {
        self.layers = draw_layers(&self.widths(), rng);
    }

    /// Which state entries the network sees, in input order.
    pub fn input_indices(&self) -> &[usize] {
        &self.input_indices
    }

    /// The mirror symmetry of μπ, if any.
    pub fn mirror(&self) -> Option<&Mirror> {
        self.mirror.as_ref()
    }

    /// The output layer, μ = W a + b of the last hidden activations a: what the fit's fused
    /// output pass reads.
    pub(crate) fn output_layer(&self) -> &Layer {
        &self.layers[self.layers.len() - 1]
    }

    /// The per-input normalization `(mean, std)`: the network sees (x_idx − mean) / std.
    pub fn normalization(&self) -> (&DVector<f64>, &DVector<f64>) {
        (&self.input_mean, &self.input_std)
    }

    /// The layer widths from input to output, e.g. `[18, 50, 6]`.
    pub fn widths(&self) -> Vec<usize> {
        let mut w = vec![self.input_indices.len()];
        w.extend(self.layers.iter().map(|l| l.weight.nrows()));
        w
    }

    /// The floor on σ_j used by the closed-form Σπ update.
    pub fn min_std(&self) -> f64 {
        self.min_std
    }

    /// The number of entries of θ.
    pub fn num_params(&self) -> usize {
        self.layers.iter().map(|l| l.weight.len() + l.bias.len()).sum()
    }

    /// θ: every layer's W_l (column-major) then b_l, input side first.
    pub fn params(&self) -> DVector<f64> {
        let mut theta = Vec::with_capacity(self.num_params());
        for l in &self.layers {
            theta.extend_from_slice(l.weight.as_slice());
            theta.extend_from_slice(l.bias.as_slice());
        }
        DVector::from_vec(theta)
    }

    /// Replaces θ (layout of [`Self::params`]); rejects a wrong length or a non-finite entry
    /// and leaves the policy unchanged then.
    pub fn set_params(&mut self, theta: &DVector<f64>) -> Result<()> {
        check::vector(|| "policy params".into(), theta, self.num_params())?;
        self.set_params_slice(theta.as_slice());
        Ok(())
    }

    /// Copies a checked θ into the layers.
    pub(crate) fn set_params_slice(&mut self, theta: &[f64]) {
        let mut off = 0;
        for l in &mut self.layers {
            let (nw, nb) = (l.weight.len(), l.bias.len());
            l.weight.as_mut_slice().copy_from_slice(&theta[off..off + nw]);
            l.bias.as_mut_slice().copy_from_slice(&theta[off + nw..off + nw + nb]);
            off += nw + nb;
        }
    }

    /// σ_j, the standard deviations of the action dimensions: Σπ = diag(σ_j²).
    pub fn sigma_diag(&self) -> &DVector<f64> {
        &self.sigma
    }

    /// Replaces σ (length m, finite, every entry > 0; entries below `min_std` are accepted
    /// as given, the floor is the fit's business).
    pub fn set_sigma_diag(&mut self, sigma: DVector<f64>) -> Result<()> {
        check::vector(|| "policy sigma".into(), &sigma, self.action_dim())?;
        if let Some(j) = sigma.iter().position(|&s| s <= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: format!("policy sigma[{j}]"),
                reason: format!("{} is not > 0", sigma[j]),
            });
        }
        self.sigma = sigma;
        Ok(())
    }

    /// Sets the input normalization to the mean and std of `states` (N×n, one full state per
    /// row, mirrored first where the policy's mirror applies) while keeping μπ unchanged: the first layer absorbs the change,
    /// W' = W diag(std'/std), b' = b + W ((mean' − mean) / std).
    ///
    /// An input whose std is below 1e-8·(1 + |mean|) (constant in the data) keeps std 1, so a
    /// test state that does vary there is not amplified without bound.
    pub fn refit_normalization(&mut self, states: &DMatrix<f64>) -> Result<()> {
        check::matrix(|| "normalization states".into(), states, states.nrows(), self.state_dim)?;
        let count = states.nrows();
        if count == 0 {
            return Err(CoreError::Empty { what: "normalization states".into() });
        }
        let mirrored = self.mirror.as_ref().map(|m| m.states_of(states));
        let states = mirrored.as_ref().unwrap_or(states);
        let d = self.input_indices.len();
        let mut mean = DVector::zeros(d);
        let mut std = DVector::zeros(d);
        for (i, &idx) in self.input_indices.iter().enumerate() {
            let col = states.column(idx);
            let mu = col.sum() / count as f64;
            let var = col.iter().map(|v| (v - mu) * (v - mu)).sum::<f64>() / count as f64;
            mean[i] = mu;
            let s = var.sqrt();
            std[i] = if s > 1e-8 * (1.0 + mu.abs()) { s } else { 1.0 };
        }
        let first = &mut self.layers[0];
        let shift = (&mean - &self.input_mean).component_div(&self.input_std);
        first.bias += &first.weight * shift;
        for i in 0..d {
            let ratio = std[i] / self.input_std[i];
            first.weight.column_mut(i).scale_mut(ratio);
        }
        self.input_mean = mean;
        self.input_std = std;
        Ok(())
    }

    /// The normalized network inputs of `states` (N×n rows, already in the network's frame), as
    /// a d×N matrix (one column per sample, the layout of the batched pass).
    pub(crate) fn normalized_inputs(&self, states: &DMatrix<f64>) -> DMatrix<f64> {
        let d = self.input_indices.len();
        DMatrix::from_fn(d, states.nrows(), |i, s| {
            (states[(s, self.input_indices[i])] - self.input_mean[i]) / self.input_std[i]
        })
    }

    /// μπ for many states at once: `states` is N×n (one full state per row), the result N×m.
    /// Uses matrix–matrix products over the whole batch.
    pub fn mean_batch(&self, states: &DMatrix<f64>) -> DMatrix<f64> {
        let Some(mirror) = &self.mirror else { return self.network_batch(states) };
        let out = self.network_batch(&mirror.states_of(states));
        DMatrix::from_fn(out.nrows(), out.ncols(), |r, j| {
            if states[(r, mirror.switch)] > 0.0 { out[(r, mirror.action[j])] } else { out[(r, j)] }
        })
    }

    /// The network's outputs for states already in its frame (N×n), N×m.
    fn network_batch(&self, states: &DMatrix<f64>) -> DMatrix<f64> {
        let mut act = self.normalized_inputs(states);
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            let mut z = &layer.weight * &act;
            for mut col in z.column_iter_mut() {
                col += &layer.bias;
            }
            if l < last {
                z.apply(|v| *v = softplus_and_slope(*v).0);
            }
            act = z;
        }
        act.transpose()
    }

    /// The forward pass for one state: μπ(x) and, per hidden layer, the softplus slopes.
    fn forward_one(&self, x: &DVector<f64>) -> (DVector<f64>, Vec<DVector<f64>>) {
        let mut act = DVector::from_fn(self.input_indices.len(), |i, _| {
            (x[self.input_indices[i]] - self.input_mean[i]) / self.input_std[i]
        });
        let mut slopes = Vec::with_capacity(self.layers.len() - 1);
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            let mut z = &layer.weight * &act + &layer.bias;
            if l < last {
                let mut s = DVector::zeros(z.len());
                for (zi, si) in z.iter_mut().zip(s.iter_mut()) {
                    (*zi, *si) = softplus_and_slope(*zi);
                }
                slopes.push(s);
            }
            act = z;
        }
        (act, slopes)
    }
}

impl PolicyLinearization for GaussianMlpPolicy {
    fn state_dim(&self) -> usize {
        self.state_dim
    }

    fn action_dim(&self) -> usize {
        self.sigma.len()
    }

    fn mean(&self, x: &DVector<f64>) -> DVector<f64> {
        match &self.mirror {
            Some(mirror) => mirror.action_of(x, self.forward_one(&mirror.state_of(x)).0),
            None => self.forward_one(x).0,
        }
    }

    fn mean_jacobian(&self, x: &DVector<f64>) -> DMatrix<f64> {
        self.linearize(x).1
    }

    fn covariance(&self) -> DMatrix<f64> {
        DMatrix::from_diagonal(&self.sigma.map(|s| s * s))
    }

    /// ∂μπ/∂x by the chain rule, output side first:
    /// J = W_L diag(s_{L−1}) W_{L−1} ⋯ diag(s_0) W_0 diag(1/std), scattered into the full
    /// m×n Jacobian (zero columns for state entries the network does not see), then mirrored
    /// where the mirror applies.
    fn linearize(&self, x: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>) {
        let Some(mirror) = &self.mirror else { return self.network_linearization(x) };
        let (o, j) = self.network_linearization(&mirror.state_of(x));
        (mirror.action_of(x, o), mirror.jacobian_of(x, j))
    }
}

impl GaussianMlpPolicy {
    /// The network's output and Jacobian at a state already in its frame.
    fn network_linearization(&self, x: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>) {
        let (mean, slopes) = self.forward_one(x);
        let last = self.layers.len() - 1;
        let mut jac = self.layers[last].weight.clone();
        for l in (0..last).rev() {
            for (j, mut col) in jac.column_iter_mut().enumerate() {
                col *= slopes[l][j];
            }
            jac = &jac * &self.layers[l].weight;
        }
        let mut full = DMatrix::zeros(mean.len(), self.state_dim);
        for (i, &idx) in self.input_indices.iter().enumerate() {
            full.set_column(idx, &(jac.column(i) / self.input_std[i]));
        }
        (mean, full)
    }
}

/// Layers of the given widths (input first) with W ~ N(0, 1/fan_in) and b = 0.
fn draw_layers(widths: &[usize], rng: &mut Rng) -> Vec<Layer> {
    widths
        .windows(2)
        .map(|w| {
            let (fan_in, fan_out) = (w[0], w[1]);
            let scale = 1.0 / (fan_in as f64).sqrt();
            let weight = DMatrix::from_fn(fan_out, fan_in, |_, _| {
                let z: f64 = StandardNormal.sample(rng);
                scale * z
            });
            Layer { weight, bias: DVector::zeros(fan_out) }
        })
        .collect()
}

/// Checks that the input indices are non-empty, distinct and below `state_dim`.
pub(crate) fn check_indices(indices: &[usize], state_dim: usize) -> Result<()> {
    if indices.is_empty() {
        return Err(CoreError::Empty { what: "policy input_indices".into() });
    }
    let mut seen = vec![false; state_dim];
    for &i in indices {
        if i >= state_dim || seen[i] {
            return Err(CoreError::InvalidParameter {
                name: "policy input_indices".into(),
                reason: format!("index {i} is out of range 0..{state_dim} or repeated"),
            });
        }
        seen[i] = true;
    }
    Ok(())
}
