//! Replays every `protocol/examples/*.jsonl` against a live server.
//!
//! Each file is one session: odd lines are requests sent verbatim, each
//! followed by the expected reply. Replies are compared as JSON with the two
//! allowances of PROTOCOL.md section 8: the string `"$any"` matches any value,
//! and numbers match within `1e-9 * max(1, |a|, |b|)`.
//!
//! `OCTOPUS_BLESS_EXAMPLES=1 cargo test -p octopus-server --test examples`
//! rewrites the expected replies from the server's actual ones, keeping every
//! `"$any"` in place (for updating examples after a simulation change; review
//! the diff).

mod common;

use common::{assert_valid, load_schema, protocol_dir, TestServer};
use serde_json::Value;

const ANY: &str = "$any";

/// Compares `actual` with `expected`; returns the first difference's path.
fn matches(expected: &Value, actual: &Value, path: &str) -> Result<(), String> {
    match (expected, actual) {
        (Value::String(s), _) if s == ANY => Ok(()),
        (Value::Number(e), Value::Number(a)) => {
            if e.is_f64() || a.is_f64() {
                let (e, a) = (
                    e.as_f64().unwrap_or(f64::NAN),
                    a.as_f64().unwrap_or(f64::NAN),
                );
                let tol = 1e-9 * 1f64.max(e.abs()).max(a.abs());
                if (e - a).abs() <= tol {
                    return Ok(());
                }
                return Err(format!("{path}: expected {e}, got {a}"));
            }
            if e == a {
                Ok(())
            } else {
                Err(format!("{path}: expected {e}, got {a}"))
            }
        }
        (Value::Array(e), Value::Array(a)) => {
            if e.len() != a.len() {
                return Err(format!(
                    "{path}: expected {} elements, got {}",
                    e.len(),
                    a.len()
                ));
            }
            for (i, (e, a)) in e.iter().zip(a).enumerate() {
                matches(e, a, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        (Value::Object(e), Value::Object(a)) => {
            for k in e.keys().chain(a.keys()) {
                match (e.get(k), a.get(k)) {
                    (Some(ev), Some(av)) => matches(ev, av, &format!("{path}.{k}"))?,
                    (Some(_), None) => return Err(format!("{path}.{k}: missing")),
                    (None, Some(av)) => return Err(format!("{path}.{k}: unexpected {av}")),
                    (None, None) => {}
                }
            }
            Ok(())
        }
        _ if expected == actual => Ok(()),
        _ => Err(format!("{path}: expected {expected}, got {actual}")),
    }
}

/// `actual`, with `"$any"` wherever `expected` has it.
fn bless(expected: &Value, actual: &Value) -> Value {
    match (expected, actual) {
        (Value::String(s), _) if s == ANY => expected.clone(),
        (Value::Array(e), Value::Array(a)) if e.len() == a.len() => {
            Value::Array(e.iter().zip(a).map(|(e, a)| bless(e, a)).collect())
        }
        (Value::Object(e), Value::Object(a)) => Value::Object(
            a.iter()
                .map(|(k, av)| {
                    (
                        k.clone(),
                        e.get(k).map_or_else(|| av.clone(), |ev| bless(ev, av)),
                    )
                })
                .collect(),
        ),
        _ => actual.clone(),
    }
}

/// Key order for blessed files: the order of the protocol's types, so the
/// examples read like the server's own output. Unlisted keys (opaque state
/// internals) follow in alphabetical order.
const KEY_ORDER: &[&str] = &[
    "id",
    "type",
    "data",
    "error",
    "code",
    "message",
    "server",
    "version",
    "protocol",
    "session",
    "scenes",
    "default_scene",
    "capabilities",
    "limits",
    "max_line_bytes",
    "max_compartments",
    "max_food",
    "max_targets",
    "max_connections",
    "idle_timeout_s",
    "max_batch",
    "spec",
    "scene",
    "variant",
    "observation_space",
    "action_space",
    "shape",
    "low",
    "high",
    "dtype",
    "names",
    "reward_range",
    "time_limit",
    "steps_per_action",
    "step",
    "action_duration",
    "count",
    "autoreset",
    "encoding",
    "final_observation",
    "observation",
    "observations",
    "reward",
    "rewards",
    "terminated",
    "truncated",
    "info",
    "infos",
    "seed",
    "episode",
    "elapsed_steps",
    "eaten",
    "targets_hit",
    "reason",
    "state",
];

/// Writes `v` as compact JSON with object keys in [`KEY_ORDER`].
fn ordered(v: &Value, out: &mut String) {
    match v {
        Value::Object(map) => {
            let rank = |k: &str| {
                KEY_ORDER
                    .iter()
                    .position(|o| *o == k)
                    .unwrap_or(KEY_ORDER.len())
            };
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort_by(|a, b| rank(a).cmp(&rank(b)).then(a.cmp(b)));
            out.push('{');
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&Value::from(k.as_str()).to_string());
                out.push(':');
                ordered(&map[k], out);
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                ordered(item, out);
            }
            out.push(']');
        }
        other => out.push_str(&other.to_string()),
    }
}

#[tokio::test]
async fn examples_replay() {
    let blessing = std::env::var_os("OCTOPUS_BLESS_EXAMPLES").is_some();
    let reply_schema = load_schema("reply.schema.json");
    let dir = protocol_dir().join("examples");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 3,
        "expected example files in {}",
        dir.display()
    );

    let server = TestServer::default().await;
    for file in &files {
        let name = file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let text = std::fs::read_to_string(file).expect("read example");
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines.len().is_multiple_of(2), "{name}: odd number of lines");
        let mut client = server.connect().await;
        let mut blessed = Vec::new();
        let mut closed = false;
        for (pair, chunk) in lines.chunks(2).enumerate() {
            let (request, expected) = (chunk[0], chunk[1]);
            let lineno = pair * 2 + 1;
            assert!(!closed, "{name}:{lineno}: request after close");
            let _: Value = serde_json::from_str(request)
                .unwrap_or_else(|e| panic!("{name}:{lineno}: request is not JSON: {e}"));
            let expected: Value = serde_json::from_str(expected).unwrap_or_else(|e| {
                panic!("{name}:{}: expected reply is not JSON: {e}", lineno + 1)
            });
            client.send_line(request).await;
            let actual = client.recv().await;
            assert_valid(
                &reply_schema,
                &actual,
                &format!("{name}:{} reply", lineno + 1),
            );
            if blessing {
                blessed.push(request.to_string());
                let mut line = String::new();
                ordered(&bless(&expected, &actual), &mut line);
                blessed.push(line);
            } else if let Err(diff) = matches(&expected, &actual, "$") {
                panic!(
                    "{name}:{}: reply differs: {diff}\nrequest: {request}\nreply:   {actual}",
                    lineno + 1
                );
            }
            closed = serde_json::from_str::<Value>(request)
                .ok()
                .is_some_and(|r| r["type"] == "close")
                && actual.get("error").is_none();
        }
        if closed {
            client.expect_closed().await;
        }
        if blessing {
            std::fs::write(file, blessed.join("\n") + "\n").expect("write blessed example");
        }
    }
    server.shutdown().await;
}

#[test]
fn matcher_follows_the_documented_rules() {
    use serde_json::json;
    assert!(matches(&json!({"a": "$any"}), &json!({"a": [1, 2]}), "$").is_ok());
    assert!(matches(&json!([1.0]), &json!([1.0000000000001]), "$").is_ok());
    assert!(matches(&json!([1.0]), &json!([1.001]), "$").is_err());
    assert!(matches(&json!(1), &json!(2), "$").is_err());
    assert!(matches(&json!({"a": 1}), &json!({"a": 1, "b": 2}), "$").is_err());
    assert!(matches(&json!({"a": 1, "b": 2}), &json!({"a": 1}), "$").is_err());
    assert!(matches(&json!("x"), &json!("y"), "$").is_err());
}
