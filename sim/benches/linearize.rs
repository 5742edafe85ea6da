//! Finite-difference linearization per time step (core's `linearize`, parallel over t):
//! walker forward and central differences on one thread, the overhead beyond the raw
//! (n + m + 1) steps, the speed-up on two threads, and the swimmer.
//!
//! `cargo bench -p cgps-sim --bench linearize`

use std::time::Instant;

use cgps_core::linearize::{FdMethod, FdParams, linearize};
use cgps_core::{Dynamics, Split};
use cgps_sim::demo::demo_rollout;
use cgps_sim::{RobotDynamics, TaskSpec};
use nalgebra::{DMatrix, DVector};

/// Repetitions of every measurement in one round.
const REPS: usize = 3;

/// Rounds: the walker's step, plain-step and linearization measurements alternate, round
/// after round, so that their ratios see the same machine load.
const ROUNDS: usize = 6;

/// The minimum over repetitions: the machine is shared, and other jobs only ever add time.
fn minimum(v: Vec<f64>) -> f64 {
    v.into_iter().fold(f64::INFINITY, f64::min)
}

/// CPU time of this process so far (user + system), s, from `/proc/self/stat` (fields 14 and
/// 15, in clock ticks of 1/100 s, Linux's USER_HZ).
fn process_cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").expect("/proc/self/stat");
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = &stat[stat.rfind(')').expect("stat format") + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| fields[i].parse::<f64>().expect("ticks");
    (ticks(11) + ticks(12)) / 100.0
}

/// Voluntary context switches of this process's threads so far (a thread that blocks on a
/// lock, e.g. in the allocator, switches voluntarily).
fn voluntary_switches() -> u64 {
    let dir = std::fs::read_dir("/proc/self/task").expect("/proc/self/task");
    dir.filter_map(|e| std::fs::read_to_string(e.ok()?.path().join("status")).ok())
        .filter_map(|status| {
            let line = status.lines().find(|l| l.starts_with("voluntary_ctxt_switches:"))?;
            line.split_whitespace().nth(1)?.parse::<u64>().ok()
        })
        .sum()
}

/// One linearization figure: the minimum wall time per time step, µs; the mean CPU time per
/// time step over all repetitions, µs; and the voluntary context switches per repetition.
struct LinFigure {
    wall_us: f64,
    cpu_us: f64,
    switches: f64,
}

/// Linearizes (xs, us) `REPS` times on a pool of `threads`.
fn lin_us(
    d: &dyn Dynamics,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    method: FdMethod,
    threads: usize,
) -> LinFigure {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
    let n = d.state_dim();
    let fd = FdParams { method, epsilon: if method == FdMethod::Forward { 1e-7 } else { 1e-5 } };
    let noise = DMatrix::zeros(n, n);
    let steps = (xs.len() - 1) as f64;
    let (cpu0, sw0) = (process_cpu_seconds(), voluntary_switches());
    let samples = (0..REPS)
        .map(|_| {
            pool.install(|| {
                let start = Instant::now();
                std::hint::black_box(linearize(d, xs, us, &fd, &noise).expect("linearize"));
                start.elapsed().as_secs_f64() / steps * 1e6
            })
        })
        .collect();
    let cpu = process_cpu_seconds() - cpu0;
    let switches = voluntary_switches().saturating_sub(sw0) as f64 / REPS as f64;
    LinFigure { wall_us: minimum(samples), cpu_us: cpu / (REPS as f64 * steps) * 1e6, switches }
}

/// Minimum time (µs) of one Markov step over the trajectory, on one thread.
fn step_us(d: &dyn Dynamics, xs: &[DVector<f64>], us: &[DVector<f64>]) -> f64 {
    let samples = (0..REPS)
        .map(|_| {
            let start = Instant::now();
            for t in 0..xs.len() - 1 {
                std::hint::black_box(d.step(t, &xs[t], &us[t]).expect("step"));
            }
            start.elapsed().as_secs_f64() / (xs.len() - 1) as f64 * 1e6
        })
        .collect();
    minimum(samples)
}

/// Minimum time (µs) of one plain rapier step in a continuously stepped world.
fn raw_us(d: &RobotDynamics, xs: &[DVector<f64>], us: &[DVector<f64>]) -> f64 {
    let steps = xs.len() - 1;
    let samples = (0..REPS)
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(d.rollout_persistent(&xs[0], &us[..steps]).expect("rollout"));
            start.elapsed().as_secs_f64() / steps as f64 * 1e6
        })
        .collect();
    minimum(samples)
}

/// The minimum wall time and the mean CPU time and switches over rounds.
fn combine(figures: &[LinFigure]) -> LinFigure {
    let k = figures.len() as f64;
    LinFigure {
        wall_us: figures.iter().map(|f| f.wall_us).fold(f64::INFINITY, f64::min),
        cpu_us: figures.iter().map(|f| f.cpu_us).sum::<f64>() / k,
        switches: figures.iter().map(|f| f.switches).sum::<f64>() / k,
    }
}

fn main() {
    let walker = TaskSpec::walker_default().build().expect("walker");
    let demo = demo_rollout(&walker, Split::Train, 0, 201).expect("demo");
    let d = walker.dynamics(Split::Train, 0).expect("dynamics");
    let (n, m) = (18, 6);
    let (mut step, mut raw) = (f64::INFINITY, f64::INFINITY);
    let (mut f1, mut f2) = (vec![], vec![]);
    for _ in 0..ROUNDS {
        step = step.min(step_us(d, &demo.x, &demo.u));
        raw = raw.min(raw_us(d, &demo.x, &demo.u));
        f1.push(lin_us(d, &demo.x, &demo.u, FdMethod::Forward, 1));
        f2.push(lin_us(d, &demo.x, &demo.u, FdMethod::Forward, 2));
    }
    let (fwd1, fwd2) = (combine(&f1), combine(&f2));
    let cen1 = lin_us(d, &demo.x, &demo.u, FdMethod::Central, 1).wall_us;
    let k = (n + m + 1) as f64;
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
    println!("walker: Markov step {step:.2} µs, plain rapier step {raw:.2} µs");
    println!("walker forward FD, 1 thread: {:.1} µs per time step (target <= 600)", fwd1.wall_us);
    println!(
        "  overhead beyond {k} Markov steps: {:+.1}% (target <= 15%)",
        (fwd1.wall_us / (k * step) - 1.0) * 100.0
    );
    println!(
        "  overhead beyond {k} plain rapier steps: {:+.1}%",
        (fwd1.wall_us / (k * raw) - 1.0) * 100.0
    );
    println!("walker central FD, 1 thread: {cen1:.1} µs per time step");
    println!(
        "walker forward FD, 2 threads: {:.1} µs per time step, speed-up {:.2}x (target >= 1.8)",
        fwd2.wall_us,
        fwd1.wall_us / fwd2.wall_us
    );
    // Wall-clock speed-up needs two idle cores. The CPU time per time step and the voluntary
    // context switches show whether two threads do more work, or block, than one.
    println!(
        "  CPU per time step (mean over rounds): 1 thread {:.1} µs, 2 threads {:.1} µs; voluntary switches per run: {:.0} vs {:.0}",
        fwd1.cpu_us, fwd2.cpu_us, fwd1.switches, fwd2.switches
    );

    let swimmer = TaskSpec::swimmer_default().build().expect("swimmer");
    let s = swimmer.dynamics(Split::Train, 0).expect("dynamics");
    let us: Vec<DVector<f64>> = (0..201)
        .map(|t| DVector::from_fn(2, |k, _| 3.0 * ((t as f64) * 0.3 - k as f64).sin()))
        .collect();
    let xs = s.rollout(&DVector::zeros(10), &us[..200]).expect("rollout");
    let sw = lin_us(s, &xs, &us[..201], FdMethod::Forward, 1).wall_us;
    let swc = lin_us(s, &xs, &us[..201], FdMethod::Central, 1).wall_us;
    println!(
        "swimmer forward FD, 1 thread: {sw:.1} µs per time step (target <= 150); central {swc:.1} µs"
    );
}
