//! The output layer of the fit, fused with the weighted residuals and its own backward pass.
//!
//! For every sample j of a chunk (group g, last hidden activations a_j, slopes s_j):
//!
//!   μ_j = W a_j + b,   r_j = y_j − μ_j,   loss += ½ r_jᵀ W_g r_j,   d_j = −W_g r_j / N,
//!   ∂/∂W += d_j a_jᵀ,  ∂/∂b += d_j,       δ_j = (Wᵀ d_j) ⊙ s_j   (∂loss/∂z of the hidden layer).
//!
//! As matrix products over the chunk these are three products with one dimension m (and one
//! with inner dimension m), a few outputs, where a general matrix multiply spends more time
//! packing than multiplying, and a separate per-sample residual loop would read everything once
//! more. Fused, each sample is read once and every step is a short vector loop. The m outputs are padded to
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
    /// Wᵀ by blocks of [`LANES`] hidden units: block b of row i (W_{i, 8b..8b+8}) at
    /// `[b*m + i]`, for the H / 8 whole blocks.
    w_blocks: Vec<[f64; LANES]>,
    /// The H mod 8 last columns of W: W_{i, 8·(H/8) + j} at `[j*m + i]`.
    w_tail: Vec<f64>,
    /// b, padded.
    bias: Vec<f64>,
}

impl OutputLayer {
    /// The last layer of `policy`.
    pub(crate) fn new(policy: &GaussianMlpPolicy) -> Self {
        let last = policy.output_layer();
        let (m, h) = last.weight.shape();
        let mp = padded(m);
        let mut w_cols = vec![0.0; h * mp];
        for k in 0..h {
            w_cols[k * mp..k * mp + m].copy_from_slice(last.weight.column(k).as_slice());
        }
        let blocks = h / LANES;
        let w_blocks = (0..blocks * m)
            .map(|j| {
                let (b, i) = (j / m, j % m);
                std::array::from_fn(|l| last.weight[(i, b * LANES + l)])
            })
            .collect();
        let w_tail = (blocks * LANES..h)
            .flat_map(|k| last.weight.column(k).iter().copied().collect::<Vec<_>>())
            .collect();
        let mut bias = vec![0.0; mp];
        bias[..m].copy_from_slice(last.bias.as_slice());
        Self { m, mp, h, w_cols, w_blocks, w_tail, bias }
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
    let (g_rows, g_bias, loss) = if mp == LANES {
        pulp::Arch::new().dispatch(Fused::new(layer, chunk, hidden, [[0.0; LANES]; 1])).sums()
    } else {
        let zero = vec![[0.0; LANES]; mp / LANES];
        pulp::Arch::new().dispatch(Fused::new(layer, chunk, hidden, zero)).sums()
    };
    let m = layer.m;
    for (k, g) in grad_w.chunks_exact_mut(m).enumerate().take(layer.h) {
        for (i, g) in g.iter_mut().enumerate() {
            *g = g_rows[i * layer.h + k];
        }
    }
    grad_b[..m].copy_from_slice(&g_bias[..m]);
    loss
}

/// The per-sample vectors of the fused loop (r, d and the running sums of ∂/∂b and the loss):
/// m padded, as `mp / LANES` vectors of [`LANES`]. For m ≤ [`LANES`] (the policies of this
/// project have m ≤ 6) it is one fixed array, which the compiler keeps in one register; for a
/// wider output it is sized at run time.
trait Vectors: AsRef<[[f64; LANES]]> + AsMut<[[f64; LANES]]> + Clone {}

impl Vectors for [[f64; LANES]; 1] {}

impl Vectors for Vec<[f64; LANES]> {}

/// The fused loop's state; it is returned by the dispatched operation with the sums filled.
struct Fused<'a, 'b, V> {
    layer: &'a OutputLayer,
    chunk: &'a ChunkRef<'b>,
    hidden: LastHidden<'a>,
    /// ∂/∂W by rows: row i (∂/∂W_{i,·}, H entries) at `[i*h .. (i+1)*h]`.
    g_rows: Vec<f64>,
    /// ∂/∂b, padded.
    g_bias: V,
    /// ½ Σ_j r_jᵀ W_g r_j per lane.
    loss: V,
}

impl<'a, 'b, V: Vectors> Fused<'a, 'b, V> {
    fn new(
        layer: &'a OutputLayer,
        chunk: &'a ChunkRef<'b>,
        hidden: LastHidden<'a>,
        zero: V,
    ) -> Self {
        let g_rows = vec![0.0; layer.h * layer.m];
        Self { layer, chunk, hidden, g_rows, g_bias: zero.clone(), loss: zero }
    }

    /// ∂/∂W by rows, ∂/∂b padded, and the chunk's loss ½ Σ_j r_jᵀ W_g r_j / N.
    fn sums(self) -> (Vec<f64>, Vec<f64>, f64) {
        let loss = 0.5 * self.loss.as_ref().as_flattened().iter().sum::<f64>() * self.chunk.inv_n;
        (self.g_rows, self.g_bias.as_ref().as_flattened().to_vec(), loss)
    }
}

impl<'a, 'b, V: Vectors> pulp::WithSimd for Fused<'a, 'b, V> {
    type Output = Fused<'a, 'b, V>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(mut self, _simd: S) -> Self::Output {
        let (layer, chunk) = (self.layer, self.chunk);
        let (m, h) = (layer.m, layer.h);
        let vectors = self.loss.as_ref().len();
        // Column k of W, vector v, at `[k * vectors + v]`; the same for every W_g.
        let (w_cols, _) = layer.w_cols.as_chunks::<LANES>();
        let (bias, _) = layer.bias.as_chunks::<LANES>();
        let (targets, _) = chunk.target.as_chunks::<LANES>();
        let weights: Vec<&[[f64; LANES]]> =
            chunk.weights.iter().map(|w| w.as_chunks::<LANES>().0).collect();
        let (mut r, mut d) = (self.loss.clone(), self.loss.clone());
        let samples = self
            .hidden
            .act
            .chunks_exact(h)
            .zip(self.hidden.slope.chunks_exact(h))
            .zip(self.hidden.delta.chunks_exact_mut(h))
            .zip(targets.chunks_exact(vectors))
            .zip(chunk.group);
        for ((((a, s), delta), y), &g) in samples {
            let (a_quads, a_rest) = a.as_chunks::<4>();
            for (v, r_v) in r.as_mut().iter_mut().enumerate() {
                // r = y − (W a + b): four partial sums of W a (columns k mod 4), so that four
                // multiply–add chains run side by side.
                let mut t = [[0.0; LANES]; 4];
                for (q, a4) in a_quads.iter().enumerate() {
                    for p in 0..4 {
                        let w_k = &w_cols[(4 * q + p) * vectors + v];
                        for l in 0..LANES {
                            t[p][l] = w_k[l].mul_add(a4[p], t[p][l]);
                        }
                    }
                }
                for (j, &a_k) in a_rest.iter().enumerate() {
                    let w_k = &w_cols[(4 * a_quads.len() + j) * vectors + v];
                    for l in 0..LANES {
                        t[0][l] = w_k[l].mul_add(a_k, t[0][l]);
                    }
                }
                for l in 0..LANES {
                    r_v[l] = y[v][l] - (bias[v][l] + ((t[0][l] + t[1][l]) + (t[2][l] + t[3][l])));
                }
            }
            // W_g r by columns of W_g (its padding rows are 0), the loss and d.
            let r_all = r.as_ref();
            let residual = &r_all.as_flattened()[..m];
            let sums = self.loss.as_mut().iter_mut().zip(self.g_bias.as_mut());
            for (v, ((loss, g_bias), d_v)) in sums.zip(d.as_mut()).enumerate() {
                let mut wr = [0.0; LANES];
                for (k, &r_k) in residual.iter().enumerate() {
                    let w_k = &weights[g][k * vectors + v];
                    for l in 0..LANES {
                        wr[l] = w_k[l].mul_add(r_k, wr[l]);
                    }
                }
                for l in 0..LANES {
                    loss[l] = r_all[v][l].mul_add(wr[l], loss[l]);
                    d_v[l] = -wr[l] * chunk.inv_n;
                    g_bias[l] += d_v[l];
                }
            }
            let d_all = &d.as_ref().as_flattened()[..m];
            rank_one_update(&mut self.g_rows, d_all, a);
            hidden_delta(layer, d_all, s, delta);
        }
        self
    }
}

/// δ = (Wᵀ d) ⊙ s for one sample (d of length m, s and δ of length H), by blocks of
/// [`LANES`] hidden units, each summed over the m rows in a register and stored once.
#[inline(always)]
fn hidden_delta(layer: &OutputLayer, d: &[f64], s: &[f64], delta: &mut [f64]) {
    let m = layer.m;
    let (delta_blocks, delta_tail) = delta.as_chunks_mut::<LANES>();
    let (s_blocks, s_tail) = s.as_chunks::<LANES>();
    let rows = layer.w_blocks.chunks_exact(m);
    for ((out, s), w) in delta_blocks.iter_mut().zip(s_blocks).zip(rows) {
        let mut acc = [0.0; LANES];
        for (w_i, &d_i) in w.iter().zip(d) {
            for l in 0..LANES {
                acc[l] = w_i[l].mul_add(d_i, acc[l]);
            }
        }
        for l in 0..LANES {
            out[l] = acc[l] * s[l];
        }
    }
    for ((out, &s), w) in delta_tail.iter_mut().zip(s_tail).zip(layer.w_tail.chunks_exact(m)) {
        let mut acc = 0.0;
        for (&w_i, &d_i) in w.iter().zip(d) {
            acc = w_i.mul_add(d_i, acc);
        }
        *out = acc * s;
    }
}

/// ∂/∂W += d aᵀ for one sample, row by row: row i of g (H entries, stored one after another)
/// gains d_i a. The loop over a row is contiguous, so it becomes whole-vector multiply–adds
/// (by columns it would be one short vector per column, which compiles to gathers and
/// scatters).
#[inline(always)]
fn rank_one_update(g: &mut [f64], d: &[f64], a: &[f64]) {
    for (g_i, &d_i) in g.chunks_exact_mut(a.len()).zip(d) {
        for (g, &a_k) in g_i.iter_mut().zip(a) {
            *g = d_i.mul_add(a_k, *g);
        }
    }
}
