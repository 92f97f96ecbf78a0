//! What one integrator step of a scene costs: heap bytes of the env (counted by a global
//! allocator, as `tests/cost.rs` does), the cost model's estimate, and the wall time of single
//! integrator steps (best and median of the runs), for a quick look at how an integrator
//! scales with the arm. The benchmark suite proper is `octopus-bench` (`BENCHMARKS.md`).
//!
//! Run: `cargo run --release -p octopus-sim --example integrator_step -- [SCENE] [METHOD] [STEPS]`
//! (defaults: `arm-100 ros2 5`).
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicI64, Ordering};
use std::time::Instant;

use octopus_sim::scene::IntegratorKind;
use octopus_sim::{Env, EnvCost, ResetOptions, Scene};

struct Counting;

static LIVE: AtomicI64 = AtomicI64::new(0);

// SAFETY: forwards to the system allocator unchanged; only tallies the sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as i64, Ordering::Relaxed);
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(new_size as i64 - layout.size() as i64, Ordering::Relaxed);
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("arm-100", String::as_str);
    let method = args.get(1).map_or("ros2", String::as_str);
    let steps: usize = args.get(2).map_or(Ok(5), |s| s.parse())?;
    let method = IntegratorKind::ALL
        .into_iter()
        .find(|m| m.name() == method)
        .ok_or_else(|| format!("unknown method {method}"))?;
    let mut scene = Scene::builtin(name)?;
    scene.integrator.method = method;
    // One action is one integrator step, so an action's time is a step's.
    scene.integrator.steps_per_action = 1;
    let cost = EnvCost::of(&scene);

    let before = LIVE.load(Ordering::Relaxed);
    let mut env = Env::new(scene)?;
    env.reset(Some(0), &ResetOptions::default())?;
    let action = vec![0.6; env.spec().action_space.len()];
    let mut times = Vec::with_capacity(steps);
    for _ in 0..steps.max(1) {
        let start = Instant::now();
        env.step(&action)?;
        times.push(start.elapsed().as_secs_f64());
    }
    let fresh = LIVE.load(Ordering::Relaxed) - before;
    let mark = LIVE.load(Ordering::Relaxed);
    let copy = env.clone();
    let clone = LIVE.load(Ordering::Relaxed) - mark;
    drop(copy);
    times.sort_by(f64::total_cmp);
    let evals = env.integrator_evaluations() as f64 / times.len() as f64;
    println!(
        "{name} {}: state {} | heap fresh {fresh} B (model {}), clone {clone} B (model {}) | \
         step best {:.6} s, median {:.6} s over {} | {evals:.0} evaluations/step | model {:.6} s",
        method.name(),
        cost.state_len,
        cost.fresh_bytes,
        cost.clone_bytes,
        times[0],
        times[times.len() / 2],
        times.len(),
        cost.ns_per_integrator_step * 1e-9,
    );
    Ok(())
}
