//! Objects are objects: reading a request's JSON into its types without
//! serde's array-for-struct leniency.
//!
//! serde's derived struct deserializers also accept a sequence of the fields'
//! values in declaration order, so `"options": [0.5]` would be read as
//! `{"base_angle": 0.5}` and `"options": []` as no options at all. PROTOCOL.md
//! and the schemas document objects; [`from_value`] refuses anything else
//! where a struct (or a struct variant) is expected, at every nesting level,
//! with a message that names the field (`` `state.task` must be an object,
//! got an array ``). Two layers make that hold whatever the types do:
//!
//! 1. [`Strict`], a deserializer over a borrowed [`Value`] that refuses a
//!    non-object in `deserialize_struct` and hands every nested value on
//!    wrapped in itself, with its path.
//! 2. Where serde buffers a value before it knows the type (untagged and
//!    internally tagged enums, `flatten`), the buffered copy is read
//!    leniently and layer 1 never sees the struct. So the result is written
//!    back to JSON and compared in shape with the input: a struct always
//!    writes an object, so an object written where the input had an array
//!    was read from that array, and is refused by its path.

use crate::error::json_kind;
use serde::de::{
    self, value::BorrowedStrDeserializer, DeserializeOwned, DeserializeSeed, Deserializer,
    EnumAccess, IntoDeserializer, MapAccess, SeqAccess, VariantAccess, Visitor,
};
use serde::Serialize;
use serde_json::{Error, Map, Value};
use std::fmt;

/// Reads `value` into `T`, refusing an array (or any non-object) wherever
/// `T` expects a struct. Errors are serde_json's, with the field's path in
/// the message of a refused non-object.
pub fn from_value<T: DeserializeOwned + Serialize>(value: &Value) -> Result<T, Error> {
    let parsed = T::deserialize(Strict {
        value,
        path: &Path::Root,
    })?;
    let written = serde_json::to_value(&parsed)?;
    same_shape(&written, value, &Path::Root)?;
    Ok(parsed)
}

/// [`from_value`] for the value of `data`'s member `field`, read on its own
/// (by a `deserialize_with` that rewrites it first), with messages that name
/// paths from `data` as [`from_value`]'s do (`` `state.task` ``).
pub fn from_member<T: DeserializeOwned + Serialize>(
    value: &Value,
    field: &str,
) -> Result<T, Error> {
    let path = Path::Key(&Path::Root, field);
    let parsed = T::deserialize(Strict { value, path: &path })?;
    let written = serde_json::to_value(&parsed)?;
    same_shape(&written, value, &path)?;
    Ok(parsed)
}

/// Where a value sits in the request's `data`, for messages.
#[derive(Debug, Clone, Copy)]
enum Path<'a> {
    Root,
    Key(&'a Path<'a>, &'a str),
    Index(&'a Path<'a>, usize),
}

impl fmt::Display for Path<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Path::Root => f.write_str("data"),
            Path::Key(Path::Root, key) => f.write_str(key),
            Path::Key(parent, key) => write!(f, "{parent}.{key}"),
            Path::Index(parent, i) => write!(f, "{parent}[{i}]"),
        }
    }
}

fn not_an_object(path: &Path<'_>, got: &Value) -> Error {
    de::Error::custom(format!(
        "`{path}` must be an object, got {}",
        json_kind(got)
    ))
}

/// Layer 2: an object in what `T` writes where the input has an array.
fn same_shape(written: &Value, input: &Value, path: &Path<'_>) -> Result<(), Error> {
    match (written, input) {
        (Value::Object(_), Value::Array(_)) => Err(not_an_object(path, input)),
        (Value::Object(w), Value::Object(i)) => {
            for (key, w) in w {
                if let Some(i) = i.get(key) {
                    same_shape(w, i, &Path::Key(path, key))?;
                }
            }
            Ok(())
        }
        (Value::Array(w), Value::Array(i)) => {
            for (n, (w, i)) in w.iter().zip(i).enumerate() {
                same_shape(w, i, &Path::Index(path, n))?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// Layer 1: a [`Value`] deserializer that reads structs from objects only.
#[derive(Debug, Clone, Copy)]
struct Strict<'de, 'p> {
    value: &'de Value,
    path: &'p Path<'p>,
}

/// Primitives cannot hide a struct: serde_json's own deserializer reads them.
macro_rules! forward {
    ($($method:ident)*) => {$(
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
            self.value.$method(visitor)
        }
    )*};
}

impl<'de> Deserializer<'de> for Strict<'de, '_> {
    type Error = Error;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.value {
            Value::Array(items) => visitor.visit_seq(Seq::new(items, self.path)),
            Value::Object(map) => visitor.visit_map(Fields::new(map, self.path)),
            other => other.deserialize_any(visitor),
        }
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match self.value {
            Value::Object(map) => visitor.visit_map(Fields::new(map, self.path)),
            other => Err(not_an_object(self.path, other)),
        }
    }

    fn deserialize_map<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.value {
            Value::Object(map) => visitor.visit_map(Fields::new(map, self.path)),
            other => Err(not_an_object(self.path, other)),
        }
    }

    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.value {
            Value::Array(items) => visitor.visit_seq(Seq::new(items, self.path)),
            other => other.deserialize_seq(visitor),
        }
    }

    fn deserialize_tuple<V: Visitor<'de>>(
        self,
        _len: usize,
        visitor: V,
    ) -> Result<V::Value, Error> {
        self.deserialize_seq(visitor)
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _len: usize,
        visitor: V,
    ) -> Result<V::Value, Error> {
        self.deserialize_seq(visitor)
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.value {
            Value::Null => visitor.visit_none(),
            _ => visitor.visit_some(self),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        visitor.visit_newtype_struct(self)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        name: &'static str,
        variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match self.value {
            Value::String(s) => visitor.visit_enum(s.as_str().into_deserializer()),
            Value::Object(map) if map.len() == 1 => {
                let (variant, value) = map.iter().next().expect("one entry");
                visitor.visit_enum(Variant {
                    variant,
                    value,
                    path: self.path,
                })
            }
            other => other.deserialize_enum(name, variants, visitor),
        }
    }

    forward! {
        deserialize_bool deserialize_i8 deserialize_i16 deserialize_i32 deserialize_i64
        deserialize_u8 deserialize_u16 deserialize_u32 deserialize_u64 deserialize_f32
        deserialize_f64 deserialize_char deserialize_str deserialize_string deserialize_bytes
        deserialize_byte_buf deserialize_unit deserialize_identifier deserialize_ignored_any
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        self.value.deserialize_unit_struct(name, visitor)
    }
}

/// The elements of an array, each wrapped in [`Strict`].
struct Seq<'de, 'p> {
    items: std::slice::Iter<'de, Value>,
    next: usize,
    path: &'p Path<'p>,
}

impl<'de, 'p> Seq<'de, 'p> {
    fn new(items: &'de [Value], path: &'p Path<'p>) -> Self {
        Seq {
            items: items.iter(),
            next: 0,
            path,
        }
    }
}

impl<'de> SeqAccess<'de> for Seq<'de, '_> {
    type Error = Error;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Error> {
        let Some(value) = self.items.next() else {
            return Ok(None);
        };
        let path = Path::Index(self.path, self.next);
        self.next += 1;
        seed.deserialize(Strict { value, path: &path }).map(Some)
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.items.len())
    }
}

/// The entries of an object, each value wrapped in [`Strict`].
struct Fields<'de, 'p> {
    entries: serde_json::map::Iter<'de>,
    pending: Option<(&'de str, &'de Value)>,
    path: &'p Path<'p>,
}

impl<'de, 'p> Fields<'de, 'p> {
    fn new(map: &'de Map<String, Value>, path: &'p Path<'p>) -> Self {
        Fields {
            entries: map.iter(),
            pending: None,
            path,
        }
    }
}

impl<'de> MapAccess<'de> for Fields<'de, '_> {
    type Error = Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Error> {
        let Some((key, value)) = self.entries.next() else {
            return Ok(None);
        };
        self.pending = Some((key.as_str(), value));
        seed.deserialize(BorrowedStrDeserializer::new(key))
            .map(Some)
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, Error> {
        let (key, value) = self
            .pending
            .take()
            .ok_or_else(|| de::Error::custom("a value was asked for before its key"))?;
        let path = Path::Key(self.path, key);
        seed.deserialize(Strict { value, path: &path })
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.entries.len())
    }
}

/// An externally tagged enum value `{"variant": content}`.
struct Variant<'de, 'p> {
    variant: &'de str,
    value: &'de Value,
    path: &'p Path<'p>,
}

impl<'de, 'p> EnumAccess<'de> for Variant<'de, 'p> {
    type Error = Error;
    type Variant = Self;

    fn variant_seed<T: DeserializeSeed<'de>>(self, seed: T) -> Result<(T::Value, Self), Error> {
        let tag = seed.deserialize(BorrowedStrDeserializer::<Error>::new(self.variant))?;
        Ok((tag, self))
    }
}

impl<'de> VariantAccess<'de> for Variant<'de, '_> {
    type Error = Error;

    fn unit_variant(self) -> Result<(), Error> {
        de::Deserialize::deserialize(self.value)
    }

    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, seed: T) -> Result<T::Value, Error> {
        let path = Path::Key(self.path, self.variant);
        seed.deserialize(Strict {
            value: self.value,
            path: &path,
        })
    }

    fn tuple_variant<V: Visitor<'de>>(self, _len: usize, visitor: V) -> Result<V::Value, Error> {
        let path = Path::Key(self.path, self.variant);
        Strict {
            value: self.value,
            path: &path,
        }
        .deserialize_seq(visitor)
    }

    fn struct_variant<V: Visitor<'de>>(
        self,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        let path = Path::Key(self.path, self.variant);
        Strict {
            value: self.value,
            path: &path,
        }
        .deserialize_struct("", fields, visitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;
    use serde_json::json;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        x: f64,
        #[serde(default)]
        y: Option<f64>,
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    enum Shape {
        Dot,
        Circle { r: f64 },
        Wrapped(Inner),
        Pair(f64, f64),
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(tag = "kind", rename_all = "snake_case")]
    enum Tagged {
        A(Inner),
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(untagged)]
    enum Either {
        Name(String),
        Thing(Inner),
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        #[serde(default)]
        inner: Option<Inner>,
        #[serde(default)]
        list: Vec<Inner>,
        #[serde(default)]
        point: Option<[f64; 2]>,
        #[serde(default)]
        shape: Option<Shape>,
        #[serde(default)]
        tagged: Option<Tagged>,
        #[serde(default)]
        either: Option<Either>,
        #[serde(default)]
        raw: Option<Value>,
    }

    fn read(v: Value) -> Result<Outer, String> {
        from_value::<Outer>(&v).map_err(|e| e.to_string())
    }

    #[test]
    fn serde_alone_reads_a_struct_from_an_array() {
        // The leniency this module exists for.
        let lenient: Outer = serde_json::from_value(json!({"inner": [0.5]})).unwrap();
        assert_eq!(lenient.inner, Some(Inner { x: 0.5, y: None }));
    }

    #[test]
    fn objects_arrays_and_primitives_read_as_usual() {
        let v = json!({
            "inner": {"x": 1.0},
            "list": [{"x": 2.0, "y": 3.0}],
            "point": [4.0, 5.0],
            "shape": {"circle": {"r": 6.0}},
            "tagged": {"kind": "a", "x": 7.0},
            "either": {"x": 8.0},
            "raw": [1, {"a": [2]}],
        });
        let o = read(v).unwrap();
        assert_eq!(
            o.list,
            vec![Inner {
                x: 2.0,
                y: Some(3.0)
            }]
        );
        assert_eq!(o.point, Some([4.0, 5.0]));
        assert_eq!(o.shape, Some(Shape::Circle { r: 6.0 }));
        assert_eq!(o.tagged, Some(Tagged::A(Inner { x: 7.0, y: None })));
        assert_eq!(o.raw, Some(json!([1, {"a": [2]}])));
        assert_eq!(
            read(json!({"shape": "dot"})).unwrap().shape,
            Some(Shape::Dot)
        );
        assert_eq!(
            read(json!({"shape": {"pair": [1.0, 2.0]}})).unwrap().shape,
            Some(Shape::Pair(1.0, 2.0))
        );
        assert_eq!(
            read(json!({"either": "name"})).unwrap().either,
            Some(Either::Name("name".into()))
        );
    }

    #[test]
    fn an_array_for_a_struct_is_refused_by_its_path_at_every_level() {
        for (input, message) in [
            (
                json!({"inner": [0.5]}),
                "`inner` must be an object, got an array",
            ),
            (
                json!({"inner": []}),
                "`inner` must be an object, got an array",
            ),
            (
                json!({"inner": 0.5}),
                "`inner` must be an object, got a number",
            ),
            (
                json!({"list": [{"x": 1.0}, [2.0]]}),
                "`list[1]` must be an object, got an array",
            ),
            (
                json!({"shape": {"circle": [6.0]}}),
                "`shape.circle` must be an object, got an array",
            ),
            (
                json!({"shape": {"wrapped": [6.0]}}),
                "`shape.wrapped` must be an object, got an array",
            ),
            // Buffered by serde (internally tagged, untagged): layer 2.
            (
                json!({"tagged": ["a", 7.0]}),
                "`tagged` must be an object, got an array",
            ),
            (
                json!({"either": [8.0]}),
                "`either` must be an object, got an array",
            ),
        ] {
            assert_eq!(read(input.clone()), Err(message.to_string()), "{input}");
        }
        assert_eq!(
            from_value::<Inner>(&json!([1.0])).unwrap_err().to_string(),
            "`data` must be an object, got an array"
        );
    }

    #[test]
    fn other_errors_are_serdes() {
        let e = read(json!({"inner": {"x": "one"}})).unwrap_err();
        assert!(
            e.contains("invalid type: string \"one\", expected f64"),
            "{e}"
        );
        let e = read(json!({"inner": {"x": 1.0, "z": 2}})).unwrap_err();
        assert!(e.contains("unknown field `z`"), "{e}");
        let e = read(json!({"point": {"0": 1.0}})).unwrap_err();
        assert!(e.contains("invalid type: map"), "{e}");
        // A map is an object too.
        #[derive(Debug, Serialize, Deserialize)]
        struct WithMap {
            m: std::collections::BTreeMap<String, f64>,
        }
        let e = from_value::<WithMap>(&json!({"m": [["a", 1.0]]})).unwrap_err();
        assert_eq!(e.to_string(), "`m` must be an object, got an array");
    }
}
