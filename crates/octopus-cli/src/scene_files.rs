//! Scene files on the operator's side: reading them into a [`SceneCatalogue`], and telling a
//! scene argument that names a file from one that names a scene.
//!
//! The simulation crate does no I/O, so this is where files are read; the catalogue names and
//! checks them (`octopus_sim::scene::SceneCatalogue` documents the naming and variant rules).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use octopus_sim::scene::{SceneCatalogue, SceneFormat};
use octopus_sim::{Scene, Variant};

/// True when a scene argument (`--scene`, `run SCENE|FILE`, ...) names a file: it ends in a
/// scene file extension (`.toml`, `.json`, `.xml`). Anything else is a scene name.
pub fn is_file_arg(arg: &str) -> bool {
    SceneFormat::from_path(Path::new(arg)).is_some()
}

/// The name a scene file is registered under: its file stem.
pub fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// A catalogue being filled from files, which remembers what it read so that the same file
/// given twice (`--scenes DIR` and `--scene DIR/x.xml`) is registered once.
#[derive(Debug, Default)]
pub struct Loader {
    catalogue: SceneCatalogue,
    /// Canonical path → the names registered from it.
    loaded: BTreeMap<PathBuf, Vec<String>>,
}

impl Loader {
    /// Reads and registers one scene file; returns its names (two for a 2006 XML file).
    pub fn add_file(&mut self, path: &Path) -> anyhow::Result<Vec<String>> {
        let key = std::fs::canonicalize(path)
            .with_context(|| format!("cannot read scene file {}", path.display()))?;
        if let Some(names) = self.loaded.get(&key) {
            return Ok(names.clone());
        }
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read scene file {}", path.display()))?;
        let names = self.catalogue.add_file(path, &text)?;
        self.loaded.insert(key, names.clone());
        Ok(names)
    }

    /// Registers every scene file (`.toml`, `.json`, `.xml`) directly inside `dir`, in name
    /// order; other files and subdirectories are skipped. The first bad file is the error.
    pub fn add_dir(&mut self, dir: &Path) -> anyhow::Result<Vec<String>> {
        let mut names = Vec::new();
        for path in scene_files_in(dir)? {
            names.extend(self.add_file(&path)?);
        }
        Ok(names)
    }

    /// The catalogue filled so far.
    pub fn catalogue(&self) -> &SceneCatalogue {
        &self.catalogue
    }

    /// The filled catalogue.
    pub fn into_catalogue(self) -> SceneCatalogue {
        self.catalogue
    }
}

/// The scene files directly inside `dir`, sorted by path.
pub fn scene_files_in(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry
            .with_context(|| format!("cannot list {}", dir.display()))?
            .path();
        if path.is_file() && SceneFormat::from_path(&path).is_some() {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Reads one scene file on its own (not into a catalogue): parsed, validated, named after its
/// file stem, and with `variant` if one is given (a 2006 XML file is otherwise `described`,
/// TOML and JSON keep theirs).
pub fn read_scene(path: &Path, variant: Option<Variant>) -> anyhow::Result<Scene> {
    let Some(format) = SceneFormat::from_path(path) else {
        bail!(
            "{}: not a scene file: expected the extension .toml, .json or .xml",
            path.display()
        );
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read scene file {}", path.display()))?;
    let mut scene =
        Scene::from_text(&text, format).with_context(|| format!("{}", path.display()))?;
    scene.name = stem(path);
    if let Some(v) = variant {
        scene.variant = v;
    }
    Ok(scene)
}

/// The scene an argument names: a file (see [`is_file_arg`]) read with [`read_scene`], or a
/// name looked up in `catalogue` (whose own variant a `variant` then replaces).
pub fn resolve(
    arg: &str,
    variant: Option<Variant>,
    catalogue: &SceneCatalogue,
) -> anyhow::Result<Scene> {
    if is_file_arg(arg) {
        return read_scene(Path::new(arg), variant);
    }
    let mut scene = catalogue.get(arg)?;
    if let Some(v) = variant {
        scene.variant = v;
    }
    Ok(scene)
}
