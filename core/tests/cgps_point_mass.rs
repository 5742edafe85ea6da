//! CGPS (Algorithm 1) end to end on an analytic task: a 2-D point mass with quadratic drag
//! that must come to rest at the origin, from 4 training and 2 held-out initial positions,
//! with a nonlinear (softplus) policy of 12 hidden units.

use cgps_core::cgps::{Algorithm, Cgps, CgpsConfig, IterationRecord, run_in_process};
use cgps_core::problem::{Problem, Split};
use cgps_core::trajectory_cost;
use cgps_core::{ilqg, sampling};
use cgps_testkit::point_mass::{HORIZON, PointMassTask, initial_trajectories};
use nalgebra::DVector;

fn config(algorithm: Algorithm, iterations: u64) -> CgpsConfig {
    let mut config = CgpsConfig {
        algorithm,
        seed: 7,
        iterations,
        samples_per_condition: 8,
        ..CgpsConfig::default()
    };
    config.policy.hidden = vec![12];
    config.cost_schedule.ramp_iterations = 5;
    // The policy fits these trajectories closely from the start, so the KL starts small; a
    // large step makes λ (and the pull of the constraint) grow within a test's iterations.
    config.duals.initial_lambda = 0.1;
    config.duals.eta = 20.0;
    config
}

fn train(algorithm: Algorithm, iterations: u64) -> (Cgps, Vec<IterationRecord>, PointMassTask) {
    let task = PointMassTask::new();
    let config = config(algorithm, iterations);
    let q0 = initial_trajectories(&task, &config);
    let mut cgps = Cgps::new(config, q0, 4, 2, vec![0, 1, 2, 3]).expect("valid run");
    let mut records = Vec::new();
    run_in_process(&mut cgps, &task, &mut |r| records.push(r.clone())).expect("training runs");
    (cgps, records, task)
}

#[test]
fn cgps_brings_policy_and_trajectories_into_agreement() {
    let (_, records, task) = train(Algorithm::Cgps, 20);
    for r in &records {
        eprintln!(
            "iter {:2} cost_q {:8.3} cost_pi {:8.3} kl {:9.5} lambda mean {:8.4} max {:8.4}",
            r.iteration,
            r.cost_q.iter().sum::<f64>(),
            r.cost_policy.iter().sum::<f64>(),
            r.kl.iter().sum::<f64>() / r.kl.len() as f64,
            r.lambda.mean,
            r.lambda.max
        );
    }
    let mean_kl = |r: &IterationRecord| r.kl.iter().sum::<f64>() / r.kl.len() as f64;
    let first = &records[0];
    let last = records.last().expect("records");

    // The KL between each q_i and π falls toward zero.
    assert!(mean_kl(last) < 0.25 * mean_kl(first), "KL {} -> {}", mean_kl(first), mean_kl(last));
    for (i, (&k0, &k1)) in first.kl.iter().zip(&last.kl).enumerate() {
        assert!(k1 < k0, "condition {i}: KL {k0} -> {k1}");
    }
    // λ rises while the constraint is violated (KL > 0 on every iteration here).
    for w in records.windows(2) {
        assert!(
            w[1].lambda.mean > w[0].lambda.mean,
            "lambda did not rise at iteration {}",
            w[1].iteration
        );
    }
    // The deterministic policy alone is within 10% of the trajectories' cost.
    for (i, (&cq, &cp)) in last.cost_q.iter().zip(&last.cost_policy).enumerate() {
        assert!(cp <= 1.10 * cq, "condition {i}: policy cost {cp} vs trajectory cost {cq}");
    }
    // Held-out conditions: the policy is close to optimal there too (iLQG solved from the
    // held-out initial state gives the reference) and far better than doing nothing.
    for i in 0..task.num_conditions(Split::Test) {
        let c = task.condition(Split::Test, i);
        let zeros = vec![DVector::zeros(2); HORIZON];
        let optimal = ilqg::optimize(
            c.dynamics,
            c.cost,
            c.initial.mean(),
            &zeros,
            &ilqg::IlqgParams::default(),
        )
        .expect("iLQG")
        .cost;
        let cost = last.cost_policy_test[i];
        let idle = zero_action_cost(&task, i);
        eprintln!("held-out {i}: policy {cost:.4}, iLQG {optimal:.4}, zero action {idle:.4}");
        assert!(cost <= 1.5 * optimal, "held-out {i}: policy cost {cost} vs optimal {optimal}");
        assert!(cost < 0.75 * idle, "held-out {i}: policy cost {cost} vs zero action {idle}");
    }
}

fn zero_action_cost(task: &PointMassTask, i: usize) -> f64 {
    let c = task.condition(Split::Test, i);
    let (xs, us) =
        sampling::rollout(c.dynamics, c.initial.mean(), HORIZON, &mut |_, _| DVector::zeros(2))
            .expect("rollout");
    trajectory_cost(c.cost, &xs, &us)
}

#[test]
fn same_seed_gives_bitwise_identical_policy_with_one_and_two_threads() {
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| train(Algorithm::Cgps, 3).0.policy().expect("policy").params())
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.len(), two.len());
    assert!(one.iter().zip(two.iter()).all(|(a, b)| a.to_bits() == b.to_bits()), "θ differs");
}

#[test]
fn no_constraint_ablation_holds_lambda() {
    let (_, records, _) = train(Algorithm::NoConstraint, 3);
    let l0 = records[0].lambda;
    assert!(records.iter().all(|r| r.lambda == l0), "λ moved in the unconstrained ablation");
}

/// Every method's state (ISGPS's sample pools, w_r and θ*; DAGGER's data set) survives a
/// checkpoint: a run resumed from one ends bitwise where the uninterrupted run ends.
#[test]
fn checkpoint_round_trip_resumes_bitwise() {
    let task = PointMassTask::new();
    for algorithm in [
        Algorithm::Cgps,
        Algorithm::Dagger,
        Algorithm::Isgps,
        Algorithm::IsgpsAdapted,
        Algorithm::Vgps,
    ] {
        let mut config = config(algorithm, 4);
        config.isgps.guiding_samples = 6;
        config.isgps.policy_samples = 4;
        config.isgps.max_iterations = 30;
        let q0 = initial_trajectories(&task, &config);
        let mut straight =
            Cgps::new(config.clone(), q0.clone(), 4, 2, vec![0, 1, 2, 3]).expect("run");
        run_in_process(&mut straight, &task, &mut |_| {}).expect("train");

        let mut first_half = Cgps::new(config, q0, 4, 2, vec![0, 1, 2, 3]).expect("run");
        cgps_core::cgps::run_iteration(&mut first_half, &task).expect("iteration");
        cgps_core::cgps::run_iteration(&mut first_half, &task).expect("iteration");
        let saved = serde_json::to_string(&first_half).expect("serialize");
        let mut resumed: Cgps = serde_json::from_str(&saved).expect("deserialize");
        run_in_process(&mut resumed, &task, &mut |_| {}).expect("train");

        let (a, b) = (straight.policy().expect("policy"), resumed.policy().expect("policy"));
        let bits = |p: &cgps_core::policy::GaussianMlpPolicy| -> Vec<u64> {
            p.params().iter().chain(p.sigma_diag().iter()).map(|v| v.to_bits()).collect()
        };
        assert_eq!(bits(a), bits(b), "{}: the resumed policy differs", algorithm.name());
        assert_eq!(straight.history().len(), resumed.history().len());
    }
}

#[test]
fn steps_out_of_order_and_bad_results_are_typed_errors() {
    let task = PointMassTask::new();
    let config = config(Algorithm::Cgps, 2);
    let q0 = initial_trajectories(&task, &config);
    let mut cgps = Cgps::new(config, q0, 4, 2, vec![0, 1, 2, 3]).expect("run");
    assert!(cgps.update_policy().is_err(), "policy update before any results");
    assert!(cgps.apply_results(Vec::new()).is_err(), "results before jobs");
    let jobs = cgps.jobs().expect("jobs");
    let mut results: Vec<_> = jobs
        .iter()
        .map(|j| {
            cgps_core::cgps::run_job(j, task.condition(Split::Train, j.condition)).expect("job")
        })
        .collect();
    let missing = results[..3].to_vec();
    assert!(cgps.apply_results(missing).is_err(), "a missing condition is rejected");
    // State entry 2 of sample 3 at time step 0.
    let good = results[1].samples[0][(2, 3)];
    results[1].samples[0][(2, 3)] = f64::NAN;
    let e = cgps.apply_results(results.clone()).expect_err("a NaN sample is rejected");
    assert!(e.to_string().contains("results[1].samples[0][3]"), "the sample is named: {e}");
    results[1].samples[0][(2, 3)] = good;
    cgps.apply_results(results).expect("good results are accepted after bad ones");
    assert!(Cgps::new(CgpsConfig::default(), Vec::new(), 4, 2, vec![0]).is_err(), "no conditions");
}

/// Variational GPS on the point mass: the M-projection brings the policy to the trajectories'
/// cost within its iterations, on training and on held-out conditions.
#[test]
fn variational_gps_policy_matches_its_trajectories() {
    let (_, records, task) = train(Algorithm::Vgps, 12);
    let last = records.last().expect("records");
    for (i, (&cq, &cp)) in last.cost_q.iter().zip(&last.cost_policy).enumerate() {
        eprintln!("vgps condition {i}: policy {cp:.4}, q {cq:.4}");
        assert!(cp <= 1.25 * cq, "condition {i}: policy cost {cp} vs trajectory cost {cq}");
    }
    for (i, &cost) in last.cost_policy_test.iter().enumerate() {
        let idle = zero_action_cost(&task, i);
        eprintln!("vgps held-out {i}: policy {cost:.4}, zero action {idle:.4}");
        assert!(cost < 0.75 * idle, "held-out {i}: policy cost {cost} vs zero action {idle}");
    }
    assert!(records.iter().all(|r| r.effective_sample_size.is_empty()));
}

/// ISGPS and its adapted variant on the point mass: every iteration reports the effective
/// sample size of each condition at each step (between 1 and the pool's size), and the
/// returned policy (θ*) is far better than doing nothing on the held-out conditions.
#[test]
fn isgps_reports_effective_sample_sizes_and_returns_a_working_policy() {
    for algorithm in [Algorithm::Isgps, Algorithm::IsgpsAdapted] {
        let (_, records, task) = train(algorithm, 6);
        for r in &records {
            assert_eq!(r.effective_sample_size.len(), 4, "one profile per training condition");
            for ess in &r.effective_sample_size {
                assert_eq!(ess.len(), HORIZON);
                assert!(ess.iter().all(|&e| (1.0 - 1e-9..=80.0).contains(&e)), "{ess:?}");
            }
            let (min, mean) = r.effective_sample_size_summary().expect("a summary");
            eprintln!(
                "{} iter {}: cost_pi {:.4} ess min {min:.3} mean {mean:.3}",
                algorithm.name(),
                r.iteration,
                r.cost_policy.iter().sum::<f64>()
            );
        }
        let last = records.last().expect("records");
        for (i, &cost) in last.cost_policy_test.iter().enumerate() {
            let idle = zero_action_cost(&task, i);
            assert!(
                cost < idle,
                "{}: held-out {i}: {cost} vs zero action {idle}",
                algorithm.name()
            );
        }
    }
}

#[test]
fn isgps_gives_bitwise_identical_policies_with_one_and_two_threads() {
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| train(Algorithm::IsgpsAdapted, 3).0.policy().expect("policy").params())
    };
    let (one, two) = (run(1), run(2));
    assert!(one.iter().zip(two.iter()).all(|(a, b)| a.to_bits() == b.to_bits()), "θ differs");
}
