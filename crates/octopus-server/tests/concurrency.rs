//! One session stepping a huge scene must not slow the others down: the
//! simulation runs on per-session threads, not on the async reactor.

mod common;

use common::{half_action, ok_data, TestServer};
use octopus_server::Config;
use serde_json::{json, Value};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Compartments of the huge inline scene: far beyond the built-ins (about a
/// dozen), so every step of it is slow.
const HUGE: usize = 1500;

// NOTE: a current-thread runtime on purpose: server and clients share one
// reactor thread, so simulation work done on the reactor would delay session
// B by whole steps of session A and fail the test.
#[tokio::test]
async fn a_huge_scene_does_not_stall_other_sessions() {
    let config = Config {
        max_compartments: 10_000,
        ..Config::default()
    };
    let server = TestServer::start(config).await;

    // Session A: an inline generated arm of HUGE compartments.
    // Twenty times finer integration for the same action duration: each
    // step is slow (hundreds of ms) and the arm stays stable.
    let mut huge = octopus_sim::ArmGenerator::with_compartments(HUGE).scene();
    huge.integrator.steps_per_action *= 20;
    huge.integrator.step /= 20.0;
    let text = huge.to_json_string();
    assert!(
        text.len() < octopus_server::limits::MAX_LINE_BYTES - 100,
        "scene JSON too long"
    );
    let scene: Value = serde_json::from_str(&text).expect("scene JSON");
    let mut a = server.connect().await;
    let t = Instant::now();
    let r = a
        .request(json!({"type": "make", "data": {"scene": scene}}))
        .await;
    let spec_a = ok_data(&r, "make")["spec"].clone();
    ok_data(
        &a.request(json!({"type": "reset", "data": {"seed": 1}}))
            .await,
        "reset",
    );
    let t = Instant::now().duration_since(t);
    let step_a = json!({"type": "step", "data": {"action": half_action(&spec_a)}});
    let t0 = Instant::now();
    let first = a.request(step_a.clone()).await;
    let one_huge_step = t0.elapsed();
    let d = ok_data(&first, "step");
    eprintln!(
        "first huge step: terminated {} truncated {} info {}",
        d["terminated"], d["truncated"], d["info"]
    );
    eprintln!("huge scene: make+reset {t:?}, one step {one_huge_step:?}");

    // Keep A's simulation thread busy for the whole measurement, timing
    // each of its steps.
    let stop = Arc::new(AtomicBool::new(false));
    let a_done = Arc::new(AtomicUsize::new(0));
    let busy = {
        let (stop, a_done) = (stop.clone(), a_done.clone());
        tokio::spawn(async move {
            let mut times = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let t = Instant::now();
                let r = a.request(step_a.clone()).await;
                if r.get("error").is_some() || r["data"]["terminated"] == true {
                    // The episode ended: start again, keep loading the thread.
                    ok_data(&a.request(json!({"type": "reset"})).await, "reset");
                    continue;
                }
                times.push(t.elapsed());
                a_done.fetch_add(1, Ordering::Relaxed);
            }
            times
        })
    };

    // Session B: a small scene; every request must stay fast. Measure until
    // A has finished at least two whole steps meanwhile.
    let mut b = server.connect().await;
    let mut worst = Duration::ZERO;
    let t = Instant::now();
    let r = b
        .request(json!({"type": "make", "data": {"scene": "food"}}))
        .await;
    worst = worst.max(t.elapsed());
    let spec_b = ok_data(&r, "make")["spec"].clone();
    ok_data(
        &b.request(json!({"type": "reset", "data": {"seed": 2}}))
            .await,
        "reset",
    );
    let step_b = json!({"type": "step", "data": {"action": half_action(&spec_b)}});
    let a_before = a_done.load(Ordering::Relaxed);
    let measured = Instant::now();
    let mut n = 0;
    while n < 20 || a_done.load(Ordering::Relaxed) < a_before + 3 {
        let t = Instant::now();
        let r = b.request(step_b.clone()).await;
        if r.get("error").is_some() {
            ok_data(&b.request(json!({"type": "reset"})).await, "reset");
        }
        worst = worst.max(t.elapsed());
        n += 1;
        assert!(
            measured.elapsed() < Duration::from_secs(60),
            "session A made no progress"
        );
    }
    stop.store(true, Ordering::Relaxed);
    let a_times = busy.await.expect("session A task");
    let longest_a = a_times.iter().copied().max().unwrap_or_default();
    eprintln!(
        "small scene: {n} requests, worst latency {worst:?}; huge scene: {} steps, longest {longest_a:?}",
        a_times.len()
    );
    // Generous bounds: typical latencies are a few milliseconds. With the
    // simulation on the reactor, some request of B would wait for most of a
    // step of A, which the relative bound catches when A's steps are long
    // enough to tell apart from noise.
    assert!(
        worst < Duration::from_secs(1),
        "a small-scene request took {worst:?} while another session stepped a huge scene"
    );
    if longest_a >= Duration::from_millis(100) {
        assert!(
            worst < longest_a / 2,
            "a small-scene request took {worst:?}, comparable to a huge-scene step ({longest_a:?})"
        );
    }
    server.shutdown().await;
}
