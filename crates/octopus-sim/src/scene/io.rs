//! Reading and writing scenes as JSON and TOML, and constant overrides.

use std::collections::BTreeMap;

use crate::constants::Constants;
use crate::error::SceneError;

use super::types::Scene;

impl Scene {
    /// Parses and validates a JSON scene.
    pub fn from_json_str(s: &str) -> Result<Scene, SceneError> {
        let scene: Scene = serde_json::from_str(s).map_err(|e| SceneError::Parse {
            format: "json",
            message: e.to_string(),
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// Converts and validates a scene held as a JSON value (as it arrives inside a request).
    pub fn from_json_value(v: serde_json::Value) -> Result<Scene, SceneError> {
        let scene: Scene = serde_json::from_value(v).map_err(|e| SceneError::Parse {
            format: "json",
            message: e.to_string(),
        })?;
        scene.validate()?;
        Ok(scene)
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
}

fn known_constants() -> String {
    Constants::default()
        .entries()
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}
