//! Rough single-thread throughput of a scene (actions per second), for a quick look; the
//! benchmark suite proper is `octopus-bench` (`BENCHMARKS.md`).
//!
//! Run: `cargo run --release -p octopus-sim --example throughput -- [SCENE] [ACTIONS] [METHOD
//! STEPS]`: with `METHOD STEPS` (e.g. `symplectic_euler 75`) the scene's integrator is replaced
//! by that method with `STEPS` steps per action of the same duration.

use std::time::Instant;

use octopus_sim::scene::IntegratorKind;
use octopus_sim::{Env, ResetOptions, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("food", String::as_str);
    let actions: usize = args.get(1).map_or(Ok(2000), |s| s.parse())?;
    let mut scene = Scene::builtin(name)?;
    if let Some(method) = args.get(2) {
        let kind = IntegratorKind::ALL
            .into_iter()
            .find(|k| k.name() == method)
            .ok_or_else(|| format!("unknown method {method}"))?;
        let steps: u32 = args.get(3).ok_or("METHOD needs STEPS")?.parse()?;
        let duration = scene.integrator.action_duration();
        scene.integrator.method = kind;
        scene.integrator.steps_per_action = steps;
        scene.integrator.step = duration / f64::from(steps);
    }
    let method = scene.integrator.method.name();
    let mut env = Env::new(scene)?;
    env.reset(Some(0), &ResetOptions::default())?;
    let n = env.spec().action_space.len();
    let pattern: Vec<Vec<f64>> = (0..8)
        .map(|k| {
            (0..n)
                .map(|i| ((i * 7 + k * 3) % 10) as f64 / 9.0)
                .collect()
        })
        .collect();
    let start = Instant::now();
    for k in 0..actions {
        let out = env.step(&pattern[k % pattern.len()])?;
        if out.terminated || out.truncated {
            env.reset(None, &ResetOptions::default())?;
        }
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{name} ({method}): {actions} actions in {secs:.3} s = {:.0} actions/s",
        actions as f64 / secs
    );
    Ok(())
}
