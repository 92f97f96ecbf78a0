//! Protocol behaviour over real TCP: every error code, framing, ids,
//! pipelining, limits, timeouts and shutdown.

mod common;

use common::{err_code, half_action, make, ok_data, Client, TestServer};
use octopus_server::limits::MAX_LINE_BYTES;
use octopus_server::Config;
use serde_json::{json, Value};
use std::time::Duration;

/// A request that always succeeds, to prove the session survived an error.
async fn assert_alive(c: &mut Client) {
    let r = c
        .request(json!({"id": "alive", "type": "hello", "data": {"protocol": 1}}))
        .await;
    assert_eq!(r["id"], "alive");
    ok_data(&r, "hello");
}

#[tokio::test]
async fn hello_describes_the_server() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let r = c
        .request(json!({"id": 1, "type": "hello", "data": {"protocol": 1, "client": "t"}}))
        .await;
    let d = ok_data(&r, "hello");
    assert_eq!(r["id"], 1);
    assert_eq!(d["server"], "octopus-arm");
    assert_eq!(d["protocol"], 1);
    assert_eq!(d["default_scene"], "food");
    assert_eq!(d["scenes"], json!(octopus_sim::BUILTIN_SCENES));
    assert_eq!(d["limits"]["max_line_bytes"], MAX_LINE_BYTES);
    assert_eq!(d["limits"]["max_connections"], 64);
    assert_eq!(d["limits"]["idle_timeout_s"], 300);
    assert_eq!(d["limits"]["max_compartments"], 1000);
    assert_eq!(d["limits"]["max_food"], 100);
    assert_eq!(d["limits"]["max_targets"], 100);
    assert!(d["session"].as_u64().is_some());
    server.shutdown().await;
}

#[tokio::test]
async fn envelope_errors_keep_the_session() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;

    for line in [
        "{",
        "",
        "   ",
        "NaN",
        "{\"type\":\"step\",\"data\":{\"action\":[NaN]}}",
        "[1e400]",
    ] {
        c.send_line(line).await;
        let r = c.recv().await;
        err_code(&r, "bad_json");
        assert!(r.get("id").is_none());
        assert_alive(&mut c).await;
    }

    let cases = [
        (json!([1, 2]), "bad_request", None),
        (json!("hello"), "bad_request", None),
        (json!({"id": true, "type": "hello"}), "bad_request", None),
        (
            json!({"id": 4, "type": "hello", "data": {"protocol": 1}, "extra": 1}),
            "bad_request",
            Some(json!(4)),
        ),
        (json!({"id": 5}), "bad_request", Some(json!(5))),
        (json!({"id": 6, "type": 3}), "bad_request", Some(json!(6))),
        (
            json!({"id": 7, "type": "observe", "data": [1]}),
            "bad_request",
            Some(json!(7)),
        ),
        (
            json!({"id": 8, "type": "observe", "data": {"x": 1}}),
            "bad_request",
            Some(json!(8)),
        ),
        (
            json!({"id": 9, "type": "hello", "data": {}}),
            "bad_request",
            Some(json!(9)),
        ),
        (
            json!({"id": 10, "type": "hello", "data": {"protocol": "1"}}),
            "bad_request",
            Some(json!(10)),
        ),
        (
            json!({"id": 11, "type": "fly"}),
            "unknown_command",
            Some(json!(11)),
        ),
        (
            json!({"id": 12, "type": "hello", "data": {"protocol": 2}}),
            "version_mismatch",
            Some(json!(12)),
        ),
    ];
    for (req, code, id) in cases {
        let r = c.request(req.clone()).await;
        let msg = err_code(&r, code);
        assert_eq!(r.get("id").cloned(), id, "id echo for {req}");
        if code == "version_mismatch" {
            assert!(msg.contains('2') && msg.contains('1'), "{msg}");
        }
        if code == "unknown_command" {
            assert!(msg.contains("fly") && msg.contains("step"), "{msg}");
        }
        assert_alive(&mut c).await;
    }
    server.shutdown().await;
}

#[tokio::test]
async fn env_errors_keep_the_session_exactly() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;

    // no_env for every command that needs an environment.
    for ty in ["reset", "observe", "get_state", "spec"] {
        let r = c.request(json!({"id": ty, "type": ty})).await;
        err_code(&r, "no_env");
        assert_eq!(r["id"], ty);
    }
    err_code(
        &c.request(json!({"type": "step", "data": {"action": [0.5]}}))
            .await,
        "no_env",
    );
    assert_alive(&mut c).await;

    // make errors.
    err_code(
        &c.request(json!({"type": "make", "data": {"scene": "nope"}}))
            .await,
        "unknown_scene",
    );
    for bad in ["../food", "food/x", "a\\b", ".."] {
        let r = c
            .request(json!({"type": "make", "data": {"scene": bad}}))
            .await;
        assert!(err_code(&r, "unknown_scene").contains("path"), "{r}");
    }
    for bad in ["arm-0", "arm-", "arm-x", "arm--3", "Food"] {
        let r = c
            .request(json!({"type": "make", "data": {"scene": bad}}))
            .await;
        err_code(&r, "unknown_scene");
    }
    let r = c
        .request(json!({"type": "make", "data": {"scene": "arm-1001"}}))
        .await;
    assert!(err_code(&r, "too_large").contains("1000"), "{r}");
    let r = c
        .request(json!({"type": "make", "data": {"scene": "arm-99999999999999999999999"}}))
        .await;
    err_code(&r, "too_large");
    err_code(
        &c.request(json!({"type": "make", "data": {"scene": {"bogus": 1}}}))
            .await,
        "invalid_scene",
    );
    err_code(
        &c.request(json!({"type": "make", "data": {"overrides": {"no_such_constant_xyz": 1.0}}}))
            .await,
        "invalid_scene",
    );
    err_code(
        &c.request(json!({"type": "make", "data": {"overrides": {"pressure": "high"}}}))
            .await,
        "bad_request",
    );
    err_code(
        &c.request(json!({"type": "make", "data": {"scene": 3}}))
            .await,
        "bad_request",
    );
    err_code(
        &c.request(json!({"type": "make", "data": {"clamp_actions": 1}}))
            .await,
        "bad_request",
    );
    // Still no environment after all those failures.
    err_code(&c.request(json!({"type": "observe"})).await, "no_env");

    // A generated arm works, then replace it with the default scene.
    let spec = make(&mut c, json!({"scene": "arm-5"})).await;
    assert_eq!(common::action_len(&spec), 15);
    let spec = make(&mut c, json!({})).await;
    assert_eq!(spec["scene"], "food");
    let action = half_action(&spec);
    let n = action.as_array().map(Vec::len).unwrap_or(0);
    assert!(n > 0);

    // The initial observation is available before reset.
    let obs0 =
        ok_data(&c.request(json!({"type": "observe"})).await, "observe")["observation"].clone();

    let r = c
        .request(json!({"type": "step", "data": {"action": action}}))
        .await;
    err_code(&r, "no_episode");

    // A failed make leaves the environment as it was.
    err_code(
        &c.request(json!({"type": "make", "data": {"scene": "nope"}}))
            .await,
        "unknown_scene",
    );
    let r = c.request(json!({"type": "observe"})).await;
    assert_eq!(ok_data(&r, "observe")["observation"], obs0);

    // An integral value is an integer however it is written (PROTOCOL.md 3.4),
    // so `1.0` and `1e3` are seeds; a fraction, a sign or 2^64 are not.
    for seed in [
        json!(-1),
        json!(1.5),
        json!("7"),
        json!(18446744073709551616.0),
    ] {
        let r = c
            .request(json!({"type": "reset", "data": {"seed": seed}}))
            .await;
        assert!(err_code(&r, "bad_request").contains("seed"), "{r}");
    }
    err_code(
        &c.request(json!({"type": "reset", "data": {"options": {"nope": 1}}}))
            .await,
        "bad_request",
    );
    err_code(
        &c.request(json!({"type": "reset", "data": {"bogus": 1}}))
            .await,
        "bad_request",
    );

    for (written, seed) in [(json!(1.0), 1), (json!(1e3), 1000)] {
        let r = c
            .request(json!({"type": "reset", "data": {"seed": written}}))
            .await;
        assert_eq!(ok_data(&r, "reset")["info"]["seed"], seed, "{written}");
    }
    let r = c
        .request(json!({"type": "reset", "data": {"seed": 18446744073709551615u64}}))
        .await;
    assert_eq!(
        ok_data(&r, "reset")["info"]["seed"],
        json!(18446744073709551615u64)
    );
    let r = c
        .request(json!({"type": "reset", "data": {"seed": 7}}))
        .await;
    let d = ok_data(&r, "reset");
    assert_eq!(d["info"]["seed"], 7);
    let obs = d["observation"].clone();

    // bad_action: length, null, non-number, range; none of them moves the arm.
    let r = c
        .request(json!({"type": "step", "data": {"action": [0.5]}}))
        .await;
    assert_eq!(
        err_code(&r, "bad_action"),
        format!("action has 1 values, expected {n}")
    );
    let with = |i: usize, v: Value| {
        let mut a = vec![json!(0.5); n];
        a[i] = v;
        Value::from(a)
    };
    for bad in [
        with(0, Value::Null),
        with(n - 1, json!("x")),
        with(1, json!(1.5)),
        with(0, json!(-0.1)),
    ] {
        let r = c
            .request(json!({"type": "step", "data": {"action": bad}}))
            .await;
        err_code(&r, "bad_action");
    }
    err_code(
        &c.request(json!({"type": "step", "data": {}})).await,
        "bad_request",
    );
    err_code(
        &c.request(json!({"type": "step", "data": {"action": 0.5}}))
            .await,
        "bad_request",
    );
    let r = c.request(json!({"type": "observe"})).await;
    assert_eq!(
        ok_data(&r, "observe")["observation"],
        obs,
        "a refused step changed the state"
    );

    let r = c
        .request(json!({"type": "step", "data": {"action": action}}))
        .await;
    let d = ok_data(&r, "step");
    assert!(d["reward"].is_number() || d["reward"].is_null());
    assert_eq!(d["info"]["elapsed_steps"], 1);

    // set_state errors.
    err_code(
        &c.request(json!({"type": "set_state", "data": {"state": {"bogus": 1}}}))
            .await,
        "bad_request",
    );
    err_code(
        &c.request(json!({"type": "set_state", "data": {}})).await,
        "bad_request",
    );
    assert_alive(&mut c).await;
    server.shutdown().await;
}

#[tokio::test]
async fn clamp_actions_clamps_finite_values_only() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let spec = make(&mut c, json!({"scene": "food", "clamp_actions": true})).await;
    let n = common::action_len(&spec);
    ok_data(
        &c.request(json!({"type": "reset", "data": {"seed": 1}}))
            .await,
        "reset",
    );
    let mut a = vec![json!(7.0); n];
    a[0] = json!(-3);
    ok_data(
        &c.request(json!({"type": "step", "data": {"action": a}}))
            .await,
        "step",
    );
    let mut a = vec![json!(0.5); n];
    a[2] = Value::Null;
    err_code(
        &c.request(json!({"type": "step", "data": {"action": a}}))
            .await,
        "bad_action",
    );
    // A new make without clamp_actions turns clamping off again.
    make(&mut c, json!({"scene": "food"})).await;
    ok_data(&c.request(json!({"type": "reset"})).await, "reset");
    err_code(
        &c.request(json!({"type": "step", "data": {"action": vec![7.0; n]}}))
            .await,
        "bad_action",
    );
    server.shutdown().await;
}

#[tokio::test]
async fn episode_over_after_the_end() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let spec = make(&mut c, json!({"scene": "food"})).await;
    let limit = spec["time_limit"].as_u64().expect("time_limit");
    assert!(
        limit <= 100_000,
        "time limit {limit} too long for this test"
    );
    ok_data(
        &c.request(json!({"type": "reset", "data": {"seed": 3}}))
            .await,
        "reset",
    );
    let step = json!({"type": "step", "data": {"action": common::half_action(&spec)}}).to_string();
    let mut ended = false;
    // Pipeline in batches to keep the test quick.
    let mut sent = 0;
    while !ended && sent < limit {
        let batch = 50.min(limit - sent);
        let mut buf = String::new();
        for _ in 0..batch {
            buf.push_str(&step);
            buf.push('\n');
        }
        c.send_raw(buf.as_bytes()).await;
        sent += batch;
        for _ in 0..batch {
            let r = c.recv().await;
            if ended {
                err_code(&r, "episode_over");
                continue;
            }
            let d = ok_data(&r, "step");
            if d["terminated"] == true || d["truncated"] == true {
                assert!(d["info"]["reason"].is_string(), "{d}");
                ended = true;
            }
        }
    }
    assert!(ended, "episode did not end within time_limit = {limit}");
    let r = c
        .request(
            json!({"id": "late", "type": "step", "data": {"action": common::half_action(&spec)}}),
        )
        .await;
    assert!(err_code(&r, "episode_over").contains("reset"));
    assert_eq!(r["id"], "late");
    ok_data(&c.request(json!({"type": "reset"})).await, "reset");
    ok_data(
        &c.request(json!({"type": "step", "data": {"action": common::half_action(&spec)}}))
            .await,
        "step",
    );
    server.shutdown().await;
}

#[tokio::test]
async fn scene_limits_are_too_large_but_recoverable() {
    let config = Config {
        max_compartments: 1,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let r = c
        .request(json!({"type": "make", "data": {"scene": "food"}}))
        .await;
    assert!(err_code(&r, "too_large").contains("compartments"));
    assert_alive(&mut c).await;
    server.shutdown().await;

    let config = Config {
        max_food: 0,
        max_targets: 0,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let r = c
        .request(json!({"type": "make", "data": {"scene": "food"}}))
        .await;
    assert!(err_code(&r, "too_large").contains("food"));
    let r = c
        .request(json!({"type": "make", "data": {"scene": "target"}}))
        .await;
    assert!(err_code(&r, "too_large").contains("target"));
    assert_alive(&mut c).await;
    server.shutdown().await;
}

#[tokio::test]
async fn state_round_trips() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let spec = make(&mut c, json!({})).await;
    ok_data(
        &c.request(json!({"type": "reset", "data": {"seed": 11}}))
            .await,
        "reset",
    );
    let state =
        ok_data(&c.request(json!({"type": "get_state"})).await, "get_state")["state"].clone();
    assert!(state.is_object());
    let obs =
        ok_data(&c.request(json!({"type": "observe"})).await, "observe")["observation"].clone();
    let step = json!({"type": "step", "data": {"action": half_action(&spec)}});
    let after1 = ok_data(&c.request(step.clone()).await, "step")["observation"].clone();
    let r = c
        .request(json!({"type": "set_state", "data": {"state": state}}))
        .await;
    assert_eq!(ok_data(&r, "set_state"), &json!({}));
    let r = c.request(json!({"type": "observe"})).await;
    assert_eq!(ok_data(&r, "observe")["observation"], obs);
    let again = ok_data(&c.request(step).await, "step")["observation"].clone();
    assert_eq!(
        after1, again,
        "stepping from a restored state is deterministic"
    );
    let r = c.request(json!({"type": "spec"})).await;
    assert_eq!(ok_data(&r, "spec")["spec"], spec);
    server.shutdown().await;
}

#[tokio::test]
async fn ids_are_echoed_verbatim() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    for id in [
        json!("abc"),
        json!(0),
        json!(-5),
        json!(2.5),
        json!(null),
        json!(u64::MAX),
        json!(""),
    ] {
        let r = c
            .request(json!({"id": id, "type": "hello", "data": {"protocol": 1}}))
            .await;
        assert_eq!(r.get("id"), Some(&id), "{r}");
        let r = c.request(json!({"id": id, "type": "nope"})).await;
        assert_eq!(r.get("id"), Some(&id), "{r}");
    }
    let r = c
        .request(json!({"type": "hello", "data": {"protocol": 1}}))
        .await;
    assert!(r.get("id").is_none(), "no id in, no id out: {r}");
    server.shutdown().await;
}

#[tokio::test]
async fn crlf_and_pipelining() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    c.send_raw(b"{\"id\":1,\"type\":\"hello\",\"data\":{\"protocol\":1}}\r\n")
        .await;
    assert_eq!(c.recv().await["id"], 1);
    // Two requests (and a partial third) in one write, replies in order.
    c.send_raw(b"{\"id\":2,\"type\":\"make\"}\n{\"id\":3,\"type\":\"observe\"}\r\n{\"id\":4,\"ty")
        .await;
    let r2 = c.recv().await;
    let r3 = c.recv().await;
    assert_eq!((r2["id"].clone(), r3["id"].clone()), (json!(2), json!(3)));
    ok_data(&r2, "make");
    ok_data(&r3, "observe");
    c.send_raw(b"pe\":\"spec\"}\n").await;
    let r4 = c.recv().await;
    assert_eq!(r4["id"], 4);
    ok_data(&r4, "spec");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pipelined_reply_does_not_wait_for_a_long_request_after_it() {
    // Replies to a pipeline are held back while the next request is already there, so
    // that they go out together; the one before a long request must still go out at once.
    let config = Config {
        max_step_time: Duration::from_secs(600),
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    // Seconds to tens of seconds of CPU for one action, whatever the host.
    let mut scene: Value = serde_json::from_str(
        &octopus_sim::Scene::builtin("arm-1000")
            .unwrap()
            .to_json_string(),
    )
    .unwrap();
    scene["integrator"]["steps_per_action"] = json!(octopus_server::limits::MAX_STEPS_PER_ACTION);
    let spec = make(&mut c, json!({"scene": scene})).await;
    ok_data(&c.request(json!({"id": 1, "type": "reset"})).await, "reset");
    // A short reply first: a reply longer than the writer's buffer goes out on its own.
    let hello = json!({"id": 2, "type": "hello", "data": {"protocol": 1}});
    let step = json!({"id": 3, "type": "step", "data": {"action": half_action(&spec)}});
    c.send_raw(format!("{hello}\n{step}\n").as_bytes()).await;
    let first = c.recv().await;
    assert_eq!(first["id"], 2);
    ok_data(&first, "hello");
    // The step's reply is seconds of CPU away (5 s on the 2-core guest); held back with
    // it, the hello's reply would have come in the same write. A loaded machine only
    // delays the step further, so the 300 ms wait cannot fail the test for load.
    let second = tokio::time::timeout(Duration::from_millis(300), c.recv_line()).await;
    if let Ok(line) = second {
        let start: String = line.unwrap_or_default().chars().take(80).collect();
        panic!("the step's reply came with the hello's: {start}...");
    }
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn close_replies_then_closes() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    // The hello after close must not be executed.
    c.send_raw(
        b"{\"id\":1,\"type\":\"close\"}\n{\"id\":2,\"type\":\"hello\",\"data\":{\"protocol\":1}}\n",
    )
    .await;
    let r = c.recv().await;
    assert_eq!(r, json!({"id": 1, "type": "close", "data": {}}));
    c.expect_closed().await;
    server.shutdown().await;
}

#[tokio::test]
async fn oversized_line_is_too_large_and_closes() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    // Exactly the limit is fine (it is just bad JSON here).
    let mut line = vec![b' '; MAX_LINE_BYTES];
    line[0] = b'x';
    line.push(b'\n');
    c.send_raw(&line).await;
    err_code(&c.recv().await, "bad_json");
    assert_alive(&mut c).await;
    // One byte more, without ever sending the newline.
    let big = vec![b'a'; MAX_LINE_BYTES + 1];
    c.send_raw(&big).await;
    let r = c.recv().await;
    err_code(&r, "too_large");
    assert!(r.get("id").is_none());
    c.expect_closed().await;

    // A long line that does end in a newline: same.
    let mut c = server.connect().await;
    let mut big = format!(
        "{{\"id\":1,\"type\":\"hello\",\"data\":{{\"client\":\"{}\"}}}}",
        "x".repeat(MAX_LINE_BYTES)
    );
    big.push('\n');
    c.send_raw(big.as_bytes()).await;
    err_code(&c.recv().await, "too_large");
    c.expect_closed().await;
    server.shutdown().await;
}

#[tokio::test]
async fn invalid_utf8_is_bad_frame_and_closes() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    assert_alive(&mut c).await;
    c.send_raw(b"{\"type\":\"hello\",\"data\":{\"client\":\"\xff\xfe\"}}\n")
        .await;
    let r = c.recv().await;
    err_code(&r, "bad_frame");
    assert!(r.get("id").is_none());
    c.expect_closed().await;
    server.shutdown().await;
}

#[tokio::test]
async fn busy_at_the_connection_limit() {
    let config = Config {
        max_connections: 2,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut a = server.connect().await;
    let mut b = server.connect().await;
    assert_alive(&mut a).await;
    assert_alive(&mut b).await;
    let mut c = server.connect().await;
    let r = c.recv().await;
    assert!(err_code(&r, "busy").contains('2'), "{r}");
    assert!(r.get("id").is_none());
    c.expect_closed().await;
    // The existing sessions are unaffected; closing one frees a slot.
    assert_alive(&mut a).await;
    ok_data(&b.request(json!({"type": "close"})).await, "close");
    b.expect_closed().await;
    let mut d = None;
    for _ in 0..100 {
        // The slot is freed when b's handler task ends, which races with us.
        let mut candidate = server.connect().await;
        candidate
            .send(&json!({"type": "hello", "data": {"protocol": 1}}))
            .await;
        let r = candidate.recv().await;
        if r.get("error").is_none() {
            d = Some(candidate);
            break;
        }
        err_code(&r, "busy");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(d.is_some(), "a slot was not freed after close");
    server.shutdown().await;
}

#[tokio::test]
async fn idle_sessions_time_out() {
    let config = Config {
        idle_timeout: Some(Duration::from_secs(1)),
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let r = c
        .request(json!({"type": "hello", "data": {"protocol": 1}}))
        .await;
    assert_eq!(ok_data(&r, "hello")["limits"]["idle_timeout_s"], 1);
    let started = std::time::Instant::now();
    // A partial line does not count as a request.
    c.send_raw(b"{\"type\":").await;
    let r = c.recv().await;
    err_code(&r, "timeout");
    assert!(r.get("id").is_none());
    assert!(started.elapsed() >= Duration::from_millis(900));
    c.expect_closed().await;
    server.shutdown().await;
}

#[tokio::test]
async fn shutdown_notifies_and_closes_sessions() {
    let mut server = TestServer::default().await;
    let mut a = server.connect().await;
    let mut b = server.connect().await;
    let spec = make(&mut a, json!({})).await;
    ok_data(&a.request(json!({"type": "reset"})).await, "reset");
    assert_alive(&mut b).await;
    // A step in flight when shutdown starts still gets its reply.
    a.send(&json!({"id": "last", "type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    let r = a.recv().await;
    assert_eq!(r["id"], "last");
    server.signal_shutdown();
    for c in [&mut a, &mut b] {
        let r = c.recv().await;
        err_code(&r, "shutting_down");
        c.expect_closed().await;
    }
    server.join().await;
}

#[tokio::test]
async fn no_non_finite_numbers_on_the_wire() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    for scene in octopus_sim::BUILTIN_SCENES {
        c.send(&json!({"type": "make", "data": {"scene": scene}}))
            .await;
        let line = c.recv_line().await.expect("reply");
        for token in ["NaN", "Infinity", "inf"] {
            assert!(!line.contains(token), "{token} in {line}");
        }
        let v: Value = serde_json::from_str(&line).expect("JSON");
        let spec = &ok_data(&v, "make")["spec"];
        // The simulation reports unbounded limits as infinities; they must be null here.
        let env =
            octopus_sim::Env::new(octopus_sim::Scene::builtin(scene).expect("scene")).expect("env");
        let want = env.spec();
        for (space, wire) in [
            (&want.observation_space, &spec["observation_space"]),
            (&want.action_space, &spec["action_space"]),
        ] {
            for (vals, key) in [(&space.low, "low"), (&space.high, "high")] {
                let wire = wire[key].as_array().expect("array");
                assert_eq!(wire.len(), vals.len());
                for (x, w) in vals.iter().zip(wire) {
                    if x.is_finite() {
                        assert_eq!(w.as_f64(), Some(*x));
                    } else {
                        assert!(w.is_null(), "{x} must be written as null, got {w}");
                    }
                }
            }
        }
        for (x, w) in want
            .reward_range
            .iter()
            .zip(spec["reward_range"].as_array().expect("rr"))
        {
            assert_eq!(x.is_finite(), !w.is_null());
        }
    }
    server.shutdown().await;
}

#[tokio::test]
async fn with_an_access_token_only_hello_with_the_token_opens_the_session() {
    use octopus_server::limits::AccessToken;
    let config = Config {
        token: Some(AccessToken::new("s3cret-token").unwrap()),
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let r = c.request(json!({"id": 1, "type": "make"})).await;
    assert!(err_code(&r, "unauthorized").contains("send hello"));
    assert_eq!(r["id"], 1);
    let r = c
        .request(json!({"type": "hello", "data": {"protocol": 1}}))
        .await;
    assert!(err_code(&r, "unauthorized").contains("requires an access token"));
    let r = c
        .request(json!({"type": "hello", "data": {"protocol": 1, "token": "s3cret-tokeN"}}))
        .await;
    assert!(err_code(&r, "unauthorized").contains("wrong access token"));
    let r = c.request(json!({"type": "reset"})).await;
    err_code(&r, "unauthorized");
    // The right token opens the session; refusals before it changed nothing.
    let r = c
        .request(json!({"type": "hello", "data": {"protocol": 1, "token": "s3cret-token"}}))
        .await;
    ok_data(&r, "hello");
    let r = c.request(json!({"type": "make"})).await;
    ok_data(&r, "make");
    // Each session authenticates for itself.
    let mut other = server.connect().await;
    let r = other.request(json!({"type": "make"})).await;
    err_code(&r, "unauthorized");
    server.shutdown().await;
}

#[test]
fn the_access_token_never_shows_in_debug_output() {
    let config = Config {
        token: Some(octopus_server::limits::AccessToken::new("hunter2").unwrap()),
        ..Config::default()
    };
    assert!(!format!("{config:?}").contains("hunter2"));
    assert!(octopus_server::limits::AccessToken::new("").is_err());
}
