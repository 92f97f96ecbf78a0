//! The 2006 text protocol against an in-process server: replies, tolerance
//! of CRLF and spaces, and malformed input closing only its own connection
//! while other legacy and protocol v1 sessions go on.

mod common;

use common::{ok_data, REPLY_TIMEOUT};
use octopus_server::legacy::{LegacyConfig, LegacyListener};
use octopus_server::server::{run_with, ServeOptions};
use octopus_server::Config;
use serde_json::{json, Value};
use std::net::SocketAddr;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

/// Observation and action sizes of `legacy-food` (12 compartments, 2 food).
const N_STATE: usize = 106;
const N_ACTION: usize = 36;

struct Servers {
    json: SocketAddr,
    legacy: SocketAddr,
    stop: oneshot::Sender<()>,
    task: JoinHandle<Result<(), octopus_server::Error>>,
}

async fn start(config: Config) -> Servers {
    start_with(config, LegacyConfig::default()).await
}

async fn start_with(config: Config, legacy_config: LegacyConfig) -> Servers {
    let json = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let legacy = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addrs = (json.local_addr().unwrap(), legacy.local_addr().unwrap());
    let (stop, stopped) = oneshot::channel::<()>();
    let options = ServeOptions {
        legacy: Some(LegacyListener {
            listener: legacy,
            config: legacy_config,
        }),
        ..ServeOptions::default()
    };
    let task = tokio::spawn(run_with(
        json,
        config,
        async move {
            let _ = stopped.await;
        },
        options,
    ));
    Servers {
        json: addrs.0,
        legacy: addrs.1,
        stop,
        task,
    }
}

/// A legacy agent: raw lines each way.
struct Agent {
    reader: BufReader<OwnedReadHalf>,
    writer: OwnedWriteHalf,
}

impl Agent {
    async fn connect(addr: SocketAddr) -> Agent {
        let (r, w) = TcpStream::connect(addr)
            .await
            .expect("connect")
            .into_split();
        Agent {
            reader: BufReader::new(r),
            writer: w,
        }
    }

    async fn send(&mut self, text: &str) {
        self.writer.write_all(text.as_bytes()).await.expect("write");
    }

    /// One reply line; `None` once the server has closed.
    async fn line(&mut self) -> Option<String> {
        let mut line = String::new();
        let n = tokio::time::timeout(REPLY_TIMEOUT, self.reader.read_line(&mut line))
            .await
            .expect("no reply and no close: the server hangs")
            .ok()?;
        if n == 0 {
            return None;
        }
        assert_eq!(line.pop(), Some('\n'), "unterminated reply line");
        assert!(!line.ends_with('\r'), "the server writes \\n only");
        Some(line)
    }

    async fn expect_line(&mut self) -> String {
        self.line()
            .await
            .expect("connection closed, expected a reply")
    }

    async fn int(&mut self) -> i64 {
        let l = self.expect_line().await;
        l.parse()
            .unwrap_or_else(|_| panic!("{l:?} is not an integer"))
    }

    async fn observation(&mut self) -> Vec<f64> {
        let n = self.int().await as usize;
        assert_eq!(n, N_STATE);
        let mut obs = Vec::with_capacity(n);
        for _ in 0..n {
            let l = self.expect_line().await;
            obs.push(
                l.parse()
                    .unwrap_or_else(|_| panic!("{l:?} is not a double")),
            );
        }
        obs
    }

    async fn start(&mut self) -> Vec<f64> {
        self.send("START\n").await;
        assert_eq!(self.int().await, 0, "START is never terminal");
        self.observation().await
    }

    /// Sends `STEP` with the action written by `fmt`; returns reward,
    /// terminal and observation.
    async fn step_with(&mut self, action: &[f64], fmt: fn(f64) -> String) -> (f64, i64, Vec<f64>) {
        let mut msg = format!("STEP\n{}\n", action.len());
        for &a in action {
            msg.push_str(&fmt(a));
            msg.push('\n');
        }
        self.send(&msg).await;
        let reward = self.expect_line().await.parse().expect("reward");
        let terminal = self.int().await;
        (reward, terminal, self.observation().await)
    }

    async fn step(&mut self, action: &[f64]) -> (f64, i64, Vec<f64>) {
        self.step_with(action, |a| format!("{a:?}")).await
    }

    async fn expect_closed(&mut self) {
        if let Some(l) = self.line().await {
            panic!("expected the connection to be closed, got {l:?}");
        }
    }
}

fn action(k: usize) -> Vec<f64> {
    (0..N_ACTION)
        .map(|i| ((i * 7 + k * 3) % 11) as f64 / 10.0)
        .collect()
}

/// A protocol v1 session on `legacy-food`, reset with seed 0.
async fn json_session(addr: SocketAddr) -> (common::Client, Vec<f64>) {
    let mut c = common::Client::connect(addr).await;
    ok_data(
        &c.request(json!({"type": "make", "data": {"scene": "legacy-food"}}))
            .await,
        "make",
    );
    let r = c
        .request(json!({"type": "reset", "data": {"seed": 0}}))
        .await;
    let obs = floats(&ok_data(&r, "reset")["observation"]);
    (c, obs)
}

async fn json_step(c: &mut common::Client, a: &[f64]) -> Vec<f64> {
    let r = c
        .request(json!({"type": "step", "data": {"action": a}}))
        .await;
    floats(&ok_data(&r, "step")["observation"])
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn same_bits(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.to_bits(), y.to_bits(), "{what}: value {i}: {x} vs {y}");
    }
}

#[tokio::test]
async fn malformed_requests_close_only_their_connection() {
    let s = start(Config::default()).await;
    let mut good = Agent::connect(s.legacy).await;
    good.send("GET_TASK\n").await;
    assert_eq!(good.int().await, N_STATE as i64);
    assert_eq!(good.int().await, N_ACTION as i64);
    let (mut json, json_obs) = json_session(s.json).await;
    same_bits(&good.start().await, &json_obs, "START vs reset");

    let values = |v: &str| format!("{v}\n").repeat(N_ACTION);
    let bad: Vec<(&str, String)> = vec![
        ("oversized n", "STEP\n10001\n".to_string()),
        ("negative n", "STEP\n-1\n".to_string()),
        (
            "n not the action size",
            format!("STEP\n35\n{}", values("0.5")),
        ),
        ("garbage count", "STEP\nthirty-six\n".to_string()),
        (
            "garbage value",
            format!("STEP\n36\n0.5\nabc\n{}", values("0.5")),
        ),
        ("NaN value", format!("STEP\n36\nNaN\n{}", values("0.5"))),
        ("empty line", "GET_TASK\n\nGET_TASK\n".to_string()),
        ("unknown command", "get_task\n".to_string()),
        ("EOF mid-STEP", "STEP\n36\n0.5\n0.5\n".to_string()),
        ("EOF in START_LOG", "START_LOG\n".to_string()),
        ("overlong line", format!("STEP\n{}\n", "1".repeat(5000))),
    ];
    for (k, (what, input)) in bad.iter().enumerate() {
        let mut agent = Agent::connect(s.legacy).await;
        agent.send(input).await;
        // Half-close, as a crashing agent would; without it the EOF cases
        // would wait for more input.
        agent.writer.shutdown().await.expect("shutdown");
        if input.starts_with("GET_TASK") {
            // The request before the empty line is still answered.
            assert_eq!(agent.int().await, N_STATE as i64, "{what}");
            assert_eq!(agent.int().await, N_ACTION as i64, "{what}");
        }
        agent.expect_closed().await;

        // The others go on, in step with each other.
        let a = action(k);
        let (reward, terminal, obs) = good.step(&a).await;
        assert_eq!((reward, terminal), (-0.01, 0), "{what}");
        same_bits(&obs, &json_step(&mut json, &a).await, what);
    }
    drop(good);
    s.stop.send(()).unwrap();
    s.task.await.unwrap().unwrap();
}

#[tokio::test]
async fn crlf_spaces_and_java_number_forms_are_accepted() {
    let s = start(Config::default()).await;
    let mut plain = Agent::connect(s.legacy).await;
    let mut crlf = Agent::connect(s.legacy).await;
    // A newline before the first command was skipped in 2006 too.
    crlf.send("\r\n  GET_TASK \r\n").await;
    assert_eq!(crlf.int().await, N_STATE as i64);
    assert_eq!(crlf.int().await, N_ACTION as i64);
    crlf.send("START_LOG\r\n my agent \r\n START\r\n").await;
    assert_eq!(crlf.int().await, 0);
    same_bits(&crlf.observation().await, &plain.start().await, "START");

    let a = action(1);
    let (r1, t1, o1) = plain.step(&a).await;
    // The same values in other forms Java's Scanner read ("5e-1", "1E0"),
    // with CRLF and spaces around them.
    let (r2, t2, o2) = crlf
        .step_with(&a, |x| format!(" {:e} \r", x).replace("e0", "E0"))
        .await;
    assert_eq!((r1, t1), (r2, t2));
    same_bits(&o1, &o2, "CRLF step");

    // Out-of-range values are clamped as in 2006, infinities included.
    let wild: Vec<f64> = a
        .iter()
        .map(|&x| {
            if x == 0.0 {
                f64::NEG_INFINITY
            } else if x == 1.0 {
                7.5
            } else {
                x
            }
        })
        .collect();
    let (_, _, clamped) = crlf
        .step_with(&wild, |x| match x {
            x if x == f64::NEG_INFINITY => "-Infinity".to_string(),
            x => format!("{x:?}"),
        })
        .await;
    let (_, _, direct) = plain.step(&a).await;
    same_bits(&clamped, &direct, "clamped step");
    s.stop.send(()).unwrap();
    s.task.await.unwrap().unwrap();
}

#[tokio::test]
async fn step_before_start_starts_the_first_episode() {
    let s = start(Config::default()).await;
    let mut eager = Agent::connect(s.legacy).await;
    let mut polite = Agent::connect(s.legacy).await;
    polite.start().await;
    let a = action(2);
    let (_, _, o1) = eager.step(&a).await;
    let (_, _, o2) = polite.step(&a).await;
    same_bits(&o1, &o2, "implicit START");
    // A later START resets to the same initial state (the scene has no
    // randomisation, like every 2006 task).
    same_bits(&eager.start().await, &polite.start().await, "second START");
    s.stop.send(()).unwrap();
    s.task.await.unwrap().unwrap();
}

#[tokio::test]
async fn shutdown_closes_legacy_connections_without_a_line() {
    let s = start(Config::default()).await;
    let mut agent = Agent::connect(s.legacy).await;
    agent.start().await;
    s.stop.send(()).unwrap();
    agent.expect_closed().await;
    tokio::time::timeout(REPLY_TIMEOUT, s.task)
        .await
        .expect("server did not stop")
        .unwrap()
        .unwrap();
}

#[tokio::test]
async fn the_connection_limit_is_shared_with_protocol_v1() {
    let config = Config {
        max_connections: 1,
        ..Config::default()
    };
    let s = start(config).await;
    let (mut json, _) = json_session(s.json).await;
    let mut refused = Agent::connect(s.legacy).await;
    refused.send("GET_TASK\n").await;
    refused.expect_closed().await;
    json.request(json!({"type": "close"})).await;
    json.expect_closed().await;
    // The slot is free again once the v1 session has gone.
    let mut agent = loop {
        let mut a = Agent::connect(s.legacy).await;
        a.send("GET_TASK\n").await;
        if a.line().await.is_some() {
            break a;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    };
    assert_eq!(agent.int().await, N_ACTION as i64);
    s.stop.send(()).unwrap();
    s.task.await.unwrap().unwrap();
}

#[tokio::test]
async fn an_idle_legacy_connection_is_closed() {
    let config = Config {
        idle_timeout: Some(std::time::Duration::from_secs(1)),
        ..Config::default()
    };
    let s = start(config).await;
    let mut agent = Agent::connect(s.legacy).await;
    // Half a command, then silence: the server must not wait forever.
    agent.send("STEP\n36\n").await;
    agent.expect_closed().await;
    s.stop.send(()).unwrap();
    s.task.await.unwrap().unwrap();
}

#[tokio::test]
async fn start_log_writes_the_reward_log_only_in_the_operator_directory() {
    let root = std::env::temp_dir().join(format!("octopus-legacy-logs-{}", std::process::id()));
    let dir = root.join("logs");
    std::fs::create_dir_all(&dir).unwrap();
    let legacy = LegacyConfig {
        log_dir: Some(dir.clone()),
        ..LegacyConfig::default()
    };
    let s = start_with(Config::default(), legacy).await;
    let mut agent = Agent::connect(s.legacy).await;
    // A 2006 client could name any path; here it only labels the file.
    agent.send("START_LOG\n../escape\n").await;
    agent.start().await;
    agent.step(&action(0)).await;
    agent.step(&action(1)).await;
    drop(agent);
    // The log is complete once the server has seen the connection end.
    let deadline = std::time::Instant::now() + REPLY_TIMEOUT;
    let (name, text) = loop {
        let files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert!(files.len() <= 1, "{files:?}");
        if let Some(path) = files.first() {
            let text = std::fs::read_to_string(path).unwrap();
            if !text.is_empty() {
                let name = path.file_name().unwrap().to_string_lossy().into_owned();
                break (name, text);
            }
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no reward log written"
        );
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    };
    assert!(
        name.starts_with("escape-") && name.contains("-1-") && name.ends_with(".log"),
        "{name}"
    );
    assert_eq!(text, "-0.01 -0.01 ");
    let outside: Vec<_> = std::fs::read_dir(&root).unwrap().collect();
    assert_eq!(outside.len(), 1, "only the logs directory in {root:?}");
    s.stop.send(()).unwrap();
    s.task.await.unwrap().unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

/// Files in `dir` whose content satisfies `done`, once there are `n` of them.
async fn logs_when(dir: &std::path::Path, n: usize, done: impl Fn(&str) -> bool) -> Vec<String> {
    let deadline = std::time::Instant::now() + REPLY_TIMEOUT;
    loop {
        let mut texts: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| std::fs::read_to_string(e.unwrap().path()).unwrap())
            .collect();
        texts.sort();
        if texts.len() == n && texts.iter().all(|t| done(t)) {
            return texts;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "expected {n} finished logs, have {texts:?}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn start_log_twice_within_a_second_gives_two_logs() {
    // Both names used to be LABEL-SECOND-ID.log: the second START_LOG got "File exists"
    // and no log at all.
    let dir = tempfile::tempdir().unwrap();
    let legacy = LegacyConfig {
        log_dir: Some(dir.path().to_path_buf()),
        ..LegacyConfig::default()
    };
    let s = start_with(Config::default(), legacy).await;
    let mut agent = Agent::connect(s.legacy).await;
    agent.send("START_LOG\nrun\n").await;
    agent.start().await;
    agent.step(&action(0)).await;
    agent.send("START_LOG\nrun\n").await;
    agent.step(&action(0)).await;
    agent.step(&action(0)).await;
    drop(agent);
    let texts = logs_when(dir.path(), 2, |t| !t.is_empty()).await;
    assert_eq!(
        texts,
        vec!["-0.01 ".to_string(), "-0.01 -0.01 ".to_string()]
    );
    s.stop.send(()).unwrap();
    s.task.await.unwrap().unwrap();
}

#[tokio::test]
async fn reward_logs_honour_the_disk_quota_shared_with_recordings() {
    use octopus_server::disk_quota::{DiskLimits, DiskQuota};
    let dir = tempfile::tempdir().unwrap();
    let record_dir = tempfile::tempdir().unwrap();
    let legacy = LegacyConfig {
        log_dir: Some(dir.path().to_path_buf()),
        ..LegacyConfig::default()
    };
    // Room for two rewards ("-0.01 " is 6 bytes) and two files in all.
    let quota = DiskQuota::new(DiskLimits {
        max_bytes: 12,
        max_files: 2,
        session_max_bytes: 12,
        session_max_files: 2,
    });
    let config = Config {
        record_dir: Some(record_dir.path().to_path_buf()),
        disk_quota: quota.clone(),
        ..Config::default()
    };
    let s = start_with(config, legacy).await;
    let mut agent = Agent::connect(s.legacy).await;
    agent.send("START_LOG\nfirst\n").await;
    agent.start().await;
    // Every step is answered; the log stops after the second.
    for _ in 0..5 {
        let (reward, _, observation) = agent.step(&action(0)).await;
        assert_eq!((reward, observation.len()), (-0.01, N_STATE));
    }
    // The second file of the quota, then none: START_LOG is refused quietly, the connection
    // goes on.
    agent.send("START_LOG\nsecond\n").await;
    agent.step(&action(0)).await;
    agent.send("START_LOG\nthird\n").await;
    agent.step(&action(0)).await;
    assert_eq!(quota.used().files, 2);
    // The quota is one budget with the recordings of protocol v1: no file is left for them.
    let (mut json, _) = json_session(s.json).await;
    let reply = json
        .request(json!({"type": "reset", "data": {"seed": 1}}))
        .await;
    let e = ok_data(&reply, "reset")["recording_error"]
        .as_str()
        .expect("recording_error")
        .to_string();
    assert!(e.contains("--record-max-files"), "{e}");
    drop(agent);
    let texts = logs_when(dir.path(), 2, |_| true).await;
    assert_eq!(texts, vec!["".to_string(), "-0.01 -0.01 ".to_string()]);
    assert_eq!(quota.used().bytes, 12);
    assert_eq!(std::fs::read_dir(record_dir.path()).unwrap().count(), 0);
    s.stop.send(()).unwrap();
    s.task.await.unwrap().unwrap();
}

#[tokio::test]
async fn a_legacy_schedule_steps_legacy_agents_as_make_with_that_schedule_does() {
    let legacy = LegacyConfig {
        schedule: Some(octopus_sim::Schedule::SymplecticEuler75),
        ..LegacyConfig::default()
    };
    let s = start_with(Config::default(), legacy).await;
    let mut agent = Agent::connect(s.legacy).await;
    let mut json = common::Client::connect(s.json).await;
    ok_data(
        &json
            .request(json!({"type": "make", "data": {
                "scene": "legacy-food", "schedule": "symplectic_euler_75"}}))
            .await,
        "make",
    );
    let reset = json
        .request(json!({"type": "reset", "data": {"seed": 0}}))
        .await;
    same_bits(
        &agent.start().await,
        &floats(&ok_data(&reset, "reset")["observation"]),
        "START vs reset",
    );
    // The default schedule, beside them, must come out different, or the check above
    // would hold whatever the legacy port integrates with.
    let (mut rk4, _) = json_session(s.json).await;
    let mut differs = false;
    for k in 0..20 {
        let a = action(k);
        let (_, _, obs) = agent.step(&a).await;
        same_bits(&obs, &json_step(&mut json, &a).await, &format!("step {k}"));
        let default = json_step(&mut rk4, &a).await;
        differs |= obs
            .iter()
            .zip(&default)
            .any(|(x, y)| x.to_bits() != y.to_bits());
    }
    assert!(
        differs,
        "symplectic Euler 75 gave the default RK4's trajectory"
    );
    let _ = s.stop.send(());
    tokio::time::timeout(REPLY_TIMEOUT, s.task)
        .await
        .expect("server stops")
        .expect("no panic")
        .expect("no error");
}
