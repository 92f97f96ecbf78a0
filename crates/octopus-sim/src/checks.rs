//! Small checks of scene values, shared by the scene's own validation and each task's: a
//! refusal names the field and the value.

use crate::error::SceneError;
use crate::randomization::OffsetBox;

/// Refuses a non-finite `value`.
pub(crate) fn finite(field: &str, value: f64) -> Result<(), SceneError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SceneError::invalid(field, value, "must be a finite number"))
    }
}

/// Refuses a point with a non-finite coordinate.
pub(crate) fn finite2(field: &str, value: [f64; 2]) -> Result<(), SceneError> {
    finite(&format!("{field}[0]"), value[0])?;
    finite(&format!("{field}[1]"), value[1])
}

/// Refuses a value that is not strictly positive (NaN included).
pub(crate) fn positive(field: &str, value: f64) -> Result<(), SceneError> {
    if value > 0.0 {
        Ok(())
    } else {
        Err(SceneError::invalid(field, value, "must be positive"))
    }
}

/// Refuses a range `[lo, hi]` that is not finite or has `lo > hi`.
pub(crate) fn interval(field: &str, range: [f64; 2]) -> Result<(), SceneError> {
    finite2(field, range)?;
    if range[0] > range[1] {
        return Err(SceneError::invalid(
            field,
            format!("{range:?}"),
            "lower bound exceeds upper bound",
        ));
    }
    Ok(())
}

/// The observation bounds `[-bound, bound]` (a scene's `divergence_bound`), which must hold
/// every value a reset can put on the wire.
pub struct Bounds {
    /// The bound.
    pub bound: f64,
}

impl Bounds {
    /// Refuses the bound if `value` (of `what`) lies outside `[-bound, bound]`.
    pub fn holds(&self, what: impl FnOnce() -> String, value: f64) -> Result<(), SceneError> {
        if value.abs() <= self.bound {
            return Ok(());
        }
        Err(SceneError::invalid(
            "divergence_bound",
            format!("{:?}", self.bound),
            format!(
                "the observation bounds [-bound, bound] must hold every value a reset puts on \
                 the wire, but {} is {value:?}",
                what()
            ),
        ))
    }

    /// Both coordinates of `p + [lo, hi]` per axis (the extremes of a uniform offset).
    pub fn holds_box(
        &self,
        what: &str,
        p: [f64; 2],
        b: Option<OffsetBox>,
    ) -> Result<(), SceneError> {
        let b = b.unwrap_or(OffsetBox {
            x: [0.0, 0.0],
            y: [0.0, 0.0],
        });
        for (i, range) in [b.x, b.y].into_iter().enumerate() {
            for d in range {
                self.holds(
                    || format!("{what}[{i}] (with its random offset {d:?})"),
                    p[i] + d,
                )?;
            }
        }
        Ok(())
    }
}
