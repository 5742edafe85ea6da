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
#[inline]
pub fn softplus_and_slope(z: f64) -> (f64, f64) {
    let e = exp_nonpositive(-z.abs());
    // One division serves both 1/(1 + e) (the slope) and 1/(2 + f) (inside log1p).
    let (f, offset) = log1p_reduce(e);
    let (one_e, two_f) = (1.0 + e, 2.0 + f);
    let r = 1.0 / (one_e * two_f);
    let a = z.max(0.0) + offset + log1p_series(f * (one_e * r));
    let s = if z >= 0.0 { 1.0 } else { e } * (two_f * r);
    (a, s)
}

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
/// [`ln_1p_unit`] (the libm call was the next cost of the fit after `log1p`).
///
/// x = k ln 2 + r with k = round(x / ln 2) and |r| ≤ ln 2 / 2, ln 2 split in two parts so that
/// r is exact; e^r by its Taylor series to r¹³ (truncation below 5e-18 relative); 2^k built
/// from the exponent bits. Below x = −708 (where 2^k would be subnormal) the result is 0,
/// which is e^x to within 4e-308.
#[inline]
pub fn exp_nonpositive(x: f64) -> f64 {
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
    let mut p = EXP_SERIES[13];
    for &c in EXP_SERIES[..13].iter().rev() {
        p = p * r + c;
    }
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
/// The fit evaluates softplus millions of times per objective evaluation, and the libm
/// `log1p` call was half of the fit's time. With f = e, or f = (e − 1)/2 and ln 2 added when
/// e > √2 − 1 (both exact for what matters: f = e keeps full relative precision for tiny e),
/// log(1 + f) = 2 atanh(s) with s = f/(2 + f), |s| ≤ 0.172; the series 2 s Σ_k s^{2k}/(2k+1)
/// to k = 10 leaves a truncation error below 1e-18 relative. No branches (selects only) and
/// no calls, so the compiler vectorizes the loop over a layer.
#[inline]
pub fn ln_1p_unit(e: f64) -> f64 {
    let (f, offset) = log1p_reduce(e);
    offset + log1p_series(f / (2.0 + f))
}

/// The range reduction of [`ln_1p_unit`]: log(1 + e) = offset + log(1 + f), |f| ≤ √2 − 1.
#[inline]
fn log1p_reduce(e: f64) -> (f64, f64) {
    let upper = e > std::f64::consts::SQRT_2 - 1.0;
    let f = if upper { (e - 1.0) * 0.5 } else { e };
    (f, if upper { std::f64::consts::LN_2 } else { 0.0 })
}

/// log(1 + f) = 2 atanh(s) for s = f/(2 + f), |s| ≤ 0.172.
#[inline]
fn log1p_series(s: f64) -> f64 {
    let u = s * s;
    let mut p = ATANH_SERIES[10];
    for &c in ATANH_SERIES[..10].iter().rev() {
        p = p * u + c;
    }
    2.0 * s * p
}
