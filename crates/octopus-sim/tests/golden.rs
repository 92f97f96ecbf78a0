//! The default integrator's trajectories are pinned: optimisations of the force terms and the
//! integrator must not move them by more than 1e-12.
//!
//! `tests/data/golden.json` holds observations of the built-in scenes (both variants) after 100,
//! 1000 and 2000 actions of two fixed action sequences, written by the code before any
//! optimisation. Regenerate only for an intended change of the model:
//! `OCTOPUS_WRITE_GOLDEN=1 cargo test -p octopus-sim --test golden`.

mod common;

use std::collections::BTreeMap;

use octopus_sim::scene::{Objective, Target, TaskSpec};
use octopus_sim::{Env, ResetOptions, Scene};

const CHECKPOINTS: [usize; 3] = [100, 1000, 2000];
const SCENES: [&str; 4] = ["food", "legacy-food", "target", "legacy-target"];

/// The action pattern of `examples/throughput.rs`.
fn pattern(n: usize, k: usize) -> Vec<f64> {
    (0..n)
        .map(|i| ((i * 7 + (k % 8) * 3) % 10) as f64 / 9.0)
        .collect()
}

fn run(name: &str, sequence: &str) -> Vec<Vec<f64>> {
    let mut scene = Scene::builtin(name).unwrap();
    // Nothing is ever eaten or hit, so every run lasts the whole sequence.
    match &mut scene.task {
        TaskSpec::Food(f) => {
            f.time_limit = 1_000_000;
            f.mouth.center = [1e3, 1e3];
        }
        TaskSpec::Target(t) => {
            t.time_limit = 1_000_000;
            t.objective = Objective::Target(Target {
                position: [1e3, 1e3],
                reward: 1.0,
            });
        }
    }
    let mut env = Env::new(scene).unwrap();
    env.reset(Some(0), &ResetOptions::default()).unwrap();
    let n = env.spec().action_space.len();
    let random = common::random_actions(11, n, *CHECKPOINTS.last().unwrap());
    let mut out = Vec::new();
    for (k, r) in random.iter().enumerate() {
        let a = match sequence {
            "pattern" => pattern(n, k),
            _ => r.clone(),
        };
        let step = env.step(&a).unwrap();
        assert!(
            !step.terminated,
            "{name}/{sequence}: ended at {k}: {step:?}"
        );
        if CHECKPOINTS.contains(&(k + 1)) {
            out.push(env.observation().to_vec());
        }
    }
    out
}

#[test]
fn default_trajectories_are_unchanged_to_1e_12() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/golden.json");
    let mut now: BTreeMap<String, Vec<Vec<f64>>> = BTreeMap::new();
    for name in SCENES {
        for sequence in ["pattern", "random"] {
            now.insert(format!("{name}/{sequence}"), run(name, sequence));
        }
    }
    if std::env::var_os("OCTOPUS_WRITE_GOLDEN").is_some() {
        std::fs::write(&path, serde_json::to_string(&now).unwrap()).unwrap();
        return;
    }
    let golden: BTreeMap<String, Vec<Vec<f64>>> =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(
        golden.keys().collect::<Vec<_>>(),
        now.keys().collect::<Vec<_>>()
    );
    for (key, states) in &golden {
        for (c, (g, n)) in states.iter().zip(&now[key]).enumerate() {
            let worst = g
                .iter()
                .zip(n)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            eprintln!("{key} after {} actions: {worst:.1e}", CHECKPOINTS[c]);
            assert!(
                worst <= 1e-12,
                "{key} after {} actions: {worst:e}",
                CHECKPOINTS[c]
            );
        }
    }
}
