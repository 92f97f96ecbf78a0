//! Named integration schedules: a method and a number of steps per action that the accuracy
//! bench (`octopus bench accuracy`, BENCHMARKS.md "Run time against error") measured, offered by name
//! so that nobody has to copy a step length such as `1/15` by hand.
//!
//! A schedule never changes a scene's default: a scene integrates as its `integrator` table
//! says unless a schedule is asked for (`make`'s `schedule`, PROTOCOL.md 4.2). Users compare
//! trajectories against the 2006 setting, so a cheaper schedule is a choice, not a silent
//! change.

use super::types::{IntegratorKind, IntegratorSpec};
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};

/// A named method and steps per action; applied to a scene it keeps the scene's action
/// duration (`step = duration / steps`), so rewards, time limits and what an action means
/// stay the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Schedule {
    /// The 2006 setting and every built-in scene's default: RK4, 25 steps per action
    /// (100 force evaluations).
    #[serde(rename = "rk4_25")]
    Rk4x25,
    /// Symplectic Euler, 75 steps per action (75 force evaluations, 0.80× the instructions
    /// of the default). On the legacy scenes it is as accurate as the default over the
    /// bench's six action sequences, mean and worst (about a third of the default's mean
    /// error); on the described scenes its mean error is 1.6–3.5 % larger than the
    /// default's, so it is offered for the legacy model.
    #[serde(rename = "symplectic_euler_75")]
    SymplecticEuler75,
}

impl Schedule {
    /// Every schedule, in declaration order.
    pub const ALL: [Schedule; 2] = [Schedule::Rk4x25, Schedule::SymplecticEuler75];

    /// The name used on the wire and in the docs.
    pub fn name(self) -> &'static str {
        match self {
            Schedule::Rk4x25 => "rk4_25",
            Schedule::SymplecticEuler75 => "symplectic_euler_75",
        }
    }

    /// Every schedule's name, comma-separated, for messages that list the known ones.
    pub fn names() -> String {
        Schedule::ALL.map(Schedule::name).join(", ")
    }

    /// Its method.
    pub fn method(self) -> IntegratorKind {
        match self {
            Schedule::Rk4x25 => IntegratorKind::Rk4,
            Schedule::SymplecticEuler75 => IntegratorKind::SymplecticEuler,
        }
    }

    /// Its steps per action.
    pub fn steps_per_action(self) -> u32 {
        match self {
            Schedule::Rk4x25 => 25,
            Schedule::SymplecticEuler75 => 75,
        }
    }

    /// `spec` integrating with this schedule over the same action duration. Tolerances
    /// (which fixed-step methods ignore) are dropped.
    pub fn applied_to(self, spec: &IntegratorSpec) -> IntegratorSpec {
        let steps = self.steps_per_action();
        IntegratorSpec {
            method: self.method(),
            // NOTE: the same expression as the bench's sweep (`duration / n`), so that its
            // figures are of exactly these steps: for 5 time units, 5 / 75 (≈ 1/15) and 0.2.
            step: spec.action_duration() / f64::from(steps),
            steps_per_action: steps,
            rtol: None,
            atol: None,
        }
    }
}

/// Reads a scene's `integrator`: its table, or a schedule's name (`integrator =
/// "symplectic_euler_75"` in a scene file), which means that schedule over the default action
/// duration (0.2 × 25 = 5 time units), as [`Schedule::applied_to`] the default table gives it.
///
/// A scene always writes the table back, so the name is a way to write a scene, not a second
/// form that readers of a written scene must know.
pub(super) fn integrator_table_or_schedule<'de, D: Deserializer<'de>>(
    d: D,
) -> Result<IntegratorSpec, D::Error> {
    struct TableOrName;
    impl<'de> Visitor<'de> for TableOrName {
        type Value = IntegratorSpec;

        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(
                f,
                "an integrator table or a schedule name ({})",
                Schedule::names()
            )
        }

        fn visit_str<E: de::Error>(self, name: &str) -> Result<IntegratorSpec, E> {
            // NOTE: serde's own enum reading, so an unknown name is refused with the known
            // ones listed, as `make`'s `schedule` refuses it.
            let schedule = Schedule::deserialize(de::value::StrDeserializer::<E>::new(name))?;
            Ok(schedule.applied_to(&IntegratorSpec::default()))
        }

        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<IntegratorSpec, A::Error> {
            IntegratorSpec::deserialize(de::value::MapAccessDeserializer::new(map))
        }
    }
    d.deserialize_any(TableOrName)
}

impl std::fmt::Display for Schedule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_2006_schedule_is_every_builtin_default() {
        let default = IntegratorSpec::default();
        assert_eq!(Schedule::Rk4x25.applied_to(&default), default);
    }

    #[test]
    fn a_schedule_keeps_the_action_duration() {
        for duration_steps in [(0.2, 25), (0.1, 30), (0.01, 7)] {
            let spec = IntegratorSpec {
                method: IntegratorKind::Dopri5,
                step: duration_steps.0,
                steps_per_action: duration_steps.1,
                rtol: Some(1e-8),
                atol: Some(1e-11),
            };
            for s in Schedule::ALL {
                let applied = s.applied_to(&spec);
                assert_eq!(applied.method, s.method());
                assert_eq!(applied.steps_per_action, s.steps_per_action());
                assert!(
                    (applied.action_duration() - spec.action_duration()).abs()
                        <= 1e-12 * spec.action_duration(),
                    "{s}: {} against {}",
                    applied.action_duration(),
                    spec.action_duration()
                );
                assert_eq!((applied.rtol, applied.atol), (None, None));
            }
        }
        let se = Schedule::SymplecticEuler75.applied_to(&IntegratorSpec::default());
        assert_eq!(
            se.step,
            5.0 / 75.0,
            "the bench's step for 75 steps of 5 time units"
        );
    }

    #[test]
    fn names_read_back_and_are_the_wire_names() {
        for s in Schedule::ALL {
            let wire = serde_json::to_string(&s).unwrap();
            assert_eq!(wire, format!("\"{}\"", s.name()));
            assert_eq!(serde_json::from_str::<Schedule>(&wire).unwrap(), s);
        }
        assert!(serde_json::from_str::<Schedule>("\"symplectic_euler\"").is_err());
    }

    #[test]
    fn a_scene_file_may_name_its_schedule_instead_of_writing_the_table() {
        let mut table = crate::Scene::builtin("legacy-food").unwrap();
        table.integrator = Schedule::SymplecticEuler75.applied_to(&table.integrator);
        let mut json: serde_json::Value = serde_json::from_str(&table.to_json_string()).unwrap();
        let mut without = json.clone();
        without.as_object_mut().unwrap().remove("integrator");
        // NOTE: first, since a bare key after a table header would belong to that table.
        let named = format!(
            "integrator = \"symplectic_euler_75\"\n{}",
            toml::to_string(&without).unwrap()
        );
        assert_eq!(
            crate::Scene::from_toml_str(&named).unwrap(),
            table,
            "{named}"
        );

        json["integrator"] = "symplectic_euler_75".into();
        assert_eq!(crate::Scene::from_json_value(json.clone()).unwrap(), table);
        json["integrator"] = "rk4_25".into();
        let default = crate::Scene::from_json_value(json.clone()).unwrap();
        assert_eq!(default.integrator, IntegratorSpec::default());
        json["integrator"] = serde_json::Value::Null;
        let null = crate::Scene::from_json_value(json.clone()).unwrap();
        assert_eq!(
            null.integrator,
            IntegratorSpec::default(),
            "null means absent, as elsewhere"
        );

        for (bad, says) in [
            (serde_json::json!("symplectic_euler"), "rk4_25"),
            (serde_json::json!(75), "a schedule name"),
            (serde_json::json!([1, 2]), "an integrator table"),
        ] {
            json["integrator"] = bad.clone();
            let err = crate::Scene::from_json_value(json.clone())
                .unwrap_err()
                .to_string();
            assert!(err.contains(says), "{bad}: {err}");
        }
        json["integrator"] = serde_json::json!({"method": "rk4", "stpe": 0.1});
        let err = crate::Scene::from_json_value(json).unwrap_err().to_string();
        assert!(err.contains("stpe"), "a table's own errors survive: {err}");
    }
}
