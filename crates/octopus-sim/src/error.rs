//! Error values of the crate: scenes that cannot be loaded or built, and refused env calls.

use thiserror::Error;

/// Why a scene could not be loaded, validated or built.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SceneError {
    /// No built-in scene has this name.
    #[error("unknown built-in scene {name:?} (known: {known})")]
    UnknownBuiltin {
        /// The requested name.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// No scene of a [`SceneCatalogue`](crate::scene::SceneCatalogue) has this name.
    #[error("unknown scene {name:?} (known: {known})")]
    UnknownScene {
        /// The requested name.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// The text is not a scene in the named format.
    #[error("cannot parse {format} scene: {message}")]
    Parse {
        /// `json`, `toml` or `xml`.
        format: &'static str,
        /// The parser's message (with line and column where it gives them).
        message: String,
    },
    /// The scene was read but a value is not allowed.
    #[error("invalid scene: {field} = {value}: {reason}")]
    Invalid {
        /// Path of the offending field, e.g. `arm.pairs[3].upper.mass`.
        field: String,
        /// The offending value as text.
        value: String,
        /// What is expected instead.
        reason: String,
    },
    /// An override names a constant that does not exist.
    #[error("unknown constant {name:?} (known: {known})")]
    UnknownConstant {
        /// The requested name.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// The scene could not be written in the named format.
    #[error("cannot write {format} scene: {message}")]
    Write {
        /// `toml` or `json`.
        format: &'static str,
        /// The serializer's message.
        message: String,
    },
}

impl SceneError {
    /// Shorthand for [`SceneError::Invalid`].
    pub fn invalid(
        field: impl Into<String>,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        SceneError::Invalid {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// Why a scene file could not be registered in a
/// [`SceneCatalogue`](crate::scene::SceneCatalogue). Each message starts with the file.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CatalogueError {
    /// The file's extension names no scene format.
    #[error("{origin}: not a scene file: expected the extension .toml, .json or .xml")]
    UnknownFormat {
        /// The file.
        origin: String,
    },
    /// The file does not hold a valid scene.
    #[error("{origin}: {error}")]
    File {
        /// The file.
        origin: String,
        /// What is wrong with its scene (part of this message, so not a `source`).
        error: SceneError,
    },
    /// The file's name cannot be a scene name.
    #[error("{origin}: cannot be registered as scene {name:?}: {reason}")]
    BadName {
        /// The file.
        origin: String,
        /// The name it would have.
        name: String,
        /// What a name must be.
        reason: String,
    },
    /// The name is taken.
    #[error("{second}: scene name {name:?} is taken ({first}): rename the file")]
    Duplicate {
        /// The name.
        name: String,
        /// What has it (`built-in` or the first file).
        first: String,
        /// The file refused.
        second: String,
    },
}

/// Why an [`Env`](crate::Env) call was refused. The env is unchanged after any of these.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum EnvError {
    /// `step` before the first `reset`.
    #[error("no episode has started in this environment: reset it before stepping")]
    NoEpisode,
    /// `step` after the episode terminated or was truncated.
    #[error("the episode is over (terminated or truncated): reset to start a new one")]
    EpisodeOver,
    /// The action vector has the wrong length.
    #[error("action has {got} values, expected {expected}")]
    ActionLength {
        /// Values received.
        got: usize,
        /// Values expected (3 per compartment).
        expected: usize,
    },
    /// An action component is NaN or infinite.
    #[error("action[{index}] is {value}, expected a finite number in [0, 1]")]
    ActionNotFinite {
        /// Index of the component.
        index: usize,
        /// The value.
        value: f64,
    },
    /// An action component lies outside [0, 1].
    #[error("action[{index}] is {value}, expected a value in [0, 1]")]
    ActionOutOfRange {
        /// Index of the component.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A state given to `set_state` does not fit this env.
    #[error("invalid state: {field}: {reason}")]
    InvalidState {
        /// The offending field.
        field: String,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// [`Env::begin_step`](crate::Env::begin_step) while a step is under way.
    #[error("a step is under way: continue or abandon it first")]
    StepUnderWay,
    /// [`Env::continue_step`](crate::Env::continue_step) with no step under way.
    #[error("no step is under way: call begin_step first")]
    NoStepUnderWay,
    /// Reset options that do not fit this env.
    #[error("invalid reset options: {field}: {reason}")]
    InvalidOptions {
        /// The offending field.
        field: String,
        /// What is wrong and what was expected.
        reason: String,
    },
}

/// Why an [`EnvBatch`](crate::EnvBatch) call was refused. Every environment is unchanged after
/// any of these.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum BatchError {
    /// The flat action buffer is not one action per environment.
    #[error(
        "the batch's actions have {got} values, expected {expected} (one action per environment)"
    )]
    ActionLength {
        /// Values given.
        got: usize,
        /// Environments times the action length.
        expected: usize,
    },
    /// An environment index past the batch's end.
    #[error("environment {index} does not exist (the batch has {len})")]
    NoSuchEnv {
        /// The index given.
        index: usize,
        /// Environments in the batch.
        len: usize,
    },
    /// One environment refused (its action, options or state); none changed.
    #[error("environment {index}: {source}")]
    Env {
        /// The environment.
        index: usize,
        /// Its refusal.
        source: EnvError,
    },
    /// A step of the batch (or chunk) is under way: continue or abandon it first.
    #[error("a step is under way: continue or abandon it first")]
    StepUnderWay,
}
