//! Wire types of protocol v1, defined once for the server, the tests and the
//! JSON Schemas in `protocol/schema/`.
//!
//! A request line is parsed in two stages so that each failure gets the right
//! error code: first the envelope (`bad_json`, `bad_request`), then the
//! command's `data` (`unknown_command`, `bad_request`), see
//! [`Request::parse`].

use crate::command::Command;
use crate::encoding::{Encoding, Observation, Observations};
use crate::error::{ErrorCode, ProtoError};
use crate::limits::MAX_ID_BYTES;
use octopus_sim::{EnvSpec, EnvState, ResetInfo, ResetOptions, StepInfo};
use serde::{Deserialize, Serialize, Serializer};
use serde_json::value::RawValue;
use serde_json::{Map, Value};
use std::collections::BTreeMap;

/// The protocol version this server speaks.
pub const PROTOCOL_VERSION: u64 = 1;

/// The `server` field of the `hello` reply.
pub const SERVER_NAME: &str = "octopus-arm";

/// The server version reported by `hello`.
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
];

/// The capability a server started with `--record-dir` adds to [`CAPABILITIES`]
/// (PROTOCOL.md 4.11): its sessions are recorded unless they opt out.
pub const RECORD_CAPABILITY: &str = "record";

/// The top-level fields a request may have.
const ENVELOPE_FIELDS: &[&str] = &["id", "type", "data"];

/// A request's correlation id: a JSON string, number or `null`, echoed as is.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Id(Value);

impl Id {
    /// Wraps a JSON value if it is a valid id (string, number or null).
    pub fn new(value: Value) -> Option<Id> {
        match value {
            Value::String(_) | Value::Number(_) | Value::Null => Some(Id(value)),
            _ => None,
        }
    }

    /// The id as JSON.
    pub fn as_value(&self) -> &Value {
        &self.0
    }
}

/// A parsed request: the optional id and the command with its data.
#[derive(Debug, Serialize)]
pub struct Request {
    /// The correlation id, if the request had one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<Id>,
    /// The command (`type`) with its arguments (`data`).
    #[serde(flatten)]
    pub command: Command,
}

/// A request line that could not be turned into a [`Request`].
#[derive(Debug, Clone, PartialEq)]
pub struct RequestError {
    /// The id to echo, when the envelope got far enough to have a valid one.
    pub id: Option<Id>,
    /// What went wrong.
    pub error: ProtoError,
}

impl Request {
    /// Parses one request line (without its line terminator).
    pub fn parse(line: &str) -> Result<Request, RequestError> {
        let fail = |id: Option<Id>, error: ProtoError| RequestError { id, error };

        if line.trim().is_empty() {
            return Err(fail(
                None,
                ProtoError::new(
                    ErrorCode::BadJson,
                    "empty line: expected one JSON object per line",
                ),
            ));
        }
        let value: Value = serde_json::from_str(line).map_err(|e| {
            fail(
                None,
                ProtoError::new(
                    ErrorCode::BadJson,
                    format!("request is not valid JSON ({e}): expected one JSON object per line"),
                ),
            )
        })?;
        let Value::Object(mut obj) = value else {
            return Err(fail(
                None,
                ProtoError::bad_request(format!(
                    "request must be a JSON object, got {}",
                    json_kind(&value)
                )),
            ));
        };

        // The id comes first so that every later error can echo it.
        let id = match obj.remove("id") {
            None => None,
            Some(v) => match Id::new(v) {
                Some(Id(Value::String(s))) if s.len() > MAX_ID_BYTES => {
                    return Err(fail(
                        None,
                        ProtoError::new(
                            ErrorCode::TooLarge,
                            format!(
                                "`id` is a string of {} bytes, at most {MAX_ID_BYTES} are allowed",
                                s.len()
                            ),
                        ),
                    ))
                }
                Some(id) => Some(id),
                None => {
                    return Err(fail(
                        None,
                        ProtoError::bad_request(
                            "`id` must be a string, a number or null".to_string(),
                        ),
                    ))
                }
            },
        };
        if let Some(unknown) = obj.keys().find(|k| !ENVELOPE_FIELDS.contains(&k.as_str())) {
            return Err(fail(
                id,
                ProtoError::bad_request(format!(
                    "unknown top-level field `{unknown}`: a request has only `id`, `type` and `data`"
                )),
            ));
        }
        let kind = match obj.remove("type") {
            Some(Value::String(s)) => s,
            Some(other) => {
                return Err(fail(
                    id,
                    ProtoError::bad_request(format!(
                        "`type` must be a string naming the command, got {}",
                        json_kind(&other)
                    )),
                ))
            }
            None => {
                return Err(fail(
                    id,
                    ProtoError::bad_request(
                        "missing field `type`: expected the command name, e.g. \"step\"",
                    ),
                ))
            }
        };
        let data = match obj.remove("data") {
            None | Some(Value::Null) => Map::new(),
            // PROTOCOL.md 3.4: a member that is null means the same as an
            // omitted one, for every command (`"seeds": null` is no batch
            // reset); a required member that is null is then missing.
            Some(Value::Object(mut map)) => {
                map.retain(|_, v| !v.is_null());
                map
            }
            Some(other) => {
                return Err(fail(
                    id,
                    ProtoError::bad_request(format!(
                        "`data` must be an object, got {}",
                        json_kind(&other)
                    )),
                ))
            }
        };
        match Command::from_parts(&kind, data) {
            Ok(command) => Ok(Request { id, command }),
            Err(error) => Err(fail(id, error)),
        }
    }
}

/// "an array", "a string", ... for error messages.
pub(crate) fn json_kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Deserializes a command's `data` into its type, mapping serde's message
/// (which names the unknown or mistyped field) to `bad_request`. Read
/// through [`crate::strict`]: wherever the protocol documents an object, an
/// array is refused, at every level.
pub(crate) fn parse_data<T: serde::de::DeserializeOwned + Serialize>(
    command: &str,
    data: Map<String, Value>,
) -> Result<T, ProtoError> {
    crate::strict::from_value(&Value::Object(data))
        .map_err(|e| ProtoError::bad_request(format!("invalid `{command}` data: {e}")))
}

/// `data` of commands that take no arguments (`observe`, `get_state`,
/// `spec`, `close`); any field is refused.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Empty {}

/// Reads a non-negative integer the way JSON Schema (and a JSON parser that
/// has only doubles) sees one: any number with an integral value, however it
/// is written (`2`, `2.0`, `2e0`). PROTOCOL.md 3.4, so that the schemas and
/// the server agree on `"protocol": 1.0` and `"count": 2.0`.
fn integer_value(v: &Value) -> Option<u64> {
    match v {
        Value::Number(n) => n.as_u64().or_else(|| {
            // NOTE: a number with a fraction or an exponent is parsed as an
            // f64; 2^64 itself is the first double out of range.
            let f = n.as_f64()?;
            (f.fract() == 0.0 && (0.0..18_446_744_073_709_551_616.0).contains(&f))
                .then_some(f as u64)
        }),
        _ => None,
    }
}

/// `deserialize_with` for a required integer field (see [`integer_value`]).
fn wire_u64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    let v = Value::deserialize(d)?;
    integer_value(&v).ok_or_else(|| {
        serde::de::Error::custom(format!("expected a non-negative integer, got {v}"))
    })
}

/// `deserialize_with` for an optional integer field (see [`integer_value`]).
fn wire_u64_opt<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<u64>, D::Error> {
    wire_u64(d).map(Some)
}

/// `hello` request data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HelloRequest {
    /// The protocol version the client speaks.
    #[serde(deserialize_with = "wire_u64")]
    pub protocol: u64,
    /// Free-form client name, logged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub client: Option<String>,
    /// The server's access token, required when the server was started with one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub token: Option<String>,
    /// The agent's name for an evaluation server's results log (sanitized
    /// and shortened by the server); ignored by a normal server.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<String>,
}

/// The scene of a `make` request: a built-in name or an inline scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "a scene name (string) or an inline scene (object)"
)]
pub enum SceneRef {
    /// A built-in scene name.
    Name(String),
    /// An inline scene in `octopus_sim::Scene`'s JSON form, parsed by the
    /// simulation thread (parsing and validating can be costly).
    Inline(Map<String, Value>),
}

/// `make` request data.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MakeRequest {
    /// Scene to build; `None` = the server's default scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<SceneRef>,
    /// Scene constants to override, by snake_case name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overrides: Option<BTreeMap<String, f64>>,
    /// Clamp finite out-of-range actions instead of refusing them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clamp_actions: Option<bool>,
    /// Record this environment's episodes (default: yes when the server has a
    /// record directory; `true` on a server without one is refused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<bool>,
    /// Make a batch of this many environments of the scene (PROTOCOL.md
    /// 4.10); `None` = one environment, as without batching.
    #[serde(
        default,
        deserialize_with = "wire_u64_opt",
        skip_serializing_if = "Option::is_none"
    )]
    pub count: Option<u64>,
    /// How a batch restarts finished episodes; only with `count`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub autoreset: Option<AutoresetMode>,
    /// How observations (and base64 actions) are encoded (PROTOCOL.md
    /// 4.12); `None` = JSON arrays.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoding: Option<Encoding>,
}

/// How a batch restarts environments whose episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoresetMode {
    /// Gymnasium's `NEXT_STEP`: the `step` after the one that ended an
    /// environment's episode resets it instead of stepping it (its action is
    /// ignored). The default for batches, as for Gymnasium's vector envs.
    #[default]
    NextStep,
    /// No automatic reset: stepping a finished environment is
    /// `episode_over` until the batch is reset.
    Disabled,
    /// SB3's and EnvPool's convention (Gymnasium's `SAME_STEP`): the step
    /// that ends an environment's episode also resets it; its reply carries
    /// the new episode's first observation, and the ending step's
    /// observation in the info's `final_observation`.
    SameStep,
}

/// A reset seed: any integer in 0 ..= 2^64 - 1, written as a JSON integer
/// (or, as JSON Schema allows, as a number with an integral value: `1e3` is
/// 1000; above 2^53 only plain digits are exact).
///
/// Deserialized by hand so that `-1`, `1.5` and `2^64` all get one clear
/// message instead of serde's generic ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct Seed(pub u64);

impl<'de> Deserialize<'de> for Seed {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Value::deserialize(d)?;
        integer_value(&v).map(Seed).ok_or_else(|| seed_error(&v))
    }
}

fn seed_error<E: serde::de::Error>(v: &Value) -> E {
    E::custom(format!(
        "seed must be an integer from 0 to {}, got {v}",
        u64::MAX
    ))
}

/// `reset` request data.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetRequest {
    /// Seed for the episode; `None` lets the environment choose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<Seed>,
    /// Reset options of the simulation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub options: Option<ResetOptions>,
    /// A batch only: reset just the environments whose entry is `true`
    /// (PROTOCOL.md 4.10); `None` = all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<Vec<bool>>,
}

/// `reset` request data of a batch that gives one seed per environment
/// (a request with `seeds`; see [`crate::command::Command::from_parts`]).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchResetRequest {
    /// One seed per environment; `null` keeps that environment's seed in
    /// force and starts its next episode.
    pub seeds: Vec<Option<Seed>>,
    /// Reset options, the same for every environment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub options: Option<ResetOptions>,
    /// Reset just the environments whose entry is `true`; `None` = all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<Vec<bool>>,
}

/// `step` request data of a batch (a request with `actions`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchStepRequest {
    /// One action per environment (arrays of numbers), or one base64
    /// string of N×A packed values.
    ///
    /// Raw JSON, as in [`StepRequest`], so that every defect is a
    /// `bad_action` naming the environment and the element.
    pub actions: BatchActions,
}

/// The `actions` of a batch `step` as sent.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum BatchActions {
    /// One JSON value per environment, each to be an array of numbers.
    Arrays(Vec<Value>),
    /// Base64 of N×A packed floats (PROTOCOL.md 4.12), row-major.
    Base64(String),
}

impl<'de> Deserialize<'de> for BatchActions {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        match Value::deserialize(d)? {
            Value::Array(values) => Ok(BatchActions::Arrays(values)),
            Value::String(text) => Ok(BatchActions::Base64(text)),
            other => Err(serde::de::Error::custom(format!(
                "`actions` must be an array of actions or a base64 string, got {}",
                json_kind(&other)
            ))),
        }
    }
}

/// The `action` of a `step` as sent.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ActionData {
    /// JSON values, each to be a number.
    Array(Vec<Value>),
    /// Base64 of A packed floats (PROTOCOL.md 4.12).
    Base64(String),
}

impl From<Vec<Value>> for ActionData {
    fn from(values: Vec<Value>) -> ActionData {
        ActionData::Array(values)
    }
}

impl<'de> Deserialize<'de> for ActionData {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        match Value::deserialize(d)? {
            Value::Array(values) => Ok(ActionData::Array(values)),
            Value::String(text) => Ok(ActionData::Base64(text)),
            other => Err(serde::de::Error::custom(format!(
                "`action` must be an array of numbers or a base64 string, got {}",
                json_kind(&other)
            ))),
        }
    }
}

/// `step` request data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepRequest {
    /// The action, one value per action dimension.
    ///
    /// Kept as raw JSON values so that a `null` or a string element is a
    /// `bad_action` naming its index (checked in `command::step`) rather than
    /// a generic deserialization error; or a base64 string (PROTOCOL.md 4.12).
    pub action: ActionData,
}

/// `set_state` request data.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetStateRequest {
    /// A state from `get_state` (its `seed` a decimal string, or an integer).
    #[serde(
        serialize_with = "state_with_string_seed",
        deserialize_with = "state_with_any_seed"
    )]
    pub state: EnvState,
}

/// Writes a state with its `seed` as a decimal string: a seed is a 64-bit
/// integer, which a JSON parser with only doubles (JavaScript's) would round
/// above 2^53 and so restore a different episode sequence (PROTOCOL.md 3.4).
fn state_with_string_seed<S: Serializer>(state: &EnvState, s: S) -> Result<S::Ok, S::Error> {
    let mut v = serde_json::to_value(state).map_err(serde::ser::Error::custom)?;
    if let Some(seed) = v.get_mut("seed") {
        *seed = Value::String(state.seed.to_string());
    }
    v.serialize(s)
}

/// Reads a state whose `seed` is a decimal string (as `get_state` writes it)
/// or an integer. The rest is read through [`crate::strict`], as the request
/// around it: a state (or any object in it) sent as an array is refused.
fn state_with_any_seed<'de, D: serde::Deserializer<'de>>(d: D) -> Result<EnvState, D::Error> {
    let mut v = Value::deserialize(d)?;
    if let Some(seed) = v.get_mut("seed") {
        if let Value::String(text) = seed {
            let n = text.parse::<u64>().map_err(|_| {
                serde::de::Error::custom(format!(
                    "state.seed must be a decimal integer from 0 to {}, got {text:?}",
                    u64::MAX
                ))
            })?;
            *seed = Value::from(n);
        }
    }
    crate::strict::from_member(&v, "state").map_err(serde::de::Error::custom)
}

/// The limits object of the `hello` reply.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LimitsInfo {
    /// [`crate::limits::MAX_LINE_BYTES`].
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
    #[serde(serialize_with = "state_with_string_seed")]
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

/// The `evaluation` object of `hello`, `step` and `observe` replies on an
/// evaluation server (PROTOCOL.md section 10): where the agent is in the
/// suite, and what just began or ended.
#[derive(Debug, Clone, Serialize)]
pub struct EvaluationStatus {
    /// The suite's name.
    pub suite: String,
    /// The agent name the server logs (after sanitizing).
    pub agent: String,
    /// Index of the current scene in `plan.scenes`; `null` once the suite is done.
    pub scene_index: Option<usize>,
    /// Label of the current scene; `null` once the suite is done.
    pub scene: Option<String>,
    /// Index of the current episode within its scene; `null` once done.
    pub episode: Option<u32>,
    /// Actions taken so far in the current episode.
    pub step: u64,
    /// The suite's plan; only in the `hello` reply.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<SuitePlan>,
    /// The episode that ended since the previous reply (by this step, or
    /// aborted for think time).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finished: Option<EpisodeResult>,
    /// The episode that this reply begins: its first observation and spec.
    /// Think time runs from the moment this reply is written.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub started: Option<EpisodeStart>,
    /// The agent's score, once every episode of the suite has been played.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub done: Option<AgentScore>,
}

/// What an agent is told about the suite in `hello`.
#[derive(Debug, Clone, Serialize)]
pub struct SuitePlan {
    /// Think-time limit per step, in milliseconds.
    pub think_time_ms: u64,
    /// The scenes in playing order.
    pub scenes: Vec<PlanScene>,
}

/// One scene of a [`SuitePlan`].
#[derive(Debug, Clone, Serialize)]
pub struct PlanScene {
    /// The scene's label in the suite.
    pub scene: String,
    /// Episodes of it.
    pub episodes: u32,
    /// Actions per episode before truncation.
    pub time_limit: u64,
    /// Action length (`action_space.shape[0]`).
    pub action_size: usize,
    /// Observation length.
    pub observation_size: usize,
}

/// The start of an episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeStart {
    /// Index of the scene in the plan.
    pub scene_index: usize,
    /// Scene label.
    pub scene: String,
    /// Episode index within the scene.
    pub episode: u32,
    /// The first observation.
    pub observation: Vec<f64>,
    /// The scene's spec (action and observation spaces may differ between scenes).
    pub spec: EnvSpec,
}

/// How an episode ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Index of the scene in the plan.
    pub scene_index: usize,
    /// Scene label.
    pub scene: String,
    /// Episode index within the scene.
    pub episode: u32,
    /// Sum of the rewards received.
    #[serde(rename = "return", serialize_with = "finite_or_null")]
    pub return_: f64,
    /// The episode's score: the return, plus for an aborted episode the
    /// scene's lowest step reward for every action it did not play.
    #[serde(serialize_with = "finite_or_null")]
    pub score: f64,
    /// Actions taken.
    pub steps: u64,
    /// The task ended.
    pub terminated: bool,
    /// The time limit was reached.
    pub truncated: bool,
    /// The episode was aborted (think time, disconnect, not played).
    pub aborted: bool,
    /// Why it was aborted: `"think_time"`, `"disconnect"` or `"not_played"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub abort_reason: Option<String>,
}

/// An agent's score over a suite, per scene and in total.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentScore {
    /// One entry per scene, in suite order.
    pub scenes: Vec<SceneScore>,
    /// Sum of the scenes' mean scores (every scene weighs the same).
    #[serde(serialize_with = "finite_or_null")]
    pub total: f64,
}

/// The score of one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneScore {
    /// Scene label.
    pub scene: String,
    /// Episodes counted.
    pub episodes: u64,
    /// Of them, aborted.
    pub aborted: u64,
    /// Mean episode score.
    #[serde(serialize_with = "finite_or_null")]
    pub mean: f64,
    /// Standard deviation of the episode scores (population; 0 for one episode).
    #[serde(serialize_with = "finite_or_null")]
    pub std: f64,
    /// Mean return (rewards actually received).
    #[serde(serialize_with = "finite_or_null")]
    pub mean_return: f64,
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

/// Writes a finite float as a number and a non-finite one as `null`,
/// explicitly rather than relying on the JSON writer's behaviour.
fn finite_or_null<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_none()
    }
}

/// An observation as a JSON array, written by serde_json exactly as it
/// writes a `Vec<f64>` (a non-finite value, which the simulation never
/// produces, as `null`).
pub fn encode_observation(observation: &[f64]) -> Result<Box<RawValue>, ProtoError> {
    crate::encoding::json_array(observation)
}

/// [`finite_or_null`] for every element.
fn all_finite_or_null<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = s.serialize_seq(Some(v.len()))?;
    for x in v {
        seq.serialize_element(&x.is_finite().then_some(*x))?;
    }
    seq.end()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_err(line: &str) -> RequestError {
        match Request::parse(line) {
            Ok(r) => panic!("expected an error for {line:?}, got {r:?}"),
            Err(e) => e,
        }
    }

    #[test]
    fn envelope_errors_have_the_right_codes() {
        assert_eq!(parse_err("").error.code, ErrorCode::BadJson);
        assert_eq!(parse_err("   ").error.code, ErrorCode::BadJson);
        assert_eq!(parse_err("{").error.code, ErrorCode::BadJson);
        assert_eq!(parse_err("NaN").error.code, ErrorCode::BadJson);
        assert_eq!(parse_err("[1]").error.code, ErrorCode::BadRequest);
        assert_eq!(
            parse_err(r#"{"id":true,"type":"hello"}"#).error.code,
            ErrorCode::BadRequest
        );
        let e = parse_err(r#"{"id":3,"type":"hello","extra":1}"#);
        assert_eq!(e.error.code, ErrorCode::BadRequest);
        assert_eq!(e.id, Id::new(Value::from(3)));
        assert_eq!(parse_err(r#"{"id":3}"#).error.code, ErrorCode::BadRequest);
        assert_eq!(parse_err(r#"{"type":7}"#).error.code, ErrorCode::BadRequest);
        assert_eq!(
            parse_err(r#"{"type":"jump"}"#).error.code,
            ErrorCode::UnknownCommand
        );
        assert_eq!(
            parse_err(r#"{"type":"observe","data":[]}"#).error.code,
            ErrorCode::BadRequest
        );
        assert_eq!(
            parse_err(r#"{"type":"observe","data":{"x":1}}"#).error.code,
            ErrorCode::BadRequest
        );
    }

    #[test]
    fn string_ids_are_capped() {
        let at = "i".repeat(MAX_ID_BYTES);
        let ok = Request::parse(&format!(r#"{{"id":"{at}","type":"observe"}}"#));
        assert_eq!(ok.map(|r| r.id), Ok(Id::new(Value::from(at))));
        let over = "i".repeat(MAX_ID_BYTES + 1);
        let e = parse_err(&format!(r#"{{"id":"{over}","type":"observe"}}"#));
        assert_eq!(e.error.code, ErrorCode::TooLarge);
        assert_eq!(e.id, None, "an id over the cap is not echoed");
    }

    #[test]
    fn seeds_are_checked() {
        for bad in [
            "-1",
            "1.5",
            "-1.0",
            "1e-3",
            "18446744073709551616",
            "1.8446744073709552e19",
            "\"7\"",
            "true",
        ] {
            let e = parse_err(&format!(r#"{{"type":"reset","data":{{"seed":{bad}}}}}"#));
            assert_eq!(e.error.code, ErrorCode::BadRequest, "{bad}");
            assert!(
                e.error.message.contains("seed must be an integer"),
                "{}",
                e.error.message
            );
        }
        let ok = Request::parse(r#"{"type":"reset","data":{"seed":18446744073709551615}}"#);
        assert!(ok.is_ok());
        // Integral values however written, as JSON Schema reads them.
        for (text, seed) in [
            ("1.0", 1),
            ("1e3", 1000),
            ("-0.0", 0),
            ("1e19", 10u64.pow(19)),
        ] {
            match Request::parse(&format!(r#"{{"type":"reset","data":{{"seed":{text}}}}}"#)) {
                Ok(Request {
                    command: Command::Reset(r),
                    ..
                }) => assert_eq!(r.seed, Some(Seed(seed)), "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
        // null is the same as omitted.
        match Request::parse(r#"{"type":"reset","data":{"seed":null}}"#) {
            Ok(Request {
                command: Command::Reset(r),
                ..
            }) => assert!(r.seed.is_none()),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn null_members_mean_omitted() {
        match Request::parse(r#"{"type":"reset","data":{"seeds":null,"seed":3,"options":null}}"#) {
            Ok(Request {
                command: Command::Reset(r),
                ..
            }) => assert_eq!((r.seed, r.options.is_none()), (Some(Seed(3)), true)),
            other => panic!("{other:?}"),
        }
        let e = parse_err(r#"{"type":"step","data":{"action":null}}"#);
        assert_eq!(e.error.code, ErrorCode::BadRequest);
        assert!(
            e.error.message.contains("missing field `action`"),
            "{}",
            e.error.message
        );
        let e = parse_err(r#"{"type":"make","data":{"overrides":{"pressure":null}}}"#);
        assert_eq!(e.error.code, ErrorCode::BadRequest, "null inside overrides");
    }

    #[test]
    fn integers_are_integral_values() {
        for (text, ok) in [
            ("1", true),
            ("1.0", true),
            ("1e0", true),
            ("1.5", false),
            ("-1", false),
        ] {
            let line = format!(r#"{{"type":"hello","data":{{"protocol":{text}}}}}"#);
            assert_eq!(Request::parse(&line).is_ok(), ok, "protocol {text}");
            let line = format!(r#"{{"type":"make","data":{{"count":{text}}}}}"#);
            assert_eq!(Request::parse(&line).is_ok(), ok, "count {text}");
        }
    }

    #[test]
    fn states_carry_their_seed_as_a_string() {
        let mut env = octopus_sim::Env::new(octopus_sim::Scene::builtin("arm-1").unwrap()).unwrap();
        let big = (1u64 << 53) + 1;
        env.reset(Some(big), &ResetOptions::default()).unwrap();
        let line =
            Reply::ok(None, ReplyBody::GetState(StateReply { state: env.state() })).to_line();
        let v: Value = serde_json::from_slice(&line).unwrap();
        assert_eq!(v["data"]["state"]["seed"], Value::from(big.to_string()));
        // What get_state wrote is what set_state reads, and an integer seed still works.
        for seed in [v["data"]["state"]["seed"].clone(), Value::from(big)] {
            let mut state = v["data"]["state"].clone();
            state["seed"] = seed;
            let line = serde_json::json!({"type": "set_state", "data": {"state": state}});
            match Request::parse(&line.to_string()) {
                Ok(Request {
                    command: Command::SetState(r),
                    ..
                }) => assert_eq!(r.state, env.state()),
                other => panic!("{other:?}"),
            }
        }
        let mut state = v["data"]["state"].clone();
        state["seed"] = Value::from("12x");
        let line = serde_json::json!({"type": "set_state", "data": {"state": state}});
        assert!(parse_err(&line.to_string())
            .error
            .message
            .contains("state.seed"));
    }

    #[test]
    fn non_finite_floats_are_written_as_null() {
        let line = Reply::ok(
            None,
            ReplyBody::Observe(ObserveReply {
                observation: vec![1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY].into(),
            }),
        )
        .to_line();
        assert_eq!(
            String::from_utf8_lossy(&line),
            r#"{"type":"observe","data":{"observation":[1.0,null,null,null]}}"#
        );
    }

    #[test]
    fn error_reply_shape() {
        let line = Reply::error(
            Id::new(Value::from("a")),
            ProtoError::new(ErrorCode::NoEnv, "m"),
        )
        .to_line();
        assert_eq!(
            String::from_utf8_lossy(&line),
            r#"{"id":"a","error":{"code":"no_env","message":"m"}}"#
        );
    }
}
