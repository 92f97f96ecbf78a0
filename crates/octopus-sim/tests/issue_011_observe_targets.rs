//! Issue 11: targets can be randomised, so without their positions the target task is only
//! partially observable. `observe_targets = true` on a target task appends this episode's
//! target positions (`x, y` per target, depth-first file order) to the observation, built
//! through the `Task` trait; off (the default) the observation is the 2006 one, bit for bit.

mod common;

use octopus_sim::scene::{IntegratorKind, Objective, OffsetBox, Target, TaskSpec};
use octopus_sim::{Env, EnvBatch, ResetOptions, Scene};

/// The built-in target scene with three targets whose positions are randomised.
fn randomised(observe: bool) -> Scene {
    let mut scene = Scene::builtin("target").unwrap();
    let t = |x: f64, y: f64| {
        Objective::Target(Target {
            position: [x, y],
            reward: 1.0,
        })
    };
    let TaskSpec::Target(task) = &mut scene.task else {
        panic!("the target scene has a target task")
    };
    task.objective = Objective::Sequence(vec![t(20.0, 3.0), t(25.0, -3.0), t(30.0, 0.0)]);
    task.observe_targets = observe;
    scene.randomize.target_offset = Some(OffsetBox {
        x: [-1.0, 1.0],
        y: [-2.0, 2.0],
    });
    scene
}

fn tail(obs: &[f64], n: usize) -> Vec<[f64; 2]> {
    obs[obs.len() - 2 * n..]
        .chunks_exact(2)
        .map(|p| [p[0], p[1]])
        .collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn the_spec_appends_two_named_bounded_values_per_target() {
    let off = Env::new(randomised(false)).unwrap();
    let on = Env::new(randomised(true)).unwrap();
    let (a, b) = (&off.spec().observation_space, &on.spec().observation_space);
    assert_eq!(b.len(), a.len() + 6);
    assert_eq!(b.shape, vec![a.len() + 6]);
    assert_eq!(b.names[..a.len()], a.names[..]);
    let appended: Vec<&str> = b.names[a.len()..].iter().map(String::as_str).collect();
    assert_eq!(
        appended,
        [
            "target[0].x",
            "target[0].y",
            "target[1].x",
            "target[1].y",
            "target[2].x",
            "target[2].y"
        ]
    );
    let bound = on.scene().divergence_bound;
    assert!(b.low.iter().all(|&l| l == -bound) && b.high.iter().all(|&h| h == bound));
    assert_eq!((b.low.len(), b.high.len()), (b.len(), b.len()));
    // Before the first reset the targets are the scene's nominal positions.
    assert_eq!(
        tail(on.observation(), 3),
        vec![[20.0, 3.0], [25.0, -3.0], [30.0, 0.0]]
    );
}

#[test]
fn the_observation_carries_this_episodes_targets_and_the_same_physics() {
    let mut off = Env::new(randomised(false)).unwrap();
    let mut on = Env::new(randomised(true)).unwrap();
    let n = off.observation().len();
    let mut seen = Vec::new();
    for seed in [1, 2] {
        off.reset(Some(seed), &ResetOptions::default()).unwrap();
        on.reset(Some(seed), &ResetOptions::default()).unwrap();
        let actions = common::random_actions(seed, 30, 5);
        for a in std::iter::once(None).chain(actions.iter().map(Some)) {
            if let Some(a) = a {
                let (x, y) = (off.step(a).unwrap(), on.step(a).unwrap());
                assert_eq!(x, y, "the same outcome");
            }
            let obs = on.observation();
            assert_eq!(obs.len(), n + 6);
            assert_eq!(
                bits(&obs[..n]),
                bits(off.observation()),
                "the state is the same"
            );
            let targets = tail(obs, 3);
            assert_eq!(targets, on.state().task.targets, "the episode's targets");
            let low = &on.spec().observation_space.low;
            let high = &on.spec().observation_space.high;
            assert!(obs
                .iter()
                .zip(low.iter().zip(high))
                .all(|(v, (l, h))| l <= v && v <= h));
        }
        seen.push(tail(on.observation(), 3));
    }
    let nominal = vec![[20.0, 3.0], [25.0, -3.0], [30.0, 0.0]];
    assert_ne!(seen[0], nominal, "randomised");
    assert_ne!(seen[0], seen[1], "drawn anew per seed");
}

#[test]
fn reset_options_and_restored_states_show_in_the_observation() {
    let mut env = Env::new(randomised(true)).unwrap();
    let given = vec![[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]];
    let opts = ResetOptions {
        target_positions: Some(given.clone()),
        ..ResetOptions::default()
    };
    env.reset(Some(3), &opts).unwrap();
    assert_eq!(tail(env.observation(), 3), given);
    let saved = env.state();
    env.reset(Some(4), &ResetOptions::default()).unwrap();
    assert_ne!(tail(env.observation(), 3), given);
    env.set_state(&saved).unwrap();
    assert_eq!(tail(env.observation(), 3), given);
}

#[test]
fn a_batch_observes_what_lone_envs_observe() {
    // RK4 runs the batch as SIMD lanes, Dormand–Prince one environment after another.
    for method in [IntegratorKind::Rk4, IntegratorKind::Dopri5] {
        let mut scene = randomised(true);
        scene.integrator.method = method;
        let mut batch = EnvBatch::new(scene.clone(), 5).unwrap();
        assert_eq!(batch.in_lanes(), method == IntegratorKind::Rk4);
        let mut lone: Vec<Env> = (0..5).map(|_| Env::new(scene.clone()).unwrap()).collect();
        let d = lone[0].spec().observation_space.len();
        assert_eq!(batch.observations().len(), 5 * d, "{method:?}");
        for (i, env) in lone.iter_mut().enumerate() {
            batch
                .reset(i, Some(i as u64), &ResetOptions::default())
                .unwrap();
            env.reset(Some(i as u64), &ResetOptions::default()).unwrap();
        }
        let actions = common::random_actions(9, 30, 3);
        for a in &actions {
            batch.step(&a.repeat(5)).unwrap();
            for (i, env) in lone.iter_mut().enumerate() {
                env.step(a).unwrap();
                assert_eq!(
                    bits(batch.observation(i)),
                    bits(env.observation()),
                    "{method:?}: env {i}"
                );
            }
        }
        let saved = lone[2].state();
        batch.set_state(4, &saved).unwrap();
        assert_eq!(bits(batch.observation(4)), bits(lone[2].observation()));
        assert_eq!(batch.state(4), saved);
    }
}

#[test]
fn the_option_is_off_by_default_and_leaves_the_scene_format_alone() {
    let scene = Scene::builtin("target").unwrap();
    let TaskSpec::Target(t) = &scene.task else {
        panic!("target task")
    };
    assert!(!t.observe_targets);
    let json = serde_json::to_string(&scene).unwrap();
    assert!(!json.contains("observe_targets"), "not written when off");
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["task"]["observe_targets"] = true.into();
    let on = Scene::from_json_value(v.clone()).unwrap();
    let env = Env::new(on).unwrap();
    assert_eq!(
        env.spec().observation_space.len(),
        Env::new(scene).unwrap().spec().observation_space.len() + 2
    );
    v["task"]["observe_target"] = true.into();
    assert!(
        Scene::from_json_value(v).is_err(),
        "a misspelt option is refused"
    );
}
