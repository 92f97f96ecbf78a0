//! The scene data types. Every struct rejects unknown fields, so a typo in a scene file is an
//! error rather than a silently ignored setting.

use serde::{Deserialize, Serialize};

use crate::constants::Constants;
use crate::laws::{LawOverrides, Laws, Variant};

// NOTE: the task descriptions live with their tasks (one file each) and randomisation below
// both; a scene holds them, so they are re-exported where scene users look for them.
pub use crate::randomization::{OffsetBox, Randomization};
pub use crate::task::{Food, FoodTask, Mouth, Objective, Target, TargetTask, TaskSpec};

/// Everything an environment is built from: model variant, constants, arm, task, integrator and
/// randomisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Human-readable name (built-in scenes use their catalogue name).
    pub name: String,
    /// Model preset (default: `described`).
    #[serde(default)]
    pub variant: Variant,
    /// A state whose coordinates exceed this in absolute value counts as diverged
    /// (default: `1e6`).
    #[serde(default = "default_divergence_bound")]
    pub divergence_bound: f64,
    /// Per-term law overrides on top of the variant.
    #[serde(default, skip_serializing_if = "LawOverrides::is_empty")]
    pub laws: LawOverrides,
    /// Physical constants.
    #[serde(default)]
    pub constants: Constants,
    /// Integration method and schedule; a scene file may name a [`Schedule`](super::Schedule)
    /// instead of writing the table (`integrator = "symplectic_euler_75"`).
    #[serde(
        default,
        deserialize_with = "super::schedule::integrator_table_or_schedule"
    )]
    pub integrator: IntegratorSpec,
    /// Optional randomisation applied at every reset.
    #[serde(default, skip_serializing_if = "Randomization::is_none")]
    pub randomize: Randomization,
    /// The task.
    pub task: TaskSpec,
    /// The arm, node pair by node pair from the base outwards.
    pub arm: Arm,
}

fn default_divergence_bound() -> f64 {
    1e6
}

impl Scene {
    /// The laws every term follows: the variant's, with the scene's overrides.
    pub fn resolved_laws(&self) -> Laws {
        self.laws.resolve(self.variant)
    }

    /// Number of compartments (node pairs minus one).
    pub fn compartments(&self) -> usize {
        self.arm.pairs.len().saturating_sub(1)
    }

    /// Number of food pieces (the point masses the task adds to the arm's world).
    pub fn food_count(&self) -> usize {
        self.task.bodies().len()
    }

    /// Number of targets (the positions `ResetOptions::target_positions` replaces).
    pub fn target_count(&self) -> usize {
        self.task.target_count()
    }
}

/// The arm: `N >= 2` node pairs from the base outwards, giving `N − 1` compartments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    /// Node pairs; pair 0 is the base pair, constrained to a circle.
    pub pairs: Vec<NodePair>,
}

/// One upper (dorsal) and one lower (ventral) node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodePair {
    /// Upper node.
    pub upper: Node,
    /// Lower node.
    pub lower: Node,
}

/// A point mass of the arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Node {
    /// Mass, positive.
    pub mass: f64,
    /// Initial position.
    pub position: [f64; 2],
    /// Initial velocity (default: at rest). Ignored for the base pair, which starts at rest.
    #[serde(default)]
    pub velocity: [f64; 2],
}

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorKind {
    /// Classic fourth-order Runge–Kutta with a fixed step.
    #[default]
    Rk4,
    /// Dormand–Prince 5(4) with error control (`rtol`, `atol`) and a PI step-size
    /// controller, landing exactly on action boundaries; `step` is the first trial step.
    Dopri5,
    /// Semi-implicit (symplectic) Euler with a fixed step: velocities first, then positions
    /// with the new velocities.
    SymplecticEuler,
    /// ROS2, a two-stage L-stable Rosenbrock-W method of order 2 with a fixed step, for the
    /// stiff muscle and pressure springs (Jacobian by finite differences at every step).
    Ros2,
}

impl IntegratorKind {
    /// Every method, in declaration order.
    pub const ALL: [IntegratorKind; 4] = [
        IntegratorKind::Rk4,
        IntegratorKind::Dopri5,
        IntegratorKind::SymplecticEuler,
        IntegratorKind::Ros2,
    ];

    /// The name used in scene files.
    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::Rk4 => "rk4",
            IntegratorKind::Dopri5 => "dopri5",
            IntegratorKind::SymplecticEuler => "symplectic_euler",
            IntegratorKind::Ros2 => "ros2",
        }
    }

    /// True for a method with error control (its `step` is only the first trial step).
    pub fn is_adaptive(self) -> bool {
        self == IntegratorKind::Dopri5
    }
}

/// Integration method and its schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegratorSpec {
    /// Method (default: `rk4`).
    pub method: IntegratorKind,
    /// Step length in time units (default: `0.2`); for `dopri5`, the first trial step.
    pub step: f64,
    /// Steps per action (default: `25`, so one action lasts 5 time units). An action always
    /// lasts `step × steps_per_action`, whatever the method.
    pub steps_per_action: u32,
    /// Relative tolerance of `dopri5` (default: `1e-6`); other methods ignore it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rtol: Option<f64>,
    /// Absolute tolerance of `dopri5` (default: `1e-9`); other methods ignore it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
}

impl IntegratorSpec {
    /// Default relative tolerance of `dopri5`.
    pub const DEFAULT_RTOL: f64 = 1e-6;
    /// Default absolute tolerance of `dopri5`.
    pub const DEFAULT_ATOL: f64 = 1e-9;

    /// Simulated time per action.
    pub fn action_duration(&self) -> f64 {
        self.step * self.steps_per_action as f64
    }

    /// `(rtol, atol)` with their defaults.
    pub fn tolerances(&self) -> (f64, f64) {
        (
            self.rtol.unwrap_or(Self::DEFAULT_RTOL),
            self.atol.unwrap_or(Self::DEFAULT_ATOL),
        )
    }
}

impl Default for IntegratorSpec {
    fn default() -> Self {
        IntegratorSpec {
            method: IntegratorKind::Rk4,
            step: 0.2,
            steps_per_action: 25,
            rtol: None,
            atol: None,
        }
    }
}
