//! One episode of a recording, re-simulated into the geometry the drawings need.

use std::io::BufRead;

use octopus_record::{replay, Event, Verdict};
use octopus_sim::scene::Mouth;
use octopus_sim::Env;

use crate::RenderError;

/// What stays the same through an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    /// Scene name.
    pub scene: String,
    /// The water surface height, or `None` when the scene has no gravity (so no surface
    /// worth drawing).
    pub surface: Option<f64>,
    /// The mouth of a food task.
    pub mouth: Option<Mouth>,
    /// Reward of each food piece.
    pub food_rewards: Vec<f64>,
    /// Centre and radius of the base circle.
    pub base: ([f64; 2], f64),
    /// Actions per episode before truncation.
    pub time_limit: u64,
    /// Simulated time per action.
    pub action_duration: f64,
}

/// The arm and the objects after one reset or step.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Steps taken (0: just after the reset).
    pub step: u64,
    /// Upper (dorsal) nodes, base pair first.
    pub upper: Vec<[f64; 2]>,
    /// Lower (ventral) nodes, base pair first.
    pub lower: Vec<[f64; 2]>,
    /// `[dorsal, transversal, ventral]` activation per compartment, base to tip.
    pub activation: Vec<[f64; 3]>,
    /// Food positions.
    pub food: Vec<[f64; 2]>,
    /// Which food has been eaten.
    pub eaten: Vec<bool>,
    /// Target positions.
    pub targets: Vec<[f64; 2]>,
    /// Which targets have been hit in this episode so far.
    pub accomplished: Vec<bool>,
    /// Reward of this step (0 for the reset frame).
    pub reward: f64,
    /// Sum of rewards so far.
    pub ret: f64,
    /// Food eaten in this step.
    pub eaten_now: Vec<usize>,
    /// Targets hit in this step.
    pub hit_now: Vec<usize>,
}

/// An episode ready to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// The constant parts.
    pub setting: Setting,
    /// Frame 0 is the reset; frame k the state after step k.
    pub frames: Vec<Frame>,
}

/// Replays `input` (verifying it bit for bit: a drawing of a recording that does not replay
/// would show something that never happened) and keeps episode `number` (from 1).
pub fn load<R: BufRead>(input: R, number: u64) -> Result<Episode, RenderError> {
    let mut setting = None;
    let mut frames = Vec::new();
    let mut episodes = 0;
    let verdict = replay(input, |env, event| match event {
        Event::Header(_) => {}
        Event::Reset(_) => {
            episodes += 1;
            if episodes == number {
                setting = Some(setting_of(env));
                frames.push(frame_of(env, 0, 0.0, 0.0, &[], &[]));
            }
        }
        Event::Step(s) if episodes == number => {
            let last: Option<&Frame> = frames.last();
            let ret = last.map_or(0.0, |f| f.ret) + s.reward;
            let mut hit = last.map(|f| f.accomplished.clone()).unwrap_or_default();
            let mut frame = frame_of(
                env,
                s.info.elapsed_steps,
                s.reward,
                ret,
                &s.info.eaten,
                &s.info.targets_hit,
            );
            hit.resize(frame.targets.len(), false);
            for &i in &s.info.targets_hit {
                if let Some(h) = hit.get_mut(i) {
                    *h = true;
                }
            }
            frame.accomplished = hit;
            frames.push(frame);
        }
        Event::Step(_) => {}
    })?;
    if let Verdict::Mismatch(_, m) = verdict {
        return Err(RenderError::Mismatch(m));
    }
    match setting {
        Some(setting) => Ok(Episode { setting, frames }),
        None => Err(RenderError::NoEpisode {
            wanted: number,
            found: episodes,
        }),
    }
}

fn setting_of(env: &Env) -> Setting {
    let scene = env.scene();
    let base = env.dynamics().base;
    let mouth = scene.task.region();
    let food_rewards = scene.task.bodies().iter().map(|x| x.reward).collect();
    Setting {
        scene: scene.name.clone(),
        surface: (scene.constants.gravity != 0.0).then_some(scene.constants.surface_level),
        mouth,
        food_rewards,
        base: ([base.center.x, base.center.y], base.radius),
        time_limit: scene.task.time_limit(),
        action_duration: env.spec().action_duration,
    }
}

fn frame_of(env: &Env, step: u64, reward: f64, ret: f64, eaten: &[usize], hit: &[usize]) -> Frame {
    let y = env.observation();
    let state = env.state();
    let c = env.scene().compartments();
    let [pu, pl, _, _] = env.dynamics().base.placement(y[0], y[1]);
    let node = |slot: usize| [y[2 + 4 * slot], y[3 + 4 * slot]];
    let mut upper = vec![[pu.x, pu.y]];
    upper.extend((0..c).map(node));
    let mut lower = vec![[pl.x, pl.y]];
    lower.extend((c..2 * c).map(node));
    let food_start = 2 + 8 * c;
    let food = (0..env.scene().food_count())
        .map(|k| [y[food_start + 4 * k], y[food_start + 4 * k + 1]])
        .collect();
    Frame {
        step,
        upper,
        lower,
        activation: state
            .activations
            .chunks_exact(3)
            .map(|a| [a[0], a[1], a[2]])
            .collect(),
        food,
        eaten: state.task.eaten.clone(),
        targets: state.task.targets.clone(),
        accomplished: vec![false; state.task.targets.len()],
        reward,
        ret,
        eaten_now: eaten.to_vec(),
        hit_now: hit.to_vec(),
    }
}
