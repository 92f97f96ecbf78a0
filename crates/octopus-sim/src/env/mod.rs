//! The environment: a scene brought to life with Gymnasium's reset / step shape.

mod episode;
mod spaces;
mod state;
mod types;

pub use spaces::{BoxSpace, EnvSpec};
pub use types::*;

pub(crate) use episode::{Episode, Model};

use crate::dynamics::Dynamics;
use crate::error::{EnvError, SceneError};
use crate::integrators::{ActionProgress, Stepper};
use crate::scene::Scene;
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
    /// The state in the kernels' own layout while a step integrates there.
    arrays: Option<Vec<f64>>,
    /// The activations before the current step, restored when a step is abandoned.
    activation_prev: Vec<f64>,
    /// The step under way between [`Env::begin_step`] and its completion.
    pending: Option<ActionProgress>,
    /// The scene's initial state, before any per-reset randomisation.
    initial: Vec<f64>,
    /// The observation when the task appends values to the state (see
    /// [`Env::observation`]), kept up to date at every episode event; empty otherwise, so
    /// that the 2006 observation (the state itself) costs no copy.
    obs: Vec<f64>,
    episode: Episode,
}

impl Env {
    /// Validates `scene` and builds its env. The observation is the scene's initial state, but
    /// `step` needs a [`reset`](Env::reset) first.
    pub fn new(scene: Scene) -> Result<Env, SceneError> {
        scene.validate()?;
        let dynamics = Dynamics::new(&scene);
        let layout = dynamics.layout;
        let initial = Episode::initial_state(&scene, layout, dynamics.base.theta0);
        let episode = Episode::new(&scene);
        let spec = Arc::new(EnvSpec::new(&scene, &layout));
        let mut obs = Vec::new();
        if spec.observation_space.len() > initial.len() {
            obs = vec![0.0; spec.observation_space.len()];
            obs[..initial.len()].copy_from_slice(&initial);
            scene
                .task
                .observe(&episode.tracker, &mut obs[initial.len()..]);
        }
        // NOTE: methods that update the state entry by entry integrate in the kernels' own
        // layout (the same bits, fewer copies per evaluation); the others in the observation's
        // (ROS2 with the arm's declared Jacobian structure).
        let arrays = if scene.integrator.method.in_kernel_layout() {
            dynamics.arrays_len()
        } else {
            None
        };
        let stepper = match arrays {
            Some(len) => Stepper::new(&scene.integrator, len),
            None => Stepper::for_system(&scene.integrator, &dynamics),
        };
        Ok(Env {
            spec,
            stepper,
            y: initial.clone(),
            y_prev: initial.clone(),
            arrays: arrays.map(|n| vec![0.0; n]),
            activation_prev: dynamics.activation.clone(),
            pending: None,
            initial,
            obs,
            episode,
            dynamics,
            scene: Arc::new(scene),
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
    /// 1..C, of each food]` (the state), then whatever the task appends (the target
    /// positions of a target task with `observe_targets`). Always finite, within the
    /// observation space's bounds. Eaten food keeps the entries it had when eaten.
    pub fn observation(&self) -> &[f64] {
        if self.obs.is_empty() {
            &self.y
        } else {
            &self.obs
        }
    }

    /// Brings the observation up to date with the state and the task.
    fn refresh_observation(&mut self) {
        if self.obs.is_empty() {
            return;
        }
        let n = self.y.len();
        self.obs[..n].copy_from_slice(&self.y);
        self.scene
            .task
            .observe(&self.episode.tracker, &mut self.obs[n..]);
    }

    /// Where the env is in its episode.
    pub fn status(&self) -> EpisodeStatus {
        self.episode.status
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
        let model = Model {
            scene: &self.scene,
            layout: self.dynamics.layout,
            base: &self.dynamics.base,
            initial: &self.initial,
        };
        let info = self.episode.reset(
            &model,
            seed,
            options,
            &mut self.y,
            &mut self.dynamics.bodies.active,
            &mut self.dynamics.activation,
        )?;
        self.pending = None;
        self.refresh_observation();
        Ok(info)
    }

    /// Checks what [`begin_step`](Env::begin_step) checks, changing nothing.
    pub(crate) fn check_step(&self, action: &[f64]) -> Result<(), EnvError> {
        if self.pending.is_some() {
            return Err(EnvError::StepUnderWay);
        }
        self.episode.check_step(&self.model(), action)
    }

    /// The shared scene and spec.
    pub(crate) fn shared(&self) -> (Arc<Scene>, Arc<EnvSpec>) {
        (self.scene.clone(), self.spec.clone())
    }

    /// The scene's initial state.
    pub(crate) fn initial(&self) -> &[f64] {
        &self.initial
    }

    /// What the episode logic reads of the model.
    fn model(&self) -> Model<'_> {
        Model {
            scene: &self.scene,
            layout: self.dynamics.layout,
            base: &self.dynamics.base,
            initial: &self.initial,
        }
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
        self.episode.check_step(&self.model(), action)?;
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
        let done = self.dynamics.advance_slice(
            &mut self.stepper,
            &mut self.y,
            self.arrays.as_deref_mut(),
            (i.step, i.steps_per_action),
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
        self.episode.status = EpisodeStatus::Over;
        self.refresh_observation();
        true
    }

    /// Ends the episode now, as a caller that gives up on it does (e.g. a batch whose step was
    /// cut off part-way): a step under way is abandoned, and the env waits for
    /// [`Env::reset`]. Does nothing before the first reset.
    pub fn end_episode(&mut self) {
        self.abandon_step();
        if self.episode.status == EpisodeStatus::Running {
            self.episode.status = EpisodeStatus::Over;
        }
    }

    /// The end of a step: divergence, the task, the time limit.
    fn finish_step(&mut self) -> StepOutcome {
        let mut info = StepInfo {
            elapsed_steps: 0,
            eaten: Vec::new(),
            targets_hit: Vec::new(),
            reason: None,
        };
        let model = Model {
            scene: &self.scene,
            layout: self.dynamics.layout,
            base: &self.dynamics.base,
            initial: &self.initial,
        };
        let (reward, terminated, truncated) = self.episode.finish_step(
            &model,
            &mut self.y,
            &self.y_prev,
            &mut self.dynamics.bodies.active,
            &mut info,
        );
        self.refresh_observation();
        StepOutcome {
            reward,
            terminated,
            truncated,
            info,
        }
    }
}
