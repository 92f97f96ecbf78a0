//! Issue 10, "honest spaces": nothing outside the declared observation bounds ever reaches an
//! observation, and the episode counters cannot be set to values the env could never reach.
//!
//! Before the fix, `reset` options `food_positions` 1e308 and `base_angle` 1e308 put values
//! beyond `±divergence_bound` (the observation space's bounds) into the observation, a scene
//! with `divergence_bound` 5e-324 was accepted although its initial state exceeds it, and
//! `set_state` with `elapsed_steps` 2^64 − 1 made the next step wrap to 0, so the time limit
//! was never reached.

use octopus_sim::scene::{OffsetBox, TaskSpec};
use octopus_sim::{Env, EnvError, EnvState, EpisodeStatus, ResetOptions, Scene, SceneError};

fn env(name: &str) -> Env {
    Env::new(Scene::builtin(name).unwrap()).unwrap()
}

fn within_spec(env: &Env) -> bool {
    let space = &env.spec().observation_space;
    env.observation()
        .iter()
        .zip(space.low.iter().zip(&space.high))
        .all(|(x, (lo, hi))| lo <= x && x <= hi)
}

/// Field and reason of an `InvalidOptions` refusal.
fn refused_options(e: EnvError) -> (String, String) {
    match e {
        EnvError::InvalidOptions { field, reason } => (field, reason),
        other => panic!("expected InvalidOptions, got {other:?}"),
    }
}

fn refused_state(e: EnvError) -> (String, String) {
    match e {
        EnvError::InvalidState { field, reason } => (field, reason),
        other => panic!("expected InvalidState, got {other:?}"),
    }
}

/// Runs a refused reset and checks that the env is exactly as before: same state, and the
/// next reset draws the episode it would have drawn anyway.
fn refused_reset_changes_nothing(name: &str, options: &ResetOptions) -> (String, String) {
    let mut a = env(name);
    let mut b = env(name);
    for e in [&mut a, &mut b] {
        e.reset(Some(5), &ResetOptions::default()).unwrap();
        let n = e.spec().action_space.len();
        e.step(&vec![0.4; n]).unwrap();
    }
    let before = a.state();
    let observation = a.observation().to_vec();
    let err = a.reset(None, options).unwrap_err();
    assert_eq!(
        a.state(),
        before,
        "{name}: the refused reset changed the state"
    );
    assert_eq!(a.observation(), observation.as_slice());
    let (next_a, next_b) = (
        a.reset(None, &ResetOptions::default()).unwrap(),
        b.reset(None, &ResetOptions::default()).unwrap(),
    );
    assert_eq!(next_a, next_b, "{name}: the episode counter moved");
    assert_eq!(a.observation(), b.observation());
    refused_options(err)
}

#[test]
fn food_positions_beyond_the_bound_are_refused() {
    let options = ResetOptions {
        food_positions: Some(vec![[1e308, 0.0], [0.5, 0.5]]),
        ..ResetOptions::default()
    };
    let (field, reason) = refused_reset_changes_nothing("food", &options);
    assert_eq!(field, "food_positions");
    assert!(reason.contains("position 0 = [1e308, 0.0]"), "{reason}");
    assert!(reason.contains("[-1000000.0, 1000000.0]"), "{reason}");
    assert!(reason.contains("divergence_bound"), "{reason}");
    // Just inside is fine, and the observation stays within the spec.
    let mut e = env("food");
    let inside = ResetOptions {
        food_positions: Some(vec![[-1e6, 1e6], [0.5, 0.5]]),
        ..ResetOptions::default()
    };
    e.reset(Some(1), &inside).unwrap();
    assert!(within_spec(&e));
}

#[test]
fn a_base_angle_beyond_the_bound_is_refused() {
    for angle in [1e308, -1e308, 2e6] {
        let options = ResetOptions {
            base_angle: Some(angle),
            ..ResetOptions::default()
        };
        for name in ["food", "target", "legacy-food"] {
            let (field, reason) = refused_reset_changes_nothing(name, &options);
            assert_eq!(field, "base_angle", "{name} {angle}");
            assert!(reason.contains("turns the base angle to"), "{reason}");
            assert!(reason.contains("observation bounds"), "{reason}");
        }
    }
    let mut e = env("food");
    let turned = ResetOptions {
        base_angle: Some(1000.0),
        ..ResetOptions::default()
    };
    e.reset(Some(1), &turned).unwrap();
    assert!(within_spec(&e));
}

#[test]
fn target_positions_beyond_the_bound_are_refused() {
    let n = Scene::builtin("target").unwrap().target_count();
    let mut far = vec![[1.0, 1.0]; n];
    far[n - 1] = [0.0, -1e308];
    let options = ResetOptions {
        target_positions: Some(far),
        ..ResetOptions::default()
    };
    let (field, reason) = refused_reset_changes_nothing("target", &options);
    assert_eq!(field, "target_positions");
    assert!(
        reason.contains(&format!("position {} = [0.0, -1e308]", n - 1)),
        "{reason}"
    );
}

#[test]
fn every_reset_of_every_builtin_scene_fits_the_declared_space() {
    for name in octopus_sim::BUILTIN_SCENES {
        let mut e = env(name);
        for seed in 0..20 {
            e.reset(Some(seed), &ResetOptions::default()).unwrap();
            assert!(within_spec(&e), "{name} seed {seed}");
        }
    }
}

fn invalid_field(e: SceneError) -> (String, String) {
    match e {
        SceneError::Invalid { field, reason, .. } => (field, reason),
        other => panic!("expected Invalid, got {other:?}"),
    }
}

#[test]
fn a_bound_the_initial_state_exceeds_is_refused_by_scene_validation() {
    for bound in [5e-324, 1e-3, 0.5] {
        let mut scene = Scene::builtin("food").unwrap();
        scene.divergence_bound = bound;
        let (field, reason) = invalid_field(scene.validate().unwrap_err());
        assert_eq!(field, "divergence_bound", "{bound}");
        assert!(reason.contains("observation bounds"), "{reason}");
        // Inline scenes are validated the same way.
        let mut json: serde_json::Value =
            serde_json::from_str(&Scene::builtin("food").unwrap().to_json_string()).unwrap();
        json["divergence_bound"] = serde_json::json!(bound);
        let e = Scene::from_json_value(json).unwrap_err();
        assert_eq!(invalid_field(e).0, "divergence_bound");
        assert!(Env::new(scene).is_err());
    }
}

#[test]
fn the_bound_must_hold_what_randomisation_can_draw() {
    // The food scene's nominal food lies within 10 of the origin: a bound of 100 holds it,
    // but not once a random offset of up to 1000 may be added.
    let mut scene = Scene::builtin("food").unwrap();
    scene.divergence_bound = 100.0;
    scene.validate().unwrap();
    scene.randomize.food_offset = Some(OffsetBox {
        x: [0.0, 1000.0],
        y: [0.0, 0.0],
    });
    let (field, reason) = invalid_field(scene.validate().unwrap_err());
    assert_eq!(field, "divergence_bound");
    assert!(
        reason.contains("task.food[0].position[0] (with its random offset 1000.0)"),
        "{reason}"
    );
    // A random base turn beyond the bound.
    let mut scene = Scene::builtin("food").unwrap();
    scene.divergence_bound = 100.0;
    scene.randomize.base_angle = Some([-500.0, 0.0]);
    let (field, reason) = invalid_field(scene.validate().unwrap_err());
    assert_eq!(field, "divergence_bound");
    assert!(
        reason.contains("the base angle (with its random turn -500.0)"),
        "{reason}"
    );
    // Targets too (they may join the observation).
    let mut scene = Scene::builtin("target").unwrap();
    scene.divergence_bound = 100.0;
    scene.validate().unwrap();
    scene.randomize.target_offset = Some(OffsetBox {
        x: [0.0, 0.0],
        y: [-200.0, 0.0],
    });
    let (_, reason) = invalid_field(scene.validate().unwrap_err());
    assert!(reason.contains("task.objective"), "{reason}");
    assert!(matches!(scene.task, TaskSpec::Target(_)));
}

/// A state of a running food episode, and the env it came from.
fn running() -> (Env, EnvState) {
    let mut e = env("food");
    e.reset(Some(3), &ResetOptions::default()).unwrap();
    e.step(&[0.2; 36]).unwrap();
    let s = e.state();
    (e, s)
}

fn refused_set_state(edit: impl FnOnce(&mut EnvState)) -> (String, String) {
    let (mut e, good) = running();
    let mut bad = good.clone();
    edit(&mut bad);
    let err = e.set_state(&bad).unwrap_err();
    assert_eq!(e.state(), good, "a refused set_state changed the env");
    refused_state(err)
}

#[test]
fn counters_that_could_never_happen_are_refused() {
    let limit = Scene::builtin("food").unwrap().task.time_limit();
    let (field, reason) = refused_set_state(|s| s.elapsed_steps = u64::MAX);
    assert_eq!(field, "elapsed_steps");
    assert!(reason.contains(&format!("time limit {limit}")), "{reason}");
    // Running at the time limit: it would be over.
    let (field, _) = refused_set_state(|s| s.elapsed_steps = limit);
    assert_eq!(field, "elapsed_steps");
    // Over past the time limit.
    let (field, _) = refused_set_state(|s| {
        s.status = EpisodeStatus::Over;
        s.elapsed_steps = limit + 1;
    });
    assert_eq!(field, "elapsed_steps");
    // Not started but with steps taken.
    let (field, reason) = refused_set_state(|s| s.status = EpisodeStatus::NotStarted);
    assert_eq!(field, "elapsed_steps");
    assert!(reason.contains("not_started"), "{reason}");
    let (field, _) = refused_set_state(|s| s.episode = u64::MAX);
    assert_eq!(field, "episode");
}

#[test]
fn states_the_env_can_reach_are_still_accepted_and_truncate_on_time() {
    let limit = Scene::builtin("food").unwrap().task.time_limit();
    let (mut e, mut s) = running();
    // One step before the limit: the next step truncates.
    s.elapsed_steps = limit - 1;
    e.set_state(&s).unwrap();
    let out = e.step(&[0.2; 36]).unwrap();
    assert!(out.truncated, "{out:?}");
    assert_eq!(out.info.elapsed_steps, limit);
    // The final state of that episode (over, at the limit) is accepted back.
    let over = e.state();
    assert_eq!(over.status, EpisodeStatus::Over);
    e.set_state(&over).unwrap();
    // And a fresh env's state.
    let fresh = env("food");
    let mut other = env("food");
    other.set_state(&fresh.state()).unwrap();
}

#[test]
fn target_positions_in_a_state_are_held_to_the_bound() {
    let mut e = env("target");
    e.reset(Some(1), &ResetOptions::default()).unwrap();
    let good = e.state();
    let mut bad = good.clone();
    bad.task.targets[0] = [2e6, 0.0];
    let (field, reason) = refused_state(e.set_state(&bad).unwrap_err());
    assert_eq!(field, "task.targets");
    assert!(reason.contains("divergence bound"), "{reason}");
    assert_eq!(e.state(), good);
}
