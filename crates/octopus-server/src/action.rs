//! Actions: where a client's action enters the server, checked once.
//!
//! A `step`'s `action` (or a batch's `actions`) arrives as raw JSON or base64
//! ([`ActionData`], [`BatchActions`]) and leaves here as an [`Action`] (or a
//! [`BatchAction`]): the right length, every value finite and in [0, 1] (clamped if the
//! session asked for it). Every path that steps an environment on a client's behalf (a
//! `step`, a batched `step`, an evaluation server's `step`) goes through [`Action::parse`]
//! or [`BatchAction::parse`], so each defect has one message wherever it is sent. The
//! simulation checks again (it is a library with other callers), but never sees an action
//! from here that it would refuse.

use octopus_protocol::encoding::{Encoding, UnpackError};
use octopus_protocol::{json_kind, ActionData, BatchActions, ProtoError};
use serde_json::Value;

/// What finite values outside [0, 1] become.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clamp {
    /// Clamped into [0, 1] (`make` with `"clamp_actions": true`).
    On,
    /// Refused, with a hint that `make` can turn clamping on.
    Off,
    /// Refused; the session cannot clamp (an evaluation server has no `make`).
    Unavailable,
}

/// What a session's actions must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActionRules {
    /// Values per action (`action_space.shape[0]`).
    pub len: usize,
    /// What out-of-range values become.
    pub clamp: Clamp,
    /// How a base64 action is read (binary64 unless the session's encoding is `f32`).
    pub encoding: Encoding,
}

/// One environment's action, checked against its [`ActionRules`].
#[derive(Debug, Clone, PartialEq)]
pub struct Action(Vec<f64>);

impl Action {
    /// Checks (and clamps) an action as sent.
    pub fn parse(data: &ActionData, rules: &ActionRules) -> Result<Action, ProtoError> {
        let mut action = Vec::with_capacity(rules.len);
        match data {
            ActionData::Array(values) => {
                check_action(values, rules.len, rules.clamp, Label::Action, &mut action)?
            }
            ActionData::Base64(text) => {
                let values = unpack(rules.encoding, text, None, rules.len)?;
                check_numbers(&values, rules.clamp, Label::Action, &mut action)?;
            }
        }
        Ok(Action(action))
    }

    /// The values, each finite and in [0, 1].
    pub fn values(&self) -> &[f64] {
        &self.0
    }
}

/// A batch's actions, checked: one [`Action`]'s worth of values per environment, in
/// environment order (row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct BatchAction(Vec<f64>);

impl BatchAction {
    /// Checks (and clamps) the actions of a batch of `envs` environments as sent.
    pub fn parse(
        actions: &BatchActions,
        envs: usize,
        rules: &ActionRules,
    ) -> Result<BatchAction, ProtoError> {
        let (expected, clamp) = (rules.len, rules.clamp);
        let mut flat = Vec::with_capacity(expected * envs);
        match actions {
            BatchActions::Base64(text) => {
                let values = unpack(rules.encoding, text, Some(envs), expected)?;
                for (i, action) in values.chunks(expected.max(1)).enumerate() {
                    check_numbers(action, clamp, Label::Env(i), &mut flat)?;
                }
            }
            BatchActions::Arrays(actions) => {
                if actions.len() != envs {
                    return Err(ProtoError::bad_action(format!(
                        "actions has {} entries, expected {envs} (one action per environment)",
                        actions.len(),
                    )));
                }
                for (i, action) in actions.iter().enumerate() {
                    let label = Label::Env(i);
                    let Value::Array(values) = action else {
                        return Err(ProtoError::bad_action(format!(
                            "{label} is {}, expected an array of {expected} numbers in [0, 1]",
                            json_kind(action)
                        )));
                    };
                    check_action(values, expected, clamp, label, &mut flat)?;
                }
            }
        }
        Ok(BatchAction(flat))
    }

    /// Every environment's values, one action after another.
    pub fn values(&self) -> &[f64] {
        &self.0
    }
}

/// Checks length, type and range of every value (clamping finite values into [0, 1] when
/// the session asked for it), appending to `out`; `label` names the action in messages.
fn check_action(
    values: &[Value],
    expected: usize,
    clamp: Clamp,
    label: Label,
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
    clamp: Clamp,
    label: Label,
    out: &mut Vec<f64>,
) -> Result<(), ProtoError> {
    for (i, &x) in values.iter().enumerate() {
        // Rust prints NaN and the infinities as "NaN", "inf" and "-inf".
        out.push(check_number(x, i, clamp, label, Shown::Value)?);
    }
    Ok(())
}

/// One action value, checked (and clamped).
fn check_value(v: &Value, i: usize, clamp: Clamp, label: Label) -> Result<f64, ProtoError> {
    // serde_json only produces finite numbers, so `as_f64` on a
    // number is always finite; null is how a non-finite value
    // would arrive.
    match v.as_f64() {
        Some(x) => check_number(x, i, clamp, label, Shown::Null),
        None => Err(ProtoError::bad_action(format!(
            "{label}[{i}] is {}, expected a finite number in [0, 1]",
            if v.is_null() { "null" } else { json_kind(v) }
        ))),
    }
}

/// Which action a message is about: a single environment's, or environment `i`'s of a
/// batch. Formatted only when a message is written: a batch's actions are checked value by
/// value, hundreds of thousands of them, on the reactor thread.
#[derive(Debug, Clone, Copy)]
enum Label {
    Action,
    Env(usize),
}

impl std::fmt::Display for Label {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Label::Action => f.write_str("action"),
            Label::Env(i) => write!(f, "actions[{i}]"),
        }
    }
}

/// How a value that is not finite is named in a message: `null` is how JSON carries one;
/// an unpacked value is printed (Rust prints "NaN", "inf" and "-inf").
#[derive(Debug, Clone, Copy)]
enum Shown {
    Null,
    Value,
}

/// One number, checked (and clamped).
///
/// NOTE: nothing here is formatted unless the value is refused. Printing every value in
/// advance, in case it was not finite, cost a 64-environment `arm-1000` batch about 20 ms of
/// float formatting per step on the reactor thread, where honest clients' light steps wait.
fn check_number(
    x: f64,
    i: usize,
    clamp: Clamp,
    label: Label,
    shown: Shown,
) -> Result<f64, ProtoError> {
    if !x.is_finite() {
        let shown = match shown {
            Shown::Null => "null".to_owned(),
            Shown::Value => x.to_string(),
        };
        return Err(ProtoError::bad_action(format!(
            "{label}[{i}] is {shown}, expected a finite number in [0, 1]"
        )));
    }
    if (0.0..=1.0).contains(&x) {
        Ok(x)
    } else if clamp == Clamp::On {
        Ok(x.clamp(0.0, 1.0))
    } else {
        let hint = match clamp {
            Clamp::Off => ", or make the environment with \"clamp_actions\": true",
            _ => "",
        };
        Err(ProtoError::bad_action(format!(
            "{label}[{i}] = {x} is outside [0, 1]: send values in [0, 1]{hint}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use octopus_protocol::ErrorCode;
    use serde_json::json;

    fn to_action(values: &[Value], len: usize, clamp: bool) -> Result<Vec<f64>, ProtoError> {
        let clamp = if clamp { Clamp::On } else { Clamp::Off };
        Action::parse(
            &ActionData::Array(values.to_vec()),
            &ActionRules {
                len,
                clamp,
                encoding: Encoding::Json,
            },
        )
        .map(|a| a.values().to_vec())
    }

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
                let label = envs.map_or(Label::Action, |_| Label::Env(i));
                check_numbers(a, Clamp::Off, label, &mut out)?;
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
