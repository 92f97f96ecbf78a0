//! What a task reads and writes at the env's interface: the reset options, the step info, the
//! end reasons and the saved task state. These are protocol v1 records (a server sends them
//! as they are serialized here), so each keeps its fields whatever tasks exist.

use serde::{Deserialize, Serialize};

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

/// The mutable part of a task tracker, saved and restored with the env state.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskState {
    /// Food task: whether each piece has been eaten.
    #[serde(default)]
    pub eaten: Vec<bool>,
    /// Target task: per objective node (depth first), the sequence position or the chosen
    /// child plus one (0 = none chosen yet).
    #[serde(default)]
    pub progress: Vec<u32>,
    /// Target task: per objective node, whether it is accomplished.
    #[serde(default)]
    pub accomplished: Vec<bool>,
    /// Target task: this episode's target positions (after randomisation).
    #[serde(default)]
    pub targets: Vec<[f64; 2]>,
}
