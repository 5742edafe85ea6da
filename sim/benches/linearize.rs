//! Finite-difference linearization per time step (core's `linearize`, parallel over t):
//! walker forward and central differences on one thread, the overhead beyond the raw
//! (n + m + 1) steps, the speed-up on two threads, and the swimmer.
//!
//! `cargo bench -p cgps-sim --bench linearize`
//!
//! For the 2-thread run it also prints each worker thread's own on-CPU time: if the two
//! halves are balanced and add up to the 1-thread figure, the wall-clock speed-up on two free
//! cores is 1-thread on-CPU / busiest thread.
//!
//! The machine is shared, so every figure is given twice: wall-clock time, and on-CPU time
//! (the run time the kernel accounts to this process's threads in `/proc/self/task/*/schedstat`,
//! in ns), which does not count the time other jobs held the cores. Both are minima over
//! repetitions, and the step, plain-step and linearization measurements alternate round after
//! round so that their ratios see the same load.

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

/// On-CPU time of all of this process's threads so far, s.
fn process_cpu_seconds() -> f64 {
    let dir = std::fs::read_dir("/proc/self/task").expect("/proc/self/task");
    let ns: u64 = dir
        .filter_map(|e| std::fs::read_to_string(e.ok()?.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum();
    ns as f64 * 1e-9
}

/// Wall-clock and on-CPU time per unit, µs, each the minimum over repetitions.
#[derive(Clone, Copy)]
struct Figure {
    wall: f64,
    cpu: f64,
}

impl Figure {
    const NONE: Figure = Figure { wall: f64::INFINITY, cpu: f64::INFINITY };

    fn min(self, other: Figure) -> Figure {
        Figure { wall: self.wall.min(other.wall), cpu: self.cpu.min(other.cpu) }
    }
}

/// Runs `f` `REPS` times; `units` is how many units (time steps) one run covers.
///
/// The kernel brings a thread's run time up to date when the thread stops running, so the
/// measuring thread sleeps briefly before each reading (and the pool's workers have gone idle).
fn measure(units: usize, mut f: impl FnMut()) -> Figure {
    let settle = || std::thread::sleep(std::time::Duration::from_millis(3));
    (0..REPS).fold(Figure::NONE, |best, _| {
        settle();
        let (cpu0, start) = (process_cpu_seconds(), Instant::now());
        f();
        let wall = start.elapsed().as_secs_f64();
        settle();
        let cpu = process_cpu_seconds() - cpu0;
        let k = 1e6 / units as f64;
        best.min(Figure { wall: wall * k, cpu: cpu * k })
    })
}

/// Time per time step of linearizing (xs, us) on a pool of `threads`.
fn lin(
    d: &dyn Dynamics,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    method: FdMethod,
    pool: &rayon::ThreadPool,
) -> Figure {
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

/// Like [`lin`], and also the on-CPU time of each of the pool's threads, µs per time step, of
/// the repetition with the smallest wall-clock time.
fn lin_per_thread(
    d: &dyn Dynamics,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    pool: &rayon::ThreadPool,
) -> (Figure, Vec<f64>) {
    let n = d.state_dim();
    let fd = FdParams { method: FdMethod::Forward, epsilon: 1e-7 };
    let noise = DMatrix::zeros(n, n);
    let k = 1e6 / (xs.len() - 1) as f64;
    let mut best = (Figure::NONE, Vec::new());
    for _ in 0..REPS {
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
        let figure = Figure { wall: wall * k, cpu: cpu * k };
        if figure.wall < best.0.wall {
            best = (best.0.min(figure), threads);
        } else {
            best.0 = best.0.min(figure);
        }
    }
    best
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
) -> Figure {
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
) -> Figure {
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
    let [mut st, mut rw, mut f1, mut f2] = [Figure::NONE; 4];
    let mut f2_threads = Vec::new();
    for _ in 0..ROUNDS {
        st = st.min(step(d, x, u, &one));
        rw = rw.min(raw(d, x, u, &one));
        f1 = f1.min(lin(d, x, u, FdMethod::Forward, &one));
        let (f, threads) = lin_per_thread(d, x, u, &two);
        if f.wall < f2.wall {
            f2_threads = threads;
        }
        f2 = f2.min(f);
    }
    let c1 = lin(d, x, u, FdMethod::Central, &one);
    println!("                                          wall µs    on-CPU µs");
    println!("walker Markov step                       {:8.2}   {:8.2}", st.wall, st.cpu);
    println!("walker plain rapier step                 {:8.2}   {:8.2}", rw.wall, rw.cpu);
    println!(
        "walker forward FD, 1 thread, per step    {:8.1}   {:8.1}   (target <= 600)",
        f1.wall, f1.cpu
    );
    println!(
        "  overhead beyond {k} Markov steps        {:+7.1}%   {:+7.1}%   (target <= 15%)",
        (f1.wall / (k * st.wall) - 1.0) * 100.0,
        (f1.cpu / (k * st.cpu) - 1.0) * 100.0
    );
    println!(
        "  overhead beyond {k} plain steps         {:+7.1}%   {:+7.1}%",
        (f1.wall / (k * rw.wall) - 1.0) * 100.0,
        (f1.cpu / (k * rw.cpu) - 1.0) * 100.0
    );
    println!("walker central FD, 1 thread, per step    {:8.1}   {:8.1}", c1.wall, c1.cpu);
    // On two threads the on-CPU time is the sum over both: equal to one thread's means the
    // parallel run does no extra work (no allocator or cache contention to speak of), so the
    // wall-clock speed-up is then limited only by how much of the two cores the machine gives.
    println!(
        "walker forward FD, 2 threads, per step   {:8.1}   {:8.1}   speed-up {:.2}x (target >= 1.8); on-CPU 2 threads / 1 thread {:.3}",
        f2.wall,
        f2.cpu,
        f1.wall / f2.wall,
        f2.cpu / f1.cpu
    );
    // Each thread's own on-CPU time in the fastest 2-thread run: balanced halves of the
    // 1-thread figure mean that on two free cores the wall time would be the larger half.
    let busiest = f2_threads.iter().copied().fold(0.0, f64::max);
    println!(
        "  per-thread on-CPU (fastest 2-thread run) [{}] µs per step; 1-thread on-CPU / busiest thread {:.2}x",
        f2_threads.iter().map(|c| format!("{c:.1}")).collect::<Vec<_>>().join(", "),
        f1.cpu / busiest
    );

    let swimmer = TaskSpec::swimmer_default().build().expect("swimmer");
    let s = swimmer.dynamics(Split::Train, 0).expect("dynamics");
    let us: Vec<DVector<f64>> = (0..201)
        .map(|t| DVector::from_fn(2, |k, _| 3.0 * ((t as f64) * 0.3 - k as f64).sin()))
        .collect();
    let xs = s.rollout(&DVector::zeros(10), &us[..200]).expect("rollout");
    let sw = lin(s, &xs, &us, FdMethod::Forward, &one);
    let swc = lin(s, &xs, &us, FdMethod::Central, &one);
    println!(
        "swimmer forward FD, 1 thread, per step   {:8.1}   {:8.1}   (target <= 150)",
        sw.wall, sw.cpu
    );
    println!("swimmer central FD, 1 thread, per step   {:8.1}   {:8.1}", swc.wall, swc.cpu);
}
