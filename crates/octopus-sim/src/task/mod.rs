//! Tasks: what the agent is rewarded for, and when an episode ends inside the task.
//!
//! A task is one type implementing [`Task`]: the scene's description of it (the scene's `task`
//! table, whose `kind` names the task) with the rules that turn the arm's states into rewards.
//! What every task shares is done once, by the episode around it: a step that achieves nothing
//! pays the scene's `step_reward` (a step that achieves a sub-goal pays that sub-goal's value
//! *instead*: 2006 rule), `time_limit` truncates, the observation bounds hold what a reset
//! draws, and a saved state is checked against the lengths the task declares. A task is
//! checked once per action, on the state at its end, so it is dispatched per action (a `match`
//! over [`TaskSpec`]), never inside the physics.
//!
//! # How to add a task
//! 1. Write `task/<name>.rs`: the description (a serde struct with `time_limit: u64` and
//!    `step_reward: f64` besides its own fields, `#[serde(deny_unknown_fields)]`), its tracker
//!    (the per-episode progress), and `impl Task` for the description.
//! 2. Register it: one line `Name(Description),` in the `tasks!` list at the end of this file.
//!    Scenes then take `kind = "name"`; envs, batches, the server, render and bench use it
//!    through [`TaskSpec`] and need no change.
//! 3. Tell users: the task's table in `protocol/SCENE.md` and in the `task` of
//!    `protocol/schema/scene.schema.json`.
//!
//! The records a task reads and writes at the env's interface ([`ResetOptions`], [`StepInfo`],
//! [`EndReason`], [`TaskState`]) are protocol v1 types: a task uses their fields (flags per
//! item, progress per node, positions); a field added there changes the wire format.

mod food;
mod records;
mod target;

pub use food::{Food, FoodTask, FoodTracker, Mouth};
pub use records::{EndReason, ResetOptions, StepInfo, TaskState};
pub use target::{quad_contains, Objective, Target, TargetTask, TargetTracker};

pub use crate::checks::Bounds;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::bodies::Layout;
use crate::error::{EnvError, SceneError};
use crate::forces::Base;
use crate::math::{v2, Vec2};
use crate::randomization::{OffsetBox, Randomization};

/// A task: the scene's description of it and its rules.
///
/// The description is shared by every env of a scene; the per-episode progress lives in its
/// [`Tracker`](Task::Tracker). Time limit and step reward are fields of every description but
/// are handled by the episode, not here.
pub trait Task {
    /// Per-episode progress, with whatever is derived once from the description to check it.
    type Tracker: Clone + std::fmt::Debug;

    /// Why an episode ends when [`check`](Task::check) reports the task complete.
    const COMPLETE: EndReason;

    /// One line for listings, e.g. `food task (2 pieces)`.
    fn summary(&self) -> String;

    /// Checks the description's own values (fields named from `task.`). `time_limit` and
    /// `step_reward` are checked by the scene.
    fn validate(&self) -> Result<(), SceneError>;

    /// Checks that the observation bounds `b` hold every value of the task a reset can put on
    /// the wire, with the scene's random offsets `r`.
    fn validate_bounds(&self, r: &Randomization, b: &Bounds) -> Result<(), SceneError>;

    /// The point masses the task adds to the arm's world: they follow the arm's nodes in the
    /// state (and the observation), feel every environment force, and can be removed from it
    /// ([`StepView::remove_body`]). Their initial positions are replaced by
    /// [`ResetOptions::food_positions`]. None by default.
    fn bodies(&self) -> &[Food] {
        &[]
    }

    /// How many positions [`ResetOptions::target_positions`] replaces (none by default).
    fn target_count(&self) -> usize {
        0
    }

    /// The smallest and largest reward one step can pay when it achieves something (the
    /// caller widens the range by the step reward).
    fn achievement_range(&self) -> [f64; 2];

    /// An immaterial region of the task, for renderers (none by default).
    fn region(&self) -> Option<Mouth> {
        None
    }

    /// Moves every goal out of reach, so that an episode never ends inside the task (for
    /// benchmarks that measure the physics alone).
    fn make_endless(&mut self);

    /// Names of the values [`observe`](Task::observe) appends to the observation, after the
    /// state (none by default). Each must stay within the scene's observation bounds, which
    /// [`validate_bounds`](Task::validate_bounds), [`check_reset`](Task::check_reset) and
    /// [`check_saved`](Task::check_saved) see to.
    fn observation_names(&self) -> Vec<String> {
        Vec::new()
    }

    /// Writes the appended values of the observation, one per name.
    fn observe(&self, _t: &Self::Tracker, _out: &mut [f64]) {}

    /// A tracker before the first episode.
    fn tracker(&self) -> Self::Tracker;

    /// Draws this episode's randomised values (in a fixed order, whatever the options
    /// replace, so that overriding one quantity leaves the others' draws unchanged) and starts
    /// the episode in `t`.
    fn reset(&self, t: &mut Self::Tracker, d: &mut Draw<'_>);

    /// Refuses a reset whose values (drawn into `t`) lie outside the observation bounds; the
    /// state, bodies included, is checked by the caller first.
    fn check_reset(
        &self,
        _t: &Self::Tracker,
        _options: &ResetOptions,
        _bound: f64,
    ) -> Result<(), EnvError> {
        Ok(())
    }

    /// Checks the task on the state at the end of an action, recording what happened in
    /// `info` (whose lists the caller has emptied).
    fn check(&self, t: &mut Self::Tracker, s: &mut StepView<'_>, info: &mut StepInfo) -> Achieved;

    /// The tracker's progress as a saved state.
    fn save(&self, t: &Self::Tracker) -> TaskState;

    /// How many values each list of a saved state must have for this tracker.
    fn saved_lengths(&self, t: &Self::Tracker) -> SavedLengths;

    /// Refuses a saved state (of the right lengths) that this task could not be in.
    fn check_saved(&self, _t: &Self::Tracker, _s: &TaskState, _bound: f64) -> Result<(), EnvError> {
        Ok(())
    }

    /// Restores a checked saved state; `bodies_active` are the bodies' flags (all true on
    /// entry), false for a body the state has removed.
    fn restore(&self, t: &mut Self::Tracker, s: &TaskState, bodies_active: &mut [bool]);
}

/// What a check of the task found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Achieved {
    /// The reward of what was achieved, if anything was (it replaces the step reward).
    pub reward: Option<f64>,
    /// The task is complete: the episode terminates.
    pub complete: bool,
}

/// The lengths of a saved state's lists ([`TaskState`]); zero for a list a task does not use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SavedLengths {
    /// `eaten`.
    pub eaten: usize,
    /// `progress`.
    pub progress: usize,
    /// `accomplished`.
    pub accomplished: usize,
    /// `targets`.
    pub targets: usize,
}

/// What a task's reset draws from and writes to.
pub struct Draw<'a> {
    rng: &'a mut ChaCha8Rng,
    layout: Layout,
    /// The scene's randomisation.
    pub randomize: &'a Randomization,
    /// The reset's options.
    pub options: &'a ResetOptions,
    /// The episode's first state: the arm in place, the bodies at their nominal positions.
    pub state: &'a mut [f64],
}

impl<'a> Draw<'a> {
    /// What a reset of one env draws from.
    pub(crate) fn new(
        rng: &'a mut ChaCha8Rng,
        layout: Layout,
        randomize: &'a Randomization,
        options: &'a ResetOptions,
        state: &'a mut [f64],
    ) -> Self {
        Draw {
            rng,
            layout,
            randomize,
            options,
            state,
        }
    }

    /// `p` moved by a uniform draw from the box `b` (x first, then y); `p` itself without one
    /// (and then nothing is drawn).
    pub fn offset(&mut self, b: Option<OffsetBox>, p: [f64; 2]) -> [f64; 2] {
        offset(self.rng, b, p)
    }

    /// Puts body `k` at `p` in the first state (its velocity stays the scene's).
    pub fn place_body(&mut self, k: usize, p: [f64; 2]) {
        let o = self.layout.food_offset(k);
        self.state[o] = p[0];
        self.state[o + 1] = p[1];
    }
}

/// What a task's check reads of the state at the end of an action.
pub struct StepView<'a> {
    y: &'a [f64],
    layout: Layout,
    base: &'a Base,
    f32_hit_test: bool,
    bodies_active: &'a mut [bool],
}

impl<'a> StepView<'a> {
    /// The state `y` of an arm of `layout` on `base`; `bodies_active` are the task's bodies'
    /// flags; with `f32_hit_test` the arm's corners are rounded to `f32` for hit tests (the
    /// 2006 program's arithmetic).
    pub(crate) fn new(
        y: &'a [f64],
        layout: Layout,
        base: &'a Base,
        f32_hit_test: bool,
        bodies_active: &'a mut [bool],
    ) -> Self {
        StepView {
            y,
            layout,
            base,
            f32_hit_test,
            bodies_active,
        }
    }

    /// The position of body `k`.
    pub fn body_position(&self, k: usize) -> [f64; 2] {
        let o = self.layout.food_offset(k);
        [self.y[o], self.y[o + 1]]
    }

    /// Takes body `k` out of the world: it feels no force and does not move from now on.
    pub fn remove_body(&mut self, k: usize) {
        self.bodies_active[k] = false;
    }

    /// The arm's shape, for hit tests.
    pub fn arm(&self) -> ArmShape<'_> {
        let [upper0, lower0, _, _] = self.base.placement(self.y[0], self.y[1]);
        ArmShape {
            y: self.y,
            compartments: self.layout.compartments,
            upper0,
            lower0,
            round: self.f32_hit_test,
        }
    }
}

/// The arm's compartments at one state.
pub struct ArmShape<'a> {
    y: &'a [f64],
    compartments: usize,
    upper0: Vec2,
    lower0: Vec2,
    round: bool,
}

impl ArmShape<'_> {
    /// Node pair `j` of the arm: the base pair placed from `(θ, ω)`, the others from their
    /// state slots.
    fn node(&self, upper: bool, j: usize) -> Vec2 {
        let (y, c) = (self.y, self.compartments);
        match (upper, j) {
            (true, 0) => self.upper0,
            (false, 0) => self.lower0,
            (true, j) => Vec2::new(y[4 * j - 2], y[4 * j - 1]),
            (false, j) => Vec2::new(y[4 * (c + j) - 2], y[4 * (c + j) - 1]),
        }
    }

    /// True when `p` lies inside any compartment (see [`quad_contains`]).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        (1..=self.compartments).any(|j| {
            let q = [(true, j - 1), (true, j), (false, j), (false, j - 1)].map(|(u, k)| {
                let v = self.node(u, k);
                if self.round {
                    [v.x as f32 as f64, v.y as f32 as f64]
                } else {
                    [v.x, v.y]
                }
            });
            quad_contains(q, p)
        })
    }
}

/// The refusal of a reset that would put `what` outside the observation bounds.
pub(crate) fn outside_bounds(field: &str, what: String, bound: f64) -> EnvError {
    EnvError::InvalidOptions {
        field: field.to_string(),
        reason: format!(
            "{what} lies outside the observation bounds [-{bound:?}, {bound:?}] (the scene's \
             divergence_bound)"
        ),
    }
}

/// A saved state's refusal.
pub(crate) fn invalid_state(field: &str, reason: String) -> EnvError {
    EnvError::InvalidState {
        field: field.to_string(),
        reason,
    }
}

/// A uniform draw from `[lo, hi]`.
pub(crate) fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.gen::<f64>()
}

fn offset(rng: &mut ChaCha8Rng, b: Option<OffsetBox>, p: [f64; 2]) -> [f64; 2] {
    match b {
        Some(b) => {
            let d = v2([uniform(rng, b.x[0], b.x[1]), uniform(rng, b.y[0], b.y[1])]);
            [p[0] + d.x, p[1] + d.y]
        }
        None => p,
    }
}

/// Registers the tasks: makes [`TaskSpec`] (the scene's `task`, told apart by `kind`), the
/// matching [`Tracker`], and their dispatch to [`Task`].
macro_rules! tasks {
    ($($(#[$doc:meta])* $name:ident($spec:ty),)+) => {
        /// The task the agent is rewarded for: one variant per registered [`Task`], named by
        /// the scene's `kind`.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(tag = "kind", rename_all = "snake_case")]
        pub enum TaskSpec {
            $($(#[$doc])* $name($spec),)+
        }

        /// The per-episode progress of a scene's task (its [`Task::Tracker`]).
        #[derive(Debug, Clone)]
        pub enum Tracker {
            $($(#[$doc])* $name(<$spec as Task>::Tracker),)+
        }

        impl TaskSpec {
            /// Actions per episode before truncation.
            pub fn time_limit(&self) -> u64 {
                match self { $(TaskSpec::$name(t) => t.time_limit,)+ }
            }

            /// The time limit, to change it.
            pub fn time_limit_mut(&mut self) -> &mut u64 {
                match self { $(TaskSpec::$name(t) => &mut t.time_limit,)+ }
            }

            /// Reward of a step that achieves nothing.
            pub fn step_reward(&self) -> f64 {
                match self { $(TaskSpec::$name(t) => t.step_reward,)+ }
            }

            /// See [`Task::summary`].
            pub fn summary(&self) -> String {
                match self { $(TaskSpec::$name(t) => t.summary(),)+ }
            }

            /// See [`Task::validate`].
            pub fn validate(&self) -> Result<(), SceneError> {
                match self { $(TaskSpec::$name(t) => t.validate(),)+ }
            }

            /// See [`Task::validate_bounds`].
            pub fn validate_bounds(
                &self,
                r: &Randomization,
                b: &Bounds,
            ) -> Result<(), SceneError> {
                match self { $(TaskSpec::$name(t) => t.validate_bounds(r, b),)+ }
            }

            /// See [`Task::bodies`].
            pub fn bodies(&self) -> &[Food] {
                match self { $(TaskSpec::$name(t) => t.bodies(),)+ }
            }

            /// See [`Task::target_count`].
            pub fn target_count(&self) -> usize {
                match self { $(TaskSpec::$name(t) => t.target_count(),)+ }
            }

            /// Smallest and largest reward a single step can pay: the step reward or what
            /// the task pays for an achievement ([`Task::achievement_range`]).
            pub fn reward_range(&self) -> [f64; 2] {
                let [lo, hi] = match self { $(TaskSpec::$name(t) => t.achievement_range(),)+ };
                let step = self.step_reward();
                [lo.min(step), hi.max(step)]
            }

            /// See [`Task::region`].
            pub fn region(&self) -> Option<Mouth> {
                match self { $(TaskSpec::$name(t) => t.region(),)+ }
            }

            /// See [`Task::make_endless`].
            pub fn make_endless(&mut self) {
                match self { $(TaskSpec::$name(t) => t.make_endless(),)+ }
            }

            /// See [`Task::observation_names`].
            pub fn observation_names(&self) -> Vec<String> {
                match self { $(TaskSpec::$name(t) => t.observation_names(),)+ }
            }

            /// Why an episode ends when the task is complete ([`Task::COMPLETE`]).
            pub fn complete_reason(&self) -> EndReason {
                match self { $(TaskSpec::$name(_) => <$spec as Task>::COMPLETE,)+ }
            }

            /// A tracker before the first episode ([`Task::tracker`]).
            pub fn tracker(&self) -> Tracker {
                match self { $(TaskSpec::$name(t) => Tracker::$name(t.tracker()),)+ }
            }

            /// See [`Task::reset`].
            pub(crate) fn reset(&self, tracker: &mut Tracker, d: &mut Draw<'_>) {
                match (self, tracker) {
                    $((TaskSpec::$name(s), Tracker::$name(t)) => s.reset(t, d),)+
                    _ => unreachable!("a tracker follows its task"),
                }
            }

            /// See [`Task::check_reset`].
            pub(crate) fn check_reset(
                &self,
                tracker: &Tracker,
                options: &ResetOptions,
                bound: f64,
            ) -> Result<(), EnvError> {
                match (self, tracker) {
                    $((TaskSpec::$name(s), Tracker::$name(t)) => s.check_reset(t, options, bound),)+
                    _ => unreachable!("a tracker follows its task"),
                }
            }

            /// See [`Task::check`].
            pub(crate) fn check(
                &self,
                tracker: &mut Tracker,
                view: &mut StepView<'_>,
                info: &mut StepInfo,
            ) -> Achieved {
                match (self, tracker) {
                    $((TaskSpec::$name(s), Tracker::$name(t)) => s.check(t, view, info),)+
                    _ => unreachable!("a tracker follows its task"),
                }
            }

            /// See [`Task::observe`].
            pub(crate) fn observe(&self, tracker: &Tracker, out: &mut [f64]) {
                match (self, tracker) {
                    $((TaskSpec::$name(s), Tracker::$name(t)) => s.observe(t, out),)+
                    _ => unreachable!("a tracker follows its task"),
                }
            }

            /// See [`Task::save`].
            pub(crate) fn save(&self, tracker: &Tracker) -> TaskState {
                match (self, tracker) {
                    $((TaskSpec::$name(s), Tracker::$name(t)) => s.save(t),)+
                    _ => unreachable!("a tracker follows its task"),
                }
            }

            /// See [`Task::saved_lengths`].
            pub(crate) fn saved_lengths(&self, tracker: &Tracker) -> SavedLengths {
                match (self, tracker) {
                    $((TaskSpec::$name(s), Tracker::$name(t)) => s.saved_lengths(t),)+
                    _ => unreachable!("a tracker follows its task"),
                }
            }

            /// See [`Task::check_saved`].
            pub(crate) fn check_saved(
                &self,
                tracker: &Tracker,
                state: &TaskState,
                bound: f64,
            ) -> Result<(), EnvError> {
                match (self, tracker) {
                    $((TaskSpec::$name(s), Tracker::$name(t)) => s.check_saved(t, state, bound),)+
                    _ => unreachable!("a tracker follows its task"),
                }
            }

            /// See [`Task::restore`].
            pub(crate) fn restore(
                &self,
                tracker: &mut Tracker,
                state: &TaskState,
                bodies_active: &mut [bool],
            ) {
                match (self, tracker) {
                    $((TaskSpec::$name(s), Tracker::$name(t)) => s.restore(t, state, bodies_active),)+
                    _ => unreachable!("a tracker follows its task"),
                }
            }
        }
    };
}

// The registered tasks, one line each (see "How to add a task" above).
tasks! {
    /// Bring food into the mouth.
    Food(FoodTask),
    /// Touch targets with the arm.
    Target(TargetTask),
}
