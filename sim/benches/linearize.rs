//! Finite-difference linearization per time step (core's `linearize`, parallel over t):
//! walker forward and central differences on one thread, the overhead beyond the raw
//! (n + m + 1) steps, the speed-up on two threads, and the swimmer.
//!
//! `cargo bench -p cgps-sim --bench linearize`
//!
//! The machine is shared, so every figure is given twice: wall-clock time, and on-CPU time
//! (the run time the kernel accounts to this process's threads in `/proc/self/task/*/schedstat`,
//! in ns), which does not count the time other jobs held the cores. Each is printed as the
//! minimum and the median over repetitions, and the step, plain-step and linearization
//! measurements alternate round after round so that their ratios see the same load.
//!
//! For the 2-thread runs it also prints how much of the two cores the fastest run had (its
//! summed on-CPU time over twice its wall time) with each worker thread's own on-CPU time, and
//! the summed on-CPU time against the 1-thread run's: equal means the two threads do exactly
//! one thread's work, so on two free cores the speed-up is 2× up to the balance of the halves.

use std::time::Instant;

use cgps_core::linearize::{FdMethod, FdParams, linearize};
use cgps_core::{Dynamics, Split};
use cgps_sim::demo::demo_rollout;
use cgps_sim::{RobotDynamics, TaskSpec};
use nalgebra::{DMatrix, DVector};

/// Repetitions of every measurement in one round.
const REPS: usize = 3;

/// Rounds of alternating walker measurements.
const ROUNDS: usize = 6;

/// Extra 2-thread repetitions after the rounds.
const PARALLEL_REPS: usize = 24;

/// On-CPU time of all of this process's threads so far, s.
fn process_cpu_seconds() -> f64 {
    let dir = std::fs::read_dir("/proc/self/task").expect("/proc/self/task");
    let ns: u64 = dir
        .filter_map(|e| std::fs::read_to_string(e.ok()?.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum();
    ns as f64 * 1e-9
}

/// Wall-clock and on-CPU time per unit, µs.
#[derive(Clone, Copy)]
struct Figure {
    wall: f64,
    cpu: f64,
}

/// Every repetition's [`Figure`], over all rounds.
#[derive(Clone, Default)]
struct Samples(Vec<Figure>);

impl Samples {
    fn extend(&mut self, other: Samples) {
        self.0.extend(other.0);
    }

    /// The minimum of each column (the figure least disturbed by other jobs).
    fn min(&self) -> Figure {
        let min = |f: fn(&Figure) -> f64| self.0.iter().map(f).fold(f64::INFINITY, f64::min);
        Figure { wall: min(|f| f.wall), cpu: min(|f| f.cpu) }
    }

    /// The median of each column.
    fn median(&self) -> Figure {
        let median = |f: fn(&Figure) -> f64| {
            let mut v: Vec<f64> = self.0.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        Figure { wall: median(|f| f.wall), cpu: median(|f| f.cpu) }
    }
}

/// Runs `f` `REPS` times; `units` is how many units (time steps) one run covers.
///
/// The kernel brings a thread's run time up to date when the thread stops running, so the
/// measuring thread sleeps briefly before each reading (and the pool's workers have gone idle).
fn measure(units: usize, mut f: impl FnMut()) -> Samples {
    let settle = || std::thread::sleep(std::time::Duration::from_millis(3));
    Samples(
        (0..REPS)
            .map(|_| {
                settle();
                let (cpu0, start) = (process_cpu_seconds(), Instant::now());
                f();
                let wall = start.elapsed().as_secs_f64();
                settle();
                let cpu = process_cpu_seconds() - cpu0;
                let k = 1e6 / units as f64;
                Figure { wall: wall * k, cpu: cpu * k }
            })
            .collect(),
    )
}

/// Time per time step of linearizing (xs, us) on a pool of `threads`.
fn lin(
    d: &dyn Dynamics,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    method: FdMethod,
    pool: &rayon::ThreadPool,
) -> Samples {
    let n = d.state_dim();
    let fd = FdParams { method, epsilon: if method == FdMethod::Forward { 1e-7 } else { 1e-5 } };
    let noise = DMatrix::zeros(n, n);
    measure(xs.len() - 1, || {
        pool.install(|| {
            std::hint::black_box(linearize(d, xs, us, &fd, &noise).expect("linearize"));
        })
    })
}

/// On-CPU time of every worker thread of `pool` so far, s (`/proc/thread-self/schedstat`, read
/// by each worker itself).
fn pool_cpu_seconds(pool: &rayon::ThreadPool) -> Vec<f64> {
    pool.broadcast(|_| {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
            .map_or(f64::NAN, |ns| ns as f64 * 1e-9)
    })
}

/// One 2-thread repetition: its figure and each pool thread's on-CPU time, µs per step.
struct ParallelRun {
    figure: Figure,
    threads: Vec<f64>,
}

/// Like [`lin`] (forward differences), `reps` times, keeping every repetition's on-CPU time
/// of each of the pool's threads.
fn lin_per_thread(
    d: &dyn Dynamics,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    pool: &rayon::ThreadPool,
    reps: usize,
) -> Vec<ParallelRun> {
    let n = d.state_dim();
    let fd = FdParams { method: FdMethod::Forward, epsilon: 1e-7 };
    let noise = DMatrix::zeros(n, n);
    let k = 1e6 / (xs.len() - 1) as f64;
    (0..reps)
        .map(|_| {
            std::thread::sleep(std::time::Duration::from_millis(3));
            let (threads0, cpu0, start) =
                (pool_cpu_seconds(pool), process_cpu_seconds(), Instant::now());
            pool.install(|| {
                std::hint::black_box(linearize(d, xs, us, &fd, &noise).expect("linearize"));
            });
            let wall = start.elapsed().as_secs_f64();
            std::thread::sleep(std::time::Duration::from_millis(3));
            let cpu = process_cpu_seconds() - cpu0;
            let threads: Vec<f64> =
                pool_cpu_seconds(pool).iter().zip(&threads0).map(|(b, a)| (b - a) * k).collect();
            ParallelRun { figure: Figure { wall: wall * k, cpu: cpu * k }, threads }
        })
        .collect()
}

/// Passes over the trajectory per step or plain-step measurement (about 0.1 s of work, long
/// against the scheduler's accounting granularity).
const PASSES: usize = 20;

/// Time of one Markov step over the trajectory, on the one-thread pool (as the linearization).
fn step(
    d: &dyn Dynamics,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    pool: &rayon::ThreadPool,
) -> Samples {
    measure(PASSES * (xs.len() - 1), || {
        pool.install(|| {
            for _ in 0..PASSES {
                for t in 0..xs.len() - 1 {
                    std::hint::black_box(d.step(t, &xs[t], &us[t]).expect("step"));
                }
            }
        })
    })
}

/// Time of one plain rapier step in a continuously stepped world, on the one-thread pool.
fn raw(
    d: &RobotDynamics,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    pool: &rayon::ThreadPool,
) -> Samples {
    let steps = xs.len() - 1;
    measure(PASSES * steps, || {
        pool.install(|| {
            for _ in 0..PASSES {
                std::hint::black_box(d.rollout_persistent(&xs[0], &us[..steps]).expect("rollout"));
            }
        })
    })
}

fn main() {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");

    let walker = TaskSpec::walker_default().build().expect("walker");
    let demo = demo_rollout(&walker, Split::Train, 0, 201).expect("demo");
    let d = walker.dynamics(Split::Train, 0).expect("dynamics");
    let (x, u) = (&demo.x[..], &demo.u[..]);
    let k = (18 + 6 + 1) as f64;
    let [mut st, mut rw, mut f1] = [Samples::default(), Samples::default(), Samples::default()];
    let mut f2 = Vec::new();
    for _ in 0..ROUNDS {
        st.extend(step(d, x, u, &one));
        rw.extend(raw(d, x, u, &one));
        f1.extend(lin(d, x, u, FdMethod::Forward, &one));
        f2.extend(lin_per_thread(d, x, u, &two, REPS));
    }
    // More 2-thread repetitions than the others: the fastest of them is the one most likely
    // to have had both cores.
    f2.extend(lin_per_thread(d, x, u, &two, PARALLEL_REPS));
    let c1 = lin(d, x, u, FdMethod::Central, &one);
    let row = |what: &str, s: &Samples, note: &str| {
        let (min, median) = (s.min(), s.median());
        println!(
            "{what:<40} {:8.1} {:8.1}   {:8.1} {:8.1}   {note}",
            min.wall, median.wall, min.cpu, median.cpu
        );
    };
    println!("{:<40} {:>8} {:>8}   {:>8} {:>8}", "µs", "wall min", "median", "CPU min", "median");
    row("walker Markov step", &st, "");
    row("walker plain rapier step", &rw, "");
    row("walker forward FD, 1 thread, per step", &f1, "(target <= 600)");
    let (f1m, stm, rwm) = (f1.min(), st.min(), rw.min());
    println!(
        "  overhead beyond {k} Markov steps (min)   wall {:+.1}%, on-CPU {:+.1}%   (target <= 15%)",
        (f1m.wall / (k * stm.wall) - 1.0) * 100.0,
        (f1m.cpu / (k * stm.cpu) - 1.0) * 100.0
    );
    println!(
        "  overhead beyond {k} plain steps (min)    wall {:+.1}%, on-CPU {:+.1}%",
        (f1m.wall / (k * rwm.wall) - 1.0) * 100.0,
        (f1m.cpu / (k * rwm.cpu) - 1.0) * 100.0
    );
    row("walker central FD, 1 thread, per step", &c1, "");
    let f2s = Samples(f2.iter().map(|r| r.figure).collect());
    row("walker forward FD, 2 threads, per step", &f2s, "(on-CPU: sum of both threads)");
    // The fastest 2-thread run by wall clock, and how much of the two cores it had: its
    // threads' on-CPU time over 2 × its wall time (1 = both cores the whole run).
    let fastest =
        f2.iter().min_by(|a, b| a.figure.wall.total_cmp(&b.figure.wall)).expect("2-thread runs");
    let occupancy = fastest.figure.cpu / (2.0 * fastest.figure.wall);
    println!(
        "  wall speed-up, best 1-thread / best 2-thread: {:.2}x (target >= 1.8); that 2-thread run had {:.0}% of 2 cores, per-thread on-CPU [{}] µs per step",
        f1m.wall / fastest.figure.wall,
        occupancy * 100.0,
        fastest.threads.iter().map(|c| format!("{c:.1}")).collect::<Vec<_>>().join(", "),
    );
    // The on-CPU time summed over both threads against one thread's: equal means the
    // parallel run does no extra work (no allocator or cache contention to speak of), so on
    // two free cores the wall time would be half of it, up to the balance of 200 equal steps.
    let f2m = f2s.min();
    println!(
        "  on-CPU 2 threads (sum) / 1 thread: {:.3} (min over runs); speed-up on two free cores if the halves balance, 2 x 1-thread on-CPU / 2-thread summed on-CPU: {:.2}x",
        f2m.cpu / f1m.cpu,
        2.0 * f1m.cpu / f2m.cpu
    );

    let swimmer = TaskSpec::swimmer_default().build().expect("swimmer");
    let s = swimmer.dynamics(Split::Train, 0).expect("dynamics");
    let us: Vec<DVector<f64>> = (0..201)
        .map(|t| DVector::from_fn(2, |k, _| 3.0 * ((t as f64) * 0.3 - k as f64).sin()))
        .collect();
    let xs = s.rollout(&DVector::zeros(10), &us[..200]).expect("rollout");
    let sw = lin(s, &xs, &us, FdMethod::Forward, &one);
    let swc = lin(s, &xs, &us, FdMethod::Central, &one);
    row("swimmer forward FD, 1 thread, per step", &sw, "(target <= 150)");
    row("swimmer central FD, 1 thread, per step", &swc, "");
}
