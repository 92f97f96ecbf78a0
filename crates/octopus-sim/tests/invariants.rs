//! Physical invariants of the model: momentum, energy, mirror symmetry, area restoration.

mod common;

use octopus_sim::bodies::Bodies;
use octopus_sim::forces::Repulsion;
use octopus_sim::math::Vec2;
use octopus_sim::scene::{Food, TaskSpec};
use octopus_sim::{Constants, Env, ResetOptions, Scene, Variant};
use proptest::prelude::*;

/// Constants with every force switched off.
fn silent() -> Constants {
    Constants {
        gravity: 0.0,
        fluid_friction: 0.0,
        friction_tangential: 0.0,
        friction_perpendicular: 0.0,
        pressure: 0.0,
        muscle_active: 0.0,
        muscle_passive: 0.0,
        muscle_damping: 0.0,
        repulsion_constant: 0.0,
        ..Constants::default()
    }
}

proptest! {
    #[test]
    fn repulsion_forces_sum_to_zero(
        pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 2..40)
    ) {
        let mut b = Bodies::new(vec![1.0; pts.len()]);
        for (i, (x, y)) in pts.iter().enumerate() {
            b.pos[i] = Vec2::new(*x, *y);
        }
        Repulsion::new(0.04, 2.3, 0.7).apply(&mut b);
        let total: Vec2 = b.force.iter().sum();
        let scale: f64 = b.force.iter().map(|f| f.norm()).sum::<f64>().max(1.0);
        prop_assert!(total.norm() <= 1e-12 * scale, "net force {total:?}");
    }
}

/// The food scene with repulsion only and three food pieces in a tight cluster away from the
/// arm: the free particles' total momentum must not change.
#[test]
fn repulsion_alone_conserves_the_momentum_of_free_particles() {
    let mut scene = Scene::builtin("food").unwrap();
    scene.constants = Constants {
        repulsion_constant: 0.04,
        ..silent()
    };
    let TaskSpec::Food(task) = &mut scene.task else {
        unreachable!()
    };
    task.mouth.center = [100.0, 100.0];
    task.food = [
        ([30.0, -30.0], [0.01, 0.0]),
        ([30.3, -30.1], [-0.02, 0.01]),
        ([30.1, -29.7], [0.0, 0.0]),
    ]
    .iter()
    .enumerate()
    .map(|(i, (p, v))| Food {
        mass: 1.0 + i as f64,
        position: *p,
        velocity: *v,
        reward: 1.0,
    })
    .collect();
    let mut env = common::env_of(scene);
    let momentum = |e: &Env| {
        let o = e.observation();
        let base = o.len() - 12;
        (0..3).fold(Vec2::zeros(), |acc, k| {
            acc + Vec2::new(o[base + 4 * k + 2], o[base + 4 * k + 3]) * (1.0 + k as f64)
        })
    };
    let before = momentum(&env);
    let start = env.observation().to_vec();
    for _ in 0..5 {
        env.step(&[0.0; 36]).unwrap();
    }
    let after = momentum(&env);
    assert!((after - before).norm() < 1e-12, "{before:?} -> {after:?}");
    assert_ne!(
        &start[start.len() - 12..],
        &env.observation()[start.len() - 12..],
        "they moved"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// Friction alone (either law): every free particle's kinetic energy never increases.
    #[test]
    fn friction_alone_never_increases_kinetic_energy(
        seed in 0u64..1000,
        legacy in any::<bool>(),
    ) {
        let mut scene = Scene::builtin("food").unwrap();
        scene.variant = if legacy { Variant::Legacy } else { Variant::Described };
        scene.constants = Constants {
            fluid_friction: 1.0,
            friction_tangential: 0.2,
            friction_perpendicular: 1.0,
            ..silent()
        };
        if let TaskSpec::Food(f) = &mut scene.task {
            f.mouth.center = [100.0, 100.0]; // nothing gets eaten
        }
        let mut env = common::env_of(scene);
        let mut state = env.state();
        let kicks = common::random_actions(seed, state.ode.len(), 1).remove(0);
        for s in 0..(state.ode.len() - 2) / 4 {
            state.ode[2 + 4 * s + 2] = kicks[4 * s] - 0.5;
            state.ode[2 + 4 * s + 3] = kicks[4 * s + 1] - 0.5;
        }
        env.set_state(&state).unwrap();
        let ke = |o: &[f64]| -> f64 {
            (0..(o.len() - 2) / 4).map(|s| o[4 + 4 * s].powi(2) + o[5 + 4 * s].powi(2)).sum()
        };
        let mut last = ke(env.observation());
        for _ in 0..5 {
            env.step(&[0.0; 36]).unwrap();
            let now = ke(env.observation());
            prop_assert!(now <= last, "kinetic energy rose from {last} to {now}");
            last = now;
        }
        prop_assert!(last > 0.0);
    }
}

/// Mirrors a scene about the x axis: `y -> -y`, upper and lower swap.
fn mirrored(scene: &Scene) -> Scene {
    let mut m = scene.clone();
    let flip = |p: [f64; 2]| [p[0], -p[1]];
    for pair in &mut m.arm.pairs {
        std::mem::swap(&mut pair.upper, &mut pair.lower);
        for n in [&mut pair.upper, &mut pair.lower] {
            n.position = flip(n.position);
            n.velocity = flip(n.velocity);
        }
    }
    if let TaskSpec::Food(f) = &mut m.task {
        f.mouth.center = flip(f.mouth.center);
        for food in &mut f.food {
            food.position = flip(food.position);
            food.velocity = flip(food.velocity);
        }
    }
    m
}

/// An arm mirrored about its axis with mirrored actions (dorsal and ventral swapped) follows the
/// mirrored trajectory. Both copies are fully submerged (surface far above), so gravity and
/// buoyancy cancel in both. The described model holds to 1e-12 over 30 actions (measured:
/// about 1e-14). The legacy square-root pressure is not Lipschitz at the resting state, so the
/// rounding differences of the two summation orders (1e-12 after one action) grow like √ε to
/// 4e-8 after two and 1e-2 after five (LEGACY-MODEL.md §12); it is held to 1e-11 for one action.
#[test]
fn a_mirrored_arm_with_mirrored_actions_follows_the_mirrored_trajectory() {
    for (name, tol, actions) in [("food", 1e-12, 30), ("legacy-food", 1e-11, 1)] {
        mirror_check(name, tol, actions);
    }
}

fn mirror_check(name: &str, tol: f64, actions: usize) {
    let mut scene = Scene::builtin(name).unwrap();
    scene.constants.surface_level = 1e3;
    let mut a = common::env_of(scene.clone());
    let mut b = common::env_of(mirrored(&scene));
    let c = scene.compartments();
    for action in common::random_actions(3, 3 * c, actions) {
        let mut flipped = action.clone();
        for k in 0..c {
            flipped.swap(3 * k, 3 * k + 2);
        }
        a.step(&action).unwrap();
        b.step(&flipped).unwrap();
        let (oa, ob) = (a.observation(), b.observation());
        // theta' = pi - theta (mod 2 pi), omega' = -omega
        let dtheta = (oa[0] + ob[0] - std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
        assert!(
            dtheta.min(std::f64::consts::TAU - dtheta) < tol,
            "theta {} vs {}",
            oa[0],
            ob[0]
        );
        assert!((oa[1] + ob[1]).abs() < tol);
        let upper = |j: usize| 2 + 4 * (j - 1);
        let lower = |j: usize| 2 + 4 * c + 4 * (j - 1);
        for j in 1..=c {
            for (ia, ib) in [(upper(j), lower(j)), (lower(j), upper(j))] {
                for (q, sign) in [(0, 1.0), (1, -1.0), (2, 1.0), (3, -1.0)] {
                    let d = (oa[ia + q] - sign * ob[ib + q]).abs();
                    assert!(d < tol, "node {j} component {q}: {d:e}");
                }
            }
        }
        for k in 0..2 {
            let o = 2 + 8 * c + 4 * k;
            for (q, sign) in [(0, 1.0), (1, -1.0), (2, 1.0), (3, -1.0)] {
                assert!((oa[o + q] - sign * ob[o + q]).abs() < tol);
            }
        }
    }
}

/// A single compartment squeezed to 60% of its area and released (all actions zero) returns
/// towards its desired area, under both pressure laws.
#[test]
fn a_squeezed_compartment_returns_towards_its_desired_area() {
    for variant in [Variant::Described, Variant::Legacy] {
        let mut scene = Scene::builtin("arm-1").unwrap();
        scene.variant = variant;
        scene.constants.gravity = 0.0;
        let mut env = common::env_of(scene);
        let mut state = env.state();
        // Tip pair moved to x = 0.6: area 0.6 of the unit square.
        state.ode[2] = 0.6;
        state.ode[6] = 0.6;
        env.set_state(&state).unwrap();
        let mut d = env.dynamics().clone();
        let area = |d: &mut octopus_sim::dynamics::Dynamics, y: &[f64]| {
            d.load(y);
            let p = &d.bodies.pos;
            octopus_sim::math::quad_area(p[0], p[1], p[3], p[2])
        };
        let a0 = area(&mut d, env.observation());
        assert!((a0 - 0.6).abs() < 1e-12, "{a0}");
        let mut best = (a0 - 1.0).abs();
        for _ in 0..10 {
            env.step(&[0.0; 3]).unwrap();
            best = best.min((area(&mut d, env.observation()) - 1.0).abs());
        }
        assert!(
            best < 0.5 * (a0 - 1.0).abs(),
            "{variant:?}: area error only fell to {best}"
        );
    }
}

#[test]
fn eaten_food_leaves_the_physics_and_its_entries_freeze() {
    let mut env = Env::new(Scene::builtin("food").unwrap()).unwrap();
    let opts = ResetOptions {
        food_positions: Some(vec![[6.0, 4.5], [6.0, 3.0]]),
        ..ResetOptions::default()
    };
    env.reset(Some(0), &opts).unwrap();
    let out = env.step(&[0.0; 36]).unwrap();
    assert_eq!(out.info.eaten, vec![0]);
    assert_eq!(
        out.reward, 5.0,
        "the food's reward replaces the step reward"
    );
    assert!(!out.terminated);
    let frozen = env.observation()[98..102].to_vec();
    for _ in 0..3 {
        let out = env.step(&[1.0; 36]).unwrap();
        assert_eq!(out.reward, -0.01);
        assert_eq!(&env.observation()[98..102], &frozen[..]);
    }
}
