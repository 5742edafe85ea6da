//! The still: one row per condition, the robot drawn every k states at its true place along
//! the ground (or the fluid's reference line), fading from faint (early) to opaque (late),
//! each pose's time written above it, the push drawn as an arrow at the pose where it starts.

use nalgebra::DVector;

use crate::error::Result;
use crate::robots::RobotModel;
use crate::terrain::Terrain;

use super::body::{Body, PALETTE, push_arrow};
use super::layout::{Page, RowView};
use super::options::RenderOptions;
use super::scenery::{RED, distance_marks, ground, header, row_label};
use super::spacing::pose_stride;
use super::strip::{Strip, check_strips, com_x};
use super::svg::{Anchor, Svg};
use super::units::seconds;

/// Height of the band of time labels above each row's drawing: two staggered lines, px.
const TIMES: f64 = 30.0;
/// Lines are this fraction of the capsules' width: overlapping poses stay apart.
const THICKNESS: f64 = 0.5;

/// A filmstrip of every strip, one row each, with `options.stride` states between poses (or,
/// by default, [`pose_stride`] for each row).
pub fn filmstrip(
    model: &RobotModel,
    strips: &[Strip<'_>],
    options: &RenderOptions,
) -> Result<String> {
    options.validate()?;
    check_strips(model, strips)?;
    let dt = options.seconds_per_state;
    let page = Page::new(model, strips, options.width, options.scale, TIMES);
    let body = Body::new(model, page.scale, THICKNESS);
    let strides: Vec<usize> = strips
        .iter()
        .map(|s| options.stride.unwrap_or_else(|| pose_stride(model, s, dt)))
        .collect();
    let spacing = if strides.iter().all(|&k| k == strides[0]) {
        format!("a pose every {}", seconds(strides[0] as f64 * dt))
    } else {
        "poses spaced by each row's speed".into()
    };
    let mut svg = Svg::new(page.width, page.height);
    header(&mut svg, &page, &format!("{} · {spacing}, faint = early, opaque = late", model.name));
    for (i, ((strip, row), &k)) in strips.iter().zip(&page.rows).zip(&strides).enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        row_label(&mut svg, row, strip, dt);
        ground(&mut svg, &page, row, model, strip);
        distance_marks(&mut svg, &page, row, model, strip);
        com_path(&mut svg, &page, row, model, strip.states, color);
        let last = strip.states.len() - 1;
        let push_step = strip.push.map(|p| p.at_step).filter(|&t| t <= last);
        let steps = drawn_steps(last, k, push_step);
        for &t in &steps {
            let opacity = fade(t, last);
            let segments = Body::segments(model, &page, row, &strip.states[t]);
            body.draw(&mut svg, &segments, color, opacity);
        }
        if let (Some(p), Some(t)) = (&strip.push, push_step) {
            push_arrow(&mut svg, model, &page, row, &strip.states[t], p);
        }
        let marks: Vec<(usize, f64)> =
            steps.iter().map(|&t| (t, page.px(com_x(model, &strip.states[t])))).collect();
        time_labels(&mut svg, row, &marks, last, push_step, color, dt);
    }
    Ok(svg.finish())
}

/// A still of `rollouts` on one ground, each its own row named "rollout k".
pub fn svg_still(
    model: &RobotModel,
    terrain: &Terrain,
    rollouts: &[&[DVector<f64>]],
    options: &RenderOptions,
) -> Result<String> {
    filmstrip(model, &Strip::numbered(rollouts, terrain), options)
}

/// The opacity of the pose at state `t` of `0..=last`: 0.2 at the start, 1 at the end.
fn fade(t: usize, last: usize) -> f64 {
    0.2 + 0.8 * t as f64 / last.max(1) as f64
}

/// The states drawn: every `k`-th, the push's first step and the last state; a strided
/// state closer than k/3 to one of those two is left out (its pose would sit on theirs).
fn drawn_steps(last: usize, k: usize, push: Option<usize>) -> Vec<usize> {
    let near = |t: usize, u: usize| 3 * t.abs_diff(u) < k;
    let mut steps: Vec<usize> = (0..last)
        .step_by(k)
        .filter(|&t| t == 0 || !(near(t, last) || push.is_some_and(|p| near(t, p))))
        .collect();
    steps.extend(push);
    steps.push(last);
    steps.sort_unstable();
    steps.dedup();
    steps
}

/// The centre of mass's path, thin and dotted.
fn com_path(
    svg: &mut Svg,
    page: &Page,
    row: &RowView,
    model: &RobotModel,
    states: &[DVector<f64>],
    color: &str,
) {
    let points: Vec<(f64, f64)> = states
        .iter()
        .map(|x| {
            let c = model.center_of_mass(&x.as_slice()[..model.num_dofs()]);
            (page.px(c.x), row.py(c.y))
        })
        .collect();
    svg.path(
        &points,
        false,
        &format!(
            r#"fill="none" stroke="{color}" stroke-opacity="0.5" stroke-width="1" stroke-dasharray="2 3""#
        ),
    );
}

/// Each drawn pose's time above the drawing, at `marks` (state, page x of its centre of
/// mass, px), with a small marker pointing down at it; labels that would overlap go to a
/// second line, or are left out (the marker stays). The push's pose is labelled in red.
fn time_labels(
    svg: &mut Svg,
    row: &RowView,
    marks: &[(usize, f64)],
    last: usize,
    push: Option<usize>,
    color: &str,
    dt: f64,
) {
    // The spans taken on each line, px.
    let mut taken: [Vec<(f64, f64)>; 2] = [vec![], vec![]];
    // The push's and the last pose's labels are placed first, so they are never the ones
    // left out.
    let mut order: Vec<(usize, f64)> = marks.to_vec();
    order.sort_by_key(|&(t, _)| !(Some(t) == push || t == last));
    for (t, x) in order {
        let text = seconds(t as f64 * dt);
        let half = 3.3 * text.chars().count() as f64 + 3.0;
        let marker = if Some(t) == push {
            format!(r#"fill="{RED}""#)
        } else {
            format!(r#"fill="{color}" fill-opacity="{:.2}""#, fade(t, last))
        };
        svg.path(
            &[(x - 4.0, row.top - 6.0), (x + 4.0, row.top - 6.0), (x, row.top)],
            true,
            &marker,
        );
        let free =
            |spans: &Vec<(f64, f64)>| spans.iter().all(|&(a, b)| x + half < a || x - half > b);
        let Some(line) = (0..2).find(|&l| free(&taken[l])) else { continue };
        taken[line].push((x - half, x + half));
        let style = if Some(t) == push {
            format!(r#"class="time" fill="{RED}" font-size="11" font-weight="bold""#)
        } else {
            r##"class="time" fill="#333333" font-size="11""##.to_string()
        };
        let y = row.top - 9.0 - 12.0 * line as f64;
        svg.text((x, y), Anchor::Middle, &style, &text);
    }
}
