//! The softplus activation a = log(1 + e^z) and its slope, the logistic sigmoid.
//!
//! Both are written through e^{−|z|} ∈ (0, 1], which never overflows: for z = 1000 the naive
//! log(1 + e^z) is `inf`, while max(z, 0) + log1p(e^{−|z|}) is exactly 1000.

/// softplus(z) = log(1 + e^z) = max(z, 0) + log1p(e^{−|z|}).
pub fn softplus(z: f64) -> f64 {
    softplus_and_slope(z).0
}

/// d softplus / dz = 1 / (1 + e^{−z}), evaluated without overflow for either sign of z.
pub fn sigmoid(z: f64) -> f64 {
    softplus_and_slope(z).1
}

/// `(softplus(z), sigmoid(z))` sharing one exponential; the hot loop of the batched pass.
///
/// Always inlined, so that [`softplus_layer`] compiles it with the vector width of the CPU.
#[inline(always)]
pub fn softplus_and_slope(z: f64) -> (f64, f64) {
    softplus_from_exp::<false>(z, exp_impl::<false>(-z.abs()))
}

/// `a·b + c`, as one fused multiply–add (rounded once) when `FUSED`, else rounded twice.
///
/// The batched layer uses the fused form: it halves the arithmetic of the polynomials, and it
/// only runs inside [`softplus_layer`]'s dispatch, where the CPU has the instruction (on a CPU
/// without it the library's exact `fma` gives the same bits, slowly). The scalar functions
/// stay unfused: they run in code compiled without the instruction, where each `fma` would
/// be a library call.
#[inline(always)]
fn madd<const FUSED: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FUSED { a.mul_add(b, c) } else { a * b + c }
}

/// `(softplus(z), sigmoid(z))` given e = e^{−|z|}.
#[inline(always)]
fn softplus_from_exp<const FUSED: bool>(z: f64, e: f64) -> (f64, f64) {
    // One division serves both 1/(1 + e) (the slope) and 1/(2 + f) (inside log1p).
    let (f, offset) = log1p_reduce(e);
    let (one_e, two_f) = (1.0 + e, 2.0 + f);
    let r = 1.0 / (one_e * two_f);
    let a = z.max(0.0) + offset + log1p_series::<FUSED>(f * (one_e * r));
    let s = if z >= 0.0 { 1.0 } else { e } * (two_f * r);
    (a, s)
}

/// The activation of one hidden layer over a batch: with z = `act` + b (b added to every
/// column of the column-major `width × cols` block, width = `bias.len()`), `act` ← softplus(z)
/// and `slope` ← sigmoid(z).
///
/// This loop is most of the policy fit's time. `pulp` runs it in a copy compiled for the
/// widest vector instructions the CPU has (AVX-512 or AVX2, detected at run time; plain SSE2
/// otherwise). The polynomials use fused multiply–adds (see [`madd`]); every element goes
/// through the same correctly rounded operations in the same order on every path, so the
/// result is bitwise the same whatever the CPU's vector width. It agrees with
/// [`softplus_and_slope`] to about 1 ulp (tested in this module).
pub(crate) fn softplus_layer(act: &mut [f64], slope: &mut [f64], bias: &[f64]) {
    pulp::Arch::new().dispatch(SoftplusLayer { act, slope, bias });
}

/// The arguments of [`softplus_layer`], as the operation `pulp` compiles once per target.
struct SoftplusLayer<'a> {
    act: &'a mut [f64],
    slope: &'a mut [f64],
    bias: &'a [f64],
}

impl pulp::WithSimd for SoftplusLayer<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let width = self.bias.len();
        for a_col in self.act.chunks_exact_mut(width) {
            for (a, b) in a_col.iter_mut().zip(self.bias) {
                *a += b;
            }
        }
        // Flat loops rather than one per column: a width that is not a multiple of the vector
        // length would leave a scalar remainder in every column. Two passes over blocks that
        // stay in L1, the exponential and then the rest, because one pass is one long
        // dependency chain per vector (exp, division, log series) of which the core keeps
        // too few in flight.
        let mut e = [0.0; SOFTPLUS_BLOCK];
        let blocks = self.act.chunks_mut(SOFTPLUS_BLOCK).zip(self.slope.chunks_mut(SOFTPLUS_BLOCK));
        for (a_blk, s_blk) in blocks {
            let e = &mut e[..a_blk.len()];
            for (e, a) in e.iter_mut().zip(a_blk.iter()) {
                *e = exp_impl::<true>(-a.abs());
            }
            for ((a, s), &e) in a_blk.iter_mut().zip(s_blk.iter_mut()).zip(e.iter()) {
                (*a, *s) = softplus_from_exp::<true>(*a, e);
            }
        }
    }
}

/// Elements per block of [`softplus_layer`]'s two passes (4 KiB of e^{−|z|} on the stack).
const SOFTPLUS_BLOCK: usize = 512;

/// 1/n!, n = 0..=13: the Taylor coefficients of e^r.
const EXP_SERIES: [f64; 14] = [
    1.0,
    1.0,
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
    1.0 / 362880.0,
    1.0 / 3628800.0,
    1.0 / 39916800.0,
    1.0 / 479001600.0,
    1.0 / 6227020800.0,
];

/// e^x for x ≤ 0 (NaN for NaN), to about 1 ulp, as straight-line arithmetic like
/// [`ln_1p_unit`], for the same reason: a libm call per element is a large share of the fit
/// and keeps the layer's loop from vectorizing (docs/perf/fit.md).
///
/// x = k ln 2 + r with k = round(x / ln 2) and |r| ≤ ln 2 / 2, ln 2 split in two parts so that
/// r is exact; e^r by its Taylor series to r¹³ (truncation below 5e-18 relative); 2^k built
/// from the exponent bits. Below x = −708 (where 2^k would be subnormal) the result is 0,
/// which is e^x to within 4e-308.
#[inline(always)]
pub fn exp_nonpositive(x: f64) -> f64 {
    exp_impl::<false>(x)
}

/// [`exp_nonpositive`], with its polynomial fused or not (see [`madd`]).
#[inline(always)]
fn exp_impl<const FUSED: bool>(x: f64) -> f64 {
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // Adding 1.5·2^52 rounds to an integer, which then sits in the low mantissa bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // Not `max`: that would turn a NaN into −708, and a NaN must reach the fit's checks.
    let clamped = if x < -708.0 { -708.0 } else { x };
    let t = clamped * LOG2_E + ROUND;
    let k = t - ROUND;
    let r = (clamped - k * LN2_HI) - k * LN2_LO;
    let p = exp_series::<FUSED>(r);
    let k_bits = t.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f64::from_bits(k_bits.wrapping_add(1023) << 52);
    let y = p * scale;
    if x < -708.0 { 0.0 } else { y }
}

/// 1/(2k+1), k = 0..=10: the coefficients of atanh(s)/s = Σ_k s^{2k}/(2k+1).
const ATANH_SERIES: [f64; 11] = [
    1.0,
    1.0 / 3.0,
    1.0 / 5.0,
    1.0 / 7.0,
    1.0 / 9.0,
    1.0 / 11.0,
    1.0 / 13.0,
    1.0 / 15.0,
    1.0 / 17.0,
    1.0 / 19.0,
    1.0 / 21.0,
];

/// log(1 + e) for e ∈ [0, 1], to about 1 ulp, as straight-line arithmetic.
///
/// The fit evaluates softplus millions of times per objective evaluation, so a libm `log1p`
/// call per element would be the largest cost of the fit (docs/perf/fit.md). With f = e, or f = (e − 1)/2 and ln 2 added when
/// e > √2 − 1 (both exact for what matters: f = e keeps full relative precision for tiny e),
/// log(1 + f) = 2 atanh(s) with s = f/(2 + f), |s| ≤ 0.172; the series 2 s Σ_k s^{2k}/(2k+1)
/// to k = 10 leaves a truncation error below 1e-18 relative. No branches (selects only) and
/// no calls, so the compiler vectorizes the loop over a layer.
#[inline]
pub fn ln_1p_unit(e: f64) -> f64 {
    let (f, offset) = log1p_reduce(e);
    offset + log1p_series::<false>(f / (2.0 + f))
}

/// The range reduction of [`ln_1p_unit`]: log(1 + e) = offset + log(1 + f), |f| ≤ √2 − 1.
#[inline(always)]
fn log1p_reduce(e: f64) -> (f64, f64) {
    let upper = e > std::f64::consts::SQRT_2 - 1.0;
    let f = if upper { (e - 1.0) * 0.5 } else { e };
    (f, if upper { std::f64::consts::LN_2 } else { 0.0 })
}

/// log(1 + f) = 2 atanh(s) for s = f/(2 + f), |s| ≤ 0.172.
///
/// With u = s²: 2 s (1 + u (1/3 + u R(u))), where R holds the terms from u² on. The two
/// leading steps are Horner's (they fix the rounding of the result); R, whose rounding is
/// scaled down by u² ≤ 9e-4, is evaluated by Estrin's scheme (powers u², u⁴, u⁸), so the
/// dependency chain is about half as long as Horner's over all eleven terms and the vector
/// units are not left waiting.
#[inline(always)]
fn log1p_series<const FUSED: bool>(s: f64) -> f64 {
    let c = &ATANH_SERIES;
    let m = madd::<FUSED>;
    let u = s * s;
    let (u2, u4) = (u * u, (u * u) * (u * u));
    let u8 = u4 * u4;
    let q0 = m(c[3], u, c[2]);
    let q1 = m(c[5], u, c[4]);
    let q2 = m(c[7], u, c[6]);
    let q3 = m(c[9], u, c[8]);
    let low = m(m(q3, u2, q2), u4, m(q1, u2, q0));
    let tail = m(c[10], u8, low);
    2.0 * s * m(u, m(u, tail, c[1]), c[0])
}

/// e^r for |r| ≤ ln 2 / 2 by its Taylor series to r¹³: 1 + r (1 + r (1/2 + r T(r))), where T
/// holds the terms from r³ on. As in [`log1p_series`], the leading steps are Horner's and T
/// (its rounding scaled down by |r|³ ≤ 0.042) is evaluated by Estrin's scheme.
#[inline(always)]
fn exp_series<const FUSED: bool>(r: f64) -> f64 {
    let c = &EXP_SERIES;
    let m = madd::<FUSED>;
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = m(c[4], r, c[3]);
    let q1 = m(c[6], r, c[5]);
    let q2 = m(c[8], r, c[7]);
    let q3 = m(c[10], r, c[9]);
    let q4 = m(c[12], r, c[11]);
    let low = m(m(q3, r2, q2), r4, m(q1, r2, q0));
    let high = m(c[13], r2, q4);
    let tail = m(high, r8, low);
    m(r, m(r, m(r, tail, c[2]), c[1]), c[0])
}

#[cfg(test)]
mod tests {
    use super::{softplus_and_slope, softplus_layer};

    /// The fused batch layer against the scalar function, across the range and at the edges.
    #[test]
    fn batched_layer_matches_the_scalar_function_to_about_an_ulp() {
        let mut z: Vec<f64> = (-4000..=4000).map(|i| f64::from(i) / 100.0).collect();
        z.extend([-1000.0, -745.0, -708.5, -1e-300, 0.0, 1e-300, 708.5, 1000.0]);
        let bias = [0.0];
        let mut act = z.clone();
        let mut slope = vec![0.0; z.len()];
        softplus_layer(&mut act, &mut slope, &bias);
        for ((&z, &a), &s) in z.iter().zip(&act).zip(&slope) {
            let (a0, s0) = softplus_and_slope(z);
            let close = |x: f64, y: f64| x == y || ((x - y) / y).abs() < 5e-16;
            assert!(close(a, a0), "softplus({z}): batch {a} vs scalar {a0}");
            assert!(close(s, s0), "sigmoid({z}): batch {s} vs scalar {s0}");
        }
    }
}
