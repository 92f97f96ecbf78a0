//! Evaluation mode against an in-process server: forbidden commands, seeds,
//! secrecy, think-time and disconnect aborts, and the results log.

mod common;

use common::{assert_valid, err_code, load_schema, ok_data, Client, TestServer};
use octopus_server::evaluate::log::{read_log, LogLine};
use octopus_server::evaluate::seeds::episode_seed;
use octopus_server::evaluate::suite::Suite;
use octopus_server::evaluate::{Evaluation, EvaluationMode};
use octopus_server::server::ServeOptions;
use octopus_server::Config;
use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const SECRET: &str = "TOPSECRET-4f1c9a";

/// Where score tables go, readable by the test.
#[derive(Clone, Default)]
struct Sink(Arc<Mutex<Vec<u8>>>);

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

struct Fixture {
    server: TestServer,
    log: PathBuf,
    out: Sink,
    suite: Suite,
    _dir: tempfile::TempDir,
}

/// A suite of two small randomised scenes, `episodes` each, 3 actions per
/// episode, and the given think-time limit.
async fn start(episodes: u32, think_ms: u64) -> Fixture {
    start_logging_to(episodes, think_ms, None).await
}

/// As [`start`], with the results log at `log` instead of a fresh file.
async fn start_logging_to(episodes: u32, think_ms: u64, log: Option<PathBuf>) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("suite.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"t\"\nepisodes = {episodes}\nthink_time_ms = {think_ms}\nmax_steps = 3\n\
             secret = \"{SECRET}\"\n\
             [[scenes]]\nscene = \"arm-3\"\nrandomize = {{ base_angle = [-0.3, 0.3] }}\n\
             [[scenes]]\nscene = \"arm-2\"\nlabel = \"two\"\nrandomize = {{ base_angle = [-0.3, 0.3] }}\n"
        ),
    )
    .unwrap();
    let suite = Suite::load(&path).unwrap();
    let log = log.unwrap_or_else(|| dir.path().join("results.jsonl"));
    let out = Sink::default();
    let eval = Evaluation::new(
        suite.clone(),
        octopus_server::evaluate::log::ResultsLog::open(&log).unwrap(),
        Box::new(out.clone()),
    )
    .unwrap();
    let options = ServeOptions {
        evaluation: Some(EvaluationMode(Arc::new(eval))),
        ..ServeOptions::default()
    };
    Fixture {
        server: TestServer::start_with(Config::default(), options).await,
        log,
        out,
        suite,
        _dir: dir,
    }
}

fn hello(agent: &str) -> Value {
    json!({"type": "hello", "data": {"protocol": 1, "agent": agent}})
}

fn action(n: usize) -> Value {
    json!({"type": "step", "data": {"action": vec![0.3; n]}})
}

fn action_size(started: &Value) -> usize {
    started["spec"]["action_space"]["shape"][0]
        .as_u64()
        .unwrap() as usize
}

/// Plays the whole suite; returns every reply line and the started observations.
async fn play(c: &mut Client, agent: &str) -> (Vec<String>, Vec<Value>) {
    let mut lines = Vec::new();
    c.send(&hello(agent)).await;
    let line = c.recv_line().await.unwrap();
    let reply: Value = serde_json::from_str(&line).unwrap();
    lines.push(line);
    let mut started = ok_data(&reply, "hello")["evaluation"]["started"].clone();
    let mut observations = vec![started["observation"].clone()];
    loop {
        c.send(&action(action_size(&started))).await;
        let line = c.recv_line().await.unwrap();
        let reply: Value = serde_json::from_str(&line).unwrap();
        lines.push(line);
        let ev = &ok_data(&reply, "step")["evaluation"];
        if ev.get("done").is_some() {
            break;
        }
        if let Some(s) = ev.get("started") {
            started = s.clone();
            observations.push(started["observation"].clone());
        }
    }
    (lines, observations)
}

fn episodes(log: &Path) -> Vec<octopus_server::evaluate::log::EpisodeRecord> {
    let (lines, bad) = read_log(log).unwrap();
    assert!(bad.is_empty(), "unparseable lines {bad:?}");
    lines
        .into_iter()
        .filter_map(|l| match l {
            LogLine::Episode(e) => Some(e),
            LogLine::Summary(_) => None,
        })
        .collect()
}

/// Waits until the log has `n` lines (the handler writes on disconnect).
async fn wait_for_lines(log: &Path, n: usize) -> Vec<LogLine> {
    for _ in 0..200 {
        let (lines, _) = read_log(log).unwrap();
        if lines.len() >= n {
            return lines;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!(
        "the log never reached {n} lines: {:?}",
        std::fs::read_to_string(log)
    );
}

#[tokio::test]
async fn forbidden_commands_are_refused_and_change_nothing() {
    let f = start(2, 10_000).await;
    let mut c = f.server.connect().await;
    // Before hello: nothing but hello (and close) is served.
    err_code(&c.request(action(9)).await, "no_episode");
    err_code(&c.request(json!({"type": "make"})).await, "forbidden");
    let r = c.request(hello("tester")).await;
    let ev = &ok_data(&r, "hello")["evaluation"];
    assert_eq!(ev["agent"], "tester");
    assert_eq!(ev["plan"]["scenes"][1]["scene"], "two");
    let first = ev["started"]["observation"].clone();
    for req in [
        json!({"type": "make", "data": {"scene": "food"}}),
        json!({"type": "reset", "data": {"seed": 1}}),
        json!({"type": "reset"}),
        json!({"type": "get_state"}),
    ] {
        let msg = err_code(&c.request(req.clone()).await, "forbidden").to_string();
        assert!(msg.contains("not allowed on an evaluation server"), "{msg}");
    }
    // set_state needs a parseable state to get as far as the refusal.
    let state = octopus_sim::Env::new(octopus_sim::Scene::builtin("arm-3").unwrap())
        .unwrap()
        .state();
    let r = c
        .request(json!({"type": "set_state", "data": {"state": state}}))
        .await;
    err_code(&r, "forbidden");
    let r = c.request(json!({"type": "observe"})).await;
    let data = ok_data(&r, "observe");
    assert_eq!(
        data["observation"], first,
        "refused commands changed the state"
    );
    assert_eq!(data["evaluation"]["step"], 0);
    assert!(
        data["evaluation"].get("started").is_none(),
        "started is sent once"
    );
    let r = c.request(action(9)).await;
    assert_eq!(ok_data(&r, "step")["evaluation"]["step"], 1);
    let r = c.request(json!({"type": "spec"})).await;
    assert_eq!(ok_data(&r, "spec")["spec"]["scene"], "arm-3");
    // A wrong action is refused and the agent may retry.
    err_code(&c.request(action(2)).await, "bad_action");
    let r = c.request(action(9)).await;
    assert_eq!(ok_data(&r, "step")["evaluation"]["step"], 2);
}

#[tokio::test]
async fn seeds_are_shared_by_agents_and_differ_between_episodes() {
    let f = start(3, 10_000).await;
    let mut a = f.server.connect().await;
    let mut b = f.server.connect().await;
    let (_, obs_a) = play(&mut a, "a").await;
    let (_, obs_b) = play(&mut b, "b").await;
    assert_eq!(obs_a.len(), 6);
    assert_eq!(obs_a, obs_b, "both agents meet the same episodes");
    for i in 0..3 {
        for j in 0..i {
            assert_ne!(obs_a[i], obs_a[j], "episodes {i} and {j} start alike");
        }
    }
    let eps = episodes(&f.log);
    assert_eq!(eps.len(), 12);
    let hashes = |agent: &str| -> Vec<String> {
        eps.iter()
            .filter(|e| e.agent == agent)
            .map(|e| e.seed_hash.clone())
            .collect()
    };
    assert_eq!(hashes("a"), hashes("b"));
    let mut unique = hashes("a");
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), 6, "every episode has its own seed");
}

#[tokio::test]
async fn the_secret_and_the_seeds_never_reach_the_wire() {
    let f = start(2, 10_000).await;
    let mut c = f.server.connect().await;
    let (mut lines, _) = play(&mut c, "spy").await;
    for req in [
        json!({"type": "reset", "data": {"seed": 1}}),
        json!({"type": "get_state"}),
        json!({"type": "observe"}),
        json!({"type": "step", "data": {"action": [0.5]}}),
        json!({"type": "hello", "data": {"protocol": 1}}),
    ] {
        c.send(&req).await;
        lines.push(c.recv_line().await.unwrap());
    }
    let mut needles = vec![SECRET.to_string()];
    for s in &f.suite.scenes {
        for e in 0..s.episodes {
            let seed = episode_seed(&f.suite.secret, &f.suite.name, &s.label, e);
            needles.push(seed.to_string());
        }
    }
    let log = std::fs::read_to_string(&f.log).unwrap();
    for needle in &needles {
        for line in &lines {
            assert!(
                !line.contains(needle.as_str()),
                "{needle} on the wire: {line}"
            );
        }
        assert!(!log.contains(needle.as_str()), "{needle} in the log");
    }
    // The replies of evaluation mode follow the schema.
    let schema = load_schema("reply.schema.json");
    for line in &lines {
        assert_valid(&schema, &serde_json::from_str(line).unwrap(), line);
    }
}

#[tokio::test]
async fn a_late_step_aborts_the_episode_and_the_suite_moves_on() {
    // Generous margins: the machine may be loaded, and the first step must be on time.
    let f = start(2, 600).await;
    let mut c = f.server.connect().await;
    let r = c.request(hello("slow")).await;
    let n = action_size(&ok_data(&r, "hello")["evaluation"]["started"]);
    let r = c.request(action(n)).await;
    ok_data(&r, "step");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    // The abort is on disk before the agent says anything.
    let lines = wait_for_lines(&f.log, 1).await;
    let LogLine::Episode(e) = &lines[0] else {
        panic!("{lines:?}")
    };
    assert_eq!(e.result.abort_reason.as_deref(), Some("think_time"));
    assert_eq!(e.result.steps, 1);
    assert!(e.result.aborted && !e.result.truncated);
    let msg = err_code(&c.request(action(n)).await, "think_time_exceeded").to_string();
    assert!(msg.contains("600 ms"), "{msg}");
    let r = c.request(json!({"type": "observe"})).await;
    let ev = &ok_data(&r, "observe")["evaluation"];
    assert_eq!(ev["finished"]["aborted"], true);
    assert_eq!(ev["finished"]["episode"], 0);
    assert_eq!(ev["started"]["episode"], 1);
    assert_eq!(ev["episode"], 1);
    // The next episode plays normally, with a fresh clock.
    let r = c.request(action(n)).await;
    assert_eq!(ok_data(&r, "step")["evaluation"]["step"], 1);
    assert_eq!(episodes(&f.log).len(), 1);
}

#[tokio::test]
async fn a_disconnect_aborts_the_episode_and_records_the_rest() {
    let f = start(2, 10_000).await;
    let mut c = f.server.connect().await;
    let r = c.request(hello("quitter")).await;
    let n = action_size(&ok_data(&r, "hello")["evaluation"]["started"]);
    for _ in 0..2 {
        ok_data(&c.request(action(n)).await, "step");
    }
    drop(c);
    let lines = wait_for_lines(&f.log, 5).await;
    let eps = episodes(&f.log);
    assert_eq!(eps.len(), 4, "one line per scheduled episode");
    assert_eq!(eps[0].result.abort_reason.as_deref(), Some("disconnect"));
    assert_eq!(eps[0].result.steps, 2);
    // Two actions at the floor of -0.01 are missing: the score is lower.
    assert!((eps[0].result.score - (eps[0].result.return_ - 0.01)).abs() < 1e-12);
    for e in &eps[1..] {
        assert_eq!(e.result.abort_reason.as_deref(), Some("not_played"));
        assert_eq!(e.result.steps, 0);
        assert!((e.result.score - -0.03).abs() < 1e-12, "{}", e.result.score);
    }
    let LogLine::Summary(s) = &lines[4] else {
        panic!("{lines:?}")
    };
    assert!(!s.complete);
    assert_eq!(s.score.scenes[0].aborted, 2);
    let table = String::from_utf8(f.out.0.lock().unwrap().clone()).unwrap();
    assert!(table.contains("incomplete"), "{table}");
}

#[tokio::test]
async fn a_results_log_that_cannot_be_written_closes_the_session() {
    // Every write to /dev/full fails with ENOSPC.
    if !Path::new("/dev/full").exists() {
        eprintln!("skipped: no /dev/full");
        return;
    }
    let f = start_logging_to(2, 10_000, Some(PathBuf::from("/dev/full"))).await;
    let mut c = f.server.connect().await;
    let r = c.request(hello("unlucky")).await;
    let n = action_size(&ok_data(&r, "hello")["evaluation"]["started"]);
    // The first episode ends at its third action, and its line cannot be written.
    ok_data(&c.request(action(n)).await, "step");
    ok_data(&c.request(action(n)).await, "step");
    let r = c.request(action(n)).await;
    let msg = err_code(&r, "internal");
    assert!(msg.contains("results log"), "{msg}");
    assert!(c.recv_line().await.is_none(), "the session is closed");
    // The run is reported incomplete, never done.
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    loop {
        let table = String::from_utf8(f.out.0.lock().unwrap().clone()).unwrap();
        if table.contains("incomplete") {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "no table: {table:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn every_finished_episode_is_one_complete_log_line() {
    let f = start(2, 10_000).await;
    let mut c = f.server.connect().await;
    let (lines, _) = play(&mut c, "full").await;
    let last: Value = serde_json::from_str(lines.last().unwrap()).unwrap();
    let done = last["data"]["evaluation"]["done"].clone();
    let (log, bad) = read_log(&f.log).unwrap();
    assert!(bad.is_empty());
    assert_eq!(log.len(), 5);
    for (i, line) in log[..4].iter().enumerate() {
        let LogLine::Episode(e) = line else {
            panic!("line {i}: {line:?}")
        };
        assert_eq!(
            (e.result.scene_index, e.result.episode),
            (i / 2, (i % 2) as u32)
        );
        assert_eq!(e.agent, "full");
        assert_eq!(e.suite, "t");
        assert_eq!(e.result.steps, 3);
        assert!(e.result.truncated && !e.result.aborted);
        assert_eq!(e.result.score, e.result.return_);
        assert_eq!(e.seed_hash.len(), 64);
        let think = e.think_ms.expect("think time of three steps");
        assert!(think.min <= think.mean && think.mean <= think.max);
        assert!(e.wall_ms >= think.max);
    }
    let LogLine::Summary(s) = &log[4] else {
        panic!("{:?}", log[4])
    };
    assert!(s.complete);
    assert_eq!(serde_json::to_value(&s.score).unwrap(), done);
    assert_eq!(s.score.scenes.len(), 2);
    assert_eq!(s.score.scenes[1].scene, "two");
    let table = String::from_utf8(f.out.0.lock().unwrap().clone()).unwrap();
    assert!(
        table.contains("agent full") && table.contains("total"),
        "{table}"
    );
    // After the suite: stepping is over, close works.
    err_code(&c.request(action(9)).await, "episode_over");
    let r = c.request(json!({"type": "close"})).await;
    ok_data(&r, "close");
}
