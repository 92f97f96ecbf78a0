//! Batched sessions (PROTOCOL.md 4.10): a batch is exactly N single
//! environments stepped together, `next_step` autoreset follows Gymnasium,
//! and every refusal leaves every environment as it was.

mod common;

use common::{action_len, err_code, ok_data, Client, TestServer};
use octopus_server::Config;
use octopus_sim::Scene;
use serde_json::{json, Value};

/// Deterministic pseudo-random actions (a 64-bit LCG), different per env
/// and step, so the envs of a batch really follow different paths.
fn action(n: usize, env: u64, step: u64) -> Value {
    let mut x = env
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(step.wrapping_mul(0xD1B5_4A32_D192_ED03))
        | 1;
    let values: Vec<f64> = (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect();
    Value::from(values)
}

/// The `food` scene with a short time limit, as an inline scene object.
fn short_food(time_limit: u64) -> Value {
    let mut scene: Value =
        serde_json::from_str(&Scene::builtin("food").expect("food").to_json_string())
            .expect("scene JSON");
    assert!(scene["task"]["time_limit"].is_u64(), "{}", scene["task"]);
    scene["task"]["time_limit"] = json!(time_limit);
    scene
}

async fn make_batch(c: &mut Client, data: Value) -> Value {
    let r = c.request(json!({"type": "make", "data": data})).await;
    ok_data(&r, "make").clone()
}

#[tokio::test]
async fn a_batch_is_bit_identical_to_single_sessions() {
    const N: u64 = 4;
    const STEPS: u64 = 12;
    let server = TestServer::default().await;
    let mut batch = server.connect().await;
    let made = make_batch(&mut batch, json!({"scene": "food", "count": N})).await;
    assert_eq!(made["count"], N);
    assert_eq!(made["autoreset"], "next_step");
    let n = action_len(&made["spec"]);

    // One base seed: env i gets seed + i.
    let r = batch
        .request(json!({"type": "reset", "data": {"seed": 40}}))
        .await;
    let reset = ok_data(&r, "reset").clone();
    let mut singles = Vec::new();
    for i in 0..N {
        let mut c = server.connect().await;
        let spec = make_batch(&mut c, json!({"scene": "food"})).await;
        assert!(spec.get("count").is_none(), "a single make has no count");
        let r = c
            .request(json!({"type": "reset", "data": {"seed": 40 + i}}))
            .await;
        let single = ok_data(&r, "reset");
        assert_eq!(reset["observations"][i as usize], single["observation"]);
        assert_eq!(reset["infos"][i as usize], single["info"]);
        assert_eq!(single["info"]["seed"], 40 + i);
        singles.push(c);
    }

    for step in 0..STEPS {
        let actions: Vec<Value> = (0..N).map(|i| action(n, i, step)).collect();
        let r = batch
            .request(json!({"type": "step", "data": {"actions": actions}}))
            .await;
        let got = ok_data(&r, "step").clone();
        for (i, c) in singles.iter_mut().enumerate() {
            let r = c
                .request(json!({"type": "step", "data": {"action": actions[i]}}))
                .await;
            let want = ok_data(&r, "step");
            // Equal JSON values: the same shortest round-trip text, so the
            // same bits.
            assert_eq!(got["observations"][i], want["observation"], "env {i}");
            assert_eq!(got["rewards"][i], want["reward"], "env {i}");
            assert_eq!(got["terminated"][i], want["terminated"]);
            assert_eq!(got["truncated"][i], want["truncated"]);
            let mut info = got["infos"][i].clone();
            assert_eq!(info["autoreset"], Value::Null);
            info.as_object_mut().expect("info").remove("autoreset");
            assert_eq!(info, want["info"], "env {i}");
        }
    }
    // The envs did diverge from one another.
    let r = batch.request(json!({"type": "observe"})).await;
    let obs = ok_data(&r, "observe")["observations"].clone();
    assert_eq!(obs.as_array().expect("list").len(), N as usize);
    assert_ne!(obs[0], obs[1]);
    server.shutdown().await;
}

#[tokio::test]
async fn seeds_lists_and_null_entries() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    make_batch(&mut c, json!({"scene": "target", "count": 3})).await;
    let r = c
        .request(json!({"type": "reset", "data": {"seeds": [5, 6, 7]}}))
        .await;
    let first = ok_data(&r, "reset").clone();
    let infos: Vec<(u64, u64)> = (0..3)
        .map(|i| {
            let info = &first["infos"][i];
            (
                info["seed"].as_u64().unwrap(),
                info["episode"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(infos, [(5, 0), (6, 0), (7, 0)]);
    // null keeps the seed in force and starts its next episode.
    let r = c
        .request(json!({"type": "reset", "data": {"seeds": [null, 9, null]}}))
        .await;
    let second = ok_data(&r, "reset");
    assert_eq!(second["infos"][0], json!({"seed": 5, "episode": 1}));
    assert_eq!(second["infos"][1], json!({"seed": 9, "episode": 0}));
    assert_eq!(second["infos"][2], json!({"seed": 7, "episode": 1}));
    // Omitting every seed: each env starts its next episode.
    let r = c.request(json!({"type": "reset"})).await;
    assert_eq!(
        ok_data(&r, "reset")["infos"],
        json!([{"seed": 5, "episode": 2}, {"seed": 9, "episode": 1}, {"seed": 7, "episode": 2}])
    );
    server.shutdown().await;
}

/// Gymnasium 1.x NEXT_STEP: the step that ends an episode reports it; the
/// next step resets that env (action ignored, reward 0, not terminated or
/// truncated, the reset observation); the step after that steps again.
#[tokio::test]
async fn next_step_autoreset_follows_gymnasium() {
    const LIMIT: u64 = 3;
    let server = TestServer::default().await;
    let mut batch = server.connect().await;
    let made = make_batch(&mut batch, json!({"scene": short_food(LIMIT), "count": 2})).await;
    let n = action_len(&made["spec"]);
    // The reference: a single env with the same seed, reset by hand.
    let mut single = server.connect().await;
    make_batch(&mut single, json!({"scene": short_food(LIMIT)})).await;
    let r = batch
        .request(json!({"type": "reset", "data": {"seeds": [3, 4]}}))
        .await;
    ok_data(&r, "reset");
    let r = single
        .request(json!({"type": "reset", "data": {"seed": 3}}))
        .await;
    ok_data(&r, "reset");

    let step =
        |k: u64| json!({"type": "step", "data": {"actions": [action(n, 0, k), action(n, 1, k)]}});
    for k in 1..=LIMIT {
        let r = batch.request(step(k)).await;
        let got = ok_data(&r, "step").clone();
        let r = single
            .request(json!({"type": "step", "data": {"action": action(n, 0, k)}}))
            .await;
        let want = ok_data(&r, "step");
        assert_eq!(got["observations"][0], want["observation"]);
        let ended = k == LIMIT;
        assert_eq!(got["truncated"], json!([ended, ended]), "step {k}");
        assert_eq!(got["terminated"], json!([false, false]));
        assert_eq!(got["infos"][0]["elapsed_steps"], k);
        if ended {
            assert_eq!(got["infos"][1]["reason"], "time_limit");
        }
    }
    // The autoreset step: both envs reset, whatever their actions say.
    let r = batch.request(step(99)).await;
    let got = ok_data(&r, "step").clone();
    let r = single.request(json!({"type": "reset"})).await;
    let want = ok_data(&r, "reset");
    assert_eq!(got["observations"][0], want["observation"]);
    assert_eq!(got["rewards"], json!([0.0, 0.0]));
    assert_eq!(got["terminated"], json!([false, false]));
    assert_eq!(got["truncated"], json!([false, false]));
    assert_eq!(
        got["infos"][0]["autoreset"],
        json!({"seed": 3, "episode": 1})
    );
    assert_eq!(
        got["infos"][1]["autoreset"],
        json!({"seed": 4, "episode": 1})
    );
    assert_eq!(got["infos"][0]["elapsed_steps"], 0);
    // Then stepping resumes, in step with the single env's new episode.
    let r = batch.request(step(5)).await;
    let got = ok_data(&r, "step").clone();
    let r = single
        .request(json!({"type": "step", "data": {"action": action(n, 0, 5)}}))
        .await;
    let want = ok_data(&r, "step");
    assert_eq!(got["observations"][0], want["observation"]);
    assert_eq!(got["rewards"][0], want["reward"]);
    assert_eq!(got["infos"][0]["elapsed_steps"], 1);
    assert_eq!(got["infos"][0]["autoreset"], Value::Null);
    server.shutdown().await;
}

#[tokio::test]
async fn disabled_autoreset_refuses_finished_envs() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let made = make_batch(
        &mut c,
        json!({"scene": short_food(1), "count": 2, "autoreset": "disabled"}),
    )
    .await;
    assert_eq!(made["autoreset"], "disabled");
    let n = action_len(&made["spec"]);
    let step = json!({"type": "step", "data": {"actions": [action(n, 0, 0), action(n, 1, 0)]}});
    let r = c.request(step.clone()).await;
    err_code(&r, "no_episode");
    ok_data(&c.request(json!({"type": "reset"})).await, "reset");
    let r = c.request(step.clone()).await;
    assert_eq!(ok_data(&r, "step")["truncated"], json!([true, true]));
    let before = c.request(json!({"type": "observe"})).await;
    let r = c.request(step.clone()).await;
    assert!(err_code(&r, "episode_over").contains("environment 0"));
    assert_eq!(c.request(json!({"type": "observe"})).await, before);
    let r = c.request(json!({"type": "spec"})).await;
    assert_eq!(ok_data(&r, "spec")["count"], 2);
    server.shutdown().await;
}

/// Every defect is reported with the env (and element) it is in, and nothing
/// steps: the observations stay and the next good step is everyone's first.
#[tokio::test]
async fn bad_requests_leave_every_env_unstepped() {
    bad_requests_leave_every_env_unstepped_in("food", 3).await;
}

/// A batch with more action values than `OFF_REACTOR_VALUES` is checked on the executor
/// rather than on the connection's task: the same refusals, the same messages, and the
/// session (taken out for the check) comes back whole after each.
#[tokio::test]
async fn bad_requests_to_a_batch_checked_off_the_reactor_leave_every_env_unstepped() {
    bad_requests_leave_every_env_unstepped_in("arm-1000", 6).await;
}

async fn bad_requests_leave_every_env_unstepped_in(scene: &str, count: usize) {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let made = make_batch(&mut c, json!({"scene": scene, "count": count})).await;
    let n = action_len(&made["spec"]);
    let values = count * n;
    let observations = count
        * made["spec"]["observation_space"]["shape"][0]
            .as_u64()
            .unwrap() as usize;
    assert_eq!(
        values > octopus_server::exec::OFF_REACTOR_VALUES,
        scene != "food",
        "{scene}: {values} action values"
    );
    assert_eq!(
        observations > octopus_server::exec::OFF_REACTOR_VALUES,
        scene != "food",
        "{scene}: {observations} observation values"
    );
    ok_data(
        &c.request(json!({"type": "reset", "data": {"seed": 1}}))
            .await,
        "reset",
    );
    let before = c.request(json!({"type": "observe"})).await;
    let good = || {
        (0..count as u64)
            .map(|e| action(n, e, 0))
            .collect::<Vec<_>>()
    };

    let mut short = good();
    short[2] = Value::from(vec![0.5; n - 1]);
    let mut with_null = good();
    with_null[1][4] = Value::Null;
    let mut high = good();
    high[0][n - 1] = json!(1.5);
    let mut scalar = good();
    scalar[1] = json!(0.5);
    let cases = [
        (
            Value::from(good()[..2].to_vec()),
            "bad_action",
            format!("actions has 2 entries, expected {count}"),
        ),
        (
            json!(short),
            "bad_action",
            format!("actions[2] has {} values, expected {n}", n - 1),
        ),
        (
            json!(with_null),
            "bad_action",
            "actions[1][4] is null".to_string(),
        ),
        (
            json!(high),
            "bad_action",
            format!("actions[0][{}] = 1.5 is outside", n - 1),
        ),
        (
            json!(scalar),
            "bad_action",
            "actions[1] is a number".to_string(),
        ),
        // A string is base64 of packed values (PROTOCOL.md 4.12); "all" is not valid base64.
        (
            json!("all"),
            "bad_action",
            "actions (base64) is not valid base64".to_string(),
        ),
        (
            json!(true),
            "bad_request",
            "invalid `step` data".to_string(),
        ),
    ];
    for (actions, code, message) in cases {
        let r = c
            .request(json!({"type": "step", "data": {"actions": actions}}))
            .await;
        let got = err_code(&r, code);
        assert!(
            got.starts_with(&message),
            "{got:?} should start with {message:?}"
        );
    }
    // The single-environment forms are refused with a reason.
    let r = c
        .request(json!({"type": "step", "data": {"action": good()[0]}}))
        .await;
    assert!(err_code(&r, "bad_request").contains("send `actions`"));
    let r = c
        .request(json!({"type": "step", "data": {"action": good()[0], "actions": good()}}))
        .await;
    assert!(err_code(&r, "bad_request").contains("not both"));
    for cmd in ["get_state", "set_state"] {
        let data = if cmd == "set_state" {
            // Any state will do: the session refuses before reading it.
            let mut single = server.connect().await;
            make_batch(&mut single, json!({"scene": "food"})).await;
            ok_data(
                &single.request(json!({"type": "get_state"})).await,
                "get_state",
            )
            .clone()
        } else {
            json!({})
        };
        let r = c.request(json!({"type": cmd, "data": data})).await;
        assert!(
            err_code(&r, "bad_request").contains(&format!("batch of {count}")),
            "{cmd}"
        );
    }
    let r = c
        .request(json!({"type": "reset", "data": {"seeds": [1, 2]}}))
        .await;
    assert!(err_code(&r, "bad_request").contains(&format!("seeds has 2 entries, expected {count}")));
    let r = c
        .request(json!({"type": "reset", "data": {"seed": u64::MAX - 1}}))
        .await;
    assert!(err_code(&r, "bad_request").contains(&format!("too large for a batch of {count}")));
    let r = c
        .request(json!({"type": "reset", "data": {"seeds": (1..=count).collect::<Vec<_>>(), "options": {"food_positions": [[0, 0]]}}}))
        .await;
    err_code(&r, "bad_request");

    assert_eq!(c.request(json!({"type": "observe"})).await, before);
    let r = c
        .request(json!({"type": "step", "data": {"actions": good()}}))
        .await;
    let infos = &ok_data(&r, "step")["infos"];
    for i in 0..count {
        assert_eq!(infos[i]["elapsed_steps"], 1, "env {i}");
    }
    server.shutdown().await;
}

#[tokio::test]
async fn make_checks_count_and_keeps_the_previous_env() {
    let config = Config {
        max_batch: 4,
        ..Config::default()
    };
    let server = TestServer::start(config).await;
    let mut c = server.connect().await;
    let r = c
        .request(json!({"type": "hello", "data": {"protocol": 1}}))
        .await;
    assert_eq!(ok_data(&r, "hello")["limits"]["max_batch"], 4);
    let spec = make_batch(&mut c, json!({"scene": "target"})).await;
    ok_data(
        &c.request(json!({"type": "reset", "data": {"seed": 2}}))
            .await,
        "reset",
    );
    let before = c.request(json!({"type": "observe"})).await;
    for (data, code) in [
        (json!({"count": 0}), "bad_request"),
        (json!({"count": 5}), "too_large"),
        (json!({"count": -1}), "bad_request"),
        (json!({"autoreset": "next_step"}), "bad_request"),
        (json!({"count": 2, "autoreset": "sometimes"}), "bad_request"),
        (json!({"count": 2, "scene": "nope"}), "unknown_scene"),
    ] {
        let r = c.request(json!({"type": "make", "data": data})).await;
        err_code(&r, code);
    }
    // The single env is still there, and `seeds`/`actions` are refused.
    assert_eq!(c.request(json!({"type": "observe"})).await, before);
    let r = c
        .request(json!({"type": "reset", "data": {"seeds": [1]}}))
        .await;
    assert!(err_code(&r, "bad_request").contains("single environment"));
    let r = c
        .request(
            json!({"type": "step", "data": {"actions": [vec![0.5; action_len(&spec["spec"])]]}}),
        )
        .await;
    assert!(err_code(&r, "bad_request").contains("single environment"));
    // A batch replaces it, and a plain make replaces the batch.
    make_batch(&mut c, json!({"scene": "target", "count": 4})).await;
    let r = c.request(json!({"type": "observe"})).await;
    assert_eq!(
        ok_data(&r, "observe")["observations"]
            .as_array()
            .map(Vec::len),
        Some(4)
    );
    make_batch(&mut c, json!({"scene": "target"})).await;
    let r = c.request(json!({"type": "observe"})).await;
    assert!(ok_data(&r, "observe")["observation"].is_array());
    // No env yet: no_env for the batch forms too.
    let mut fresh = server.connect().await;
    let r = fresh
        .request(json!({"type": "step", "data": {"actions": []}}))
        .await;
    err_code(&r, "no_env");
    server.shutdown().await;
}

/// Stepping on one thread or on a pool of workers gives the same bits.
#[tokio::test]
async fn thread_count_does_not_change_results() {
    let mut replies = Vec::new();
    for threads in [1, 2, 3] {
        let config = Config {
            sim_threads: threads,
            ..Config::default()
        };
        let server = TestServer::start(config).await;
        let mut c = server.connect().await;
        let made = make_batch(&mut c, json!({"scene": "food", "count": 7})).await;
        let n = action_len(&made["spec"]);
        ok_data(
            &c.request(json!({"type": "reset", "data": {"seed": 11}}))
                .await,
            "reset",
        );
        let mut last = Value::Null;
        for k in 0..5 {
            let actions: Vec<Value> = (0..7).map(|i| action(n, i, k)).collect();
            last = c
                .request(json!({"type": "step", "data": {"actions": actions}}))
                .await;
            ok_data(&last, "step");
        }
        replies.push(last);
        server.shutdown().await;
    }
    assert_eq!(replies[0], replies[1]);
    assert_eq!(replies[0], replies[2]);
}

/// A batch big enough to live in several blocks of lane groups (two CPU slots, nine
/// environments: a full block and a partial lane group) agrees bit for bit with nine single
/// sessions through episode ends, masked resets that stagger the episodes, and both
/// autoreset modes, the single sessions resetting by hand as Gymnasium's rules say.
#[tokio::test]
async fn blocks_of_lane_groups_are_bit_identical_to_single_sessions_through_autoresets() {
    const N: usize = 9;
    const LIMIT: u64 = 4;
    for mode in ["next_step", "same_step"] {
        let config = Config {
            sim_threads: 2,
            ..Config::default()
        };
        let server = TestServer::start(config).await;
        let mut batch = server.connect().await;
        let made = make_batch(
            &mut batch,
            json!({"scene": short_food(LIMIT), "count": N, "autoreset": mode}),
        )
        .await;
        let n = action_len(&made["spec"]);
        let r = batch
            .request(json!({"type": "reset", "data": {"seed": 70}}))
            .await;
        let reset = ok_data(&r, "reset").clone();
        let mut singles = Vec::new();
        for i in 0..N {
            let mut c = server.connect().await;
            make_batch(&mut c, json!({"scene": short_food(LIMIT)})).await;
            let r = c
                .request(json!({"type": "reset", "data": {"seed": 70 + i}}))
                .await;
            assert_eq!(
                reset["observations"][i],
                ok_data(&r, "reset")["observation"]
            );
            singles.push(c);
        }
        let mut ended = [false; N];
        let (mut autoresets, mut finals) = (0, 0);
        for k in 0..14u64 {
            if k == 2 {
                // Staggers the episodes: environments 3 and 7 start again.
                let mask: Vec<bool> = (0..N).map(|i| i == 3 || i == 7).collect();
                let r = batch
                    .request(json!({"type": "reset", "data": {"mask": mask}}))
                    .await;
                let got = ok_data(&r, "reset").clone();
                for i in [3, 7] {
                    let r = singles[i].request(json!({"type": "reset"})).await;
                    let want = ok_data(&r, "reset");
                    assert_eq!(
                        got["observations"][i], want["observation"],
                        "{mode} env {i}"
                    );
                    assert_eq!(got["infos"][i], want["info"], "{mode} env {i}");
                    ended[i] = false;
                }
            }
            let actions: Vec<Value> = (0..N as u64).map(|i| action(n, i, k)).collect();
            let r = batch
                .request(json!({"type": "step", "data": {"actions": actions}}))
                .await;
            let got = ok_data(&r, "step").clone();
            for (i, c) in singles.iter_mut().enumerate() {
                let ctx = format!("{mode}, step {k}, env {i}");
                let mut info = got["infos"][i].clone();
                let info_map = info.as_object_mut().expect("info");
                let autoreset = info_map.remove("autoreset").unwrap_or(Value::Null);
                let final_obs = info_map.remove("final_observation").unwrap_or(Value::Null);
                if ended[i] {
                    // next_step: the step after an episode's end is its reset.
                    let r = c.request(json!({"type": "reset"})).await;
                    let want = ok_data(&r, "reset");
                    assert_eq!(got["observations"][i], want["observation"], "{ctx}");
                    assert_eq!(autoreset, want["info"], "{ctx}");
                    assert_eq!(got["rewards"][i], json!(0.0), "{ctx}");
                    assert_eq!(got["truncated"][i], json!(false), "{ctx}");
                    ended[i] = false;
                    autoresets += 1;
                    continue;
                }
                let r = c
                    .request(json!({"type": "step", "data": {"action": actions[i]}}))
                    .await;
                let want = ok_data(&r, "step").clone();
                assert_eq!(got["rewards"][i], want["reward"], "{ctx}");
                assert_eq!(got["terminated"][i], want["terminated"], "{ctx}");
                assert_eq!(got["truncated"][i], want["truncated"], "{ctx}");
                assert_eq!(info, want["info"], "{ctx}");
                let over = want["terminated"] == json!(true) || want["truncated"] == json!(true);
                if over && mode == "same_step" {
                    assert_eq!(final_obs, want["observation"], "{ctx}");
                    let r = c.request(json!({"type": "reset"})).await;
                    let reset = ok_data(&r, "reset");
                    assert_eq!(got["observations"][i], reset["observation"], "{ctx}");
                    assert_eq!(autoreset, reset["info"], "{ctx}");
                    finals += 1;
                } else {
                    assert_eq!(got["observations"][i], want["observation"], "{ctx}");
                    assert_eq!(autoreset, Value::Null, "{ctx}");
                    assert_eq!(final_obs, Value::Null, "{ctx}");
                    ended[i] = over;
                }
            }
        }
        match mode {
            "next_step" => assert!(autoresets >= 2 * N, "{mode}: {autoresets} autoresets"),
            _ => assert!(finals >= 2 * N, "{mode}: {finals} episodes ended"),
        }
        server.shutdown().await;
    }
}
