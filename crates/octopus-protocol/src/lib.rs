//! The wire types of octopus-arm protocol v1, defined once: for the server, the fuzz
//! targets, the schema tests and any Rust client.
//!
//! `protocol/PROTOCOL.md` in the repository is normative; `protocol/schema/*.json` are
//! checked against these types by the server's tests. The crate has no I/O and no async
//! runtime: it turns request lines into [`Request`]s and [`Reply`]s into lines. It depends
//! on `octopus-sim` only for the types a message embeds (a spec, a state, reset options,
//! step info), which travel as the simulation defines them.
//!
//! # Layout
//! - [`envelope`]: `{"id","type","data"}` and the request line parser ([`Request::parse`]).
//! - [`command`]: [`Command`], the list of commands and how `data` is read for each.
//! - [`request`]: the `data` of each request.
//! - [`reply`]: the `data` of each reply, error replies, and [`Reply::to_line`].
//! - [`evaluation`]: what an evaluation server adds to its replies and logs.
//! - [`error`]: [`ErrorCode`] and [`ProtoError`].
//! - [`numbers`]: integers, seeds, and no non-finite number on the wire.
//! - [`state`]: a simulation state with its seed as a string.
//! - [`encoding`]: the compact base64 form of observations and actions.
//! - [`strict`]: JSON objects read as objects (no array-for-struct leniency).
//!
//! ```
//! use octopus_protocol::{Command, Reply, Request};
//! let request = Request::parse(r#"{"id":1,"type":"observe"}"#).unwrap();
//! assert!(matches!(request.command, Command::Observe(_)));
//! let line = Reply::error(request.id, octopus_protocol::ProtoError::no_env()).to_line();
//! assert!(line.starts_with(br#"{"id":1,"error":{"code":"no_env""#));
//! ```
#![deny(missing_docs)]

pub mod command;
pub mod encoding;
pub mod envelope;
pub mod error;
pub mod evaluation;
pub mod numbers;
pub mod reply;
pub mod request;
pub mod state;
pub mod strict;
#[cfg(test)]
mod tests;

pub use command::{Command, COMMANDS};
pub use encoding::{Encoding, Observation, Observations, UnpackError};
pub use envelope::{Id, Request, RequestError, MAX_ID_BYTES};
pub use error::{json_kind, ErrorCode, ProtoError};
pub use evaluation::{
    AgentScore, EpisodeResult, EpisodeStart, EvaluationStatus, PlanScene, SceneScore, SuitePlan,
};
pub use numbers::Seed;
pub use reply::{
    encode_observation, BatchObserveReply, BatchResetReply, BatchSpecReply, BatchStepInfo,
    BatchStepReply, ErrorBody, ErrorReply, EvalHelloReply, EvalObserveReply, EvalStepReply,
    HelloReply, LimitsInfo, ObserveReply, Reply, ReplyBody, ResetReply, SpecReply, StateReply,
    StepReply, SuccessReply,
};
pub use request::{
    ActionData, AutoresetMode, BatchActions, BatchResetRequest, BatchStepRequest, Empty,
    HelloRequest, MakeRequest, ResetRequest, SceneRef, SetStateRequest, StepRequest,
};

/// The protocol version this crate speaks.
pub const PROTOCOL_VERSION: u64 = 1;

/// The `server` field of the `hello` reply.
pub const SERVER_NAME: &str = "octopus-arm";

/// The server version reported by `hello` (the workspace's version, which every crate
/// shares).
pub const SERVER_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Optional features advertised by `hello` (PROTOCOL.md 4.1).
pub const CAPABILITIES: &[&str] = &[
    "inline_scene",
    "generated_scenes",
    "overrides",
    "clamp_actions",
    "reset_options",
    "get_state",
    "set_state",
    "spec",
    "pipelining",
    "batch",
    "encoding",
    "same_step_autoreset",
    "partial_reset",
    "schedule",
];

/// The capability a server started with `--record-dir` adds to [`CAPABILITIES`]
/// (PROTOCOL.md 4.11): its sessions are recorded unless they opt out.
pub const RECORD_CAPABILITY: &str = "record";
