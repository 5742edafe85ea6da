//! Line charts of cost per iteration (a run's `cost.svg`, the experiment's figures).
//!
//! Ticks are round numbers written plainly (5, 10, 20, 50, 100, 1000): 1-2-5 steps on a
//! linear axis, or on a log axis when the values span more than `LOG_RANGE`. Iterations are
//! ticked at round intervals too. The legend sits right of the data. Values above the clamp
//! (a policy that fell or diverged) or not finite are drawn at the clamp line with an open
//! marker, which the legend explains.

use std::fmt::Write as _;

/// Values spanning more than this factor get a log axis.
const LOG_RANGE: f64 = 20.0;
/// Page height and data area, px (the width follows the legend's longest name).
const HEIGHT: f64 = 440.0;
const LEFT: f64 = 72.0;
const TOP: f64 = 40.0;
const RIGHT: f64 = 660.0;
const BOTTOM: f64 = 380.0;
/// The legend's left edge, px.
const LEGEND: f64 = 684.0;
/// A linear axis aims at about this many tick intervals.
const INTERVALS: f64 = 6.0;
/// What the clamp marker means.
const CLAMP_NOTE: &str = "clamped: fell or diverged";

/// How a series is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stroke {
    /// Training conditions.
    Solid,
    /// Held-out conditions.
    Dotted,
    /// A reference level.
    Dashed,
}

impl Stroke {
    fn dasharray(self) -> &'static str {
        match self {
            Stroke::Solid => "",
            Stroke::Dotted => r#" stroke-dasharray="2 4" stroke-linecap="round""#,
            Stroke::Dashed => r#" stroke-dasharray="8 5""#,
        }
    }
}

/// One line of a plot: a value per iteration (iteration 1 first). `None` is not measured
/// (a gap); a non-finite value, or one above the clamp, is drawn clamped.
#[derive(Debug, Clone)]
pub struct Series {
    /// The legend's text.
    pub name: String,
    /// `#rrggbb`.
    pub color: String,
    /// Solid, dotted or dashed.
    pub stroke: Stroke,
    /// The values, one per iteration.
    pub values: Vec<Option<f64>>,
}

/// A linear or log₁₀ axis over `[lo, hi]` (data units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Axis {
    /// y maps linearly.
    Linear { lo: f64, hi: f64 },
    /// log₁₀ y maps linearly.
    Log { lo: f64, hi: f64 },
}

impl Axis {
    /// The axis for values in `[lo, hi]` (finite, `lo` ≤ `hi`): log when every value is
    /// positive and `hi / lo` exceeds `LOG_RANGE`, linear otherwise; linear ends are rounded
    /// out to the tick step, log ends to the 1-2-5 values around them. A `top` (the clamp)
    /// replaces the rounded upper end.
    pub fn fit(lo: f64, hi: f64, top: Option<f64>) -> Self {
        let hi = top.unwrap_or(hi).max(lo);
        if lo > 0.0 && hi / lo > LOG_RANGE {
            let below = one_two_five(lo, false);
            let above = top.unwrap_or_else(|| one_two_five(hi, true));
            return Axis::Log { lo: below, hi: above };
        }
        let (lo, hi) = if hi - lo < 1e-12 * hi.abs().max(1.0) {
            (lo - 0.5 * lo.abs().max(1.0), hi + 0.5 * hi.abs().max(1.0))
        } else {
            (lo, hi)
        };
        let step = nice_step((hi - lo) / INTERVALS);
        let lo = (lo / step).floor() * step;
        let hi = top.unwrap_or_else(|| (hi / step).ceil() * step);
        Axis::Linear { lo, hi }
    }

    /// Where `v` falls on the axis, 0 (bottom) to 1 (top).
    fn fraction(&self, v: f64) -> f64 {
        match *self {
            Axis::Linear { lo, hi } => (v - lo) / (hi - lo),
            Axis::Log { lo, hi } => (v.max(lo).log10() - lo.log10()) / (hi.log10() - lo.log10()),
        }
    }

    /// The tick values inside the axis.
    pub fn ticks(&self) -> Vec<f64> {
        match *self {
            Axis::Linear { lo, hi } => {
                let step = nice_step((hi - lo) / INTERVALS);
                let first = (lo / step - 1e-9).ceil() as i64;
                let last = (hi / step + 1e-9).floor() as i64;
                (first..=last).map(|k| k as f64 * step).collect()
            }
            Axis::Log { lo, hi } => {
                let decades = hi.log10() - lo.log10();
                // Few decades: 1, 2, 5 in each; more: powers of ten only.
                let mantissas: &[f64] = if decades <= 2.5 { &[1.0, 2.0, 5.0] } else { &[1.0] };
                let mut ticks = vec![];
                for e in (lo.log10().floor() as i32)..=(hi.log10().ceil() as i32) {
                    for m in mantissas {
                        let v = m * 10f64.powi(e);
                        if v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9) {
                            ticks.push(v);
                        }
                    }
                }
                ticks
            }
        }
    }
}

/// The smallest 1, 2 or 5 × 10^k at least `v` (`v` > 0).
pub fn nice_step(v: f64) -> f64 {
    one_two_five(v, true)
}

/// The 1-2-5 value at or below `v` (`up`: at or above), `v` > 0.
fn one_two_five(v: f64, up: bool) -> f64 {
    let base = 10f64.powf(v.log10().floor());
    let candidates = [1.0, 2.0, 5.0, 10.0].map(|m| m * base);
    if up {
        candidates.into_iter().find(|c| *c >= v * (1.0 - 1e-9)).unwrap_or(10.0 * base)
    } else {
        candidates.into_iter().rev().find(|c| *c <= v * (1.0 + 1e-9)).unwrap_or(base)
    }
}

/// A tick's text: a plain number to 3 significant digits (5, 10, 0.5, 2500), with k and M
/// for thousands and millions from 10 000 on (20k, 17.6k, 1M).
pub fn tick_label(v: f64) -> String {
    let v = if v == 0.0 || !v.is_finite() {
        v
    } else {
        let unit = 10f64.powf(v.abs().log10().floor() - 2.0);
        (v / unit).round() * unit
    };
    let a = v.abs();
    let (scaled, suffix) = if a >= 1e6 {
        (v / 1e6, "M")
    } else if a >= 1e4 {
        (v / 1e3, "k")
    } else {
        (v, "")
    };
    let mut s = format!("{scaled:.6}");
    if s.contains('.') {
        s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    }
    if s == "-0" {
        s = "0".into();
    }
    s + suffix
}

/// The clamp for a run's plot: 10 × the median of the finite values (those of its first
/// iteration), or `None` if there are none.
pub fn clamp_from(values: &[f64]) -> Option<f64> {
    let mut finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    finite.sort_by(f64::total_cmp);
    let n = finite.len();
    let median = if n % 2 == 1 { finite[n / 2] } else { 0.5 * (finite[n / 2 - 1] + finite[n / 2]) };
    (median > 0.0).then_some(10.0 * median)
}

/// The chart: `title` on top, every series against the iteration, values above `clamp` (or
/// not finite) at the top of the plot with an open marker.
pub fn cost_plot(title: &str, series: &[Series], clamp: Option<f64>) -> String {
    let shown = |v: f64| v.is_finite() && clamp.is_none_or(|c| v <= c);
    let values: Vec<f64> = series
        .iter()
        .flat_map(|s| s.values.iter().flatten().copied())
        .filter(|&v| shown(v))
        .collect();
    let any_clamped = series.iter().flat_map(|s| s.values.iter().flatten()).any(|&v| !shown(v));
    let (lo, hi) =
        values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, clamp.unwrap_or(1.0)) };
    // With something clamped, the clamp line is the top; without a clamp, the largest value.
    let top = if any_clamped { Some(clamp.unwrap_or(hi)) } else { None };
    let axis = Axis::fit(lo, hi, top);
    let top_value = match axis {
        Axis::Linear { hi, .. } | Axis::Log { hi, .. } => hi,
    };
    let n = series.iter().map(|s| s.values.len()).max().unwrap_or(0).max(1);
    let x = |i: usize| {
        if n == 1 {
            (LEFT + RIGHT) / 2.0
        } else {
            LEFT + (RIGHT - LEFT) * i as f64 / (n - 1) as f64
        }
    };
    let y = |v: f64| BOTTOM - (BOTTOM - TOP) * axis.fraction(v).clamp(0.0, 1.0);

    let longest = series
        .iter()
        .map(|s| s.name.chars().count())
        .chain(any_clamped.then_some(CLAMP_NOTE.len()))
        .max()
        .unwrap_or(0);
    let width = (LEGEND + 36.0 + 7.0 * longest as f64 + 16.0).ceil();
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{HEIGHT}" viewBox="0 0 {width} {HEIGHT}" font-family="sans-serif" font-size="12">"#
    );
    svg.push_str("<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n");
    let _ = writeln!(
        svg,
        r#"<text x="{:.1}" y="22" text-anchor="middle" font-size="14">{}</text>"#,
        (LEFT + RIGHT) / 2.0,
        escape(title)
    );
    // y grid, ticks and labels
    let ticks = axis.ticks();
    for &t in &ticks {
        let yy = y(t);
        let _ = writeln!(
            svg,
            r##"<line x1="{LEFT}" y1="{yy:.1}" x2="{RIGHT}" y2="{yy:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" text-anchor="end" class="y-tick">{}</text>"##,
            LEFT - 6.0,
            yy + 4.0,
            tick_label(t)
        );
    }
    // x ticks at round iteration counts
    let step = nice_step(n as f64 / 8.0).max(1.0) as usize;
    let mut iterations: Vec<usize> = (step..=n).step_by(step).collect();
    if iterations.first() != Some(&1) {
        iterations.insert(0, 1);
    }
    for it in iterations {
        let xx = x(it - 1);
        let _ = writeln!(
            svg,
            r##"<line x1="{xx:.1}" y1="{BOTTOM}" x2="{xx:.1}" y2="{:.1}" stroke="#444"/><text x="{xx:.1}" y="{:.1}" text-anchor="middle" class="x-tick">{it}</text>"##,
            BOTTOM + 5.0,
            BOTTOM + 18.0
        );
    }
    let log = matches!(axis, Axis::Log { .. });
    let _ = writeln!(
        svg,
        r##"<line x1="{LEFT}" y1="{BOTTOM}" x2="{RIGHT}" y2="{BOTTOM}" stroke="#444"/><line x1="{LEFT}" y1="{TOP}" x2="{LEFT}" y2="{BOTTOM}" stroke="#444"/>
<text x="{:.1}" y="{:.1}" text-anchor="middle">iteration</text>
<text transform="translate(18 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"##,
        (LEFT + RIGHT) / 2.0,
        BOTTOM + 40.0,
        (TOP + BOTTOM) / 2.0,
        if log { "cost (log scale)" } else { "cost" }
    );
    if any_clamped {
        let yy = y(top_value);
        let _ = writeln!(
            svg,
            r##"<line x1="{LEFT}" y1="{yy:.1}" x2="{RIGHT}" y2="{yy:.1}" stroke="#999" stroke-dasharray="3 3"/>"##
        );
        // The clamp's own value, unless a tick already stands there.
        if ticks.iter().all(|&t| (y(t) - yy).abs() > 12.0) {
            let _ = writeln!(
                svg,
                r##"<text x="{:.1}" y="{:.1}" text-anchor="end" fill="#777" class="y-tick">{}</text>"##,
                LEFT - 6.0,
                yy + 4.0,
                tick_label(top_value)
            );
        }
    }
    for s in series {
        draw_series(&mut svg, s, &x, &y, &shown, top_value);
    }
    legend(&mut svg, series, any_clamped);
    svg.push_str("</svg>\n");
    svg
}

/// One series: polylines through the measured values (broken at gaps), clamped values at
/// `top` with an open circle.
fn draw_series(
    svg: &mut String,
    s: &Series,
    x: &dyn Fn(usize) -> f64,
    y: &dyn Fn(f64) -> f64,
    shown: &dyn Fn(f64) -> bool,
    top: f64,
) {
    let mut runs: Vec<Vec<(f64, f64)>> = vec![vec![]];
    let mut clamped = vec![];
    for (i, v) in s.values.iter().enumerate() {
        match v {
            None => runs.push(vec![]),
            Some(v) => {
                let point = (x(i), y(if shown(*v) { *v } else { top }));
                if !shown(*v) {
                    clamped.push(point);
                }
                if let Some(run) = runs.last_mut() {
                    run.push(point);
                }
            }
        }
    }
    let dash = s.stroke.dasharray();
    for run in runs.iter().filter(|r| !r.is_empty()) {
        let points: Vec<String> = run.iter().map(|(a, b)| format!("{a:.1},{b:.1}")).collect();
        let _ = writeln!(
            svg,
            r#"<polyline fill="none" stroke="{}" stroke-width="2"{dash} points="{}"/>"#,
            s.color,
            points.join(" ")
        );
    }
    for (a, b) in clamped {
        let _ = writeln!(
            svg,
            r#"<circle class="clamped" cx="{a:.1}" cy="{b:.1}" r="4" fill="white" stroke="{}" stroke-width="1.5"/>"#,
            s.color
        );
    }
}

/// The legend right of the data: a stroke sample and the name of every series, then the
/// clamp marker's note if anything was clamped.
fn legend(svg: &mut String, series: &[Series], any_clamped: bool) {
    let mut yy = TOP + 8.0;
    for s in series {
        let _ = writeln!(
            svg,
            r#"<line x1="{LEGEND}" y1="{yy:.1}" x2="{:.1}" y2="{yy:.1}" stroke="{}" stroke-width="2"{}/><text x="{:.1}" y="{:.1}" class="legend">{}</text>"#,
            LEGEND + 28.0,
            s.color,
            s.stroke.dasharray(),
            LEGEND + 36.0,
            yy + 4.0,
            escape(&s.name)
        );
        yy += 18.0;
    }
    if any_clamped {
        let _ = writeln!(
            svg,
            r##"<circle cx="{:.1}" cy="{yy:.1}" r="4" fill="white" stroke="#444" stroke-width="1.5"/><text x="{:.1}" y="{:.1}" class="legend">{CLAMP_NOTE}</text>"##,
            LEGEND + 14.0,
            LEGEND + 36.0,
            yy + 4.0
        );
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(values: &[f64]) -> Series {
        Series {
            name: "policy, train".into(),
            color: "#d62728".into(),
            stroke: Stroke::Solid,
            values: values.iter().map(|&v| Some(v)).collect(),
        }
    }

    #[test]
    fn ticks_are_round_plain_numbers() {
        let ticks = Axis::fit(5.27, 28.99, None).ticks();
        assert_eq!(ticks.len(), 6, "{ticks:?}");
        for t in ticks {
            let label = tick_label(t);
            assert!(!label.contains('e'), "{label}");
            assert!(["5", "10", "15", "20", "25", "30"].contains(&label.as_str()), "{label}");
        }
        assert_eq!(tick_label(1000.0), "1000");
        assert_eq!(tick_label(0.05), "0.05");
        assert_eq!(tick_label(20000.0), "20k");
        assert_eq!(tick_label(2e6), "2M");
        assert_eq!(tick_label(17634.2), "17.6k");
        assert_eq!(tick_label(2.214e1), "22.1");
        assert_eq!(nice_step(4.7), 5.0);
        assert_eq!(nice_step(0.13), 0.2);
        assert_eq!(nice_step(20.0), 20.0);
    }

    #[test]
    fn a_range_over_a_factor_of_twenty_is_log_scaled() {
        assert!(matches!(Axis::fit(5.0, 90.0, None), Axis::Linear { .. }));
        let axis = Axis::fit(5.0, 2000.0, None);
        assert_eq!(axis, Axis::Log { lo: 5.0, hi: 2000.0 });
        let labels: Vec<String> = axis.ticks().into_iter().map(tick_label).collect();
        assert_eq!(labels, ["10", "100", "1000"]);
        let narrow: Vec<String> =
            Axis::fit(3.0, 90.0, None).ticks().into_iter().map(tick_label).collect();
        assert_eq!(narrow, ["2", "5", "10", "20", "50", "100"]);
        // Negative values are never log-scaled.
        assert!(matches!(Axis::fit(-1.0, 1000.0, None), Axis::Linear { .. }));
    }

    #[test]
    fn the_plot_labels_its_axes_and_never_writes_exponents() {
        let svg = cost_plot("cost per iteration", &[series(&[28.99, 20.1, 8.0, 5.3])], None);
        assert!(svg.contains(">iteration</text>") && svg.contains(">cost</text>"));
        assert!(!svg.contains("e1<") && !svg.contains("e0<"), "{svg}");
        let x_ticks = svg.matches(r#"class="x-tick""#).count();
        assert!(x_ticks >= 2, "{svg}");
    }

    #[test]
    fn fallen_and_diverged_values_are_clamped_and_marked() {
        let clamp = clamp_from(&[10.0, 12.0, 11.0]).expect("clamp");
        assert_eq!(clamp, 110.0);
        let svg = cost_plot("c", &[series(&[12.0, 1e12, f64::NAN, 9.0])], Some(clamp));
        assert_eq!(svg.matches(r#"class="clamped""#).count(), 2);
        assert!(svg.contains(CLAMP_NOTE));
        // Both markers sit on the clamp line, the top of the data area.
        for circle in svg.lines().filter(|l| l.contains(r#"class="clamped""#)) {
            assert!(circle.contains(&format!(r#"cy="{TOP:.1}""#)), "{circle}");
        }
        assert!(
            matches!(Axis::fit(9.0, 12.0, Some(clamp)), Axis::Linear { hi, .. } if hi == clamp)
        );
        let clean = cost_plot("c", &[series(&[12.0, 11.0, 9.0])], Some(clamp));
        assert_eq!(clean.matches(r#"class="clamped""#).count(), 0);
        assert!(!clean.contains(CLAMP_NOTE));
    }

    #[test]
    fn a_missing_value_is_a_gap_not_a_clamp() {
        let mut s = series(&[5.0, 6.0, 7.0, 8.0]);
        s.values[1] = None;
        let svg = cost_plot("c", &[s], Some(100.0));
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert_eq!(svg.matches(r#"class="clamped""#).count(), 0);
    }

    #[test]
    fn held_out_series_are_dotted_and_the_legend_is_outside_the_data() {
        let mut held_out = series(&[6.0, 5.0]);
        held_out.name = "policy, held out".into();
        held_out.stroke = Stroke::Dotted;
        let svg = cost_plot("c", &[series(&[6.5, 5.5]), held_out], None);
        assert_eq!(svg.matches(r#"stroke-dasharray="2 4""#).count(), 2, "line and legend");
        for line in svg.lines().filter(|l| l.contains(r#"class="legend""#)) {
            let x: f64 = line
                .split("<text x=\"")
                .nth(1)
                .and_then(|s| s.split('"').next())
                .and_then(|s| s.parse().ok())
                .expect("legend x");
            assert!(x > RIGHT, "legend at {x} inside the data area");
            let width: f64 = svg
                .split("width=\"")
                .nth(1)
                .and_then(|s| s.split('"').next())
                .and_then(|s| s.parse().ok())
                .expect("width");
            assert!(x + 7.0 * "policy, held out".len() as f64 <= width, "legend cut off");
        }
    }
}
