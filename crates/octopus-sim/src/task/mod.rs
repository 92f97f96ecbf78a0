//! Task trackers: which rewards a step pays and when an episode terminates.
//!
//! Both tasks are checked once per action, on the state at its end. A step that achieves a
//! sub-goal pays that sub-goal's value *instead of* the step reward (2006 rule).

mod food;
mod target;

pub use food::FoodTracker;
pub use target::{quad_contains, TargetTracker};

use serde::{Deserialize, Serialize};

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

/// The tracker of a scene's task.
#[derive(Debug, Clone)]
pub enum Tracker {
    /// Food task.
    Food(FoodTracker),
    /// Target task.
    Target(TargetTracker),
}
