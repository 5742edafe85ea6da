//! Rendering of rollouts: SVG stills and SMIL-animated SVGs.
//!
//! | file | what |
//! |---|---|
//! | `svg.rs` | [`svg_still`], [`svg_animated`] and their [`RenderOptions`] |

mod svg;

pub use svg::{RenderOptions, svg_animated, svg_still};
