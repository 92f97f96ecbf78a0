//! The commands of protocol v1 and their dispatch.
//!
//! Each command lives in its own module with its `# Format` and its [`Apply`] (mini-redis
//! `src/cmd/`): the request's data, parsed by `octopus-protocol`, turned into a reply.
//! Commands that touch the environment run their work on the executor through
//! [`SimHandle::call`] or [`SimHandle::run`].
//!
//! # Adding a command
//! 1. In `octopus-protocol`: its data type (`request.rs`), its reply (`reply.rs`) and one
//!    line in the `commands!` list of `command.rs`;
//! 2. here: a file `NAME.rs` with `impl Apply for NameRequest`, its `mod` line, and one
//!    arm in [`apply`];
//! 3. its schema in `protocol/schema/` and a section in PROTOCOL.md.
//!
//! An evaluation server (`crate::evaluate`) serves a subset of these through its own
//! adapter; the match in `evaluate/agent.rs` is exhaustive, so the compiler asks whether it
//! serves a new command.

mod close;
pub(crate) mod hello;
mod make;
mod observe;
mod reset;
mod spec;
mod state;
pub(crate) mod step;

use crate::limits::Config;
use crate::session::SimHandle;
use octopus_protocol::{Command, ProtoError, ReplyBody};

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

/// A command's request data that knows how to run itself on a session.
///
/// NOTE: the futures are `Send` because every call is on a concrete type (the dispatcher
/// below), where the compiler sees the implementation's future.
pub(crate) trait Apply {
    /// Executes the command. On error the session is unchanged.
    async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError>;
}

/// Executes a command. On error the session is unchanged.
pub async fn apply(command: Command, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
    match command {
        Command::Hello(cmd) => cmd.apply(ctx).await,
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
