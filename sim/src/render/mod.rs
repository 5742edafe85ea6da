//! Rendering of rollouts as SVG: a filmstrip still and a SMIL animation, one row per
//! condition, with the ground (or, in a fluid, a reference line), distance marks from the
//! start, a scale bar, each row's name, cost and speed, and the push where there is one.
//!
//! | file | what |
//! |---|---|
//! | `strip.rs` | [`Strip`]: one row's rollout, ground, push and labels; the input checks |
//! | `options.rs` | [`RenderOptions`]: sizes, pose spacing, seconds per state |
//! | `filmstrip.rs` | [`filmstrip`] (and [`svg_still`]): poses every k states, fading, timed |
//! | `animation.rs` | [`filmstrip_animated`] (and [`svg_animated`]): real-time loop, clock |
//! | `policy.rs` | [`render_policy`]: a policy's mean rollouts on a task, still and animated |
//! | `spacing.rs` | [`pose_stride`]: how many states apart the still's poses are |
//! | `layout.rs` | the page: one scale and x range for every row, rows stacked |
//! | `scenery.rs` | ground, reference line, distance marks, row labels, header, scale bar |
//! | `body.rs` | the robot's links and the push arrow |
//! | `svg.rs` | the SVG writer |
//! | `units.rs` | round steps and the text of times, distances and costs |

mod animation;
mod body;
mod filmstrip;
mod layout;
mod options;
mod policy;
mod scenery;
mod spacing;
mod strip;
mod svg;
mod units;

pub use animation::{filmstrip_animated, svg_animated};
pub use filmstrip::{filmstrip, svg_still};
pub use options::RenderOptions;
pub use policy::{SplitRender, render_policy};
pub use spacing::pose_stride;
pub use strip::Strip;
