//! Shared helpers: start a server on a free port and talk raw lines to it.
#![allow(dead_code)] // each test binary uses a different subset

use octopus_server::Config;
use serde_json::Value;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

/// How long a test waits for one reply before failing (never hang CI). Generous: a loaded
/// 2-core machine can be slow, and only a hang should reach it.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(120);

/// A running server.
pub struct TestServer {
    pub addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<Result<(), octopus_server::Error>>,
}

impl TestServer {
    pub async fn start(config: Config) -> TestServer {
        Self::start_with(config, Default::default()).await
    }

    /// A server with adapters (evaluation mode, the legacy port) besides protocol v1.
    pub async fn start_with(
        config: Config,
        options: octopus_server::server::ServeOptions,
    ) -> TestServer {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        let (stop, stopped) = oneshot::channel::<()>();
        let shutdown = async move {
            let _ = stopped.await;
        };
        let task = tokio::spawn(octopus_server::server::run_with(
            listener, config, shutdown, options,
        ));
        TestServer {
            addr,
            stop: Some(stop),
            task,
        }
    }

    pub async fn default() -> TestServer {
        Self::start(Config::default()).await
    }

    pub async fn connect(&self) -> Client {
        Client::connect(self.addr).await
    }

    /// Signals shutdown and waits until `run` returns.
    pub async fn shutdown(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        tokio::time::timeout(REPLY_TIMEOUT, &mut self.task)
            .await
            .expect("server did not stop in time")
            .expect("server task panicked")
            .expect("server returned an error");
    }

    /// Signals shutdown without waiting.
    pub fn signal_shutdown(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
    }

    pub async fn join(self) {
        tokio::time::timeout(REPLY_TIMEOUT, self.task)
            .await
            .expect("server did not stop in time")
            .expect("server task panicked")
            .expect("server returned an error");
    }
}

/// A raw line client.
pub struct Client {
    reader: BufReader<OwnedReadHalf>,
    writer: OwnedWriteHalf,
}

impl Client {
    pub async fn connect(addr: SocketAddr) -> Client {
        let stream = TcpStream::connect(addr).await.expect("connect");
        stream.set_nodelay(true).expect("nodelay");
        let (r, w) = stream.into_split();
        Client {
            reader: BufReader::new(r),
            writer: w,
        }
    }

    /// Sends raw bytes as they are.
    pub async fn send_raw(&mut self, bytes: &[u8]) {
        self.writer.write_all(bytes).await.expect("write");
        self.writer.flush().await.expect("flush");
    }

    /// Sends one line (appends `\n`).
    pub async fn send_line(&mut self, line: &str) {
        let mut bytes = line.as_bytes().to_vec();
        bytes.push(b'\n');
        self.send_raw(&bytes).await;
    }

    /// Sends a JSON value as one line.
    pub async fn send(&mut self, v: &Value) {
        self.send_line(&v.to_string()).await;
    }

    /// Reads one reply line (without `\n`); `None` at end of stream.
    pub async fn recv_line(&mut self) -> Option<String> {
        let mut line = String::new();
        let n = tokio::time::timeout(REPLY_TIMEOUT, self.reader.read_line(&mut line))
            .await
            .expect("timed out waiting for a reply")
            .ok()?;
        if n == 0 {
            return None;
        }
        assert!(
            line.ends_with('\n'),
            "reply not newline-terminated: {line:?}"
        );
        line.pop();
        assert!(!line.ends_with('\r'), "server must write \\n only");
        Some(line)
    }

    /// Reads one reply and parses it.
    pub async fn recv(&mut self) -> Value {
        let line = self
            .recv_line()
            .await
            .expect("connection closed, expected a reply");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("reply is not JSON ({e}): {line}"))
    }

    /// Sends a request and returns the reply.
    pub async fn request(&mut self, v: Value) -> Value {
        self.send(&v).await;
        self.recv().await
    }

    /// Asserts the server closed the connection (after any already-read replies).
    pub async fn expect_closed(&mut self) {
        if let Some(line) = self.recv_line().await {
            panic!("expected the connection to be closed, got {line}");
        }
    }
}

/// Asserts `reply` is a success reply of `ty` and returns its data.
pub fn ok_data<'a>(reply: &'a Value, ty: &str) -> &'a Value {
    assert!(
        reply.get("error").is_none(),
        "expected {ty} success, got {reply}"
    );
    assert_eq!(reply["type"], ty, "{reply}");
    &reply["data"]
}

/// Sends `make` with `data` and returns the spec of its success reply.
pub async fn make(c: &mut Client, data: Value) -> Value {
    let r = c
        .request(serde_json::json!({"type": "make", "data": data}))
        .await;
    ok_data(&r, "make")["spec"].clone()
}

/// Asserts `reply` is an error with `code` and returns the message.
pub fn err_code<'a>(reply: &'a Value, code: &str) -> &'a str {
    assert_eq!(reply["error"]["code"], code, "expected {code}, got {reply}");
    assert!(
        reply.get("type").is_none() && reply.get("data").is_none(),
        "{reply}"
    );
    let msg = reply["error"]["message"].as_str().expect("message");
    assert!(!msg.is_empty());
    msg
}

/// The repository's `protocol/` directory.
pub fn protocol_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../protocol")
}

/// Loads a JSON Schema from `protocol/schema/`.
pub fn load_schema(name: &str) -> jsonschema::Validator {
    let path = protocol_dir().join("schema").join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let schema: Value = serde_json::from_str(&text).expect("schema is JSON");
    jsonschema::validator_for(&schema)
        .unwrap_or_else(|e| panic!("{name} is not a valid schema: {e}"))
}

/// Asserts `v` is valid against `schema`, listing every violation.
pub fn assert_valid(schema: &jsonschema::Validator, v: &Value, what: &str) {
    let errors: Vec<String> = schema
        .iter_errors(v)
        .map(|e| format!("{e} at {}", e.instance_path))
        .collect();
    assert!(
        errors.is_empty(),
        "{what} violates the schema: {errors:#?}\n{v}"
    );
}

/// A mid-size action of the right length for `spec`.
pub fn action_len(spec: &Value) -> usize {
    spec["action_space"]["shape"]
        .as_array()
        .expect("shape")
        .iter()
        .map(|d| d.as_u64().expect("dim") as usize)
        .product()
}

pub fn half_action(spec: &Value) -> Value {
    Value::from(vec![0.5; action_len(spec)])
}
