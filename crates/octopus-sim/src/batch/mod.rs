//! Many environments of one scene stepped together, four at a time as the SIMD lanes of one
//! evaluation ([`EnvBatch`]).
//!
//! Each environment gives, bit for bit, what an [`Env`] of the same scene gives with the same
//! resets and actions (`tests/batch.rs`): every lane goes through the operations a lone arm
//! goes through, and keeps its own repulsion state. What runs in lanes is RK4 and symplectic
//! Euler on compiled kernels (every built-in scene); a scene integrated by an adaptive or
//! implicit method, whose step sizes and iterations differ from arm to arm, steps its
//! environments one after another, with the same interface.
//!
//! # Layout
//! - [`EnvBatch`]: the batch: per-environment reset, state, observation and outcome, and a
//!   step of every running environment from one flat action buffer.
//! - [`EnvBatchBuilder`]: an `EnvBatch` built a lane group at a time, for a scheduler that
//!   interleaves building a big batch with other work.
//! - [`BatchChunk`]: a run of whole lane groups, stepped on its own, so that a scheduler can
//!   spread a batch over threads or interleave it with other work ([`EnvBatch::chunks_mut`]).
//! - `group`: four environments as lanes (or one after another).
//!
//! # Example
//! ```
//! use octopus_sim::{EnvBatch, ResetOptions, Scene};
//! let mut batch = EnvBatch::new(Scene::builtin("food")?, 8)?;
//! for i in 0..batch.len() {
//!     batch.reset(i, Some(i as u64), &ResetOptions::default())?;
//! }
//! let a = batch.spec().action_space.len();
//! let actions = vec![0.5; batch.len() * a];
//! batch.step(&actions)?;
//! // Or in chunks (of whole lane groups), e.g. one per thread, each with its actions.
//! for mut chunk in batch.chunks_mut(4) {
//!     let envs = chunk.envs();
//!     chunk.step(&actions[envs.start * a..envs.end * a])?;
//! }
//! assert_eq!(batch.outcome(3).unwrap().info.elapsed_steps, 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod chunk;
mod group;

pub use chunk::{BatchChunk, ChunksMut};

use std::sync::Arc;

use crate::bodies::Layout;
use crate::dynamics::Dynamics;
use crate::error::{BatchError, SceneError};
use crate::forces::Base;
use crate::kernel::envs::{EnvsKernel, LANES};
use crate::kernel::Sweep;
use crate::scene::Scene;
use crate::{Env, EnvSpec, EnvState, EpisodeStatus, ResetInfo, ResetOptions, StepOutcome};
use group::Group;

/// What every environment of a batch shares: the scene and its compiled model.
#[derive(Debug, Clone)]
pub(crate) struct Shared {
    scene: Arc<Scene>,
    spec: Arc<EnvSpec>,
    layout: Layout,
    base: Base,
    initial: Vec<f64>,
    /// Length of one observation `D`: the state, then what the task appends.
    obs_len: usize,
    action_len: usize,
    /// The four-arm kernels, when the environments run as lanes.
    lanes: Option<EnvsKernel>,
    /// A fresh arm's repulsion state (lanes).
    sweep: Option<Sweep>,
    /// A fresh environment (stepped alone).
    template: Env,
}

/// `N` environments of one scene, stepped together.
///
/// The observations are one flat buffer `[N × D]`; a step takes one flat action buffer
/// `[N × A]` and advances every environment whose episode is running (the others are
/// skipped and keep their state: reset them when you like). A step can run in slices of
/// integrator steps ([`begin_step`](EnvBatch::begin_step),
/// [`continue_step`](EnvBatch::continue_step), [`abandon_step`](EnvBatch::abandon_step)),
/// whole or per [chunk](EnvBatch::chunks_mut). Nothing is allocated per step.
#[derive(Debug, Clone)]
pub struct EnvBatch {
    shared: Shared,
    groups: Vec<Group>,
    obs: Vec<f64>,
    len: usize,
}

impl EnvBatch {
    /// Environments of one group, stepped together (as SIMD lanes, or one after another):
    /// what a chunk of [`chunks_mut`](EnvBatch::chunks_mut)`(1)` holds at most, and so the
    /// smallest piece a step divides into (one integrator step of a group).
    pub const GROUP: usize = LANES;

    /// `count` (at least one) environments of `scene`, none started (reset each).
    pub fn new(scene: Scene, count: usize) -> Result<EnvBatch, SceneError> {
        let mut builder = EnvBatchBuilder::new(scene, count)?;
        while !builder.build_group() {}
        Ok(builder.finish())
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Never true (a batch has at least one environment).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The specification every environment shares.
    pub fn spec(&self) -> &EnvSpec {
        &self.shared.spec
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.shared.scene
    }

    /// True when the environments run as SIMD lanes (RK4 or symplectic Euler on compiled
    /// kernels), four at a time (a last group of fewer steps them one after another, which
    /// costs less); false when they all step one after another.
    pub fn in_lanes(&self) -> bool {
        self.shared.lanes.is_some()
    }

    /// Every observation, `[N × D]`, environment by environment.
    pub fn observations(&self) -> &[f64] {
        &self.obs
    }

    /// Environment `i`'s observation (as [`Env::observation`]).
    pub fn observation(&self, i: usize) -> &[f64] {
        let d = self.shared.obs_len;
        &self.obs[i * d..(i + 1) * d]
    }

    /// Environment `i`'s episode status.
    pub fn status(&self, i: usize) -> EpisodeStatus {
        self.groups[i / LANES].status(i % LANES)
    }

    /// Environment `i`'s outcome of the last step, `None` when it did not take part (its
    /// episode was not running) or has been reset or restored since.
    pub fn outcome(&self, i: usize) -> Option<&StepOutcome> {
        let r = self.groups[i / LANES].report(i % LANES);
        r.stepped.then_some(&r.outcome)
    }

    /// Starts an episode of environment `i` (as [`Env::reset`]).
    pub fn reset(
        &mut self,
        i: usize,
        seed: Option<u64>,
        options: &ResetOptions,
    ) -> Result<ResetInfo, BatchError> {
        self.all().reset(i, seed, options)
    }

    /// Environment `i`'s complete state (as [`Env::state`]).
    pub fn state(&self, i: usize) -> EnvState {
        self.groups[i / LANES].state(&self.shared, i % LANES, self.observation(i))
    }

    /// Restores environment `i`'s state (as [`Env::set_state`]).
    pub fn set_state(&mut self, i: usize, s: &EnvState) -> Result<(), BatchError> {
        self.all().set_state(i, s)
    }

    /// Checks `actions` (`[N × A]`) for a step, changing nothing: its length, and the action
    /// of every running environment.
    pub fn check_actions(&self, actions: &[f64]) -> Result<(), BatchError> {
        chunk::check(&self.shared, &self.groups, 0, self.len, actions)
    }

    /// Steps every running environment with its action from `actions` (`[N × A]`); the others
    /// are skipped. All or nothing: on a refused action no environment changes.
    pub fn step(&mut self, actions: &[f64]) -> Result<(), BatchError> {
        self.all().step(actions)
    }

    /// Starts a step that [`continue_step`](EnvBatch::continue_step) advances in slices (see
    /// [`Env::begin_step`]).
    pub fn begin_step(&mut self, actions: &[f64]) -> Result<(), BatchError> {
        self.all().begin_step(actions)
    }

    /// Advances the step under way by at most `budget` integrator steps of every
    /// environment; true once the step is complete (at once when none is under way).
    pub fn continue_step(&mut self, budget: u32) -> Result<bool, BatchError> {
        self.all().continue_step(budget)
    }

    /// Gives up the step under way (see [`Env::abandon_step`]); false when none was.
    pub fn abandon_step(&mut self) -> bool {
        self.all().abandon_step()
    }

    /// Ends environment `i`'s episode now, as [`Env::end_episode`] does (e.g. after a step
    /// of several chunks was cut off part-way): a running episode is over and waits for
    /// [`reset`](EnvBatch::reset). A step under way is abandoned first.
    pub fn end_episode(&mut self, i: usize) {
        self.abandon_step();
        self.groups[i / LANES].end_episode(i % LANES);
    }

    /// Ends every environment's episode now (see [`end_episode`](EnvBatch::end_episode)).
    pub fn end_episodes(&mut self) {
        self.abandon_step();
        for (g, group) in self.groups.iter_mut().enumerate() {
            for l in 0..(self.len - g * LANES).min(LANES) {
                group.end_episode(l);
            }
        }
    }

    /// Derivative evaluations made so far (one per group of lanes, or per environment stepped
    /// alone), for benchmarks.
    pub fn evaluations(&self) -> u64 {
        self.groups.iter().map(Group::evaluations).sum()
    }

    /// The batch as consecutive chunks of about `envs` environments each (rounded up to whole
    /// lane groups of four; the last may be shorter), each stepped on its own: by different
    /// threads, or in turns with other work.
    pub fn chunks_mut(&mut self, envs: usize) -> ChunksMut<'_> {
        ChunksMut::new(
            &self.shared,
            &mut self.groups,
            &mut self.obs,
            self.len,
            envs.max(1).div_ceil(LANES),
        )
    }

    /// The whole batch as one chunk.
    fn all(&mut self) -> BatchChunk<'_> {
        BatchChunk::new(&self.shared, &mut self.groups, &mut self.obs, 0, self.len)
    }
}

/// An [`EnvBatch`] built a group at a time, so that a scheduler can interleave building a
/// big batch (hundreds of megabytes of arms) with other work: [`new`](EnvBatchBuilder::new)
/// checks the scene and builds its model, each [`build_group`](EnvBatchBuilder::build_group)
/// builds up to [`EnvBatch::GROUP`] environments, [`finish`](EnvBatchBuilder::finish) gives
/// the batch.
#[derive(Debug)]
pub struct EnvBatchBuilder {
    shared: Shared,
    groups: Vec<Group>,
    len: usize,
}

impl EnvBatchBuilder {
    /// A builder of `count` (at least one) environments of `scene`.
    pub fn new(scene: Scene, count: usize) -> Result<EnvBatchBuilder, SceneError> {
        let count = count.max(1);
        let template = Env::new(scene)?;
        let (scene, spec) = template.shared();
        let dynamics: &Dynamics = template.dynamics();
        let layout = dynamics.layout;
        let in_lanes = scene.integrator.method.in_kernel_layout();
        let kernel = dynamics.kernel().filter(|_| in_lanes);
        let shared = Shared {
            layout,
            base: dynamics.base,
            initial: template.initial().to_vec(),
            obs_len: spec.observation_space.len(),
            action_len: 3 * layout.compartments,
            lanes: kernel.map(|k| k.for_envs(&dynamics.base, layout)),
            sweep: kernel.and_then(|k| k.sweep_for_envs()),
            scene,
            spec,
            template,
        };
        Ok(EnvBatchBuilder {
            groups: Vec::with_capacity(count.div_ceil(LANES)),
            shared,
            len: count,
        })
    }

    /// Builds the next group; true once every group is built (at once, then).
    pub fn build_group(&mut self) -> bool {
        let built = LANES * self.groups.len();
        if built < self.len {
            let count = (self.len - built).min(LANES);
            self.groups.push(Group::new(&self.shared, count));
        }
        LANES * self.groups.len() >= self.len
    }

    /// The batch; groups not built yet are built now.
    pub fn finish(mut self) -> EnvBatch {
        while !self.build_group() {}
        EnvBatch {
            obs: self.shared.template.observation().repeat(self.len),
            shared: self.shared,
            groups: self.groups,
            len: self.len,
        }
    }
}
