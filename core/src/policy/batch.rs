//! The batched forward and backward pass of the MLP's hidden layers, one column per sample.
//!
//! Every hidden layer is one matrix–matrix product over the whole batch (nalgebra's `gemm`,
//! which hands f64 products to `matrixmultiply`) followed by the vectorized softplus. The
//! output layer is left to the caller, which fuses it with its loss (the fit's weighted
//! residuals, `fit/output.rs`). The buffers are allocated once for a capacity and reused for
//! every evaluation of the fit objective; a smaller batch uses their first columns.

use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut};

use super::mlp::GaussianMlpPolicy;
use super::softplus::softplus_layer;

/// Scratch buffers for a batch of up to `capacity` samples of one architecture.
#[derive(Debug, Clone)]
pub(crate) struct BatchPass {
    cols: usize,
    /// Per hidden layer l: a_l = softplus(z_l), width_l × capacity.
    act: Vec<DMatrix<f64>>,
    /// Per hidden layer l: softplus'(z_l) = sigmoid(z_l).
    slope: Vec<DMatrix<f64>>,
    /// Per hidden layer l: ∂loss/∂z_l.
    delta: Vec<DMatrix<f64>>,
}

/// The last hidden layer of a forward pass, as [`BatchPass::last_hidden`] lends it: every
/// slice is width × cols, column-major (sample j at `[j*width .. (j+1)*width]`).
pub(crate) struct LastHidden<'a> {
    /// a = softplus(z).
    pub(crate) act: &'a [f64],
    /// softplus'(z).
    pub(crate) slope: &'a [f64],
    /// ∂loss/∂z, for the caller to fill before [`BatchPass::backward_hidden`].
    pub(crate) delta: &'a mut [f64],
}

impl BatchPass {
    /// Buffers for `policy`'s widths and up to `capacity` samples.
    pub(crate) fn new(policy: &GaussianMlpPolicy, capacity: usize) -> Self {
        let widths = policy.widths();
        let hidden = &widths[1..widths.len() - 1];
        let bufs = || hidden.iter().map(|&w| DMatrix::zeros(w, capacity)).collect::<Vec<_>>();
        Self { cols: 0, act: bufs(), slope: bufs(), delta: bufs() }
    }

    /// The forward pass of the hidden layers for the normalized inputs `x` (d × cols,
    /// cols ≤ capacity).
    pub(crate) fn forward_hidden(&mut self, policy: &GaussianMlpPolicy, x: &DMatrix<f64>) {
        let cols = x.ncols();
        self.cols = cols;
        let layers = &policy.layers;
        for l in 0..layers.len() - 1 {
            let (done, rest) = self.act.split_at_mut(l);
            let input = if l == 0 { x.columns(0, cols) } else { done[l - 1].columns(0, cols) };
            let layer = &layers[l];
            let w = layer.weight.nrows();
            rest[0].columns_mut(0, cols).gemm(1.0, &layer.weight, &input, 0.0);
            let a = &mut rest[0].as_mut_slice()[..w * cols];
            let s = &mut self.slope[l].as_mut_slice()[..w * cols];
            softplus_layer(a, s, layer.bias.as_slice());
        }
    }

    /// The last hidden layer of the last forward pass, with its ∂loss/∂z buffer.
    pub(crate) fn last_hidden(&mut self) -> LastHidden<'_> {
        let l = self.act.len() - 1;
        let len = self.act[l].nrows() * self.cols;
        LastHidden {
            act: &self.act[l].as_slice()[..len],
            slope: &self.slope[l].as_slice()[..len],
            delta: &mut self.delta[l].as_mut_slice()[..len],
        }
    }

    /// Back-propagates the filled ∂loss/∂z of the last hidden layer through the hidden layers
    /// of the last forward pass (same `x`) and writes their part of ∂loss/∂θ into `grad`
    /// (layout of [`GaussianMlpPolicy::params`]; the output layer's entries are left as
    /// they are).
    pub(crate) fn backward_hidden(
        &mut self,
        policy: &GaussianMlpPolicy,
        x: &DMatrix<f64>,
        grad: &mut [f64],
    ) {
        let cols = self.cols;
        let layers = &policy.layers;
        let mut offsets = Vec::with_capacity(layers.len());
        let mut off = 0;
        for layer in layers {
            offsets.push(off);
            off += layer.weight.len() + layer.bias.len();
        }
        for l in (0..layers.len() - 1).rev() {
            let (below, here) = self.delta.split_at_mut(l);
            let input = if l == 0 { x } else { &self.act[l - 1] };
            affine_gradient(&here[0], input, cols, &mut grad[offsets[l]..]);
            if l > 0 {
                gemm_wt(&mut below[l - 1], &layers[l].weight, &here[0], cols);
                mul_slope(&mut below[l - 1], &self.slope[l - 1], cols);
            }
        }
    }
}

/// For z = W a + b over the first `cols` samples: ∂/∂W = δ aᵀ and ∂/∂b = Σ_j δ_j, written at
/// the start of `grad` (W column-major, then b).
fn affine_gradient(delta: &DMatrix<f64>, input: &DMatrix<f64>, cols: usize, grad: &mut [f64]) {
    let (rows, fan_in) = (delta.nrows(), input.nrows());
    let (g_w, g_b) = grad.split_at_mut(rows * fan_in);
    let mut g_w = DMatrixViewMut::from_slice(g_w, rows, fan_in);
    let delta_cols = delta.columns(0, cols);
    if uses_matrixmultiply(rows, fan_in, cols) {
        // aᵀ as a strided view of a's storage: no copy, matrixmultiply takes the strides.
        let input_t = DMatrixView::from_slice_with_strides(
            &input.as_slice()[..fan_in * cols],
            cols,
            fan_in,
            fan_in,
            1,
        );
        g_w.gemm(1.0, &delta_cols, &input_t, 0.0);
    } else {
        g_w.gemm(1.0, &delta_cols, &input.columns(0, cols).transpose(), 0.0);
    }
    let g_b = &mut g_b[..rows];
    g_b.fill(0.0);
    for col in delta.as_slice()[..rows * cols].chunks_exact(rows) {
        for (g, d) in g_b.iter_mut().zip(col) {
            *g += d;
        }
    }
}

/// y ← Wᵀ δ over the first `cols` columns.
///
/// nalgebra's `gemm_tr` does not use matrixmultiply, but `gemm` on a transposed strided view
/// of W's storage does (matrixmultiply takes any strides). nalgebra 0.35's own small-matrix
/// path mis-indexes such views, so they are used only where nalgebra hands the product to
/// matrixmultiply ([`uses_matrixmultiply`]).
fn gemm_wt(y: &mut DMatrix<f64>, w: &DMatrix<f64>, delta: &DMatrix<f64>, cols: usize) {
    let (rows, fan_in) = w.shape();
    let mut y = y.columns_mut(0, cols);
    let delta = delta.columns(0, cols);
    if uses_matrixmultiply(fan_in, cols, rows) {
        let w_t = DMatrixView::from_slice_with_strides(w.as_slice(), fan_in, rows, rows, 1);
        y.gemm(1.0, &w_t, &delta, 0.0);
    } else {
        y.gemm_tr(1.0, w, &delta, 0.0);
    }
}

/// Whether nalgebra 0.35's `gemm` of a (rows × inner)·(inner × cols) product calls
/// matrixmultiply: each of the three sizes must exceed its `SMALL_DIM` of 5.
fn uses_matrixmultiply(rows: usize, cols: usize, inner: usize) -> bool {
    rows > 5 && cols > 5 && inner > 5
}

/// δ ← δ ⊙ softplus'(z) over the first `cols` columns.
fn mul_slope(delta: &mut DMatrix<f64>, slope: &DMatrix<f64>, cols: usize) {
    let len = delta.nrows() * cols;
    for (d, s) in delta.as_mut_slice()[..len].iter_mut().zip(&slope.as_slice()[..len]) {
        *d *= s;
    }
}
