//! The pruned, compiled model equals the full one: every force term, gravity and buoyancy as two
//! terms everywhere, repulsion over all pairs, evaluated one item at a time.
//!
//! After each of 1,000 random actions spread over several scenes (the 2006 ones in both
//! variants, a scene with several constants zero, a generated arm, and an arm folded into a
//! hairpin so that its two legs repel), the derivative of the state reached is computed both
//! ways and must agree to 1e-12 in every component.

use octopus_sim::bodies::Bodies;
use octopus_sim::dynamics::Dynamics;
use octopus_sim::forces::{ForceTerm, Repulsion};
use octopus_sim::integrators::OdeSystem;
use octopus_sim::scene::{Arm, Node, NodePair, TaskSpec};
use octopus_sim::{Env, ResetOptions, Scene, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A 16-compartment arm folded into a hairpin: out along +x, round a bend, back along −x with
/// the two legs 0.6 apart (inside the repulsion threshold 0.7).
fn hairpin(variant: Variant) -> Scene {
    let mut centre: Vec<([f64; 2], [f64; 2])> = Vec::new(); // (point, left normal)
    for i in 0..=6 {
        centre.push(([i as f64, 0.5], [0.0, 1.0]));
    }
    for k in 1..=3 {
        let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / 4.0;
        let (s, c) = a.sin_cos();
        centre.push(([6.0 + 0.8 * c, 1.3 + 0.8 * s], [-c, -s]));
    }
    for i in (0..=6).rev() {
        centre.push(([i as f64, 2.1], [0.0, -1.0]));
    }
    let mut scene = Scene::builtin("target").unwrap();
    scene.name = "hairpin".into();
    scene.variant = variant;
    scene.arm = Arm {
        pairs: centre
            .iter()
            .map(|(p, n)| {
                let node = |s: f64| Node {
                    mass: 1.0,
                    position: [p[0] + s * 0.5 * n[0], p[1] + s * 0.5 * n[1]],
                    velocity: [0.0, 0.0],
                };
                NodePair {
                    upper: node(1.0),
                    lower: node(-1.0),
                }
            })
            .collect(),
    };
    if let TaskSpec::Target(t) = &mut scene.task {
        t.time_limit = 100_000;
    }
    scene.validate().unwrap();
    scene
}

/// Pairs closer than the repulsion threshold.
fn close_pairs(pos: &[octopus_sim::math::Vec2], threshold: f64) -> usize {
    let mut n = 0;
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            n += ((pos[i] - pos[j]).norm() < threshold) as usize;
        }
    }
    n
}

/// Steps `scene` through `actions` random actions and compares the two models at each state.
/// Returns the largest number of repelling pairs seen.
fn compare(scene: Scene, actions: usize, seed: u64) -> usize {
    let mut env = Env::new(scene.clone()).unwrap();
    env.reset(Some(seed), &ResetOptions::default()).unwrap();
    let full_model = Dynamics::unpruned(&scene);
    assert!(!full_model.is_compiled());
    assert!(env.dynamics().is_compiled(), "{}", scene.name);
    let n = env.spec().action_space.len();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut most = 0;
    for k in 0..actions {
        let a: Vec<f64> = (0..n).map(|_| rng.gen()).collect();
        let out = env.step(&a).unwrap();
        if out.terminated || out.truncated {
            env.reset(None, &ResetOptions::default()).unwrap();
        }
        let y = env.observation().to_vec();
        let mut fast = env.dynamics().clone();
        let mut full = full_model.clone();
        full.activation.copy_from_slice(&fast.activation);
        full.bodies.active.copy_from_slice(&fast.bodies.active);
        let (mut d1, mut d2) = (vec![0.0; y.len()], vec![0.0; y.len()]);
        fast.derivative(&y, &mut d1);
        full.derivative(&y, &mut d2);
        for (i, (a, b)) in d1.iter().zip(&d2).enumerate() {
            assert!(
                (a - b).abs() <= 1e-12,
                "{} action {k} component {i}: {a} vs {b}",
                scene.name
            );
        }
        most = most.max(close_pairs(
            &full.bodies.pos,
            scene.constants.repulsion_threshold,
        ));
    }
    most
}

#[test]
fn pruned_compiled_forces_equal_the_full_computation() {
    let mut sparse = Scene::builtin("food").unwrap();
    sparse.name = "food, no pressure, gravity or repulsion".into();
    sparse.constants.pressure = 0.0;
    sparse.constants.gravity = 0.0;
    sparse.constants.repulsion_constant = 0.0;
    let mut legacy_limp = Scene::builtin("legacy-food").unwrap();
    legacy_limp.name = "legacy food, limp muscles, surface below the arm".into();
    legacy_limp.constants.muscle_active = 0.0;
    legacy_limp.constants.muscle_passive = 0.0;
    legacy_limp.constants.muscle_damping = 0.0;
    legacy_limp.constants.surface_level = 0.3;
    let mut scenes = vec![
        (Scene::builtin("food").unwrap(), 150),
        (Scene::builtin("legacy-food").unwrap(), 150),
        (Scene::builtin("target").unwrap(), 100),
        (Scene::builtin("legacy-target").unwrap(), 100),
        (sparse, 50),
        (legacy_limp, 50),
        (Scene::builtin("arm-9").unwrap(), 50),
    ];
    for s in scenes.iter_mut() {
        if let TaskSpec::Food(f) = &mut s.0.task {
            f.time_limit = 100_000;
        }
    }
    let mut total = 0;
    for (i, (scene, actions)) in scenes.into_iter().enumerate() {
        compare(scene, actions, i as u64);
        total += actions;
    }
    for (variant, seed) in [(Variant::Described, 10), (Variant::Legacy, 11)] {
        let most = compare(hairpin(variant), 175, seed);
        assert!(
            most >= 5,
            "the folded arm's legs repel ({most} close pairs)"
        );
        total += 175;
    }
    assert!(total >= 1000);
}

/// Arms of every length modulo eight: the kernels' sections hold whole chunks of four nodes,
/// a chunk's view shifted by one node reads the next section's first slot, which only lanes
/// past the last compartment may see, and the ladder of the AVX-512 copy runs chunks of eight,
/// whose upper half lies past a section of an odd number of fours.
#[test]
fn compiled_forces_equal_the_full_computation_for_every_section_fill() {
    for c in 1..=17 {
        compare(
            Scene::builtin(&format!("arm-{c}")).unwrap(),
            20,
            100 + c as u64,
        );
    }
}

/// The sweep finds every pair the all-pairs search finds, on the folded arm's geometry.
#[test]
fn the_broad_phase_equals_all_pairs_on_a_folded_arm() {
    let scene = hairpin(Variant::Described);
    let d = Dynamics::unpruned(&scene);
    let mut b: Bodies = d.bodies.clone();
    for (i, p) in scene.arm.pairs.iter().enumerate() {
        b.pos[i] = octopus_sim::math::v2(p.upper.position);
        b.pos[scene.arm.pairs.len() + i] = octopus_sim::math::v2(p.lower.position);
    }
    let mut full = b.clone();
    let k = scene.constants;
    Repulsion::new(
        k.repulsion_constant,
        k.repulsion_power,
        k.repulsion_threshold,
    )
    .apply(&mut b);
    Repulsion::all_pairs(
        k.repulsion_constant,
        k.repulsion_power,
        k.repulsion_threshold,
    )
    .apply(&mut full);
    for (x, y) in b.force.iter().zip(&full.force) {
        assert!((x - y).norm() <= 1e-12);
    }
    assert!(b.force.iter().filter(|f| f.norm() > 0.0).count() >= 10);
    assert!(matches!(d.terms.last(), Some(ForceTerm::Buoyancy(_))));
}
