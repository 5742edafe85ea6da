//! `TrajectoryDistribution` and sampled states.

use std::sync::Arc;

use cgps_core::{InitialState, TrajectoryDistribution, TrajectoryParts};
use nalgebra::DMatrix;

use super::packing::{
    dim, pack_matrix_doubles, unpack_lower_triangles, unpack_matrices, unpack_vectors, wire,
};
use crate::doubles::{Doubles, Slices};
use crate::pb;
use crate::status::FieldError;

pub use crate::limits::MAX_DIM;

/// A per-step field of q_i.
#[derive(Clone, Copy)]
enum Field {
    XHat,
    UHat,
    BigK,
    ACov,
    SCov,
    /// A_t's lower triangles, column by column.
    ACovLower,
    /// S_t's lower triangles, column by column.
    SCovLower,
}

/// For each matrix and each column j, rows j.. of column j: a slice of its storage.
fn lower_triangles(ms: &[DMatrix<f64>], f: &mut dyn FnMut(&[f64])) {
    for m in ms {
        let k = m.nrows();
        let values = m.as_slice();
        (0..k).for_each(|j| f(&values[j * k + j..(j + 1) * k]));
    }
}

/// One field of a q_i, sharing q_i's values (a clone of q_i is a reference count): the
/// encoder writes them into the message, with no copy before.
struct SharedField(TrajectoryDistribution, Field);

impl Slices for SharedField {
    fn each(&self, f: &mut dyn FnMut(&[f64])) {
        let q = &self.0;
        match self.1 {
            Field::XHat => q.x_hat().iter().for_each(|v| f(v.as_slice())),
            Field::UHat => q.u_hat().iter().for_each(|v| f(v.as_slice())),
            Field::BigK => q.big_k().iter().for_each(|m| f(m.as_slice())),
            Field::ACov => q.a_cov().iter().for_each(|m| f(m.as_slice())),
            Field::SCov => q.s_cov().iter().for_each(|m| f(m.as_slice())),
            Field::ACovLower => lower_triangles(q.a_cov(), f),
            Field::SCovLower => lower_triangles(q.s_cov(), f),
        }
    }
}

fn shared(q: &TrajectoryDistribution, field: Field) -> Doubles {
    Doubles::shared(Arc::new(SharedField(q.clone(), field)))
}

/// Samples moved out of a result: the encoder writes them into the message.
struct SharedSamples(Vec<DMatrix<f64>>);

impl Slices for SharedSamples {
    fn each(&self, f: &mut dyn FnMut(&[f64])) {
        self.0.iter().for_each(|m| f(m.as_slice()));
    }
}

/// The message's covariance fields for `q`: A_t and S_t by their lower triangles when each
/// field's matrices are exactly symmetric (the solvers' are; it saves a third of a walker
/// q_i's bytes), else in full. Either way the receiver gets every value bit for bit.
fn covariances(q: &TrajectoryDistribution) -> pb::TrajectoryDistribution {
    let mut p = pb::TrajectoryDistribution::default();
    let exact = q.exact_symmetry();
    if exact.a_cov {
        p.a_cov_lower = shared(q, Field::ACovLower);
    } else {
        p.a_cov = shared(q, Field::ACov);
    }
    if exact.s_cov {
        p.s_cov_lower = shared(q, Field::SCovLower);
    } else {
        p.s_cov = shared(q, Field::SCov);
    }
    p
}

/// A covariance field of `count` k×k matrices, from whichever of its two forms was sent.
fn unpack_covariances(
    (field, full): (&str, &Doubles),
    (lower_field, lower): (&str, &Doubles),
    count: usize,
    k: usize,
) -> Result<Vec<DMatrix<f64>>, FieldError> {
    match (full.is_empty(), lower.is_empty()) {
        (_, true) => unpack_matrices(field, full, count, k, k),
        (true, false) => unpack_lower_triangles(lower_field, lower, count, k),
        (false, false) => {
            Err(FieldError::new(lower_field, format!("is set together with {field}; send one")))
        }
    }
}

impl From<&TrajectoryDistribution> for pb::TrajectoryDistribution {
    fn from(q: &TrajectoryDistribution) -> Self {
        Self {
            horizon: wire(q.horizon()),
            state_dim: wire(q.state_dim()),
            action_dim: wire(q.action_dim()),
            x_hat: shared(q, Field::XHat),
            u_hat: shared(q, Field::UHat),
            big_k: shared(q, Field::BigK),
            initial_mean: q.initial().mean().as_slice().into(),
            initial_cov: q.initial().cov().as_slice().into(),
            ..covariances(q)
        }
    }
}

impl TryFrom<pb::TrajectoryDistribution> for TrajectoryDistribution {
    type Error = FieldError;
    fn try_from(p: pb::TrajectoryDistribution) -> Result<Self, FieldError> {
        let t = dim("horizon", p.horizon, MAX_DIM)?;
        let n = dim("state_dim", p.state_dim, MAX_DIM)?;
        let m = dim("action_dim", p.action_dim, MAX_DIM)?;
        if t == 0 {
            return Err(FieldError::new("horizon", "must be at least 1"));
        }
        if m == 0 {
            return Err(FieldError::new("action_dim", "must be at least 1"));
        }
        let initial_mean = unpack_vectors("initial_mean", &p.initial_mean, 1, n)?;
        let initial_cov = unpack_matrices("initial_cov", &p.initial_cov, 1, n, n)?;
        let (Some(mean), Some(cov)) =
            (initial_mean.into_iter().next(), initial_cov.into_iter().next())
        else {
            return Err(FieldError::new("initial_mean", "missing"));
        };
        let initial =
            InitialState::new(mean, cov).map_err(|e| FieldError::from_core("initial", &e))?;
        let parts = TrajectoryParts {
            x_hat: unpack_vectors("x_hat", &p.x_hat, t, n)?,
            u_hat: unpack_vectors("u_hat", &p.u_hat, t, m)?,
            big_k: unpack_matrices("big_k", &p.big_k, t, m, n)?,
            a_cov: unpack_covariances(("a_cov", &p.a_cov), ("a_cov_lower", &p.a_cov_lower), t, m)?,
            s_cov: unpack_covariances(("s_cov", &p.s_cov), ("s_cov_lower", &p.s_cov_lower), t, n)?,
            initial,
        };
        TrajectoryDistribution::new(parts).map_err(|e| {
            // Core names the quantity with its time step (`a_cov[3]`); keep only the field,
            // as it was sent.
            let f = FieldError::from_core("", &e);
            let field = match f.field.trim_start_matches('.').split('[').next().unwrap_or("") {
                "a_cov" if !p.a_cov_lower.is_empty() => "a_cov_lower",
                "s_cov" if !p.s_cov_lower.is_empty() => "s_cov_lower",
                other => other,
            };
            FieldError::new(field, f.reason)
        })
    }
}

/// `samples[t]`, n × N with sample j of time step t in column j, as packed states. Column-major
/// matrices one after another are the wire's layout, so packing is a copy of T slices.
pub fn pack_samples(samples: &[DMatrix<f64>]) -> pb::StateSamples {
    samples_message(samples, pack_matrix_doubles(samples))
}

/// [`pack_samples`] of samples given up by their owner: shared with the message rather than
/// copied, and written into it when it is encoded.
pub fn pack_owned_samples(samples: Vec<DMatrix<f64>>) -> pb::StateSamples {
    let message = samples_message(&samples, Doubles::default());
    pb::StateSamples { states: Doubles::shared(Arc::new(SharedSamples(samples))), ..message }
}

/// The shape fields of a `StateSamples` for `samples`, with `states` as its doubles.
fn samples_message(samples: &[DMatrix<f64>], states: Doubles) -> pb::StateSamples {
    pb::StateSamples {
        horizon: wire(samples.len()),
        per_step: wire(samples.first().map_or(0, DMatrix::ncols)),
        state_dim: wire(samples.first().map_or(0, DMatrix::nrows)),
        states,
    }
}

/// Packed states back to `samples[t]` (n × N), checking the shape and finiteness.
pub fn unpack_samples(p: pb::StateSamples) -> Result<Vec<DMatrix<f64>>, FieldError> {
    let t = dim("horizon", p.horizon, MAX_DIM)?;
    let per_step = dim("per_step", p.per_step, MAX_DIM)?;
    let n = dim("state_dim", p.state_dim, MAX_DIM)?;
    // No time steps at all is the baselines' result, which carries rollouts instead; the
    // algorithm's own check decides whether that is acceptable.
    if t == 0 && p.states.is_empty() {
        return Ok(Vec::new());
    }
    if per_step == 0 || n == 0 {
        return Err(FieldError::new("per_step", "must be at least 1 sample of at least 1 state"));
    }
    unpack_matrices("states", &p.states, t, n, per_step)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::DVector;

    pub(crate) fn q(t: usize, n: usize, m: usize) -> TrajectoryDistribution {
        let v = |len: usize, s: f64| DVector::from_fn(len, |i, _| s + i as f64 * 0.25);
        let spd = |k: usize, s: f64| {
            DMatrix::from_fn(
                k,
                k,
                |i, j| if i == j { s + i as f64 } else { 0.1 / (1 + i + j) as f64 },
            )
        };
        let initial = InitialState::new(v(n, 0.5), spd(n, 2.0)).expect("valid initial state");
        TrajectoryDistribution::new(TrajectoryParts {
            x_hat: (0..t).map(|k| v(n, k as f64)).collect(),
            u_hat: (0..t).map(|k| v(m, -(k as f64))).collect(),
            big_k: (0..t)
                .map(|k| DMatrix::from_fn(m, n, |i, j| (k * 100 + i * 10 + j) as f64 / 7.0))
                .collect(),
            a_cov: (0..t).map(|k| spd(m, 1.0 + k as f64)).collect(),
            s_cov: (0..t).map(|k| spd(n, 2.0 + k as f64)).collect(),
            initial,
        })
        .expect("valid distribution")
    }

    /// A packed field with `edit` applied to its values.
    fn edited(d: &Doubles, edit: impl FnOnce(&mut Vec<f64>)) -> Doubles {
        let mut v = d.to_vec();
        edit(&mut v);
        v.into()
    }

    /// Every double of q's covariances, as bits.
    fn covariance_bits(q: &TrajectoryDistribution) -> Vec<u64> {
        q.a_cov().iter().chain(q.s_cov()).flat_map(|m| m.iter().map(|v| v.to_bits())).collect()
    }

    #[test]
    fn trajectory_round_trips_bitwise() {
        let original = q(5, 3, 2);
        let wire = pb::TrajectoryDistribution::from(&original);
        // Exactly symmetric covariances travel as lower triangles: 5 × 3 and 5 × 6 doubles.
        assert!(wire.a_cov.is_empty() && wire.s_cov.is_empty());
        assert_eq!((wire.a_cov_lower.len(), wire.s_cov_lower.len()), (15, 30));
        let back = TrajectoryDistribution::try_from(wire).expect("decodes");
        assert_eq!(back, original);
        assert_eq!(covariance_bits(&back), covariance_bits(&original));
    }

    /// Matrices that are symmetric only within core's tolerance, or whose mirrored entries
    /// differ in sign of zero, go in full, so that they too arrive bit for bit.
    #[test]
    fn nearly_symmetric_covariances_travel_in_full() {
        let mut parts = q(4, 3, 2).into_parts();
        parts.s_cov[2][(0, 1)] += 1e-12;
        parts.a_cov[1][(0, 1)] = 0.0;
        parts.a_cov[1][(1, 0)] = -0.0;
        let original = TrajectoryDistribution::new(parts).expect("within the tolerance");
        let wire = pb::TrajectoryDistribution::from(&original);
        assert!(wire.a_cov_lower.is_empty() && wire.s_cov_lower.is_empty());
        assert_eq!((wire.a_cov.len(), wire.s_cov.len()), (16, 36));
        let back = TrajectoryDistribution::try_from(wire).expect("decodes");
        assert_eq!(covariance_bits(&back), covariance_bits(&original));
    }

    /// A sender may use either form for each field; both at once is refused.
    #[test]
    fn full_covariances_are_accepted_and_both_forms_at_once_refused() {
        let original = q(4, 3, 2);
        let mut wire = pb::TrajectoryDistribution::from(&original);
        wire.s_cov = pack_matrix_doubles(original.s_cov());
        wire.s_cov_lower = Doubles::default();
        let back = TrajectoryDistribution::try_from(wire.clone()).expect("full S_t");
        assert_eq!(covariance_bits(&back), covariance_bits(&original));
        wire.s_cov_lower = pb::TrajectoryDistribution::from(&original).s_cov_lower;
        let e = TrajectoryDistribution::try_from(wire).expect_err("both forms of S_t");
        assert_eq!(e.field, "s_cov_lower");
        assert!(e.reason.contains("s_cov"), "{}", e.reason);
    }

    #[test]
    fn bad_lower_triangles_name_their_field() {
        let wire = || pb::TrajectoryDistribution::from(&q(4, 3, 2));
        let mut short = wire();
        short.s_cov_lower = edited(&short.s_cov_lower, |v| {
            v.pop();
        });
        assert_eq!(
            TrajectoryDistribution::try_from(short).expect_err("short").field,
            "s_cov_lower"
        );
        let mut nan = wire();
        nan.s_cov_lower = edited(&nan.s_cov_lower, |v| v[13] = f64::NAN);
        assert_eq!(TrajectoryDistribution::try_from(nan).expect_err("nan").field, "s_cov_lower");
        let mut indefinite = wire();
        // Step 2's A_t: diagonal entries −1 (its triangle is doubles 6..9: a00, a10, a11).
        indefinite.a_cov_lower = edited(&indefinite.a_cov_lower, |v| {
            v[6] = -1.0;
            v[8] = -1.0;
        });
        let e = TrajectoryDistribution::try_from(indefinite).expect_err("indefinite");
        assert_eq!(e.field, "a_cov_lower");
    }

    #[test]
    fn wrong_length_names_the_field() {
        let mut wire = pb::TrajectoryDistribution::from(&q(4, 3, 2));
        wire.big_k = edited(&wire.big_k, |v| {
            v.pop();
        });
        let e = TrajectoryDistribution::try_from(wire).expect_err("short big_k");
        assert_eq!(e.field, "big_k");
    }

    #[test]
    fn non_finite_and_indefinite_values_name_the_field() {
        let mut wire = pb::TrajectoryDistribution::from(&q(4, 3, 2));
        wire.x_hat = edited(&wire.x_hat, |v| v[5] = f64::NAN);
        assert_eq!(TrajectoryDistribution::try_from(wire).expect_err("nan").field, "x_hat");
        let original = q(4, 3, 2);
        let mut wire = pb::TrajectoryDistribution::from(&original);
        wire.a_cov = edited(&pack_matrix_doubles(original.a_cov()), |v| v[..4].fill(-1.0));
        wire.a_cov_lower = Doubles::default();
        assert_eq!(TrajectoryDistribution::try_from(wire).expect_err("indefinite").field, "a_cov");
    }

    #[test]
    fn zero_horizon_is_refused() {
        let mut wire = pb::TrajectoryDistribution::from(&q(2, 2, 1));
        wire.horizon = 0;
        assert_eq!(TrajectoryDistribution::try_from(wire).expect_err("T = 0").field, "horizon");
    }

    #[test]
    fn samples_round_trip() {
        let samples: Vec<DMatrix<f64>> =
            (0..3).map(|t| DMatrix::from_fn(2, 4, |i, j| (t * 8 + j * 2 + i) as f64)).collect();
        let wire = pack_samples(&samples);
        assert_eq!((wire.horizon, wire.per_step, wire.state_dim), (3, 4, 2));
        // The wire layout: sample j of step t starts at (t·N + j)·n.
        assert_eq!(wire.states.to_vec()[(2 * 4 + 1) * 2..(2 * 4 + 1) * 2 + 2], [18.0, 19.0]);
        let back = unpack_samples(wire).expect("decodes");
        assert_eq!(back, samples);
    }

    #[test]
    fn bad_samples_name_the_field() {
        let samples = vec![DMatrix::from_element(2, 3, 1.0); 4];
        let mut wire = pack_samples(&samples);
        wire.states = edited(&wire.states, |v| v[7] = f64::INFINITY);
        assert_eq!(unpack_samples(wire).expect_err("infinite").field, "states");
        let mut wire = pack_samples(&samples);
        wire.per_step = 2;
        assert_eq!(unpack_samples(wire).expect_err("wrong count").field, "states");
    }
}
