//! The numbers rules of PROTOCOL.md 3.4: integers are integral values however they are
//! written, seeds are 64-bit, and no non-finite number reaches the wire.

use serde::{Deserialize, Serialize, Serializer};
use serde_json::Value;

/// Reads a non-negative integer the way JSON Schema (and a JSON parser that
/// has only doubles) sees one: any number with an integral value, however it
/// is written (`2`, `2.0`, `2e0`). PROTOCOL.md 3.4, so that the schemas and
/// the server agree on `"protocol": 1.0` and `"count": 2.0`.
pub(crate) fn integer_value(v: &Value) -> Option<u64> {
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
pub(crate) fn wire_u64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    let v = Value::deserialize(d)?;
    integer_value(&v).ok_or_else(|| {
        serde::de::Error::custom(format!("expected a non-negative integer, got {v}"))
    })
}

/// `deserialize_with` for an optional integer field (see [`integer_value`]).
pub(crate) fn wire_u64_opt<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<u64>, D::Error> {
    wire_u64(d).map(Some)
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

pub(crate) fn seed_error<E: serde::de::Error>(v: &Value) -> E {
    E::custom(format!(
        "seed must be an integer from 0 to {}, got {v}",
        u64::MAX
    ))
}

/// Writes a finite float as a number and a non-finite one as `null`,
/// explicitly rather than relying on the JSON writer's behaviour.
pub(crate) fn finite_or_null<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_none()
    }
}

/// [`finite_or_null`] for every element.
pub(crate) fn all_finite_or_null<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = s.serialize_seq(Some(v.len()))?;
    for x in v {
        seq.serialize_element(&x.is_finite().then_some(*x))?;
    }
    seq.end()
}
