//! [`RenderOptions`]: sizes, pose spacing and playback speed of the drawings.

use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};

/// Drawing options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderOptions {
    /// Largest output width, px; the scale shrinks below `scale` to fit. Default 1200.
    pub width: f64,
    /// Largest scale, px per metre. Default 120.
    pub scale: f64,
    /// Still: draw a pose every `stride` states. Default `None`: every k states, with k
    /// chosen so that successive poses are a readable distance apart (see
    /// `filmstrip::pose_stride`).
    pub stride: Option<usize>,
    /// Seconds per state: the task's dt. Time labels read t × dt and the animation plays in
    /// real time. Default 0.01.
    pub seconds_per_state: f64,
    /// Animation: use every `frame_stride`-th state as a key frame. Default 2.
    pub frame_stride: usize,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { width: 1200.0, scale: 120.0, stride: None, seconds_per_state: 0.01, frame_stride: 2 }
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
        if self.stride == Some(0) || self.frame_stride == 0 {
            return Err(invalid("render.stride/frame_stride", "must be at least 1"));
        }
        if !(self.seconds_per_state.is_finite() && self.seconds_per_state > 0.0) {
            return Err(invalid("render.seconds_per_state", "must be finite and > 0"));
        }
        Ok(())
    }
}
