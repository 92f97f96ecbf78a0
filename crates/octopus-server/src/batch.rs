//! A batch: several environments of one scene in one session, reset and
//! stepped together (PROTOCOL.md 4.10).
//!
//! Every operation is all or nothing: the commands validate the whole
//! request first, and [`Batch`] checks every environment's episode before
//! touching any, so an error reply leaves every environment as it was.
//! The environments of one step run in parallel on the shared
//! [`crate::sim_pool`]; each also writes its observation as JSON there, so
//! serialising the bulk of the reply is not left to one thread.

use crate::error::{ErrorCode, ProtoError};
use crate::protocol::{encode_observation, AutoresetMode, BatchStepInfo, BatchStepReply};
use octopus_sim::{Env, EnvSpec, EpisodeStatus, ResetInfo, ResetOptions, Scene, StepInfo};
use serde_json::value::RawValue;

/// The environments of a batched session.
#[derive(Debug)]
pub struct Batch {
    envs: Vec<Env>,
    autoreset: AutoresetMode,
}

/// What one environment contributes to a batched `step` reply.
type EnvStep = Result<(Box<RawValue>, f64, bool, bool, BatchStepInfo), StepError>;

/// Why one environment's part of a step failed (a bug: see [`Batch::run`]).
#[derive(Debug, thiserror::Error)]
enum StepError {
    #[error("{0}")]
    Env(#[from] octopus_sim::EnvError),
    #[error("{}", .0.message)]
    Encode(ProtoError),
}

impl Batch {
    /// `count` (at least 1) fresh environments of `scene`.
    pub fn new(
        scene: Scene,
        count: usize,
        autoreset: AutoresetMode,
    ) -> Result<Batch, octopus_sim::SceneError> {
        let first = Env::new(scene)?;
        // A fresh environment is pure data, so copies of it are exactly what
        // `Env::new` would build again, without validating the scene N times.
        let mut envs = vec![first.clone(); count.saturating_sub(1)];
        envs.push(first);
        Ok(Batch::from_envs(envs, autoreset))
    }

    /// A batch of `envs` (at least one, all of one scene, none stepped yet).
    pub fn from_envs(envs: Vec<Env>, autoreset: AutoresetMode) -> Batch {
        assert!(!envs.is_empty(), "a batch has at least one environment");
        Batch { envs, autoreset }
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

    /// A copy of every environment's current observation.
    pub fn observations(&self) -> Vec<Vec<f64>> {
        self.envs.iter().map(|e| e.observation().to_vec()).collect()
    }

    /// Resets environment `i` with `seeds[i]` (`None` = keep its seed in
    /// force), all with the same `options`.
    pub fn reset(
        &mut self,
        seeds: &[Option<u64>],
        options: &ResetOptions,
    ) -> Result<Vec<ResetInfo>, ProtoError> {
        if seeds.len() != self.envs.len() {
            return Err(ProtoError::bad_request(format!(
                "seeds has {} entries, expected {} (one per environment)",
                seeds.len(),
                self.envs.len()
            )));
        }
        // Whether options fit depends only on the scene, which all share:
        // try them on a copy of environment 0 so that a refusal changes
        // nothing, then the others cannot fail.
        let mut probe = self.envs[0].clone();
        let first = probe.reset(seeds[0], options)?;
        self.envs[0] = probe;
        let rest = self.run(1, |env, i| env.reset(seeds[i], options))?;
        Ok(std::iter::once(first).chain(rest).collect())
    }

    /// Steps environment `i` with `actions[i * A .. (i + 1) * A]` (`A` the
    /// action length; the caller has validated every value). With
    /// `next_step` autoreset an environment whose episode ended is reset
    /// instead and its action ignored.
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
                (EpisodeStatus::Running, _) | (EpisodeStatus::Over, AutoresetMode::NextStep) => {}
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
        let steps = self.run(0, |env, i| step_one(env, &actions[i * a..(i + 1) * a]))?;
        let n = steps.len();
        let mut reply = BatchStepReply {
            observations: Vec::with_capacity(n),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            infos: Vec::with_capacity(n),
        };
        for (obs, reward, terminated, truncated, info) in steps {
            reply.observations.push(obs);
            reply.rewards.push(reward);
            reply.terminated.push(terminated);
            reply.truncated.push(truncated);
            reply.infos.push(info);
        }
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
        let results: Vec<Result<T, E>> = envs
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

/// One environment's part of a batched step: a step, or the reset that
/// `next_step` autoreset does instead (Gymnasium: reward 0, not
/// terminated, not truncated, the reset's observation).
fn step_one(env: &mut Env, action: &[f64]) -> EnvStep {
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
        };
        return Ok((observation(env)?, 0.0, false, false, info));
    }
    let out = env.step(action)?;
    let info = BatchStepInfo {
        step: out.info,
        autoreset: None,
    };
    Ok((
        observation(env)?,
        out.reward,
        out.terminated,
        out.truncated,
        info,
    ))
}

/// The environment's observation, written as JSON on the worker that
/// stepped it.
fn observation(env: &Env) -> Result<Box<RawValue>, StepError> {
    encode_observation(env.observation()).map_err(StepError::Encode)
}
