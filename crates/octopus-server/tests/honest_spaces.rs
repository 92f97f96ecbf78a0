//! Issue 10, "honest spaces", through the protocol: nothing outside the declared observation
//! bounds goes on the wire, counters cannot be set to values the env never reaches, and
//! objects are objects (an array where the protocol documents an object is `bad_request`
//! naming the field, at every level).

mod common;

use common::{err_code, half_action, ok_data, TestServer};
use serde_json::{json, Value};

async fn food_session(server: &TestServer) -> (common::Client, Value) {
    let mut c = server.connect().await;
    let made = c
        .request(json!({"type": "make", "data": {"scene": "food"}}))
        .await;
    let spec = ok_data(&made, "make")["spec"].clone();
    ok_data(
        &c.request(json!({"type": "reset", "data": {"seed": 1}}))
            .await,
        "reset",
    );
    (c, spec)
}

fn within(observation: &Value, spec: &Value) -> bool {
    let space = &spec["observation_space"];
    let (low, high) = (
        space["low"].as_array().unwrap(),
        space["high"].as_array().unwrap(),
    );
    observation
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .all(|(i, x)| {
            let x = x.as_f64().unwrap();
            low[i].as_f64().unwrap() <= x && x <= high[i].as_f64().unwrap()
        })
}

#[tokio::test]
async fn reset_options_beyond_the_observation_bounds_are_refused() {
    let server = TestServer::default().await;
    let (mut c, spec) = food_session(&server).await;
    let before =
        ok_data(&c.request(json!({"type": "observe"})).await, "observe")["observation"].clone();
    for (options, field) in [
        (
            json!({"food_positions": [[1e308, 0.0], [0.0, 0.0]]}),
            "food_positions",
        ),
        (json!({"base_angle": 1e308}), "base_angle"),
    ] {
        let reply = c
            .request(json!({"type": "reset", "data": {"options": options}}))
            .await;
        let msg = err_code(&reply, "bad_request");
        assert!(
            msg.contains(field) && msg.contains("observation bounds"),
            "{msg}"
        );
        // Refused before anything changed.
        let now = c.request(json!({"type": "observe"})).await;
        assert_eq!(ok_data(&now, "observe")["observation"], before);
    }
    let reply = c
        .request(json!({"type": "reset", "data": {"options": {"base_angle": 3.0}}}))
        .await;
    assert!(within(&ok_data(&reply, "reset")["observation"], &spec));
    server.shutdown().await;
}

#[tokio::test]
async fn a_divergence_bound_the_scene_exceeds_is_refused_at_make() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    // The built-in food scene, inline, with a tiny bound.
    let scene: Value = serde_json::from_str(
        &octopus_sim::Scene::builtin("food")
            .unwrap()
            .to_json_string(),
    )
    .unwrap();
    let mut tiny = scene.clone();
    tiny["divergence_bound"] = json!(5e-324);
    let reply = c
        .request(json!({"type": "make", "data": {"scene": tiny}}))
        .await;
    let msg = err_code(&reply, "invalid_scene");
    assert!(msg.contains("divergence_bound"), "{msg}");
    server.shutdown().await;
}

#[tokio::test]
async fn set_state_counters_are_validated() {
    let server = TestServer::default().await;
    let (mut c, spec) = food_session(&server).await;
    c.request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    let state =
        ok_data(&c.request(json!({"type": "get_state"})).await, "get_state")["state"].clone();
    let mut wrapped = state.clone();
    wrapped["elapsed_steps"] = json!(u64::MAX);
    let reply = c
        .request(json!({"type": "set_state", "data": {"state": wrapped}}))
        .await;
    let msg = err_code(&reply, "bad_request");
    assert!(
        msg.contains("elapsed_steps") && msg.contains("time limit"),
        "{msg}"
    );
    // The session's state is unchanged: the next step is step 2.
    let step = c
        .request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    assert_eq!(ok_data(&step, "step")["info"]["elapsed_steps"], 2);
    server.shutdown().await;
}

#[tokio::test]
async fn arrays_are_refused_where_objects_are_documented() {
    let server = TestServer::default().await;
    let (mut c, spec) = food_session(&server).await;
    let state =
        ok_data(&c.request(json!({"type": "get_state"})).await, "get_state")["state"].clone();
    let task_as_array: Vec<Value> = state["task"]
        .as_object()
        .unwrap()
        .values()
        .cloned()
        .collect();
    let mut nested = state.clone();
    nested["task"] = Value::Array(task_as_array);
    let state_as_array: Vec<Value> = state.as_object().unwrap().values().cloned().collect();
    let mut scene: Value = serde_json::from_str(
        &octopus_sim::Scene::builtin("food")
            .unwrap()
            .to_json_string(),
    )
    .unwrap();
    let mouth: Vec<Value> = scene["task"]["mouth"]
        .as_object()
        .unwrap()
        .values()
        .cloned()
        .collect();
    scene["task"]["mouth"] = Value::Array(mouth);
    for (request, code, field) in [
        (
            json!({"type": "reset", "data": {"options": [0.5]}}),
            "bad_request",
            "`options`",
        ),
        (
            json!({"type": "reset", "data": {"options": []}}),
            "bad_request",
            "`options`",
        ),
        (
            json!({"type": "reset", "data": {"seeds": [1], "options": [0.5]}}),
            "bad_request",
            "`options`",
        ),
        (
            json!({"type": "set_state", "data": {"state": state_as_array}}),
            "bad_request",
            "`state`",
        ),
        (
            json!({"type": "set_state", "data": {"state": nested}}),
            "bad_request",
            "`state.task`",
        ),
        (
            json!({"type": "make", "data": {"scene": scene}}),
            "invalid_scene",
            "`task.mouth`",
        ),
        (
            json!({"type": "make", "data": {"overrides": [["pressure", 1.0]]}}),
            "bad_request",
            "`overrides`",
        ),
    ] {
        let reply = c.request(request.clone()).await;
        let msg = err_code(&reply, code);
        assert!(
            msg.contains(&format!("{field} must be an object, got an array")),
            "{request}: {msg}"
        );
    }
    // The session is still there, with its episode.
    let step = c
        .request(json!({"type": "step", "data": {"action": half_action(&spec)}}))
        .await;
    assert_eq!(ok_data(&step, "step")["info"]["elapsed_steps"], 1);
    server.shutdown().await;
}
