//! The environment: a scene brought to life with Gymnasium's reset / step shape.

mod spaces;
mod state;
mod types;

pub use spaces::{BoxSpace, EnvSpec};
pub use types::*;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::dynamics::Dynamics;
use crate::error::{EnvError, SceneError};
use crate::integrators::{ActionProgress, Integrator, Stepper};
use crate::math::{v2, Vec2};
use crate::scene::{OffsetBox, Scene, TaskSpec};
use crate::task::{quad_contains, FoodTracker, TargetTracker, Tracker};
use std::sync::Arc;

/// An octopus arm environment built from one scene.
///
/// ```
/// use octopus_sim::{Env, ResetOptions, Scene};
/// let mut env = Env::new(Scene::builtin("food")?)?;
/// env.reset(Some(7), &ResetOptions::default())?;
/// let action = vec![0.5; env.spec().action_space.len()];
/// let out = env.step(&action)?;
/// assert_eq!(env.observation().len(), 106);
/// assert!(!out.terminated);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Env {
    // NOTE: the scene and the spec (with a name per observation element) are shared, not
    // copied, by the clones a batch is made of: for a long arm they are a third of an env.
    scene: Arc<Scene>,
    spec: Arc<EnvSpec>,
    dynamics: Dynamics,
    stepper: Stepper,
    /// The current state (= observation).
    y: Vec<f64>,
    /// The state before the current step, restored on divergence.
    y_prev: Vec<f64>,
    /// The activations before the current step, restored when a step is abandoned.
    activation_prev: Vec<f64>,
    /// The step under way between [`Env::begin_step`] and its completion.
    pending: Option<ActionProgress>,
    /// The scene's initial state, before any per-reset randomisation.
    initial: Vec<f64>,
    tracker: Tracker,
    status: EpisodeStatus,
    elapsed: u64,
    seed: u64,
    episode: u64,
    has_reset: bool,
}

impl Env {
    /// Validates `scene` and builds its env. The observation is the scene's initial state, but
    /// `step` needs a [`reset`](Env::reset) first.
    pub fn new(scene: Scene) -> Result<Env, SceneError> {
        scene.validate()?;
        let dynamics = Dynamics::new(&scene);
        let layout = dynamics.layout;
        let mut initial = vec![0.0; layout.state_len()];
        initial[0] = dynamics.base.theta0;
        let pairs = &scene.arm.pairs;
        let c = layout.compartments;
        for (j, pair) in pairs.iter().enumerate().skip(1) {
            put(
                &mut initial,
                2 + 4 * (j - 1),
                pair.upper.position,
                pair.upper.velocity,
            );
            put(
                &mut initial,
                2 + 4 * (c + j - 1),
                pair.lower.position,
                pair.lower.velocity,
            );
        }
        let tracker = match &scene.task {
            TaskSpec::Food(f) => {
                for (k, food) in f.food.iter().enumerate() {
                    put(
                        &mut initial,
                        layout.food_offset(k),
                        food.position,
                        food.velocity,
                    );
                }
                Tracker::Food(FoodTracker::new(f))
            }
            TaskSpec::Target(t) => Tracker::Target(TargetTracker::new(t)),
        };
        let spec = Arc::new(EnvSpec::new(&scene, &layout));
        let stepper = Stepper::new(&scene.integrator, &dynamics);
        Ok(Env {
            spec,
            stepper,
            y: initial.clone(),
            y_prev: initial.clone(),
            activation_prev: dynamics.activation.clone(),
            pending: None,
            initial,
            tracker,
            dynamics,
            scene: Arc::new(scene),
            status: EpisodeStatus::NotStarted,
            elapsed: 0,
            seed: 0,
            episode: 0,
            has_reset: false,
        })
    }

    /// The env's specification (spaces, limits, variant).
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// The scene the env was built from.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The current observation: `[θ, ω, (x, y, vx, vy) of upper nodes 1..C, of lower nodes
    /// 1..C, of each food]`. Always finite. Eaten food keeps the entries it had when eaten.
    pub fn observation(&self) -> &[f64] {
        &self.y
    }

    /// Where the env is in its episode.
    pub fn status(&self) -> EpisodeStatus {
        self.status
    }

    /// The model (particles, force terms), for diagnostics and benchmarks.
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }

    /// Derivative evaluations the integrator has made since the env was built (for
    /// benchmarks).
    pub fn integrator_evaluations(&self) -> u64 {
        self.stepper.evaluations()
    }

    /// Starts an episode. With a seed, the episode generator restarts from it; without one, the
    /// next episode of the current seed is drawn. Randomisation ranges of the scene are drawn
    /// in a fixed order (base angle, each food, each target) whatever the options replace, so
    /// overriding one quantity leaves the others' draws unchanged.
    pub fn reset(
        &mut self,
        seed: Option<u64>,
        options: &ResetOptions,
    ) -> Result<ResetInfo, EnvError> {
        self.check_options(options)?;
        self.pending = None;
        match seed {
            Some(s) => {
                self.seed = s;
                self.episode = 0;
            }
            None if self.has_reset => self.episode += 1,
            None => {}
        }
        self.has_reset = true;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(self.episode);
        let rand = self.scene.randomize;
        let drawn_angle = rand.base_angle.map(|[lo, hi]| uniform(&mut rng, lo, hi));
        let angle = options.base_angle.or(drawn_angle).unwrap_or(0.0);

        self.y.copy_from_slice(&self.initial);
        self.rotate_arm(angle);
        let layout = self.dynamics.layout;
        match &mut self.tracker {
            Tracker::Food(t) => {
                let TaskSpec::Food(task) = &self.scene.task else {
                    unreachable!("tracker follows the task")
                };
                for (k, food) in task.food.iter().enumerate() {
                    let drawn = offset(&mut rng, rand.food_offset, food.position);
                    let p = options.food_positions.as_ref().map_or(drawn, |ps| ps[k]);
                    let o = layout.food_offset(k);
                    self.y[o] = p[0];
                    self.y[o + 1] = p[1];
                }
                t.reset();
            }
            Tracker::Target(t) => {
                let drawn: Vec<[f64; 2]> = t
                    .nominal
                    .iter()
                    .map(|p| offset(&mut rng, rand.target_offset, *p))
                    .collect();
                let positions = options.target_positions.as_ref().unwrap_or(&drawn);
                t.reset(positions);
            }
        }
        self.dynamics.bodies.active.fill(true);
        self.dynamics.activation.fill(0.0);
        self.elapsed = 0;
        self.status = EpisodeStatus::Running;
        Ok(ResetInfo {
            seed: self.seed,
            episode: self.episode,
        })
    }

    fn check_options(&self, o: &ResetOptions) -> Result<(), EnvError> {
        let bad = |field: &str, reason: String| EnvError::InvalidOptions {
            field: field.to_string(),
            reason,
        };
        if let Some(a) = o.base_angle {
            if !a.is_finite() {
                return Err(bad("base_angle", format!("{a} is not a finite number")));
            }
        }
        let lists = [
            ("food_positions", &o.food_positions, self.scene.food_count()),
            (
                "target_positions",
                &o.target_positions,
                self.scene.target_count(),
            ),
        ];
        for (field, list, expected) in lists {
            if let Some(ps) = list {
                if ps.len() != expected {
                    return Err(bad(
                        field,
                        format!("has {} positions, expected {expected}", ps.len()),
                    ));
                }
                if let Some(i) = ps
                    .iter()
                    .position(|p| !p[0].is_finite() || !p[1].is_finite())
                {
                    return Err(bad(field, format!("position {i} is not finite")));
                }
            }
        }
        Ok(())
    }

    /// Turns the arm (not the food) rigidly by `angle` about the base centre.
    fn rotate_arm(&mut self, angle: f64) {
        if angle == 0.0 {
            return;
        }
        let (s, c) = angle.sin_cos();
        let rot = |v: Vec2| Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y);
        let center = self.dynamics.base.center;
        self.y[0] += angle;
        for slot in 0..2 * self.dynamics.layout.compartments {
            let o = 2 + 4 * slot;
            let p = center + rot(Vec2::new(self.y[o], self.y[o + 1]) - center);
            let v = rot(Vec2::new(self.y[o + 2], self.y[o + 3]));
            self.y[o..o + 4].copy_from_slice(&[p.x, p.y, v.x, v.y]);
        }
    }

    fn check_action(&self, action: &[f64]) -> Result<(), EnvError> {
        let expected = self.dynamics.activation.len();
        if action.len() != expected {
            return Err(EnvError::ActionLength {
                got: action.len(),
                expected,
            });
        }
        for (index, &value) in action.iter().enumerate() {
            if !value.is_finite() {
                return Err(EnvError::ActionNotFinite { index, value });
            }
            if !(0.0..=1.0).contains(&value) {
                return Err(EnvError::ActionOutOfRange { index, value });
            }
        }
        Ok(())
    }

    /// Applies one action (`[dorsal, transversal, ventral]` per compartment, base to tip, each
    /// in `[0, 1]`) for `steps_per_action` integrator steps, then checks the task once.
    pub fn step(&mut self, action: &[f64]) -> Result<StepOutcome, EnvError> {
        self.begin_step(action)?;
        loop {
            if let Some(outcome) = self.continue_step(u32::MAX)? {
                return Ok(outcome);
            }
        }
    }

    /// Starts a step that [`Env::continue_step`] then advances in slices, so that a caller
    /// can bound how long it computes at a time (and stop between slices with
    /// [`Env::abandon_step`]). The checks are those of [`Env::step`]; on error nothing
    /// changes. Stepping in slices gives bit for bit what [`Env::step`] gives.
    ///
    /// While the step is under way the state is between two actions: [`Env::observation`]
    /// and [`Env::state`] show it, and should not be used until the step completes.
    /// [`Env::reset`] and [`Env::set_state`] discard a step under way.
    pub fn begin_step(&mut self, action: &[f64]) -> Result<(), EnvError> {
        if self.pending.is_some() {
            return Err(EnvError::StepUnderWay);
        }
        match self.status {
            EpisodeStatus::NotStarted => return Err(EnvError::NoEpisode),
            EpisodeStatus::Over => return Err(EnvError::EpisodeOver),
            EpisodeStatus::Running => {}
        }
        self.check_action(action)?;
        self.activation_prev
            .copy_from_slice(&self.dynamics.activation);
        self.dynamics.activation.copy_from_slice(action);
        self.y_prev.copy_from_slice(&self.y);
        self.pending = Some(ActionProgress::default());
        Ok(())
    }

    /// Advances the step under way by at most `budget` integrator steps (at least one; for an
    /// adaptive integrator, attempted steps). Returns the outcome once the action is
    /// complete, `None` while more is left.
    pub fn continue_step(&mut self, budget: u32) -> Result<Option<StepOutcome>, EnvError> {
        let Some(progress) = self.pending.as_mut() else {
            return Err(EnvError::NoStepUnderWay);
        };
        let i = self.scene.integrator;
        let done = self.stepper.advance_slice(
            &mut self.dynamics,
            &mut self.y,
            i.step,
            i.steps_per_action,
            progress,
            budget,
        );
        if !done {
            return Ok(None);
        }
        self.pending = None;
        Ok(Some(self.finish_step()))
    }

    /// Integrator steps the step under way has taken so far (`None` when there is none).
    pub fn step_progress(&self) -> Option<u32> {
        self.pending.map(|p| p.steps_taken)
    }

    /// Gives up the step under way: the state and the activations are those from before
    /// the step, and the episode is over (call [`Env::reset`]). Returns false when no step
    /// was under way.
    ///
    /// NOTE: the episode ends because solver state that is not part of [`EnvState`] (the
    /// repulsion's sort order, an adaptive integrator's step size) has moved with the
    /// abandoned work, so carrying on would not reproduce an uninterrupted run.
    pub fn abandon_step(&mut self) -> bool {
        if self.pending.take().is_none() {
            return false;
        }
        self.y.copy_from_slice(&self.y_prev);
        self.dynamics
            .activation
            .copy_from_slice(&self.activation_prev);
        self.status = EpisodeStatus::Over;
        true
    }

    /// Ends the episode now, as a caller that gives up on it does (e.g. a batch whose step was
    /// cut off part-way): a step under way is abandoned, and the env waits for
    /// [`Env::reset`]. Does nothing before the first reset.
    pub fn end_episode(&mut self) {
        self.abandon_step();
        if self.status == EpisodeStatus::Running {
            self.status = EpisodeStatus::Over;
        }
    }

    /// The end of a step: divergence, the task, the time limit.
    fn finish_step(&mut self) -> StepOutcome {
        self.elapsed += 1;
        let mut info = StepInfo {
            elapsed_steps: self.elapsed,
            eaten: Vec::new(),
            targets_hit: Vec::new(),
            reason: None,
        };
        let step_reward = self.scene.task.step_reward();
        if self.diverged() {
            // NOTE: the last good state stays the observation, so no NaN ever leaves the env.
            self.y.copy_from_slice(&self.y_prev);
            self.status = EpisodeStatus::Over;
            info.reason = Some(EndReason::Diverged);
            return StepOutcome {
                reward: step_reward,
                terminated: true,
                truncated: false,
                info,
            };
        }
        let (achieved, done) = self.check_task(&mut info);
        let terminated = done;
        let truncated = !terminated && self.elapsed >= self.scene.task.time_limit();
        if terminated || truncated {
            self.status = EpisodeStatus::Over;
            info.reason = Some(match (&self.tracker, terminated) {
                (Tracker::Food(_), true) => EndReason::AllFoodEaten,
                (Tracker::Target(_), true) => EndReason::ObjectiveAccomplished,
                (_, false) => EndReason::TimeLimit,
            });
        }
        StepOutcome {
            reward: achieved.unwrap_or(step_reward),
            terminated,
            truncated,
            info,
        }
    }

    fn diverged(&self) -> bool {
        let bound = self.scene.divergence_bound;
        self.y.iter().any(|x| !x.is_finite() || x.abs() > bound)
    }

    /// Checks the task on the current state: the reward achieved (if any) and whether the task
    /// is complete.
    fn check_task(&mut self, info: &mut StepInfo) -> (Option<f64>, bool) {
        let layout = self.dynamics.layout;
        match &mut self.tracker {
            Tracker::Food(t) => {
                let y = &self.y;
                let reward = t.check(
                    |k| {
                        let o = layout.food_offset(k);
                        [y[o], y[o + 1]]
                    },
                    &mut info.eaten,
                );
                for &k in &info.eaten {
                    self.dynamics.bodies.active[layout.food(k)] = false;
                }
                (reward, t.all_eaten())
            }
            Tracker::Target(t) => {
                self.dynamics.load(&self.y);
                let pos = &self.dynamics.bodies.pos;
                let round = self.scene.resolved_laws().f32_hit_test;
                let inside = |p: [f64; 2]| {
                    (1..=layout.compartments).any(|j| {
                        let q = [
                            layout.upper(j - 1),
                            layout.upper(j),
                            layout.lower(j),
                            layout.lower(j - 1),
                        ]
                        .map(|i| {
                            let v = pos[i];
                            if round {
                                [v.x as f32 as f64, v.y as f32 as f64]
                            } else {
                                [v.x, v.y]
                            }
                        });
                        quad_contains(q, p)
                    })
                };
                let hit = t.check(&inside);
                let reward = hit.map(|i| {
                    info.targets_hit.push(i);
                    t.rewards[i]
                });
                (reward, t.done())
            }
        }
    }
}

fn put(y: &mut [f64], o: usize, p: [f64; 2], v: [f64; 2]) {
    y[o..o + 4].copy_from_slice(&[p[0], p[1], v[0], v[1]]);
}

fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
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
