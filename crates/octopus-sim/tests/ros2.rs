//! The banded ROS2 on the arm (`integrators/ros2.rs`): the structure the arm declares covers
//! its Jacobian but for repulsion between particles far apart along the arm; the banded method
//! is the dense one where that structure is complete; it is as accurate and as stable where it
//! is not (a folded arm, repulsion across the fold); it converges at order 2.

mod common;

use std::collections::HashSet;

use octopus_sim::dynamics::Dynamics;
use octopus_sim::integrators::{Integrator, OdeSystem, Rk4, Ros2};
use octopus_sim::scene::NodePair;
use octopus_sim::{ArmGenerator, Scene, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The model of `scene` and its state after a reset, with activations drawn from `seed`.
fn model(scene: &Scene, seed: u64) -> (Dynamics, Vec<f64>) {
    let env = common::env_of(scene.clone());
    let mut d = env.dynamics().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for a in d.activation.iter_mut() {
        *a = rng.gen();
    }
    (d, env.observation().to_vec())
}

/// A 40-compartment arm rolled into a spiral whose second turn lies 0.5 inside the first,
/// closer than the repulsion threshold (0.7): repulsion acts across the fold from the start.
fn folded() -> Scene {
    let mut scene = ArmGenerator::with_compartments(40).scene();
    let (r0, pitch) = (6.0, 1.5);
    let mut phi = 0.0f64;
    for pair in scene.arm.pairs.iter_mut() {
        let r = r0 - pitch * phi / std::f64::consts::TAU;
        let at = |radius: f64| [radius * phi.cos(), radius * phi.sin()];
        let NodePair { upper, lower } = pair;
        // Anticlockwise, the upper (dorsal) side is on the left: inside.
        upper.position = at(r - 0.5);
        lower.position = at(r + 0.5);
        phi += 1.0 / r;
    }
    scene.name = "folded".into();
    scene
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// `steps` ROS2 steps of length `h` from `y0`, banded (the arm's declared structure) or dense.
fn ros2(d: &Dynamics, y0: &[f64], h: f64, steps: u32, banded: bool) -> Vec<f64> {
    let mut d = d.clone();
    let mut r = if banded {
        Ros2::for_system(&d)
    } else {
        Ros2::new(d.dim())
    };
    assert_eq!(r.band_shape().is_some(), banded);
    let mut y = y0.to_vec();
    r.advance(&mut d, &mut y, h, steps);
    y
}

/// The same time with RK4 at a small step: a reference far more accurate than ROS2's steps.
fn reference(d: &Dynamics, y0: &[f64], t: f64) -> Vec<f64> {
    let mut d = d.clone();
    let mut y = y0.to_vec();
    Rk4::new(d.dim()).advance(&mut d, &mut y, t / 2000.0, 2000);
    y
}

/// Entries of the state that are coordinates or velocities of each particle (`θ, ω` of both
/// base particles).
fn particles_of(d: &Dynamics, entry: usize) -> Vec<usize> {
    let l = d.layout;
    if entry < 2 {
        vec![l.upper(0), l.lower(0)]
    } else {
        vec![l.slot_particles()[(entry - 2) / 4]]
    }
}

/// Forward differences of the model at `y`: every non-zero entry of the Jacobian outside the
/// declared structure is a coupling by repulsion between two particles closer than the
/// threshold. Returns `(non-zeros inside, declared, undeclared non-zeros)`.
fn check_structure(scene: &Scene, d: &mut Dynamics, y: &[f64]) -> (usize, usize, usize) {
    let n = d.dim();
    let declared: HashSet<(usize, usize)> = d.jacobian_sparsity().unwrap().couplings().collect();
    d.load(y);
    let pos = d.bodies.pos.clone();
    let threshold = scene.constants.repulsion_threshold * (1.0 + 1e-6);
    let (mut f0, mut f, mut t) = (vec![0.0; n], vec![0.0; n], y.to_vec());
    d.derivative(y, &mut f0);
    let (mut inside, mut outside) = (0, 0);
    for j in 0..n {
        t[j] = y[j] + 1e-6 * y[j].abs().max(1.0);
        d.derivative(&t, &mut f);
        t[j] = y[j];
        for i in 0..n {
            // A change at rounding level is none: repulsion sums its pairs in an order that a
            // perturbation far away can change.
            if (f[i] - f0[i]).abs() <= 1e-12 * (1.0 + f0[i].abs()) || d.velocity_of(i) == Some(j) {
                continue;
            }
            if declared.contains(&(i, j)) {
                inside += 1;
                continue;
            }
            let close = particles_of(d, i).into_iter().any(|p| {
                particles_of(d, j)
                    .into_iter()
                    .any(|q| (pos[p] - pos[q]).norm() < threshold)
            });
            let change = f[i] - f0[i];
            assert!(
                close,
                "{}: d f_{i} / d y_{j} is not declared ({change:e})",
                scene.name
            );
            outside += 1;
        }
    }
    (inside, declared.len(), outside)
}

#[test]
fn the_declared_structure_covers_the_jacobian_but_for_repulsion_across_the_arm() {
    let mut scenes: Vec<Scene> = ["food", "legacy-food", "target", "legacy-target"]
        .iter()
        .map(|n| Scene::builtin(n).unwrap())
        .collect();
    let mut legacy = ArmGenerator::with_compartments(6).scene();
    legacy.variant = Variant::Legacy;
    scenes.push(legacy);
    // A threshold past the diagonal of a compartment: repulsion within compartments acts.
    let mut near = ArmGenerator::with_compartments(6).scene();
    near.constants.repulsion_threshold = 1.5;
    near.name = "arm-6, T_r 1.5".into();
    scenes.push(near);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for scene in &scenes {
        let (mut d, y0) = model(scene, 1);
        // Moving and a little deformed, so that every term acts.
        let y: Vec<f64> = y0
            .iter()
            .enumerate()
            .map(|(i, &v)| v + if i < 2 { 0.05 } else { 0.1 } * (rng.gen::<f64>() - 0.5))
            .collect();
        let (inside, declared, outside) = check_structure(scene, &mut d, &y);
        assert_eq!(outside, 0, "{}: the arm is straight", scene.name);
        // Not a structure so loose that it covers anything: most of it is really there.
        assert!(
            2 * inside > declared,
            "{}: {inside} of {declared}",
            scene.name
        );
    }
    // Folded, repulsion across the fold is the only coupling left out.
    let scene = folded();
    let (mut d, y) = model(&scene, 1);
    let (_, _, outside) = check_structure(&scene, &mut d, &y);
    assert!(outside > 50, "repulsion acts across the fold: {outside}");
}

#[test]
fn banded_is_dense_where_the_structure_is_complete() {
    let mut legacy = ArmGenerator::with_compartments(10).scene();
    legacy.variant = Variant::Legacy;
    for scene in [
        ArmGenerator::with_compartments(10).scene(),
        Scene::builtin("target").unwrap(),
        legacy,
        Scene::builtin("legacy-target").unwrap(),
    ] {
        let (d, y0) = model(&scene, 2);
        let (h, steps) = (0.2, 50);
        let banded = ros2(&d, &y0, h, steps, true);
        let dense = ros2(&d, &y0, h, steps, false);
        let truth = reference(&d, &y0, h * steps as f64);
        let diff = max_diff(&banded, &dense);
        let (eb, ed) = (max_diff(&banded, &truth), max_diff(&dense, &truth));
        println!(
            "{} ({:?}): banded − dense {diff:.2e}; error banded {eb:.2e}, dense {ed:.2e}",
            scene.name, scene.variant
        );
        if scene.variant == Variant::Described {
            // The two differ only in the finite-difference increments (the banded method
            // perturbs a group of columns by the largest increment any of them needs) and in
            // rounding: far below the integration error.
            assert!(diff < 1e-6 && diff < 1e-4 * ed, "{}", scene.name);
        } else {
            // The legacy square-root pressure has an unbounded derivative near the desired
            // areas, so a finite-difference Jacobian there depends on its increment: the two
            // agree to the integration error.
            assert!(eb < 1.5 * ed && diff < 2.0 * ed, "{}", scene.name);
        }
    }
}

#[test]
fn banded_is_as_accurate_and_stable_as_dense_on_a_folded_arm() {
    // Repulsion across the fold is left out of the banded method's matrix, and pairs cross
    // the threshold as the arm moves (which limits both methods' order).
    let (d, y0) = model(&folded(), 3);
    for (h, steps) in [(0.5, 10), (0.2, 25), (0.05, 40), (0.0125, 80)] {
        let truth = reference(&d, &y0, h * steps as f64);
        let banded = ros2(&d, &y0, h, steps, true);
        let dense = ros2(&d, &y0, h, steps, false);
        let (eb, ed) = (max_diff(&banded, &truth), max_diff(&dense, &truth));
        println!("h {h}: banded error {eb:.3e}, dense error {ed:.3e}");
        assert!(banded.iter().all(|x| x.is_finite()), "h {h}");
        assert!(
            eb < 1.2 * ed + 1e-9,
            "h {h}: banded {eb:.3e}, dense {ed:.3e}"
        );
    }
}

#[test]
fn banded_converges_at_order_two_on_an_arm() {
    // Described without repulsion (smooth); and with a repulsion that reaches compartments
    // two apart (no pair near its threshold, so smooth too), which the banded matrix leaves
    // out: a W-method keeps its order with any matrix.
    let mut smooth = ArmGenerator::with_compartments(10).scene();
    smooth.constants.repulsion_constant = 0.0;
    let mut far = ArmGenerator::with_compartments(10).scene();
    (
        far.constants.repulsion_constant,
        far.constants.repulsion_threshold,
    ) = (1.0, 2.5);
    far.name = "arm-10, T_r 2.5".into();
    let (mut d, y0) = model(&far, 4);
    let (_, _, left_out) = check_structure(&far, &mut d, &y0);
    assert!(left_out > 100, "{left_out} couplings left out");
    // Steps small enough for the stiff springs to be resolved: at the default step (0.2) the
    // error is in them, and falls slowly until h ≈ 0.01 (pre-asymptotic, as for any stiff
    // problem).
    for scene in [smooth, far] {
        let (d, y0) = model(&scene, 4);
        let t = 2.0;
        let truth = reference(&d, &y0, t);
        let errors: Vec<f64> = [160, 320, 640]
            .iter()
            .map(|&n| max_diff(&ros2(&d, &y0, t / n as f64, n, true), &truth))
            .collect();
        println!("{}: errors {errors:?}", scene.name);
        for w in errors.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!((order - 2.0).abs() < 0.2, "{}: order {order}", scene.name);
        }
    }
}
