//! Helpers shared by the integration tests (included with `mod common;`).
#![allow(dead_code)]

use cgps_core::Split;
use cgps_sim::{ConditionSpec, PushSpec, Task, TaskSpec};
use nalgebra::DVector;

/// Deterministic pseudo-random actions in [−scale, scale] (xorshift, no extra dependency).
pub fn actions(seed: u64, horizon: usize, m: usize, scale: f64) -> Vec<DVector<f64>> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..horizon)
        .map(|_| {
            DVector::from_fn(m, |_, _| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                ((s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * scale
            })
        })
        .collect()
}

/// The walker on flat ground plus seeded 10° terrains `seeds`, horizon `horizon`.
pub fn walker_task(seeds: &[u64], horizon: usize) -> Task {
    let mut spec = TaskSpec::walker_terrain(seeds, &[]);
    spec.train.insert(0, ConditionSpec::default());
    spec.horizon = Some(horizon);
    spec.build().expect("walker task builds")
}

/// The walker on flat ground with a push.
pub fn pushed_walker(push: PushSpec, horizon: usize) -> Task {
    let mut spec = TaskSpec::walker_default();
    spec.train[0].push = Some(push);
    spec.horizon = Some(horizon);
    spec.build().expect("pushed walker builds")
}

/// Rolls out the demonstration controller of condition `i`.
pub fn demo(task: &Task, i: usize, horizon: usize) -> cgps_sim::demo::DemoRollout {
    cgps_sim::demo::demo_rollout(task, Split::Train, i, horizon).expect("demo rollout")
}

/// FNV-1a over the bits of every state.
pub fn hash_states(xs: &[DVector<f64>]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in xs {
        for v in x.iter() {
            for b in v.to_bits().to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    h
}
