//! `make`'s `schedule`: a named integration schedule instead of the scene's own integrator
//! (PROTOCOL.md 4.2), for single environments and batches, and refused when it is not one.

mod common;

use common::{err_code, make, ok_data, TestServer};
use octopus_sim::{Env, ResetOptions, Scene, Schedule};
use serde_json::json;

/// The actions both sides step with: every muscle of every compartment, varying.
fn action(n: usize, k: usize) -> Vec<f64> {
    (0..n)
        .map(|m| ((k * 7 + m * 3) % 11) as f64 / 10.0)
        .collect()
}

/// `scene` as an in-process environment with `schedule` applied, reset with `seed`.
fn local(scene: &str, schedule: Schedule, seed: u64) -> Env {
    let mut scene = Scene::builtin(scene).expect("built-in scene");
    scene.integrator = schedule.applied_to(&scene.integrator);
    let mut env = Env::new(scene).expect("env");
    env.reset(Some(seed), &ResetOptions::default())
        .expect("reset");
    env
}

#[tokio::test]
async fn a_named_schedule_steps_as_that_schedule_in_process() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    for scene in ["legacy-food", "food"] {
        let spec = make(
            &mut c,
            json!({"scene": scene, "schedule": "symplectic_euler_75"}),
        )
        .await;
        assert_eq!(spec["steps_per_action"], 75, "{scene}");
        assert_eq!(spec["step"], 5.0 / 75.0, "{scene}");
        assert_eq!(
            spec["action_duration"], 5.0,
            "{scene}: an action lasts as long"
        );

        let mut env = local(scene, Schedule::SymplecticEuler75, 11);
        let r = c
            .request(json!({"type": "reset", "data": {"seed": 11}}))
            .await;
        assert_eq!(
            ok_data(&r, "reset")["observation"],
            json!(env.observation())
        );
        let n = env.spec().action_space.shape.iter().product::<usize>();
        for k in 0..20 {
            let a = action(n, k);
            let want = env.step(&a).expect("step");
            let r = c
                .request(json!({"type": "step", "data": {"action": a}}))
                .await;
            let got = ok_data(&r, "step");
            assert_eq!(
                got["observation"],
                json!(env.observation()),
                "{scene} step {k}"
            );
            assert_eq!(got["reward"], json!(want.reward), "{scene} step {k}");
        }
        // The schedule is not the scene's integrator: the default steps elsewhere.
        let mut default = local(scene, Schedule::Rk4x25, 11);
        default.step(&action(n, 0)).expect("step");
        let mut scheduled = local(scene, Schedule::SymplecticEuler75, 11);
        scheduled.step(&action(n, 0)).expect("step");
        assert_ne!(default.observation(), scheduled.observation(), "{scene}");
    }
    server.shutdown().await;
}

#[tokio::test]
async fn a_batch_with_a_schedule_steps_each_env_as_that_schedule() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let spec = make(
        &mut c,
        json!({"scene": "legacy-target", "schedule": "symplectic_euler_75", "count": 3}),
    )
    .await;
    assert_eq!(spec["steps_per_action"], 75);
    let r = c
        .request(json!({"type": "reset", "data": {"seeds": [1, 2, 3]}}))
        .await;
    ok_data(&r, "reset");
    let mut envs: Vec<Env> = (1..=3)
        .map(|seed| local("legacy-target", Schedule::SymplecticEuler75, seed))
        .collect();
    let n = envs[0].spec().action_space.shape.iter().product::<usize>();
    for k in 0..5 {
        let actions: Vec<Vec<f64>> = (0..3).map(|i| action(n, k + i)).collect();
        let r = c
            .request(json!({"type": "step", "data": {"actions": actions}}))
            .await;
        let got = ok_data(&r, "step");
        for (i, env) in envs.iter_mut().enumerate() {
            env.step(&actions[i]).expect("step");
            assert_eq!(
                got["observations"][i],
                json!(env.observation()),
                "env {i} step {k}"
            );
        }
    }
    server.shutdown().await;
}

#[tokio::test]
async fn an_unknown_schedule_is_refused_with_the_known_names_and_the_session_goes_on() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let before = make(&mut c, json!({"scene": "legacy-food"})).await;
    for bad in [
        json!("symplectic_euler"),
        json!({"method": "rk4"}),
        json!(75),
    ] {
        let r = c
            .request(json!({"type": "make", "data": {"scene": "food", "schedule": bad}}))
            .await;
        err_code(&r, "bad_request");
        let message = r["error"]["message"].as_str().unwrap_or_default();
        if bad.is_string() {
            for s in Schedule::ALL {
                assert!(message.contains(s.name()), "{message}");
            }
        }
    }
    // The environment made before is still the session's.
    let r = c.request(json!({"type": "spec"})).await;
    assert_eq!(ok_data(&r, "spec")["spec"], before);
    server.shutdown().await;
}
