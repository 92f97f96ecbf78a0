//! The scene data types. Every struct rejects unknown fields, so a typo in a scene file is an
//! error rather than a silently ignored setting.

use serde::{Deserialize, Serialize};

use crate::constants::Constants;
use crate::laws::{LawOverrides, Laws, Variant};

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
    /// Integration method and schedule.
    #[serde(default)]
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

    /// Number of food pieces (zero for a target task).
    pub fn food_count(&self) -> usize {
        match &self.task {
            TaskSpec::Food(f) => f.food.len(),
            TaskSpec::Target(_) => 0,
        }
    }

    /// Number of targets in the objective tree (zero for a food task).
    pub fn target_count(&self) -> usize {
        match &self.task {
            TaskSpec::Food(_) => 0,
            TaskSpec::Target(t) => t.objective.target_count(),
        }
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

/// The task the agent is rewarded for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TaskSpec {
    /// Bring food into the mouth.
    Food(FoodTask),
    /// Touch targets with the arm.
    Target(TargetTask),
}

impl TaskSpec {
    /// Actions per episode before truncation.
    pub fn time_limit(&self) -> u64 {
        match self {
            TaskSpec::Food(f) => f.time_limit,
            TaskSpec::Target(t) => t.time_limit,
        }
    }

    /// Reward of a step that achieves nothing.
    pub fn step_reward(&self) -> f64 {
        match self {
            TaskSpec::Food(f) => f.step_reward,
            TaskSpec::Target(t) => t.step_reward,
        }
    }
}

/// Food task: each piece pays its reward when it lies inside the mouth at the end of an action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FoodTask {
    /// Actions per episode before truncation.
    pub time_limit: u64,
    /// Reward of a step in which nothing is eaten.
    pub step_reward: f64,
    /// The mouth: an immaterial elliptic region.
    pub mouth: Mouth,
    /// Food pieces, in observation order.
    pub food: Vec<Food>,
}

/// An axis-aligned open ellipse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mouth {
    /// Centre.
    pub center: [f64; 2],
    /// Semi-axes along x and y, positive.
    pub radii: [f64; 2],
}

impl Mouth {
    /// True when `p` lies strictly inside the ellipse.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let dx = (p[0] - self.center[0]) / self.radii[0];
        let dy = (p[1] - self.center[1]) / self.radii[1];
        dx * dx + dy * dy < 1.0
    }
}

/// A piece of food: a point mass under every environment force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Food {
    /// Mass, positive.
    pub mass: f64,
    /// Initial position.
    pub position: [f64; 2],
    /// Initial velocity (default: at rest).
    #[serde(default)]
    pub velocity: [f64; 2],
    /// Reward paid when eaten.
    pub reward: f64,
}

/// Target task: touch immaterial target points in the order an objective tree prescribes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetTask {
    /// Actions per episode before truncation.
    pub time_limit: u64,
    /// Reward of a step in which no target is hit.
    pub step_reward: f64,
    /// The objective tree.
    pub objective: Objective,
}

/// An objective: a target, or a sequence or choice of objectives (nesting allowed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// A target point, hit when it lies inside any compartment.
    Target(Target),
    /// Children in order; each pays its value when hit; done when the last is done.
    Sequence(Vec<Objective>),
    /// The first child hit becomes the choice; done when it is done.
    Choice(Vec<Objective>),
}

impl Objective {
    /// Number of targets in the tree.
    pub fn target_count(&self) -> usize {
        match self {
            Objective::Target(_) => 1,
            Objective::Sequence(c) | Objective::Choice(c) => {
                c.iter().map(Objective::target_count).sum()
            }
        }
    }

    /// Every target of the tree, depth first in file order (the order of target indices).
    pub fn targets(&self) -> Vec<&Target> {
        let mut out = Vec::new();
        fn walk<'a>(o: &'a Objective, out: &mut Vec<&'a Target>) {
            match o {
                Objective::Target(t) => out.push(t),
                Objective::Sequence(c) | Objective::Choice(c) => {
                    c.iter().for_each(|ch| walk(ch, out))
                }
            }
        }
        walk(self, &mut out);
        out
    }
}

/// A target point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Position.
    pub position: [f64; 2],
    /// Reward paid when hit.
    pub reward: f64,
}

/// Randomisation applied at every reset, drawn from the episode's seeded generator.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    /// Uniform range `[lo, hi]` (radians) added to the base angle; the whole arm turns rigidly
    /// about the base centre.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_angle: Option<[f64; 2]>,
    /// Uniform offset box added to each food position independently.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub food_offset: Option<OffsetBox>,
    /// Uniform offset box added to each target position independently.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_offset: Option<OffsetBox>,
}

impl Randomization {
    /// True when nothing is randomised.
    pub fn is_none(&self) -> bool {
        *self == Randomization::default()
    }
}

/// Uniform ranges for an x and a y offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffsetBox {
    /// `[lo, hi]` of the x offset.
    pub x: [f64; 2],
    /// `[lo, hi]` of the y offset.
    pub y: [f64; 2],
}
