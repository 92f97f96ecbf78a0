//! The wire types of an evaluation server (PROTOCOL.md section 10): the `evaluation` object
//! its replies carry, and the episode results its log keeps.

use crate::numbers::finite_or_null;
use octopus_sim::EnvSpec;
use serde::{Deserialize, Serialize};

/// The `evaluation` object of `hello`, `step` and `observe` replies on an
/// evaluation server (PROTOCOL.md section 10): where the agent is in the
/// suite, and what just began or ended.
#[derive(Debug, Clone, Serialize)]
pub struct EvaluationStatus {
    /// The suite's name.
    pub suite: String,
    /// The agent name the server logs (after sanitizing).
    pub agent: String,
    /// Index of the current scene in `plan.scenes`; `null` once the suite is done.
    pub scene_index: Option<usize>,
    /// Label of the current scene; `null` once the suite is done.
    pub scene: Option<String>,
    /// Index of the current episode within its scene; `null` once done.
    pub episode: Option<u32>,
    /// Actions taken so far in the current episode.
    pub step: u64,
    /// The suite's plan; only in the `hello` reply.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<SuitePlan>,
    /// The episode that ended since the previous reply (by this step, or
    /// aborted for think time).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finished: Option<EpisodeResult>,
    /// The episode that this reply begins: its first observation and spec.
    /// Think time runs from the moment this reply is written.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub started: Option<EpisodeStart>,
    /// The agent's score, once every episode of the suite has been played.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub done: Option<AgentScore>,
}

/// What an agent is told about the suite in `hello`.
#[derive(Debug, Clone, Serialize)]
pub struct SuitePlan {
    /// Think-time limit per step, in milliseconds.
    pub think_time_ms: u64,
    /// The scenes in playing order.
    pub scenes: Vec<PlanScene>,
}

/// One scene of a [`SuitePlan`].
#[derive(Debug, Clone, Serialize)]
pub struct PlanScene {
    /// The scene's label in the suite.
    pub scene: String,
    /// Episodes of it.
    pub episodes: u32,
    /// Actions per episode before truncation.
    pub time_limit: u64,
    /// Action length (`action_space.shape[0]`).
    pub action_size: usize,
    /// Observation length.
    pub observation_size: usize,
}

/// The start of an episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeStart {
    /// Index of the scene in the plan.
    pub scene_index: usize,
    /// Scene label.
    pub scene: String,
    /// Episode index within the scene.
    pub episode: u32,
    /// The first observation.
    pub observation: Vec<f64>,
    /// The scene's spec (action and observation spaces may differ between scenes).
    pub spec: EnvSpec,
}

/// How an episode ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Index of the scene in the plan.
    pub scene_index: usize,
    /// Scene label.
    pub scene: String,
    /// Episode index within the scene.
    pub episode: u32,
    /// Sum of the rewards received.
    #[serde(rename = "return", serialize_with = "finite_or_null")]
    pub return_: f64,
    /// The episode's score: the return, plus for an aborted episode the
    /// scene's lowest step reward for every action it did not play.
    #[serde(serialize_with = "finite_or_null")]
    pub score: f64,
    /// Actions taken.
    pub steps: u64,
    /// The task ended.
    pub terminated: bool,
    /// The time limit was reached.
    pub truncated: bool,
    /// The episode was aborted (think time, disconnect, not played).
    pub aborted: bool,
    /// Why it was aborted: `"think_time"`, `"disconnect"` or `"not_played"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub abort_reason: Option<String>,
}

/// An agent's score over a suite, per scene and in total.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentScore {
    /// One entry per scene, in suite order.
    pub scenes: Vec<SceneScore>,
    /// Sum of the scenes' mean scores (every scene weighs the same).
    #[serde(serialize_with = "finite_or_null")]
    pub total: f64,
}

/// The score of one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneScore {
    /// Scene label.
    pub scene: String,
    /// Episodes counted.
    pub episodes: u64,
    /// Of them, aborted.
    pub aborted: u64,
    /// Mean episode score.
    #[serde(serialize_with = "finite_or_null")]
    pub mean: f64,
    /// Standard deviation of the episode scores (population; 0 for one episode).
    #[serde(serialize_with = "finite_or_null")]
    pub std: f64,
    /// Mean return (rewards actually received).
    #[serde(serialize_with = "finite_or_null")]
    pub mean_return: f64,
}
