//! Resource governance (docs/ROBUSTNESS.md, "Resource governance"): budgets refuse what
//! does not fit before anything is built, a request is cut off at its CPU budget, a client
//! that leaves cancels its work and frees its slot, heavy clients do not starve light
//! ones, unauthenticated clients cannot hold the server, and shutdown is bounded.
//!
//! Every wait is on an event (a reply, a closed socket, a count reaching a value) with a
//! generous deadline; nothing asserts how long something took, except lower bounds (which
//! load can only lengthen).

mod common;

use common::{err_code, ok_data, Client, TestServer};
use octopus_server::limits::{AccessToken, MAX_INDIVISIBLE_SECONDS, REFUSAL_DELAY};
use octopus_server::Config;
use octopus_sim::scene::IntegratorKind;
use octopus_sim::{ArmGenerator, EnvCost, SceneCatalogue};
use serde_json::{json, Value};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// Long enough for any event on a loaded machine; only a hang reaches it.
const EVENTUALLY: Duration = Duration::from_secs(120);

async fn eventually<F, Fut>(what: &str, mut check: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let wait = async {
        while !check().await {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    };
    tokio::time::timeout(EVENTUALLY, wait)
        .await
        .unwrap_or_else(|_| panic!("timed out waiting until {what}"));
}

fn inline_arm(compartments: usize, method: &str, steps_per_action: u32) -> Value {
    let scene = octopus_sim::Scene::builtin(&format!("arm-{compartments}")).unwrap();
    let mut v: Value = serde_json::from_str(&scene.to_json_string()).unwrap();
    v["integrator"]["method"] = json!(method);
    v["integrator"]["steps_per_action"] = json!(steps_per_action);
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn makes_over_the_memory_budgets_are_refused_with_the_estimate() {
    let config = Config {
        max_memory: 512 << 20,
        max_session_memory: 64 << 20,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    // 64 arm-400 environments are about 35 MiB: over the session's 64 MiB with
    // the replies; a batch of 4 fits.
    let reply = c
        .request(json!({"id": 1, "type": "make", "data": {"scene": "arm-400", "count": 200}}))
        .await;
    let msg = err_code(&reply, "over_budget");
    assert!(msg.contains("a batch of 200 environments"), "{msg}");
    assert!(msg.contains("needs an estimated"), "{msg}");
    assert!(msg.contains("at most 64.0 MiB"), "{msg}");
    let reply = c
        .request(json!({"id": 2, "type": "make", "data": {"scene": "arm-400", "count": 4}}))
        .await;
    ok_data(&reply, "make");
    // The session is usable after a refusal.
    let reply = c
        .request(json!({"id": 3, "type": "reset", "data": {"seed": 1}}))
        .await;
    ok_data(&reply, "reset");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refusals_for_cost_are_held_back_so_a_retry_loop_runs_slowly() {
    let config = Config {
        max_session_memory: 64 << 20,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let tries = 5;
    let started = std::time::Instant::now();
    for id in 0..tries {
        let reply = c
            .request(json!({"id": id, "type": "make", "data": {"scene": "arm-400", "count": 200}}))
            .await;
        err_code(&reply, "over_budget");
    }
    // A lower bound, which a loaded machine can only lengthen: every refusal waited.
    let elapsed = started.elapsed();
    assert!(
        elapsed >= REFUSAL_DELAY * tries,
        "{tries} refusals in {elapsed:?}, each should be held back {REFUSAL_DELAY:?}"
    );
    // The connection serves the next request that fits.
    let reply = c
        .request(json!({"id": 9, "type": "make", "data": {"scene": "arm-400", "count": 4}}))
        .await;
    ok_data(&reply, "make");
    server.shutdown().await;
}

/// Compartments of an arm whose single ROS2 step the cost model puts over
/// [`MAX_INDIVISIBLE_SECONDS`] (about 0.3 s): far past the default limit of 1,000, so only
/// a server whose operator raised `--max-compartments` (and offers such a scene) can meet it.
const INDIVISIBLE_COMPARTMENTS: usize = 150_000;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_integrator_step_too_long_to_divide_is_refused_up_front() {
    // An operator's scene: a ROS2 arm so long that one integrator step (the unit the
    // executor cannot cut) is estimated over the limit, while a whole action (one step) is
    // within the per-request CPU budget, so only the indivisible-unit rule refuses it.
    let mut scene = ArmGenerator::with_compartments(INDIVISIBLE_COMPARTMENTS).scene();
    scene.integrator.method = IntegratorKind::Ros2;
    scene.integrator.steps_per_action = 1;
    let cost = EnvCost::of(&scene);
    let config = Config {
        max_compartments: INDIVISIBLE_COMPARTMENTS,
        ..Config::default()
    };
    assert!(
        cost.ns_per_integrator_step * 1e-9 > MAX_INDIVISIBLE_SECONDS,
        "the scene is divisible ({} ns per step): the test proves nothing",
        cost.ns_per_integrator_step
    );
    assert!(cost.ns_per_action() * 1e-9 < config.max_step_time.as_secs_f64());
    let mut catalogue = SceneCatalogue::new();
    catalogue
        .add_file(Path::new("long-ros2.json"), &scene.to_json_string())
        .unwrap();
    drop(scene);
    let config = Config {
        scenes: Arc::new(catalogue),
        ..config
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    ok_data(
        &c.request(json!({"id": 1, "type": "make", "data": {"scene": "food"}}))
            .await,
        "make",
    );
    ok_data(
        &c.request(json!({"id": 2, "type": "reset", "data": {"seed": 3}}))
            .await,
        "reset",
    );
    let before = c.request(json!({"id": 3, "type": "observe"})).await;
    let reply = c
        .request(json!({"id": 4, "type": "make", "data": {"scene": "long-ros2"}}))
        .await;
    let msg = err_code(&reply, "over_budget");
    assert!(msg.contains("for one integrator step"), "{msg}");
    assert!(msg.contains("cannot be divided"), "{msg}");
    // Refused before anything was built or swapped in: the previous environment is kept,
    // as it was, and steps.
    let after = c.request(json!({"id": 5, "type": "observe"})).await;
    assert_eq!(before["data"], after["data"]);
    ok_data(
        &c.request(json!({"id": 6, "type": "step", "data": {"action": vec![0.5; 36]}}))
            .await,
        "step",
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_compartment_ros2_batch_is_admitted_with_its_banded_jacobian() {
    // Once refused for its indivisible step (a dense Jacobian of 8,000 unknowns); the banded
    // Jacobian makes one step a few milliseconds and a few megabytes per environment.
    let scene = inline_arm(1000, "ros2", 25);
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let reply = c
        .request(json!({"id": 1, "type": "make", "data": {"scene": scene, "count": 3}}))
        .await;
    let spec = ok_data(&reply, "make")["spec"].clone();
    ok_data(
        &c.request(json!({"id": 2, "type": "reset", "data": {"seed": 5}}))
            .await,
        "reset",
    );
    let n = common::action_len(&spec);
    let actions = vec![vec![0.5; n]; 3];
    let reply = c
        .request(json!({"id": 3, "type": "step", "data": {"actions": actions}}))
        .await;
    ok_data(&reply, "step");
    server.shutdown().await;
}

/// A scene whose step is estimated well under a 5 ms budget (so admitted), but which takes
/// far longer: dopri5 at tight tolerances takes far more steps than its nominal count.
fn over_its_budget() -> Value {
    let mut scene = inline_arm(200, "dopri5", 1);
    scene["integrator"]["rtol"] = json!(1e-13);
    scene["integrator"]["atol"] = json!(1e-13);
    scene["integrator"]["step"] = json!(5.0);
    scene
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_step_over_its_cpu_budget_is_cut_off_and_the_episode_ends() {
    // NOTE: CPU time, so load cannot lengthen the step, but a faster host shortens it: with
    // 50 ms the step below sometimes finished in budget on a fast guest (the step takes
    // tens of milliseconds there). 5 ms leaves it an order of magnitude over.
    let config = Config {
        max_step_time: Duration::from_millis(5),
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let scene = over_its_budget();
    let reply = c
        .request(json!({"id": 1, "type": "make", "data": {"scene": scene}}))
        .await;
    let spec = ok_data(&reply, "make")["spec"].clone();
    ok_data(
        &c.request(json!({"id": 2, "type": "reset", "data": {"seed": 0}}))
            .await,
        "reset",
    );
    let before = c.request(json!({"id": 3, "type": "observe"})).await;
    let n = common::action_len(&spec);
    let reply = c
        .request(json!({"id": 4, "type": "step", "data": {"action": vec![1.0; n]}}))
        .await;
    let msg = err_code(&reply, "deadline_exceeded");
    assert!(msg.contains("CPU budget"), "{msg}");
    // The state is as before the step, and the episode is over.
    let after = c.request(json!({"id": 5, "type": "observe"})).await;
    assert_eq!(before["data"], after["data"]);
    let reply = c
        .request(json!({"id": 6, "type": "step", "data": {"action": vec![0.0; n]}}))
        .await;
    err_code(&reply, "episode_over");
    ok_data(&c.request(json!({"id": 7, "type": "reset"})).await, "reset");
    server.shutdown().await;
}

/// A batched step over its budget, its blocks stepped by two parts at once: every part
/// stops, the environment each was stepping is back where it was, every episode is over
/// (autoreset disabled: the next step is refused), and a reset starts them again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_batched_step_over_its_cpu_budget_ends_every_episode() {
    let config = Config {
        max_step_time: Duration::from_millis(5),
        sim_threads: 2,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let scene = over_its_budget();
    let data = json!({"scene": scene, "count": 3, "autoreset": "disabled"});
    let reply = c
        .request(json!({"id": 1, "type": "make", "data": data}))
        .await;
    let spec = ok_data(&reply, "make")["spec"].clone();
    ok_data(
        &c.request(json!({"id": 2, "type": "reset", "data": {"seed": 0}}))
            .await,
        "reset",
    );
    let before = c.request(json!({"id": 3, "type": "observe"})).await;
    let n = common::action_len(&spec);
    let actions = vec![vec![1.0; n]; 3];
    let reply = c
        .request(json!({"id": 4, "type": "step", "data": {"actions": actions}}))
        .await;
    let msg = err_code(&reply, "deadline_exceeded");
    assert!(msg.contains("every episode of the batch is over"), "{msg}");
    let after = c.request(json!({"id": 5, "type": "observe"})).await;
    assert_eq!(before["data"], after["data"]);
    let reply = c
        .request(json!({"id": 6, "type": "step", "data": {"actions": actions}}))
        .await;
    err_code(&reply, "episode_over");
    ok_data(&c.request(json!({"id": 7, "type": "reset"})).await, "reset");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_leaves_mid_step_frees_its_slot() {
    let config = Config {
        max_connections: 1,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    // About a second per step on a quiet machine (and far longer under load).
    let scene = inline_arm(400, "rk4", 20_000);
    ok_data(
        &c.request(json!({"id": 1, "type": "make", "data": {"scene": scene}}))
            .await,
        "make",
    );
    ok_data(&c.request(json!({"id": 2, "type": "reset"})).await, "reset");
    c.send(&json!({"id": 3, "type": "step", "data": {"action": vec![0.5; 1200]}}))
        .await;
    // Let the step start, then leave.
    tokio::time::sleep(Duration::from_millis(100)).await;
    drop(c);
    // The only slot is free again long before that step could have finished: a new client
    // is served. The probe that finds the slot free makes its environment on it, as a second
    // connection could race the probe's own slot being freed.
    let addr = server.addr;
    eventually("the slot is free and serves a make", || async move {
        let mut c = Client::connect(addr).await;
        let hello = c
            .request(json!({"id": 1, "type": "hello", "data": {"protocol": 1}}))
            .await;
        if hello.get("error").is_some() {
            return false;
        }
        let reply = c
            .request(json!({"id": 2, "type": "make", "data": {"scene": "food"}}))
            .await;
        ok_data(&reply, "make");
        true
    })
    .await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn light_steps_are_served_between_the_slices_of_heavy_ones() {
    let config = Config {
        sim_threads: 1,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut heavy = server.connect().await;
    let mut light = server.connect().await;
    // One heavy step is many slices of work; a light step is less than one.
    let scene = inline_arm(400, "rk4", 2_000);
    let reply = heavy
        .request(json!({"id": 1, "type": "make", "data": {"scene": scene, "count": 2}}))
        .await;
    ok_data(&reply, "make");
    ok_data(
        &heavy
            .request(json!({"id": 2, "type": "reset", "data": {"seeds": [0, 1]}}))
            .await,
        "reset",
    );
    ok_data(
        &light
            .request(json!({"id": 1, "type": "make", "data": {"scene": "food"}}))
            .await,
        "make",
    );
    ok_data(
        &light.request(json!({"id": 2, "type": "reset"})).await,
        "reset",
    );
    let actions = json!([vec![0.5; 1200], vec![0.5; 1200]]);
    heavy
        .send(&json!({"id": 3, "type": "step", "data": {"actions": actions}}))
        .await;
    // While the heavy step runs, the light client completes many steps: it is never
    // queued behind the whole heavy request.
    let mut light_steps = 0;
    let heavy_done = async {
        let reply = heavy.recv().await;
        ok_data(&reply, "step");
    };
    tokio::pin!(heavy_done);
    loop {
        let step =
            light.request(json!({"id": 9, "type": "step", "data": {"action": vec![0.5; 36]}}));
        tokio::select! {
            biased;
            () = &mut heavy_done => break,
            reply = step => {
                ok_data(&reply, "step");
                light_steps += 1;
                if light_steps == 20 {
                    break;
                }
            }
        }
    }
    assert_eq!(
        light_steps, 20,
        "the light client completed only {light_steps} steps during one heavy step"
    );
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unauthenticated_clients_cannot_keep_the_token_holder_out() {
    let config = Config {
        token: Some(AccessToken::new("s3cret").unwrap()),
        max_connections: 2,
        max_unauthenticated: 4,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    // A flood of connections that never authenticate (they even send requests).
    let mut flood = Vec::new();
    for i in 0..40 {
        let mut c = server.connect().await;
        c.send(&json!({"id": i, "type": "observe"})).await;
        flood.push(c);
    }
    for _ in 0..3 {
        let mut c = server.connect().await;
        let reply = c
            .request(json!({"id": 1, "type": "hello", "data": {"protocol": 1, "token": "s3cret"}}))
            .await;
        ok_data(&reply, "hello");
        ok_data(&c.request(json!({"id": 2, "type": "make"})).await, "make");
        drop(c);
    }
    drop(flood);
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_hello_leaves_the_connection_unauthenticated() {
    let config = Config {
        token: Some(AccessToken::new("s3cret").unwrap()),
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let reply = c
        .request(json!({"id": 1, "type": "hello", "data": {"protocol": 2, "token": "s3cret"}}))
        .await;
    err_code(&reply, "version_mismatch");
    let reply = c.request(json!({"id": 2, "type": "make"})).await;
    err_code(&reply, "unauthorized");
    let reply = c
        .request(json!({"id": 3, "type": "hello", "data": {"protocol": 1, "token": "s3cret"}}))
        .await;
    ok_data(&reply, "hello");
    ok_data(&c.request(json!({"id": 4, "type": "make"})).await, "make");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_connection_that_does_not_authenticate_in_time_is_closed() {
    let config = Config {
        token: Some(AccessToken::new("s3cret").unwrap()),
        auth_timeout: Duration::from_millis(300),
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    // Requests without the token do not keep it open.
    for i in 0..3 {
        let reply = c.request(json!({"id": i, "type": "spec"})).await;
        err_code(&reply, "unauthorized");
    }
    let reply = c.recv().await;
    let msg = err_code(&reply, "timeout");
    assert!(msg.contains("access token"), "{msg}");
    c.expect_closed().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_is_bounded_by_the_grace_period_with_a_client_that_does_not_read() {
    // Writes would wait ten minutes for this client: only the grace period can end
    // them in time.
    let config = Config {
        shutdown_grace: Duration::from_millis(500),
        write_timeout: Duration::from_secs(600),
        idle_timeout: None,
        ..Config::default()
    };
    let mut server = TestServer::start(config).await;
    let mut c = server.connect().await;
    ok_data(
        &c.request(json!({"id": 1, "type": "make", "data": {"scene": "arm-200"}}))
            .await,
        "make",
    );
    ok_data(&c.request(json!({"id": 2, "type": "reset"})).await, "reset");
    // Pipeline observes and never read the replies: the server's writes block once the
    // socket buffers are full.
    let line = json!({"type": "observe"}).to_string() + "\n";
    let many = line.repeat(2000);
    c.send_raw(many.as_bytes()).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    server.signal_shutdown();
    // `join` fails the test if the server does not stop within the test's generous
    // deadline; the grace period is what makes it stop at all while the client
    // holds its writes.
    server.join().await;
    drop(c);
}
