//! The catalogue of built-in scenes.
//!
//! `food` and `target` are the arms and tasks of the 2006 files `settings.xml` and
//! `target-example.xml`, kept here as TOML; the `legacy-` twins are the same scenes under the
//! legacy model. Names of the form `arm-N` give a generated arm of N compartments
//! ([`ArmGenerator::with_compartments`]).

use crate::error::SceneError;
use crate::laws::Variant;

use super::generate::ArmGenerator;
use super::types::Scene;

/// Names of the built-in scenes (besides the generated `arm-N` family).
pub const BUILTIN_SCENES: &[&str] = &["food", "target", "legacy-food", "legacy-target"];

/// The scene a server uses when none is named.
pub const DEFAULT_SCENE: &str = "food";

/// Largest `N` accepted in a generated `arm-N` name.
pub const MAX_GENERATED_COMPARTMENTS: usize = 100_000;

const FOOD_TOML: &str = include_str!("../../scenes/food.toml");
const TARGET_TOML: &str = include_str!("../../scenes/target.toml");

impl Scene {
    /// The built-in scene called `name` (see [`BUILTIN_SCENES`]; also `arm-N`).
    pub fn builtin(name: &str) -> Result<Scene, SceneError> {
        let (text, variant) = match name {
            "food" => (FOOD_TOML, Variant::Described),
            "target" => (TARGET_TOML, Variant::Described),
            "legacy-food" => (FOOD_TOML, Variant::Legacy),
            "legacy-target" => (TARGET_TOML, Variant::Legacy),
            _ => return generated(name),
        };
        let mut scene = Scene::from_toml_str(text)?;
        scene.variant = variant;
        scene.name = name.to_string();
        Ok(scene)
    }
}

fn generated(name: &str) -> Result<Scene, SceneError> {
    let unknown = || SceneError::UnknownBuiltin {
        name: name.to_string(),
        known: format!("{}, arm-N (N compartments)", BUILTIN_SCENES.join(", ")),
    };
    let n = generated_size(name).ok_or_else(unknown)?;
    if n == 0 || n > MAX_GENERATED_COMPARTMENTS {
        return Err(unknown());
    }
    Ok(ArmGenerator::with_compartments(n).scene())
}

/// `N` of a name of the form `arm-N` (decimal digits only), saturating, or `None`.
pub fn generated_size(name: &str) -> Option<usize> {
    let digits = name
        .strip_prefix("arm-")
        .filter(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))?;
    Some(digits.parse::<usize>().unwrap_or(usize::MAX))
}
