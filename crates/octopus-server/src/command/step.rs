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
use crate::error::ProtoError;
use crate::protocol::{json_kind, BatchStepRequest, ReplyBody, StepReply, StepRequest};
use serde_json::Value;

impl StepRequest {
    /// Validates (or clamps) the action and steps the environment on the
    /// simulation thread.
    pub(crate) async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        ctx.sim
            .call(move |session| {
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
                let action = to_action(&self.action, expected, clamp)?;
                let outcome = env.step(&action)?;
                let observation = env.observation().to_vec();
                let recording_error = session.record_step(&action, &outcome, &observation);
                Ok(ReplyBody::Step(StepReply {
                    observation,
                    reward: outcome.reward,
                    terminated: outcome.terminated,
                    truncated: outcome.truncated,
                    info: outcome.info,
                    recording_error,
                }))
            })
            .await
    }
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
