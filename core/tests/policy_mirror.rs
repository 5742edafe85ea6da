//! The policy's mirror symmetry (`cgps_core::policy::Mirror`): μπ is the network's output
//! permuted at the permuted state where the switch entry is > 0 and the network's own output
//! elsewhere; its Jacobian matches finite differences on both sides; the fit objective and
//! gradient are the policy's (not the network's) on the original data; a fit to a mirrored
//! teacher recovers it; bad mirrors are refused; the save format and the batch pass carry it.

use cgps_core::PolicyLinearization;
use cgps_core::fit::{FitData, FitGroup, FitParams, fit_gradient, fit_loss, fit_policy};
use cgps_core::policy::{GaussianMlpPolicy, Mirror, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;

const N: usize = 7;
const M: usize = 4;
/// The switch entry, which the network does not see.
const SWITCH: usize = 6;

/// Swaps state entries 0↔1 and 2↔4 and actions 0↔2 (1 and 3 stay).
fn mirror() -> Mirror {
    Mirror { switch: SWITCH, state: vec![1, 0, 4, 3, 2, 5, 6], action: vec![2, 1, 0, 3] }
}

fn policies(seed: u64) -> (GaussianMlpPolicy, GaussianMlpPolicy) {
    let config = |mirror| PolicyConfig { hidden: vec![6], mirror, ..PolicyConfig::default() };
    let inputs = vec![0, 1, 2, 3, 4, 5];
    let make = |mirror| {
        let mut rng = stream(seed, 0, 0, StreamPurpose::PolicyInit);
        let mut p = GaussianMlpPolicy::new(&config(mirror), N, M, inputs.clone(), &mut rng)
            .expect("valid policy");
        let theta = p.params().map(|v| v + 0.3 * rng.random_range(-1.0..1.0));
        p.set_params(&theta).expect("finite params");
        p
    };
    (make(None), make(Some(mirror())))
}

fn state(rng: &mut impl rand::Rng, side: f64) -> DVector<f64> {
    let mut x = DVector::from_fn(N, |_, _| rng.random_range(-1.5..1.5));
    x[SWITCH] = side;
    x
}

#[test]
fn the_mean_is_the_networks_output_mirrored_where_the_switch_is_positive() {
    let (plain, mirrored) = policies(1);
    let mut rng = stream(1, 1, 0, StreamPurpose::Baseline);
    let m = mirror();
    for _ in 0..20 {
        let x = state(&mut rng, -1.0);
        assert_eq!(mirrored.mean(&x), plain.mean(&x), "unmirrored side");
        let x = state(&mut rng, 1.0);
        let seen = DVector::from_fn(N, |i, _| x[m.state[i]]);
        let o = plain.mean(&seen);
        let expected = DVector::from_fn(M, |j, _| o[m.action[j]]);
        assert_eq!(mirrored.mean(&x), expected, "mirrored side");
        // A mirror-symmetric situation: the mirrored state on the other side gets the
        // mirrored action.
        let mut other = seen.clone();
        other[SWITCH] = -1.0;
        let back = mirrored.mean(&other);
        let swapped = DVector::from_fn(M, |j, _| back[m.action[j]]);
        assert!((swapped - mirrored.mean(&x)).norm() < 1e-12);
    }
    // The batch pass agrees with the one-state pass on a mix of both sides.
    let xs: Vec<DVector<f64>> = (0..30).map(|k| state(&mut rng, [-1.0, 1.0][k % 2])).collect();
    let batch = mirrored.mean_batch(&DMatrix::from_fn(30, N, |r, c| xs[r][c]));
    for (r, x) in xs.iter().enumerate() {
        let one = mirrored.mean(x);
        for j in 0..M {
            assert!((batch[(r, j)] - one[j]).abs() < 1e-12, "row {r} action {j}");
        }
    }
}

#[test]
fn the_jacobian_matches_finite_differences_on_both_sides() {
    let (_, p) = policies(2);
    let mut rng = stream(2, 1, 0, StreamPurpose::Baseline);
    for side in [-1.0, 1.0] {
        for _ in 0..5 {
            let x = state(&mut rng, side);
            let (mean, jac) = p.linearize(&x);
            assert_eq!(mean, p.mean(&x));
            let h = 1e-6;
            for k in 0..N {
                let mut plus = x.clone();
                plus[k] += h;
                let mut minus = x.clone();
                minus[k] -= h;
                let fd = (p.mean(&plus) - p.mean(&minus)) / (2.0 * h);
                for a in 0..M {
                    let err = (fd[a] - jac[(a, k)]).abs();
                    assert!(err < 1e-7 * (1.0 + fd[a].abs()), "side {side} ∂u{a}/∂x{k}: {err}");
                }
            }
        }
    }
}

/// Samples on both sides, random targets, two groups with full A⁻¹.
fn data(seed: u64, count: usize) -> FitData {
    let mut rng = stream(seed, 2, 0, StreamPurpose::Baseline);
    let xs: Vec<DVector<f64>> =
        (0..count).map(|k| state(&mut rng, if k % 3 == 0 { -1.0 } else { 1.0 })).collect();
    let states = DMatrix::from_fn(count, N, |r, c| xs[r][c]);
    let targets = DMatrix::from_fn(count, M, |_, _| rng.random_range(-2.0..2.0));
    let groups = (0..2)
        .map(|g| {
            let b = DMatrix::from_fn(M, M, |_, _| rng.random_range(-1.0..1.0));
            FitGroup { lambda: 0.5 + g as f64, a_inv: &b * b.transpose() + DMatrix::identity(M, M) }
        })
        .collect();
    FitData::new(states, targets, (0..count).map(|i| i % 2).collect(), groups).expect("data")
}

#[test]
fn the_fit_objective_is_the_policys_on_the_original_data_and_its_gradient_matches() {
    let (_, p) = policies(3);
    let d = data(3, 200);
    // L(θ) = (1/N) Σ λ_g ½ (y − μπ(x))ᵀ A_g⁻¹ (y − μπ(x)), computed from μπ directly.
    let mut direct = 0.0;
    for r in 0..d.len() {
        let x = d.states().row(r).transpose();
        let e = d.targets().row(r).transpose() - p.mean(&x);
        let g = &d.groups()[d.group_of_sample()[r]];
        direct += g.lambda * 0.5 * (e.transpose() * &g.a_inv * &e)[(0, 0)];
    }
    direct /= d.len() as f64;
    let loss = fit_loss(&p, &d, 0.0).expect("loss");
    assert!((loss - direct).abs() < 1e-10 * direct, "loss {loss} vs direct {direct}");

    let grad = fit_gradient(&p, &d, 0.0).expect("gradient");
    let theta = p.params();
    let h = 1e-6;
    for k in (0..theta.len()).step_by(3) {
        let at = |delta: f64| {
            let mut q = p.clone();
            let mut t = theta.clone();
            t[k] += delta;
            q.set_params(&t).expect("params");
            fit_loss(&q, &d, 0.0).expect("loss")
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        assert!((fd - grad[k]).abs() < 1e-6 * (1.0 + fd.abs()), "θ[{k}]: {fd} vs {}", grad[k]);
    }
}

#[test]
fn a_fit_to_a_mirrored_teacher_recovers_its_actions_on_both_sides() {
    let (_, teacher) = policies(4);
    let (_, mut student) = policies(5);
    let mut rng = stream(4, 3, 0, StreamPurpose::Baseline);
    let xs: Vec<DVector<f64>> = (0..400).map(|k| state(&mut rng, [-1.0, 1.0][k % 2])).collect();
    let states = DMatrix::from_fn(xs.len(), N, |r, c| xs[r][c]);
    let targets = teacher.mean_batch(&states);
    let group = FitGroup { lambda: 1.0, a_inv: DMatrix::identity(M, M) };
    let d = FitData::new(states, targets.clone(), vec![0; xs.len()], vec![group]).expect("data");
    let before = fit_loss(&student, &d, 0.0).expect("loss");
    let params = FitParams { max_iterations: 500, l2: 0.0, ..FitParams::default() };
    fit_policy(&mut student, &d, &params).expect("fit");
    let after = fit_loss(&student, &d, 0.0).expect("loss");
    assert!(after < 1e-3 * before, "loss {before} → {after}");
    assert_eq!(student.mirror(), Some(&mirror()), "the fit keeps the mirror");
}

#[test]
fn bad_mirrors_are_refused_and_the_save_format_carries_a_good_one() {
    let mut rng = stream(6, 0, 0, StreamPurpose::PolicyInit);
    let build = |m: Mirror, rng: &mut _| {
        let config = PolicyConfig { hidden: vec![3], mirror: Some(m), ..PolicyConfig::default() };
        GaussianMlpPolicy::new(&config, N, M, vec![0, 1, 2], rng)
    };
    let not_involution = Mirror { state: vec![1, 2, 0, 3, 4, 5, 6], ..mirror() };
    let short = Mirror { action: vec![1, 0], ..mirror() };
    let moved_switch = Mirror { state: vec![0, 1, 2, 3, 4, 6, 5], ..mirror() };
    let out_of_range = Mirror { switch: N, ..mirror() };
    for bad in [not_involution, short, moved_switch, out_of_range] {
        let err = build(bad.clone(), &mut rng).expect_err("refused");
        assert!(err.to_string().contains("mirror"), "{bad:?}: {err}");
    }

    let (plain, p) = policies(7);
    let loaded = GaussianMlpPolicy::from_bytes(&p.to_bytes()).expect("loads");
    assert_eq!(loaded, p);
    assert_eq!(loaded.mirror(), Some(&mirror()));
    // A policy without a mirror is written as before: no "mirror" field.
    let text = String::from_utf8(plain.to_bytes()).expect("UTF-8");
    assert!(!text.contains("mirror"));
    // A file whose mirror is not an involution does not load.
    let bytes = String::from_utf8(p.to_bytes()).expect("UTF-8");
    let broken = bytes.replacen("\"action\": [\n      2,", "\"action\": [\n      1,", 1);
    assert_ne!(broken, bytes, "the edit applies");
    let err = GaussianMlpPolicy::from_bytes(broken.as_bytes()).expect_err("refused");
    assert!(err.to_string().contains("mirror"), "{err}");
}
