//! Replies: the `data` of each command's success reply, the error reply, and the line
//! they are written as.

use crate::encoding::{Encoding, Observation, Observations};
use crate::envelope::Id;
use crate::error::{ErrorCode, ProtoError};
use crate::evaluation::EvaluationStatus;
use crate::numbers::{all_finite_or_null, finite_or_null};
use crate::request::{AutoresetMode, Empty};
use octopus_sim::{EnvSpec, EnvState, ResetInfo, StepInfo};
use serde::Serialize;
use serde_json::value::RawValue;

/// The limits object of the `hello` reply.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LimitsInfo {
    /// The longest request line a session accepts before `make` (the server's `MAX_LINE_BYTES`).
    pub max_line_bytes: usize,
    /// Maximum compartments per scene.
    pub max_compartments: usize,
    /// Maximum food items per scene.
    pub max_food: usize,
    /// Maximum targets per scene.
    pub max_targets: usize,
    /// Maximum concurrent sessions.
    pub max_connections: usize,
    /// Idle timeout in seconds, `0` = none.
    pub idle_timeout_s: u64,
    /// Maximum environments per batched `make`.
    pub max_batch: usize,
}

/// `hello` reply data.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HelloReply {
    /// Always [`SERVER_NAME`].
    pub server: String,
    /// [`SERVER_VERSION`].
    pub version: String,
    /// [`PROTOCOL_VERSION`].
    pub protocol: u64,
    /// This connection's session id.
    pub session: u64,
    /// Built-in scene names.
    pub scenes: Vec<String>,
    /// The scene `make` uses by default.
    pub default_scene: String,
    /// [`CAPABILITIES`].
    pub capabilities: Vec<String>,
    /// The limits in force.
    pub limits: LimitsInfo,
}

/// `make` and `spec` reply data.
#[derive(Debug, Clone, Serialize)]
pub struct SpecReply {
    /// The environment's spec; unbounded limits serialize as `null`.
    pub spec: EnvSpec,
    /// The session's encoding, echoed by a `make` that named one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoding: Option<Encoding>,
}

/// `reset` reply data.
#[derive(Debug, Clone, Serialize)]
pub struct ResetReply {
    /// The first observation.
    pub observation: Observation,
    /// Seed and episode number.
    pub info: ResetInfo,
    /// Name of the file this episode is recorded to (in the server's record
    /// directory), when it is recorded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<String>,
    /// Why recording failed, when it did; the reset itself succeeded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_error: Option<String>,
}

/// `step` reply data.
#[derive(Debug, Clone, Serialize)]
pub struct StepReply {
    /// The observation after the action.
    pub observation: Observation,
    /// The reward; a non-finite reward is written as `null`.
    #[serde(serialize_with = "finite_or_null")]
    pub reward: f64,
    /// The task ended.
    pub terminated: bool,
    /// The time limit was reached.
    pub truncated: bool,
    /// Per-step details.
    pub info: StepInfo,
    /// Why recording this step failed, when it did; the step itself succeeded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_error: Option<String>,
}

/// `observe` reply data.
#[derive(Debug, Clone, Serialize)]
pub struct ObserveReply {
    /// The current observation.
    pub observation: Observation,
}

/// `make` and `spec` reply data of a batch.
#[derive(Debug, Clone, Serialize)]
pub struct BatchSpecReply {
    /// The spec of every environment of the batch (they are identical).
    pub spec: EnvSpec,
    /// The number of environments.
    pub count: usize,
    /// The batch's autoreset mode.
    pub autoreset: AutoresetMode,
    /// The session's encoding, echoed by a `make` that named one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoding: Option<Encoding>,
}

/// `reset` reply data of a batch: element `i` belongs to environment `i`.
#[derive(Debug, Clone, Serialize)]
pub struct BatchResetReply {
    /// The observation of each environment: the first of its new episode,
    /// or its current one when a `mask` left it alone.
    pub observations: Observations,
    /// Seed and episode number of each environment; `None` (`null`) for an
    /// environment a `mask` did not reset.
    pub infos: Vec<Option<ResetInfo>>,
}

/// Per-environment `info` of a batched `step`.
#[derive(Debug, Clone, Serialize)]
pub struct BatchStepInfo {
    /// As in a single `step`; for an environment reset by this step
    /// instead, `elapsed_steps` is 0 and nothing was eaten or hit.
    #[serde(flatten)]
    pub step: StepInfo,
    /// `null` when the environment stepped; the seed and episode of the new
    /// episode when this step reset it (`next_step` autoreset) or reset it
    /// after its episode ended (`same_step`).
    pub autoreset: Option<ResetInfo>,
    /// `same_step` only, when this step ended the episode: the observation
    /// the ending step produced (the reply's observation is the new
    /// episode's first).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_observation: Option<Observation>,
}

/// `step` reply data of a batch: element `i` belongs to environment `i`.
#[derive(Debug, Clone, Serialize)]
pub struct BatchStepReply {
    /// Observations after the step (or the reset): each already written as
    /// a JSON array of numbers (see [`encode_observation`]), or one base64
    /// string of all of them in a packed encoding.
    ///
    /// NOTE: JSON arrays are written by each environment's worker while the
    /// batch steps in parallel; serialising 64 observations here, on one thread after the
    /// step, took about a tenth of a round trip and capped the speed-up of a
    /// second simulation thread (BENCHMARKS.md, "Batched stepping").
    pub observations: Observations,
    /// Rewards; 0 for an environment reset by this step; non-finite as `null`.
    #[serde(serialize_with = "all_finite_or_null")]
    pub rewards: Vec<f64>,
    /// Which tasks ended.
    pub terminated: Vec<bool>,
    /// Which time limits were reached.
    pub truncated: Vec<bool>,
    /// Per-environment details.
    pub infos: Vec<BatchStepInfo>,
}

/// `observe` reply data of a batch.
#[derive(Debug, Clone, Serialize)]
pub struct BatchObserveReply {
    /// The current observation of each environment.
    pub observations: Observations,
}

/// `get_state` reply data.
#[derive(Debug, Clone, Serialize)]
pub struct StateReply {
    /// The opaque simulation state, its `seed` a decimal string.
    #[serde(serialize_with = "crate::state::state_with_string_seed")]
    pub state: EnvState,
}

/// A success reply's `type` and `data`.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", content = "data", rename_all = "snake_case")]
pub enum ReplyBody {
    /// `hello`.
    Hello(HelloReply),
    /// `make`.
    Make(SpecReply),
    /// `reset`.
    Reset(ResetReply),
    /// `step`.
    Step(StepReply),
    /// `observe`.
    Observe(ObserveReply),
    /// `get_state`.
    GetState(StateReply),
    /// `set_state`.
    SetState(Empty),
    /// `spec`.
    Spec(SpecReply),
    /// `close`.
    Close(Empty),
    /// `make` of a batch.
    #[serde(rename = "make")]
    BatchMake(BatchSpecReply),
    /// `reset` of a batch.
    #[serde(rename = "reset")]
    BatchReset(BatchResetReply),
    /// `step` of a batch.
    #[serde(rename = "step")]
    BatchStep(BatchStepReply),
    /// `observe` of a batch.
    #[serde(rename = "observe")]
    BatchObserve(BatchObserveReply),
    /// `spec` of a batch.
    #[serde(rename = "spec")]
    BatchSpec(BatchSpecReply),
    /// `hello` on an evaluation server.
    #[serde(rename = "hello")]
    EvalHello(EvalHelloReply),
    /// `step` on an evaluation server.
    #[serde(rename = "step")]
    EvalStep(EvalStepReply),
    /// `observe` on an evaluation server.
    #[serde(rename = "observe")]
    EvalObserve(EvalObserveReply),
}

/// `hello` reply data of an evaluation server: the usual fields plus `evaluation`.
#[derive(Debug, Clone, Serialize)]
pub struct EvalHelloReply {
    /// The fields of a normal `hello` reply.
    #[serde(flatten)]
    pub hello: HelloReply,
    /// Where the agent is; `plan` and `started` of the first episode.
    pub evaluation: EvaluationStatus,
}

/// `step` reply data of an evaluation server.
#[derive(Debug, Clone, Serialize)]
pub struct EvalStepReply {
    /// The fields of a normal `step` reply (the observation is the one after
    /// the action, also when the episode ended).
    #[serde(flatten)]
    pub step: StepReply,
    /// Where the agent is now.
    pub evaluation: EvaluationStatus,
}

/// `observe` reply data of an evaluation server.
#[derive(Debug, Clone, Serialize)]
pub struct EvalObserveReply {
    /// The current observation.
    pub observation: Vec<f64>,
    /// Where the agent is.
    pub evaluation: EvaluationStatus,
}

/// The `error` object of an error reply.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ErrorBody {
    /// Machine-readable code.
    pub code: ErrorCode,
    /// What was wrong and what was expected.
    pub message: String,
}

/// A success reply: `{"id":..,"type":..,"data":{..}}`.
#[derive(Debug, Clone, Serialize)]
pub struct SuccessReply {
    /// Echoed id.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<Id>,
    /// Type and data.
    #[serde(flatten)]
    pub body: ReplyBody,
}

/// An error reply: `{"id":..,"error":{"code":..,"message":..}}`.
#[derive(Debug, Clone, Serialize)]
pub struct ErrorReply {
    /// Echoed id.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<Id>,
    /// The error.
    pub error: ErrorBody,
}

/// One reply line.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum Reply {
    /// A success reply (boxed: it is much larger than an error).
    Ok(Box<SuccessReply>),
    /// An error reply.
    Err(ErrorReply),
}

impl Reply {
    /// A success reply.
    pub fn ok(id: Option<Id>, body: ReplyBody) -> Reply {
        Reply::Ok(Box::new(SuccessReply { id, body }))
    }

    /// An error reply.
    pub fn error(id: Option<Id>, error: ProtoError) -> Reply {
        Reply::Err(ErrorReply {
            id,
            error: ErrorBody {
                code: error.code,
                message: error.message,
            },
        })
    }

    /// The error code of an error reply; `None` for a success.
    pub fn error_code(&self) -> Option<ErrorCode> {
        match self {
            Reply::Ok(_) => None,
            Reply::Err(e) => Some(e.error.code),
        }
    }

    /// Whether serializing the reply is work worth taking off the connection's task: the
    /// replies of batches of more than a few environments, and any reply with more than
    /// [`Reply::LARGE_VALUES`] numbers or names. A `make` of a 1,000-compartment arm answers
    /// with a spec of 8,006 observation bounds and names each (about 300 KB, a millisecond or
    /// two of formatting), and its reset, steps and states carry 8,006 numbers: written on the
    /// connection's task, that time is taken from every connection the task's thread serves.
    pub fn is_large(&self) -> bool {
        const SMALL_BATCH: usize = 8;
        let values = match self {
            Reply::Ok(ok) => match &ok.body {
                ReplyBody::BatchStep(r) if r.rewards.len() > SMALL_BATCH => return true,
                ReplyBody::BatchReset(r) if r.infos.len() > SMALL_BATCH => return true,
                ReplyBody::BatchObserve(_) => return true,
                ReplyBody::Make(r) | ReplyBody::Spec(r) => Self::spec_values(&r.spec),
                ReplyBody::BatchMake(r) | ReplyBody::BatchSpec(r) => Self::spec_values(&r.spec),
                ReplyBody::Reset(r) => r.observation.values(),
                ReplyBody::Step(r) => r.observation.values(),
                ReplyBody::Observe(r) => r.observation.values(),
                ReplyBody::EvalStep(r) => r.step.observation.values(),
                ReplyBody::EvalObserve(r) => r.observation.len(),
                ReplyBody::GetState(r) => r.state.ode.len() + r.state.activations.len(),
                _ => 0,
            },
            Reply::Err(_) => 0,
        };
        values > Self::LARGE_VALUES
    }

    /// The number of values (numbers, names) above which a reply is serialized off the
    /// connection's task: about 0.1 ms of formatting, below the cost of sending the work to the
    /// executor and back (the built-in scenes' replies stay on the task).
    pub const LARGE_VALUES: usize = 2_000;

    /// The numbers and names a spec's serialization writes: per component of each space a
    /// lower and an upper bound and a name.
    fn spec_values(spec: &EnvSpec) -> usize {
        3 * (spec.observation_space.low.len() + spec.action_space.low.len())
    }

    /// Serializes the reply as one line without the terminating `\n`.
    ///
    /// NOTE: this is where the "no non-finite number on the wire" rule is
    /// enforced: serde_json writes every non-finite `f64` as `null` (so
    /// unbounded space limits become `null`), and compact output guarantees
    /// no raw newline inside the line. Serializing these types cannot fail
    /// (string keys, no custom errors); should it ever, the client still gets
    /// a well-formed `internal` error instead of a broken line.
    pub fn to_line(&self) -> Vec<u8> {
        match serde_json::to_vec(self) {
            Ok(bytes) => bytes,
            Err(e) => {
                let fallback = Reply::error(
                    None,
                    ProtoError::internal(format!("cannot serialize reply: {e}")),
                );
                serde_json::to_vec(&fallback).unwrap_or_else(|_| {
                    br#"{"error":{"code":"internal","message":"cannot serialize reply"}}"#.to_vec()
                })
            }
        }
    }
}
/// An observation as a JSON array, written by serde_json exactly as it
/// writes a `Vec<f64>` (a non-finite value, which the simulation never
/// produces, as `null`).
pub fn encode_observation(observation: &[f64]) -> Result<Box<RawValue>, ProtoError> {
    crate::encoding::json_array(observation)
}
