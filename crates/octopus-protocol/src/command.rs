//! The commands of protocol v1: a request's `type` with its parsed `data`.
//!
//! # Adding a command
//! 1. Its `data` type in [`crate::request`] (and its reply type in [`crate::reply`], with a
//!    [`ReplyBody`](crate::ReplyBody) variant);
//! 2. one line in the `commands!` list below (wire name, variant, data type);
//! 3. in the server, `command/NAME.rs` with its `apply` and one arm in `command::apply`;
//! 4. its entry in `protocol/schema/` (the schema tests fail until it is there).

use crate::error::{ErrorCode, ProtoError};
use crate::request::{
    BatchResetRequest, BatchStepRequest, Empty, HelloRequest, MakeRequest, ResetRequest,
    SetStateRequest, StepRequest,
};
use serde::Serialize;
use serde_json::{Map, Value};

/// Declares [`Command`], [`COMMANDS`], [`Command::name`] and the single-form arms of
/// [`Command::from_parts`] from one list, so a command is named in one place.
macro_rules! commands {
    ($( $(#[$doc:meta])* $wire:literal => $variant:ident($data:ty), )*) => {
        /// The command names of protocol v1, in documentation order.
        pub const COMMANDS: &[&str] = &[$($wire),*];

        /// A request's command with its parsed `data`.
        ///
        /// Serializes as the request's `type` and `data`, so tests and clients can build
        /// requests from the same type the server parses.
        #[derive(Debug, Serialize)]
        #[serde(tag = "type", content = "data")]
        pub enum Command {
            $( $(#[$doc])* #[serde(rename = $wire)] $variant($data), )*
            /// `reset` with one seed per environment of a batch.
            #[serde(rename = "reset")]
            BatchReset(BatchResetRequest),
            /// `step` with one action per environment of a batch.
            #[serde(rename = "step")]
            BatchStep(BatchStepRequest),
        }

        impl Command {
            /// The command's wire name.
            pub fn name(&self) -> &'static str {
                match self {
                    $( Command::$variant(_) => $wire, )*
                    Command::BatchReset(_) => "reset",
                    Command::BatchStep(_) => "step",
                }
            }

            /// The single-environment form of command `kind`.
            fn single(kind: &str, data: Map<String, Value>) -> Result<Command, ProtoError> {
                Ok(match kind {
                    $( $wire => Command::$variant(parse_data(kind, data)?), )*
                    other => {
                        return Err(ProtoError::new(
                            ErrorCode::UnknownCommand,
                            format!(
                                "unknown command {other:?}: expected one of {}",
                                COMMANDS.join(", ")
                            ),
                        ))
                    }
                })
            }
        }
    };
}

commands! {
    /// Handshake.
    "hello" => Hello(HelloRequest),
    /// Create the environment.
    "make" => Make(MakeRequest),
    /// Start an episode.
    "reset" => Reset(ResetRequest),
    /// Apply one action.
    "step" => Step(StepRequest),
    /// Current observation.
    "observe" => Observe(Empty),
    /// Full simulation state.
    "get_state" => GetState(Empty),
    /// Restore a state.
    "set_state" => SetState(SetStateRequest),
    /// The environment spec.
    "spec" => Spec(Empty),
    /// End the session.
    "close" => Close(Empty),
}

impl Command {
    /// Parses a command from the request's `type` and `data`.
    pub fn from_parts(kind: &str, data: Map<String, Value>) -> Result<Command, ProtoError> {
        // The batch forms are told apart by their plural field, so a single-environment
        // request parses (and fails) exactly as it did before batches existed.
        match kind {
            "reset" if data.contains_key("seeds") => {
                refuse_both(kind, &data, "seed", "seeds")?;
                Ok(Command::BatchReset(parse_data(kind, data)?))
            }
            "step" if data.contains_key("actions") => {
                refuse_both(kind, &data, "action", "actions")?;
                Ok(Command::BatchStep(parse_data(kind, data)?))
            }
            _ => Command::single(kind, data),
        }
    }

    /// Whether the connection closes after this command's reply.
    pub fn closes_connection(&self) -> bool {
        matches!(self, Command::Close(_))
    }
}

/// `bad_request` when `data` has both the single and the batch form of a field.
fn refuse_both(
    kind: &str,
    data: &Map<String, Value>,
    one: &str,
    many: &str,
) -> Result<(), ProtoError> {
    if data.contains_key(one) {
        return Err(ProtoError::bad_request(format!(
            "invalid `{kind}` data: give either `{one}` or `{many}` (one per environment \
             of a batch), not both"
        )));
    }
    Ok(())
}

/// Deserializes a command's `data` into its type, mapping serde's message (which names the
/// unknown or mistyped field) to `bad_request`. Read through [`crate::strict`]: wherever the
/// protocol documents an object, an array is refused, at every level.
fn parse_data<T: serde::de::DeserializeOwned + Serialize>(
    command: &str,
    data: Map<String, Value>,
) -> Result<T, ProtoError> {
    crate::strict::from_value(&Value::Object(data))
        .map_err(|e| ProtoError::bad_request(format!("invalid `{command}` data: {e}")))
}
