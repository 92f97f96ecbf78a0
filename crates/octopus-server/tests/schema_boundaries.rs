//! The request schema and the server agree on the boundary cases of
//! `protocol/schema/request-boundaries.json`: every case the schema accepts,
//! the server accepts the shape of (no `bad_request`, no `unknown_command`),
//! and every case the schema refuses, the server refuses with one of those.
//! Each case is sent verbatim on a fresh connection, so that no earlier case
//! changes what a later one means.

mod common;

use common::{load_schema, TestServer};
use serde::Deserialize;
use serde_json::value::RawValue;
use serde_json::Value;

#[derive(Deserialize)]
struct Case {
    why: String,
    valid: bool,
    request: Box<RawValue>,
}

#[derive(Deserialize)]
struct Cases {
    cases: Vec<Case>,
}

fn cases() -> Vec<Case> {
    let path = common::protocol_dir().join("schema/request-boundaries.json");
    let text = std::fs::read_to_string(&path).expect("boundary cases");
    serde_json::from_str::<Cases>(&text)
        .expect("cases parse")
        .cases
}

#[test]
fn the_schema_gives_each_case_its_verdict() {
    let schema = load_schema("request.schema.json");
    let mut wrong = Vec::new();
    for case in cases() {
        let v: Value = serde_json::from_str(case.request.get()).expect("request is JSON");
        if schema.is_valid(&v) != case.valid {
            wrong.push(format!(
                "{}: {} (expected valid = {})",
                case.why, case.request, case.valid
            ));
        }
    }
    assert!(wrong.is_empty(), "the schema disagrees: {wrong:#?}");
}

#[tokio::test]
async fn the_server_gives_each_case_the_same_verdict() {
    let server = TestServer::default().await;
    let mut wrong = Vec::new();
    for case in cases() {
        let mut c = server.connect().await;
        c.send_line(case.request.get()).await;
        let reply = c.recv().await;
        let code = reply["error"]["code"].as_str().unwrap_or("");
        let accepted = !matches!(code, "bad_request" | "unknown_command" | "bad_json");
        if accepted != case.valid {
            wrong.push(format!("{}: {} -> {reply}", case.why, case.request));
        }
    }
    server.shutdown().await;
    assert!(wrong.is_empty(), "the server disagrees: {wrong:#?}");
}
