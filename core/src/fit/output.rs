//! The output layer of the fit, fused with the weighted residuals and its own backward pass.
//!
//! For every sample j of a chunk (group g, last hidden activations a_j, slopes s_j):
//!
//!   μ_j = W a_j + b,   r_j = y_j − μ_j,   loss += ½ r_jᵀ W_g r_j,   d_j = −W_g r_j / N,
//!   ∂/∂W += d_j a_jᵀ,  ∂/∂b += d_j,       δ_j = (Wᵀ d_j) ⊙ s_j   (∂loss/∂z of the hidden layer).
//!
//! As matrix products over the chunk these are three products with one dimension m = 6 (and
//! one with inner dimension 6), where the general matrix multiply spends more time packing
//! than multiplying; the per-sample residual loop then read everything once more. Fused, each
//! sample is read once and every step is a short vector loop. The m outputs are padded to
//! whole vectors of [`LANES`] (zero weights, bias and targets in the padding, so it stays 0).
//!
//! The loop runs in a copy compiled for the CPU's widest vector instructions (`pulp`, run-time
//! detection) and uses fused multiply–adds, which round once whether done in hardware or, on a
//! CPU without them, by the library: the result is the same bits on every path. Samples are
//! visited in order, so a chunk's sums do not depend on the thread count.

use nalgebra::DMatrix;

use crate::policy::GaussianMlpPolicy;
use crate::policy::batch::LastHidden;

/// Vector length the m outputs are padded to (8 f64 = one AVX-512 register).
pub(crate) const LANES: usize = 8;

/// m rounded up to whole vectors.
pub(crate) fn padded(m: usize) -> usize {
    m.div_ceil(LANES) * LANES
}

/// The output layer of one θ in the layouts of the fused loop.
pub(crate) struct OutputLayer {
    /// m, the number of outputs.
    m: usize,
    /// m padded, [`padded`].
    mp: usize,
    /// H, the width of the last hidden layer.
    h: usize,
    /// W by columns, each padded: column k at `[k*mp .. (k+1)*mp]`, H columns.
    w_cols: Vec<f64>,
    /// W by rows (Wᵀ column-major): row i at `[i*h .. (i+1)*h]`, m rows.
    w_rows: Vec<f64>,
    /// b, padded.
    bias: Vec<f64>,
}

impl OutputLayer {
    /// The last layer of `policy`.
    pub(crate) fn new(policy: &GaussianMlpPolicy) -> Self {
        let last = &policy.layers[policy.layers.len() - 1];
        let (m, h) = last.weight.shape();
        let mp = padded(m);
        let mut w_cols = vec![0.0; h * mp];
        for k in 0..h {
            w_cols[k * mp..k * mp + m].copy_from_slice(last.weight.column(k).as_slice());
        }
        let w_rows = last.weight.transpose().as_slice().to_vec();
        let mut bias = vec![0.0; mp];
        bias[..m].copy_from_slice(last.bias.as_slice());
        Self { m, mp, h, w_cols, w_rows, bias }
    }
}

/// A weight matrix W_g (m×m, symmetric, column-major) in the fused loop's layout: column k
/// padded to `mp` at `[k*mp .. (k+1)*mp]`.
pub(crate) fn padded_weight(w: &DMatrix<f64>, mp: usize) -> Vec<f64> {
    let m = w.nrows();
    let mut out = vec![0.0; m * mp];
    for k in 0..m {
        out[k * mp..k * mp + m].copy_from_slice(w.column(k).as_slice());
    }
    out
}

/// Targets y (m × c column-major) padded per sample to `mp`.
pub(crate) fn padded_targets(target: &[f64], m: usize, mp: usize) -> Vec<f64> {
    let mut out = vec![0.0; target.len() / m * mp];
    for (o, t) in out.chunks_exact_mut(mp).zip(target.chunks_exact(m)) {
        o[..m].copy_from_slice(t);
    }
    out
}

/// One chunk's inputs to the fused loop.
pub(crate) struct ChunkRef<'a> {
    /// Padded targets, [`padded_targets`].
    pub(crate) target: &'a [f64],
    /// The group of every sample.
    pub(crate) group: &'a [usize],
    /// Per group, the padded λ_g A_g⁻¹ of [`padded_weight`].
    pub(crate) weights: &'a [Vec<f64>],
    /// 1/N.
    pub(crate) inv_n: f64,
}

/// Runs the fused output layer over a chunk: fills `hidden.delta`, writes the output layer's
/// part of ∂loss/∂θ into `grad_w` (m×H column-major) and `grad_b` (m), and returns the loss.
pub(crate) fn output_pass(
    layer: &OutputLayer,
    chunk: &ChunkRef<'_>,
    hidden: LastHidden<'_>,
    grad_w: &mut [f64],
    grad_b: &mut [f64],
) -> f64 {
    let mp = layer.mp;
    let mut op = Fused {
        layer,
        chunk,
        hidden,
        g_cols: vec![0.0; layer.h * mp],
        g_bias: vec![0.0; mp],
        scratch: vec![0.0; 5 * mp],
        loss: 0.0,
    };
    op = pulp::Arch::new().dispatch(op);
    let m = layer.m;
    for (k, g) in grad_w.chunks_exact_mut(m).enumerate().take(layer.h) {
        g.copy_from_slice(&op.g_cols[k * mp..k * mp + m]);
    }
    grad_b[..m].copy_from_slice(&op.g_bias[..m]);
    op.loss
}

/// The fused loop's state; it is returned by the dispatched operation with the sums filled.
struct Fused<'a, 'b> {
    layer: &'a OutputLayer,
    chunk: &'a ChunkRef<'b>,
    hidden: LastHidden<'a>,
    /// ∂/∂W by padded columns, like [`OutputLayer::w_cols`].
    g_cols: Vec<f64>,
    /// ∂/∂b, padded.
    g_bias: Vec<f64>,
    /// μ, r, W_g r and d of the current sample and the loss per lane, `mp` each.
    scratch: Vec<f64>,
    loss: f64,
}

impl<'a, 'b> pulp::WithSimd for Fused<'a, 'b> {
    type Output = Fused<'a, 'b>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(mut self, _simd: S) -> Self::Output {
        let (layer, chunk) = (self.layer, self.chunk);
        let (m, mp, h) = (layer.m, layer.mp, layer.h);
        let (mu, rest) = self.scratch.split_at_mut(mp);
        let (r, rest) = rest.split_at_mut(mp);
        let (wr, rest) = rest.split_at_mut(mp);
        let (d, loss) = rest.split_at_mut(mp);
        loss.fill(0.0);
        let zero = vec![0.0; mp];
        let samples = self
            .hidden
            .act
            .chunks_exact(h)
            .zip(self.hidden.slope.chunks_exact(h))
            .zip(self.hidden.delta.chunks_exact_mut(h))
            .zip(chunk.target.chunks_exact(mp))
            .zip(chunk.group);
        for ((((a, s), delta), y), &g) in samples {
            // μ = W a + b, by columns of W.
            mat_vec(mu, &layer.bias, &layer.w_cols, a);
            for ((r, &y), &mu) in r.iter_mut().zip(y).zip(mu.iter()) {
                *r = y - mu;
            }
            // W_g r by columns of W_g; its padding rows are 0.
            mat_vec(wr, &zero, &chunk.weights[g], &r[..m]);
            for (((loss, &r), &wr), d) in
                loss.iter_mut().zip(r.iter()).zip(wr.iter()).zip(d.iter_mut())
            {
                *loss = r.mul_add(wr, *loss);
                *d = -wr * chunk.inv_n;
            }
            for (gb, &d) in self.g_bias.iter_mut().zip(d.iter()) {
                *gb += d;
            }
            // ∂/∂W += d aᵀ, by columns.
            rank_one_update(&mut self.g_cols, d, a);
            // δ = (Wᵀ d) ⊙ s, by rows of W.
            let mut rows = layer.w_rows.chunks_exact(h).zip(d.iter()).take(m);
            if let Some((w_0, &d_0)) = rows.next() {
                for (delta, &w) in delta.iter_mut().zip(w_0) {
                    *delta = w * d_0;
                }
            }
            for (w_i, &d_i) in rows {
                for (delta, &w) in delta.iter_mut().zip(w_i) {
                    *delta = w.mul_add(d_i, *delta);
                }
            }
            for (delta, &s) in delta.iter_mut().zip(s) {
                *delta *= s;
            }
        }
        self.loss = 0.5 * loss.iter().sum::<f64>() * chunk.inv_n;
        self
    }
}

/// y ← b + Σ_k x_k w_k, with the columns w_k (padded length) stored one after another.
///
/// Per vector of [`LANES`] the sum is kept in four local arrays (columns k mod 4, added at the
/// end), so that it stays in registers and four multiply–add chains run side by side instead
/// of one chain as long as the number of columns.
#[inline(always)]
fn mat_vec(y: &mut [f64], b: &[f64], w: &[f64], x: &[f64]) {
    let mp = y.len();
    let (y, _) = y.as_chunks_mut::<LANES>();
    let (b, _) = b.as_chunks::<LANES>();
    for (v, (y, b)) in y.iter_mut().zip(b).enumerate() {
        let column = |k: usize| -> [f64; LANES] {
            let mut c = [0.0; LANES];
            c.copy_from_slice(&w[k * mp + v * LANES..k * mp + (v + 1) * LANES]);
            c
        };
        let mut t = [[0.0; LANES]; 4];
        let quads = x.len() / 4;
        for q in 0..quads {
            for (p, t) in t.iter_mut().enumerate() {
                let (k, w_k) = (4 * q + p, column(4 * q + p));
                for l in 0..LANES {
                    t[l] = w_k[l].mul_add(x[k], t[l]);
                }
            }
        }
        for (k, &x_k) in x.iter().enumerate().skip(4 * quads) {
            let w_k = column(k);
            for l in 0..LANES {
                t[0][l] = w_k[l].mul_add(x_k, t[0][l]);
            }
        }
        for l in 0..LANES {
            y[l] = b[l] + ((t[0][l] + t[1][l]) + (t[2][l] + t[3][l]));
        }
    }
}

/// g_k ← g_k + x_k d for every column k of g (padded length `d.len()`, stored one after
/// another), one vector of d at a time so that it stays in a register over the columns.
#[inline(always)]
fn rank_one_update(g: &mut [f64], d: &[f64], x: &[f64]) {
    let mp = d.len();
    let (d, _) = d.as_chunks::<LANES>();
    for (v, &d) in d.iter().enumerate() {
        for (g_k, &x_k) in g.chunks_exact_mut(mp).zip(x) {
            let (g_k, _) = g_k[v * LANES..].as_chunks_mut::<LANES>();
            let mut t = g_k[0];
            for l in 0..LANES {
                t[l] = d[l].mul_add(x_k, t[l]);
            }
            g_k[0] = t;
        }
    }
}
