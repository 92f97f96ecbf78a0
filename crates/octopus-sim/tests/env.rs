//! The env API: episode life cycle, tasks, determinism, state save/restore, divergence, spaces.

mod common;

use octopus_sim::scene::{Objective, OffsetBox, Target, TaskSpec};
use octopus_sim::{EndReason, Env, EnvError, EnvState, ResetOptions, Scene};

fn no_options() -> ResetOptions {
    ResetOptions::default()
}

#[test]
fn spaces_have_the_2006_layout_and_names() {
    let env = Env::new(Scene::builtin("food").unwrap()).unwrap();
    let s = env.spec();
    assert_eq!(s.observation_space.shape, vec![106]);
    assert_eq!(s.observation_space.names[0], "theta");
    assert_eq!(s.observation_space.names[2], "upper[1].x");
    assert_eq!(s.observation_space.names[2 + 4 * 12], "lower[1].x");
    assert_eq!(s.observation_space.names[105], "food[1].vy");
    // Observations never exceed the divergence bound (1e6): the space is finite.
    assert!(s.observation_space.low.iter().all(|l| *l == -1e6));
    assert!(s.observation_space.high.iter().all(|h| *h == 1e6));
    assert_eq!(s.action_space.names[0], "compartment[0].dorsal");
    assert_eq!(s.action_space.names[35], "compartment[11].ventral");
    assert!(s.action_space.low.iter().all(|l| *l == 0.0));
    assert!(s.action_space.high.iter().all(|h| *h == 1.0));
    assert_eq!(s.reward_range, [-0.01, 12.0]);
    assert_eq!(s.time_limit, 1000);
    assert_eq!(s.action_duration, 0.2 * 25.0);
}

#[test]
fn refused_calls_name_the_problem_and_change_nothing() {
    let mut env = Env::new(Scene::builtin("food").unwrap()).unwrap();
    assert_eq!(env.step(&[0.0; 36]), Err(EnvError::NoEpisode));
    env.reset(Some(1), &no_options()).unwrap();
    env.step(&[0.3; 36]).unwrap();
    let before = env.state();
    let err = env.step(&[0.0; 30]).unwrap_err();
    assert_eq!(err.to_string(), "action has 30 values, expected 36");
    let mut a = vec![0.5; 36];
    a[7] = f64::NAN;
    assert!(matches!(
        env.step(&a),
        Err(EnvError::ActionNotFinite { index: 7, .. })
    ));
    a[7] = 1.5;
    let err = env.step(&a).unwrap_err();
    assert_eq!(
        err.to_string(),
        "action[7] is 1.5, expected a value in [0, 1]"
    );
    a[7] = f64::INFINITY;
    assert!(matches!(
        env.step(&a),
        Err(EnvError::ActionNotFinite { index: 7, .. })
    ));
    let opts = ResetOptions {
        food_positions: Some(vec![[0.0, 0.0]]),
        ..no_options()
    };
    let err = env.reset(None, &opts).unwrap_err();
    assert!(
        err.to_string().contains("has 1 positions, expected 2"),
        "{err}"
    );
    assert_eq!(env.state(), before, "every refusal left the env as it was");
}

#[test]
fn the_same_scene_seed_and_actions_give_a_bitwise_identical_trajectory() {
    let mut scene = Scene::builtin("food").unwrap();
    scene.randomize.base_angle = Some([-0.3, 0.3]);
    scene.randomize.food_offset = Some(OffsetBox {
        x: [-0.5, 0.5],
        y: [-0.5, 0.5],
    });
    let run = |seed: u64| {
        let mut env = Env::new(scene.clone()).unwrap();
        env.reset(Some(seed), &no_options()).unwrap();
        let mut trace: Vec<u64> = env.observation().iter().map(|x| x.to_bits()).collect();
        for a in common::random_actions(9, 36, 60) {
            let out = env.step(&a).unwrap();
            trace.push(out.reward.to_bits());
            trace.extend(env.observation().iter().map(|x| x.to_bits()));
        }
        trace
    };
    assert_eq!(run(42), run(42));
    assert_ne!(
        run(42),
        run(43),
        "the seed matters when the scene is randomised"
    );
}

#[test]
fn reset_without_a_seed_draws_the_next_episode_reproducibly() {
    let mut scene = Scene::builtin("target").unwrap();
    scene.randomize.base_angle = Some([-0.5, 0.5]);
    let mut a = Env::new(scene.clone()).unwrap();
    let mut b = Env::new(scene).unwrap();
    let first = a.reset(Some(5), &no_options()).unwrap();
    assert_eq!((first.seed, first.episode), (5, 0));
    let theta0 = a.observation()[0];
    let second = a.reset(None, &no_options()).unwrap();
    assert_eq!((second.seed, second.episode), (5, 1));
    assert_ne!(a.observation()[0], theta0);
    b.reset(Some(5), &no_options()).unwrap();
    assert_eq!(b.observation()[0], theta0);
    b.reset(None, &no_options()).unwrap();
    assert_eq!(b.observation(), a.observation());
    let angle = ResetOptions {
        base_angle: Some(0.0),
        ..no_options()
    };
    b.reset(None, &angle).unwrap();
    let unturned = Env::new(Scene::builtin("target").unwrap()).unwrap();
    assert_eq!(
        b.observation(),
        unturned.observation(),
        "an explicit angle replaces the draw"
    );
}

#[test]
fn a_restored_state_reproduces_the_rest_of_the_episode_bit_for_bit() {
    let mut env = common::env("legacy-food");
    let actions = common::random_actions(4, 36, 20);
    for a in &actions[..10] {
        env.step(a).unwrap();
    }
    let saved = env.state();
    // Through JSON, as a client would hold it.
    let saved: EnvState = serde_json::from_str(&serde_json::to_string(&saved).unwrap()).unwrap();
    let tail = |env: &mut Env| {
        actions[10..]
            .iter()
            .flat_map(|a| {
                env.step(a).unwrap();
                env.observation().to_vec()
            })
            .collect::<Vec<f64>>()
    };
    let first = tail(&mut env);
    let mut other = common::env("legacy-food");
    other.set_state(&saved).unwrap();
    assert_eq!(tail(&mut other), first);
    let mut bad = saved.clone();
    bad.ode.pop();
    assert!(matches!(
        other.set_state(&bad),
        Err(EnvError::InvalidState { .. })
    ));
    let mut bad = saved.clone();
    bad.ode[5] = f64::NAN;
    let err = other.set_state(&bad).unwrap_err();
    assert!(err.to_string().contains("value 5 is not finite"), "{err}");
}

#[test]
fn eating_all_food_terminates_and_a_further_step_is_refused() {
    let mut env = Env::new(Scene::builtin("food").unwrap()).unwrap();
    let inside = ResetOptions {
        food_positions: Some(vec![[5.5, 4.5], [6.5, 4.5]]),
        ..no_options()
    };
    env.reset(Some(0), &inside).unwrap();
    let out = env.step(&[0.0; 36]).unwrap();
    assert_eq!(out.reward, 12.0);
    assert_eq!(out.info.eaten, vec![0, 1]);
    assert!(out.terminated && !out.truncated);
    assert_eq!(out.info.reason, Some(EndReason::AllFoodEaten));
    assert_eq!(env.step(&[0.0; 36]), Err(EnvError::EpisodeOver));
    env.reset(None, &no_options()).unwrap();
    assert_eq!(
        &env.observation()[98..100],
        &[5.0, 3.0],
        "reset brings the food back"
    );
}

#[test]
fn the_time_limit_truncates_without_terminating() {
    let mut scene = Scene::builtin("target").unwrap();
    if let TaskSpec::Target(t) = &mut scene.task {
        t.time_limit = 3;
    }
    let mut env = common::env_of(scene);
    for k in 1..=3 {
        let out = env.step(&[0.0; 30]).unwrap();
        assert_eq!(out.reward, -0.01);
        assert!(!out.terminated);
        assert_eq!(out.truncated, k == 3, "step {k}");
        assert_eq!(out.info.elapsed_steps, k);
    }
    assert_eq!(env.step(&[0.0; 30]), Err(EnvError::EpisodeOver));
}

#[test]
fn a_target_inside_a_compartment_is_hit() {
    for name in ["target", "legacy-target"] {
        let mut env = Env::new(Scene::builtin(name).unwrap()).unwrap();
        let on_arm = ResetOptions {
            target_positions: Some(vec![[3.5, 0.3]]),
            ..no_options()
        };
        env.reset(Some(0), &on_arm).unwrap();
        let out = env.step(&[0.0; 30]).unwrap();
        assert_eq!(out.reward, 10.0, "{name}");
        assert_eq!(out.info.targets_hit, vec![0]);
        assert_eq!(out.info.reason, Some(EndReason::ObjectiveAccomplished));
        assert!(out.terminated);
    }
}

#[test]
fn a_sequence_pays_each_target_and_ends_with_the_last() {
    let mut scene = Scene::builtin("target").unwrap();
    let t = |x: f64, reward: f64| {
        Objective::Target(Target {
            position: [x, 0.3],
            reward,
        })
    };
    if let TaskSpec::Target(task) = &mut scene.task {
        task.objective = Objective::Sequence(vec![t(2.5, 2.0), t(30.0, 9.0), t(4.5, 4.0)]);
    }
    let mut env = Env::new(scene).unwrap();
    // Move the unreachable middle target onto the arm for this episode.
    let opts = ResetOptions {
        target_positions: Some(vec![[2.5, 0.3], [6.5, 0.2], [4.5, 0.3]]),
        ..no_options()
    };
    env.reset(Some(0), &opts).unwrap();
    let rewards: Vec<(f64, bool)> = (0..3)
        .map(|_| {
            let o = env.step(&[0.0; 30]).unwrap();
            (o.reward, o.terminated)
        })
        .collect();
    assert_eq!(rewards, vec![(2.0, false), (9.0, false), (4.0, true)]);
}

#[test]
fn divergence_ends_the_episode_with_the_last_finite_state() {
    let mut scene = Scene::builtin("food").unwrap();
    scene.constants.pressure = 1e9;
    scene.integrator.steps_per_action = 5;
    let mut env = common::env_of(scene);
    let squeeze = {
        let mut s = env.state();
        s.ode[2] = 0.5;
        s
    };
    env.set_state(&squeeze).unwrap();
    let mut last = env.observation().to_vec();
    let out = loop {
        let out = env.step(&[1.0; 36]).unwrap();
        if out.terminated {
            break out;
        }
        last = env.observation().to_vec();
    };
    assert_eq!(out.info.reason, Some(EndReason::Diverged));
    assert_eq!(env.observation(), &last[..]);
    assert!(env.observation().iter().all(|x| x.is_finite()));
    assert_eq!(env.step(&[1.0; 36]), Err(EnvError::EpisodeOver));
}

#[test]
fn legacy_and_described_differ_and_both_stay_finite_for_long_runs() {
    let mut a = common::env("food");
    let mut b = common::env("legacy-food");
    for act in common::random_actions(11, 36, 200) {
        a.step(&act).unwrap();
        b.step(&act).unwrap();
    }
    assert!(a
        .observation()
        .iter()
        .chain(b.observation())
        .all(|x| x.is_finite()));
    let diff: f64 = a
        .observation()
        .iter()
        .zip(b.observation())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(diff > 1e-3, "the variants are different models");
}
