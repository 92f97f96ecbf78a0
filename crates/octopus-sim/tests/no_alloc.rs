//! A step allocates nothing: the integrator, force terms and task checks work in buffers
//! allocated when the env (or batch) is built. Counted with a global allocator that tallies the
//! allocations of each thread (the test harness's own threads allocate at any time).
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use octopus_sim::scene::IntegratorKind;
use octopus_sim::{Env, EnvBatch, ResetOptions, Scene};

struct Counting;

thread_local! {
    // Constant-initialised, so reading it never allocates.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// Allocations made so far by the calling thread.
fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // A thread being torn down has no counter any more; it is not counted.
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_allocates_nothing() {
    let mut scenes: Vec<(String, Scene)> =
        ["food", "legacy-food", "target", "legacy-target", "arm-50"]
            .iter()
            .map(|n| (n.to_string(), Scene::builtin(n).unwrap()))
            .collect();
    // ROS2's banded path on a long arm.
    let mut long = Scene::builtin("arm-50").unwrap();
    long.integrator.method = IntegratorKind::Ros2;
    scenes.push(("arm-50 with ros2".into(), long));
    // Every integrator, on both variants.
    for base in ["food", "legacy-food"] {
        for method in IntegratorKind::ALL {
            let mut scene = Scene::builtin(base).unwrap();
            scene.integrator.method = method;
            scenes.push((format!("{base} with {}", method.name()), scene));
        }
    }
    for (name, scene) in scenes {
        let mut env = Env::new(scene).unwrap();
        env.reset(Some(0), &ResetOptions::default()).unwrap();
        let action = vec![0.7; env.spec().action_space.len()];
        env.step(&action).unwrap();
        let before = allocations();
        for _ in 0..20 {
            env.step(&action).unwrap();
        }
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{name}: {} allocations in 20 steps",
            after - before
        );
    }
}

#[test]
fn stepping_a_batch_allocates_nothing() {
    let mut eat = Scene::builtin("legacy-food").unwrap();
    if let octopus_sim::scene::TaskSpec::Food(f) = &mut eat.task {
        // The first piece is eaten in the first step, the second never.
        f.mouth.center = [5.0, 3.0];
        f.mouth.radii = [0.5, 0.5];
    }
    let mut se = Scene::builtin("food").unwrap();
    se.integrator.method = IntegratorKind::SymplecticEuler;
    let scenes = [
        Scene::builtin("food").unwrap(),
        Scene::builtin("legacy-target").unwrap(),
        Scene::builtin("arm-30").unwrap(),
        eat,
        se,
    ];
    for scene in scenes {
        let name = scene.name.clone();
        let mut batch = EnvBatch::new(scene, 7).unwrap();
        for i in 0..batch.len() {
            batch
                .reset(i, Some(i as u64), &ResetOptions::default())
                .unwrap();
        }
        let actions = vec![0.7; batch.len() * batch.spec().action_space.len()];
        // Restored before every step in the loop (food is eaten again, into lists that must
        // not grow).
        let fresh = batch.state(0);
        batch.step(&actions).unwrap();
        let before = allocations();
        for _ in 0..10 {
            batch.set_state(0, &fresh).unwrap();
            batch.step(&actions).unwrap();
            batch.begin_step(&actions).unwrap();
            while !batch.continue_step(4).unwrap() {}
            for mut chunk in batch.chunks_mut(4) {
                let envs = chunk.envs();
                let a = actions.len() / 7;
                chunk.step(&actions[envs.start * a..envs.end * a]).unwrap();
            }
        }
        let after = allocations();
        assert_eq!(after - before, 0, "{name}: {} allocations", after - before);
    }
}
