//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use octopus_sim::{Env, ResetOptions, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The shared reference folder (`shared/reference` beside the repository), if present.
/// `OCTOPUS_REFERENCE_DIR` overrides the location.
pub fn reference_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("OCTOPUS_REFERENCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference")
        });
    dir.is_dir().then_some(dir)
}

/// A built-in scene's env, reset with seed 0.
pub fn env(name: &str) -> Env {
    env_of(Scene::builtin(name).unwrap())
}

/// The env of a scene, reset with seed 0.
pub fn env_of(scene: Scene) -> Env {
    let mut e = Env::new(scene).unwrap();
    e.reset(Some(0), &ResetOptions::default()).unwrap();
    e
}

/// A reproducible sequence of random actions.
pub fn random_actions(seed: u64, len: usize, count: usize) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| (0..len).map(|_| rng.gen::<f64>()).collect())
        .collect()
}
