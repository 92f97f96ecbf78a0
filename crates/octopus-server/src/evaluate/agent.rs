//! One agent connection's pass through the suite.
//!
//! The connection handler owns an [`AgentRun`] in evaluation mode and hands
//! it every parsed command ([`AgentRun::execute`]), tells it when a reply
//! has been written ([`AgentRun::reply_written`], which starts the think
//! clock) and when the think-time deadline passes ([`AgentRun::on_deadline`]).
//! Dropping it (the connection ended, whatever the reason) aborts the
//! episode in flight and records the episodes never played.

use super::episode::{unix_now, Abort, Live};
use super::log::{LogLine, SummaryRecord};
use super::seeds::{episode_seed, seed_hash};
use super::{sanitize_agent, score, Evaluation};
use crate::action::{Action, ActionRules, Clamp};
use crate::command::Context;
use crate::escape::Escaped;
use crate::session::{Mode, SimHandle, Single};
use octopus_protocol::encoding::Encoding;
use octopus_protocol::Command;
use octopus_protocol::{
    ActionData, EpisodeResult, EpisodeStart, EvalHelloReply, EvalObserveReply, EvalStepReply,
    EvaluationStatus, HelloRequest, ReplyBody, SpecReply, StepReply,
};
use octopus_protocol::{ErrorCode, ProtoError};
use octopus_sim::{Env, ResetOptions};
use std::sync::Arc;
use std::time::Instant;
use tracing::{error, info};

/// Commands an evaluation server serves.
const ALLOWED: &str = "hello, spec, observe, step and close";

/// An agent's state in the suite.
#[derive(Debug)]
pub(crate) struct AgentRun {
    eval: Arc<Evaluation>,
    session_id: u64,
    /// Set by the first `hello`: the run has started.
    agent: Option<String>,
    run: String,
    started: Instant,
    /// The episode in play; `None` before `hello` and after the last one.
    live: Option<Live>,
    /// Scene of the environment on the simulation thread.
    env_scene: Option<usize>,
    results: Vec<EpisodeResult>,
    /// An episode aborted for think time that no reply has reported yet.
    unreported: Option<EpisodeResult>,
    /// The reply being written starts (or restarts) the think clock.
    restart_clock: bool,
    summarized: bool,
}

impl AgentRun {
    /// A connection of `session_id` that has not said hello yet.
    pub fn new(eval: Arc<Evaluation>, session_id: u64) -> AgentRun {
        AgentRun {
            eval,
            session_id,
            agent: None,
            run: String::new(),
            started: Instant::now(),
            live: None,
            env_scene: None,
            results: Vec::new(),
            unreported: None,
            restart_clock: false,
            summarized: false,
        }
    }

    /// When the agent's time for its next step runs out, if a clock runs.
    pub fn deadline(&self) -> Option<tokio::time::Instant> {
        let limit = self.eval.suite.think_time;
        self.live
            .as_ref()
            .and_then(|l| l.deadline(limit))
            .map(tokio::time::Instant::from_std)
    }

    /// The reply to the last request has been written: start the clock if
    /// that reply gave the agent an observation to act on.
    pub fn reply_written(&mut self) {
        if std::mem::take(&mut self.restart_clock) {
            if let Some(live) = &mut self.live {
                let now = Instant::now();
                live.delivered.get_or_insert(now);
                live.clock = Some(now);
            }
        }
    }

    /// The deadline passed without a step: the episode is aborted and the
    /// next one prepared; the agent learns of it from its next reply.
    pub async fn on_deadline(&mut self, sim: &SimHandle) {
        if let Err(e) = self.abort_for_think_time(sim).await {
            error!(cause = %e, "cannot move on after a think-time abort");
        }
    }

    async fn abort_for_think_time(&mut self, sim: &SimHandle) -> Result<(), ProtoError> {
        let Some(live) = self.live.take() else {
            return Ok(());
        };
        info!(scene = %live.scene, episode = live.episode, "think time exceeded; episode aborted");
        let result = live.aborted(Abort::ThinkTime);
        self.finish(&live, result.clone()).await?;
        self.unreported = Some(result);
        self.advance(sim, &live).await
    }

    /// Serves one command in evaluation mode.
    pub async fn execute(
        &mut self,
        command: Command,
        ctx: &Context<'_>,
    ) -> Result<ReplyBody, ProtoError> {
        let arrived = Instant::now();
        match command {
            Command::Hello(hello) => self.hello(hello, ctx).await,
            Command::Close(_) => Ok(ReplyBody::Close(Default::default())),
            Command::Make(_)
            | Command::Reset(_)
            | Command::BatchReset(_)
            | Command::GetState(_)
            | Command::SetState(_) => Err(ProtoError::new(
                ErrorCode::Forbidden,
                format!(
                    "`{}` is not allowed on an evaluation server: the server makes each \
                         scene and starts each episode itself; use {ALLOWED}",
                    command.name()
                ),
            )),
            Command::BatchStep(_) => Err(ProtoError::new(
                ErrorCode::Forbidden,
                "a batched `step` is not allowed on an evaluation server: an agent plays one \
                 episode at a time; send `step` with one action",
            )),
            _ if self.agent.is_none() => Err(ProtoError::new(
                ErrorCode::NoEpisode,
                "the evaluation starts with hello: send hello (with your \"agent\" name) first",
            )),
            Command::Spec(_) => self.spec(ctx.sim).await,
            Command::Observe(_) => self.observe(ctx.sim).await,
            Command::Step(step) => self.step(step.action, arrived, ctx.sim).await,
        }
    }

    async fn hello(
        &mut self,
        hello: HelloRequest,
        ctx: &Context<'_>,
    ) -> Result<ReplyBody, ProtoError> {
        let name = sanitize_agent(hello.agent.as_deref().or(hello.client.as_deref()));
        let ReplyBody::Hello(mut reply) = crate::command::hello::reply(&hello, ctx)? else {
            return Err(ProtoError::internal("hello gave an unexpected reply"));
        };
        reply.capabilities = vec!["evaluation".to_string(), "spec".to_string()];
        if self.agent.is_none() {
            info!(agent = %name, suite = %self.eval.suite.name, "evaluation run starts");
            self.run = format!("{}-{}", (unix_now() * 1e3) as u64, self.session_id);
            self.agent = Some(name);
            self.started = Instant::now();
            self.prepare(ctx.sim, 0, 0).await?;
        }
        let mut evaluation = self.status(None);
        evaluation.plan = Some(self.eval.plan.clone());
        Ok(ReplyBody::EvalHello(EvalHelloReply {
            hello: reply,
            evaluation,
        }))
    }

    async fn spec(&mut self, sim: &SimHandle) -> Result<ReplyBody, ProtoError> {
        sim.call(|session| {
            Ok(ReplyBody::Spec(SpecReply {
                spec: session.env()?.spec().clone(),
                encoding: None,
            }))
        })
        .await
    }

    async fn observe(&mut self, sim: &SimHandle) -> Result<ReplyBody, ProtoError> {
        let observation = sim
            .call(|session| Ok(session.env()?.observation().to_vec()))
            .await?;
        let finished = self.unreported.take();
        Ok(ReplyBody::EvalObserve(EvalObserveReply {
            observation,
            evaluation: self.status(finished),
        }))
    }

    async fn step(
        &mut self,
        action: ActionData,
        arrived: Instant,
        sim: &SimHandle,
    ) -> Result<ReplyBody, ProtoError> {
        let limit = self.eval.suite.think_time;
        let late = |what: &str| {
            ProtoError::new(
                ErrorCode::ThinkTimeExceeded,
                format!(
                    "this step came after the {} ms think-time limit, so the episode was \
                     aborted; {what}",
                    limit.as_millis()
                ),
            )
        };
        let Some(live) = &self.live else {
            if self.unreported.take().is_some() {
                return Err(late("that was the last episode: the suite is over"));
            }
            return Err(ProtoError::new(
                ErrorCode::EpisodeOver,
                "the evaluation suite is over: send close",
            ));
        };
        let Some(clock) = live.clock else {
            return Err(late(
                "the next episode has started: send observe for its first observation",
            ));
        };
        // An evaluation session has no `make`: base64 actions are binary64, and there is no
        // clamping to offer.
        let rules = ActionRules {
            len: self.eval.plan.scenes[live.scene_index].action_size,
            clamp: Clamp::Unavailable,
            encoding: Encoding::F64,
        };
        let action = Action::parse(&action, &rules)?;
        let think = arrived.saturating_duration_since(clock);
        if think > limit {
            // The deadline timer and this request raced; the timer's rule holds.
            self.abort_for_think_time(sim).await?;
            return Err(late(
                "the next episode has started: send observe for its first observation",
            ));
        }
        let (outcome, observation) = sim
            .call(move |session| {
                let env = session.env()?;
                let outcome = env.step(action.values())?;
                Ok((outcome, env.observation().to_vec()))
            })
            .await?;
        let live = self.live.as_mut().expect("checked above");
        live.record_step(think, outcome.reward);
        let mut finished = self.unreported.take();
        if outcome.terminated || outcome.truncated {
            let live = self.live.take().expect("checked above");
            let result = live.finished(outcome.terminated, outcome.truncated);
            self.finish(&live, result.clone()).await?;
            finished = Some(result);
            self.advance(sim, &live).await?;
        } else {
            self.restart_clock = true;
        }
        Ok(ReplyBody::EvalStep(EvalStepReply {
            step: StepReply {
                observation: observation.into(),
                reward: outcome.reward,
                terminated: outcome.terminated,
                truncated: outcome.truncated,
                info: outcome.info,
                recording_error: None,
            },
            evaluation: self.status(finished),
        }))
    }

    /// Where the agent is, with `finished` and, once per episode, `started`.
    fn status(&mut self, finished: Option<EpisodeResult>) -> EvaluationStatus {
        let started = self.live.as_mut().and_then(|l| l.start.take());
        if started.is_some() {
            self.restart_clock = true;
        }
        let done = self.live.is_none().then(|| self.score());
        let live = self.live.as_ref();
        EvaluationStatus {
            suite: self.eval.suite.name.clone(),
            agent: self.agent.clone().unwrap_or_default(),
            scene_index: live.map(|l| l.scene_index),
            scene: live.map(|l| l.scene.clone()),
            episode: live.map(|l| l.episode),
            step: live.map_or(0, |l| l.steps),
            plan: None,
            finished,
            started,
            done,
        }
    }

    fn score(&self) -> octopus_protocol::AgentScore {
        let labels: Vec<String> = self
            .eval
            .plan
            .scenes
            .iter()
            .map(|s| s.scene.clone())
            .collect();
        score::score(&self.results, &labels)
    }

    /// Starts the episode after `ended`, or ends the run after the last.
    async fn advance(&mut self, sim: &SimHandle, ended: &Live) -> Result<(), ProtoError> {
        let suite = &self.eval.suite;
        let (mut scene, mut episode) = (ended.scene_index, ended.episode + 1);
        if episode >= suite.scenes[scene].episodes {
            scene += 1;
            episode = 0;
        }
        if scene < suite.scenes.len() {
            return self.prepare(sim, scene, episode).await;
        }
        let summary = self.summary(true);
        let log = self.eval.log.clone();
        let written = tokio::task::spawn_blocking(move || log.append(&summary))
            .await
            .map_err(|_| ProtoError::internal("the results log writer failed"))?;
        self.summarized = true;
        // A summary that did not reach the log leaves the run incomplete on disk, so the
        // operator is not told otherwise.
        self.print_table(if written.is_ok() {
            "complete"
        } else {
            "incomplete: the results log cannot be written"
        });
        written.map_err(|e| {
            error!(cause = %e, "results log");
            ProtoError::internal("the server cannot write its results log")
        })
    }

    /// Makes the scene if needed and resets to the episode's secret seed.
    async fn prepare(
        &mut self,
        sim: &SimHandle,
        scene_index: usize,
        episode: u32,
    ) -> Result<(), ProtoError> {
        let suite = &self.eval.suite;
        let entry = &suite.scenes[scene_index];
        let seed = episode_seed(&suite.secret, &suite.name, &entry.label, episode);
        let fresh = (self.env_scene != Some(scene_index)).then(|| entry.scene.clone());
        let (observation, spec) = sim
            .call(move |session| {
                if let Some(scene) = fresh {
                    let env = Env::new(scene).map_err(|e| {
                        ProtoError::internal(format!("the suite's scene failed to build: {e}"))
                    })?;
                    session.mode = Mode::Single(Box::new(Single {
                        env,
                        recorder: None,
                    }));
                }
                let env = session.env()?;
                // The seed stays on this thread: only its hash is logged.
                env.reset(Some(seed), &ResetOptions::default())?;
                Ok((env.observation().to_vec(), env.spec().clone()))
            })
            .await?;
        self.env_scene = Some(scene_index);
        let mut live = Live::new(
            scene_index,
            entry.label.clone(),
            episode,
            seed_hash(seed),
            spec.time_limit,
            self.eval.floors[scene_index],
        );
        live.start = Some(EpisodeStart {
            scene_index,
            scene: entry.label.clone(),
            episode,
            observation,
            spec,
        });
        self.live = Some(live);
        Ok(())
    }

    /// Logs an ended episode (on disk before anyone hears of it).
    async fn finish(&mut self, live: &Live, result: EpisodeResult) -> Result<(), ProtoError> {
        let line = self.record(live, result.clone());
        let log = self.eval.log.clone();
        let written = tokio::task::spawn_blocking(move || log.append(&line))
            .await
            .map_err(|_| ProtoError::internal("the results log writer failed"))?;
        info!(scene = %result.scene, episode = result.episode, ret = result.return_,
              aborted = result.aborted, "episode finished");
        self.results.push(result);
        written.map_err(|e| {
            error!(cause = %e, "results log");
            ProtoError::internal("the server cannot write its results log")
        })
    }

    fn record(&self, live: &Live, result: EpisodeResult) -> LogLine {
        let suite = &self.eval.suite;
        LogLine::Episode(live.record(
            result,
            &suite.name,
            self.agent.as_deref().unwrap_or_default(),
            &self.run,
            &suite.scenes[live.scene_index].scene.name,
        ))
    }

    fn summary(&self, complete: bool) -> LogLine {
        LogLine::Summary(SummaryRecord {
            suite: self.eval.suite.name.clone(),
            agent: self.agent.clone().unwrap_or_default(),
            run: self.run.clone(),
            complete,
            score: self.score(),
            wall_ms: self.started.elapsed().as_secs_f64() * 1e3,
            finished_at: unix_now(),
        })
    }

    fn print_table(&self, status: &str) {
        let agent = self.agent.as_deref().unwrap_or_default();
        let table = score::table(
            &self.eval.suite.name,
            agent,
            &self.run,
            status,
            &self.score(),
        );
        self.eval.print(&format!("{table}\n"));
    }

    /// The connection has ended: if the run was not complete, its remaining lines are
    /// written (on a blocking thread, so no other agent waits for this one's disk) and the
    /// table printed. Nothing finished is lost: the handler awaits this before it ends, and
    /// the server waits for the handlers.
    pub async fn end(mut self) {
        let Some((lines, status)) = self.early_lines() else {
            return;
        };
        // The table first: whoever reads the log's last line finds the table printed.
        self.print_table(status);
        let log = self.eval.log.clone();
        match tokio::task::spawn_blocking(move || log.append_all(&lines)).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => error!(cause = %e, "results log"),
            Err(e) => error!(cause = %e, "the results log writer failed"),
        }
    }

    /// The connection ended early: the episode in flight as aborted, every later one as
    /// not played, then the summary; `None` if the run was complete (or never started).
    fn early_lines(&mut self) -> Option<(Vec<LogLine>, &'static str)> {
        if self.agent.is_none() || self.summarized {
            return None;
        }
        self.summarized = true;
        let mut lines = Vec::new();
        if let Some(live) = self.live.take() {
            let suite = &self.eval.suite;
            let why = if live.delivered.is_some() {
                Abort::Disconnect
            } else {
                Abort::NotPlayed
            };
            let mut pending = vec![(live.aborted(why), live)];
            let (first_scene, first_episode) = (pending[0].1.scene_index, pending[0].1.episode + 1);
            for (si, entry) in suite.scenes.iter().enumerate().skip(first_scene) {
                let from = if si == first_scene { first_episode } else { 0 };
                for episode in from..entry.episodes {
                    let seed = episode_seed(&suite.secret, &suite.name, &entry.label, episode);
                    let live = Live::new(
                        si,
                        entry.label.clone(),
                        episode,
                        seed_hash(seed),
                        self.eval.plan.scenes[si].time_limit,
                        self.eval.floors[si],
                    );
                    pending.push((live.aborted(Abort::NotPlayed), live));
                }
            }
            for (result, live) in pending {
                lines.push(self.record(&live, result.clone()));
                self.results.push(result);
            }
        }
        info!(
            agent = %Escaped(self.agent.as_deref().unwrap_or_default()),
            "evaluation run ended early"
        );
        lines.push(self.summary(false));
        Some((lines, "incomplete: the connection ended"))
    }
}

impl Drop for AgentRun {
    /// Only reached without [`AgentRun::end`] when the connection task was cancelled (the
    /// shutdown grace ran out) or panicked: write what is left here, synchronously.
    fn drop(&mut self) {
        if let Some((lines, status)) = self.early_lines() {
            if let Err(e) = self.eval.log.append_all(&lines) {
                error!(cause = %e, "results log");
            }
            self.print_table(status);
        }
    }
}
