//! The softplus activation a = log(1 + e^z) and its slope, the logistic sigmoid.
//!
//! Both are written through e^{−|z|} ∈ (0, 1], which never overflows: for z = 1000 the naive
//! log(1 + e^z) is `inf`, while max(z, 0) + log1p(e^{−|z|}) is exactly 1000.

/// softplus(z) = log(1 + e^z) = max(z, 0) + log1p(e^{−|z|}).
pub fn softplus(z: f64) -> f64 {
    z.max(0.0) + (-z.abs()).exp().ln_1p()
}

/// d softplus / dz = 1 / (1 + e^{−z}), evaluated without overflow for either sign of z.
pub fn sigmoid(z: f64) -> f64 {
    softplus_and_slope(z).1
}

/// `(softplus(z), sigmoid(z))` sharing one exponential; the hot loop of the batched pass.
#[inline]
pub fn softplus_and_slope(z: f64) -> (f64, f64) {
    let e = (-z.abs()).exp();
    let a = z.max(0.0) + e.ln_1p();
    let s = if z >= 0.0 { 1.0 / (1.0 + e) } else { e / (1.0 + e) };
    (a, s)
}
