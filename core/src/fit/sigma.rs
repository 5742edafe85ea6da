//! The closed-form Σπ of the policy objective (DESIGN.md §3).

use nalgebra::DVector;

use super::data::FitData;

/// The diagonal Σπ = diag(σ_j²) minimizing Σ_g λ_g n_g ½ [tr(Σπ A_g⁻¹) − log|Σπ|], the
/// covariance terms of the Sec. 3.2 objective: setting ∂/∂σ_j² to zero gives
///
///   1/σ_j² = Σ_g λ_g n_g (A_g⁻¹)_jj / Σ_g λ_g n_g,
///
/// returned as σ_j, floored at `min_std` so that Σπ stays strictly positive definite. With every
/// λ_g = 0 the λ_g are taken as 1 (see [`FitData`]).
pub fn closed_form_sigma(data: &FitData, min_std: f64) -> DVector<f64> {
    let (lambdas, _) = data.effective_lambdas();
    let counts = data.group_counts();
    let m = data.action_dim();
    let mut precision = DVector::zeros(m);
    let mut total = 0.0;
    for ((group, &lambda), &n_g) in data.groups.iter().zip(&lambdas).zip(&counts) {
        let w = lambda * n_g as f64;
        total += w;
        for j in 0..m {
            precision[j] += w * group.a_inv[(j, j)];
        }
    }
    precision.map(|p: f64| (total / p).sqrt().max(min_std))
}
