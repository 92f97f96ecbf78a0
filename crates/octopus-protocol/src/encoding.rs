//! The compact numeric encoding (PROTOCOL.md 4.12): observations and actions
//! as base64 of packed little-endian floats inside the usual JSON envelope.
//!
//! A session picks its [`Encoding`] in `make`. JSON arrays stay the default;
//! with `f64` every observation of a reply is one base64 string of binary64
//! values, bit-exact with the arrays, and a batch's observations are one
//! string of N×L values, so a client decodes them with one `frombuffer`.
//! `f32` halves the bytes and rounds each value to nearest binary32.
//!
//! This module only turns floats into bytes and back; what an action value
//! may be (finite, in [0, 1]) is checked where actions are validated
//! (the server's `action.rs`).

use crate::error::ProtoError;
use base64::engine::general_purpose::STANDARD;
use base64::Engine;
use serde::{Deserialize, Serialize, Serializer};
use serde_json::value::RawValue;

/// How a session's observations travel on the wire, and which float width
/// its base64 actions use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// JSON arrays of numbers (the default; base64 actions are binary64).
    #[default]
    Json,
    /// Base64 of little-endian IEEE-754 binary64: bit-exact.
    F64,
    /// Base64 of little-endian IEEE-754 binary32, rounded to nearest: lossy.
    F32,
}

impl Encoding {
    /// Bytes per value of this encoding's base64 form; a JSON session's
    /// base64 actions are binary64.
    pub fn value_bytes(self) -> usize {
        match self {
            Encoding::Json | Encoding::F64 => 8,
            Encoding::F32 => 4,
        }
    }

    /// The name of one value's type, for messages ("float64").
    pub fn value_name(self) -> &'static str {
        match self {
            Encoding::Json | Encoding::F64 => "float64",
            Encoding::F32 => "float32",
        }
    }

    /// Whether observations are packed into base64 strings.
    pub fn is_packed(self) -> bool {
        self != Encoding::Json
    }

    /// One observation in this encoding, taking the values (no copy for JSON).
    pub fn observation(self, values: Vec<f64>) -> Observation {
        match self {
            Encoding::Json => Observation::Array(values),
            _ => Observation::Base64(self.pack(std::iter::once(values.as_slice()))),
        }
    }

    /// One observation in this encoding, copied from a slice.
    pub fn observation_of(self, values: &[f64]) -> Observation {
        match self {
            Encoding::Json => Observation::Array(values.to_vec()),
            _ => Observation::Base64(self.pack(std::iter::once(values))),
        }
    }

    /// The observations of a batch in this encoding: one JSON array per
    /// environment, or one base64 string of every row in index order.
    pub fn observations<'a>(
        self,
        rows: impl ExactSizeIterator<Item = &'a [f64]>,
    ) -> Result<Observations, ProtoError> {
        if self.is_packed() {
            return Ok(Observations::Base64(self.pack(rows)));
        }
        rows.map(json_array)
            .collect::<Result<_, _>>()
            .map(Observations::Rows)
    }

    /// Base64 of the rows' values, packed one after another (row-major).
    ///
    /// NOTE: packing into one byte buffer and encoding once keeps the base64
    /// padding at the very end, so the N×L values are one string a client
    /// decodes in one call (rows of 8·L bytes would not join as base64).
    pub fn pack<'a>(self, rows: impl Iterator<Item = &'a [f64]>) -> String {
        let mut bytes = Vec::new();
        for row in rows {
            bytes.reserve(row.len() * self.value_bytes());
            match self {
                Encoding::Json | Encoding::F64 => {
                    for x in row {
                        bytes.extend_from_slice(&x.to_le_bytes());
                    }
                }
                Encoding::F32 => {
                    for x in row {
                        // `as` rounds to nearest, ties to even.
                        bytes.extend_from_slice(&(*x as f32).to_le_bytes());
                    }
                }
            }
        }
        STANDARD.encode(bytes)
    }

    /// Decodes a base64 string of any whole number of values (for callers
    /// that check the length later).
    pub fn unpack_any(self, text: &str) -> Result<Vec<f64>, UnpackError> {
        let width = self.value_bytes();
        let len = STANDARD
            .decode(text)
            .map_err(|e| UnpackError::Base64(e.to_string()))?
            .len();
        if len % width != 0 {
            return Err(UnpackError::Length {
                got: len,
                expected: len.next_multiple_of(width),
            });
        }
        self.unpack(text, len / width)
    }

    /// Decodes a base64 string of exactly `count` values of this encoding's
    /// width. The values are returned as they are (non-finite ones too):
    /// the caller names the bad element.
    pub fn unpack(self, text: &str, count: usize) -> Result<Vec<f64>, UnpackError> {
        let bytes = STANDARD
            .decode(text)
            .map_err(|e| UnpackError::Base64(e.to_string()))?;
        let expected = count * self.value_bytes();
        if bytes.len() != expected {
            return Err(UnpackError::Length {
                got: bytes.len(),
                expected,
            });
        }
        Ok(match self {
            Encoding::Json | Encoding::F64 => bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("chunks of 8")))
                .collect(),
            Encoding::F32 => bytes
                .chunks_exact(4)
                .map(|c| f64::from(f32::from_le_bytes(c.try_into().expect("chunks of 4"))))
                .collect(),
        })
    }
}

/// Why a base64 action could not be unpacked.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UnpackError {
    /// Not standard base64 with padding.
    #[error("is not valid base64 (RFC 4648, standard alphabet, with padding): {0}")]
    Base64(String),
    /// The decoded bytes are not the expected number of values.
    #[error("decodes to {got} bytes, expected {expected}")]
    Length {
        /// Decoded bytes.
        got: usize,
        /// Bytes the values need.
        expected: usize,
    },
}

/// One observation as a reply carries it.
#[derive(Debug, Clone, PartialEq)]
pub enum Observation {
    /// A JSON array of numbers.
    Array(Vec<f64>),
    /// Base64 of packed floats ([`Encoding::F64`] or [`Encoding::F32`]).
    Base64(String),
}

impl Observation {
    /// About how many values serializing it writes: a base64 string is copied, not
    /// formatted, so it counts as the floats it holds at the f32 size (the upper bound).
    pub fn values(&self) -> usize {
        match self {
            Observation::Array(values) => values.len(),
            Observation::Base64(text) => text.len() * 3 / 4 / 4,
        }
    }
}

impl From<Vec<f64>> for Observation {
    fn from(values: Vec<f64>) -> Observation {
        Observation::Array(values)
    }
}

impl Serialize for Observation {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            // Exactly as a `Vec<f64>` field was written before encodings.
            Observation::Array(values) => values.serialize(s),
            Observation::Base64(text) => s.serialize_str(text),
        }
    }
}

/// A batch's observations as a reply carries them.
#[derive(Debug, Clone)]
pub enum Observations {
    /// One JSON array per environment, each already written (see
    /// [`json_array`]).
    Rows(Vec<Box<RawValue>>),
    /// One base64 string of N×L packed values, environment `i` at
    /// `[i·L, (i+1)·L)`.
    Base64(String),
}

impl Serialize for Observations {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Observations::Rows(rows) => rows.serialize(s),
            Observations::Base64(text) => s.serialize_str(text),
        }
    }
}

/// An observation as a JSON array, written by serde_json exactly as it
/// writes a `Vec<f64>` (a non-finite value, which the simulation never
/// produces, as `null`).
pub fn json_array(observation: &[f64]) -> Result<Box<RawValue>, ProtoError> {
    serde_json::value::to_raw_value(observation)
        .map_err(|e| ProtoError::internal(format!("cannot serialize an observation: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Awkward values: subnormals, signed zero, the extremes, values whose
    /// shortest decimal form is long.
    const VALUES: [f64; 9] = [
        0.1,
        -0.0,
        f64::MIN_POSITIVE / 3.0,
        f64::MAX,
        f64::MIN,
        1.0 / 3.0,
        1e-300,
        -123_456.789_012_345_67,
        std::f64::consts::PI,
    ];

    #[test]
    fn f64_round_trips_bit_for_bit() {
        let text = Encoding::F64.pack(std::iter::once(VALUES.as_slice()));
        let back = Encoding::F64.unpack(&text, VALUES.len()).expect("unpack");
        for (a, b) in VALUES.iter().zip(&back) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a} came back as {b}");
        }
    }

    #[test]
    fn the_worked_example_of_the_protocol() {
        // PROTOCOL.md 4.12: [1.0, -2.5] as binary64 little-endian.
        let text = Encoding::F64.pack(std::iter::once([1.0, -2.5].as_slice()));
        assert_eq!(text, "AAAAAAAA8D8AAAAAAAAEwA==");
        let text = Encoding::F32.pack(std::iter::once([1.0, -2.5].as_slice()));
        assert_eq!(text, "AACAPwAAIMA=");
    }

    #[test]
    fn rows_pack_into_one_string() {
        let rows = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]];
        let joined = Encoding::F64.pack(rows.iter().map(|r| r.as_slice()));
        let flat: Vec<f64> = rows.iter().flatten().copied().collect();
        assert_eq!(joined, Encoding::F64.pack(std::iter::once(flat.as_slice())));
        assert_eq!(Encoding::F64.unpack(&joined, 6).expect("unpack"), flat);
    }

    #[test]
    fn f32_rounds_to_nearest() {
        let text = Encoding::F32.pack(std::iter::once([0.1f64].as_slice()));
        let back = Encoding::F32.unpack(&text, 1).expect("unpack");
        assert_eq!(back, vec![f64::from(0.1f32)]);
    }

    #[test]
    fn bad_input_is_described() {
        assert_eq!(
            Encoding::F64.unpack("AAAA", 1),
            Err(UnpackError::Length {
                got: 3,
                expected: 8
            })
        );
        assert!(matches!(
            Encoding::F64.unpack("not base64!", 1),
            Err(UnpackError::Base64(_))
        ));
        // Non-finite values are returned for the caller to name.
        let nan = Encoding::F64.pack(std::iter::once([f64::NAN].as_slice()));
        assert!(Encoding::F64.unpack(&nan, 1).expect("unpack")[0].is_nan());
    }

    #[test]
    fn arrays_serialize_as_before() {
        let obs = Observation::Array(vec![1.0, 0.5]);
        assert_eq!(serde_json::to_string(&obs).expect("json"), "[1.0,0.5]");
        let obs = Encoding::F64.observation(vec![1.0, -2.5]);
        assert_eq!(
            serde_json::to_string(&obs).expect("json"),
            "\"AAAAAAAA8D8AAAAAAAAEwA==\""
        );
    }
}
