//! The animation: the filmstrip's rows (name, ground or reference line, distance marks) with
//! the robot moving in real time (the task's dt per state) and a clock counting up, looping.
//!
//! Everything is SMIL, so a browser plays it without scripts: each link's end points go
//! through key frames with `<animate>` on explicit key times (state t shows at t × dt), and
//! the clock and the push arrow switch on and off with discrete `visibility` animations. A
//! viewer that does not animate shows the first state at 0 s.

use std::fmt::Write as _;

use nalgebra::DVector;

use crate::error::Result;
use crate::robots::RobotModel;
use crate::terrain::Terrain;

use super::body::{Body, PALETTE, Segment, push_arrow};
use super::layout::Page;
use super::options::RenderOptions;
use super::scenery::{distance_marks, ground, header, row_label};
use super::strip::{Strip, check_strips};
use super::svg::Svg;
use super::units::{nice_at_least, plain};

/// The push arrow stays up at least this long, s, so the eye catches a 0.1 s push.
const PUSH_SHOWN: f64 = 0.3;
/// The clock ticks at most this many times per loop.
const CLOCK_TICKS: f64 = 200.0;

/// An animation of every strip, one row each, all starting together and looping over the
/// longest rollout (T states last T × dt; a shorter rollout holds its last state).
pub fn filmstrip_animated(
    model: &RobotModel,
    strips: &[Strip<'_>],
    options: &RenderOptions,
) -> Result<String> {
    options.validate()?;
    check_strips(model, strips)?;
    let dt = options.seconds_per_state;
    let longest = strips.iter().map(|s| s.states.len()).max().unwrap_or(1);
    let duration = longest as f64 * dt;
    let page = Page::new(model, strips, options.width, options.scale, 0.0);
    let body = Body::new(model, page.scale, 1.0);
    let mut svg = Svg::new(page.width, page.height);
    let free = header(
        &mut svg,
        &page,
        &format!("{} · real time, a {} s loop", model.name, plain(duration, 2)),
    );
    clock(&mut svg, free, duration);
    let mut frames: Vec<usize> =
        (0..longest).step_by(options.frame_stride).chain([longest - 1]).collect();
    frames.dedup();
    // State t shows at t × dt; the loop holds the last state until it restarts.
    let key_times: Vec<String> = frames
        .iter()
        .map(|&t| plain(t as f64 / longest as f64, 6))
        .chain(["1".to_string()])
        .collect();
    let key_times = key_times.join(";");
    let timing = format!(r#"dur="{duration:.3}s" repeatCount="indefinite""#);
    for (i, (strip, row)) in strips.iter().zip(&page.rows).enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        row_label(&mut svg, row, strip, dt);
        ground(&mut svg, &page, row, model, strip);
        distance_marks(&mut svg, &page, row, model, strip);
        let last = strip.states.len() - 1;
        let mut segments: Vec<Vec<Segment>> = frames
            .iter()
            .map(|&t| Body::segments(model, &page, row, &strip.states[t.min(last)]))
            .collect();
        segments.push(segments[segments.len() - 1].clone());
        svg.open_group(r#"class="robot""#);
        for (l, c, w) in body.links(color) {
            moving_link(&mut svg, &segments, l, &c, w, &key_times, &timing);
        }
        svg.close_group();
        if let Some(p) = strip.push.as_ref().filter(|p| p.at_step <= last) {
            let start = p.at_step as f64 * dt;
            let end = (start + (p.steps(dt) as f64 * dt).max(PUSH_SHOWN)).min(duration);
            svg.raw(&format!(
                r#"<g visibility="hidden">{}"#,
                visibility(&timing, start / duration, end / duration)
            ));
            push_arrow(&mut svg, model, &page, row, &strip.states[p.at_step], p);
            svg.close_group();
        }
    }
    Ok(svg.finish())
}

/// An animation of `rollouts` on one ground, each its own row named "rollout k".
pub fn svg_animated(
    model: &RobotModel,
    terrain: &Terrain,
    rollouts: &[&[DVector<f64>]],
    options: &RenderOptions,
) -> Result<String> {
    filmstrip_animated(model, &Strip::numbered(rollouts, terrain), options)
}

/// One link as a line whose end points move through `segments` (one per key time).
fn moving_link(
    svg: &mut Svg,
    segments: &[Vec<Segment>],
    link: usize,
    color: &str,
    width: f64,
    key_times: &str,
    timing: &str,
) {
    let ((x1, y1), (x2, y2)) = segments[0][link];
    let mut markup = format!(
        r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="{color}" stroke-width="{width:.1}" stroke-linecap="round">"#
    );
    markup.push('\n');
    for (i, attr) in ["x1", "y1", "x2", "y2"].into_iter().enumerate() {
        let get = |((x1, y1), (x2, y2)): Segment| [x1, y1, x2, y2][i];
        let values: Vec<String> = segments.iter().map(|s| format!("{:.1}", get(s[link]))).collect();
        let _ = writeln!(
            markup,
            r#"  <animate attributeName="{attr}" values="{}" keyTimes="{key_times}" {timing}/>"#,
            values.join(";")
        );
    }
    markup.push_str("</line>\n");
    svg.raw(&markup);
}

/// A discrete `visibility` animation: visible from fraction `from` to `to` of the loop.
fn visibility(timing: &str, from: f64, to: f64) -> String {
    let (values, key_times) = match (from <= 0.0, to >= 1.0) {
        (true, true) => ("visible".to_string(), "0".to_string()),
        (true, false) => ("visible;hidden".into(), format!("0;{}", plain(to, 5))),
        (false, true) => ("hidden;visible".into(), format!("0;{}", plain(from, 5))),
        (false, false) => {
            ("hidden;visible;hidden".into(), format!("0;{};{}", plain(from, 5), plain(to, 5)))
        }
    };
    format!(
        r#"<animate attributeName="visibility" calcMode="discrete" values="{values}" keyTimes="{key_times}" {timing}/>"#
    )
}

/// The clock, right-aligned at `right` px: one text per tick (a round interval, at most
/// `CLOCK_TICKS` per loop), each visible only until the next.
fn clock(svg: &mut Svg, right: f64, duration: f64) {
    let step = nice_at_least((duration / CLOCK_TICKS).max(0.1));
    let decimals = if step >= 1.0 {
        0
    } else if step >= 0.1 {
        1
    } else {
        2
    };
    let ticks = (duration / step - 1e-9).ceil().max(1.0) as usize;
    let timing = format!(r#"dur="{duration:.3}s" repeatCount="indefinite""#);
    svg.open_group(r##"class="clock" font-weight="bold" fill="#222222""##);
    for k in 0..ticks {
        let (from, to) = (k as f64 * step / duration, (k + 1) as f64 * step / duration);
        let shown = if k == 0 { "visible" } else { "hidden" };
        svg.raw(&format!(
            r#"<text x="{right:.1}" y="22.0" text-anchor="end" visibility="{shown}">t = {:.decimals$} s{}</text>"#,
            k as f64 * step,
            visibility(&timing, from, to)
        ));
        svg.raw("\n");
    }
    svg.close_group();
}
