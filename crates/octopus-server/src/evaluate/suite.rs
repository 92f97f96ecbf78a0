//! The suite file: which scenes, how many episodes, the think-time limit
//! and where the secret comes from.
//!
//! A suite is TOML written by the organiser (docs/EVALUATION.md):
//!
//! ```toml
//! name = "spring-2026"
//! episodes = 10          # per scene, unless the scene says otherwise
//! think_time_ms = 1000   # longest pause between an observation and the next step
//! max_steps = 200        # optional: cuts every episode's time limit
//! secret_env = "OCTOPUS_SUITE_SECRET"   # or secret_file = "..." or secret = "..."
//!
//! [[scenes]]
//! scene = "target"
//! randomize = { target_offset = { x = [-1.0, 1.0], y = [-1.0, 1.0] } }
//! ```
//!
//! The secret is named, not written, so the suite file can be published.

use octopus_sim::scene::{Randomization, TaskSpec};
use octopus_sim::Scene;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Longest suite name and scene label, in bytes (they go into every log line).
pub const MAX_LABEL_BYTES: usize = 64;

/// Why a suite cannot be used. Messages name the field; they never contain
/// the secret.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SuiteError {
    /// The suite file (or the secret file) cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a suite (bad TOML, unknown or mistyped field).
    #[error("invalid suite {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The TOML parser's message.
        message: String,
    },
    /// A field has a value the evaluation cannot use.
    #[error("invalid suite: `{field}` {reason}")]
    Invalid {
        /// The field, e.g. `scenes[1].scene`.
        field: String,
        /// What is wrong and what is expected.
        reason: String,
    },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> SuiteError {
    SuiteError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// The suite file as written (before validation).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    /// Suite name; part of every seed, so renaming a suite changes its episodes.
    pub name: String,
    /// Episodes per scene (a scene may override it).
    pub episodes: u32,
    /// Think-time limit per step, in milliseconds.
    pub think_time_ms: u64,
    /// Optional cap on the actions per episode (the scene's time limit if lower).
    #[serde(default)]
    pub max_steps: Option<u64>,
    /// The secret itself (convenient for tests; keeps the file private).
    #[serde(default)]
    pub secret: Option<String>,
    /// An environment variable holding the secret.
    #[serde(default)]
    pub secret_env: Option<String>,
    /// A file holding the secret (relative to the suite file); one trailing
    /// newline is ignored.
    #[serde(default)]
    pub secret_file: Option<PathBuf>,
    /// The scenes, played in this order.
    pub scenes: Vec<SceneEntry>,
}

/// One scene of the suite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneEntry {
    /// A built-in scene name or `arm-N`.
    pub scene: String,
    /// The name agents and the log see (default: `scene`); unique in the suite
    /// and part of the seed.
    #[serde(default)]
    pub label: Option<String>,
    /// Episodes of this scene (default: the suite's `episodes`).
    #[serde(default)]
    pub episodes: Option<u32>,
    /// Cap on actions per episode (default: the suite's `max_steps`).
    #[serde(default)]
    pub max_steps: Option<u64>,
    /// Scene constants to override, by snake_case name.
    #[serde(default)]
    pub overrides: BTreeMap<String, f64>,
    /// Replaces the scene's randomisation (drawn from each episode's seed).
    #[serde(default)]
    pub randomize: Option<Randomization>,
}

/// The secret episode seeds are derived from. `Debug` hides it.
#[derive(Clone)]
pub struct Secret(Vec<u8>);

impl Secret {
    /// Wraps a secret; it must not be empty.
    pub fn new(bytes: impl Into<Vec<u8>>) -> Result<Secret, SuiteError> {
        let bytes = bytes.into();
        if bytes.is_empty() {
            return Err(invalid("secret", "is empty: give a long random string"));
        }
        Ok(Secret(bytes))
    }

    /// The key bytes, for the seed derivation only.
    pub(crate) fn as_bytes(&self) -> &[u8] {
        &self.0
    }
}

impl fmt::Debug for Secret {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Secret(<hidden>)")
    }
}

/// One validated scene of a suite.
#[derive(Debug, Clone)]
pub struct SuiteScene {
    /// Label (unique in the suite).
    pub label: String,
    /// The scene, with overrides, randomisation and the step cap applied.
    pub scene: Scene,
    /// Episodes to play.
    pub episodes: u32,
}

/// A validated suite, ready to serve.
#[derive(Debug, Clone)]
pub struct Suite {
    /// Suite name.
    pub name: String,
    /// The scenes in playing order.
    pub scenes: Vec<SuiteScene>,
    /// Think-time limit per step.
    pub think_time: Duration,
    /// The seed secret.
    pub secret: Secret,
}

impl Suite {
    /// Reads and validates a suite file; a relative `secret_file` is read
    /// relative to the suite's directory.
    pub fn load(path: &Path) -> Result<Suite, SuiteError> {
        let text = std::fs::read_to_string(path).map_err(|source| SuiteError::Read {
            path: path.to_owned(),
            source,
        })?;
        let file: SuiteFile = toml::from_str(&text).map_err(|e| SuiteError::Parse {
            path: path.to_owned(),
            message: e.message().to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let secret = read_secret(&file, base, |name| std::env::var_os(name))?;
        Suite::from_file(file, secret)
    }

    /// Validates a parsed suite with its secret.
    pub fn from_file(file: SuiteFile, secret: Secret) -> Result<Suite, SuiteError> {
        check_label("name", &file.name)?;
        if file.think_time_ms == 0 {
            return Err(invalid("think_time_ms", "must be at least 1"));
        }
        if file.scenes.is_empty() {
            return Err(invalid("scenes", "is empty: name at least one scene"));
        }
        let mut scenes: Vec<SuiteScene> = Vec::with_capacity(file.scenes.len());
        for (i, entry) in file.scenes.into_iter().enumerate() {
            let field = |f: &str| format!("scenes[{i}].{f}");
            let label = entry.label.clone().unwrap_or_else(|| entry.scene.clone());
            check_label(&field("label"), &label)?;
            if scenes.iter().any(|s| s.label == label) {
                return Err(invalid(
                    field("label"),
                    format!("{label:?} is used twice: give each scene a unique label"),
                ));
            }
            let episodes = entry.episodes.unwrap_or(file.episodes);
            if episodes == 0 {
                return Err(invalid(field("episodes"), "must be at least 1"));
            }
            let mut scene =
                Scene::builtin(&entry.scene).map_err(|e| invalid(field("scene"), e.to_string()))?;
            scene
                .apply_overrides(&entry.overrides)
                .map_err(|e| invalid(field("overrides"), e.to_string()))?;
            if let Some(r) = entry.randomize {
                scene.randomize = r;
            }
            match entry.max_steps.or(file.max_steps) {
                Some(0) => return Err(invalid(field("max_steps"), "must be at least 1")),
                Some(cap) => cap_time_limit(&mut scene.task, cap),
                None => {}
            }
            scene
                .validate()
                .map_err(|e| invalid(field("scene"), e.to_string()))?;
            scenes.push(SuiteScene {
                label,
                scene,
                episodes,
            });
        }
        Ok(Suite {
            name: file.name,
            scenes,
            think_time: Duration::from_millis(file.think_time_ms),
            secret,
        })
    }

    /// Episodes in the whole suite.
    pub fn total_episodes(&self) -> u64 {
        self.scenes.iter().map(|s| u64::from(s.episodes)).sum()
    }
}

/// Lowers the task's time limit to `cap` (never raises it).
fn cap_time_limit(task: &mut TaskSpec, cap: u64) {
    let limit = task.time_limit_mut();
    *limit = (*limit).min(cap);
}

/// Names go into log lines and replies: short, printable, no surprises.
fn check_label(field: &str, label: &str) -> Result<(), SuiteError> {
    if label.is_empty() || label.len() > MAX_LABEL_BYTES {
        return Err(invalid(
            field,
            format!(
                "must have 1 to {MAX_LABEL_BYTES} bytes, got {}",
                label.len()
            ),
        ));
    }
    if !label
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    {
        return Err(invalid(
            field,
            format!("{label:?} may only use letters, digits, '-', '_' and '.'"),
        ));
    }
    Ok(())
}

/// Finds the secret from exactly one of `secret`, `secret_env`, `secret_file`.
/// `env` looks up environment variables (a parameter so tests need not set
/// process-wide variables).
pub fn read_secret(
    file: &SuiteFile,
    base: &Path,
    env: impl Fn(&str) -> Option<std::ffi::OsString>,
) -> Result<Secret, SuiteError> {
    let given = [
        file.secret.is_some(),
        file.secret_env.is_some(),
        file.secret_file.is_some(),
    ];
    if given.iter().filter(|g| **g).count() != 1 {
        return Err(invalid(
            "secret",
            "give exactly one of `secret`, `secret_env` (a variable name) or `secret_file` (a path)",
        ));
    }
    if let Some(s) = &file.secret {
        return Secret::new(s.as_bytes());
    }
    if let Some(name) = &file.secret_env {
        let value = env(name).ok_or_else(|| {
            invalid(
                "secret_env",
                format!("names the environment variable {name}, which is not set"),
            )
        })?;
        let value = value.into_string().map_err(|_| {
            invalid(
                "secret_env",
                format!("the variable {name} is not valid UTF-8"),
            )
        })?;
        return Secret::new(value.into_bytes())
            .map_err(|_| invalid("secret_env", format!("the variable {name} is empty")));
    }
    let rel = file.secret_file.as_ref().expect("counted above");
    let path = base.join(rel);
    let mut bytes = std::fs::read(&path).map_err(|source| SuiteError::Read {
        path: path.clone(),
        source,
    })?;
    if bytes.last() == Some(&b'\n') {
        bytes.pop();
        if bytes.last() == Some(&b'\r') {
            bytes.pop();
        }
    }
    Secret::new(bytes).map_err(|_| invalid("secret_file", format!("{} is empty", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Suite, SuiteError> {
        let file: SuiteFile = toml::from_str(text).map_err(|e| SuiteError::Parse {
            path: "t.toml".into(),
            message: e.message().to_string(),
        })?;
        let secret = read_secret(&file, Path::new("."), |n| {
            (n == "S").then(|| "from-env".into())
        })?;
        Suite::from_file(file, secret)
    }

    const BASE: &str = "name = \"t\"\nepisodes = 2\nthink_time_ms = 50\n";

    #[test]
    fn a_good_suite_is_validated_and_capped() {
        let s = parse(&format!(
            "{BASE}max_steps = 7\nsecret_env = \"S\"\n[[scenes]]\nscene = \"target\"\n\
             [[scenes]]\nscene = \"arm-3\"\nlabel = \"small\"\nepisodes = 1\nmax_steps = 5000\n\
             randomize = {{ base_angle = [-0.1, 0.1] }}\n"
        ))
        .unwrap();
        assert_eq!(s.scenes.len(), 2);
        assert_eq!(s.scenes[0].label, "target");
        assert_eq!(s.scenes[0].scene.task.time_limit(), 7);
        assert_eq!(s.scenes[0].episodes, 2);
        assert_eq!(s.scenes[1].label, "small");
        // A cap above the scene's own limit leaves the scene's limit.
        assert_eq!(s.scenes[1].scene.task.time_limit(), 1000);
        assert_eq!(s.scenes[1].scene.randomize.base_angle, Some([-0.1, 0.1]));
        assert_eq!(s.total_episodes(), 3);
        assert_eq!(s.secret.as_bytes(), b"from-env");
        assert_eq!(format!("{:?}", s.secret), "Secret(<hidden>)");
    }

    #[test]
    fn bad_suites_name_the_field() {
        let cases = [
            (format!("{BASE}secret = \"x\"\nbogus = 1\nscenes = []"), "bogus"),
            (format!("{BASE}secret = \"x\"\nscenes = []"), "`scenes`"),
            (format!("{BASE}scenes = [{{scene = \"food\"}}]"), "exactly one"),
            (
                format!("{BASE}secret = \"x\"\nsecret_env = \"S\"\nscenes = [{{scene = \"food\"}}]"),
                "exactly one",
            ),
            (format!("{BASE}secret_env = \"NOPE\"\nscenes = [{{scene = \"food\"}}]"), "NOPE"),
            (format!("{BASE}secret = \"\"\nscenes = [{{scene = \"food\"}}]"), "empty"),
            (format!("{BASE}secret = \"x\"\nscenes = [{{scene = \"moon\"}}]"), "scenes[0].scene"),
            (
                format!("{BASE}secret = \"x\"\nscenes = [{{scene = \"food\"}}, {{scene = \"food\"}}]"),
                "used twice",
            ),
            (
                format!("{BASE}secret = \"x\"\nscenes = [{{scene = \"food\", overrides = {{warp = 1.0}}}}]"),
                "scenes[0].overrides",
            ),
            (
                format!("{BASE}secret = \"x\"\nscenes = [{{scene = \"food\", label = \"a b\"}}]"),
                "scenes[0].label",
            ),
            (
                format!("{BASE}secret = \"x\"\nscenes = [{{scene = \"food\", episodes = 0}}]"),
                "scenes[0].episodes",
            ),
            (
                "name = \"t\"\nepisodes = 1\nthink_time_ms = 0\nsecret = \"x\"\nscenes = [{scene = \"food\"}]"
                    .to_string(),
                "think_time_ms",
            ),
        ];
        for (text, needle) in cases {
            let e = parse(&text).expect_err(&text).to_string();
            assert!(e.contains(needle), "{needle:?} not in {e:?}");
        }
    }

    #[test]
    fn the_secret_file_is_read_relative_to_the_suite() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("key"), "k3y\n").unwrap();
        let suite = dir.path().join("suite.toml");
        std::fs::write(
            &suite,
            format!("{BASE}secret_file = \"key\"\n[[scenes]]\nscene = \"food\"\n"),
        )
        .unwrap();
        let s = Suite::load(&suite).unwrap();
        assert_eq!(s.secret.as_bytes(), b"k3y");
        std::fs::write(dir.path().join("key"), "\n").unwrap();
        let e = Suite::load(&suite).unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
    }
}
