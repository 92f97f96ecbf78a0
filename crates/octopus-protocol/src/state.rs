//! A simulation state on the wire: its `seed` as a decimal string (PROTOCOL.md 3.4).

use octopus_sim::EnvState;
use serde::{Deserialize, Serialize, Serializer};
use serde_json::Value;

/// Writes a state with its `seed` as a decimal string: a seed is a 64-bit
/// integer, which a JSON parser with only doubles (JavaScript's) would round
/// above 2^53 and so restore a different episode sequence (PROTOCOL.md 3.4).
pub(crate) fn state_with_string_seed<S: Serializer>(
    state: &EnvState,
    s: S,
) -> Result<S::Ok, S::Error> {
    let mut v = serde_json::to_value(state).map_err(serde::ser::Error::custom)?;
    if let Some(seed) = v.get_mut("seed") {
        *seed = Value::String(state.seed.to_string());
    }
    v.serialize(s)
}

/// Reads a state whose `seed` is a decimal string (as `get_state` writes it)
/// or an integer. The rest is read through [`crate::strict`], as the request
/// around it: a state (or any object in it) sent as an array is refused.
pub(crate) fn state_with_any_seed<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<EnvState, D::Error> {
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
