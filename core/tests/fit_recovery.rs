//! The policy fit against known answers: a target MLP recovered from its own samples, the
//! closed-form Σπ against a numerical minimizer, warm starts, the λ = 0 fallback, and
//! bitwise determinism across thread counts.

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use cgps_core::PolicyLinearization;
use cgps_core::fit::{FitData, FitGroup, FitParams, closed_form_sigma, fit_loss, fit_policy};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{Rng, StreamPurpose, stream};
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;

const STATE_DIM: usize = 5;
const ACTION_DIM: usize = 2;

fn rng(seed: u64) -> Rng {
    stream(seed, 0, 0, StreamPurpose::Baseline)
}

fn mlp(hidden: &[usize], seed: u64) -> GaussianMlpPolicy {
    let config = PolicyConfig { hidden: hidden.to_vec(), ..PolicyConfig::default() };
    GaussianMlpPolicy::new(&config, STATE_DIM, ACTION_DIM, vec![0, 1, 3, 4], &mut rng(seed))
        .expect("policy")
}

fn random_groups(count: usize, rng: &mut Rng, lambda: impl Fn(usize) -> f64) -> Vec<FitGroup> {
    (0..count)
        .map(|g| {
            let b = DMatrix::from_fn(ACTION_DIM, ACTION_DIM, |_, _| rng.random_range(-1.0..1.0));
            let a_inv = &b * b.transpose() + DMatrix::identity(ACTION_DIM, ACTION_DIM) * 0.3;
            FitGroup { lambda: lambda(g), a_inv }
        })
        .collect()
}

/// States, and targets produced by `teacher` (so a zero loss is attainable).
fn teacher_data(teacher: &GaussianMlpPolicy, count: usize, seed: u64) -> FitData {
    let mut r = rng(seed);
    let states =
        DMatrix::from_fn(count, STATE_DIM, |_, j| 2.0 * j as f64 + r.random_range(-1.5..1.5));
    let targets = teacher.mean_batch(&states);
    let groups = random_groups(6, &mut r, |g| 0.2 + g as f64);
    let group_of_sample = (0..count).map(|i| i % 6).collect();
    FitData::new(states, targets, group_of_sample, groups).expect("data")
}

#[test]
fn fit_recovers_a_target_mlp_from_its_own_samples() {
    let teacher = mlp(&[6], 1);
    let data = teacher_data(&teacher, 3000, 2);
    let mut student = mlp(&[12], 3);
    let params =
        FitParams { max_iterations: 3000, tolerance: 1e-10, l2: 0.0, ..FitParams::default() };
    let report = fit_policy(&mut student, &data, &params).expect("fit");
    assert!(report.loss_before > 1e-2, "the student starts away from the target: {report:?}");
    assert!(report.loss_after < 1e-6 * report.loss_before, "{report:?}");
    assert!(!report.unweighted_fallback);
    // The recovered mean generalizes to states the fit did not see (same region).
    let held_out = teacher_data(&teacher, 200, 4);
    let err =
        (student.mean_batch(held_out.states()) - teacher.mean_batch(held_out.states())).amax();
    assert!(err < 1e-2, "held-out mean error {err}");
    assert_eq!(fit_loss(&student, &data, 0.0).expect("loss"), report.loss_after);
}

#[test]
fn warm_start_continues_from_the_current_parameters() {
    let teacher = mlp(&[6], 5);
    let data = teacher_data(&teacher, 1500, 6);
    let mut student = mlp(&[12], 7);
    let short = FitParams { max_iterations: 30, tolerance: 0.0, ..FitParams::default() };
    let first = fit_policy(&mut student, &data, &short).expect("fit");
    let second = fit_policy(&mut student, &data, &short).expect("fit");
    // The second fit starts where the first ended (the normalization refit keeps μπ).
    assert!((second.loss_before - first.loss_after).abs() <= 1e-9 * first.loss_after.max(1e-300));
    assert!(second.loss_after < first.loss_after);
    // A cold start begins from a fresh draw instead, far from the first fit's result.
    let cold = FitParams { warm_start: false, ..short.clone() };
    let third = fit_policy(&mut student.clone(), &data, &cold).expect("fit");
    assert!(third.loss_before > 10.0 * second.loss_after, "{third:?}");
}

#[test]
fn zero_lambdas_fall_back_to_unweighted_fitting() {
    let teacher = mlp(&[6], 8);
    let mut data = teacher_data(&teacher, 800, 9);
    data = FitData::new(
        data.states().clone(),
        data.targets().clone(),
        data.group_of_sample().to_vec(),
        data.groups().iter().map(|g| FitGroup { lambda: 0.0, ..g.clone() }).collect(),
    )
    .expect("data");
    let mut student = mlp(&[12], 10);
    let report = fit_policy(&mut student, &data, &FitParams::default()).expect("fit");
    assert!(report.unweighted_fallback);
    assert!(report.loss_after < 0.1 * report.loss_before, "{report:?}");
}

/// Σ_g λ_g n_g ½ [tr(Σπ A_g⁻¹) − log|Σπ|] for Σπ = diag(exp(2 log_sigma)).
struct SigmaObjective {
    weights: Vec<f64>,
    a_inv: Vec<DMatrix<f64>>,
}

impl CostFunction for SigmaObjective {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, log_sigma: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let var: Vec<f64> = log_sigma.iter().map(|l| (2.0 * l).exp()).collect();
        let sigma = DMatrix::from_diagonal(&DVector::from_vec(var.clone()));
        let log_det: f64 = var.iter().map(|v| v.ln()).sum();
        Ok(self
            .weights
            .iter()
            .zip(&self.a_inv)
            .map(|(w, a)| w * 0.5 * ((&sigma * a).trace() - log_det))
            .sum())
    }
}

#[test]
fn closed_form_sigma_matches_a_numerical_minimizer() {
    let teacher = mlp(&[6], 11);
    let data = teacher_data(&teacher, 600, 12);
    let counts = (0..data.groups().len())
        .map(|g| data.group_of_sample().iter().filter(|&&s| s == g).count() as f64)
        .collect::<Vec<_>>();
    let objective = SigmaObjective {
        weights: data.groups().iter().zip(&counts).map(|(g, n)| g.lambda * n).collect(),
        a_inv: data.groups().iter().map(|g| g.a_inv.clone()).collect(),
    };
    let simplex = vec![vec![0.0, 0.0], vec![0.5, 0.0], vec![0.0, 0.5]];
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-14).expect("solver");
    let result = Executor::new(objective, solver)
        .configure(|s| s.max_iters(5000))
        .run()
        .expect("Nelder-Mead");
    let best = result.state().get_best_param().expect("best").clone();
    let numeric: Vec<f64> = best.iter().map(|l| l.exp()).collect();

    let closed = closed_form_sigma(&data, 1e-6);
    for j in 0..ACTION_DIM {
        assert!(
            (closed[j] / numeric[j] - 1.0).abs() < 1e-5,
            "σ_{j}: {} vs {}",
            closed[j],
            numeric[j]
        );
    }
    // fit_policy installs exactly this Σπ.
    let mut student = mlp(&[12], 13);
    fit_policy(&mut student, &data, &FitParams { max_iterations: 2, ..FitParams::default() })
        .expect("fit");
    assert_eq!(student.sigma_diag(), &closed);
    assert_eq!(student.covariance(), DMatrix::from_diagonal(&closed.map(|s| s * s)));
    // The floor: a min_std above the optimum wins.
    let floored = closed_form_sigma(&data, 10.0);
    assert!(floored.iter().all(|&s| s == 10.0));
}

#[test]
fn fit_is_bitwise_identical_on_one_and_two_threads() {
    let teacher = mlp(&[6], 14);
    // Several chunks of samples, so the parallel reduction matters.
    let data = teacher_data(&teacher, 5000, 15);
    let params = FitParams { max_iterations: 25, tolerance: 0.0, ..FitParams::default() };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        let mut student = mlp(&[12], 16);
        let report = pool.install(|| fit_policy(&mut student, &data, &params)).expect("fit");
        (student, report)
    };
    let (one, report_one) = run(1);
    let (two, report_two) = run(2);
    assert_eq!(report_one.iterations, 25);
    let bits = |p: &GaussianMlpPolicy| p.params().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one), bits(&two));
    assert_eq!(one, two);
    assert_eq!(report_one.loss_after.to_bits(), report_two.loss_after.to_bits());
}
