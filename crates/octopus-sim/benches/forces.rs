//! Micro-benchmarks of the hot path: one derivative evaluation (every force term), each force
//! term alone, and one RK4 step, on the 2006 food scene in both variants, at a state reached by
//! 40 actions of a fixed pattern (the arm bent, some pairs within the repulsion threshold).
//!
//! Run: `cargo bench -p octopus-sim --bench forces` (add `-- derivative` to filter).
// `criterion_group!` defines a function that cannot carry a doc comment.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use octopus_sim::dynamics::Dynamics;
use octopus_sim::integrators::{OdeSystem, Rk4};
use octopus_sim::{Env, ResetOptions, Scene};
use std::hint::black_box;

/// The scene's dynamics and state after 40 actions of a fixed pattern, with that pattern's
/// next action as the activation.
fn bent(name: &str) -> (Dynamics, Vec<f64>) {
    let mut env = Env::new(Scene::builtin(name).unwrap()).unwrap();
    env.reset(Some(0), &ResetOptions::default()).unwrap();
    let n = env.spec().action_space.len();
    let action = |k: usize| -> Vec<f64> {
        (0..n)
            .map(|i| ((i * 7 + k * 3) % 10) as f64 / 9.0)
            .collect()
    };
    for k in 0..40 {
        env.step(&action(k % 8)).unwrap();
    }
    let mut d = env.dynamics().clone();
    d.activation.copy_from_slice(&action(0));
    (d, env.observation().to_vec())
}

fn benches(c: &mut Criterion) {
    for name in ["food", "legacy-food"] {
        let (mut d, y) = bent(name);
        let mut dy = vec![0.0; y.len()];
        c.bench_function(&format!("derivative/{name}"), |b| {
            b.iter(|| d.derivative(black_box(&y), &mut dy))
        });
        d.load(&y);
        for t in 0..d.terms.len() {
            let label = format!("term/{name}/{}", d.terms[t].name());
            c.bench_function(&label, |b| {
                b.iter(|| {
                    let Dynamics {
                        terms,
                        bodies,
                        activation,
                        ..
                    } = &mut d;
                    terms[t].apply(bodies, activation);
                })
            });
        }
        let mut rk = Rk4::new(y.len());
        c.bench_function(&format!("rk4_step/{name}"), |b| {
            b.iter_batched_ref(
                || y.clone(),
                |y| rk.step(&mut d, y, 0.2),
                BatchSize::SmallInput,
            )
        });
    }
}

criterion_group!(forces, benches);
criterion_main!(forces);
