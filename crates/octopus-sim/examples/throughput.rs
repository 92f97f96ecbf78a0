//! Rough single-thread throughput of a scene (actions per second), for a quick look; the
//! benchmark suite proper is `octopus-bench` (`BENCHMARKS.md`).
//!
//! Run: `cargo run --release -p octopus-sim --example throughput -- [SCENE] [ACTIONS]`

use std::time::Instant;

use octopus_sim::{Env, ResetOptions, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("food", String::as_str);
    let actions: usize = args.get(1).map_or(Ok(2000), |s| s.parse())?;
    let mut env = Env::new(Scene::builtin(name)?)?;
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
        "{name}: {actions} actions in {secs:.3} s = {:.0} actions/s",
        actions as f64 / secs
    );
    Ok(())
}
