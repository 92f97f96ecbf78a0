//! Panic containment: a panic inside one session is logged with the session
//! id, that session gets `internal` and is closed, and every other session
//! goes on with exactly the results it would have had.
//!
//! Needs the test-only feature that plants the panics (src/fault.rs), which
//! test builds turn on (the crate's dev-dependency on itself) and which exists
//! in debug builds only: `cargo test -p octopus-server --test panic`.
#![cfg(debug_assertions)]

mod common;

use common::{err_code, half_action, ok_data, Client, TestServer};
use octopus_server::fault::{PANIC_IN_COMMAND, PANIC_IN_SIMULATION, PANIC_IN_TASK};
use octopus_server::Config;
use serde_json::{json, Value};
use std::io::Write;
use std::sync::{Arc, Mutex, OnceLock};

/// Everything the server logs in this test binary (tests run in parallel, so
/// each test looks for its own session ids).
fn log() -> Arc<Mutex<Vec<u8>>> {
    static LOG: OnceLock<Arc<Mutex<Vec<u8>>>> = OnceLock::new();
    LOG.get_or_init(|| {
        // The planted panics are expected: print their message only. With
        // RUST_BACKTRACE set, symbolising a debug build's backtrace inside
        // the hook (before unwinding reaches our catch) can take longer than
        // a reply timeout on a busy machine.
        let default_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let planted = octopus_server::session::panic_message(info.payload())
                .starts_with("fault injection");
            if planted {
                eprintln!("planted panic: {info}");
            } else {
                default_hook(info);
            }
        }));
        let buf = Arc::new(Mutex::new(Vec::new()));
        let sink = buf.clone();
        tracing_subscriber::fmt()
            .with_ansi(false)
            .with_max_level(tracing::Level::INFO)
            .with_writer(move || LogWriter(sink.clone()))
            .init();
        buf
    })
    .clone()
}

struct LogWriter(Arc<Mutex<Vec<u8>>>);

impl Write for LogWriter {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The log lines that mention `needle`.
fn log_lines_with(needle: &str) -> Vec<String> {
    let buf = log();
    let text = String::from_utf8_lossy(&buf.lock().unwrap_or_else(|e| e.into_inner())).to_string();
    text.lines()
        .filter(|l| l.contains(needle))
        .map(str::to_string)
        .collect()
}

/// The session id `hello` reports.
async fn session_id(c: &mut Client) -> u64 {
    let r = c
        .request(json!({"type": "hello", "data": {"protocol": 1}}))
        .await;
    ok_data(&r, "hello")["session"]
        .as_u64()
        .expect("session id")
}

/// make `target`, reset with `seed`; returns the action to step with.
async fn start_episode(c: &mut Client, seed: u64) -> Value {
    let r = c
        .request(json!({"type": "make", "data": {"scene": "target"}}))
        .await;
    let action = half_action(&ok_data(&r, "make")["spec"]);
    ok_data(
        &c.request(json!({"type": "reset", "data": {"seed": seed}}))
            .await,
        "reset",
    );
    action
}

/// `n` steps; returns each step's observation.
async fn steps(c: &mut Client, action: &Value, n: usize) -> Vec<Value> {
    let mut out = Vec::new();
    for _ in 0..n {
        let r = c
            .request(json!({"type": "step", "data": {"action": action}}))
            .await;
        out.push(ok_data(&r, "step")["observation"].clone());
    }
    out
}

/// The trajectory of a session that nothing disturbed.
async fn reference(server: &TestServer, seed: u64, n: usize) -> Vec<Value> {
    let mut c = connect_when_free(server).await;
    let action = start_episode(&mut c, seed).await;
    steps(&mut c, &action, n).await
}

/// A served session; retries while the server still answers `busy` (a
/// closed session frees its slot once its handler has finished lingering).
async fn connect_when_free(server: &TestServer) -> Client {
    for _ in 0..250 {
        let mut c = server.connect().await;
        let r = c
            .request(json!({"type": "hello", "data": {"protocol": 1}}))
            .await;
        if r.get("error").is_none() {
            return c;
        }
        err_code(&r, "busy");
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    panic!("no connection slot became free in 5 s");
}

/// One session steps before and after another one's panic, and must get
/// exactly the undisturbed trajectory; the panicking session gets
/// `internal` and is closed; the panic is logged with its session id.
async fn contained(trigger: &str, logged: &str) {
    let _ = log();
    let config = Config {
        max_connections: 3,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut other = server.connect().await;
    let action = start_episode(&mut other, 11).await;
    let mut seen = steps(&mut other, &action, 3).await;

    let mut victim = server.connect().await;
    let victim_id = session_id(&mut victim).await;
    let r = victim
        .request(json!({"id": "boom", "type": "make", "data": {"scene": "food"}}))
        .await;
    ok_data(&r, "make");
    let r = victim
        .request(json!({"id": "boom", "type": "make", "data": {"scene": trigger}}))
        .await;
    assert_eq!(r["id"], "boom", "{r}");
    let message = err_code(&r, "internal");
    assert!(message.contains("session is closed"), "{message}");
    victim.expect_closed().await;

    seen.extend(steps(&mut other, &action, 3).await);
    assert_eq!(
        seen,
        reference(&server, 11, 6).await,
        "the other session's results changed"
    );

    // The panic is in the log, tagged with the victim's session id.
    let lines = log_lines_with(logged);
    let tag = format!("session={victim_id}");
    assert!(
        lines
            .iter()
            .any(|l| l.contains(&tag) && l.contains("fault injection")),
        "no {logged:?} log line with {tag}: {lines:#?}"
    );

    // The victim's connection slot is free again: with the limit of 3, two
    // more sessions fit next to `other`.
    drop(victim);
    let a = connect_when_free(&server).await;
    let b = connect_when_free(&server).await;
    drop((a, b, other));
    server.shutdown().await;
}

#[tokio::test]
async fn a_panic_in_the_simulation_closes_only_its_session() {
    contained(PANIC_IN_SIMULATION, "simulation panicked").await;
}

#[tokio::test]
async fn a_panic_in_a_command_closes_only_its_session() {
    contained(PANIC_IN_COMMAND, "command panicked").await;
}

/// A panic outside any command escapes the handler: tokio ends that task.
/// The client sees the connection drop without a reply; the listener, the
/// other sessions, the connection slot and graceful shutdown are unharmed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panic_in_a_connection_task_spares_the_listener_and_frees_the_slot() {
    let _ = log();
    let config = Config {
        max_connections: 2,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut other = server.connect().await;
    let action = start_episode(&mut other, 5).await;
    let mut seen = steps(&mut other, &action, 2).await;

    for _ in 0..3 {
        // Three times over a limit of two: a leaked slot would make the
        // next connection `busy`.
        let mut victim = connect_when_free(&server).await;
        let victim_id = session_id(&mut victim).await;
        victim
            .send(&json!({"type": "make", "data": {"scene": PANIC_IN_TASK}}))
            .await;
        victim.expect_closed().await;
        let tag = format!("session={victim_id}");
        // The watcher logs right after the task ends; give it a moment.
        let mut found = false;
        for _ in 0..50 {
            let lines = log_lines_with("connection task panicked");
            if lines.iter().any(|l| l.contains(&tag)) {
                found = true;
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        assert!(found, "the task panic of {tag} was not logged");
    }

    seen.extend(steps(&mut other, &action, 2).await);
    drop(connect_when_free(&server).await);
    assert_eq!(seen, reference(&server, 5, 4).await);
    drop(other);
    server.shutdown().await;
}
