//! The request envelope: `{"id":..,"type":..,"data":{..}}`, parsed in two stages so that
//! each failure gets the right error code: first the envelope (`bad_json`, `bad_request`,
//! `too_large` for an id), then the command's `data` ([`Command::from_parts`]).

use crate::command::Command;
use crate::error::{json_kind, ErrorCode, ProtoError};
use serde::Serialize;
use serde_json::{Map, Value};

/// Longest string `id` in bytes. An id is echoed in every reply; capping it
/// keeps a reply (and a log line) from carrying a client-chosen megabyte.
pub const MAX_ID_BYTES: usize = 256;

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
