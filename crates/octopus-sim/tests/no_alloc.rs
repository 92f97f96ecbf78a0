//! A step allocates nothing: the integrator, force terms and task checks work in buffers
//! allocated when the env is built. Counted with a global allocator that tallies allocations.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use octopus_sim::{Env, ResetOptions, Scene};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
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
    for name in ["food", "legacy-food", "target", "legacy-target", "arm-50"] {
        let mut env = Env::new(Scene::builtin(name).unwrap()).unwrap();
        env.reset(Some(0), &ResetOptions::default()).unwrap();
        let action = vec![0.7; env.spec().action_space.len()];
        env.step(&action).unwrap();
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for _ in 0..20 {
            env.step(&action).unwrap();
        }
        let after = ALLOCATIONS.load(Ordering::Relaxed);
        assert_eq!(
            after - before,
            0,
            "{name}: {} allocations in 20 steps",
            after - before
        );
    }
}
