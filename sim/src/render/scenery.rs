//! What every row and page shows besides the robot: the ground profile (or, in a fluid, a
//! reference line), distance marks from the start, the row's label, and the page's header
//! with its scale bar.

use crate::robots::RobotModel;

use super::layout::{MARGIN, Page, RowView};
use super::strip::{Strip, com_x};
use super::svg::{Anchor, Svg, escape};
use super::units::{cost, metres, nice_at_least, plain};

/// Ground fill and surface.
const GROUND_FILL: &str = "#e8e1d3";
const GROUND_LINE: &str = "#6b5e4a";
/// A fluid row's tint and reference line.
const FLUID_FILL: &str = "#f1f6fa";
const FLUID_LINE: &str = "#8fa6b8";
/// Secondary text.
const GREY: &str = "#666666";
/// Warnings and pushes.
pub(super) const RED: &str = "#c0392b";

/// The ground profile of `strip` (robots with ground contact), or a tinted fluid with a
/// dashed reference line at the drawing's bottom.
pub(super) fn ground(svg: &mut Svg, page: &Page, row: &RowView, model: &RobotModel, strip: &Strip) {
    let (x0, x1) = page.x_range;
    if !model.ground_contact {
        let (left, right) = (page.px(x0), page.px(x1));
        svg.path(
            &[(left, row.top), (right, row.top), (right, row.bottom), (left, row.bottom)],
            true,
            &format!(r#"fill="{FLUID_FILL}""#),
        );
        svg.line(
            (left, row.bottom),
            (right, row.bottom),
            &format!(r#"stroke="{FLUID_LINE}" stroke-width="1.5" stroke-dasharray="6 4""#),
        );
        return;
    }
    let terrain = strip.terrain;
    let mut xs: Vec<f64> =
        terrain.break_points().map(|(x, _)| x).filter(|x| *x > x0 && *x < x1).collect();
    xs.insert(0, x0);
    xs.push(x1);
    let surface: Vec<(f64, f64)> =
        xs.iter().map(|&x| (page.px(x), row.py(terrain.height(x)))).collect();
    let mut fill = surface.clone();
    fill.push((page.px(x1), row.bottom));
    fill.push((page.px(x0), row.bottom));
    svg.path(&fill, true, &format!(r#"fill="{GROUND_FILL}""#));
    svg.path(&surface, false, &format!(r#"fill="none" stroke="{GROUND_LINE}" stroke-width="2""#));
}

/// Marks every round distance from the start (the centre of mass at the first state) along
/// the drawing's bottom edge, labelled below it: "0 m", "1 m", …
pub(super) fn distance_marks(
    svg: &mut Svg,
    page: &Page,
    row: &RowView,
    model: &RobotModel,
    strip: &Strip,
) {
    let start = com_x(model, &strip.states[0]);
    let step = nice_at_least(90.0 / page.scale);
    let (x0, x1) = page.x_range;
    let first = ((x0 - start) / step).ceil() as i64;
    let last = ((x1 - start) / step).floor() as i64;
    for k in first..=last {
        let x = page.px(start + k as f64 * step);
        let origin = k == 0;
        let color = if origin { "#333333" } else { GREY };
        svg.line(
            (x, row.bottom),
            (x, row.bottom + if origin { 7.0 } else { 4.0 }),
            &format!(r#"stroke="{color}" stroke-width="1""#),
        );
        svg.text(
            (x, row.bottom + 16.0),
            Anchor::Middle,
            &format!(r#"fill="{color}" font-size="10""#),
            &metres(k as f64 * step),
        );
    }
}

/// The row's label: its name in bold, then the cost, the mean forward velocity and, in red,
/// the warning.
pub(super) fn row_label(svg: &mut Svg, row: &RowView, strip: &Strip, dt: f64) {
    let mut details = Vec::new();
    if let Some(c) = strip.cost {
        details.push(cost(c));
    }
    details.push(format!("{} m/s", plain(strip.mean_velocity(dt), 2)));
    let mut markup = format!(
        r#"<text x="{MARGIN:.1}" y="{:.1}" xml:space="preserve"><tspan font-weight="bold">{}</tspan><tspan fill="{GREY}"> · {}</tspan>"#,
        row.label_top + 15.0,
        escape(&strip.name),
        escape(&details.join(" · ")),
    );
    if let Some(w) = &strip.warning {
        markup.push_str(&format!(
            r#"<tspan fill="{RED}" font-weight="bold"> · {}</tspan>"#,
            escape(w)
        ));
    }
    markup.push_str("</text>\n");
    svg.raw(&markup);
}

/// The header: `title` on the left, a scale bar on the right. Returns the right edge of the
/// room left free beside the scale bar, px (where the animation's clock goes).
pub(super) fn header(svg: &mut Svg, page: &Page, title: &str) -> f64 {
    svg.text((MARGIN, 22.0), Anchor::Start, r##"fill="#333333""##, title);
    let metres_long = nice_at_least(80.0 / page.scale);
    let length = metres_long * page.scale;
    let right = page.width - MARGIN;
    let left = right - length;
    let y = 18.0;
    let style = r##"stroke="#222222" stroke-width="2""##;
    svg.open_group(r#"class="scale-bar""#);
    svg.line((left, y), (right, y), style);
    svg.line((left, y - 5.0), (left, y + 5.0), style);
    svg.line((right, y - 5.0), (right, y + 5.0), style);
    svg.text((left - 6.0, y + 4.0), Anchor::End, "", &metres(metres_long));
    svg.close_group();
    left - 64.0
}
