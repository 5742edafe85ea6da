//! Ground profiles: flat, or seeded random piecewise-linear terrain with bounded slopes.

use rand::{Rng as _, SeedableRng};
use rand_chacha::ChaCha12Rng;
use rapier2d_f64::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};

/// How the ground of one condition is shaped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TerrainSpec {
    /// Flat ground at height 0.
    #[default]
    Flat,
    /// Seeded random piecewise-linear ground.
    Uneven(UnevenTerrainParams),
}

/// Parameters of a random piecewise-linear terrain.
///
/// The ground is flat (height 0) for `x < flat_start`, then a sequence of segments of
/// horizontal length `segment_length`, each with a slope drawn uniformly from
/// `[−max_slope_deg, max_slope_deg]`, continuous in height, up to `x = length`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UnevenTerrainParams {
    /// Seed of the slope sequence. Default 0.
    pub seed: u64,
    /// Largest slope magnitude, degrees, in (0, 10]. Default 10.
    pub max_slope_deg: f64,
    /// Horizontal length of one segment, m, in [0.2, 10]. Default 1.0.
    pub segment_length: f64,
    /// Where the random part begins, m (the robot starts on flat ground). Default 0.5.
    pub flat_start: f64,
    /// Where the terrain ends, m; flat beyond. Default 40.
    pub length: f64,
}

impl Default for UnevenTerrainParams {
    fn default() -> Self {
        Self { seed: 0, max_slope_deg: 10.0, segment_length: 1.0, flat_start: 0.5, length: 40.0 }
    }
}

/// Largest slope the tasks allow, degrees.
pub const MAX_SLOPE_DEG: f64 = 10.0;

impl TerrainSpec {
    /// Checks the ranges documented on [`UnevenTerrainParams`]; `name` prefixes the field path.
    pub fn validate(&self, name: &str) -> Result<()> {
        let Self::Uneven(p) = self else { return Ok(()) };
        if !(p.max_slope_deg > 0.0 && p.max_slope_deg <= MAX_SLOPE_DEG) {
            return Err(invalid(
                format!("{name}.max_slope_deg"),
                format!("must be in (0, {MAX_SLOPE_DEG}], got {}", p.max_slope_deg),
            ));
        }
        if !(p.segment_length >= 0.2 && p.segment_length <= 10.0) {
            return Err(invalid(
                format!("{name}.segment_length"),
                format!("must be in [0.2, 10] m, got {}", p.segment_length),
            ));
        }
        if !(p.flat_start.is_finite() && p.flat_start >= 0.0) {
            return Err(invalid(format!("{name}.flat_start"), "must be finite and >= 0"));
        }
        if !(p.length.is_finite() && p.length > p.flat_start && p.length <= 1000.0) {
            return Err(invalid(format!("{name}.length"), "must be > flat_start and <= 1000 m"));
        }
        Ok(())
    }

    /// The ground profile.
    pub fn build(&self) -> Terrain {
        match self {
            Self::Flat => Terrain { xs: vec![], hs: vec![] },
            Self::Uneven(p) => {
                let mut rng = ChaCha12Rng::seed_from_u64(p.seed ^ 0x7465_7272_6169_6e00);
                let max = p.max_slope_deg.to_radians().tan();
                let mut xs = vec![p.flat_start];
                let mut hs = vec![0.0];
                let mut x = p.flat_start;
                let mut h = 0.0;
                while x < p.length {
                    let slope = rng.random_range(-max..=max);
                    let dx = p.segment_length.min(p.length - x);
                    x += dx;
                    h += slope * dx;
                    xs.push(x);
                    hs.push(h);
                }
                Terrain { xs, hs }
            }
        }
    }
}

/// A piecewise-linear ground profile h(x): flat at `hs[0]` left of `xs[0]`, linear between
/// the break points, flat at the last height beyond. No break points means flat at 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    xs: Vec<f64>,
    hs: Vec<f64>,
}

/// How far the ground extends left and right of the break points, m.
const GROUND_MARGIN: f64 = 200.0;
/// Thickness of the solid ground below the surface, m.
const GROUND_DEPTH: f64 = 1.0;

impl Terrain {
    /// Flat ground at height 0.
    pub fn flat() -> Self {
        Self { xs: vec![], hs: vec![] }
    }

    /// Whether the profile is flat everywhere.
    pub fn is_flat(&self) -> bool {
        self.hs.iter().all(|h| *h == 0.0)
    }

    /// The break points `(x, h)` of the profile.
    pub fn break_points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.xs.iter().copied().zip(self.hs.iter().copied())
    }

    /// Index `i` of the segment `[xs[i], xs[i+1])` holding `x`, or `None` outside.
    fn segment(&self, x: f64) -> Option<usize> {
        if self.xs.len() < 2 || x < self.xs[0] || x >= self.xs[self.xs.len() - 1] {
            return None;
        }
        // partition_point: first break point > x
        Some(self.xs.partition_point(|&b| b <= x) - 1)
    }

    /// Ground height h(x), m.
    pub fn height(&self, x: f64) -> f64 {
        match self.segment(x) {
            Some(i) => self.hs[i] + self.slope(x) * (x - self.xs[i]),
            None if self.xs.is_empty() => 0.0,
            None if x < self.xs[0] => self.hs[0],
            None => self.hs[self.hs.len() - 1],
        }
    }

    /// Ground slope h'(x) (piecewise constant; the right-hand value at a break point).
    pub fn slope(&self, x: f64) -> f64 {
        match self.segment(x) {
            Some(i) => (self.hs[i + 1] - self.hs[i]) / (self.xs[i + 1] - self.xs[i]),
            None => 0.0,
        }
    }

    /// The ground as a rapier collider: a compound of solid convex pieces, one per segment
    /// (solid so that a deep penetration is still pushed out upward, which a bare polyline
    /// does not guarantee).
    pub(crate) fn collider(&self) -> ColliderBuilder {
        let mut pts: Vec<(f64, f64)> = vec![];
        if self.xs.is_empty() {
            return ColliderBuilder::cuboid(GROUND_MARGIN, GROUND_DEPTH / 2.0)
                .translation(Vector::new(0.0, -GROUND_DEPTH / 2.0));
        }
        pts.push((self.xs[0] - GROUND_MARGIN, self.hs[0]));
        pts.extend(self.break_points());
        pts.push((self.xs[self.xs.len() - 1] + GROUND_MARGIN, self.hs[self.hs.len() - 1]));
        let mut shapes = Vec::with_capacity(pts.len());
        for w in pts.windows(2) {
            let ((x0, h0), (x1, h1)) = (w[0], w[1]);
            let bottom = h0.min(h1) - GROUND_DEPTH;
            let quad = [
                Vector::new(x0, bottom),
                Vector::new(x1, bottom),
                Vector::new(x1, h1),
                Vector::new(x0, h0),
            ];
            if let Some(shape) = SharedShape::convex_polyline(quad.to_vec()) {
                shapes.push((Pose::IDENTITY, shape));
            }
        }
        ColliderBuilder::compound(shapes)
    }
}
