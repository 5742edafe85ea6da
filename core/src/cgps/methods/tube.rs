//! The samples that q's linear-Gaussian model describes: an option that keeps the policy fit
//! and the KL estimates to q's tube around its nominal.
//!
//! The fit's targets K_t x + k_t and the KL of Eq. 1 are q's linear controller extrapolated to
//! the sample. On a walker a rollout of q's controller that changes stance leg one step before
//! or after the nominal is far from x̂_t, and there the linear controller says nothing about
//! what q means: a 10-unit policy fitted to the demonstration walks, and the KL from its own
//! linearization at that linearization's rollouts is already hundreds of nats per step
//! (docs/RESULTS.md, "Walker"). With a tube, a rollout sample x_t stays in the fit and the KL
//! estimates while every state entry is within r of q's standard deviations,
//!
//!   |x_tj − x̂_tj| ≤ r·√(S_t,jj + s²)   for every entry j,
//!
//! at t and at every earlier step of the same rollout (a rollout that has left q's tube is cut
//! there); draws from the marginals are tested one step at a time. The test is per entry
//! rather than a Mahalanobis distance so that one entry that jumps (the walker's stance leg
//! flips from −1 to 1) takes a sample out however well the other entries agree. At a step where no sample is
//! left, the nominal x̂_t stands in for them, so every step keeps one state.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::sampling::SampleSource;
use crate::trajectory::TrajectoryDistribution;

/// The tube's size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TubeParams {
    /// r: the most deviation of any state entry from q's nominal, in q's standard deviations
    /// (with the floor below). Default 3.
    pub radius: f64,
    /// s: a floor on the standard deviation of every state entry, added as s²·I to S_t so
    /// that an entry q holds exactly (a deterministic start, or a discrete entry such as the
    /// walker's stance leg) can still deviate by r·s. Default 1e-3.
    pub std_floor: f64,
}

impl Default for TubeParams {
    fn default() -> Self {
        Self { radius: 3.0, std_floor: 1e-3 }
    }
}

impl TubeParams {
    /// Checks that the radius is positive and the floor positive, both finite.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: f64| {
            Err(CoreError::InvalidParameter {
                name: name.into(),
                reason: format!("{value} must be finite and > 0"),
            })
        };
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return bad("radius", self.radius);
        }
        if !(self.std_floor.is_finite() && self.std_floor > 0.0) {
            return bad("std_floor", self.std_floor);
        }
        Ok(())
    }
}

/// The samples of `q` inside its tube, per time step (n × kept, in their original order),
/// and how many of the samples were kept over all steps (the nominal stand-ins not counted).
///
/// `samples[t]` are the n × N states at step t; with [`SampleSource::Rollouts`] column i of
/// every step is rollout i.
pub fn in_tube(
    q: &TrajectoryDistribution,
    samples: &[DMatrix<f64>],
    source: SampleSource,
    params: &TubeParams,
) -> Result<(Vec<DMatrix<f64>>, usize)> {
    crate::check::count("tube sample sets", samples, q.horizon())?;
    let n = q.state_dim();
    let floor = params.std_floor * params.std_floor;
    let width = samples.first().map_or(0, DMatrix::ncols);
    let mut alive = vec![true; width];
    let mut kept_total = 0;
    let mut out = Vec::with_capacity(samples.len());
    for (t, xs) in samples.iter().enumerate() {
        if xs.nrows() != n || xs.ncols() != width {
            return Err(CoreError::DimensionMismatch {
                what: format!("tube samples at t = {t}"),
                expected: format!("{n} × {width}"),
                got: format!("{} × {}", xs.nrows(), xs.ncols()),
            });
        }
        let s_cov = &q.s_cov()[t];
        let scale: Vec<f64> = (0..n).map(|j| (s_cov[(j, j)].max(0.0) + floor).sqrt()).collect();
        let x_hat = &q.x_hat()[t];
        let mut kept: Vec<usize> = Vec::with_capacity(width);
        for (i, column) in xs.column_iter().enumerate() {
            let inside = column
                .iter()
                .zip(x_hat.iter())
                .zip(&scale)
                .all(|((x, m), s)| (x - m).abs() <= params.radius * s);
            let keep = match source {
                SampleSource::Rollouts => {
                    alive[i] &= inside;
                    alive[i]
                }
                SampleSource::Marginals => inside,
            };
            if keep {
                kept.push(i);
            }
        }
        kept_total += kept.len();
        out.push(if kept.is_empty() {
            DMatrix::from_column_slice(n, 1, x_hat.as_slice())
        } else {
            xs.select_columns(&kept)
        });
    }
    Ok((out, kept_total))
}
