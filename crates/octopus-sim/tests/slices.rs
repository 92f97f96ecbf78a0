//! Stepping in slices (`begin_step` / `continue_step`) gives bit for bit what `step` gives,
//! whatever the slice sizes, for every integrator and both variants; abandoning a step puts
//! the state back and ends the episode.

use octopus_sim::scene::IntegratorKind;
use octopus_sim::{Env, EnvError, EpisodeStatus, ResetOptions, Scene};

fn actions(n: usize, count: usize) -> Vec<Vec<f64>> {
    (0..count)
        .map(|k| {
            (0..n)
                .map(|i| ((i * 7 + k * 5) % 11) as f64 / 10.0)
                .collect()
        })
        .collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn slices_reproduce_whole_steps() {
    for base in ["food", "legacy-food", "target", "legacy-target"] {
        for method in IntegratorKind::ALL {
            let mut scene = Scene::builtin(base).unwrap();
            scene.integrator.method = method;
            let mut whole = Env::new(scene.clone()).unwrap();
            let mut sliced = Env::new(scene).unwrap();
            whole.reset(Some(5), &ResetOptions::default()).unwrap();
            sliced.reset(Some(5), &ResetOptions::default()).unwrap();
            let n = whole.spec().action_space.len();
            for (k, a) in actions(n, 6).iter().enumerate() {
                let expected = whole.step(a).unwrap();
                sliced.begin_step(a).unwrap();
                // Slices of 1, 2, 3, .. integrator steps, different for every action.
                let mut budget = 1 + k as u32;
                let outcome = loop {
                    if let Some(out) = sliced.continue_step(budget).unwrap() {
                        break out;
                    }
                    budget = budget % 4 + 1;
                };
                assert_eq!(outcome, expected, "{base}/{} action {k}", method.name());
                assert_eq!(
                    bits(sliced.observation()),
                    bits(whole.observation()),
                    "{base}/{} action {k}",
                    method.name()
                );
                if expected.terminated || expected.truncated {
                    break;
                }
            }
        }
    }
}

#[test]
fn an_abandoned_step_restores_the_state_and_ends_the_episode() {
    let mut env = Env::new(Scene::builtin("food").unwrap()).unwrap();
    env.reset(Some(1), &ResetOptions::default()).unwrap();
    let a = vec![0.8; env.spec().action_space.len()];
    env.step(&a).unwrap();
    let before = env.state();
    env.begin_step(&vec![0.1; a.len()]).unwrap();
    assert_eq!(env.begin_step(&a), Err(EnvError::StepUnderWay));
    assert_eq!(env.continue_step(3).unwrap(), None);
    assert_eq!(env.step_progress(), Some(3));
    assert!(env.abandon_step());
    assert!(!env.abandon_step());
    let after = env.state();
    assert_eq!(bits(&after.ode), bits(&before.ode));
    assert_eq!(after.activations, before.activations);
    assert_eq!(env.status(), EpisodeStatus::Over);
    assert_eq!(env.continue_step(1), Err(EnvError::NoStepUnderWay));
    assert_eq!(env.step(&a), Err(EnvError::EpisodeOver));
    // A reset starts afresh.
    env.reset(None, &ResetOptions::default()).unwrap();
    assert!(env.step(&a).is_ok());
}

#[test]
fn a_reset_discards_a_step_under_way() {
    let mut env = Env::new(Scene::builtin("target").unwrap()).unwrap();
    env.reset(Some(2), &ResetOptions::default()).unwrap();
    let a = vec![0.5; env.spec().action_space.len()];
    env.begin_step(&a).unwrap();
    env.continue_step(1).unwrap();
    env.reset(Some(2), &ResetOptions::default()).unwrap();
    assert_eq!(env.step_progress(), None);
    let mut fresh = Env::new(Scene::builtin("target").unwrap()).unwrap();
    fresh.reset(Some(2), &ResetOptions::default()).unwrap();
    assert_eq!(bits(env.observation()), bits(fresh.observation()));
}
