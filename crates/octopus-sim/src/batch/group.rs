//! Up to four environments stepped together: as the lanes of one evaluation (four of them,
//! RK4 and symplectic Euler on compiled kernels), or one after another (every other scene,
//! and a batch's last group when it is partial).

use super::Shared;
use crate::env::{Episode, Model};
use crate::error::{BatchError, EnvError};
use crate::integrators::{ActionProgress, CoordinateRun, Integrator, OdeSystem, Stepper};
use crate::kernel::envs::{Scratch, Sweeps, LANES};
use crate::kernel::Sweep;
use crate::{Env, EnvState, EpisodeStatus, ResetInfo, ResetOptions, StepInfo, StepOutcome};

/// One group of environments.
#[derive(Debug, Clone)]
pub(crate) enum Group {
    /// Four lanes of one evaluation.
    Lanes(Box<LaneGroup>),
    /// Environments stepped one after another.
    Each(Vec<Lone>),
}

/// What a step did to one environment.
#[derive(Debug, Clone)]
pub(crate) struct Report {
    /// The last step's outcome (its lists reused from step to step).
    pub outcome: StepOutcome,
    /// The environment took part in the last step (it was running).
    pub stepped: bool,
}

impl Report {
    fn new(capacity: usize) -> Self {
        Report {
            outcome: StepOutcome {
                reward: 0.0,
                terminated: false,
                truncated: false,
                info: StepInfo {
                    elapsed_steps: 0,
                    eaten: Vec::with_capacity(capacity),
                    targets_hit: Vec::with_capacity(capacity),
                    reason: None,
                },
            },
            stepped: false,
        }
    }
}

/// An environment of a [`LaneGroup`]: everything but its physics state.
#[derive(Debug, Clone)]
pub(crate) struct LaneEnv {
    episode: Episode,
    activation: Vec<f64>,
    activation_prev: Vec<f64>,
    /// Per particle (the reference's numbering): false for eaten food.
    active: Vec<bool>,
    report: Report,
}

/// Four environments as the lanes of one state `[entry][lane]`.
#[derive(Debug, Clone)]
pub(crate) struct LaneGroup {
    /// Real environments (the rest of the lanes are padding, held at the initial state).
    envs: Vec<LaneEnv>,
    y: Vec<f64>,
    stepper: Stepper,
    scratch: Scratch,
    sweeps: [Option<Sweep>; LANES],
    progress: Option<ActionProgress>,
    /// One lane's state.
    column: Vec<f64>,
}

/// An environment stepped alone.
#[derive(Debug, Clone)]
pub(crate) struct Lone {
    env: Env,
    report: Report,
}

impl Group {
    /// A group of `count` (1 to 4) fresh environments of `shared`'s scene.
    pub fn new(shared: &Shared, count: usize) -> Self {
        let capacity = shared.scene.food_count().max(shared.scene.target_count());
        match &shared.lanes {
            // NOTE: a partial group steps its environments alone: one or two lone arms cost
            // less than four lanes, three about the same (`batch_throughput --fixed`).
            Some(kernel) if count == LANES => {
                let d = shared.layout.state_len();
                // NOTE: each built, not cloned: a clone would lose the lists' room.
                let env = || LaneEnv {
                    episode: Episode::new(&shared.scene),
                    activation: vec![0.0; shared.action_len],
                    activation_prev: vec![0.0; shared.action_len],
                    active: vec![true; shared.layout.particles()],
                    report: Report::new(capacity),
                };
                let mut y = vec![0.0; LANES * d];
                for (k, v) in shared.initial.iter().enumerate() {
                    y[LANES * k..LANES * k + LANES].fill(*v);
                }
                Group::Lanes(Box::new(LaneGroup {
                    envs: (0..count).map(|_| env()).collect(),
                    y,
                    stepper: Stepper::new(&shared.scene.integrator, LANES * d),
                    scratch: kernel.scratch(),
                    sweeps: std::array::from_fn(|_| shared.sweep.clone()),
                    progress: None,
                    column: vec![0.0; d],
                }))
            }
            _ => Group::Each(
                (0..count)
                    .map(|_| Lone {
                        env: shared.template.clone(),
                        report: Report::new(capacity),
                    })
                    .collect(),
            ),
        }
    }

    /// Environment `i`'s episode status.
    pub fn status(&self, i: usize) -> EpisodeStatus {
        match self {
            Group::Lanes(g) => g.envs[i].episode.status,
            Group::Each(v) => v[i].env.status(),
        }
    }

    /// Environment `i`'s report of the last step.
    pub fn report(&self, i: usize) -> &Report {
        match self {
            Group::Lanes(g) => &g.envs[i].report,
            Group::Each(v) => &v[i].report,
        }
    }

    /// True while a step is under way.
    pub fn stepping(&self) -> bool {
        match self {
            Group::Lanes(g) => g.progress.is_some(),
            Group::Each(v) => v.iter().any(|e| e.env.step_progress().is_some()),
        }
    }

    /// Checks environment `i`'s action if it is running (its step would be skipped
    /// otherwise).
    pub fn check(&self, shared: &Shared, i: usize, action: &[f64]) -> Result<(), EnvError> {
        match self {
            Group::Lanes(g) => {
                let e = &g.envs[i];
                if e.episode.status != EpisodeStatus::Running {
                    return Ok(());
                }
                e.episode.check_step(&shared.model(), action)
            }
            Group::Each(v) => {
                let env = &v[i].env;
                if env.status() != EpisodeStatus::Running {
                    return Ok(());
                }
                env.check_step(action)
            }
        }
    }

    /// Starts a step of every running environment with its action from `actions` (`A`
    /// values each, checked with [`check`](Self::check)); the others are skipped.
    pub fn begin(&mut self, shared: &Shared, actions: &[f64]) {
        let a = shared.action_len;
        match self {
            Group::Lanes(g) => {
                let s = &mut g.scratch;
                s.act.fill(0.0);
                for (l, (e, action)) in g.envs.iter_mut().zip(actions.chunks_exact(a)).enumerate() {
                    e.report.stepped = e.episode.status == EpisodeStatus::Running;
                    if !e.report.stepped {
                        continue;
                    }
                    e.activation_prev.copy_from_slice(&e.activation);
                    e.activation.copy_from_slice(action);
                    for (k, v) in e.activation.iter().enumerate() {
                        s.act[LANES * k + l] = *v;
                    }
                    let arm = 2 * (shared.layout.compartments + 1);
                    for (k, live) in e.active[arm..].iter().enumerate() {
                        s.food[LANES * k + l] = if *live { 1.0 } else { 0.0 };
                    }
                }
                g.progress = Some(ActionProgress::default());
            }
            Group::Each(v) => {
                for (e, action) in v.iter_mut().zip(actions.chunks_exact(a)) {
                    e.report.stepped = e.env.status() == EpisodeStatus::Running;
                    if e.report.stepped {
                        e.env.begin_step(action).expect("the action was checked");
                    }
                }
            }
        }
    }

    /// Advances the step under way by at most `budget` integrator steps; true once every
    /// environment's action is complete. `obs` holds the group's observations (`D` values
    /// each): the states before the step until it completes.
    pub fn advance(&mut self, shared: &Shared, obs: &mut [f64], budget: u32) -> bool {
        match self {
            Group::Lanes(g) => g.advance(shared, obs, budget),
            Group::Each(v) => {
                let d = shared.obs_len;
                let mut done = true;
                for (e, o) in v.iter_mut().zip(obs.chunks_exact_mut(d)) {
                    if e.env.step_progress().is_none() {
                        continue;
                    }
                    match e.env.continue_step(budget).expect("a step is under way") {
                        Some(out) => {
                            e.report.outcome = out;
                            o.copy_from_slice(e.env.observation());
                        }
                        None => done = false,
                    }
                }
                done
            }
        }
    }

    /// Gives up the step under way (see [`Env::abandon_step`]): the environments that were
    /// stepping are back at their states before it, and their episodes are over.
    pub fn abandon(&mut self, shared: &Shared, obs: &[f64]) -> bool {
        match self {
            Group::Lanes(g) => {
                if g.progress.take().is_none() {
                    return false;
                }
                for (l, e) in g.envs.iter_mut().enumerate() {
                    if e.report.stepped {
                        e.activation.copy_from_slice(&e.activation_prev);
                        e.episode.status = EpisodeStatus::Over;
                        e.report.stepped = false;
                    }
                    let (d, n) = (shared.obs_len, shared.layout.state_len());
                    scatter(&mut g.y, l, &obs[l * d..l * d + n]);
                }
                true
            }
            Group::Each(v) => {
                let mut any = false;
                for e in v.iter_mut() {
                    any |= e.env.abandon_step();
                    e.report.stepped = false;
                }
                any
            }
        }
    }

    /// Resets environment `i` (see [`Env::reset`]); `obs` is its observation (the state,
    /// then what the task appends).
    pub fn reset(
        &mut self,
        shared: &Shared,
        i: usize,
        seed: Option<u64>,
        options: &ResetOptions,
        obs: &mut [f64],
    ) -> Result<ResetInfo, BatchError> {
        if self.stepping() {
            return Err(BatchError::StepUnderWay);
        }
        match self {
            Group::Lanes(g) => {
                let e = &mut g.envs[i];
                let n = shared.layout.state_len();
                // NOTE: into a copy first, so that a refusal changes nothing.
                g.column.copy_from_slice(&obs[..n]);
                let info = e
                    .episode
                    .reset(
                        &shared.model(),
                        seed,
                        options,
                        &mut g.column,
                        &mut e.active,
                        &mut e.activation,
                    )
                    .map_err(|source| BatchError::Env { index: i, source })?;
                obs[..n].copy_from_slice(&g.column);
                e.episode.observe(&shared.model(), &mut obs[n..]);
                scatter(&mut g.y, i, &obs[..n]);
                if let Some(s) = &mut g.sweeps[i] {
                    s.invalidate();
                }
                e.report.stepped = false;
                Ok(info)
            }
            Group::Each(v) => {
                let e = &mut v[i];
                let info = e
                    .env
                    .reset(seed, options)
                    .map_err(|source| BatchError::Env { index: i, source })?;
                obs.copy_from_slice(e.env.observation());
                e.report.stepped = false;
                Ok(info)
            }
        }
    }

    /// Environment `i`'s complete state; `obs` is its observation.
    pub fn state(&self, shared: &Shared, i: usize, obs: &[f64]) -> EnvState {
        match self {
            Group::Lanes(g) => {
                let (e, n) = (&g.envs[i], shared.layout.state_len());
                e.episode.state(&shared.model(), &obs[..n], &e.activation)
            }
            Group::Each(v) => v[i].env.state(),
        }
    }

    /// Restores environment `i`'s state (see [`Env::set_state`]); `obs` is its observation.
    pub fn set_state(
        &mut self,
        shared: &Shared,
        i: usize,
        s: &EnvState,
        obs: &mut [f64],
    ) -> Result<(), BatchError> {
        if self.stepping() {
            return Err(BatchError::StepUnderWay);
        }
        let refused = |source| BatchError::Env { index: i, source };
        match self {
            Group::Lanes(g) => {
                let e = &mut g.envs[i];
                let (model, n) = (shared.model(), shared.layout.state_len());
                e.episode.check_state(&model, s).map_err(refused)?;
                let (state, appended) = obs.split_at_mut(n);
                e.episode
                    .set_state(&model, s, state, &mut e.activation, &mut e.active);
                e.episode.observe(&model, appended);
                scatter(&mut g.y, i, state);
                if let Some(s) = &mut g.sweeps[i] {
                    s.invalidate();
                }
                e.report.stepped = false;
            }
            Group::Each(v) => {
                v[i].env.set_state(s).map_err(refused)?;
                obs.copy_from_slice(v[i].env.observation());
                v[i].report.stepped = false;
            }
        }
        Ok(())
    }

    /// Ends environment `i`'s episode now (see [`Env::end_episode`]): a running episode is
    /// over and waits for a reset. Call it between steps (a step under way is abandoned
    /// with [`abandon`](Self::abandon) first).
    pub fn end_episode(&mut self, i: usize) {
        match self {
            Group::Lanes(g) => {
                let e = &mut g.envs[i];
                if e.episode.status == EpisodeStatus::Running {
                    e.episode.status = EpisodeStatus::Over;
                }
            }
            Group::Each(v) => v[i].env.end_episode(),
        }
    }

    /// Derivative evaluations made so far by the group's integrators.
    pub fn evaluations(&self) -> u64 {
        match self {
            Group::Lanes(g) => g.stepper.evaluations(),
            Group::Each(v) => v.iter().map(|e| e.env.integrator_evaluations()).sum(),
        }
    }
}

impl LaneGroup {
    fn advance(&mut self, shared: &Shared, obs: &mut [f64], budget: u32) -> bool {
        let Some(progress) = self.progress.as_mut() else {
            return true;
        };
        if !self.envs.iter().any(|e| e.report.stepped) {
            self.progress = None;
            return true;
        }
        let kernel = shared.lanes.as_ref().expect("a lane group has a kernel");
        let i = shared.scene.integrator;
        let done = {
            let mut sweeps = self.sweeps.iter_mut();
            let lanes: Sweeps = std::array::from_fn(|l| {
                let s = sweeps.next().expect("four lanes");
                match self.envs.get(l) {
                    Some(e) if e.report.stepped => s.as_mut(),
                    _ => None,
                }
            });
            let mut sys = System {
                kernel,
                scratch: &mut self.scratch,
                sweeps: lanes,
                dim: self.y.len(),
            };
            self.stepper.advance_slice(
                &mut sys,
                &mut self.y,
                i.step,
                i.steps_per_action,
                progress,
                budget,
            )
        };
        if !done {
            return false;
        }
        self.progress = None;
        let (d, n) = (shared.obs_len, shared.layout.state_len());
        let model = shared.model();
        for l in 0..LANES {
            let Some(e) = self.envs.get_mut(l) else {
                // Padding: back to the initial state, so that it stays finite.
                scatter(&mut self.y, l, &shared.initial);
                continue;
            };
            let (o, appended) = obs[l * d..(l + 1) * d].split_at_mut(n);
            if e.report.stepped {
                gather(&self.y, l, &mut self.column);
                let out = &mut e.report.outcome;
                out.info.eaten.clear();
                out.info.targets_hit.clear();
                let (reward, terminated, truncated) = e.episode.finish_step(
                    &model,
                    &mut self.column,
                    o,
                    &mut e.active,
                    &mut out.info,
                );
                (out.reward, out.terminated, out.truncated) = (reward, terminated, truncated);
                o.copy_from_slice(&self.column);
                e.episode.observe(&model, appended);
                if !out.info.eaten.is_empty() {
                    if let Some(s) = &mut self.sweeps[l] {
                        s.invalidate();
                    }
                }
            }
            // A skipped environment moved with the others: back to its state.
            scatter(&mut self.y, l, o);
        }
        true
    }
}

/// Lane `l` of `[entry][lane]` data into `out`.
fn gather(y: &[f64], l: usize, out: &mut [f64]) {
    for (k, v) in out.iter_mut().enumerate() {
        *v = y[LANES * k + l];
    }
}

/// `from` into lane `l` of `[entry][lane]` data.
fn scatter(y: &mut [f64], l: usize, from: &[f64]) {
    for (k, v) in from.iter().enumerate() {
        y[LANES * k + l] = *v;
    }
}

/// A lane group's four arms as one ODE system.
struct System<'a> {
    kernel: &'a crate::kernel::envs::EnvsKernel,
    scratch: &'a mut Scratch,
    sweeps: Sweeps<'a>,
    dim: usize,
}

impl OdeSystem for System<'_> {
    fn dim(&self) -> usize {
        self.dim
    }

    fn derivative(&mut self, y: &[f64], dy: &mut [f64]) {
        self.kernel
            .derivative(self.scratch, &mut self.sweeps, y, dy);
    }

    /// Entry `k` of lane `l` is at `4k + l`; within a lane, the observation's layout.
    #[inline]
    fn velocity_of(&self, i: usize) -> Option<usize> {
        let (k, l) = (i / LANES, i % LANES);
        let j = match k {
            0 => Some(1),
            1 => None,
            k if (k - 2) % 4 < 2 => Some(k + 2),
            _ => None,
        };
        j.map(|j| LANES * j + l)
    }

    fn coordinate_runs(&self) -> Option<&[CoordinateRun]> {
        Some(self.kernel.coordinates())
    }
}

impl Shared {
    /// What the episode logic reads of the model.
    pub fn model(&self) -> Model<'_> {
        Model {
            scene: &self.scene,
            layout: self.layout,
            base: &self.base,
            initial: &self.initial,
        }
    }
}
