//! How many states apart the still's poses are: far enough apart that poses do not pile up,
//! close enough that the gait shows, and out of step with the gait's own period, so that
//! successive poses show different phases of a stroke instead of the same one again.

use nalgebra::DVector;

use crate::robots::RobotModel;

use super::strip::{Strip, body_bounds, com_x};
use super::units::{nice_at_least, nice_at_most};

/// Successive poses aim to be this fraction of the robot's size apart.
const SPACING: f64 = 0.15;
/// Poses per row: at least this many …
const MIN_POSES: f64 = 5.0;
/// … and at most this many.
const MAX_POSES: f64 = 14.0;
/// Between successive poses a periodic gait should advance this fraction of its period (or
/// as much short of a whole period): far from 0 (the same phase again) and from ½ (two
/// phases in turn).
const PHASE_STEP: f64 = 0.3;
/// The period is looked for in at most this many states.
const SAMPLES: usize = 1000;
/// A gait counts as periodic when the joints' autocorrelation at the period is at least this
/// fraction of its value at lag 0.
const PERIODIC: f64 = 0.3;

/// States between drawn poses for `strip` at `dt` s per state.
///
/// The target interval is the time the centre of mass takes to move `SPACING` × the robot's
/// size (its height or length at the first state), kept to between `MIN_POSES` and
/// `MAX_POSES` poses over the rollout (a robot that barely moves, one that falls in place,
/// gets `MIN_POSES`). Without a periodic gait the interval is the round number (1, 2, 2.5,
/// 5 × 10^k s) at the target; with one, it is the round number (in steps of a tenth of the
/// target) within −30% … +50% of the target whose phase step is nearest `PHASE_STEP`.
pub fn pose_stride(model: &RobotModel, strip: &Strip<'_>, dt: f64) -> usize {
    let last = strip.states.len() - 1;
    if last < 2 {
        return 1;
    }
    let duration = last as f64 * dt;
    let b = body_bounds(model, &strip.states[..1]);
    let size = (b[1] - b[0]).max(b[3] - b[2]);
    let xs: Vec<f64> = strip.states.iter().map(|x| com_x(model, x)).collect();
    let travel = xs.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x))
        - xs.iter().fold(f64::INFINITY, |m, &x| m.min(x));
    let by_motion = if travel > 0.0 { SPACING * size * duration / travel } else { f64::INFINITY };
    let target = by_motion.clamp(duration / MAX_POSES, duration / MIN_POSES);
    let interval = match gait_period(model, strip.states, dt) {
        Some(period) => out_of_step(target, period),
        None => nice_at_least(target).min(nice_at_most(duration / MIN_POSES)),
    };
    ((interval / dt).round() as usize).clamp(1, last)
}

/// The candidate interval near `target` whose phase step over `period` is nearest
/// `PHASE_STEP` (ties: the one nearest the target).
fn out_of_step(target: f64, period: f64) -> f64 {
    let unit = nice_at_least(target / 10.0);
    let (lo, hi) = ((0.7 * target / unit).ceil() as i64, (1.5 * target / unit).floor() as i64);
    let badness = |dt: f64| {
        let phase = (dt / period).fract();
        (phase.min(1.0 - phase) - PHASE_STEP).abs() + 0.01 * (dt / target - 1.0).abs()
    };
    (lo.max(1)..=hi.max(lo.max(1)))
        .map(|k| k as f64 * unit)
        .min_by(|a, b| badness(*a).total_cmp(&badness(*b)))
        .unwrap_or(target)
}

/// The period of the joint angles, s, if they repeat: the lag of the autocorrelation's first
/// peak after it first turns negative (summed over the joints, means removed, the first
/// fifth of the rollout skipped as the start), if that peak is at least `PERIODIC` of lag 0.
fn gait_period(model: &RobotModel, states: &[DVector<f64>], dt: f64) -> Option<f64> {
    let nd = model.num_dofs();
    // At most `SAMPLES` states, evenly strided: the autocorrelation costs n² operations.
    let every = (states.len() * 4 / 5).div_ceil(SAMPLES).max(1);
    let signal: Vec<&DVector<f64>> = states[states.len() / 5..].iter().step_by(every).collect();
    let n = signal.len();
    if nd <= 3 || n < 8 {
        return None;
    }
    let means: Vec<f64> =
        (3..nd).map(|j| signal.iter().map(|x| x[j]).sum::<f64>() / n as f64).collect();
    let r = |lag: usize| -> f64 {
        let mut s = 0.0;
        for t in 0..n - lag {
            for (j, m) in (3..nd).zip(&means) {
                s += (signal[t][j] - m) * (signal[t + lag][j] - m);
            }
        }
        s / (n - lag) as f64
    };
    let r0 = r(0);
    if r0 <= 1e-12 {
        return None;
    }
    let lags: Vec<f64> = (0..n / 2).map(r).collect();
    // The first hump after the first negative lobe: a strictly periodic gait correlates as
    // well at two or three periods, and the first of them is the period.
    let negative = lags.iter().position(|&v| v < 0.0)?;
    let positive = negative + lags[negative..].iter().position(|&v| v > 0.0)?;
    let lag = (positive..lags.len() - 1).find(|&k| lags[k + 1] < lags[k]).unwrap_or(lags.len() - 1);
    let peak = lags[lag];
    (peak >= PERIODIC * r0).then_some((lag * every) as f64 * dt)
}
