//! Scene validation: every value a scene may hold is checked before an env is built from it, and
//! a refusal names the field and the value.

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
        match &self.task {
            TaskSpec::Food(f) => {
                if f.food.is_empty() {
                    return Err(SceneError::invalid(
                        "task.food",
                        "[]",
                        "a food task needs at least one piece of food",
                    ));
                }
                finite2("task.mouth.center", f.mouth.center)?;
                finite2("task.mouth.radii", f.mouth.radii)?;
                for (i, r) in f.mouth.radii.iter().enumerate() {
                    positive(&format!("task.mouth.radii[{i}]"), *r)?;
                }
                for (k, food) in f.food.iter().enumerate() {
                    let at = format!("task.food[{k}]");
                    finite(&format!("{at}.mass"), food.mass)?;
                    positive(&format!("{at}.mass"), food.mass)?;
                    finite2(&format!("{at}.position"), food.position)?;
                    finite2(&format!("{at}.velocity"), food.velocity)?;
                    finite(&format!("{at}.reward"), food.reward)?;
                }
                Ok(())
            }
            TaskSpec::Target(t) => objective("task.objective", &t.objective),
        }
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

/// Which values of a scene reach the observation, for [`Scene::validate_bounds`].
struct Bounds {
    bound: f64,
}

impl Bounds {
    /// Refuses the bound if `value` (of `what`) lies outside `[-bound, bound]`.
    fn holds(&self, what: impl FnOnce() -> String, value: f64) -> Result<(), SceneError> {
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
    fn holds_box(&self, what: &str, p: [f64; 2], b: Option<OffsetBox>) -> Result<(), SceneError> {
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
        match &self.task {
            TaskSpec::Food(f) => {
                for (k, food) in f.food.iter().enumerate() {
                    let at = format!("task.food[{k}]");
                    b.holds_box(
                        &format!("{at}.position"),
                        food.position,
                        self.randomize.food_offset,
                    )?;
                    for i in 0..2 {
                        b.holds(|| format!("{at}.velocity[{i}]"), food.velocity[i])?;
                    }
                }
            }
            TaskSpec::Target(t) => {
                let mut targets = Vec::new();
                target_positions("task.objective", &t.objective, &mut targets);
                for (at, p) in targets {
                    b.holds_box(&format!("{at}.position"), p, self.randomize.target_offset)?;
                }
            }
        }
        Ok(())
    }
}

/// Every target of an objective tree with its path.
fn target_positions(at: &str, o: &Objective, out: &mut Vec<(String, [f64; 2])>) {
    match o {
        Objective::Target(t) => out.push((format!("{at}.target"), t.position)),
        Objective::Sequence(children) | Objective::Choice(children) => {
            let kind = if matches!(o, Objective::Sequence(_)) {
                "sequence"
            } else {
                "choice"
            };
            for (i, ch) in children.iter().enumerate() {
                target_positions(&format!("{at}.{kind}[{i}]"), ch, out);
            }
        }
    }
}

fn objective(at: &str, o: &Objective) -> Result<(), SceneError> {
    match o {
        Objective::Target(t) => {
            finite2(&format!("{at}.target.position"), t.position)?;
            finite(&format!("{at}.target.reward"), t.reward)
        }
        Objective::Sequence(children) | Objective::Choice(children) => {
            let kind = if matches!(o, Objective::Sequence(_)) {
                "sequence"
            } else {
                "choice"
            };
            if children.is_empty() {
                return Err(SceneError::invalid(
                    format!("{at}.{kind}"),
                    "[]",
                    "needs at least one objective (a target task needs targets)",
                ));
            }
            for (i, ch) in children.iter().enumerate() {
                objective(&format!("{at}.{kind}[{i}]"), ch)?;
            }
            Ok(())
        }
    }
}

fn node(at: &str, n: &Node) -> Result<(), SceneError> {
    finite(&format!("{at}.mass"), n.mass)?;
    positive(&format!("{at}.mass"), n.mass)?;
    finite2(&format!("{at}.position"), n.position)?;
    finite2(&format!("{at}.velocity"), n.velocity)
}

fn finite(field: &str, value: f64) -> Result<(), SceneError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SceneError::invalid(field, value, "must be a finite number"))
    }
}

fn finite2(field: &str, value: [f64; 2]) -> Result<(), SceneError> {
    finite(&format!("{field}[0]"), value[0])?;
    finite(&format!("{field}[1]"), value[1])
}

fn positive(field: &str, value: f64) -> Result<(), SceneError> {
    if value > 0.0 {
        Ok(())
    } else {
        Err(SceneError::invalid(field, value, "must be positive"))
    }
}

fn interval(field: &str, range: [f64; 2]) -> Result<(), SceneError> {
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
