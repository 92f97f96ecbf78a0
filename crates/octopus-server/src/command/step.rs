//! `step`: apply one action (in a batch: one per environment).
//!
//! # Format
//!
//! ```text
//! {"id":4,"type":"step","data":{"action":[0.0,0.5,1.0,..]}}
//! {"id":4,"type":"step","data":{"observation":[..],"reward":-0.01,"terminated":false,"truncated":false,"info":{"elapsed_steps":1,"eaten":[],"targets_hit":[],"reason":null}}}
//! {"id":5,"type":"step","data":{"actions":[[0.0,..],[1.0,..]]}}
//! {"id":5,"type":"step","data":{"observations":[[..],[..]],"rewards":[-0.01,-0.01],"terminated":[false,false],"truncated":[false,false],"infos":[{..,"autoreset":null},..]}}
//! ```

use super::Context;
use crate::error::{ErrorCode, ProtoError};
use crate::exec::{CpuBudget, SLICE};
use crate::protocol::{json_kind, BatchStepRequest, ReplyBody, StepReply, StepRequest};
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
                let Ok(env) = session.env() else {
                    return Some(Err(ProtoError::no_env()));
                };
                let observation = env.observation().to_vec();
                let recording_error = session.record_step(&self.action, &outcome, &observation);
                Some(Ok(ReplyBody::Step(StepReply {
                    observation,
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
                Some(Err(deadline_exceeded(&self.budget, "the episode")))
            }
            Ok(None) => None,
        }
    }
}

impl SingleStep {
    fn begin(&mut self, request: StepRequest, session: &mut Session) -> Result<(), ProtoError> {
        let clamp = session.clamp_actions;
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
        self.action = to_action(&request.action, expected, clamp)?;
        env.begin_step(&self.action)?;
        Ok(())
    }
}

/// Integrator steps to advance between looks at the clock: about a tenth of a slice.
pub(crate) fn integrator_steps_per_call(unit_ns: f64) -> u32 {
    let per = (SLICE.as_nanos() as f64 / 10.0) / unit_ns.max(1.0);
    per.clamp(1.0, 1e6) as u32
}

/// The error of a request cut off at its CPU budget; `what` ended.
pub(crate) fn deadline_exceeded(budget: &CpuBudget, what: &str) -> ProtoError {
    ProtoError::new(
        ErrorCode::DeadlineExceeded,
        format!(
            "the step used its CPU budget of {:.3} s (--max-step-seconds) and was cut off after \
             {:.3} s; {what} is over and the state is as before this step: send reset",
            budget.limit().as_secs_f64(),
            budget.used().as_secs_f64()
        ),
    )
}

impl BatchStepRequest {
    /// Validates every action of the batch, then steps all environments (in
    /// parallel); any defect refuses the whole request before anything steps.
    pub(crate) async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        ctx.sim
            .call(move |session| {
                let clamp = session.clamp_actions;
                if session.env.is_some() {
                    return Err(ProtoError::bad_request(
                        "`actions` is for batches and this session has a single environment: \
                         send `action`, or make with `count`",
                    ));
                }
                let batch = session.batch.as_mut().ok_or_else(ProtoError::no_env)?;
                let expected: usize = batch.spec().action_space.shape.iter().product();
                if self.actions.len() != batch.len() {
                    return Err(ProtoError::bad_action(format!(
                        "actions has {} entries, expected {} (one action per environment)",
                        self.actions.len(),
                        batch.len()
                    )));
                }
                let mut flat = Vec::with_capacity(expected * batch.len());
                for (i, action) in self.actions.iter().enumerate() {
                    let label = format!("actions[{i}]");
                    let Value::Array(values) = action else {
                        return Err(ProtoError::bad_action(format!(
                            "{label} is {}, expected an array of {expected} numbers in [0, 1]",
                            json_kind(action)
                        )));
                    };
                    check_action(values, expected, clamp, &label, &mut flat)?;
                }
                Ok(ReplyBody::BatchStep(batch.step(&flat)?))
            })
            .await
    }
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

/// One action value, checked (and clamped).
fn check_value(v: &Value, i: usize, clamp: bool, label: &str) -> Result<f64, ProtoError> {
    // serde_json only produces finite numbers, so `as_f64` on a
    // number is always finite; null is how a non-finite value
    // would arrive.
    let x = match v.as_f64() {
        Some(x) if x.is_finite() => x,
        _ => {
            return Err(ProtoError::bad_action(format!(
                "{label}[{i}] is {}, expected a finite number in [0, 1]",
                if v.is_null() { "null" } else { json_kind(v) }
            )))
        }
    };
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
}
