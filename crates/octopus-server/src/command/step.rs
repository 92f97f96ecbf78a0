//! `step`: apply one action.
//!
//! # Format
//!
//! ```text
//! {"id":4,"type":"step","data":{"action":[0.0,0.5,1.0,..]}}
//! {"id":4,"type":"step","data":{"observation":[..],"reward":-0.01,"terminated":false,"truncated":false,"info":{"elapsed_steps":1,"eaten":[],"targets_hit":[],"reason":null}}}
//! ```

use super::Context;
use crate::error::ProtoError;
use crate::protocol::{json_kind, ReplyBody, StepReply, StepRequest};
use serde_json::Value;

impl StepRequest {
    /// Validates (or clamps) the action and steps the environment on the
    /// simulation thread.
    pub(crate) async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        ctx.sim
            .call(move |session| {
                let clamp = session.clamp_actions;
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

/// Checks length, type and range of every value; clamps finite values into
/// [0, 1] when the session asked for it.
fn to_action(values: &[Value], expected: usize, clamp: bool) -> Result<Vec<f64>, ProtoError> {
    if values.len() != expected {
        return Err(ProtoError::bad_action(format!(
            "action has {} values, expected {expected}",
            values.len()
        )));
    }
    values
        .iter()
        .enumerate()
        .map(|(i, v)| {
            // serde_json only produces finite numbers, so `as_f64` on a
            // number is always finite; null is how a non-finite value
            // would arrive.
            let x = match v.as_f64() {
                Some(x) if x.is_finite() => x,
                _ => {
                    return Err(ProtoError::bad_action(format!(
                        "action[{i}] is {}, expected a finite number in [0, 1]",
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
                    "action[{i}] = {x} is outside [0, 1]: send values in [0, 1], \
                     or make the environment with \"clamp_actions\": true"
                )))
            }
        })
        .collect()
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
