//! A batch: several environments of one scene in one session, reset and
//! stepped together (PROTOCOL.md 4.10).
//!
//! Every operation is all or nothing: the commands validate the whole
//! request first, and [`Batch`] checks every environment's episode before
//! touching any, so an error reply leaves every environment as it was.
//!
//! A step is divided into [`StepPart`]s, contiguous runs of environments that
//! the executor runs in parallel (one per CPU slot) and in slices, so a big
//! batch neither holds a worker for long nor keeps other sessions waiting;
//! each part also writes its environments' observations as JSON, so
//! serialising the bulk of the reply is not left to one thread.

use crate::exec::{CpuBudget, Work};
use octopus_protocol::encoding::{Encoding, Observations};
use octopus_protocol::{encode_observation, AutoresetMode, BatchStepInfo, BatchStepReply};
use octopus_protocol::{ErrorCode, ProtoError};
use octopus_sim::{Env, EnvSpec, EpisodeStatus, ResetInfo, ResetOptions, Scene, StepInfo};
use serde_json::value::RawValue;
use std::time::Instant;

/// The environments of a batched session.
#[derive(Debug)]
pub struct Batch {
    envs: Vec<Env>,
    autoreset: AutoresetMode,
    encoding: Encoding,
}

/// Why one environment's part of a step failed (a bug: see [`Batch::run`]).
#[derive(Debug, thiserror::Error)]
enum StepError {
    #[error("{0}")]
    Env(#[from] octopus_sim::EnvError),
    #[error("{}", .0.message)]
    Encode(ProtoError),
}

impl Batch {
    /// `count` (at least 1) fresh environments of `scene`, whose replies
    /// use `encoding`.
    pub fn new(
        scene: Scene,
        count: usize,
        autoreset: AutoresetMode,
        encoding: Encoding,
    ) -> Result<Batch, octopus_sim::SceneError> {
        let first = Env::new(scene)?;
        // A fresh environment is pure data, so copies of it are exactly what
        // `Env::new` would build again, without validating the scene N times.
        let mut envs = vec![first.clone(); count.saturating_sub(1)];
        envs.push(first);
        Ok(Batch::from_envs(envs, autoreset, encoding))
    }

    /// A batch of `envs` (at least one, all of one scene, none stepped yet).
    pub fn from_envs(envs: Vec<Env>, autoreset: AutoresetMode, encoding: Encoding) -> Batch {
        assert!(!envs.is_empty(), "a batch has at least one environment");
        Batch {
            envs,
            autoreset,
            encoding,
        }
    }

    /// The number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether the batch is empty (never, for a batch made by `make`).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The spec shared by every environment.
    pub fn spec(&self) -> &EnvSpec {
        self.envs[0].spec()
    }

    /// The autoreset mode.
    pub fn autoreset(&self) -> AutoresetMode {
        self.autoreset
    }

    /// The environments, in index order.
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// The encoding of the batch's replies.
    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// Every environment's current observation, in the batch's encoding.
    pub fn observations(&self) -> Result<Observations, ProtoError> {
        self.encoding
            .observations(self.envs.iter().map(|e| e.observation()))
    }

    /// Resets environment `i` with `seeds[i]` (`None` = keep its seed in
    /// force), all with the same `options`; with a `mask`, only the
    /// environments whose entry is `true` (the others' infos are `None`).
    pub fn reset(
        &mut self,
        seeds: &[Option<u64>],
        mask: Option<&[bool]>,
        options: &ResetOptions,
    ) -> Result<Vec<Option<ResetInfo>>, ProtoError> {
        let n = self.envs.len();
        if seeds.len() != n {
            return Err(ProtoError::bad_request(format!(
                "seeds has {} entries, expected {n} (one per environment)",
                seeds.len(),
            )));
        }
        if let Some(mask) = mask {
            check_mask(mask, seeds)?;
        }
        let chosen = |i: usize| mask.is_none_or(|m| m[i]);
        let Some(first) = (0..n).find(|&i| chosen(i)) else {
            return Ok(vec![None; n]);
        };
        // Whether options fit depends only on the scene, which all share:
        // try them on a copy of the first chosen environment so that a
        // refusal changes nothing, then the others cannot fail.
        let mut probe = self.envs[first].clone();
        let first_info = probe.reset(seeds[first], options)?;
        self.envs[first] = probe;
        let rest = self.run(first + 1, |env, i| {
            if chosen(i) {
                env.reset(seeds[i], options).map(Some)
            } else {
                Ok(None)
            }
        })?;
        let mut infos = vec![None; first];
        infos.push(Some(first_info));
        infos.extend(rest);
        Ok(infos)
    }

    /// Checks that every environment can take a step (the refusals of a batched `step`
    /// that depend on the episodes), before anything steps.
    pub fn check_step(&self) -> Result<(), ProtoError> {
        for (i, env) in self.envs.iter().enumerate() {
            match (env.status(), self.autoreset) {
                // NOTE: a `same_step` environment is never over between
                // steps; should one be, it is reset as in `next_step`.
                (EpisodeStatus::Running, _)
                | (EpisodeStatus::Over, AutoresetMode::NextStep | AutoresetMode::SameStep) => {}
                (EpisodeStatus::NotStarted, _) => {
                    return Err(ProtoError::new(
                        ErrorCode::NoEpisode,
                        "no episode has started in this batch: send reset before step",
                    ))
                }
                (EpisodeStatus::Over, AutoresetMode::Disabled) => {
                    return Err(ProtoError::new(
                        ErrorCode::EpisodeOver,
                        format!(
                            "the episode of environment {i} is over (terminated or truncated) \
                             and autoreset is disabled: send reset to start new episodes"
                        ),
                    ))
                }
            }
        }
        Ok(())
    }

    /// Moves the environments out into at most `parts` parts that step them with
    /// `actions` (checked, `A` values per environment), within `budget`, advancing
    /// `per_call` integrator steps between looks at the clock. Give the parts' outputs,
    /// in order, to [`Batch::join_step`].
    ///
    /// With `next_step` autoreset an environment whose episode ended is reset instead and
    /// its action ignored; with `same_step` an environment whose episode this step ends is
    /// reset right after it.
    pub fn split_for_step(
        &mut self,
        actions: &[f64],
        parts: usize,
        budget: &CpuBudget,
        per_call: u32,
    ) -> Vec<StepPart> {
        let n = self.envs.len();
        let a = actions.len() / n.max(1);
        let parts = parts.clamp(1, n.max(1));
        let mut envs = std::mem::take(&mut self.envs);
        let mut out = Vec::with_capacity(parts);
        // Contiguous runs of sizes that differ by at most one, taken from the back.
        let mut end = n;
        for p in (0..parts).rev() {
            let size = n / parts + usize::from(p < n % parts);
            let start = end - size;
            let chunk = envs.split_off(start);
            out.push(StepPart {
                envs: chunk,
                actions: actions[start * a..end * a].to_vec(),
                a,
                autoreset: self.autoreset,
                encoding: self.encoding,
                budget: budget.clone(),
                per_call,
                next: 0,
                begun: false,
                steps: Vec::with_capacity(size),
                error: None,
            });
            end = start;
        }
        out.reverse();
        out
    }

    /// Puts the environments back from the parts' outputs (in the order
    /// [`Batch::split_for_step`] gave the parts) and builds the reply.
    pub fn join_step(&mut self, outputs: Vec<PartOutput>) -> Result<BatchStepReply, StepFailure> {
        let mut cut = false;
        let mut failure = None;
        let mut steps = Vec::new();
        for out in outputs {
            self.envs.extend(out.envs);
            cut |= out.cut;
            if let Some(e) = out.error {
                failure.get_or_insert(e);
            }
            steps.extend(out.steps);
        }
        if let Some(e) = failure {
            return Err(StepFailure::Failed(e));
        }
        if cut {
            return Err(StepFailure::Cut);
        }
        let encoding = self.encoding;
        let n = steps.len();
        let mut rows = Vec::with_capacity(if encoding.is_packed() { 0 } else { n });
        let mut reply = BatchStepReply {
            observations: Observations::Rows(Vec::new()),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            infos: Vec::with_capacity(n),
        };
        for (obs, reward, terminated, truncated, info) in steps {
            rows.extend(obs);
            reply.rewards.push(reward);
            reply.terminated.push(terminated);
            reply.truncated.push(truncated);
            reply.infos.push(info);
        }
        reply.observations = if encoding.is_packed() {
            self.observations().map_err(StepFailure::Failed)?
        } else {
            Observations::Rows(rows)
        };
        Ok(reply)
    }

    /// Ends every environment's episode (after a step cut off part-way, when some have
    /// stepped and others not).
    pub fn end_episodes(&mut self) {
        for env in &mut self.envs {
            env.end_episode();
        }
    }

    /// Runs `f(env, index)` on every environment from `from` on and collects the results
    /// in index order.
    ///
    /// An error here is a bug: every refusal an environment can make was
    /// checked before, and some environments may already have changed.
    fn run<T, E, F>(&mut self, from: usize, f: F) -> Result<Vec<T>, ProtoError>
    where
        E: std::fmt::Display,
        F: Fn(&mut Env, usize) -> Result<T, E>,
    {
        let results: Vec<Result<T, E>> = self.envs[from..]
            .iter_mut()
            .enumerate()
            .map(|(i, env)| f(env, from + i))
            .collect();
        results
            .into_iter()
            .enumerate()
            .map(|(i, r)| {
                r.map_err(|e| {
                    ProtoError::internal(format!(
                        "environment {} refused an operation that was checked beforehand: {e}",
                        from + i
                    ))
                })
            })
            .collect()
    }
}

/// Refuses a reset `mask` of the wrong length, and a seed for an
/// environment the mask leaves alone (it would be silently ignored).
fn check_mask(mask: &[bool], seeds: &[Option<u64>]) -> Result<(), ProtoError> {
    if mask.len() != seeds.len() {
        return Err(ProtoError::bad_request(format!(
            "mask has {} entries, expected {} (one per environment)",
            mask.len(),
            seeds.len()
        )));
    }
    match mask.iter().zip(seeds).position(|(m, s)| !m && s.is_some()) {
        Some(i) => Err(ProtoError::bad_request(format!(
            "seeds[{i}] is {} but mask[{i}] is false: only the environments being reset \
             take a seed (send null)",
            seeds[i].unwrap_or_default()
        ))),
        None => Ok(()),
    }
}

/// What one environment contributes to a batched `step` reply: its observation as JSON
/// (`None` in a packed encoding, which is written for all environments at once), reward,
/// terminated, truncated and info.
type EnvStep = (Option<Box<RawValue>>, f64, bool, bool, BatchStepInfo);

/// Why a batched step gave no reply.
#[derive(Debug)]
pub enum StepFailure {
    /// It used up its CPU budget part-way.
    Cut,
    /// An environment refused what was checked beforehand (a bug).
    Failed(ProtoError),
}

/// A contiguous run of a batch's environments, stepped as sliced work.
#[derive(Debug)]
pub struct StepPart {
    envs: Vec<Env>,
    actions: Vec<f64>,
    a: usize,
    autoreset: AutoresetMode,
    encoding: Encoding,
    budget: CpuBudget,
    per_call: u32,
    /// The environment being stepped.
    next: usize,
    /// Whether its step has begun.
    begun: bool,
    steps: Vec<EnvStep>,
    error: Option<ProtoError>,
}

/// What a [`StepPart`] gives back: its environments and what each step produced.
#[derive(Debug)]
pub struct PartOutput {
    envs: Vec<Env>,
    steps: Vec<EnvStep>,
    cut: bool,
    error: Option<ProtoError>,
}

impl StepPart {
    fn output(&mut self, cut: bool) -> PartOutput {
        PartOutput {
            envs: std::mem::take(&mut self.envs),
            steps: std::mem::take(&mut self.steps),
            cut,
            error: self.error.take(),
        }
    }

    /// Works through the environments until done or `until`; true when done.
    fn advance(&mut self, until: Instant) -> Result<bool, StepError> {
        while self.next < self.envs.len() {
            let i = self.next;
            let env = &mut self.envs[i];
            if !self.begun {
                if env.status() == EpisodeStatus::Over {
                    self.steps.push(autoreset_instead(env, self.encoding)?);
                    self.next += 1;
                    continue;
                }
                env.begin_step(&self.actions[i * self.a..(i + 1) * self.a])?;
                self.begun = true;
            }
            if let Some(out) = env.continue_step(self.per_call)? {
                self.begun = false;
                self.next += 1;
                let mut info = BatchStepInfo {
                    step: out.info,
                    autoreset: None,
                    final_observation: None,
                };
                if self.autoreset == AutoresetMode::SameStep && (out.terminated || out.truncated) {
                    info.final_observation = Some(self.encoding.observation_of(env.observation()));
                    info.autoreset = Some(env.reset(None, &ResetOptions::default())?);
                }
                self.steps.push((
                    observation(env, self.encoding)?,
                    out.reward,
                    out.terminated,
                    out.truncated,
                    info,
                ));
            }
            if Instant::now() >= until {
                return Ok(self.next == self.envs.len());
            }
        }
        Ok(true)
    }
}

impl Work for StepPart {
    type Output = PartOutput;

    fn slice(&mut self, until: Instant) -> Option<PartOutput> {
        if self.budget.spent() {
            // Another part used up the request's budget.
            if self.begun {
                self.envs[self.next].abandon_step();
            }
            return Some(self.output(true));
        }
        let budget = self.budget.clone();
        let (done, spent) = budget.meter(|| self.advance(until));
        match done {
            Ok(true) => Some(self.output(false)),
            Ok(false) if spent => {
                if self.begun {
                    self.envs[self.next].abandon_step();
                }
                Some(self.output(true))
            }
            Ok(false) => None,
            Err(e) => {
                self.error = Some(ProtoError::internal(format!(
                    "an environment of the batch refused a step that was checked beforehand: {e}"
                )));
                Some(self.output(false))
            }
        }
    }
}

/// What `next_step` autoreset does instead of a step for an environment whose episode
/// ended (Gymnasium: reward 0, not terminated, not truncated, the reset's observation).
fn autoreset_instead(env: &mut Env, encoding: Encoding) -> Result<EnvStep, StepError> {
    let reset = env.reset(None, &ResetOptions::default())?;
    let info = BatchStepInfo {
        step: StepInfo {
            elapsed_steps: 0,
            eaten: Vec::new(),
            targets_hit: Vec::new(),
            reason: None,
        },
        autoreset: Some(reset),
        final_observation: None,
    };
    Ok((observation(env, encoding)?, 0.0, false, false, info))
}

/// The environment's observation, written as JSON on the worker that
/// stepped it; `None` in a packed encoding.
fn observation(env: &Env, encoding: Encoding) -> Result<Option<Box<RawValue>>, StepError> {
    if encoding.is_packed() {
        return Ok(None);
    }
    encode_observation(env.observation())
        .map(Some)
        .map_err(StepError::Encode)
}
