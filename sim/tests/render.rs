//! Rendering: the filmstrip and the animation draw one labelled row per condition with its
//! ground, scale bar, timed and fading poses and push, and are well-formed XML.

mod common;

use cgps_core::Split;
use cgps_sim::render::{
    RenderOptions, Strip, filmstrip, filmstrip_animated, pose_stride, svg_animated, svg_still,
};
use cgps_sim::robots::Robot;
use cgps_sim::{PushSpec, RobotDynamics, SwimmerParams, Task, Terrain};
use nalgebra::DVector;

/// Checks that `svg` is well-formed XML as far as these drawings go: every tag closes in
/// order, attribute values are quoted, and text holds no raw `<` or stray `&`.
fn assert_well_formed(svg: &str) {
    let mut stack: Vec<&str> = Vec::new();
    let mut rest = svg;
    while let Some(open) = rest.find('<') {
        let text = &rest[..open];
        assert!(!text.contains('>'), "stray '>' in text {text:?}");
        for (i, _) in text.match_indices('&') {
            let entity = &text[i..text[i..].find(';').map_or(text.len(), |e| i + e + 1)];
            assert!(
                ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"].contains(&entity),
                "stray '&' in {text:?}"
            );
        }
        let close = rest[open..].find('>').expect("unterminated tag") + open;
        let tag = &rest[open + 1..close];
        assert!(!tag.contains('<'), "'<' inside tag {tag:?}");
        assert_eq!(tag.matches('"').count() % 2, 0, "unbalanced quotes in {tag:?}");
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(stack.pop(), Some(name.trim()), "mismatched </{name}>");
        } else if !tag.ends_with('/') {
            stack.push(tag.split_whitespace().next().expect("tag name"));
        }
        rest = &rest[close + 1..];
    }
    assert!(stack.is_empty(), "unclosed {stack:?}");
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
}

/// The value of attribute `name` in the element starting at `element`.
fn attribute<'a>(element: &'a str, name: &str) -> Option<&'a str> {
    let start = element.find(&format!(" {name}=\""))? + name.len() + 3;
    element[start..].split('"').next()
}

/// Every `<text …>` with `class` in `svg`, as (x, its text).
fn texts_of_class(svg: &str, class: &str) -> Vec<(f64, String)> {
    svg.lines()
        .filter(|l| l.starts_with("<text") && l.contains(&format!(r#"class="{class}""#)))
        .map(|l| {
            let x = attribute(l, "x").and_then(|v| v.parse().ok()).expect("x");
            let text = l.split('>').nth(1).and_then(|t| t.split('<').next()).expect("text");
            (x, text.to_string())
        })
        .collect()
}

/// Seconds from a label such as "1.5 s".
fn seconds(label: &str) -> f64 {
    label.trim_end_matches(" s").parse().expect("a time label")
}

fn walker_demos(task: &Task, n: usize, horizon: usize) -> Vec<Vec<DVector<f64>>> {
    (0..n).map(|i| common::demo(task, i, horizon).x).collect()
}

#[test]
fn the_filmstrip_has_a_labelled_row_per_condition_with_its_name_and_cost() {
    let task = common::walker_task(&[1], 200);
    let demos = walker_demos(&task, 2, 200);
    let terrains: Vec<Terrain> = (0..2)
        .map(|i| task.dynamics(Split::Train, i).expect("dynamics").terrain().clone())
        .collect();
    let strips: Vec<Strip<'_>> = ["train 0", "held-out 1"]
        .iter()
        .zip(&demos)
        .zip(&terrains)
        .zip([172.34, 5.0e12])
        .map(|(((name, xs), terrain), cost)| Strip {
            cost: Some(cost),
            warning: (cost > 1e6).then(|| "fell".to_string()),
            ..Strip::new(*name, xs, terrain)
        })
        .collect();
    let opts = RenderOptions { seconds_per_state: task.dt(), ..RenderOptions::default() };
    let still = filmstrip(task.model(), &strips, &opts).expect("still");
    assert_well_formed(&still);
    for name in ["train 0", "held-out 1"] {
        let label = format!(r#"<tspan font-weight="bold">{name}</tspan>"#);
        assert_eq!(still.matches(&label).count(), 1, "{name}");
    }
    assert!(still.contains(" · cost 172.3 · "), "the first row's cost");
    assert!(still.contains(" · cost 5.00e12 · "), "the second row's cost");
    assert_eq!(still.matches("> · fell</tspan>").count(), 1, "only the second row fell");
    // One ground profile per row, drawn as a surface line over a filled polygon.
    assert_eq!(still.matches(r##"stroke="#6b5e4a" stroke-width="2""##).count(), 2);
    let anim = filmstrip_animated(task.model(), &strips, &opts).expect("animation");
    assert_well_formed(&anim);
    for name in ["train 0", "held-out 1"] {
        assert!(anim.contains(&format!(r#"<tspan font-weight="bold">{name}</tspan>"#)));
    }
}

#[test]
fn poses_fade_in_and_their_time_labels_increase_along_the_walk() {
    let task = common::walker_task(&[], 300);
    let demo = common::demo(&task, 0, 300);
    let terrain = Terrain::flat();
    let opts = RenderOptions { seconds_per_state: task.dt(), ..RenderOptions::default() };
    let still =
        filmstrip(task.model(), &[Strip::new("train 0", &demo.x, &terrain)], &opts).expect("still");
    let mut times = texts_of_class(&still, "time");
    times.sort_by(|a, b| seconds(&a.1).total_cmp(&seconds(&b.1)));
    assert!(times.len() >= 5, "{times:?}");
    assert_eq!(seconds(&times[0].1), 0.0);
    assert_eq!(seconds(&times[times.len() - 1].1), 2.99, "the last state, t = 299 × 0.01 s");
    for pair in times.windows(2) {
        assert!(seconds(&pair[1].1) > seconds(&pair[0].1), "{times:?}");
        assert!(pair[1].0 > pair[0].0, "a later pose is further along: {times:?}");
    }
    let opacities: Vec<f64> = still
        .lines()
        .filter(|l| l.contains(r#"class="pose""#))
        .map(|l| attribute(l, "opacity").and_then(|v| v.parse().ok()).expect("opacity"))
        .collect();
    assert!(opacities.len() >= times.len());
    assert!(opacities.windows(2).all(|p| p[1] > p[0]), "{opacities:?}");
    assert_eq!((opacities[0], opacities[opacities.len() - 1]), (0.2, 1.0));
}

#[test]
fn every_drawing_has_a_scale_bar() {
    let task = common::walker_task(&[], 100);
    let demo = common::demo(&task, 0, 100);
    let terrain = Terrain::flat();
    let strips = [Strip::new("train 0", &demo.x, &terrain)];
    for svg in [
        filmstrip(task.model(), &strips, &RenderOptions::default()).expect("still"),
        filmstrip_animated(task.model(), &strips, &RenderOptions::default()).expect("animation"),
    ] {
        let bar = svg.split(r#"<g class="scale-bar">"#).nth(1).expect("a scale bar");
        let bar = &bar[..bar.find("</g>").expect("closed")];
        assert!(bar.contains(">1 m</text>"), "{bar}");
        // The bar is 1 m at the page's scale (120 px/m by default).
        let line = bar.lines().find(|l| l.starts_with("<line")).expect("the bar");
        let x = |a| attribute(line, a).and_then(|v| v.parse::<f64>().ok()).expect("x");
        assert!((x("x2") - x("x1") - 120.0).abs() < 0.2, "{line}");
    }
}

#[test]
fn a_push_arrow_appears_exactly_when_a_condition_has_a_push() {
    let push = PushSpec { force: 400.0, duration: 0.1, at_step: 80 };
    let pushed = common::pushed_walker(push, 200);
    let plain = common::walker_task(&[], 200);
    let (xs_pushed, _) = common::pushed_demo(&pushed, 0, 200);
    let xs_plain = common::demo(&plain, 0, 200).x;
    let terrain = Terrain::flat();
    let strips = [
        Strip {
            push: pushed.dynamics(Split::Train, 0).expect("dynamics").push().copied(),
            ..Strip::new("train 0", &xs_pushed, &terrain)
        },
        Strip::new("train 1", &xs_plain, &terrain),
    ];
    let opts = RenderOptions { seconds_per_state: 0.01, ..RenderOptions::default() };
    let still = filmstrip(plain.model(), &strips, &opts).expect("still");
    assert_eq!(still.matches(r#"<g class="push">"#).count(), 1);
    assert!(still.contains(">400 N</text>"));
    // The pushed pose is drawn and its time, 80 × 0.01 s, is written in red.
    let red_times: Vec<_> = still
        .lines()
        .filter(|l| l.contains(r##"class="time" fill="#c0392b""##))
        .map(|l| l.split('>').nth(1).and_then(|t| t.split('<').next()).expect("text"))
        .collect();
    assert_eq!(red_times, ["0.8 s"]);
    // The arrow sits in the first row, above the second row's label.
    let arrow = still.find(r#"<g class="push">"#).expect("arrow");
    assert!(arrow < still.find(">train 1</tspan>").expect("second row"));
    let anim = filmstrip_animated(plain.model(), &strips, &opts).expect("animation");
    assert_eq!(anim.matches(r#"<g class="push">"#).count(), 1);
    let without = filmstrip(plain.model(), &strips[1..], &opts).expect("still");
    assert_eq!(without.matches(r#"class="push""#).count(), 0);
    assert!(!without.contains(" N</text>"));
}

#[test]
fn the_animation_lasts_horizon_times_dt_and_its_clock_counts_up() {
    let task = common::walker_task(&[], 150);
    let demo = common::demo(&task, 0, 150);
    let terrain = Terrain::flat();
    let opts = RenderOptions { seconds_per_state: task.dt(), ..RenderOptions::default() };
    let anim = filmstrip_animated(task.model(), &[Strip::new("train 0", &demo.x, &terrain)], &opts)
        .expect("animation");
    assert_well_formed(&anim);
    let durations: Vec<&str> =
        anim.split("dur=\"").skip(1).filter_map(|s| s.split('"').next()).collect();
    assert!(!durations.is_empty());
    assert!(durations.iter().all(|d| *d == "1.500s"), "150 states × 0.01 s: {durations:?}");
    // 7 links × 4 end-point coordinates move.
    assert_eq!(anim.matches("<animate attributeName=\"x1\"").count(), 7);
    assert_eq!(anim.matches("<animate attributeName=\"y2\"").count(), 7);
    // Key times run from 0 to 1 and there is one value per key time.
    let link = anim.lines().find(|l| l.contains("attributeName=\"x1\"")).expect("a link");
    let key_times: Vec<f64> = attribute(link, "keyTimes")
        .expect("keyTimes")
        .split(';')
        .map(|v| v.parse().expect("a key time"))
        .collect();
    assert_eq!(attribute(link, "values").expect("values").split(';').count(), key_times.len());
    assert_eq!((key_times[0], key_times[key_times.len() - 1]), (0.0, 1.0));
    assert!(key_times.windows(2).all(|p| p[1] > p[0]));
    // The clock: one text per 0.1 s, counting up; only the first is shown before playing.
    let clock = anim.split(r#"<g class="clock""#).nth(1).expect("a clock");
    let clock = &clock[..clock.find("</g>").expect("closed")];
    let readings: Vec<f64> = clock
        .lines()
        .filter_map(|l| l.split("\">t = ").nth(1))
        .map(|t| t.split(" s").next().and_then(|v| v.parse().ok()).expect("a reading"))
        .collect();
    assert_eq!(readings.len(), 15);
    assert!(readings.windows(2).all(|p| (p[1] - p[0] - 0.1).abs() < 1e-9), "{readings:?}");
    assert_eq!(clock.matches(r#"visibility="visible">t = "#).count(), 1);
}

#[test]
fn the_swimmer_has_a_reference_line_and_distance_marks_instead_of_ground() {
    let d = RobotDynamics::new(SwimmerParams::default().model(), Terrain::flat(), None, 0.05)
        .expect("swimmer");
    let xs = d.rollout(&DVector::zeros(10), &common::actions(2, 40, 2, 5.0)).expect("rollout");
    let svg = svg_still(d.model(), d.terrain(), &[&xs], &RenderOptions::default()).expect("still");
    assert_well_formed(&svg);
    assert!(!svg.contains("#6b5e4a"), "no ground");
    assert_eq!(svg.matches(r#"stroke-dasharray="6 4""#).count(), 1, "the reference line");
    assert!(svg.contains(">0 m</text>") && svg.contains(">1 m</text>"));
    assert!(svg.matches("<line").count() >= 3);
    let anim =
        svg_animated(d.model(), d.terrain(), &[&xs], &RenderOptions::default()).expect("animation");
    assert_eq!(anim.matches(r#"stroke-dasharray="6 4""#).count(), 1);
}

#[test]
fn a_fixed_stride_draws_every_kth_state_and_the_last() {
    let task = common::walker_task(&[1], 200);
    let a = common::demo(&task, 0, 200);
    let b = common::demo(&task, 1, 200);
    let terrain = task.dynamics(Split::Train, 1).expect("dynamics").terrain().clone();
    let opts = RenderOptions { stride: Some(50), ..RenderOptions::default() };
    let still = svg_still(task.model(), &terrain, &[&a.x, &b.x], &opts).expect("still");
    // States 0, 50, 100, 150 and 199 in each of the two rows, 7 links each.
    assert_eq!(still.matches(r#"<g class="pose""#).count(), 5 * 2);
    let poses = still.split(r#"<g class="pose""#).skip(1);
    assert!(
        poses
            .map(|p| p[..p.find("</g>").expect("closed")].matches("<line").count())
            .all(|n| n == 7)
    );
    assert!(still.contains(">rollout 0</tspan>") && still.contains(">rollout 1</tspan>"));
    let err = filmstrip(
        task.model(),
        &[Strip::new("x", &a.x, &terrain)],
        &RenderOptions { stride: Some(0), ..RenderOptions::default() },
    );
    assert!(err.is_err());
}

/// A 3-link swimmer state moving at 0.35 m/s with its joints waving at period `period`.
fn waving_swimmer(period: f64, dt: f64, steps: usize) -> Vec<DVector<f64>> {
    (0..steps)
        .map(|t| {
            let s = t as f64 * dt;
            let w = std::f64::consts::TAU / period;
            let mut x = DVector::zeros(10);
            x[0] = 0.35 * s;
            x[3] = 0.6 * (w * s).sin();
            x[4] = 0.6 * (w * s - 1.2).sin();
            x
        })
        .collect()
}

#[test]
fn strided_poses_are_out_of_step_with_a_periodic_gait() {
    let model = SwimmerParams::default().model();
    let terrain = Terrain::flat();
    // At 0.35 m/s a 3 m swimmer's target spacing is about 1.3 s: a 1 s period would repeat
    // the same phase at every round interval of 1 or 2 s.
    for period in [1.0, 2.0, 1.05] {
        let xs = waving_swimmer(period, 0.05, 200);
        let k = pose_stride(&model, &Strip::new("train 0", &xs, &terrain), 0.05);
        let poses = 199 / k + 1;
        assert!((5..=15).contains(&poses), "period {period}: stride {k}, {poses} poses");
        let phase = (k as f64 * 0.05 / period).fract();
        let step = phase.min(1.0 - phase);
        assert!(step > 0.15, "period {period}: stride {k} repeats the phase (step {step})");
    }
    // Without a gait (a still robot) the interval is a round number of seconds.
    let still = vec![DVector::zeros(10); 200];
    let k = pose_stride(&model, &Strip::new("train 0", &still, &terrain), 0.05);
    assert_eq!(k, 20, "1 s: five poses or more over 9.95 s");
}

#[test]
fn names_and_warnings_are_escaped() {
    let task = common::walker_task(&[], 50);
    let demo = common::demo(&task, 0, 50);
    let terrain = Terrain::flat();
    let strip = Strip {
        warning: Some("rollout failed: x < 0 & y".into()),
        ..Strip::new("a <b> & c", &demo.x, &terrain)
    };
    let svg = filmstrip(task.model(), &[strip], &RenderOptions::default()).expect("still");
    assert_well_formed(&svg);
    assert!(svg.contains("a &lt;b&gt; &amp; c") && svg.contains("x &lt; 0 &amp; y"));
}
