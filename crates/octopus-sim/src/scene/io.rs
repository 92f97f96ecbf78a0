//! Reading and writing scenes as JSON and TOML (and choosing the reader of a file by its
//! format), and constant overrides.

use std::collections::BTreeMap;
use std::path::Path;

use crate::constants::Constants;
use crate::error::SceneError;

use super::types::Scene;

/// The format of a scene file, told by its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SceneFormat {
    /// `.toml`: the scene type as TOML (`crates/octopus-sim/scenes/*.toml`).
    Toml,
    /// `.json`: the scene type as JSON, the inline scene of protocol v1.
    Json,
    /// `.xml`: the 2006 program's configuration format (`config.xsd`).
    Xml,
}

impl SceneFormat {
    /// Every format, in the order their extensions are listed in messages.
    pub const ALL: [SceneFormat; 3] = [SceneFormat::Toml, SceneFormat::Json, SceneFormat::Xml];

    /// The format of `path` by its extension (case-insensitive), if it names one.
    pub fn from_path(path: &Path) -> Option<SceneFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        SceneFormat::ALL.into_iter().find(|f| f.extension() == ext)
    }

    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            SceneFormat::Toml => "toml",
            SceneFormat::Json => "json",
            SceneFormat::Xml => "xml",
        }
    }
}

impl Scene {
    /// Parses and validates a scene written in `format`. A 2006 XML file gives the
    /// `described` variant (see [`SceneCatalogue`](super::SceneCatalogue) for the rule); TOML and JSON keep the
    /// variant they state.
    pub fn from_text(text: &str, format: SceneFormat) -> Result<Scene, SceneError> {
        match format {
            SceneFormat::Toml => Scene::from_toml_str(text),
            SceneFormat::Json => Scene::from_json_str(text),
            SceneFormat::Xml => Scene::from_xml_str(text),
        }
    }
}

impl Scene {
    /// Parses and validates a JSON scene, read as an inline scene is (see
    /// [`from_json_value`](Self::from_json_value)).
    pub fn from_json_str(s: &str) -> Result<Scene, SceneError> {
        let scene: Scene = match serde_json::from_str(s) {
            Ok(scene) => scene,
            // NOTE: parsed directly first so that errors keep serde's line and column; only a
            // text that fails is read again with its nulls dropped.
            Err(e) => serde_json::from_str::<serde_json::Value>(s)
                .ok()
                .and_then(|v| serde_json::from_value(normalized(v)).ok())
                .ok_or_else(|| SceneError::Parse {
                    format: "json",
                    message: e.to_string(),
                })?,
        };
        scene.validate()?;
        Ok(scene)
    }

    /// Converts and validates a scene held as a JSON value (as it arrives inside a request).
    ///
    /// Read as JSON Schema reads JSON (PROTOCOL.md section 3.4), at any depth: a member whose
    /// value is `null` counts as absent, so `"variant": null` gives the default and `"name":
    /// null` is a missing field (a `null` inside an array stays, and is refused); and a number
    /// with an integral value is an integer however it is written, so `"time_limit": 1000.0`
    /// is 1000.
    pub fn from_json_value(v: serde_json::Value) -> Result<Scene, SceneError> {
        let scene: Scene =
            serde_json::from_value(Scene::normalize_json(v)).map_err(|e| SceneError::Parse {
                format: "json",
                message: e.to_string(),
            })?;
        scene.validate()?;
        Ok(scene)
    }

    /// `v` as [`from_json_value`](Self::from_json_value) reads it: object members that are
    /// `null` removed and integral floats written as integers, at any depth. For a caller that
    /// reads the scene with its own deserializer (the server's strict one) but must agree with
    /// this crate on what `null` and `1000.0` mean.
    pub fn normalize_json(v: serde_json::Value) -> serde_json::Value {
        normalized(v)
    }

    /// Parses and validates a TOML scene.
    pub fn from_toml_str(s: &str) -> Result<Scene, SceneError> {
        let scene: Scene = toml::from_str(s).map_err(|e| SceneError::Parse {
            format: "toml",
            message: e.to_string(),
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// The scene as pretty-printed JSON.
    pub fn to_json_string(&self) -> String {
        // NOTE: serializing plain data with string keys cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The scene as TOML.
    pub fn to_toml_string(&self) -> Result<String, SceneError> {
        toml::to_string(self).map_err(|e| SceneError::Write {
            format: "toml",
            message: e.to_string(),
        })
    }

    /// Sets constants by name (`{"pressure": 12.0}`) and revalidates. On error the scene is
    /// unchanged.
    pub fn apply_overrides(&mut self, overrides: &BTreeMap<String, f64>) -> Result<(), SceneError> {
        let mut constants = self.constants;
        for (name, value) in overrides {
            let slot = constants
                .get_mut(name)
                .ok_or_else(|| SceneError::UnknownConstant {
                    name: name.clone(),
                    known: known_constants(),
                })?;
            *slot = *value;
        }
        let mut candidate = self.clone();
        candidate.constants = constants;
        candidate.validate()?;
        *self = candidate;
        Ok(())
    }

    /// Integrates with the named `schedule` over the same action duration
    /// ([`Schedule::applied_to`](super::Schedule::applied_to)) and revalidates. On error the
    /// scene is unchanged.
    pub fn apply_schedule(&mut self, schedule: super::Schedule) -> Result<(), SceneError> {
        let mut candidate = self.clone();
        candidate.integrator = schedule.applied_to(&self.integrator);
        candidate.validate()?;
        *self = candidate;
        Ok(())
    }
}

fn known_constants() -> String {
    Constants::default()
        .entries()
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

/// `v` with every object member whose value is `null` removed and every float with an
/// integral value written as an integer, at any depth (see [`Scene::from_json_value`]).
fn normalized(v: serde_json::Value) -> serde_json::Value {
    use serde_json::{Number, Value};
    match v {
        Value::Object(map) => Value::Object(
            map.into_iter()
                .filter(|(_, v)| !v.is_null())
                .map(|(k, v)| (k, normalized(v)))
                .collect(),
        ),
        Value::Array(items) => Value::Array(items.into_iter().map(normalized).collect()),
        Value::Number(n) if n.is_f64() => {
            let f = n.as_f64().unwrap_or(f64::NAN);
            // NOTE: the integer reads back as exactly this float in a float field; -0.0 stays
            // a float so that its sign survives.
            let integral = f.fract() == 0.0 && !(f == 0.0 && f.is_sign_negative());
            let as_int = if !integral {
                None
            } else if (0.0..18_446_744_073_709_551_616.0).contains(&f) {
                Some(Number::from(f as u64))
            } else if (-9_223_372_036_854_775_808.0..0.0).contains(&f) {
                Some(Number::from(f as i64))
            } else {
                None
            };
            Value::Number(as_int.unwrap_or(n))
        }
        other => other,
    }
}
