//! Error codes and the protocol error a client is told of (PROTOCOL.md section 5).

use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::fmt;

/// The `error.code` of an error reply (PROTOCOL.md section 5).
///
/// The wire names are derived from the variant names, by serde for the JSON and by strum for
/// [`ErrorCode::as_str`] and [`ErrorCode::ALL`], so that a new code cannot be left out of
/// either; a test checks that the two spell every code alike.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    Serialize,
    Deserialize,
    strum::IntoStaticStr,
    strum::VariantArray,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum ErrorCode {
    /// The line is not JSON.
    BadJson,
    /// The line is not UTF-8; the connection closes.
    BadFrame,
    /// The request `type` is unknown.
    UnknownCommand,
    /// The request has the wrong shape.
    BadRequest,
    /// The `step` action is invalid.
    BadAction,
    /// The command needs an environment; send `make` first.
    NoEnv,
    /// `step` before the first `reset`.
    NoEpisode,
    /// `step` after the episode ended.
    EpisodeOver,
    /// `make` named a scene that is not built in.
    UnknownScene,
    /// `make` got an inline scene or overrides that do not validate.
    InvalidScene,
    /// `hello` asked for another protocol version.
    VersionMismatch,
    /// A line over the length limit (closes), or a scene over a limit.
    TooLarge,
    /// The server is at its connection limit; the connection closes.
    Busy,
    /// The session was idle too long; the connection closes.
    Timeout,
    /// A server or simulation bug.
    Internal,
    /// The server is stopping; the connection closes.
    ShuttingDown,
    /// The server requires an access token and the session has not sent the right one.
    Unauthorized,
    /// An evaluation server refuses the command (`make`, `reset`, state access).
    Forbidden,
    /// On an evaluation server, the step came after the think-time limit; the
    /// episode was aborted.
    ThinkTimeExceeded,
    /// The request's estimated cost (memory or compute) exceeds a budget; nothing was done.
    OverBudget,
    /// The request used up its compute budget and was cut off; its episodes are over.
    DeadlineExceeded,
}

impl ErrorCode {
    /// Every code, in the order of the protocol's table (the order of declaration).
    pub const ALL: &'static [ErrorCode] = <ErrorCode as strum::VariantArray>::VARIANTS;

    /// The code as written on the wire, e.g. `"bad_json"`.
    pub fn as_str(self) -> &'static str {
        self.into()
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An error that is reported to the client as an error reply.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{code}: {message}")]
pub struct ProtoError {
    /// Machine-readable code.
    pub code: ErrorCode,
    /// What was wrong and what was expected.
    pub message: String,
}

impl ProtoError {
    /// An error with the given code and message.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        ProtoError {
            code,
            message: message.into(),
        }
    }

    /// A `bad_request` error.
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(ErrorCode::BadRequest, message)
    }

    /// A `bad_action` error.
    pub fn bad_action(message: impl Into<String>) -> Self {
        Self::new(ErrorCode::BadAction, message)
    }

    /// An `internal` error.
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(ErrorCode::Internal, message)
    }

    /// Whether the connection closes after this error's reply: after `internal` nothing the
    /// session held can be trusted (PROTOCOL.md 5.1).
    pub fn closes_session(&self) -> bool {
        self.code == ErrorCode::Internal
    }

    /// The `no_env` error every environment command shares.
    pub fn no_env() -> Self {
        Self::new(
            ErrorCode::NoEnv,
            "this session has no environment: send make first",
        )
    }
}

impl ProtoError {
    /// The refusal of a single-environment command (`get_state`,
    /// `set_state`) in a session that holds a batch of `count`.
    pub fn single_env_only(count: usize) -> Self {
        Self::bad_request(format!(
            "this session holds a batch of {count} environments and this command works on a \
             single environment: make without `count` to use it"
        ))
    }
}

/// Maps the simulation's errors to protocol errors. The message is the sim's own (one wording
/// for a library user and a client alike: it says what was wrong and what was expected).
impl From<octopus_sim::EnvError> for ProtoError {
    fn from(e: octopus_sim::EnvError) -> Self {
        use octopus_sim::EnvError;
        let code = match &e {
            EnvError::NoEpisode => ErrorCode::NoEpisode,
            EnvError::EpisodeOver => ErrorCode::EpisodeOver,
            EnvError::ActionLength { .. }
            | EnvError::ActionNotFinite { .. }
            | EnvError::ActionOutOfRange { .. } => ErrorCode::BadAction,
            EnvError::InvalidState { .. } | EnvError::InvalidOptions { .. } => {
                ErrorCode::BadRequest
            }
            // `EnvError` is non-exhaustive; a new refusal is still the
            // client's request being refused, not a server bug.
            _ => ErrorCode::BadRequest,
        };
        ProtoError::new(code, e.to_string())
    }
}

/// "an array", "a string", ... for error messages.
pub fn json_kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_is_spelt_on_the_wire_as_as_str_says() {
        for &code in ErrorCode::ALL {
            let wire = serde_json::to_value(code).expect("serialise");
            assert_eq!(wire, serde_json::Value::from(code.as_str()), "{code:?}");
            let back: ErrorCode = serde_json::from_value(wire).expect("deserialise");
            assert_eq!(back, code);
        }
    }

    #[test]
    fn all_lists_each_code_once_in_the_protocol_order() {
        let names: Vec<&str> = ErrorCode::ALL.iter().map(|c| c.as_str()).collect();
        assert_eq!(names[..3], ["bad_json", "bad_frame", "unknown_command"]);
        assert_eq!(names.last(), Some(&"deadline_exceeded"));
        let mut unique = names.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), names.len());
        assert_eq!(
            ErrorCode::ThinkTimeExceeded.to_string(),
            "think_time_exceeded"
        );
    }
}
