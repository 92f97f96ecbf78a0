//! A batch: several environments of one scene in one session, reset and
//! stepped together (PROTOCOL.md 4.10).
//!
//! Every operation is all or nothing: the commands validate the whole
//! request first, and [`Batch`] checks every environment's episode before
//! touching any, so an error reply leaves every environment as it was.
//! The environments of one step run in parallel on the shared
//! [`crate::sim_pool`]; each also writes its observation as JSON there, so
//! serialising the bulk of the reply is not left to one thread.

use crate::encoding::{Encoding, Observations};
use crate::error::{ErrorCode, ProtoError};
use crate::protocol::{encode_observation, AutoresetMode, BatchStepInfo, BatchStepReply};
use octopus_sim::{Env, EnvSpec, EpisodeStatus, ResetInfo, ResetOptions, Scene, StepInfo};
use rayon::prelude::*;
use rayon::ThreadPool;
use serde_json::value::RawValue;
use std::sync::Arc;

/// The environments of a batched session.
#[derive(Debug)]
pub struct Batch {
    envs: Vec<Env>,
    autoreset: AutoresetMode,
    encoding: Encoding,
    /// `None`: step one environment after another on the session thread.
    pool: Option<Arc<ThreadPool>>,
}

/// What one environment contributes to a batched `step` reply: its
/// observation as JSON (`None` in a packed encoding, which is written for
/// all environments at once), reward, terminated, truncated and info.
type EnvStep = Result<(Option<Box<RawValue>>, f64, bool, bool, BatchStepInfo), StepError>;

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
        pool: Option<Arc<ThreadPool>>,
    ) -> Result<Batch, octopus_sim::SceneError> {
        let first = Env::new(scene)?;
        // A fresh environment is pure data, so copies of it are exactly what
        // `Env::new` would build again, without validating the scene N times.
        let mut envs = vec![first.clone(); count.saturating_sub(1)];
        envs.push(first);
        Ok(Batch {
            envs,
            autoreset,
            encoding,
            pool,
        })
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
        let chosen = |i: usize| mask.map_or(true, |m| m[i]);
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

    /// Steps environment `i` with `actions[i * A .. (i + 1) * A]` (`A` the
    /// action length; the caller has validated every value). With
    /// `next_step` autoreset an environment whose episode ended is reset
    /// instead and its action ignored; with `same_step` an environment whose
    /// episode this step ends is reset right after it.
    pub fn step(&mut self, actions: &[f64]) -> Result<BatchStepReply, ProtoError> {
        let a = self.spec().action_space.shape.iter().product::<usize>();
        if actions.len() != a * self.envs.len() {
            return Err(ProtoError::internal(format!(
                "a batch step got {} action values for {} environments of {a}",
                actions.len(),
                self.envs.len()
            )));
        }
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
        let (autoreset, encoding) = (self.autoreset, self.encoding);
        let steps = self.run(0, |env, i| {
            step_one(env, &actions[i * a..(i + 1) * a], autoreset, encoding)
        })?;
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
            self.observations()?
        } else {
            Observations::Rows(rows)
        };
        Ok(reply)
    }

    /// Runs `f(env, index)` on every environment from `from` on, in
    /// parallel when there is a pool and more than one environment, and
    /// collects the results in index order.
    ///
    /// An error here is a bug: every refusal an environment can make was
    /// checked before, and some environments may already have changed.
    fn run<T, E, F>(&mut self, from: usize, f: F) -> Result<Vec<T>, ProtoError>
    where
        T: Send,
        E: std::fmt::Display + Send,
        F: Fn(&mut Env, usize) -> Result<T, E> + Sync,
    {
        let envs = &mut self.envs[from..];
        let results: Vec<Result<T, E>> = match &self.pool {
            Some(pool) if envs.len() > 1 => pool.install(|| {
                envs.par_iter_mut()
                    .enumerate()
                    .map(|(i, env)| f(env, from + i))
                    .collect()
            }),
            _ => envs
                .iter_mut()
                .enumerate()
                .map(|(i, env)| f(env, from + i))
                .collect(),
        };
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

/// One environment's part of a batched step: a step, or the reset that
/// `next_step` autoreset does instead (Gymnasium: reward 0, not
/// terminated, not truncated, the reset's observation); with `same_step`,
/// a step that ends the episode is followed by the reset, the ending
/// observation going into the info.
fn step_one(
    env: &mut Env,
    action: &[f64],
    autoreset: AutoresetMode,
    encoding: Encoding,
) -> EnvStep {
    if env.status() == EpisodeStatus::Over {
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
        return Ok((observation(env, encoding)?, 0.0, false, false, info));
    }
    let out = env.step(action)?;
    let mut info = BatchStepInfo {
        step: out.info,
        autoreset: None,
        final_observation: None,
    };
    if autoreset == AutoresetMode::SameStep && (out.terminated || out.truncated) {
        info.final_observation = Some(encoding.observation_of(env.observation()));
        info.autoreset = Some(env.reset(None, &ResetOptions::default())?);
    }
    Ok((
        observation(env, encoding)?,
        out.reward,
        out.terminated,
        out.truncated,
        info,
    ))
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
