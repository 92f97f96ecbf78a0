//! The cost model of `octopus_sim::cost` against real envs: heap bytes counted by a global
//! allocator. The model must be an upper bound (a server admits requests by it) and not far
//! above the truth (or it refuses what it could serve).
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicI64, Ordering};

use octopus_sim::scene::IntegratorKind;
use octopus_sim::{Env, EnvBatch, EnvCost, ResetOptions, Scene};

struct Counting;

/// Heap bytes live now, over every thread.
static LIVE: AtomicI64 = AtomicI64::new(0);

// SAFETY: forwards to the system allocator unchanged; only tallies the sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as i64, Ordering::SeqCst);
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as i64, Ordering::SeqCst);
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(new_size as i64 - layout.size() as i64, Ordering::SeqCst);
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn live() -> i64 {
    LIVE.load(Ordering::SeqCst)
}

/// Bytes a fresh env and a clone of it hold, after a reset and a few steps (buffers that
/// grow on first use, like the repulsion's pair list, have grown by then).
fn measure(scene: &Scene, steps: usize) -> (u64, u64) {
    let before = live();
    let mut env = Env::new(scene.clone()).unwrap();
    env.reset(Some(3), &ResetOptions::default()).unwrap();
    let action = vec![0.6; env.spec().action_space.len()];
    for _ in 0..steps {
        if env.step(&action).unwrap().terminated {
            break;
        }
    }
    let fresh = live() - before;
    let mark = live();
    let mut copy = env.clone();
    copy.step(&action).ok();
    let clone = live() - mark;
    drop(copy);
    drop(env);
    (fresh as u64, clone as u64)
}

/// Bytes an `EnvBatch` of `n` holds after every environment was reset and took a few steps.
fn measure_batch(scene: &Scene, n: usize, steps: usize) -> u64 {
    let before = live();
    let mut batch = EnvBatch::new(scene.clone(), n).unwrap();
    for i in 0..n {
        batch
            .reset(i, Some(i as u64), &ResetOptions::default())
            .unwrap();
    }
    let action = vec![0.6; n * batch.spec().action_space.len()];
    for _ in 0..steps {
        batch.step(&action).unwrap();
    }
    let bytes = live() - before;
    drop(batch);
    bytes as u64
}

// NOTE: one test, not many: the counter is global and the harness runs tests in parallel.
#[test]
fn the_memory_model_is_a_close_upper_bound() {
    let mut cases = Vec::new();
    for name in [
        "food",
        "target",
        "legacy-food",
        "arm-1",
        "arm-10",
        "arm-100",
        "arm-400",
    ] {
        for method in IntegratorKind::ALL {
            let mut scene = Scene::builtin(name).unwrap();
            scene.integrator.method = method;
            cases.push((format!("{name}/{}", method.name()), scene));
        }
    }
    // ROS2 grows linearly with the arm (it was a dense dim² Jacobian and its LU, 1 GB here).
    let mut long = Scene::builtin("arm-1000").unwrap();
    long.integrator.method = IntegratorKind::Ros2;
    cases.push(("arm-1000/ros2".into(), long));
    let mut failures = Vec::new();
    for (label, scene) in &cases {
        let est = EnvCost::of(scene);
        let (fresh, clone) = measure(scene, 3);
        println!(
            "{label:28} fresh {fresh:>10} est {:>10} ({:.2}x)   clone {clone:>10} est {:>10} ({:.2}x)",
            est.fresh_bytes,
            est.fresh_bytes as f64 / fresh as f64,
            est.clone_bytes,
            est.clone_bytes as f64 / clone as f64,
        );
        // An upper bound, at most 2x (plus a little for the smallest envs).
        for (what, real, model) in [
            ("fresh", fresh, est.fresh_bytes),
            ("clone", clone, est.clone_bytes),
        ] {
            if model < real || model > 2 * real + 16 * 1024 {
                failures.push(format!("{label} {what}: measured {real}, model {model}"));
            }
        }
        // Batches: one lane group, a partial second one, several; the smallest arms hold so
        // little per environment that the fixed part of a lone env's model dominates (16 KiB
        // of slack per lane of room).
        for n in [1, 4, 5, 32] {
            let real = measure_batch(scene, n, 3);
            let model = est.env_batch_bytes(n);
            println!(
                "{label:28} batch of {n:>2} {real:>10} est {model:>10} ({:.2}x)",
                model as f64 / real as f64
            );
            let room = n.div_ceil(4) as u64 * 4;
            if model < real || model > 2 * real + 16 * 1024 * room {
                failures.push(format!(
                    "{label} batch of {n}: measured {real}, model {model}"
                ));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "the cost model is off:\n{}",
        failures.join("\n")
    );
}
