//! `--record-dir`: every episode of a session goes to its own file in the operator's
//! directory, the reset reply names it, the file replays bit for bit; clients may opt out;
//! a write failure is reported, never fatal; names never collide; the disk quota (bytes,
//! files, a session's share) stops recording with `recording_error` and the steps go on.

mod common;

use common::{err_code, half_action, ok_data, TestServer};
use octopus_record::{replay, Verdict};
use octopus_server::disk_quota::{DiskLimits, DiskQuota};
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
        err.contains("recording to the file of episode 1 of session 1 failed"),
        "{err}"
    );
    let step = c
        .request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    assert_eq!(ok_data(&step, "step")["info"]["elapsed_steps"], 1);
    server.shutdown().await;
}

/// Waits until `dir` holds `n` files (the last ones are flushed as their sessions end),
/// returning their names.
async fn files_when(dir: &Path, n: usize) -> Vec<String> {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        if names.len() == n || Instant::now() > deadline {
            return names;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn quota_config(dir: &Path, limits: DiskLimits) -> Config {
    Config {
        record_dir: Some(dir.to_path_buf()),
        disk_quota: DiskQuota::new(limits),
        ..Config::default()
    }
}

#[tokio::test]
async fn three_hundred_makes_and_resets_in_a_burst_all_record() {
    // Two makes in one millisecond used to get the same file name ("File exists"): a
    // pipelined burst from three sessions at once makes many per millisecond.
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start(recording_config(dir.path())).await;
    let mut clients = Vec::new();
    for _ in 0..3 {
        let mut c = server.connect().await;
        let mut burst = String::new();
        for i in 0..100 {
            burst.push_str(
                &json!({"id": i, "type": "make", "data": {"scene": "target"}}).to_string(),
            );
            burst.push('\n');
            burst.push_str(&json!({"id": i, "type": "reset", "data": {"seed": i}}).to_string());
            burst.push('\n');
        }
        c.send_raw(burst.as_bytes()).await;
        clients.push(c);
    }
    let mut names = std::collections::BTreeSet::new();
    for c in &mut clients {
        for _ in 0..100 {
            ok_data(&c.recv().await, "make");
            let reply = c.recv().await;
            let data = ok_data(&reply, "reset");
            assert!(data.get("recording_error").is_none(), "{reply}");
            let name = data["recording"].as_str().expect("recorded").to_string();
            assert!(names.insert(name.clone()), "{name} given twice");
        }
    }
    for mut c in clients {
        c.request(json!({"type": "close"})).await;
    }
    assert_eq!(names.len(), 300);
    let on_disk = files_when(dir.path(), 300).await;
    assert_eq!(on_disk, names.into_iter().collect::<Vec<_>>());
    for name in &on_disk {
        replay_when_complete(&dir.path().join(name), 0).await;
    }
    server.shutdown().await;
}

/// Steps (resetting when an episode ends) until a step reports a recording error; returns
/// it and the number of steps taken.
async fn step_until_recording_error(c: &mut common::Client, spec: &Value) -> (String, u32) {
    for n in 1..=20_000 {
        let reply = c
            .request(json!({"type": "step", "data": {"action": half_action(spec)}}))
            .await;
        let data = ok_data(&reply, "step");
        assert_eq!(
            data["observation"].as_array().map(Vec::len),
            spec["observation_space"]["shape"][0]
                .as_u64()
                .map(|n| n as usize)
        );
        if let Some(e) = data.get("recording_error") {
            return (e.as_str().unwrap().to_string(), n);
        }
        if data["terminated"] == json!(true) || data["truncated"] == json!(true) {
            let reply = c.request(json!({"type": "reset"})).await;
            assert!(
                ok_data(&reply, "reset").get("recording_error").is_none(),
                "{reply}"
            );
        }
    }
    panic!("the byte quota was never reached");
}

#[tokio::test]
async fn the_byte_quota_stops_recording_and_the_steps_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let max_bytes = 200_000;
    let limits = DiskLimits {
        max_bytes,
        // The server's quota, not the session's share, is reached here.
        session_max_bytes: u64::MAX,
        ..DiskLimits::default()
    };
    let server = TestServer::start(quota_config(dir.path(), limits)).await;
    let mut c = server.connect().await;
    let made = c
        .request(json!({"type": "make", "data": {"scene": "food"}}))
        .await;
    let spec = ok_data(&made, "make")["spec"].clone();
    let reply = c
        .request(json!({"type": "reset", "data": {"seed": 1}}))
        .await;
    ok_data(&reply, "reset")["recording"]
        .as_str()
        .expect("recorded");
    let (error, steps) = step_until_recording_error(&mut c, &spec).await;
    assert!(error.contains("recording quota reached"), "{error}");
    assert!(error.contains("--record-max-bytes"), "{error}");
    assert!(error.contains(&max_bytes.to_string()), "{error}");
    // The steps after it are answered as usual, without a new error (recording has stopped
    // until the next reset), and the next reset says why it is not recorded.
    for _ in 0..3 {
        let reply = c
            .request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
            .await;
        let data = ok_data(&reply, "step");
        if data["terminated"] == json!(true) || data["truncated"] == json!(true) {
            break;
        }
        assert!(data.get("recording_error").is_none(), "{reply}");
    }
    let reply = c
        .request(json!({"type": "reset", "data": {"seed": 2}}))
        .await;
    let data = ok_data(&reply, "reset");
    assert!(data.get("recording").is_none(), "{reply}");
    assert!(data["recording_error"]
        .as_str()
        .unwrap()
        .contains("--record-max-bytes"));
    // Every file is complete by now: a file is flushed when its recording stops, and the
    // refused reset opened none. Never overshot; no empty file left by the refused reset;
    // every file replays to its last complete line.
    let files: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!files.is_empty());
    let mut total = 0;
    let mut replayed = 0;
    for name in &files {
        let path = dir.path().join(name);
        let len = std::fs::metadata(&path).unwrap().len();
        assert!(len > 0, "{name} is empty");
        total += len;
        let text = std::fs::read(&path).unwrap();
        assert!(text.ends_with(b"\n"), "{name} ends mid-line");
        match replay(text.as_slice(), |_, _| {}) {
            Ok(Verdict::Identical(s)) => replayed += s.steps,
            other => panic!("{name}: {other:?}"),
        }
    }
    assert!(
        total <= max_bytes,
        "{total} bytes written, quota {max_bytes}"
    );
    assert_eq!(
        replayed,
        u64::from(steps) - 1,
        "every step before the error is recorded"
    );
    server.shutdown().await;
}

#[tokio::test]
async fn a_session_share_stops_one_session_and_leaves_the_rest_to_others() {
    let dir = tempfile::tempdir().unwrap();
    let limits = DiskLimits {
        session_max_bytes: 50_000,
        ..DiskLimits::default()
    };
    let server = TestServer::start(quota_config(dir.path(), limits)).await;
    let mut greedy = server.connect().await;
    let made = greedy
        .request(json!({"type": "make", "data": {"scene": "food"}}))
        .await;
    let spec = ok_data(&made, "make")["spec"].clone();
    greedy
        .request(json!({"type": "reset", "data": {"seed": 1}}))
        .await;
    let (error, _) = step_until_recording_error(&mut greedy, &spec).await;
    assert!(error.contains("this session's share"), "{error}");
    assert!(error.contains("--record-max-session-bytes"), "{error}");
    // A new make in the same session does not bring a fresh share.
    greedy
        .request(json!({"type": "make", "data": {"scene": "food"}}))
        .await;
    let reply = greedy
        .request(json!({"type": "reset", "data": {"seed": 1}}))
        .await;
    assert!(ok_data(&reply, "reset")["recording_error"]
        .as_str()
        .unwrap()
        .contains("share"));
    // Another session still records.
    let mut other = server.connect().await;
    other
        .request(json!({"type": "make", "data": {"scene": "food"}}))
        .await;
    let reply = other
        .request(json!({"type": "reset", "data": {"seed": 1}}))
        .await;
    let data = ok_data(&reply, "reset");
    assert!(data["recording"].is_string(), "{reply}");
    let step = other
        .request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    assert!(
        ok_data(&step, "step").get("recording_error").is_none(),
        "{step}"
    );
    server.shutdown().await;
}

#[tokio::test]
async fn the_file_quota_stops_new_recordings_and_the_episodes_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let limits = DiskLimits {
        max_files: 3,
        session_max_files: 2,
        ..DiskLimits::default()
    };
    let server = TestServer::start(quota_config(dir.path(), limits)).await;
    let mut a = server.connect().await;
    let made = a
        .request(json!({"type": "make", "data": {"scene": "target"}}))
        .await;
    let spec = ok_data(&made, "make")["spec"].clone();
    for seed in 0..2 {
        let reply = a
            .request(json!({"type": "reset", "data": {"seed": seed}}))
            .await;
        assert!(ok_data(&reply, "reset")["recording"].is_string(), "{reply}");
    }
    // The session's share (2 files) is used up...
    let reply = a
        .request(json!({"type": "reset", "data": {"seed": 9}}))
        .await;
    let data = ok_data(&reply, "reset");
    assert!(data.get("recording").is_none(), "{reply}");
    let e = data["recording_error"].as_str().unwrap();
    assert!(e.contains("--record-max-session-files"), "{e}");
    let step = a
        .request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    assert_eq!(ok_data(&step, "step")["info"]["elapsed_steps"], 1);
    // ...and then the server's (3 files).
    let mut b = server.connect().await;
    b.request(json!({"type": "make", "data": {"scene": "target"}}))
        .await;
    let reply = b.request(json!({"type": "reset"})).await;
    assert!(ok_data(&reply, "reset")["recording"].is_string(), "{reply}");
    let reply = b.request(json!({"type": "reset"})).await;
    let e = ok_data(&reply, "reset")["recording_error"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        e.contains("--record-max-files") && e.contains("3 files"),
        "{e}"
    );
    a.request(json!({"type": "close"})).await;
    b.request(json!({"type": "close"})).await;
    assert_eq!(files_when(dir.path(), 3).await.len(), 3);
    server.shutdown().await;
}
