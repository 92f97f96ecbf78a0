//! The wire rules every reply line must satisfy, checked independently of the server's types.

use serde_json::{Map, Value};

/// Parses one reply line and checks the envelope: a single-line JSON object that is either
/// `{"id"?, "type", "data"}` or `{"id"?, "error": {"code", "message"}}`, with only finite
/// numbers. Returns the parsed object.
pub fn check_line(line: &[u8]) -> Map<String, Value> {
    assert!(
        !line.contains(&b'\n') && !line.contains(&b'\r'),
        "reply contains a line break: {}",
        String::from_utf8_lossy(line)
    );
    // serde_json refuses NaN and Infinity, so a successful parse already rules out non-finite
    // literals; `check_finite` covers numbers that overflow f64.
    let value: Value = serde_json::from_slice(line).unwrap_or_else(|e| {
        panic!(
            "reply is not valid JSON ({e}): {}",
            String::from_utf8_lossy(line)
        )
    });
    check_finite(&value);
    let Value::Object(obj) = value else {
        panic!("reply is not a JSON object: {value}");
    };
    if let Some(error) = obj.get("error") {
        assert!(
            obj.keys().all(|k| k == "id" || k == "error"),
            "error reply with extra fields: {obj:?}"
        );
        let error = error.as_object().expect("`error` is an object");
        assert!(error.len() == 2, "error object has other fields: {error:?}");
        let code = error.get("code").and_then(Value::as_str);
        assert!(
            code.is_some_and(|c| !c.is_empty()),
            "error without code: {error:?}"
        );
        let message = error.get("message").and_then(Value::as_str);
        assert!(
            message.is_some_and(|m| !m.is_empty()),
            "error without message: {error:?}"
        );
    } else {
        assert!(
            obj.keys().all(|k| k == "id" || k == "type" || k == "data"),
            "success reply with extra fields: {obj:?}"
        );
        assert!(
            obj.get("type").is_some_and(Value::is_string),
            "reply without type: {obj:?}"
        );
        assert!(
            obj.get("data").is_some_and(Value::is_object),
            "reply without data object: {obj:?}"
        );
    }
    obj
}

/// The error code of a reply, if it is an error reply.
pub fn error_code(reply: &Map<String, Value>) -> Option<&str> {
    reply.get("error")?.get("code")?.as_str()
}

/// Longest string id that must be echoed. The robustness work of issue 6 refuses longer ids
/// with `too_large` and no id (a reply must not carry a client-chosen megabyte); either
/// behaviour is accepted past this length, so the checks hold before and after that change.
pub const MAX_ECHOED_ID_BYTES: usize = 256;

/// The id the reply to `line` must echo, worked out from the raw line: the `id` member of a
/// JSON object when it is a string, a number or null; otherwise none (PROTOCOL.md: a reply to
/// a request whose id cannot be read has no id).
pub fn expected_id(line: &str) -> Option<Value> {
    let Ok(Value::Object(obj)) = serde_json::from_str::<Value>(line) else {
        return None;
    };
    match obj.get("id")? {
        v @ (Value::String(_) | Value::Number(_) | Value::Null) => Some(v.clone()),
        _ => None,
    }
}

/// Asserts that the reply echoes `expected` (or has no `id` when there is none).
pub fn check_id(reply: &Map<String, Value>, expected: Option<&Value>, request: &str) {
    if let Some(Value::String(id)) = expected {
        if id.len() > MAX_ECHOED_ID_BYTES
            && reply.get("id").is_none()
            && error_code(reply) == Some("too_large")
        {
            return;
        }
    }
    assert_eq!(
        reply.get("id"),
        expected,
        "reply id does not match the request's: request {request:?}, reply {reply:?}"
    );
}

/// Asserts that every number in `v` is a finite f64.
pub fn check_finite(v: &Value) {
    match v {
        Value::Number(n) => {
            let x = n.as_f64().expect("a JSON number reads as f64");
            assert!(x.is_finite(), "non-finite number {n} in a reply");
        }
        Value::Array(items) => items.iter().for_each(check_finite),
        Value::Object(map) => map.values().for_each(check_finite),
        Value::Null | Value::Bool(_) | Value::String(_) => {}
    }
}
