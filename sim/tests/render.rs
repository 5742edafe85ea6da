//! Rendering: stills and animations of several overlaid rollouts are well-formed SVG with the
//! expected elements.

mod common;

use cgps_sim::render::{RenderOptions, svg_animated, svg_still};
use cgps_sim::{RobotDynamics, SwimmerParams, Terrain};
use nalgebra::DVector;

#[test]
fn walker_still_and_animation_show_links_ground_and_paths() {
    let task = common::walker_task(&[1], 200);
    let a = common::demo(&task, 0, 200);
    let b = common::demo(&task, 1, 200);
    let terrain = task.dynamics(cgps_core::Split::Train, 1).expect("dynamics").terrain().clone();
    let opts = RenderOptions { stride: 50, ..RenderOptions::default() };
    let still = svg_still(task.model(), &terrain, &[&a.x, &b.x], &opts).expect("still");
    assert!(still.starts_with("<svg") && still.trim_end().ends_with("</svg>"));
    assert_eq!(still.matches("<polyline").count(), 2, "one root path per rollout");
    assert_eq!(still.matches("<polygon").count(), 1, "the ground");
    // 7 links × (4 strided poses + the last) × 2 rollouts
    assert_eq!(still.matches("<line").count(), 7 * 5 * 2);
    let anim = svg_animated(task.model(), &terrain, &[&a.x, &b.x], &opts).expect("animation");
    assert_eq!(anim.matches("<animate ").count(), 7 * 4 * 2);
    assert_eq!(anim.matches("<line").count(), anim.matches("</line>").count());
}

#[test]
fn swimmer_render_has_no_ground() {
    let d = RobotDynamics::new(SwimmerParams::default().model(), Terrain::flat(), None, 0.05)
        .expect("swimmer");
    let xs = d.rollout(&DVector::zeros(10), &common::actions(2, 40, 2, 5.0)).expect("rollout");
    let svg = svg_still(d.model(), d.terrain(), &[&xs], &RenderOptions::default()).expect("still");
    assert_eq!(svg.matches("<polygon").count(), 0);
    assert!(svg.matches("<line").count() >= 3);
}
