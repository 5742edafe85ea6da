//! Timings of the trajectory optimizer's kernels at n = 18, m = 6, T = 500, single-threaded:
//! the mean backward pass (Eq. 3–5), the covariance pass (S_t forward plus the backward sweep
//! with 5 K/A iterations per step), and the closed-form Eq. 8 on 6×6.
//!
//! Prints the median and the minimum over repeated runs, of the wall-clock time and of the
//! thread's on-CPU time. Run with `cargo bench -p cgps-core --bench trajopt`.

use std::hint::black_box;
use std::time::Instant;

use cgps_core::cost::CostDerivatives;
use cgps_core::trajopt::backward::{MeanPassWorkspace, PolicyPull, mean_pass};
use cgps_core::trajopt::covariance::{
    CovarianceInput, CovarianceWorkspace, backward_sweep, covariance_pass, forward_s,
};
use cgps_core::trajopt::eq8::{self, Eq8Solver};
use cgps_core::trajopt::{PolicyTerms, TrajOptParams};
use cgps_core::{LinearDynamics, LinearDynamicsParts, QuadraticCost};
use nalgebra::{DMatrix, DVector};

const N: usize = 18;
const M: usize = 6;
const T: usize = 500;

struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }
    fn matrix(&mut self, r: usize, c: usize) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| self.next())
    }
    fn spd(&mut self, n: usize, shift: f64) -> DMatrix<f64> {
        let b = self.matrix(n, n);
        &b * b.transpose() / n as f64 + DMatrix::identity(n, n) * shift
    }
}

fn median(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// This thread's on-CPU time so far, s (`/proc/thread-self/schedstat`, first field, ns). The
/// kernel brings it up to date when the thread stops running, so [`time`] sleeps before each
/// reading.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// Median and minimum, seconds, of the wall-clock and of the on-CPU times of a kernel.
struct Timing {
    wall: (f64, f64),
    cpu: (f64, f64),
}

/// Times `repeats` runs after one warm-up run. The minimum is the figure least disturbed by
/// other processes on a shared machine; the on-CPU time also leaves out the time this thread
/// waited for a core.
fn time<F: FnMut()>(repeats: usize, mut f: F) -> Timing {
    let settle = || std::thread::sleep(std::time::Duration::from_millis(1));
    f();
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        settle();
        let cpu0 = thread_cpu_seconds();
        let clock = Instant::now();
        f();
        wall.push(clock.elapsed().as_secs_f64());
        settle();
        cpu.push(thread_cpu_seconds() - cpu0);
    }
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    Timing { wall: (median(wall.clone()), min(&wall)), cpu: (median(cpu.clone()), min(&cpu)) }
}

/// Prints a per-time-step (or per-call) figure in µs: wall-clock median and minimum, on-CPU
/// median and minimum.
fn report(what: &str, timing: &Timing, per: f64) {
    let us = |s: f64| s / per * 1e6;
    println!(
        "{what:<52} wall median {:8.2} min {:8.2} | on-CPU median {:8.2} min {:8.2} us",
        us(timing.wall.0),
        us(timing.wall.1),
        us(timing.cpu.0),
        us(timing.cpu.1)
    );
}

/// Copies `from` into `to` without allocating (`Vec::clone_from` would reallocate every
/// matrix inside the timed region).
fn reset(to: &mut [DMatrix<f64>], from: &[DMatrix<f64>]) {
    for (dst, src) in to.iter_mut().zip(from) {
        dst.copy_from(src);
    }
}

fn main() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool");
    pool.install(run);
}

fn run() {
    let mut rng = Lcg(7);
    let lin = LinearDynamics::new(LinearDynamicsParts {
        f_x: (0..T - 1).map(|_| DMatrix::identity(N, N) + rng.matrix(N, N) * 0.05).collect(),
        f_u: (0..T - 1).map(|_| rng.matrix(N, M) * 0.1).collect(),
        f_c: (0..T - 1).map(|_| DVector::zeros(N)).collect(),
        noise: vec![DMatrix::identity(N, N) * 1e-6; T - 1],
    })
    .expect("valid dynamics");
    let quad = QuadraticCost::new(
        (0..T)
            .map(|_| CostDerivatives {
                l: 1.0,
                l_x: DVector::from_fn(N, |_, _| rng.next()),
                l_u: DVector::from_fn(M, |_, _| rng.next()),
                l_xx: rng.spd(N, 0.1),
                l_uu: rng.spd(M, 0.5),
                l_ux: rng.matrix(M, N) * 0.05,
            })
            .collect(),
    )
    .expect("valid cost");
    let x_hat: Vec<_> = (0..T).map(|_| DVector::from_fn(N, |_, _| rng.next())).collect();
    let u_hat: Vec<_> = (0..T).map(|_| DVector::from_fn(M, |_, _| rng.next())).collect();
    let sigma = rng.spd(M, 0.2);
    let terms = PolicyTerms {
        mu: (0..T).map(|_| DVector::from_fn(M, |_, _| rng.next())).collect(),
        mu_x: (0..T).map(|_| rng.matrix(M, N) * 0.3).collect(),
        log_det_sigma: sigma.determinant().ln(),
        sigma,
    };
    let lambda = vec![1.0; T];
    let a_cov: Vec<_> = (0..T).map(|_| rng.spd(M, 0.5)).collect();
    let a_inv: Vec<_> =
        a_cov.iter().map(|a| a.clone().try_inverse().expect("invertible")).collect();
    let pull = PolicyPull { lambda: &lambda, a_inv: &a_inv, mu: &terms.mu, mu_x: &terms.mu_x };

    println!("trajopt kernels, n = {N}, m = {M}, T = {T}, single thread");
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
    let steps = T as f64;

    let mut ws = MeanPassWorkspace::new(N, M);
    let mean = time(41, || {
        black_box(
            mean_pass(&lin, &quad, &x_hat, &u_hat, Some(&pull), 0.0, &mut ws).expect("mean pass"),
        );
    });
    report("mean backward pass (Eq. 3-5), per step", &mean, steps);

    // Exactly 5 K/A iterations per step: the tolerance 0 never stops the inner loop early.
    let params = TrajOptParams {
        k_a_iterations: 5,
        k_a_tolerance: 0.0,
        outer_iterations: 2,
        outer_tolerance: 0.0,
        ..TrajOptParams::default()
    };
    let initial_cov = DMatrix::identity(N, N) * 1e-2;
    let input = CovarianceInput {
        lin: &lin,
        quad: &quad,
        u_hat: &u_hat,
        initial_cov: &initial_cov,
        policy: Some((&terms, &lambda)),
    };
    let big_k0: Vec<_> = terms.mu_x.clone();
    let mut cws = CovarianceWorkspace::new(N, M, T);
    let mut s_cov = vec![DMatrix::zeros(N, N); T];
    let forward = time(41, || {
        forward_s(&lin, &initial_cov, &big_k0, &a_cov, &mut s_cov, &mut cws);
        black_box(&s_cov);
    });
    let mut big_k = big_k0.clone();
    let mut a_work = a_cov.clone();
    // One covariance pass: S_t forward with the starting K_t, A_t, then the backward sweep
    // with `inner` K/A iterations per step (the starting gains are restored before each run).
    let mut pass_with = |inner: usize, with_forward: bool| {
        let params = TrajOptParams { k_a_iterations: inner, ..params.clone() };
        time(21, || {
            reset(&mut big_k, &big_k0);
            reset(&mut a_work, &a_cov);
            if with_forward {
                forward_s(&lin, &initial_cov, &big_k, &a_work, &mut s_cov, &mut cws);
            }
            let stats = backward_sweep(&input, &s_cov, &mut big_k, &mut a_work, &params, &mut cws)
                .expect("sweep");
            assert_eq!(stats.max_inner, inner);
            black_box(stats);
        })
    };
    let sweep_one = pass_with(1, false);
    let sweep = pass_with(5, false);
    if std::env::var_os("TRAJOPT_BENCH_SWEEP_ONLY").is_some() {
        for _ in 0..20 {
            black_box(pass_with(5, false));
        }
        return;
    }
    let pass = pass_with(5, true);
    report("S_t forward propagation, per step", &forward, steps);
    report("backward sweep, 1 K/A iteration, per step", &sweep_one, steps);
    report("backward sweep, 5 K/A iterations, per step", &sweep, steps);
    report("covariance pass (S forward + sweep of 5), per step", &pass, steps);
    let full = time(11, || {
        black_box(covariance_pass(&input, big_k0.clone(), a_cov.clone(), &params).expect("pass"));
    });
    report("covariance stage (2 passes + final S), per step", &full, steps);

    let q = rng.spd(M, 0.5);
    let m_mat = rng.spd(M, 0.1);
    let mut solver = Eq8Solver::new(M);
    let mut a = DMatrix::zeros(M, M);
    let mut a_inv_out = DMatrix::zeros(M, M);
    let reps = 2000.0;
    let batch = |f: &mut dyn FnMut()| {
        time(31, || {
            for _ in 0..reps as usize {
                f();
            }
        })
    };
    let cold = batch(&mut || {
        solver.forget_warm_start();
        solver.factor(black_box(&q), 0).expect("factor");
        solver.solve_into(black_box(&m_mat), 10.0, 0, &mut a, &mut a_inv_out).expect("solve");
        black_box(&a);
    });
    let warm = batch(&mut || {
        solver.solve_into(black_box(&m_mat), 10.0, 0, &mut a, &mut a_inv_out).expect("solve");
        black_box(&a);
    });
    let public = batch(&mut || {
        black_box(eq8::solve(black_box(&q), black_box(&m_mat), 10.0).expect("solve"));
    });
    report("Eq. 8 closed form 6x6 (factor Q + cold solve)", &cold, reps);
    report("Eq. 8 closed form 6x6 (warm solve, Q factored)", &warm, reps);
    report("eq8::solve 6x6 (with input checks, allocating)", &public, reps);
}
