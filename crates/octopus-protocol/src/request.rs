//! The `data` of each request, as the server reads it and a client writes it.

use crate::encoding::Encoding;
use crate::error::json_kind;
use crate::numbers::{wire_u64, wire_u64_opt, Seed};
use octopus_sim::{EnvState, ResetOptions};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;

/// `data` of commands that take no arguments (`observe`, `get_state`,
/// `spec`, `close`); any field is refused.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Empty {}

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
    /// Integrate with this named schedule instead of the scene's own
    /// integrator, over the same action duration (PROTOCOL.md 4.2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<octopus_sim::Schedule>,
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
/// (a request with `seeds`; see [`crate::Command::from_parts`]).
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
    /// `bad_action` naming its index (checked by the server's `action.rs`) rather than
    /// a generic deserialization error; or a base64 string (PROTOCOL.md 4.12).
    pub action: ActionData,
}

/// `set_state` request data.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetStateRequest {
    /// A state from `get_state` (its `seed` a decimal string, or an integer).
    #[serde(
        serialize_with = "crate::state::state_with_string_seed",
        deserialize_with = "crate::state::state_with_any_seed"
    )]
    pub state: EnvState,
}
