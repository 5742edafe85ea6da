//! The robot: every link as a thick round-capped line (the capsule's width), and the push as
//! an arrow on the torso.
//!
//! Links on the root's second, fourth, … branch (the walker's second leg) are drawn lighter
//! and behind the rest, so crossing legs stay apart; a chain (the swimmer) has one branch.

use nalgebra::DVector;

use crate::push::PushSpec;
use crate::robots::RobotModel;

use super::layout::{Page, RowView};
use super::scenery::RED;
use super::svg::{Anchor, Svg};
use super::units::plain;

/// Colours of successive rows.
pub(super) const PALETTE: [&str; 6] =
    ["#1f5fa8", "#b83228", "#2a8a3a", "#7b4ea3", "#c46a12", "#178a96"];

/// A link's end points on the page, px.
pub(super) type Segment = ((f64, f64), (f64, f64));

/// How a robot's links are drawn: their order (back to front) and which are lighter.
pub(super) struct Body {
    order: Vec<usize>,
    light: Vec<bool>,
    widths: Vec<f64>,
}

impl Body {
    /// The drawing order and shades of `model`'s links at `scale` px/m, each line
    /// `thickness` × the capsule's width (at least 2 px).
    pub(super) fn new(model: &RobotModel, scale: f64, thickness: f64) -> Self {
        let n = model.links.len();
        // branch[l]: which child of the root link l hangs from (the root has none).
        let mut branch: Vec<Option<usize>> = vec![None; n];
        let mut branches = 0;
        for j in &model.joints {
            branch[j.child] = if j.parent == 0 {
                branches += 1;
                Some(branches - 1)
            } else {
                branch[j.parent]
            };
        }
        let light: Vec<bool> = branch.iter().map(|b| b.is_some_and(|b| b % 2 == 1)).collect();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&l| !light[l]);
        let widths =
            model.links.iter().map(|l| (thickness * 2.0 * l.radius * scale).max(2.0)).collect();
        Self { order, light, widths }
    }

    /// Every link's end points in state `x`, px, in link order.
    pub(super) fn segments(
        model: &RobotModel,
        page: &Page,
        row: &RowView,
        x: &DVector<f64>,
    ) -> Vec<Segment> {
        let poses = model.link_poses(&x.as_slice()[..model.num_dofs()]);
        (0..model.links.len())
            .map(|l| {
                let (a, b) = model.link_segment(l, &poses[l]);
                ((page.px(a.x), row.py(a.y)), (page.px(b.x), row.py(b.y)))
            })
            .collect()
    }

    /// The links back to front as `(link, stroke colour, width px)`.
    pub(super) fn links<'a>(
        &'a self,
        color: &'a str,
    ) -> impl Iterator<Item = (usize, String, f64)> + 'a {
        self.order.iter().map(move |&l| {
            let c = if self.light[l] { lighten(color) } else { color.to_string() };
            (l, c, self.widths[l])
        })
    }

    /// One pose, as a group of lines with opacity `opacity` (the group fades as a whole, so
    /// a pose's own overlapping links do not darken each other).
    pub(super) fn draw(&self, svg: &mut Svg, segments: &[Segment], color: &str, opacity: f64) {
        svg.open_group(&format!(r#"class="pose" opacity="{opacity:.2}""#));
        for (l, c, w) in self.links(color) {
            let (a, b) = segments[l];
            svg.line(
                a,
                b,
                &format!(r#"stroke="{c}" stroke-width="{w:.1}" stroke-linecap="round""#),
            );
        }
        svg.close_group();
    }
}

/// `#rrggbb` mixed half and half with white.
fn lighten(color: &str) -> String {
    let channel =
        |i: usize| u8::from_str_radix(color.get(i..i + 2).unwrap_or("80"), 16).unwrap_or(128);
    let mix = |c: u8| (c as u16 + 255) / 2;
    format!("#{:02x}{:02x}{:02x}", mix(channel(1)), mix(channel(3)), mix(channel(5)))
}

/// The push of state `x` as a red arrow pointing at the torso (the root link) from the side
/// it pushes from, 0.6 m long at 500 N, labelled with its force.
pub(super) fn push_arrow(
    svg: &mut Svg,
    model: &RobotModel,
    page: &Page,
    row: &RowView,
    x: &DVector<f64>,
    push: &PushSpec,
) {
    let torso = model.link_poses(&x.as_slice()[..model.num_dofs()])[0];
    let dir = push.force.signum();
    let tip_x = torso.position.x - dir * (model.links[0].radius + 0.03);
    let tail_x = tip_x - dir * 0.6 * push.force.abs() / 500.0;
    let y = row.py(torso.position.y);
    let (tip, tail) = ((page.px(tip_x), y), (page.px(tail_x), y));
    svg.open_group(r#"class="push""#);
    svg.line(tail, (tip.0 - dir * 8.0, y), &format!(r#"stroke="{RED}" stroke-width="3""#));
    svg.path(
        &[tip, (tip.0 - dir * 11.0, y - 6.0), (tip.0 - dir * 11.0, y + 6.0)],
        true,
        &format!(r#"fill="{RED}""#),
    );
    svg.text(
        ((tip.0 + tail.0) / 2.0, y - 8.0),
        Anchor::Middle,
        &format!(r#"fill="{RED}" font-size="11" font-weight="bold""#),
        &format!("{} N", plain(push.force.abs(), 0)),
    );
    svg.close_group();
}
