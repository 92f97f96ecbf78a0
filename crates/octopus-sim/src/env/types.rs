//! Values that go in and out of [`Env`](super::Env) calls.

use serde::{Deserialize, Serialize};

use crate::task::TaskState;

/// Per-reset overrides of the scene's initial conditions.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetOptions {
    /// Radians added to the scene's base angle (the arm turns rigidly about the base centre);
    /// replaces the scene's randomised angle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_angle: Option<f64>,
    /// Initial food positions, one per piece; replace the scene's (randomised) positions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub food_positions: Option<Vec<[f64; 2]>>,
    /// Target positions, one per target; replace the scene's (randomised) positions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_positions: Option<Vec<[f64; 2]>>,
}

/// What a reset reports besides the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResetInfo {
    /// The seed in force (the one given, or the last one given, or 0).
    pub seed: u64,
    /// Episodes started since that seed was given (0 for the first).
    pub episode: u64,
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// Every piece of food was eaten (terminated).
    AllFoodEaten,
    /// The root objective was accomplished (terminated).
    ObjectiveAccomplished,
    /// The time limit was reached (truncated).
    TimeLimit,
    /// The state became non-finite or exceeded the scene's bound (terminated); the state is
    /// the last good one.
    Diverged,
}

/// Everything a step reports besides the observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// Actions taken in this episode, this one included.
    pub elapsed_steps: u64,
    /// Food pieces eaten in this step.
    pub eaten: Vec<usize>,
    /// Targets (depth-first file order) hit in this step.
    pub targets_hit: Vec<usize>,
    /// Set when the episode ended in this step.
    pub reason: Option<EndReason>,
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
