//! What a scene randomises at every reset. Its own module, below both the scene and the
//! tasks, since each task draws its part of it.

use serde::{Deserialize, Serialize};

/// Randomisation applied at every reset, drawn from the episode's seeded generator.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    /// Uniform range `[lo, hi]` (radians) added to the base angle; the whole arm turns rigidly
    /// about the base centre.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_angle: Option<[f64; 2]>,
    /// Uniform offset box added to each food position independently.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub food_offset: Option<OffsetBox>,
    /// Uniform offset box added to each target position independently.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_offset: Option<OffsetBox>,
}

impl Randomization {
    /// True when nothing is randomised.
    pub fn is_none(&self) -> bool {
        *self == Randomization::default()
    }
}

/// Uniform ranges for an x and a y offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffsetBox {
    /// `[lo, hi]` of the x offset.
    pub x: [f64; 2],
    /// `[lo, hi]` of the y offset.
    pub y: [f64; 2],
}
