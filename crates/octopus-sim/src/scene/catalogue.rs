//! The scene catalogue: every name a scene can be made by, in one place.
//!
//! A catalogue answers for the built-in scenes ([`BUILTIN_SCENES`]), the generated `arm-N`
//! family, and scenes an operator registered from files (TOML, JSON or the 2006 XML format).
//! It does no I/O: the caller reads a file and hands over its path (for the name and for
//! messages) and its text.
//!
//! # Names of file scenes
//! A file is registered under its file stem (`scenes/reach-3.xml` is `reach-3`), and the
//! scene's `name` becomes that stem, so a client's `make` and the spec it gets back agree.
//! A stem must be 1 to [`MAX_SCENE_NAME_BYTES`] bytes of `[A-Za-z0-9._-]` starting with a
//! letter or digit, and may not be taken already: a built-in name, an `arm-N` name or another
//! file's name is refused with both origins named, so a directory never shadows a built-in
//! silently.
//!
//! # The variant of a 2006 XML file
//! A TOML or JSON file says its own `variant` (default `described`). A 2006 XML file has no
//! such field: it was written for the 2006 program. It is registered twice, exactly like the
//! built-ins it resembles (`food` is `settings.xml`): `NAME` under the `described` model and
//! `legacy-NAME` under the `legacy` model, which is what the 2006 program computed from that
//! file. `NAME` is `described` because every name on a server means the same physics, the
//! project's default model, and the 2006 reading is one prefix away;
//! [`SceneCatalogue::legacy_name`] says which name a 2006 agent's port should use.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::{CatalogueError, SceneError};
use crate::laws::Variant;

use super::builtin::{generated_size, BUILTIN_SCENES, MAX_GENERATED_COMPARTMENTS};
use super::io::SceneFormat;
use super::types::Scene;

/// Longest name of a file scene, in bytes (the stem of its file, plus `legacy-` for the twin
/// of an XML file).
pub const MAX_SCENE_NAME_BYTES: usize = 128;

/// The prefix of the legacy twin of a 2006 XML file's scene (and of the legacy built-ins).
pub const LEGACY_PREFIX: &str = "legacy-";

/// Where a scene of the catalogue comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SceneOrigin {
    /// Built into the simulation.
    Builtin,
    /// Registered from this file (the path as the operator gave it).
    File {
        /// The file's path.
        path: String,
        /// Its format.
        format: SceneFormat,
    },
}

impl std::fmt::Display for SceneOrigin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SceneOrigin::Builtin => f.write_str("built-in"),
            SceneOrigin::File { path, .. } => f.write_str(path),
        }
    }
}

/// One named scene of a catalogue.
#[derive(Debug, Clone, PartialEq)]
pub struct CatalogueEntry {
    /// The name clients make it by.
    pub name: String,
    /// Where it comes from.
    pub origin: SceneOrigin,
    /// The scene, validated, its `name` equal to the entry's.
    pub scene: Scene,
}

/// The scenes a server (or the CLI) can make by name: built-ins, `arm-N`, and registered files.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SceneCatalogue {
    /// Registered file scenes by name.
    files: BTreeMap<String, CatalogueEntry>,
    /// For each registered file, the name its scene goes by on a 2006 agent's port.
    legacy_names: BTreeMap<String, String>,
}

// NOTE: every scene in a catalogue passed `Scene::validate`, which refuses non-finite numbers,
// so `PartialEq` on them is reflexive and a full equivalence.
impl Eq for SceneCatalogue {}

impl SceneCatalogue {
    /// A catalogue of the built-in scenes and `arm-N` only.
    pub fn new() -> SceneCatalogue {
        SceneCatalogue::default()
    }

    /// Parses the text of the scene file at `path` (format by extension) and registers it
    /// (see the [module docs](self) for names and variants). Returns the names registered:
    /// one for TOML and JSON, `NAME` and `legacy-NAME` for XML. Nothing is registered on error.
    pub fn add_file(&mut self, path: &Path, text: &str) -> Result<Vec<String>, CatalogueError> {
        let origin = path.display().to_string();
        let format = SceneFormat::from_path(path).ok_or_else(|| CatalogueError::UnknownFormat {
            origin: origin.clone(),
        })?;
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_string();
        let scene = Scene::from_text(text, format).map_err(|error| CatalogueError::File {
            origin: origin.clone(),
            error,
        })?;
        let origin = SceneOrigin::File {
            path: origin,
            format,
        };
        let mut entries = vec![(stem.clone(), scene.clone())];
        if format == SceneFormat::Xml {
            let mut legacy = scene;
            legacy.variant = Variant::Legacy;
            entries.push((format!("{LEGACY_PREFIX}{stem}"), legacy));
        }
        for (name, _) in &entries {
            self.check_free(name, &origin)?;
        }
        let names: Vec<String> = entries.iter().map(|(n, _)| n.clone()).collect();
        let legacy_name = names.last().cloned().unwrap_or_default();
        for (name, mut scene) in entries {
            scene.name = name.clone();
            self.legacy_names.insert(name.clone(), legacy_name.clone());
            let entry = CatalogueEntry {
                name: name.clone(),
                origin: origin.clone(),
                scene,
            };
            self.files.insert(name, entry);
        }
        Ok(names)
    }

    /// Refuses a name that is malformed or already means something.
    fn check_free(&self, name: &str, origin: &SceneOrigin) -> Result<(), CatalogueError> {
        let bad = |reason: &str| CatalogueError::BadName {
            origin: origin.to_string(),
            name: name.to_string(),
            reason: reason.to_string(),
        };
        let first = name.bytes().next();
        if !first.is_some_and(|b| b.is_ascii_alphanumeric()) {
            return Err(bad("a scene name starts with a letter or a digit"));
        }
        if !name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
        {
            return Err(bad(
                "a scene name has only ASCII letters, digits, '.', '_' and '-'",
            ));
        }
        if name.len() > MAX_SCENE_NAME_BYTES {
            return Err(bad(&format!(
                "a scene name has at most {MAX_SCENE_NAME_BYTES} bytes"
            )));
        }
        let taken_by = if BUILTIN_SCENES.contains(&name) || generated_size(name).is_some() {
            Some(SceneOrigin::Builtin.to_string())
        } else {
            self.files.get(name).map(|e| e.origin.to_string())
        };
        match taken_by {
            Some(first) => Err(CatalogueError::Duplicate {
                name: name.to_string(),
                first,
                second: origin.to_string(),
            }),
            None => Ok(()),
        }
    }

    /// The scene called `name`: a registered file, a built-in or `arm-N`.
    pub fn get(&self, name: &str) -> Result<Scene, SceneError> {
        if let Some(entry) = self.files.get(name) {
            return Ok(entry.scene.clone());
        }
        Scene::builtin(name).map_err(|e| match e {
            SceneError::UnknownBuiltin { name, .. } => SceneError::UnknownScene {
                name,
                known: self.known(),
            },
            other => other,
        })
    }

    /// True when [`get`](Self::get) finds `name` (without building a generated arm).
    pub fn contains(&self, name: &str) -> bool {
        self.files.contains_key(name)
            || BUILTIN_SCENES.contains(&name)
            || generated_size(name).is_some_and(|n| (1..=MAX_GENERATED_COMPARTMENTS).contains(&n))
    }

    /// The name a 2006 agent's port should use for `name`: the `legacy-` twin of a 2006 XML
    /// file's scene, or `name` itself for everything else.
    pub fn legacy_name<'a>(&'a self, name: &'a str) -> &'a str {
        self.legacy_names
            .get(name)
            .map(String::as_str)
            .unwrap_or(name)
    }

    /// Every name except the generated `arm-N` family: the built-ins, then the files in name
    /// order.
    pub fn names(&self) -> Vec<String> {
        BUILTIN_SCENES
            .iter()
            .map(|s| s.to_string())
            .chain(self.files.keys().cloned())
            .collect()
    }

    /// The registered file scenes, in name order.
    pub fn files(&self) -> impl Iterator<Item = &CatalogueEntry> {
        self.files.values()
    }

    /// The known names for an error message, `arm-N` included.
    pub fn known(&self) -> String {
        let mut names = self.names();
        names.push("arm-N (N compartments)".to_string());
        names.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toml_of(name: &str) -> String {
        Scene::builtin(name).unwrap().to_toml_string().unwrap()
    }

    #[test]
    fn a_toml_file_is_registered_under_its_stem() {
        let mut c = SceneCatalogue::new();
        let names = c
            .add_file(Path::new("dir/reach.toml"), &toml_of("target"))
            .unwrap();
        assert_eq!(names, ["reach"]);
        let scene = c.get("reach").unwrap();
        assert_eq!(scene.name, "reach");
        let mut expected = Scene::builtin("target").unwrap();
        expected.name = "reach".into();
        assert_eq!(scene, expected);
        assert!(c.contains("reach") && c.contains("food") && c.contains("arm-3"));
        assert!(!c.contains("arm-0") && !c.contains("kraken"));
        assert_eq!(c.legacy_name("reach"), "reach");
        assert_eq!(c.names().last().map(String::as_str), Some("reach"));
    }

    #[test]
    fn names_already_taken_are_refused_with_both_origins() {
        let mut c = SceneCatalogue::new();
        for taken in ["food.toml", "arm-12.json", "legacy-target.toml"] {
            let text = if taken.ends_with("json") {
                Scene::builtin("food").unwrap().to_json_string()
            } else {
                toml_of("food")
            };
            let e = c.add_file(Path::new(taken), &text).unwrap_err();
            assert!(matches!(&e, CatalogueError::Duplicate { first, .. } if first == "built-in"));
            assert!(e.to_string().contains(taken), "{e}");
        }
        c.add_file(Path::new("a/x.toml"), &toml_of("food")).unwrap();
        let e = c.add_file(
            Path::new("b/x.json"),
            &Scene::builtin("food").unwrap().to_json_string(),
        );
        let msg = e.unwrap_err().to_string();
        assert!(
            msg.contains("a/x.toml") && msg.contains("b/x.json"),
            "{msg}"
        );
        for bad in [".hidden.toml", "sp ace.toml", "é.toml"] {
            let e = c.add_file(Path::new(bad), &toml_of("food")).unwrap_err();
            assert!(matches!(e, CatalogueError::BadName { .. }), "{bad}: {e}");
        }
        let e = c.add_file(Path::new("scene.yaml"), "").unwrap_err();
        assert!(matches!(e, CatalogueError::UnknownFormat { .. }));
        // Nothing of the failed files was registered.
        assert_eq!(c.files().count(), 1);
    }

    #[test]
    fn unknown_names_list_the_file_scenes_too() {
        let mut c = SceneCatalogue::new();
        c.add_file(Path::new("mine.toml"), &toml_of("food"))
            .unwrap();
        let e = c.get("kraken").unwrap_err().to_string();
        assert!(
            e.contains("mine") && e.contains("arm-N") && e.contains("legacy-food"),
            "{e}"
        );
    }

    #[test]
    fn formats_follow_the_extension() {
        assert_eq!(
            SceneFormat::from_path(Path::new("a.XML")),
            Some(SceneFormat::Xml)
        );
        assert_eq!(
            SceneFormat::from_path(Path::new("a.toml")),
            Some(SceneFormat::Toml)
        );
        assert_eq!(
            SceneFormat::from_path(Path::new("a.json")),
            Some(SceneFormat::Json)
        );
        assert_eq!(SceneFormat::from_path(Path::new("a")), None);
        assert_eq!(generated_size("arm-007"), Some(7));
        assert_eq!(
            generated_size("arm-99999999999999999999999"),
            Some(usize::MAX)
        );
        assert_eq!(generated_size("arm-"), None);
        assert_eq!(generated_size("arm-+1"), None);
    }
}
