//! Envelope parsing, numbers and reply lines, end to end.

use super::*;
use octopus_sim::ResetOptions;
use serde_json::Value;

fn parse_err(line: &str) -> RequestError {
    match Request::parse(line) {
        Ok(r) => panic!("expected an error for {line:?}, got {r:?}"),
        Err(e) => e,
    }
}

#[test]
fn envelope_errors_have_the_right_codes() {
    assert_eq!(parse_err("").error.code, ErrorCode::BadJson);
    assert_eq!(parse_err("   ").error.code, ErrorCode::BadJson);
    assert_eq!(parse_err("{").error.code, ErrorCode::BadJson);
    assert_eq!(parse_err("NaN").error.code, ErrorCode::BadJson);
    assert_eq!(parse_err("[1]").error.code, ErrorCode::BadRequest);
    assert_eq!(
        parse_err(r#"{"id":true,"type":"hello"}"#).error.code,
        ErrorCode::BadRequest
    );
    let e = parse_err(r#"{"id":3,"type":"hello","extra":1}"#);
    assert_eq!(e.error.code, ErrorCode::BadRequest);
    assert_eq!(e.id, Id::new(Value::from(3)));
    assert_eq!(parse_err(r#"{"id":3}"#).error.code, ErrorCode::BadRequest);
    assert_eq!(parse_err(r#"{"type":7}"#).error.code, ErrorCode::BadRequest);
    assert_eq!(
        parse_err(r#"{"type":"jump"}"#).error.code,
        ErrorCode::UnknownCommand
    );
    assert_eq!(
        parse_err(r#"{"type":"observe","data":[]}"#).error.code,
        ErrorCode::BadRequest
    );
    assert_eq!(
        parse_err(r#"{"type":"observe","data":{"x":1}}"#).error.code,
        ErrorCode::BadRequest
    );
}

#[test]
fn string_ids_are_capped() {
    let at = "i".repeat(MAX_ID_BYTES);
    let ok = Request::parse(&format!(r#"{{"id":"{at}","type":"observe"}}"#));
    assert_eq!(ok.map(|r| r.id), Ok(Id::new(Value::from(at))));
    let over = "i".repeat(MAX_ID_BYTES + 1);
    let e = parse_err(&format!(r#"{{"id":"{over}","type":"observe"}}"#));
    assert_eq!(e.error.code, ErrorCode::TooLarge);
    assert_eq!(e.id, None, "an id over the cap is not echoed");
}

#[test]
fn seeds_are_checked() {
    for bad in [
        "-1",
        "1.5",
        "-1.0",
        "1e-3",
        "18446744073709551616",
        "1.8446744073709552e19",
        "\"7\"",
        "true",
    ] {
        let e = parse_err(&format!(r#"{{"type":"reset","data":{{"seed":{bad}}}}}"#));
        assert_eq!(e.error.code, ErrorCode::BadRequest, "{bad}");
        assert!(
            e.error.message.contains("seed must be an integer"),
            "{}",
            e.error.message
        );
    }
    let ok = Request::parse(r#"{"type":"reset","data":{"seed":18446744073709551615}}"#);
    assert!(ok.is_ok());
    // Integral values however written, as JSON Schema reads them.
    for (text, seed) in [
        ("1.0", 1),
        ("1e3", 1000),
        ("-0.0", 0),
        ("1e19", 10u64.pow(19)),
    ] {
        match Request::parse(&format!(r#"{{"type":"reset","data":{{"seed":{text}}}}}"#)) {
            Ok(Request {
                command: Command::Reset(r),
                ..
            }) => assert_eq!(r.seed, Some(Seed(seed)), "{text}"),
            other => panic!("{text}: {other:?}"),
        }
    }
    // null is the same as omitted.
    match Request::parse(r#"{"type":"reset","data":{"seed":null}}"#) {
        Ok(Request {
            command: Command::Reset(r),
            ..
        }) => assert!(r.seed.is_none()),
        other => panic!("{other:?}"),
    }
}

#[test]
fn null_members_mean_omitted() {
    match Request::parse(r#"{"type":"reset","data":{"seeds":null,"seed":3,"options":null}}"#) {
        Ok(Request {
            command: Command::Reset(r),
            ..
        }) => assert_eq!((r.seed, r.options.is_none()), (Some(Seed(3)), true)),
        other => panic!("{other:?}"),
    }
    let e = parse_err(r#"{"type":"step","data":{"action":null}}"#);
    assert_eq!(e.error.code, ErrorCode::BadRequest);
    assert!(
        e.error.message.contains("missing field `action`"),
        "{}",
        e.error.message
    );
    let e = parse_err(r#"{"type":"make","data":{"overrides":{"pressure":null}}}"#);
    assert_eq!(e.error.code, ErrorCode::BadRequest, "null inside overrides");
}

#[test]
fn integers_are_integral_values() {
    for (text, ok) in [
        ("1", true),
        ("1.0", true),
        ("1e0", true),
        ("1.5", false),
        ("-1", false),
    ] {
        let line = format!(r#"{{"type":"hello","data":{{"protocol":{text}}}}}"#);
        assert_eq!(Request::parse(&line).is_ok(), ok, "protocol {text}");
        let line = format!(r#"{{"type":"make","data":{{"count":{text}}}}}"#);
        assert_eq!(Request::parse(&line).is_ok(), ok, "count {text}");
    }
}

#[test]
fn states_carry_their_seed_as_a_string() {
    let mut env = octopus_sim::Env::new(octopus_sim::Scene::builtin("arm-1").unwrap()).unwrap();
    let big = (1u64 << 53) + 1;
    env.reset(Some(big), &ResetOptions::default()).unwrap();
    let line = Reply::ok(None, ReplyBody::GetState(StateReply { state: env.state() })).to_line();
    let v: Value = serde_json::from_slice(&line).unwrap();
    assert_eq!(v["data"]["state"]["seed"], Value::from(big.to_string()));
    // What get_state wrote is what set_state reads, and an integer seed still works.
    for seed in [v["data"]["state"]["seed"].clone(), Value::from(big)] {
        let mut state = v["data"]["state"].clone();
        state["seed"] = seed;
        let line = serde_json::json!({"type": "set_state", "data": {"state": state}});
        match Request::parse(&line.to_string()) {
            Ok(Request {
                command: Command::SetState(r),
                ..
            }) => assert_eq!(r.state, env.state()),
            other => panic!("{other:?}"),
        }
    }
    let mut state = v["data"]["state"].clone();
    state["seed"] = Value::from("12x");
    let line = serde_json::json!({"type": "set_state", "data": {"state": state}});
    assert!(parse_err(&line.to_string())
        .error
        .message
        .contains("state.seed"));
}

#[test]
fn non_finite_floats_are_written_as_null() {
    let line = Reply::ok(
        None,
        ReplyBody::Observe(ObserveReply {
            observation: vec![1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY].into(),
        }),
    )
    .to_line();
    assert_eq!(
        String::from_utf8_lossy(&line),
        r#"{"type":"observe","data":{"observation":[1.0,null,null,null]}}"#
    );
}

#[test]
fn error_reply_shape() {
    let line = Reply::error(
        Id::new(Value::from("a")),
        ProtoError::new(ErrorCode::NoEnv, "m"),
    )
    .to_line();
    assert_eq!(
        String::from_utf8_lossy(&line),
        r#"{"id":"a","error":{"code":"no_env","message":"m"}}"#
    );
}
