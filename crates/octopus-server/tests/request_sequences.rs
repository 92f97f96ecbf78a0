//! Property tests: random request sequences against a real in-process server over loopback.
//!
//! Each case opens a fresh session and sends a random mix of valid requests for every command
//! (random fields) and mutated ones (wrong types, missing fields, NaN-like tokens, huge values,
//! junk lines). Properties:
//!
//! - every line gets exactly one reply, in order, with the line's id (or none when the line has
//!   no readable id), and the reply is schema-valid JSON with finite numbers only;
//! - no reply is `internal`, and no case takes longer than [`CASE_TIMEOUT`];
//! - a refused request leaves the session as it was (`get_state` before and after agree);
//! - after any sequence, `make`, `reset` and a valid `step` still work.
//!
//! `PROPTEST_CASES=500 cargo test -p octopus-server --test request_sequences` runs more cases
//! than the default [`DEFAULT_CASES`].

mod common;

use common::{load_schema, Client, TestServer};
use octopus_server::Config;
use proptest::prelude::*;
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::sync::OnceLock;
use std::time::Duration;
use tokio::runtime::Runtime;

/// Cases per property unless `PROPTEST_CASES` says otherwise (about 10 s in debug together).
const DEFAULT_CASES: u32 = 24;

/// A whole case, every reply included, must finish within this.
const CASE_TIMEOUT: Duration = Duration::from_secs(20);

/// Scenes the valid `make` requests choose from: small ones, plus one over the test server's
/// compartment limit.
const SCENES: &[&str] = &[
    "target",
    "legacy-target",
    "arm-2",
    "arm-5",
    "food",
    "arm-17",
];

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(DEFAULT_CASES)
}

/// One runtime and one server for the whole test binary; every case gets its own connection.
fn server() -> &'static (Runtime, SocketAddr) {
    static SERVER: OnceLock<(Runtime, SocketAddr)> = OnceLock::new();
    SERVER.get_or_init(|| {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("runtime");
        let config = Config {
            max_compartments: 16,
            ..Config::default()
        };
        let server = rt.block_on(TestServer::start(config));
        let addr = server.addr;
        // The server lives as long as the test process.
        std::mem::forget(server);
        (rt, addr)
    })
}

/// A request to send, before it is given an id and written out.
#[derive(Debug, Clone)]
enum Op {
    /// A JSON request with the given `type` and `data`.
    Json { kind: String, data: Option<Value> },
    /// A `step` whose action is built from the current action size.
    Step(ActionKind),
    /// A `set_state` with the last state seen, possibly mutated.
    SetState(StateEdit),
    /// A raw line, sent as it is (no id is added).
    Raw(String),
}

#[derive(Debug, Clone)]
enum ActionKind {
    /// The right length, values in [0, 1].
    Valid(Vec<f64>),
    /// The right length, values in [-1, 2] (refused unless the env clamps).
    Wide(Vec<f64>),
    /// A wrong length.
    Length(usize),
    /// The right length with one element replaced by this JSON text.
    Element(usize, &'static str),
}

#[derive(Debug, Clone)]
enum StateEdit {
    Unchanged,
    /// Replace `ode[i]` with this JSON number text.
    Ode(usize, &'static str),
    /// Drop the last `ode` entry.
    Truncate,
    /// Remove a field.
    Remove(&'static str),
}

/// What a case knows about its session, to build requests that fit it.
#[derive(Default)]
struct Tracker {
    action_len: Option<usize>,
    last_state: Option<Value>,
}

fn number_text() -> impl Strategy<Value = &'static str> {
    prop::sample::select(vec![
        "NaN",
        "Infinity",
        "-Infinity",
        "1e999",
        "-1e999",
        "1e308",
        "-1e308",
        "null",
        "\"0.5\"",
        "true",
        "[]",
        "{}",
        "0",
        "1",
        "-0.0",
        "5e-324",
    ])
}

fn unit_values() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(0.0f64..=1.0, 64)
}

fn json_op(kind: &str, data: Option<Value>) -> Op {
    Op::Json {
        kind: kind.to_string(),
        data,
    }
}

/// Three valid requests for every two mutated ones.
fn op() -> impl Strategy<Value = Op> {
    prop_oneof![3 => valid_op(), 2 => mutated_op()]
}

/// Valid requests for every command, random fields. They may still be refused for the
/// session's state (`no_env`, `no_episode`, `episode_over`, an action of the wrong size).
fn valid_op() -> impl Strategy<Value = Op> {
    let json = json_op;
    let scene = prop::sample::select(SCENES.to_vec());
    prop_oneof![
        (0u64..3, prop::option::of("[a-z/.0-9]{0,12}")).prop_map(move |(p, client)| {
            // Two in three speak protocol 1; the rest ask for 2 (version_mismatch).
            let protocol = if p == 2 { 1 } else { p + 1 };
            let mut data = json!({ "protocol": protocol });
            if let Some(c) = client {
                data["client"] = json!(c);
            }
            json("hello", Some(data))
        }),
        (scene, any::<Option<bool>>(), prop::option::of(5.0f64..15.0)).prop_map(
            move |(scene, clamp, pressure)| {
                let mut data = json!({"scene": scene});
                if let Some(c) = clamp {
                    data["clamp_actions"] = json!(c);
                }
                if let Some(p) = pressure {
                    data["overrides"] = json!({"pressure": p});
                }
                json("make", Some(data))
            }
        ),
        (any::<Option<u64>>(), prop::option::of(-0.5f64..0.5)).prop_map(move |(seed, angle)| {
            let mut data = json!({});
            if let Some(s) = seed {
                data["seed"] = json!(s);
            }
            if let Some(a) = angle {
                data["options"] = json!({"base_angle": a});
            }
            json("reset", Some(data))
        }),
        // Valid steps four times over: they are what moves the simulation.
        unit_values().prop_map(|v| Op::Step(ActionKind::Valid(v))),
        unit_values().prop_map(|v| Op::Step(ActionKind::Valid(v))),
        unit_values().prop_map(|v| Op::Step(ActionKind::Valid(v))),
        unit_values().prop_map(|v| Op::Step(ActionKind::Valid(v))),
        prop::collection::vec(-1.0f64..2.0, 64).prop_map(|v| Op::Step(ActionKind::Wide(v))),
        prop::sample::select(vec!["observe", "get_state", "spec"]).prop_map(move |k| json(k, None)),
        Just(Op::SetState(StateEdit::Unchanged)),
    ]
}

/// Mutated requests: wrong types, missing fields, NaN-like and huge values, junk lines.
fn mutated_op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (0usize..80).prop_map(|n| Op::Step(ActionKind::Length(n))),
        (0usize..64, number_text()).prop_map(|(i, t)| Op::Step(ActionKind::Element(i, t))),
        (0usize..200, number_text()).prop_map(|(i, t)| Op::SetState(StateEdit::Ode(i, t))),
        Just(Op::SetState(StateEdit::Truncate)),
        prop::sample::select(vec!["ode", "activations", "status", "task", "seed"])
            .prop_map(|f| Op::SetState(StateEdit::Remove(f))),
        prop::sample::select(mutated_lines()).prop_map(|l| Op::Raw(l.to_string())),
        number_text().prop_map(|t| Op::Raw(format!(
            r#"{{"type":"reset","data":{{"seed":7,"options":{{"base_angle":{t}}}}}}}"#
        ))),
        number_text().prop_map(|t| Op::Raw(format!(
            r#"{{"type":"make","data":{{"scene":"target","overrides":{{"pressure":{t}}}}}}}"#
        ))),
        "[^\n\r]{0,40}".prop_map(Op::Raw),
        "\\{[\"a-z:,{}\\[\\]0-9 ]{0,40}".prop_map(Op::Raw),
    ]
}

/// Hand-written malformed requests: each names what it gets wrong.
fn mutated_lines() -> Vec<&'static str> {
    vec![
        "",
        "   ",
        "{",
        "[1,2]",
        "\"step\"",
        r#"{"id":{"a":1},"type":"observe"}"#,
        r#"{"id":1}"#,
        r#"{"id":1,"type":5}"#,
        r#"{"id":1,"type":"jump"}"#,
        r#"{"id":1,"type":"observe","data":[]}"#,
        r#"{"id":1,"type":"observe","data":{"x":1}}"#,
        r#"{"id":1,"type":"observe","extra":0}"#,
        r#"{"id":1,"type":"hello"}"#,
        r#"{"id":1,"type":"hello","data":{"protocol":"1"}}"#,
        r#"{"id":1,"type":"hello","data":{"protocol":-1}}"#,
        r#"{"id":1,"type":"hello","data":{"protocol":1e400}}"#,
        r#"{"id":1,"type":"make","data":{"scene":5}}"#,
        r#"{"id":1,"type":"make","data":{"scene":"../food"}}"#,
        r#"{"id":1,"type":"make","data":{"scene":"arm-99999999999999999999999"}}"#,
        r#"{"id":1,"type":"make","data":{"scene":{"name":"x"}}}"#,
        r#"{"id":1,"type":"make","data":{"overrides":{"pressure":"high"}}}"#,
        r#"{"id":1,"type":"make","data":{"overrides":{"nope":1}}}"#,
        r#"{"id":1,"type":"make","data":{"overrides":{"pressure":1e308}}}"#,
        r#"{"id":1,"type":"make","data":{"clamp_actions":"yes"}}"#,
        r#"{"id":1,"type":"reset","data":{"seed":"7"}}"#,
        r#"{"id":1,"type":"reset","data":{"seed":-1}}"#,
        r#"{"id":1,"type":"reset","data":{"seed":1e30}}"#,
        r#"{"id":1,"type":"reset","data":{"seed":18446744073709551616}}"#,
        r#"{"id":1,"type":"reset","data":{"options":{"food_positions":[[1e308,0]]}}}"#,
        r#"{"id":1,"type":"reset","data":{"options":{"target_positions":[[0]]}}}"#,
        r#"{"id":1,"type":"reset","data":{"options":{"wings":2}}}"#,
        r#"{"id":1,"type":"step"}"#,
        r#"{"id":1,"type":"step","data":{"action":"x"}}"#,
        r#"{"id":1,"type":"step","data":{"action":[NaN]}}"#,
        r#"{"id":1,"type":"set_state"}"#,
        r#"{"id":1,"type":"set_state","data":{"state":null}}"#,
        r#"{"id":1,"type":"close","data":{"now":true}}"#,
    ]
}

/// The id the reply to `line` must carry: a string, number or null `id` of a JSON object.
fn expected_id(line: &str) -> Option<Value> {
    match serde_json::from_str::<Value>(line) {
        Ok(Value::Object(obj)) => match obj.get("id") {
            Some(v @ (Value::String(_) | Value::Number(_) | Value::Null)) => Some(v.clone()),
            _ => None,
        },
        _ => None,
    }
}

/// Whether `line` is a `close` request. Junk lines can be one by chance; a close ends the
/// session mid-sequence, so the sequences skip such lines.
fn is_close(line: &str) -> bool {
    matches!(
        serde_json::from_str::<Value>(line),
        Ok(Value::Object(obj)) if obj.get("type").and_then(Value::as_str) == Some("close")
    )
}

/// The `i`-th line's id: numbers, strings, null and no id at all, in turn.
fn id_for(i: usize) -> Option<Value> {
    match i % 4 {
        0 => Some(json!(i)),
        1 => Some(json!(format!("r-{i}"))),
        2 => Some(Value::Null),
        _ => None,
    }
}

/// Writes `op` as one line (no `\n`) for the session `tracker` describes.
fn render(op: &Op, i: usize, tracker: &Tracker) -> String {
    let with_id = |mut req: Value| {
        if let Some(id) = id_for(i) {
            req["id"] = id;
        }
        req.to_string()
    };
    let len = tracker.action_len.unwrap_or(3);
    match op {
        Op::Json { kind, data } => {
            let mut req = json!({"type": kind});
            if let Some(d) = data {
                req["data"] = d.clone();
            }
            with_id(req)
        }
        Op::Step(kind) => {
            let action = match kind {
                ActionKind::Valid(v) | ActionKind::Wide(v) => {
                    json!(v.iter().cycle().take(len).collect::<Vec<_>>()).to_string()
                }
                ActionKind::Length(n) => json!(vec![0.5; *n]).to_string(),
                ActionKind::Element(at, text) => {
                    let mut items = vec!["0.5".to_string(); len];
                    items[at % len] = text.to_string();
                    format!("[{}]", items.join(","))
                }
            };
            // Built as text so that invalid JSON numbers reach the server as they are.
            let id = id_for(i).map_or(String::new(), |id| format!(r#""id":{id},"#));
            format!(r#"{{{id}"type":"step","data":{{"action":{action}}}}}"#)
        }
        Op::SetState(edit) => {
            let mut state = tracker.last_state.clone().unwrap_or_else(|| json!({}));
            match edit {
                StateEdit::Unchanged => {}
                StateEdit::Ode(at, text) => {
                    if let Some(ode) = state["ode"].as_array_mut().filter(|a| !a.is_empty()) {
                        let k = at % ode.len();
                        ode[k] = json!("__X__");
                        let req = with_id(json!({"type": "set_state", "data": {"state": state}}));
                        return req.replace("\"__X__\"", text);
                    }
                }
                StateEdit::Truncate => {
                    if let Some(ode) = state["ode"].as_array_mut() {
                        ode.pop();
                    }
                }
                StateEdit::Remove(field) => {
                    if let Some(obj) = state.as_object_mut() {
                        obj.remove(*field);
                    }
                }
            }
            with_id(json!({"type": "set_state", "data": {"state": state}}))
        }
        Op::Raw(line) => line.clone(),
    }
}

/// Checks one reply against the wire rules and the line it answers; returns it parsed.
fn check_reply(line: &str, reply: &str, schema: &jsonschema::Validator) -> Value {
    let v: Value = serde_json::from_str(reply)
        .unwrap_or_else(|e| panic!("reply to {line:?} is not JSON ({e}): {reply}"));
    assert_finite(&v, reply);
    let errors: Vec<String> = schema.iter_errors(&v).map(|e| e.to_string()).collect();
    assert!(
        errors.is_empty(),
        "reply to {line:?} violates the schema: {errors:?}\n{reply}"
    );
    assert_eq!(
        v.get("id"),
        expected_id(line.strip_suffix('\r').unwrap_or(line)).as_ref(),
        "reply to {line:?} has the wrong id: {reply}"
    );
    assert_ne!(v["error"]["code"], "internal", "reply to {line:?}: {reply}");
    v
}

fn assert_finite(v: &Value, reply: &str) {
    match v {
        Value::Number(n) => assert!(
            n.as_f64().is_some_and(f64::is_finite),
            "non-finite {n} in {reply}"
        ),
        Value::Array(a) => a.iter().for_each(|x| assert_finite(x, reply)),
        Value::Object(o) => o.values().for_each(|x| assert_finite(x, reply)),
        _ => {}
    }
}

/// Updates what the tracker knows from a success reply.
fn learn(tracker: &mut Tracker, reply: &Value) {
    match reply["type"].as_str() {
        Some("make") | Some("spec") => {
            tracker.action_len = Some(common::action_len(&reply["data"]["spec"]));
        }
        Some("get_state") => tracker.last_state = Some(reply["data"]["state"].clone()),
        _ => {}
    }
}

/// `get_state`'s reply as the session's fingerprint (a `no_env` error when there is none).
async fn fingerprint(client: &mut Client) -> Value {
    let mut v = client.request(json!({"type": "get_state"})).await;
    if let Some(obj) = v.as_object_mut() {
        obj.remove("id");
    }
    v
}

/// After anything, a fresh `make`, `reset` and valid `step` must succeed.
async fn still_works(client: &mut Client) {
    let made = client
        .request(json!({"id": "m", "type": "make", "data": {"scene": "target"}}))
        .await;
    let spec = &common::ok_data(&made, "make")["spec"];
    let n = common::action_len(spec);
    let reset = client
        .request(json!({"id": "r", "type": "reset", "data": {"seed": 1}}))
        .await;
    common::ok_data(&reset, "reset");
    let step = client
        .request(json!({"id": "s", "type": "step", "data": {"action": vec![0.5; n]}}))
        .await;
    let data = common::ok_data(&step, "step");
    assert_eq!(step["id"], "s");
    assert!(
        data["reward"].as_f64().is_some_and(f64::is_finite),
        "{step}"
    );
}

/// Sends the sequence one request at a time, checking each reply and, after every refusal,
/// that the session's state did not move.
async fn sequential(setup: Option<(&'static str, u64)>, mut ops: Vec<Op>) {
    let schema = load_schema("reply.schema.json");
    let mut client = Client::connect(server().1).await;
    let mut tracker = Tracker::default();
    // Most cases start with an episode running, so that the requests reach the simulation.
    if let Some((scene, seed)) = setup {
        let make = json_op("make", Some(json!({ "scene": scene })));
        let reset = json_op("reset", Some(json!({ "seed": seed })));
        ops.splice(0..0, [make, reset]);
    }
    for (i, op) in ops.iter().enumerate() {
        let line = render(op, i, &tracker);
        if is_close(&line) {
            continue;
        }
        let before = fingerprint(&mut client).await;
        client.send_line(&line).await;
        let reply = client.recv_line().await.expect("a reply before close");
        let v = check_reply(&line, &reply, &schema);
        if v.get("error").is_some() {
            let after = fingerprint(&mut client).await;
            assert_eq!(
                before, after,
                "refused {line:?} changed the session ({reply})"
            );
        } else {
            learn(&mut tracker, &v);
        }
    }
    still_works(&mut client).await;
}

/// Sends the whole sequence in one burst, cut into random chunks, then reads exactly one reply
/// per line, in order (the server pipelines). A final `close` must be answered and end the
/// stream.
async fn pipelined(setup: Option<u64>, mut ops: Vec<Op>, cuts: Vec<usize>) {
    let schema = load_schema("reply.schema.json");
    let mut client = Client::connect(server().1).await;
    // The burst cannot react to replies: most cases start on `target`, whose action size is
    // the guess below; after another `make` the wrong sizes are just more bad_action lines.
    if let Some(seed) = setup {
        let make = json_op("make", Some(json!({ "scene": "target" })));
        let reset = json_op("reset", Some(json!({ "seed": seed })));
        ops.splice(0..0, [make, reset]);
    }
    let tracker = Tracker {
        action_len: Some(30),
        last_state: None,
    };
    let mut lines: Vec<String> = ops
        .iter()
        .enumerate()
        .map(|(i, op)| render(op, i, &tracker))
        .filter(|line| !is_close(line))
        .collect();
    lines.push(r#"{"id":"end","type":"close"}"#.to_string());
    let bytes: Vec<u8> = lines
        .iter()
        .flat_map(|l| format!("{l}\n").into_bytes())
        .collect();
    let mut at = 0;
    for cut in cuts {
        let end = (at + cut).min(bytes.len());
        client.send_raw(&bytes[at..end]).await;
        at = end;
    }
    client.send_raw(&bytes[at..]).await;
    for line in &lines {
        let reply = client
            .recv_line()
            .await
            .unwrap_or_else(|| panic!("connection closed before the reply to {line:?}"));
        check_reply(line, &reply, &schema);
    }
    client.expect_closed().await;
}

fn run(case: impl std::future::Future<Output = ()>) {
    let (rt, _) = server();
    rt.block_on(async {
        tokio::time::timeout(CASE_TIMEOUT, case)
            .await
            .expect("case exceeded CASE_TIMEOUT: a request hung");
    });
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn refused_requests_change_nothing(
        setup in prop::option::weighted(0.8, (prop::sample::select(SCENES.to_vec()), any::<u64>())),
        ops in prop::collection::vec(op(), 1..16),
    ) {
        run(sequential(setup, ops));
    }

    #[test]
    fn every_pipelined_line_gets_one_reply_in_order(
        setup in prop::option::weighted(0.8, any::<u64>()),
        ops in prop::collection::vec(op(), 1..24),
        cuts in prop::collection::vec(1usize..400, 0..8),
    ) {
        run(pipelined(setup, ops, cuts));
    }
}
