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

use super::Context;
use crate::batch::{Batch, StepFailure};
use crate::encoding::{Encoding, UnpackError};
use crate::error::{ErrorCode, ProtoError};
use crate::exec::{CpuBudget, SLICE};
use crate::protocol::{
    json_kind, ActionData, BatchActions, BatchStepRequest, ReplyBody, StepReply, StepRequest,
};
use crate::session::{Session, SessionWork};
use serde_json::Value;
use std::time::Instant;

impl StepRequest {
    /// Validates (or clamps) the action and steps the environment on the executor, in
    /// slices, within the request's CPU budget.
    pub(crate) async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        let budget = CpuBudget::new(ctx.config.max_step_time);
        ctx.sim
            .run(SingleStep {
                request: Some(self),
                action: Vec::new(),
                budget,
            })
            .await
    }
}

/// A single environment's `step` as sliced work.
struct SingleStep {
    /// The request, until the step has begun.
    request: Option<StepRequest>,
    /// The checked action.
    action: Vec<f64>,
    budget: CpuBudget,
}

impl SessionWork for SingleStep {
    type Output = ReplyBody;

    fn units(&self, session: &Session) -> crate::exec::Units {
        crate::exec::Units::of_request(session.unit_ns, session.step_ns)
    }

    fn slice(
        &mut self,
        session: &mut Session,
        until: Instant,
    ) -> Option<Result<ReplyBody, ProtoError>> {
        if let Some(request) = self.request.take() {
            if let Err(e) = self.begin(request, session) {
                return Some(Err(e));
            }
        }
        let per_call = integrator_steps_per_call(session.unit_ns);
        let budget = self.budget.clone();
        let (done, spent) = budget.meter(|| -> Result<Option<_>, ProtoError> {
            let env = session.env()?;
            loop {
                if let Some(outcome) = env.continue_step(per_call)? {
                    return Ok(Some(outcome));
                }
                if Instant::now() >= until {
                    return Ok(None);
                }
            }
        });
        match done {
            Err(e) => Some(Err(e)),
            Ok(Some(outcome)) => {
                let encoding = session.encoding;
                let Ok(env) = session.env() else {
                    return Some(Err(ProtoError::no_env()));
                };
                let observation = env.observation().to_vec();
                let recording_error = session.record_step(&self.action, &outcome, &observation);
                Some(Ok(ReplyBody::Step(StepReply {
                    observation: encoding.observation(observation),
                    reward: outcome.reward,
                    terminated: outcome.terminated,
                    truncated: outcome.truncated,
                    info: outcome.info,
                    recording_error,
                })))
            }
            Ok(None) if spent => {
                if let Ok(env) = session.env() {
                    env.abandon_step();
                }
                Some(Err(deadline_exceeded(&self.budget, "the episode is over")))
            }
            Ok(None) => None,
        }
    }
}

impl SingleStep {
    fn begin(&mut self, request: StepRequest, session: &mut Session) -> Result<(), ProtoError> {
        let (clamp, encoding) = (session.clamp_actions, session.encoding);
        if let Some(batch) = &session.batch {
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
        self.action = match &request.action {
            ActionData::Array(values) => to_action(values, expected, clamp)?,
            ActionData::Base64(text) => {
                let values = unpack(encoding, text, None, expected)?;
                let mut action = Vec::with_capacity(expected);
                check_numbers(&values, clamp, "action", &mut action)?;
                action
            }
        };
        env.begin_step(&self.action)?;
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

impl BatchStepRequest {
    /// Validates every action of the batch, then steps all environments in parts that
    /// run in parallel and in slices; any defect refuses the whole request before anything
    /// steps.
    pub(crate) async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        let mut session = ctx.sim.take()?;
        let checked = check_batch_step(&self, &mut session);
        let (flat, mut batch) = match checked {
            Ok(flat) => match session.batch.take() {
                Some(batch) => (flat, batch),
                None => {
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
        let parts = batch.split_for_step(&flat, ctx.sim.executor().slots(), &budget, per_call);
        let units = crate::exec::Units::of_request(session.unit_ns, session.step_ns);
        // If this future is dropped (the client left), the parts are cancelled and the
        // session, taken out above, goes with them.
        let outputs = ctx.sim.run_parts(parts, units).await;
        let result = match outputs {
            Ok(outputs) => batch.join_step(outputs),
            Err(e) => {
                ctx.sim.restore(session);
                return Err(e);
            }
        };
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
        session.batch = Some(batch);
        ctx.sim.restore(session);
        reply
    }
}

/// Checks a batch step's actions against the session: the flat action buffer.
fn check_batch_step(
    request: &BatchStepRequest,
    session: &mut Session,
) -> Result<Vec<f64>, ProtoError> {
    let (clamp, encoding) = (session.clamp_actions, session.encoding);
    if session.env.is_some() {
        return Err(ProtoError::bad_request(
            "`actions` is for batches and this session has a single environment: \
             send `action`, or make with `count`",
        ));
    }
    let batch: &Batch = session.batch.as_ref().ok_or_else(ProtoError::no_env)?;
    let expected: usize = batch.spec().action_space.shape.iter().product();
    let mut flat = Vec::with_capacity(expected * batch.len());
    match &request.actions {
        BatchActions::Base64(text) => {
            let values = unpack(encoding, text, Some(batch.len()), expected)?;
            for (i, action) in values.chunks(expected.max(1)).enumerate() {
                check_numbers(action, clamp, &format!("actions[{i}]"), &mut flat)?;
            }
        }
        BatchActions::Arrays(actions) => {
            if actions.len() != batch.len() {
                return Err(ProtoError::bad_action(format!(
                    "actions has {} entries, expected {} (one action per environment)",
                    actions.len(),
                    batch.len()
                )));
            }
            for (i, action) in actions.iter().enumerate() {
                let label = format!("actions[{i}]");
                let Value::Array(values) = action else {
                    return Err(ProtoError::bad_action(format!(
                        "{label} is {}, expected an array of {expected} numbers in [0, 1]",
                        json_kind(action)
                    )));
                };
                check_action(values, expected, clamp, &label, &mut flat)?;
            }
        }
    }
    batch.check_step()?;
    Ok(flat)
}

/// Checks length, type and range of every value; clamps finite values into
/// [0, 1] when the session asked for it.
fn to_action(values: &[Value], expected: usize, clamp: bool) -> Result<Vec<f64>, ProtoError> {
    let mut action = Vec::with_capacity(expected);
    check_action(values, expected, clamp, "action", &mut action)?;
    Ok(action)
}

/// [`to_action`], appending to `out`; `label` names the action in messages.
fn check_action(
    values: &[Value],
    expected: usize,
    clamp: bool,
    label: &str,
    out: &mut Vec<f64>,
) -> Result<(), ProtoError> {
    if values.len() != expected {
        return Err(ProtoError::bad_action(format!(
            "{label} has {} values, expected {expected}",
            values.len()
        )));
    }
    for (i, v) in values.iter().enumerate() {
        out.push(check_value(v, i, clamp, label)?);
    }
    Ok(())
}

/// Decodes a base64 `action` (`envs` = `None`) or a batch's `actions`
/// (`Some(N)`) of `per_env` values each, in the session's encoding.
fn unpack(
    encoding: Encoding,
    text: &str,
    envs: Option<usize>,
    per_env: usize,
) -> Result<Vec<f64>, ProtoError> {
    let count = per_env * envs.unwrap_or(1);
    encoding.unpack(text, count).map_err(|e| {
        let (label, values) = match envs {
            None => ("action", format!("{per_env}")),
            Some(n) => ("actions", format!("{n} environments × {per_env}")),
        };
        let why = match e {
            UnpackError::Length { got, expected } => format!(
                "decodes to {got} bytes, expected {expected} ({values} {} values of {} bytes)",
                encoding.value_name(),
                encoding.value_bytes(),
            ),
            other => other.to_string(),
        };
        ProtoError::bad_action(format!("{label} (base64) {why}"))
    })
}

/// Checks unpacked values (and clamps them) into `out`; `label` names the
/// action in messages, as for arrays.
fn check_numbers(
    values: &[f64],
    clamp: bool,
    label: &str,
    out: &mut Vec<f64>,
) -> Result<(), ProtoError> {
    for (i, &x) in values.iter().enumerate() {
        // Rust prints NaN and the infinities as "NaN", "inf" and "-inf".
        out.push(check_number(x, i, clamp, label, &x.to_string())?);
    }
    Ok(())
}

/// One action value, checked (and clamped).
fn check_value(v: &Value, i: usize, clamp: bool, label: &str) -> Result<f64, ProtoError> {
    // serde_json only produces finite numbers, so `as_f64` on a
    // number is always finite; null is how a non-finite value
    // would arrive.
    match v.as_f64() {
        Some(x) => check_number(x, i, clamp, label, "null"),
        None => Err(ProtoError::bad_action(format!(
            "{label}[{i}] is {}, expected a finite number in [0, 1]",
            if v.is_null() { "null" } else { json_kind(v) }
        ))),
    }
}

/// One number, checked (and clamped); `shown` names it when it is not
/// finite ("null" in JSON; "NaN", "inf", "-inf" when unpacked).
fn check_number(
    x: f64,
    i: usize,
    clamp: bool,
    label: &str,
    shown: &str,
) -> Result<f64, ProtoError> {
    if !x.is_finite() {
        return Err(ProtoError::bad_action(format!(
            "{label}[{i}] is {shown}, expected a finite number in [0, 1]"
        )));
    }
    if (0.0..=1.0).contains(&x) {
        Ok(x)
    } else if clamp {
        Ok(x.clamp(0.0, 1.0))
    } else {
        Err(ProtoError::bad_action(format!(
            "{label}[{i}] = {x} is outside [0, 1]: send values in [0, 1], \
             or make the environment with \"clamp_actions\": true"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorCode;
    use serde_json::json;

    #[test]
    fn actions_are_checked_and_clamped() {
        let vals = |v: Value| v.as_array().cloned().unwrap_or_default();
        let e = to_action(&vals(json!([0.5])), 2, false).unwrap_err();
        assert_eq!(e.code, ErrorCode::BadAction);
        assert_eq!(e.message, "action has 1 values, expected 2");
        let e = to_action(&vals(json!([0.5, null])), 2, true).unwrap_err();
        assert!(e.message.starts_with("action[1] is null"), "{}", e.message);
        let e = to_action(&vals(json!([0.5, "x"])), 2, true).unwrap_err();
        assert!(
            e.message.starts_with("action[1] is a string"),
            "{}",
            e.message
        );
        let e = to_action(&vals(json!([1.5, 0])), 2, false).unwrap_err();
        assert!(
            e.message.starts_with("action[0] = 1.5 is outside"),
            "{}",
            e.message
        );
        assert_eq!(
            to_action(&vals(json!([1.5, -2])), 2, true).unwrap(),
            vec![1.0, 0.0]
        );
        assert_eq!(
            to_action(&vals(json!([1, 0.25])), 2, false).unwrap(),
            vec![1.0, 0.25]
        );
    }

    /// Base64 actions get the array form's checks and messages.
    #[test]
    fn base64_actions_are_checked_like_arrays() {
        let pack = |e: Encoding, v: &[f64]| e.pack(std::iter::once(v));
        let check = |e: Encoding, v: &[f64], envs: Option<usize>, per: usize| {
            let values = unpack(e, &pack(e, v), envs, per)?;
            let mut out = Vec::new();
            for (i, a) in values.chunks(per).enumerate() {
                let label = envs.map_or("action".to_string(), |_| format!("actions[{i}]"));
                check_numbers(a, false, &label, &mut out)?;
            }
            Ok::<_, ProtoError>(out)
        };
        assert_eq!(
            check(Encoding::F64, &[0.25, 1.0], None, 2).unwrap(),
            vec![0.25, 1.0]
        );
        let e = check(Encoding::F64, &[0.25], None, 2).unwrap_err();
        assert_eq!(e.code, ErrorCode::BadAction);
        assert_eq!(
            e.message,
            "action (base64) decodes to 8 bytes, expected 16 (2 float64 values of 8 bytes)"
        );
        let e = check(Encoding::F32, &[0.5; 5], Some(2), 3).unwrap_err();
        assert_eq!(
            e.message,
            "actions (base64) decodes to 20 bytes, expected 24 \
             (2 environments × 3 float32 values of 4 bytes)"
        );
        let e = check(Encoding::F64, &[0.5, 0.5, 0.5, f64::NAN], Some(2), 2).unwrap_err();
        assert!(
            e.message
                .starts_with("actions[1][1] is NaN, expected a finite number"),
            "{}",
            e.message
        );
        let e = check(Encoding::F64, &[f64::NEG_INFINITY], None, 1).unwrap_err();
        assert!(e.message.starts_with("action[0] is -inf"), "{}", e.message);
        let e = check(Encoding::F64, &[0.5, 1.5], Some(1), 2).unwrap_err();
        assert!(
            e.message
                .starts_with("actions[0][1] = 1.5 is outside [0, 1]"),
            "{}",
            e.message
        );
        let e = unpack(Encoding::F64, "%%%", None, 1).unwrap_err();
        assert!(
            e.message.starts_with("action (base64) is not valid base64"),
            "{}",
            e.message
        );
    }
}
