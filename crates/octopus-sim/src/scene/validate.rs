//! Scene validation: every value a scene may hold is checked before an env is built from it, and
//! a refusal names the field and the value.

use crate::checks::{finite, finite2, interval, positive, Bounds};
use crate::error::SceneError;
use crate::math::{quad_area, v2};

use super::types::*;

/// Smallest compartment area (in absolute value) that is not considered degenerate.
const MIN_AREA: f64 = 1e-9;

impl Scene {
    /// Checks every constraint on the scene; the first violation is returned.
    pub fn validate(&self) -> Result<(), SceneError> {
        finite("divergence_bound", self.divergence_bound)?;
        positive("divergence_bound", self.divergence_bound)?;
        self.validate_constants()?;
        self.validate_integrator()?;
        self.validate_arm()?;
        self.validate_task()?;
        self.validate_randomization()?;
        self.validate_bounds()
    }

    fn validate_constants(&self) -> Result<(), SceneError> {
        let c = &self.constants;
        for (name, value) in c.entries() {
            finite(&format!("constants.{name}"), value)?;
        }
        for (name, value) in [
            ("fluid_friction", c.fluid_friction),
            ("friction_tangential", c.friction_tangential),
            ("friction_perpendicular", c.friction_perpendicular),
            ("pressure", c.pressure),
            ("muscle_active", c.muscle_active),
            ("muscle_passive", c.muscle_passive),
            ("repulsion_constant", c.repulsion_constant),
        ] {
            if value < 0.0 {
                return Err(SceneError::invalid(
                    format!("constants.{name}"),
                    value,
                    "must not be negative",
                ));
            }
        }
        positive("constants.repulsion_threshold", c.repulsion_threshold)
    }

    fn validate_integrator(&self) -> Result<(), SceneError> {
        let i = &self.integrator;
        finite("integrator.step", i.step)?;
        positive("integrator.step", i.step)?;
        if i.steps_per_action == 0 {
            return Err(SceneError::invalid(
                "integrator.steps_per_action",
                0,
                "must be at least 1",
            ));
        }
        for (name, tol) in [("integrator.rtol", i.rtol), ("integrator.atol", i.atol)] {
            if let Some(t) = tol {
                finite(name, t)?;
                positive(name, t)?;
            }
        }
        Ok(())
    }

    fn validate_arm(&self) -> Result<(), SceneError> {
        let pairs = &self.arm.pairs;
        if pairs.len() < 2 {
            return Err(SceneError::invalid(
                "arm.pairs",
                format!("{} node pairs", pairs.len()),
                "an arm needs at least 2 node pairs (1 compartment)",
            ));
        }
        for (j, pair) in pairs.iter().enumerate() {
            node(&format!("arm.pairs[{j}].upper"), &pair.upper)?;
            node(&format!("arm.pairs[{j}].lower"), &pair.lower)?;
            if pair.upper.position == pair.lower.position {
                return Err(SceneError::invalid(
                    format!("arm.pairs[{j}]"),
                    format!("{:?}", pair.upper.position),
                    "upper and lower nodes must not coincide",
                ));
            }
        }
        for c in 1..pairs.len() {
            let (a, b) = (&pairs[c - 1], &pairs[c]);
            for (side, p, q) in [
                ("upper", a.upper.position, b.upper.position),
                ("lower", a.lower.position, b.lower.position),
            ] {
                if p == q {
                    return Err(SceneError::invalid(
                        format!("arm.pairs[{c}].{side}.position"),
                        format!("{q:?}"),
                        format!("coincides with arm.pairs[{}].{side}", c - 1),
                    ));
                }
            }
            let area = quad_area(
                v2(a.upper.position),
                v2(b.upper.position),
                v2(b.lower.position),
                v2(a.lower.position),
            );
            if area.abs() < MIN_AREA {
                return Err(SceneError::invalid(
                    format!("arm compartment {c} (pairs {} and {c})", c - 1),
                    format!("area {area}"),
                    "compartment is degenerate (zero area)",
                ));
            }
        }
        Ok(())
    }

    fn validate_task(&self) -> Result<(), SceneError> {
        let limit = self.task.time_limit();
        if limit == 0 {
            return Err(SceneError::invalid(
                "task.time_limit",
                0,
                "must be at least 1",
            ));
        }
        finite("task.step_reward", self.task.step_reward())?;
        self.task.validate()
    }

    fn validate_randomization(&self) -> Result<(), SceneError> {
        let r = &self.randomize;
        if let Some(range) = r.base_angle {
            interval("randomize.base_angle", range)?;
        }
        for (name, b) in [
            ("food_offset", r.food_offset),
            ("target_offset", r.target_offset),
        ] {
            if let Some(b) = b {
                interval(&format!("randomize.{name}.x"), b.x)?;
                interval(&format!("randomize.{name}.y"), b.y)?;
            }
        }
        Ok(())
    }
}

impl Scene {
    /// The declared observation bounds (`±divergence_bound`, also the divergence test) must
    /// hold the initial state and every state the scene's randomisation can draw; targets are
    /// held to them too, as they may become part of the observation. A turning base is checked
    /// conservatively: a node keeps its distance to the base centre, so each coordinate stays
    /// within `|centre| + distance`.
    fn validate_bounds(&self) -> Result<(), SceneError> {
        let b = Bounds {
            bound: self.divergence_bound,
        };
        let pairs = &self.arm.pairs;
        let (upper, lower) = (v2(pairs[0].upper.position), v2(pairs[0].lower.position));
        // As `forces::base::Base::new` computes the initial base angle.
        let center = (upper + lower) * 0.5;
        let u = upper - center;
        let theta0 = u.y.atan2(u.x);
        let turn = self.randomize.base_angle.unwrap_or([0.0, 0.0]);
        for d in turn {
            b.holds(
                || format!("the base angle (with its random turn {d:?})"),
                theta0 + d,
            )?;
        }
        let turns = turn != [0.0, 0.0];
        for (j, pair) in pairs.iter().enumerate().skip(1) {
            for (side, n) in [("upper", &pair.upper), ("lower", &pair.lower)] {
                let at = format!("arm.pairs[{j}].{side}");
                for i in 0..2 {
                    b.holds(|| format!("{at}.position[{i}]"), n.position[i])?;
                    b.holds(|| format!("{at}.velocity[{i}]"), n.velocity[i])?;
                }
                if turns {
                    let reach = (v2(n.position) - center).norm();
                    for i in 0..2 {
                        b.holds(
                            || format!("{at}.position[{i}] turned about the base (at most)"),
                            center[i].abs() + reach,
                        )?;
                    }
                    b.holds(|| format!("{at}.speed"), v2(n.velocity).norm())?;
                }
            }
        }
        self.task.validate_bounds(&self.randomize, &b)
    }
}

fn node(at: &str, n: &Node) -> Result<(), SceneError> {
    finite(&format!("{at}.mass"), n.mass)?;
    positive(&format!("{at}.mass"), n.mass)?;
    finite2(&format!("{at}.position"), n.position)?;
    finite2(&format!("{at}.velocity"), n.velocity)
}
