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
    let e = (-z.abs()).exp();
    let a = z.max(0.0) + ln_1p_unit(e);
    let s = if z >= 0.0 { 1.0 / (1.0 + e) } else { e / (1.0 + e) };
    (a, s)
}

/// 1/(2k+1), k = 0..=17: the coefficients of atanh(s)/s = Σ_k s^{2k}/(2k+1).
const ATANH_SERIES: [f64; 18] = [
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
    1.0 / 23.0,
    1.0 / 25.0,
    1.0 / 27.0,
    1.0 / 29.0,
    1.0 / 31.0,
    1.0 / 33.0,
    1.0 / 35.0,
];

/// log(1 + e) for e ∈ [0, 1], to about 1 ulp, as straight-line arithmetic.
///
/// The fit evaluates softplus millions of times per objective evaluation, and the libm
/// `log1p` call was half of the fit's time. With s = e / (2 + e) ∈ [0, 1/3],
/// log(1 + e) = 2 atanh(s) = 2 s Σ_k s^{2k}/(2k+1); s² ≤ 1/9, so 18 terms leave a truncation
/// error below 1e-18 relative. No branches, no calls: the compiler interleaves neighbouring
/// samples.
#[inline]
pub fn ln_1p_unit(e: f64) -> f64 {
    let s = e / (2.0 + e);
    let u = s * s;
    let mut p = ATANH_SERIES[17];
    for &c in ATANH_SERIES[..17].iter().rev() {
        p = p * u + c;
    }
    2.0 * s * p
}
