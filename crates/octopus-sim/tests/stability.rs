//! Stability under random and adversarial driving, at the default integrator settings.
//!
//! Property tests draw an arm (the 2006 one, or a generated arm of 1–24 compartments), a variant,
//! constants and a random action sequence, and check after every action that the state is
//! finite, did not diverge, that every compartment's area stays within [`AREA_BOUNDS`] of its
//! desired area and every node within [`REACH`] times (arm length + base width) of the base
//! centre. The documented ranges
//! of the constants (uniform draws) are:
//!
//! | constant | range | default |
//! |---|---|---|
//! | `pressure` | 2 – 20 | 10 |
//! | `muscle_active` | 0 – 0.2 | 0.1 |
//! | `muscle_passive` | 0.01 – 0.1 | 0.05 |
//! | `muscle_damping` (legacy) | −0.6 – 0 | −0.3 |
//! | `fluid_friction` | 0.5 – 2 | 1 |
//! | `friction_tangential` | 0.1 – 0.4 | 0.2 |
//! | `friction_perpendicular` | 0.5 – 2 | 1 |
//! | `repulsion_constant` | 0 – 0.08 | 0.04 |
//! | `gravity` | 0 – 0.02 | 0.01 |
//!
//! The adversarial runs drive the 2006 arm in both variants with all ones, dorsal against
//! ventral alternating every action, and dorsal/ventral bang-bang with half-periods of one to
//! six actions (the arm's resonance lies among them: `octopus bench stability` finds it).
//! 100,000-action episodes are `#[ignore]`d here (run them with `cargo test --release -p
//! octopus-sim --test stability -- --ignored`) and part of `octopus bench stability`.

use octopus_sim::scene::{ArmGenerator, Objective, Target, TaskSpec};
use octopus_sim::{EndReason, Env, ResetOptions, Scene, Variant};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Each compartment's `|A| / |A_des|` stays in this range.
const AREA_BOUNDS: [f64; 2] = [0.2, 3.0];
/// Every node stays within this many times (arm length + base width) of the base centre.
const REACH: f64 = 1.5;

/// A scene that never ends by itself: no food eaten, no target hit, no time limit to speak of.
fn endless(mut scene: Scene) -> Scene {
    match &mut scene.task {
        TaskSpec::Food(f) => {
            f.time_limit = u64::MAX;
            f.mouth.center = [1e5, 1e5];
        }
        TaskSpec::Target(t) => {
            t.time_limit = u64::MAX;
            t.objective = Objective::Target(Target {
                position: [1e5, 1e5],
                reward: 0.0,
            });
        }
    }
    scene
}

/// Checks the bounds on the env's current state; `desired` are the scene's areas.
fn check(env: &Env, desired: &[f64], length: f64) -> Result<(), String> {
    let y = env.observation();
    if let Some(i) = y.iter().position(|x| !x.is_finite()) {
        return Err(format!("state[{i}] = {}", y[i]));
    }
    let base = env.dynamics().base;
    let c = desired.len();
    let u0 = base.center + octopus_sim::math::Vec2::new(y[0].cos(), y[0].sin()) * base.radius;
    let l0 = base.center * 2.0 - u0;
    let node = |side: usize, j: usize| {
        if j == 0 {
            [u0, l0][side]
        } else {
            let o = 2 + 4 * (side * c + j - 1);
            octopus_sim::math::Vec2::new(y[o], y[o + 1])
        }
    };
    for j in 1..=c {
        let a =
            octopus_sim::math::quad_area(node(0, j - 1), node(0, j), node(1, j), node(1, j - 1));
        let r = a.abs() / desired[j - 1].abs();
        if !(AREA_BOUNDS[0]..=AREA_BOUNDS[1]).contains(&r) {
            return Err(format!("compartment {j}: area ratio {r}"));
        }
        for side in 0..2 {
            let d = (node(side, j) - base.center).norm();
            if d > REACH * length {
                return Err(format!("node {j} is {d} from the base"));
            }
        }
    }
    Ok(())
}

/// Runs `actions` through `scene` from its start, checking after each.
fn drive(scene: Scene, actions: impl Iterator<Item = Vec<f64>>) -> Result<(), String> {
    let desired: Vec<f64> = scene
        .arm
        .pairs
        .windows(2)
        .map(|w| {
            let v = |p: [f64; 2]| octopus_sim::math::v2(p);
            octopus_sim::math::quad_area(
                v(w[0].upper.position),
                v(w[1].upper.position),
                v(w[1].lower.position),
                v(w[0].lower.position),
            )
        })
        .collect();
    let length: f64 = scene
        .arm
        .pairs
        .windows(2)
        .map(|w| {
            let d =
                |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            d(w[0].upper.position, w[1].upper.position)
        })
        .sum::<f64>()
        + {
            let b = &scene.arm.pairs[0];
            let d =
                |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            d(b.upper.position, b.lower.position)
        };
    let mut env = Env::new(endless(scene)).map_err(|e| e.to_string())?;
    env.reset(Some(0), &ResetOptions::default()).unwrap();
    for (k, a) in actions.enumerate() {
        let out = env.step(&a).map_err(|e| e.to_string())?;
        if out.info.reason == Some(EndReason::Diverged) {
            return Err(format!("diverged at action {k}"));
        }
        check(&env, &desired, length).map_err(|e| format!("action {k}: {e}"))?;
    }
    Ok(())
}

fn random_actions(seed: u64, n: usize, count: usize) -> impl Iterator<Item = Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count).map(move |_| (0..n).map(|_| rng.gen::<f64>()).collect())
}

prop_compose! {
    fn constants()(
        pressure in 2.0..20.0,
        active in 0.0..0.2,
        passive in 0.01..0.1,
        damping in -0.6..0.0,
        fluid in 0.5..2.0,
        tangential in 0.1..0.4,
        perpendicular in 0.5..2.0,
        repulsion in 0.0..0.08,
        gravity in 0.0..0.02,
    ) -> octopus_sim::Constants {
        octopus_sim::Constants {
            pressure,
            muscle_active: active,
            muscle_passive: passive,
            muscle_damping: damping,
            fluid_friction: fluid,
            friction_tangential: tangential,
            friction_perpendicular: perpendicular,
            repulsion_constant: repulsion,
            gravity,
            ..octopus_sim::Constants::default()
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(192))]

    #[test]
    fn random_arms_constants_and_actions_stay_bounded(
        compartments in 0usize..=24,
        legacy in any::<bool>(),
        constants in constants(),
        seed in any::<u64>(),
    ) {
        // 0 stands for the 2006 arm.
        let mut scene = if compartments == 0 {
            Scene::builtin("food").unwrap()
        } else {
            ArmGenerator::with_compartments(compartments).scene()
        };
        scene.variant = if legacy { Variant::Legacy } else { Variant::Described };
        scene.constants = constants;
        let n = 3 * scene.compartments();
        let r = drive(scene, random_actions(seed, n, 40));
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}

/// `steps` actions of a pattern over the 2006 arm in both variants.
fn adversarial(pattern: impl Fn(usize, usize) -> Vec<f64>, steps: usize) {
    for name in ["food", "legacy-food"] {
        let scene = Scene::builtin(name).unwrap();
        let n = 3 * scene.compartments();
        let r = drive(scene, (0..steps).map(|k| pattern(k, n)));
        assert!(r.is_ok(), "{name}: {}", r.unwrap_err());
    }
}

/// Dorsal muscles fully on (ventral off) when `on`, the other way round otherwise.
fn side(on: bool, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| match i % 3 {
            0 => on as u8 as f64,
            2 => !on as u8 as f64,
            _ => 0.0,
        })
        .collect()
}

#[test]
fn all_ones_for_300_actions() {
    adversarial(|_, n| vec![1.0; n], 300);
}

#[test]
fn dorsal_and_ventral_alternating_every_action() {
    adversarial(|k, n| side(k % 2 == 0, n), 300);
}

#[test]
fn bang_bang_at_every_half_period_up_to_six_actions() {
    for half in 1..=6 {
        adversarial(|k, n| side((k / half) % 2 == 0, n), 120);
    }
}

#[test]
#[ignore = "100,000 actions per scene: run with --ignored, in release"]
fn hundred_thousand_random_actions() {
    for name in ["food", "legacy-food"] {
        let scene = Scene::builtin(name).unwrap();
        let n = 3 * scene.compartments();
        let r = drive(scene, random_actions(7, n, 100_000));
        assert!(r.is_ok(), "{name}: {}", r.unwrap_err());
    }
}
