//! Environment steps per second of an [`EnvBatch`] against lone [`Env`]s, on one and two
//! threads (chunks of the batch spread over a rayon pool, as a server would).
//!
//! Run: `cargo run --release -p octopus-sim --example batch_throughput -- [SCENE] [ROUNDS]
//! [SECONDS]` (defaults: `food`, 5 rounds, 0.3 s per cell). Every cell is measured once per
//! round, the cells interleaved, and the best round is printed.
//!
//! For instruction counts (`valgrind --tool=callgrind`), a fixed amount of work on one thread:
//! `… --example batch_throughput -- SCENE --fixed N STEPS` steps a batch of `N` for `STEPS`
//! steps (`N = 0`: one lone `Env`).

use std::time::Instant;

use octopus_sim::{Env, EnvBatch, ResetOptions, Scene};

/// A scene that never ends by itself, so that every step is physics.
fn endless(name: &str) -> Result<Scene, Box<dyn std::error::Error>> {
    let mut scene = Scene::builtin(name)?;
    *scene.task.time_limit_mut() = u64::MAX;
    scene.task.make_endless();
    Ok(scene)
}

/// The throughput example's action pattern, for `n` environments of `a` components.
fn actions(n: usize, a: usize, k: usize) -> Vec<f64> {
    (0..n * a)
        .map(|j| (((j % a) * 7 + ((k + j / a) % 8) * 3) % 10) as f64 / 9.0)
        .collect()
}

/// Env steps per second of `n` environments on `threads` threads, for about `secs`.
fn batch_rate(scene: &Scene, n: usize, threads: usize, pool: &rayon::ThreadPool, secs: f64) -> f64 {
    let mut batch = EnvBatch::new(scene.clone(), n).expect("a valid scene");
    for i in 0..n {
        batch
            .reset(i, Some(i as u64), &ResetOptions::default())
            .expect("a fresh env resets");
    }
    let a = batch.spec().action_space.len();
    let pattern: Vec<Vec<f64>> = (0..8).map(|k| actions(n, a, k)).collect();
    let per = n.div_ceil(threads);
    let start = Instant::now();
    let mut steps = 0;
    while steps < 3 || start.elapsed().as_secs_f64() < secs {
        let act = &pattern[steps % 8];
        if threads == 1 {
            batch.step(act).expect("valid actions");
        } else {
            pool.scope(|s| {
                for mut chunk in batch.chunks_mut(per) {
                    s.spawn(move |_| {
                        let r = chunk.envs();
                        chunk
                            .step(&act[r.start * a..r.end * a])
                            .expect("valid actions");
                    });
                }
            });
        }
        steps += 1;
    }
    (steps * n) as f64 / start.elapsed().as_secs_f64()
}

/// Env steps per second of `n` lone envs stepped one after another on one thread.
fn lone_rate(scene: &Scene, n: usize, secs: f64) -> f64 {
    let mut envs: Vec<Env> = (0..n)
        .map(|i| {
            let mut e = Env::new(scene.clone()).expect("a valid scene");
            e.reset(Some(i as u64), &ResetOptions::default())
                .expect("a fresh env resets");
            e
        })
        .collect();
    let a = envs[0].spec().action_space.len();
    let pattern: Vec<Vec<f64>> = (0..8).map(|k| actions(n, a, k)).collect();
    let start = Instant::now();
    let mut steps = 0;
    while steps < 3 || start.elapsed().as_secs_f64() < secs {
        let act = &pattern[steps % 8];
        for (i, e) in envs.iter_mut().enumerate() {
            e.step(&act[i * a..(i + 1) * a]).expect("valid actions");
        }
        steps += 1;
    }
    (steps * n) as f64 / start.elapsed().as_secs_f64()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("food", String::as_str);
    if args.get(1).map(String::as_str) == Some("--fixed") {
        let n: usize = args.get(2).map_or(Ok(64), |s| s.parse())?;
        let steps: usize = args.get(3).map_or(Ok(100), |s| s.parse())?;
        return fixed(&endless(name)?, n, steps);
    }
    let rounds: usize = args.get(1).map_or(Ok(5), |s| s.parse())?;
    let secs: f64 = args.get(2).map_or(Ok(0.3), |s| s.parse())?;
    let scene = endless(name)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build()?;
    let counts = [1, 8, 64, 256];
    // Best per cell: [lone, batch 1 thread, batch 2 threads] per count.
    let mut best = [[0.0f64; 3]; 4];
    for _ in 0..rounds {
        for (c, &n) in counts.iter().enumerate() {
            best[c][0] = best[c][0].max(lone_rate(&scene, n.min(8), secs));
            best[c][1] = best[c][1].max(batch_rate(&scene, n, 1, &pool, secs));
            best[c][2] = best[c][2].max(batch_rate(&scene, n, 2, &pool, secs));
        }
    }
    println!("{name}: env steps/s, best of {rounds} interleaved rounds of {secs} s per cell");
    println!("| N | lone envs, 1 thread | batch, 1 thread | batch, 2 threads | batch 1 thread / lone | 2 threads / 1 thread |");
    println!("|---|---|---|---|---|---|");
    for (c, &n) in counts.iter().enumerate() {
        let [lone, one, two] = best[c];
        println!(
            "| {n} | {lone:.0} | {one:.0} | {two:.0} | {:.2} | {:.2} |",
            one / lone,
            two / one
        );
    }
    Ok(())
}

/// `steps` steps of a batch of `n` (or of one lone env when `n` is 0), one thread.
fn fixed(scene: &Scene, n: usize, steps: usize) -> Result<(), Box<dyn std::error::Error>> {
    if n == 0 {
        let mut env = Env::new(scene.clone())?;
        env.reset(Some(0), &ResetOptions::default())?;
        let a = env.spec().action_space.len();
        for k in 0..steps {
            env.step(&actions(1, a, k))?;
        }
        return Ok(());
    }
    let mut batch = EnvBatch::new(scene.clone(), n)?;
    for i in 0..n {
        batch.reset(i, Some(i as u64), &ResetOptions::default())?;
    }
    let a = batch.spec().action_space.len();
    let pattern: Vec<Vec<f64>> = (0..8).map(|k| actions(n, a, k)).collect();
    for k in 0..steps {
        batch.step(&pattern[k % 8])?;
    }
    Ok(())
}
