//! The `octopus` binary end to end: flags, the first stdout line, signals
//! and exit codes.

use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::Served;

fn octopus() -> Command {
    Command::new(env!("CARGO_BIN_EXE_octopus"))
}

impl Served {
    fn connect(&self) -> (BufReader<TcpStream>, TcpStream) {
        let s = TcpStream::connect(&self.addr).expect("connect");
        s.set_read_timeout(Some(Duration::from_secs(30)))
            .expect("timeout");
        (BufReader::new(s.try_clone().expect("clone")), s)
    }

    fn signal(&self, sig: &str) {
        let status = Command::new("kill")
            .args([sig, &self.child.id().to_string()])
            .status()
            .expect("run kill");
        assert!(status.success());
    }

    /// Waits for the exit and returns the code.
    fn wait(mut self) -> Option<i32> {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if let Some(status) = self.child.try_wait().expect("wait") {
                return status.code();
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("octopus did not exit after the signal");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn request(r: &mut BufReader<TcpStream>, w: &mut TcpStream, v: Value) -> Value {
    writeln!(w, "{v}").expect("write");
    let mut line = String::new();
    r.read_line(&mut line).expect("read");
    serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line:?}"))
}

#[test]
fn serve_prints_the_address_and_stops_on_sigterm() {
    let served = Served::start(&["--log-level", "warn"]);
    let (mut r, mut w) = served.connect();
    let reply = request(
        &mut r,
        &mut w,
        json!({"id": 1, "type": "hello", "data": {"protocol": 1}}),
    );
    assert_eq!(reply["data"]["server"], "octopus-arm");
    served.signal("-TERM");
    let mut line = String::new();
    r.read_line(&mut line).expect("read");
    let v: Value = serde_json::from_str(&line).expect("json");
    assert_eq!(v["error"]["code"], "shutting_down");
    assert_eq!(served.wait(), Some(0));
}

#[test]
fn sigint_also_stops_it() {
    let served = Served::start(&[]);
    served.signal("-INT");
    assert_eq!(served.wait(), Some(0));
}

/// The scheduling policy (`/proc/PID/task/TID/stat` field 41) of each of the server's
/// simulation workers, once all have set theirs away from `SCHED_OTHER` (0), or `None` when
/// the deadline passes first.
#[cfg(target_os = "linux")]
fn worker_policies(pid: u32, deadline: Instant) -> Option<Vec<u32>> {
    loop {
        let mut policies = Vec::new();
        for task in std::fs::read_dir(format!("/proc/{pid}/task"))
            .ok()?
            .flatten()
        {
            let dir = task.path();
            let comm = std::fs::read_to_string(dir.join("comm")).unwrap_or_default();
            if !comm.starts_with("octopus-sim-") {
                continue;
            }
            let stat = std::fs::read_to_string(dir.join("stat")).unwrap_or_default();
            // Fields after the command name, which is in parentheses and may hold spaces.
            let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
            let policy = after
                .split_whitespace()
                .nth(38)
                .and_then(|f| f.parse().ok());
            policies.push(policy.unwrap_or(0));
        }
        if !policies.is_empty() && policies.iter().all(|&p| p != 0) {
            return Some(policies);
        }
        if Instant::now() > deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(target_os = "linux")]
#[test]
fn worker_priority_idle_puts_every_simulation_worker_in_sched_idle() {
    let served = Served::start(&["--worker-priority", "idle", "--sim-threads", "2"]);
    let deadline = Instant::now() + Duration::from_secs(120);
    let policies = worker_policies(served.child.id(), deadline);
    // SCHED_IDLE is 5; a kernel that refused it leaves the workers at SCHED_OTHER (0).
    assert_eq!(policies, Some(vec![5, 5]));
    served.signal("-TERM");
    assert_eq!(served.wait(), Some(0));
}

/// With as many simulation workers as CPUs (the default, where no CPU quota says fewer),
/// each keeps to a CPU of its own.
#[cfg(target_os = "linux")]
#[test]
fn one_simulation_worker_per_cpu_keeps_to_its_own_cpu() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // Pinned only when the workers are exactly the CPUs the process may use (a CPU quota
    // can make them fewer).
    let pinned = cores > 1 && octopus_server::thread_priority::worker_cpus(cores).is_some();
    let served = Served::start(&[]);
    let deadline = Instant::now() + Duration::from_secs(120);
    let allowed = loop {
        let mut lists = Vec::new();
        for task in std::fs::read_dir(format!("/proc/{}/task", served.child.id()))
            .unwrap()
            .flatten()
        {
            let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
            if comm.starts_with("octopus-sim-") {
                let status =
                    std::fs::read_to_string(task.path().join("status")).unwrap_or_default();
                let list = status
                    .lines()
                    .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
                    .map(|v| v.trim().to_string());
                lists.push(list.unwrap_or_default());
            }
        }
        // NOTE: each worker pins itself once it runs, so a list may still read "0-1" just
        // after the thread appears: wait until every worker has one CPU (or the deadline).
        let settled = lists.len() == cores && lists.iter().all(|l| l.parse::<usize>().is_ok());
        if settled || (lists.len() == cores && !pinned) || Instant::now() > deadline {
            break lists;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(allowed.len(), cores, "{allowed:?}");
    if pinned {
        let mut distinct = allowed.clone();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), cores, "{allowed:?}");
        for list in &allowed {
            assert!(list.parse::<usize>().is_ok(), "one CPU each: {allowed:?}");
        }
    }
    served.signal("-TERM");
    assert_eq!(served.wait(), Some(0));
}

#[test]
fn flags_reach_the_server() {
    let served = Served::start(&[
        "--scene",
        "target",
        "--max-connections",
        "3",
        "--idle-timeout",
        "0",
        "--max-compartments",
        "50",
        "--max-food",
        "7",
        "--max-targets",
        "8",
        "--max-batch",
        "5",
        "--sim-threads",
        "1",
    ]);
    let (mut r, mut w) = served.connect();
    let d = request(
        &mut r,
        &mut w,
        json!({"type": "hello", "data": {"protocol": 1}}),
    )["data"]
        .clone();
    assert_eq!(d["default_scene"], "target");
    assert_eq!(
        d["limits"],
        json!({"max_line_bytes": 1048576, "max_compartments": 50, "max_food": 7,
               "max_targets": 8, "max_connections": 3, "idle_timeout_s": 0, "max_batch": 5})
    );
    let over = request(
        &mut r,
        &mut w,
        json!({"type": "make", "data": {"count": 6}}),
    );
    assert_eq!(over["error"]["code"], "too_large", "{over}");
    let made = request(
        &mut r,
        &mut w,
        json!({"type": "make", "data": {"count": 5}}),
    );
    assert_eq!(made["data"]["count"], 5, "{made}");
    let spec = request(&mut r, &mut w, json!({"type": "make"}))["data"]["spec"].clone();
    assert_eq!(spec["scene"], "target");
    served.signal("-TERM");
    assert_eq!(served.wait(), Some(0));
}

#[test]
fn unknown_default_scene_is_a_usage_error() {
    let out = octopus()
        .args(["serve", "--port", "0", "--scene", "kraken"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        out.stdout.is_empty(),
        "nothing on stdout before the listening line"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("kraken") && err.contains("food"), "{err}");
}

#[test]
fn bad_flags_are_usage_errors() {
    for args in [
        &["serve", "--port", "70000"][..],
        &["serve", "--max-connections", "0"],
        &["serve", "--nope"],
    ] {
        let out = octopus().args(args).output().expect("run");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
    }
}

/// `OCTOPUS_SIMD` caps the kernels' SIMD level; a value that names none is a usage error
/// at startup, not a silent fallback.
#[test]
fn an_unknown_simd_cap_is_a_usage_error() {
    let out = octopus()
        .arg("scenes")
        .env("OCTOPUS_SIMD", "sse9")
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("OCTOPUS_SIMD") && err.contains("\"sse9\"") && err.contains("avx512"),
        "{err}"
    );
    let out = octopus()
        .arg("scenes")
        .env("OCTOPUS_SIMD", "AVX2")
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(0), "names are read case-blind");
    let help = octopus().arg("--help").output().expect("run");
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(help.contains("OCTOPUS_SIMD=portable|avx2|avx512"), "{help}");
}

#[test]
fn binding_beyond_loopback_needs_a_token() {
    let out = octopus()
        .args(["serve", "--port", "0", "--bind", "0.0.0.0"])
        .env_remove("OCTOPUS_TOKEN")
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty(), "it never started listening");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("requires an access token"), "{err}");
}

#[test]
fn the_token_can_come_from_the_environment() {
    let served = Served::start_with_env(&["--log-level", "warn"], &[("OCTOPUS_TOKEN", "from-env")]);
    let s = TcpStream::connect(&served.addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(30)))
        .expect("timeout");
    let (mut r, mut w) = (BufReader::new(s.try_clone().expect("clone")), s);
    let v = request(&mut r, &mut w, serde_json::json!({"type": "make"}));
    assert_eq!(v["error"]["code"], "unauthorized");
    let v = request(
        &mut r,
        &mut w,
        serde_json::json!({"type": "hello", "data": {"protocol": 1, "token": "from-env"}}),
    );
    assert_eq!(v["type"], "hello");
}

#[test]
fn port_in_use_is_a_runtime_error() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = taken.local_addr().expect("addr").port().to_string();
    let out = octopus()
        .args(["serve", "--port", &port])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot listen"));
}

#[test]
fn help_lists_the_flags_and_scenes_lists_names() {
    let out = octopus().args(["serve", "--help"]).output().expect("run");
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--bind",
        "--port",
        "--scene",
        "--log-level",
        "--max-connections",
        "--idle-timeout",
        "--max-compartments",
        "--max-food",
        "--max-targets",
    ] {
        assert!(help.contains(flag), "{flag} missing from help");
    }
    assert!(help.contains("7350"));
    let out = octopus().arg("scenes").output().expect("run");
    assert!(out.status.success());
    // One scene per line: the name, a tab, what it is.
    let names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| l.split('\t').next().unwrap_or_default().to_string())
        .collect();
    let mut expected: Vec<&str> = octopus_sim::BUILTIN_SCENES.to_vec();
    expected.push("arm-N");
    assert_eq!(names, expected);
}

#[test]
fn a_bad_suite_is_a_usage_error_and_the_secret_stays_out_of_messages() {
    let dir = std::env::temp_dir().join(format!("octopus-cli-suite-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let suite = dir.join("suite.toml");
    let log = dir.join("results.jsonl");
    std::fs::write(
        &suite,
        "name = \"s\"\nepisodes = 1\nthink_time_ms = 10\nsecret = \"hush-77\"\n\
         [[scenes]]\nscene = \"kraken\"\n",
    )
    .expect("write");
    let (suite_arg, log_arg) = (suite.to_str().expect("utf8"), log.to_str().expect("utf8"));
    let out = octopus()
        .args([
            "serve",
            "--port",
            "0",
            "--evaluate",
            suite_arg,
            "--results",
            log_arg,
        ])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("scenes[0].scene") && err.contains("kraken"),
        "{err}"
    );
    assert!(!err.contains("hush-77"), "{err}");
    // --evaluate and --results come together.
    let out = octopus()
        .args(["serve", "--port", "0", "--evaluate", suite_arg])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    // An empty log has no runs, which is an error with a message (not a silent success);
    // a missing one is a runtime error too.
    std::fs::write(&log, "").expect("write");
    let out = octopus()
        .args(["evaluate-summary", log_arg])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no results lines"));
    let out = octopus()
        .args(["evaluate-summary", dir.join("none").to_str().expect("utf8")])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(1));
    let _ = std::fs::remove_dir_all(&dir);
}
