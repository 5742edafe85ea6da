//! The page: one scale for every row, one x range shared by every row (so rows compare
//! distance at a glance), and each row's band of y, stacked top to bottom under a header.
//!
//! ```text
//! header   robot, key, clock, scale bar            HEADER px
//! row 0    name · cost · velocity · warning        LABEL px
//!          the poses' times (the still only)       `above` px
//!          the drawing (world y_lo..y_hi)          span × scale px
//!          distances from the start                MARKS px
//! row 1    …
//! ```

use crate::robots::RobotModel;

use super::strip::{Strip, body_bounds};

/// Left and right margin, px.
pub(super) const MARGIN: f64 = 16.0;
/// Height of the header band, px.
pub(super) const HEADER: f64 = 36.0;
/// Height of a row's label band, px.
pub(super) const LABEL: f64 = 20.0;
/// Height of the distance marks under a row's drawing, px.
pub(super) const MARKS: f64 = 24.0;
/// Smallest page width, px (room for the header).
const MIN_WIDTH: f64 = 560.0;
/// World margin around the drawn bodies, m.
const PAD: f64 = 0.1;
/// Ground drawn below the lowest ground point in view, m.
const GROUND_DEPTH: f64 = 0.15;

/// Where one row sits on the page.
pub(super) struct RowView {
    /// Top of the label band, px.
    pub label_top: f64,
    /// Top of the drawing, px.
    pub top: f64,
    /// Bottom of the drawing (the baseline: the ground's bottom edge or the fluid's
    /// reference line), px.
    pub bottom: f64,
    /// World y at the bottom of the drawing, m.
    y_lo: f64,
    scale: f64,
}

impl RowView {
    /// Page y of world height `y`, px.
    pub fn py(&self, y: f64) -> f64 {
        self.bottom - (y - self.y_lo) * self.scale
    }
}

/// The whole page.
pub(super) struct Page {
    /// Page size, px.
    pub width: f64,
    /// Page size, px.
    pub height: f64,
    /// px per metre.
    pub scale: f64,
    /// World x range shown, m.
    pub x_range: (f64, f64),
    /// The rows, in the order of the strips.
    pub rows: Vec<RowView>,
}

impl Page {
    /// Lays out `strips` with `above` px between each row's label and its drawing; the scale
    /// is at most `max_scale` px/m and shrinks so the page is at most `max_width` px wide.
    pub fn new(
        model: &RobotModel,
        strips: &[Strip<'_>],
        max_width: f64,
        max_scale: f64,
        above: f64,
    ) -> Self {
        let bounds: Vec<[f64; 4]> = strips.iter().map(|s| body_bounds(model, s.states)).collect();
        let x0 = bounds.iter().map(|b| b[0]).fold(f64::INFINITY, f64::min) - PAD;
        let x1 = bounds.iter().map(|b| b[1]).fold(f64::NEG_INFINITY, f64::max) + PAD;
        let scale = max_scale.min((max_width - 2.0 * MARGIN) / (x1 - x0));
        // A page narrower than the header widens around the drawing.
        let width = ((x1 - x0) * scale + 2.0 * MARGIN).max(MIN_WIDTH.min(max_width));
        let extra = (width - 2.0 * MARGIN) / scale - (x1 - x0);
        let x_range = (x0 - extra / 2.0, x1 + extra / 2.0);
        // Each row's world band: the body's, plus the ground below it when there is one.
        let bands: Vec<(f64, f64)> = strips
            .iter()
            .zip(&bounds)
            .map(|(s, b)| {
                let lo = if model.ground_contact {
                    lowest_ground(s, x_range).min(b[2]) - GROUND_DEPTH
                } else {
                    b[2] - 2.0 * PAD
                };
                (lo, b[3] + PAD)
            })
            .collect();
        // Every row is as tall as the tallest, so poses compare at one size.
        let span = bands.iter().map(|(lo, hi)| hi - lo).fold(0.0, f64::max);
        let mut y = HEADER;
        let rows = bands
            .iter()
            .map(|&(lo, _)| {
                let top = y + LABEL + above;
                let row =
                    RowView { label_top: y, top, bottom: top + span * scale, y_lo: lo, scale };
                y = row.bottom + MARKS;
                row
            })
            .collect();
        Self { width, height: y + 6.0, scale, x_range, rows }
    }

    /// Page x of world position `x`, px.
    pub fn px(&self, x: f64) -> f64 {
        MARGIN + (x - self.x_range.0) * self.scale
    }
}

/// The lowest ground height over `x_range`, m: the ground's corners and both ends.
fn lowest_ground(strip: &Strip<'_>, (x0, x1): (f64, f64)) -> f64 {
    let t = strip.terrain;
    t.break_points()
        .filter(|(x, _)| *x > x0 && *x < x1)
        .map(|(_, h)| h)
        .chain([t.height(x0), t.height(x1)])
        .fold(f64::INFINITY, f64::min)
}
