//! `octopus run`: episodes of a scene played in this process, their returns printed.
//!
//! No server and no client: the same [`Env`] a session would own, driven by a simple policy.
//! It answers "does this scene file work, and what does a trivial policy score on it?", and
//! with `--record` it writes a recording for `octopus render` and `octopus replay`.

use std::fmt::Write as _;
use std::io::Write;

use anyhow::Context as _;
use octopus_record::{Header, Recorder};
use octopus_sim::{Env, ResetOptions, Scene, SceneCatalogue};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::args::RunArgs;

/// One played episode.
#[derive(Debug, Clone, PartialEq)]
struct Played {
    seed: u64,
    episode: u64,
    ret: f64,
    steps: u64,
    end: String,
}

/// Runs `octopus run`: exit 0 after printing the returns, an error if the scene cannot be
/// made or the recording cannot be written.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let scene = crate::scene_files::resolve(
        &args.scene,
        args.variant.map(Into::into),
        &SceneCatalogue::new(),
    )?;
    let mut env = Env::new(scene.clone()).with_context(|| format!("scene {}", scene.name))?;
    let mut recorder = match &args.record {
        Some(path) => {
            let file = std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?;
            let out = std::io::BufWriter::new(file);
            Some(Recorder::new(out, &Header::new(&env, false))?)
        }
        None => None,
    };
    let per_episode = args
        .max_steps
        .map_or(scene.task.time_limit(), |m| m.min(scene.task.time_limit()));
    let bar = crate::progress::bar(args.episodes.saturating_mul(per_episode), "run");
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", describe(&scene, &env))?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut action = vec![0.0; env.spec().action_space.len()];
    let mut played = Vec::new();
    let started = std::time::Instant::now();
    for k in 0..args.episodes {
        let seed = (k == 0).then_some(args.seed);
        let options = ResetOptions::default();
        let info = match &mut recorder {
            Some(rec) => rec.reset_env(&mut env, seed, &options)?,
            None => env.reset(seed, &options)?,
        };
        let (mut ret, mut steps, mut end) = (0.0, 0, "stopped (--max-steps)".to_string());
        while steps < per_episode {
            args.policy.act(steps, &mut rng, &mut action);
            let outcome = match &mut recorder {
                Some(rec) => rec.step_env(&mut env, &action)?,
                None => env.step(&action)?,
            };
            ret += outcome.reward;
            steps += 1;
            bar.inc(1);
            if let Some(reason) = outcome.info.reason {
                end = serde_json::to_value(reason)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from))
                    .unwrap_or_else(|| format!("{reason:?}"));
                break;
            }
        }
        bar.inc(per_episode - steps);
        let p = Played {
            seed: info.seed,
            episode: info.episode,
            ret,
            steps,
            end,
        };
        bar.suspend(|| writeln!(out, "{}", line(k, args.episodes, &p)))?;
        played.push(p);
    }
    bar.finish_and_clear();
    if let Some(rec) = &mut recorder {
        rec.flush()?;
    }
    let seconds = started.elapsed().as_secs_f64();
    writeln!(out, "{}", summary(&played, seconds))?;
    if let Some(path) = &args.record {
        writeln!(out, "recorded to {}", path.display())?;
    }
    Ok(())
}

fn describe(scene: &Scene, env: &Env) -> String {
    let spec = env.spec();
    format!(
        "scene {} ({} model): {} compartments, {} actions, {} observations, time limit {}",
        scene.name,
        crate::scenes::variant_name(scene.variant),
        scene.compartments(),
        spec.action_space.len(),
        spec.observation_space.len(),
        scene.task.time_limit()
    )
}

fn line(k: u64, of: u64, p: &Played) -> String {
    format!(
        "episode {}/{of}  seed {} episode {}  return {:.6}  steps {}  end {}",
        k + 1,
        p.seed,
        p.episode,
        p.ret,
        p.steps,
        p.end
    )
}

fn summary(played: &[Played], seconds: f64) -> String {
    let n = played.len().max(1) as f64;
    let mean = played.iter().map(|p| p.ret).sum::<f64>() / n;
    let var = played.iter().map(|p| (p.ret - mean).powi(2)).sum::<f64>() / n;
    let steps: u64 = played.iter().map(|p| p.steps).sum();
    let mut s = format!(
        "mean return {mean:.6} (std {:.6}) over {} episode(s), {steps} steps",
        var.sqrt(),
        played.len()
    );
    if seconds > 0.0 {
        let _ = write!(s, ", {:.0} steps/s", steps as f64 / seconds);
    }
    s
}
