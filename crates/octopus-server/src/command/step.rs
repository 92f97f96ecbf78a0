//! `step`: apply one action (in a batch: one per environment).
//!
//! # Format
//!
//! ```text
//! {"id":4,"type":"step","data":{"action":[0.0,0.5,1.0,..]}}
//! {"id":4,"type":"step","data":{"observation":[..],"reward":-0.01,"terminated":false,"truncated":false,"info":{"elapsed_steps":1,"eaten":[],"targets_hit":[],"reason":null}}}
//! {"id":5,"type":"step","data":{"actions":[[0.0,..],[1.0,..]]}}
//! {"id":5,"type":"step","data":{"observations":[[..],[..]],"rewards":[-0.01,-0.01],"terminated":[false,false],"truncated":[false,false],"infos":[{..,"autoreset":null},..]}}
//! {"id":6,"type":"step","data":{"actions":"AAAAAAAA4D8AAAAAAADgPw=="}}   (base64, PROTOCOL.md 4.12)
//! ```

use super::{Apply, Context};
use crate::action::{Action, ActionRules, BatchAction, Clamp};
use crate::batch::{Batch, StepFailure};
use crate::exec::{CpuBudget, Units, SLICE};
use crate::session::{Mode, Session, SessionWork};
use octopus_protocol::{BatchStepRequest, ReplyBody, StepReply, StepRequest};
use octopus_protocol::{ErrorCode, ProtoError};
use std::time::Instant;

impl Apply for StepRequest {
    /// Validates (or clamps) the action and steps the environment on the executor, in
    /// slices, within the request's CPU budget.
    async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        let budget = CpuBudget::new(ctx.config.max_step_time);
        ctx.sim
            .run(SingleStep {
                request: Some(self),
                action: None,
                budget,
            })
            .await
    }
}

/// A single environment's `step` as sliced work.
struct SingleStep {
    /// The request, until the step has begun.
    request: Option<StepRequest>,
    /// The checked action, once the step has begun.
    action: Option<Action>,
    budget: CpuBudget,
}

impl SessionWork for SingleStep {
    type Output = ReplyBody;

    fn units(&self, session: &Session) -> crate::exec::Units {
        Units::of_request(session.unit_ns, session.step_ns)
    }

    fn budget(&self) -> Option<&CpuBudget> {
        Some(&self.budget)
    }

    fn slice(
        &mut self,
        session: &mut Session,
        until: Instant,
    ) -> Option<Result<ReplyBody, ProtoError>> {
        // The executor charged the slices so far; a step that completes in the slice that
        // spends the budget still answers.
        if self.budget.spent() {
            if let Ok(env) = session.env() {
                env.abandon_step();
            }
            return Some(Err(deadline_exceeded(&self.budget, "the episode is over")));
        }
        if let Some(request) = self.request.take() {
            if let Err(e) = self.begin(request, session) {
                return Some(Err(e));
            }
        }
        let per_call = integrator_steps_per_call(session.unit_ns);
        let mut advance = || -> Result<Option<_>, ProtoError> {
            let env = session.env()?;
            loop {
                if let Some(outcome) = env.continue_step(per_call)? {
                    return Ok(Some(outcome));
                }
                if Instant::now() >= until {
                    return Ok(None);
                }
            }
        };
        match advance() {
            Err(e) => Some(Err(e)),
            Ok(Some(outcome)) => {
                let encoding = session.encoding;
                let Ok(env) = session.env() else {
                    return Some(Err(ProtoError::no_env()));
                };
                let observation = env.observation().to_vec();
                let action = self.action.as_ref().map_or(&[][..], Action::values);
                let recording_error = session.record_step(action, &outcome, &observation);
                Some(Ok(ReplyBody::Step(StepReply {
                    observation: encoding.observation(observation),
                    reward: outcome.reward,
                    terminated: outcome.terminated,
                    truncated: outcome.truncated,
                    info: outcome.info,
                    recording_error,
                })))
            }
            Ok(None) => None,
        }
    }
}

impl SingleStep {
    fn begin(&mut self, request: StepRequest, session: &mut Session) -> Result<(), ProtoError> {
        let (clamp, encoding) = (session.clamp_actions, session.encoding);
        if let Mode::Batch(batch) = &session.mode {
            return Err(ProtoError::bad_request(format!(
                "this session holds a batch of {} environments: send `actions`, \
                 one action per environment",
                batch.len()
            )));
        }
        let env = session.env()?;
        let expected: usize = env.spec().action_space.shape.iter().product();
        // Validated here, before the env sees it, so that bad_action
        // is reported before no_episode/episode_over whatever order
        // the simulation checks in (PROTOCOL.md section 4).
        let rules = ActionRules {
            len: expected,
            clamp: if clamp { Clamp::On } else { Clamp::Off },
            encoding,
        };
        let action = Action::parse(&request.action, &rules)?;
        env.begin_step(action.values())?;
        self.action = Some(action);
        Ok(())
    }
}

/// Integrator steps to advance between looks at the clock: about a tenth of a slice.
pub(crate) fn integrator_steps_per_call(unit_ns: f64) -> u32 {
    let per = (SLICE.as_nanos() as f64 / 10.0) / unit_ns.max(1.0);
    per.clamp(1.0, 1e6) as u32
}

/// The error of a request cut off at its CPU budget; `what` says what ended.
pub(crate) fn deadline_exceeded(budget: &CpuBudget, what: &str) -> ProtoError {
    ProtoError::new(
        ErrorCode::DeadlineExceeded,
        format!(
            "the step used up its CPU budget of {:.3} s (--max-step-seconds) and was cut off \
             after {:.3} s; {what}: send reset",
            budget.limit().as_secs_f64(),
            budget.used().as_secs_f64()
        ),
    )
}

impl Apply for BatchStepRequest {
    /// Validates every action of the batch, then steps all environments in parts that
    /// run in parallel and in slices; any defect refuses the whole request before anything
    /// steps.
    async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        let session = ctx.sim.take()?;
        let (values_in, values_out) = batch_values(&session);
        // If this future is dropped (the client left), the session goes with the closure,
        // as with the parts below.
        let (mut session, checked) = ctx
            .sim
            .with_values(values_in, session, move |session| {
                check_batch_step(&self, session)
            })
            .await?;
        let (flat, mut batch) = match checked {
            // The batch leaves the session while its parts run; nothing sees the session
            // until it is restored below, with the batch back in it.
            Ok(flat) => match std::mem::take(&mut session.mode) {
                Mode::Batch(batch) => (flat, batch),
                other => {
                    session.mode = other;
                    ctx.sim.restore(session);
                    return Err(ProtoError::no_env());
                }
            },
            Err(e) => {
                ctx.sim.restore(session);
                return Err(e);
            }
        };
        let budget = CpuBudget::new(ctx.config.max_step_time);
        let per_call = integrator_steps_per_call(session.unit_ns);
        let parts =
            batch.split_for_step(flat.values(), ctx.sim.executor().slots(), &budget, per_call);
        // A part's smallest piece is one integrator step of a group of environments.
        let group = batch.len().min(octopus_sim::EnvBatch::GROUP) as f64;
        let units = Units::of_request(session.unit_ns * group, session.step_ns);
        // If this future is dropped (the client left), the parts are cancelled and the
        // session, taken out above, goes with them.
        let outputs = match ctx.sim.run_parts(parts, units).await {
            Ok(outputs) => outputs,
            Err(e) => {
                ctx.sim.restore(session);
                return Err(e);
            }
        };
        let (mut batch, result) = ctx
            .sim
            .with_values(values_out, batch, move |batch| batch.join_step(outputs))
            .await?;
        let reply = match result {
            Ok(reply) => Ok(ReplyBody::BatchStep(reply)),
            Err(StepFailure::Failed(e)) => Err(e),
            Err(StepFailure::Cut) => {
                batch.end_episodes();
                Err(deadline_exceeded(
                    &budget,
                    "every episode of the batch is over (environments that had stepped keep \
                     their new state)",
                ))
            }
        };
        session.mode = Mode::Batch(batch);
        ctx.sim.restore(session);
        reply
    }
}

/// How many action values a batch step of this session reads and how many observation
/// values it answers with (0, 0 when the session holds no batch).
fn batch_values(session: &Session) -> (usize, usize) {
    match &session.mode {
        Mode::Batch(batch) => {
            let spec = batch.spec();
            let action: usize = spec.action_space.shape.iter().product();
            let observation: usize = spec.observation_space.shape.iter().product();
            (batch.len() * action, batch.len() * observation)
        }
        _ => (0, 0),
    }
}

/// Checks a batch step's actions against the session.
fn check_batch_step(
    request: &BatchStepRequest,
    session: &mut Session,
) -> Result<BatchAction, ProtoError> {
    let (clamp, encoding) = (session.clamp_actions, session.encoding);
    let batch: &Batch = match &session.mode {
        Mode::Batch(batch) => batch,
        Mode::Single(_) => {
            return Err(ProtoError::bad_request(
                "`actions` is for batches and this session has a single environment: \
                 send `action`, or make with `count`",
            ))
        }
        Mode::Idle => return Err(ProtoError::no_env()),
    };
    let rules = ActionRules {
        len: batch.spec().action_space.shape.iter().product(),
        clamp: if clamp { Clamp::On } else { Clamp::Off },
        encoding,
    };
    let flat = BatchAction::parse(&request.actions, batch.len(), &rules)?;
    batch.check_step()?;
    Ok(flat)
}
