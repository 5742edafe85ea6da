//! SVG drawings of one or several overlaid rollouts: the robot's links (as thick rounded
//! lines, the capsules' width), the ground profile, and the root path of each rollout.
//!
//! The still draws a pose every `stride` steps, fading with age; the animation moves every
//! link with SMIL `<animate>` elements, so any browser plays it without scripts.

use std::fmt::Write as _;

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError, invalid};
use crate::robots::RobotModel;
use crate::terrain::Terrain;

/// Drawing options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderOptions {
    /// Output width in pixels. Default 1200.
    pub width: f64,
    /// Pixels per metre. Default 120.
    pub scale: f64,
    /// Still: draw a pose every `stride` states. Default 25.
    pub stride: usize,
    /// Animation: seconds per state (the task's dt plays in real time). Default 0.01.
    pub seconds_per_state: f64,
    /// Animation: use every `frame_stride`-th state as a key frame. Default 2.
    pub frame_stride: usize,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { width: 1200.0, scale: 120.0, stride: 25, seconds_per_state: 0.01, frame_stride: 2 }
    }
}

impl RenderOptions {
    /// Checks sizes are positive.
    pub fn validate(&self) -> Result<()> {
        if !(self.width.is_finite()
            && self.width > 0.0
            && self.scale.is_finite()
            && self.scale > 0.0)
        {
            return Err(invalid("render.width/scale", "must be finite and > 0"));
        }
        if self.stride == 0 || self.frame_stride == 0 {
            return Err(invalid("render.stride/frame_stride", "must be at least 1"));
        }
        if !(self.seconds_per_state.is_finite() && self.seconds_per_state > 0.0) {
            return Err(invalid("render.seconds_per_state", "must be finite and > 0"));
        }
        Ok(())
    }
}

/// Colours of successive rollouts.
const PALETTE: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf"];

/// World bounds of everything drawn, in metres: (x_min, x_max, y_min, y_max).
struct Frame {
    x0: f64,
    y1: f64,
    scale: f64,
    width: f64,
    height: f64,
}

impl Frame {
    fn new(
        model: &RobotModel,
        rollouts: &[&[DVector<f64>]],
        terrain: &Terrain,
        opts: &RenderOptions,
    ) -> Self {
        let nd = model.num_dofs();
        let (mut x0, mut x1, mut y0, mut y1) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for xs in rollouts {
            for x in xs.iter() {
                for (l, pose) in model.link_poses(&x.as_slice()[..nd]).iter().enumerate() {
                    let (a, b) = model.link_segment(l, pose);
                    let r = model.links[l].radius;
                    x0 = x0.min(a.x.min(b.x) - r);
                    x1 = x1.max(a.x.max(b.x) + r);
                    y0 = y0.min(a.y.min(b.y) - r);
                    y1 = y1.max(a.y.max(b.y) + r);
                }
            }
        }
        if model.ground_contact {
            let mut x = x0;
            while x <= x1 {
                y0 = y0.min(terrain.height(x));
                x += 0.25;
            }
        }
        let margin = 0.3;
        let (x0, x1, y0, y1) = (x0 - margin, x1 + margin, y0 - margin, y1 + margin);
        let scale = opts.scale.min(opts.width / (x1 - x0));
        Self { x0, y1, scale, width: (x1 - x0) * scale, height: (y1 - y0) * scale }
    }

    fn px(&self, x: f64) -> f64 {
        (x - self.x0) * self.scale
    }

    fn py(&self, y: f64) -> f64 {
        (self.y1 - y) * self.scale
    }
}

fn check_rollouts(model: &RobotModel, rollouts: &[&[DVector<f64>]]) -> Result<()> {
    if rollouts.is_empty() || rollouts.iter().any(|r| r.is_empty()) {
        return Err(invalid("rollouts", "need at least one non-empty rollout"));
    }
    // A state may carry entries past the physical state (the walker's gait features); only
    // the physical part is drawn.
    let n = model.state_dim();
    for (k, r) in rollouts.iter().enumerate() {
        for (t, x) in r.iter().enumerate() {
            if x.len() < n {
                return Err(SimError::DimensionMismatch {
                    what: format!("rollouts[{k}][{t}]"),
                    expected: n,
                    got: x.len(),
                });
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(SimError::NonFinite { what: format!("rollouts[{k}]"), t });
            }
        }
    }
    Ok(())
}

fn header(out: &mut String, f: &Frame) {
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.1} {h:.1}">"#,
        w = f.width,
        h = f.height
    );
    let _ = writeln!(out, r##"<rect width="100%" height="100%" fill="#ffffff"/>"##);
}

fn ground(out: &mut String, f: &Frame, model: &RobotModel, terrain: &Terrain) {
    if !model.ground_contact {
        return;
    }
    let mut pts = String::new();
    let x1 = f.x0 + f.width / f.scale;
    let mut xs: Vec<f64> =
        terrain.break_points().map(|(x, _)| x).filter(|x| *x > f.x0 && *x < x1).collect();
    xs.insert(0, f.x0);
    xs.push(x1);
    for x in &xs {
        let _ = write!(pts, "{:.2},{:.2} ", f.px(*x), f.py(terrain.height(*x)));
    }
    let _ = write!(pts, "{:.2},{:.2} {:.2},{:.2}", f.px(x1), f.height, f.px(f.x0), f.height);
    let _ = writeln!(
        out,
        r##"<polygon points="{pts}" fill="#d9d2c5" stroke="#6b5e4a" stroke-width="2"/>"##
    );
}

fn root_path(out: &mut String, f: &Frame, xs: &[DVector<f64>], color: &str) {
    let mut pts = String::new();
    for x in xs {
        let _ = write!(pts, "{:.2},{:.2} ", f.px(x[0]), f.py(x[1]));
    }
    let _ = writeln!(
        out,
        r#"<polyline points="{pts}" fill="none" stroke="{color}" stroke-width="1.5" stroke-dasharray="4 3"/>"#
    );
}

fn pose(
    out: &mut String,
    f: &Frame,
    model: &RobotModel,
    x: &DVector<f64>,
    color: &str,
    opacity: f64,
) {
    let poses = model.link_poses(&x.as_slice()[..model.num_dofs()]);
    for (l, p) in poses.iter().enumerate() {
        let (a, b) = model.link_segment(l, p);
        let w = 2.0 * model.links[l].radius * f.scale;
        let _ = writeln!(
            out,
            r#"<line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{color}" stroke-opacity="{opacity:.2}" stroke-width="{w:.1}" stroke-linecap="round"/>"#,
            f.px(a.x),
            f.py(a.y),
            f.px(b.x),
            f.py(b.y)
        );
    }
}

/// A still of every rollout: ground, root paths, a pose every `stride` states (older poses
/// fainter) and the last pose opaque.
pub fn svg_still(
    model: &RobotModel,
    terrain: &Terrain,
    rollouts: &[&[DVector<f64>]],
    options: &RenderOptions,
) -> Result<String> {
    options.validate()?;
    check_rollouts(model, rollouts)?;
    let f = Frame::new(model, rollouts, terrain, options);
    let mut out = String::new();
    header(&mut out, &f);
    ground(&mut out, &f, model, terrain);
    for (k, xs) in rollouts.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        root_path(&mut out, &f, xs, color);
        let last = xs.len() - 1;
        for t in (0..last).step_by(options.stride) {
            pose(&mut out, &f, model, &xs[t], color, 0.15 + 0.45 * t as f64 / last.max(1) as f64);
        }
        pose(&mut out, &f, model, &xs[last], color, 1.0);
    }
    out.push_str("</svg>\n");
    Ok(out)
}

/// An animation of every rollout, overlaid and looping: ground and root paths stay, every
/// link moves through the key frames (every `frame_stride`-th state).
pub fn svg_animated(
    model: &RobotModel,
    terrain: &Terrain,
    rollouts: &[&[DVector<f64>]],
    options: &RenderOptions,
) -> Result<String> {
    options.validate()?;
    check_rollouts(model, rollouts)?;
    let f = Frame::new(model, rollouts, terrain, options);
    let mut out = String::new();
    header(&mut out, &f);
    ground(&mut out, &f, model, terrain);
    let longest = rollouts.iter().map(|r| r.len()).max().unwrap_or(1);
    let duration = longest as f64 * options.seconds_per_state;
    let nd = model.num_dofs();
    for (k, xs) in rollouts.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        root_path(&mut out, &f, xs, color);
        // Key frames; a shorter rollout holds its last state until the loop restarts.
        let frames: Vec<usize> =
            (0..longest).step_by(options.frame_stride).map(|t| t.min(xs.len() - 1)).collect();
        let segments: Vec<Vec<_>> = frames
            .iter()
            .map(|&t| {
                let poses = model.link_poses(&xs[t].as_slice()[..nd]);
                (0..model.links.len()).map(|l| model.link_segment(l, &poses[l])).collect()
            })
            .collect();
        for l in 0..model.links.len() {
            let w = 2.0 * model.links[l].radius * f.scale;
            let (a0, b0) = segments[0][l];
            let _ = writeln!(
                out,
                r#"<line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{color}" stroke-width="{w:.1}" stroke-linecap="round">"#,
                f.px(a0.x),
                f.py(a0.y),
                f.px(b0.x),
                f.py(b0.y)
            );
            for (attr, get) in [
                (
                    "x1",
                    &(|s: &(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)| f.px(s.0.x))
                        as &dyn Fn(&_) -> f64,
                ),
                ("y1", &|s: &(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)| f.py(s.0.y)),
                ("x2", &|s: &(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)| f.px(s.1.x)),
                ("y2", &|s: &(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)| f.py(s.1.y)),
            ] {
                let values: Vec<String> =
                    segments.iter().map(|seg| format!("{:.1}", get(&seg[l]))).collect();
                let _ = writeln!(
                    out,
                    r#"  <animate attributeName="{attr}" dur="{duration:.3}s" repeatCount="indefinite" values="{}"/>"#,
                    values.join(";")
                );
            }
            out.push_str("</line>\n");
        }
    }
    out.push_str("</svg>\n");
    Ok(out)
}
