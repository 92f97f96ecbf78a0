//! Values that go in and out of [`Env`](super::Env) calls.

use serde::{Deserialize, Serialize};

// NOTE: the records a task reads and writes are defined with the tasks, below the env;
// they are re-exported here, where users of the env look for them.
pub use crate::task::{EndReason, ResetOptions, StepInfo, TaskState};

/// What a reset reports besides the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResetInfo {
    /// The seed in force (the one given, or the last one given, or 0).
    pub seed: u64,
    /// Episodes started since that seed was given (0 for the first).
    pub episode: u64,
}

/// The result of a step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepOutcome {
    /// Reward of this step.
    pub reward: f64,
    /// The episode ended inside the task (food eaten, objective accomplished, diverged).
    pub terminated: bool,
    /// The episode was cut by the time limit.
    pub truncated: bool,
    /// Details.
    pub info: StepInfo,
}

/// Where the env is in its episode life cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeStatus {
    /// No reset yet.
    NotStarted,
    /// Steps are accepted.
    Running,
    /// Terminated or truncated; a reset is needed.
    Over,
}

/// The complete state of an env: restoring it reproduces every later step bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvState {
    /// The ODE state, laid out like the observation.
    pub ode: Vec<f64>,
    /// Current muscle activations.
    pub activations: Vec<f64>,
    /// Actions taken in this episode.
    pub elapsed_steps: u64,
    /// Episode status.
    pub status: EpisodeStatus,
    /// Task progress.
    pub task: TaskState,
    /// Seed in force.
    pub seed: u64,
    /// Episode counter since that seed.
    pub episode: u64,
}
