//! The commands of protocol v1 and their dispatch.
//!
//! Each command lives in its own module with its `# Format` and an `apply`
//! that turns the parsed request data into a reply (mini-redis `src/cmd/`).
//! Commands that touch the environment run their work on the session's
//! simulation thread through [`SimHandle::call`].

mod close;
mod hello;
mod make;
mod observe;
mod reset;
mod spec;
mod state;
mod step;

use crate::error::{ErrorCode, ProtoError};
use crate::limits::Config;
use crate::protocol::{
    parse_data, BatchResetRequest, BatchStepRequest, Empty, HelloRequest, MakeRequest, ReplyBody,
    ResetRequest, SetStateRequest, StepRequest,
};
use crate::session::SimHandle;
use serde::Serialize;
use serde_json::{Map, Value};

/// The command names of protocol v1, in documentation order.
pub const COMMANDS: &[&str] = &[
    "hello",
    "make",
    "reset",
    "step",
    "observe",
    "get_state",
    "set_state",
    "spec",
    "close",
];

/// A request's command with its parsed `data`.
///
/// Serializes as the request's `type` and `data`, so tests and clients can
/// build requests from the same type the server parses.
#[derive(Debug, Serialize)]
#[serde(tag = "type", content = "data", rename_all = "snake_case")]
pub enum Command {
    /// Handshake.
    Hello(HelloRequest),
    /// Create the environment.
    Make(MakeRequest),
    /// Start an episode.
    Reset(ResetRequest),
    /// Apply one action.
    Step(StepRequest),
    /// Current observation.
    Observe(Empty),
    /// Full simulation state.
    GetState(Empty),
    /// Restore a state.
    SetState(SetStateRequest),
    /// The environment spec.
    Spec(Empty),
    /// End the session.
    Close(Empty),
    /// `reset` with one seed per environment of a batch.
    #[serde(rename = "reset")]
    BatchReset(BatchResetRequest),
    /// `step` with one action per environment of a batch.
    #[serde(rename = "step")]
    BatchStep(BatchStepRequest),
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

/// What a command may use while it runs.
#[derive(Debug)]
pub struct Context<'a> {
    /// The session id.
    pub session_id: u64,
    /// Server configuration.
    pub config: &'a Config,
    /// The session's simulation thread.
    pub sim: &'a SimHandle,
}

impl Command {
    /// Parses a command from the request's `type` and `data`.
    pub fn from_parts(kind: &str, data: Map<String, Value>) -> Result<Command, ProtoError> {
        Ok(match kind {
            "hello" => Command::Hello(parse_data(kind, data)?),
            "make" => Command::Make(parse_data(kind, data)?),
            // The batch forms are told apart by their plural field, so a
            // single-environment request parses (and fails) exactly as it
            // did before batches existed.
            "reset" if data.contains_key("seeds") => {
                refuse_both(kind, &data, "seed", "seeds")?;
                Command::BatchReset(parse_data(kind, data)?)
            }
            "reset" => Command::Reset(parse_data(kind, data)?),
            "step" if data.contains_key("actions") => {
                refuse_both(kind, &data, "action", "actions")?;
                Command::BatchStep(parse_data(kind, data)?)
            }
            "step" => Command::Step(parse_data(kind, data)?),
            "observe" => Command::Observe(parse_data(kind, data)?),
            "get_state" => Command::GetState(parse_data(kind, data)?),
            "set_state" => Command::SetState(parse_data(kind, data)?),
            "spec" => Command::Spec(parse_data(kind, data)?),
            "close" => Command::Close(parse_data(kind, data)?),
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

    /// The command's wire name.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Hello(_) => "hello",
            Command::Make(_) => "make",
            Command::Reset(_) | Command::BatchReset(_) => "reset",
            Command::Step(_) | Command::BatchStep(_) => "step",
            Command::Observe(_) => "observe",
            Command::GetState(_) => "get_state",
            Command::SetState(_) => "set_state",
            Command::Spec(_) => "spec",
            Command::Close(_) => "close",
        }
    }

    /// Whether the connection closes after this command's reply.
    pub fn closes_connection(&self) -> bool {
        matches!(self, Command::Close(_))
    }

    /// Executes the command. On error the session is unchanged.
    pub async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        match self {
            Command::Hello(cmd) => cmd.apply(ctx),
            Command::Make(cmd) => cmd.apply(ctx).await,
            Command::Reset(cmd) => cmd.apply(ctx).await,
            Command::Step(cmd) => cmd.apply(ctx).await,
            Command::Observe(_) => observe::apply(ctx).await,
            Command::GetState(_) => state::get(ctx).await,
            Command::SetState(cmd) => cmd.apply(ctx).await,
            Command::Spec(_) => spec::apply(ctx).await,
            Command::Close(_) => Ok(close::apply()),
            Command::BatchReset(cmd) => cmd.apply(ctx).await,
            Command::BatchStep(cmd) => cmd.apply(ctx).await,
        }
    }
}
