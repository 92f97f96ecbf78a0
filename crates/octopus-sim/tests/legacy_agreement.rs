//! Teacher-forced agreement with the 2006 program on its recorded trajectories.
//!
//! For each file in `shared/reference/trajectories/`, the env is set to line k−1's observation,
//! line k's action is applied, and the result is compared with line k's observation. Because of
//! the legacy square-root pressure, rounding-level differences (glibc against HotSpot maths)
//! can grow to ~1e-5 in a single step near the resting state, so the bounds are 1e-4 on every
//! step and 1e-9 on at least 95% of steps. Reads `../shared/reference` as reference data and
//! skips with a message when it is absent.

use std::path::PathBuf;

use octopus_sim::{Env, ResetOptions, Scene};
use serde::Deserialize;

#[derive(Deserialize)]
struct Line {
    k: i64,
    #[serde(default)]
    action: Vec<f64>,
    #[serde(default)]
    reward: f64,
    #[serde(default)]
    terminal: bool,
    obs: Vec<f64>,
}

fn reference_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference");
    dir.is_dir().then_some(dir)
}

/// Largest absolute difference between the stepped observation and the recorded one, per step.
fn teacher_forced_errors(scene: &str, file: &std::path::Path) -> Vec<f64> {
    let lines: Vec<Line> = std::fs::read_to_string(file)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines[0].k, -1);
    let mut env = Env::new(Scene::builtin(scene).unwrap()).unwrap();
    env.reset(Some(0), &ResetOptions::default()).unwrap();
    assert_eq!(env.observation(), &lines[0].obs[..], "start state");
    let mut errors = Vec::new();
    for w in lines.windows(2) {
        let (prev, cur) = (&w[0], &w[1]);
        let mut state = env.state();
        state.ode = prev.obs.clone();
        env.set_state(&state).unwrap();
        let out = env.step(&cur.action).unwrap();
        assert_eq!(out.reward, cur.reward, "reward at k = {}", cur.k);
        assert_eq!(
            out.terminated || out.truncated,
            cur.terminal,
            "k = {}",
            cur.k
        );
        let err = env
            .observation()
            .iter()
            .zip(&cur.obs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        errors.push(err);
    }
    errors
}

#[test]
fn legacy_model_agrees_with_the_2006_program_step_by_step() {
    let Some(dir) = reference_dir() else {
        eprintln!("SKIPPED: ../shared/reference not found; legacy agreement not checked");
        return;
    };
    let mut files: Vec<_> = std::fs::read_dir(dir.join("trajectories"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "jsonl"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no trajectories found");
    for file in files {
        let errors = teacher_forced_errors("legacy-food", &file);
        let worst = errors.iter().copied().fold(0.0, f64::max);
        let close = errors.iter().filter(|&&e| e <= 1e-9).count();
        let share = close as f64 / errors.len() as f64;
        eprintln!(
            "{}: {} steps, worst {worst:.3e}, {:.1}% within 1e-9",
            file.display(),
            errors.len(),
            100.0 * share
        );
        assert!(
            worst <= 1e-4,
            "{}: worst step error {worst:e}",
            file.display()
        );
        assert!(
            share >= 0.95,
            "{}: only {:.1}% within 1e-9",
            file.display(),
            100.0 * share
        );
    }
}
