//! `--record-dir`: every episode of a session goes to its own file in the operator's
//! directory, the reset reply names it, the file replays bit for bit; clients may opt out;
//! a write failure is reported, never fatal.

mod common;

use common::{err_code, half_action, ok_data, TestServer};
use octopus_record::{replay, Verdict};
use octopus_server::Config;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("octopus-record-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}

fn recording_config(dir: &Path) -> Config {
    Config {
        record_dir: Some(dir.to_path_buf()),
        ..Config::default()
    }
}

/// Replays `path` once the session has let go of it (the last flush happens when the
/// session thread drops its recorder, just after the connection closes). Waits without
/// blocking: the server runs on the test's runtime.
async fn replay_when_complete(path: &Path, steps: u64) -> Verdict {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let text = std::fs::read(path).unwrap_or_default();
        let verdict = replay(text.as_slice(), |_, _| {});
        match verdict {
            Ok(Verdict::Identical(s)) if s.steps == steps => return verdict.unwrap(),
            _ if Instant::now() < deadline => tokio::time::sleep(Duration::from_millis(50)).await,
            other => panic!("{} did not replay {steps} steps: {other:?}", path.display()),
        }
    }
}

#[tokio::test]
async fn every_episode_is_recorded_to_a_server_named_file_that_replays() {
    let dir = temp_dir("episodes");
    let server = TestServer::start(recording_config(&dir)).await;
    let mut c = server.connect().await;
    let made = c
        .request(json!({"id": 1, "type": "make", "data": {"scene": "food", "clamp_actions": true}}))
        .await;
    let spec = ok_data(&made, "make")["spec"].clone();
    let reply = c
        .request(json!({"id": 2, "type": "reset", "data": {"seed": 3}}))
        .await;
    let first = ok_data(&reply, "reset")["recording"]
        .as_str()
        .expect("the reset reply names the file")
        .to_string();
    // Out-of-range values are clamped: the file has what the env received.
    let n = spec["action_space"]["shape"][0].as_u64().unwrap() as usize;
    let mut wild = vec![json!(1.5); n];
    wild[0] = json!(-3.0);
    for _ in 0..4 {
        let r = c
            .request(json!({"type": "step", "data": {"action": wild}}))
            .await;
        assert!(ok_data(&r, "step").get("recording_error").is_none(), "{r}");
    }
    c.request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    let reply = c
        .request(json!({"type": "reset", "data": {"options": {"base_angle": 0.1}}}))
        .await;
    let second = ok_data(&reply, "reset")["recording"]
        .as_str()
        .unwrap()
        .to_string();
    assert_ne!(first, second);
    for _ in 0..3 {
        c.request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
            .await;
    }
    c.request(json!({"type": "close"})).await;

    for name in [&first, &second] {
        assert!(
            name.starts_with("session-") && name.ends_with(".jsonl"),
            "{name}"
        );
        assert!(!name.contains('/') && !name.contains(".."), "{name}");
    }
    assert_eq!(
        replay_when_complete(&dir.join(&first), 5).await,
        Verdict::Identical(octopus_record::Summary {
            environments: 1,
            episodes: 1,
            steps: 5
        })
    );
    replay_when_complete(&dir.join(&second), 3).await;
    let text = std::fs::read_to_string(dir.join(&first)).unwrap();
    let step: Value = serde_json::from_str(text.lines().nth(2).unwrap()).unwrap();
    assert_eq!(step["action"][0], json!(0.0), "clamped from -3");
    assert_eq!(step["action"][1], json!(1.0), "clamped from 1.5");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    files.sort();
    assert_eq!(files.len(), 2, "{files:?}");
    server.shutdown().await;
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn clients_may_opt_out_but_not_in_without_a_directory() {
    let dir = temp_dir("optout");
    let server = TestServer::start(recording_config(&dir)).await;
    let mut c = server.connect().await;
    let hello = c
        .request(json!({"type": "hello", "data": {"protocol": 1}}))
        .await;
    let caps = ok_data(&hello, "hello")["capabilities"].clone();
    assert!(
        caps.as_array().unwrap().contains(&json!("record")),
        "{caps}"
    );
    c.request(json!({"type": "make", "data": {"record": false}}))
        .await;
    let reply = c
        .request(json!({"type": "reset", "data": {"seed": 1}}))
        .await;
    assert!(
        ok_data(&reply, "reset").get("recording").is_none(),
        "{reply}"
    );
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
    server.shutdown().await;
    let _ = std::fs::remove_dir_all(&dir);

    let server = TestServer::start(Config::default()).await;
    let mut c = server.connect().await;
    let hello = c
        .request(json!({"type": "hello", "data": {"protocol": 1}}))
        .await;
    let caps = ok_data(&hello, "hello")["capabilities"].clone();
    assert!(
        !caps.as_array().unwrap().contains(&json!("record")),
        "{caps}"
    );
    let reply = c
        .request(json!({"type": "make", "data": {"record": true}}))
        .await;
    let msg = err_code(&reply, "bad_request");
    assert!(msg.contains("--record-dir"), "{msg}");
    c.request(json!({"type": "make"})).await;
    let reply = c.request(json!({"type": "reset"})).await;
    assert!(
        ok_data(&reply, "reset").get("recording").is_none(),
        "{reply}"
    );
    server.shutdown().await;
}

#[tokio::test]
async fn a_recording_failure_is_reported_and_the_session_goes_on() {
    let dir = temp_dir("failure");
    let server = TestServer::start(recording_config(&dir)).await;
    let mut c = server.connect().await;
    let made = c
        .request(json!({"type": "make", "data": {"scene": "target"}}))
        .await;
    let spec = ok_data(&made, "make")["spec"].clone();
    std::fs::remove_dir_all(&dir).unwrap();
    let reply = c
        .request(json!({"type": "reset", "data": {"seed": 1}}))
        .await;
    let data = ok_data(&reply, "reset");
    assert!(data.get("recording").is_none(), "{reply}");
    let err = data["recording_error"].as_str().expect("recording_error");
    assert!(
        err.contains("recording to session-") && err.contains("failed"),
        "{err}"
    );
    let step = c
        .request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    assert_eq!(ok_data(&step, "step")["info"]["elapsed_steps"], 1);
    server.shutdown().await;
}
