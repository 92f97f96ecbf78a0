//! Re-simulating a recording and checking every recorded output bit for bit.

use std::fmt;
use std::io::BufRead;

use octopus_sim::{Env, ResetOptions};

use crate::error::RecordError;
use crate::format::{Header, Line, ResetLine, StepLine};
use crate::reader::Reader;

/// What was replayed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Summary {
    /// Headers (environments built).
    pub environments: u64,
    /// Resets.
    pub episodes: u64,
    /// Steps.
    pub steps: u64,
}

/// The result of a replay that could read the whole recording (or up to a mismatch).
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every recorded output was reproduced bit for bit.
    Identical(Summary),
    /// The first output that was not; the replay stopped there (everything after it would
    /// differ too). The summary counts what was replayed before.
    Mismatch(Summary, Mismatch),
}

/// Which output differed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// `observation[index]`.
    Observation,
    /// The reward.
    Reward,
    /// The `terminated` flag.
    Terminated,
    /// The `truncated` flag.
    Truncated,
    /// The step's `info` object.
    Info,
}

/// The recorded and the replayed value.
#[derive(Debug, Clone, PartialEq)]
pub enum Difference {
    /// Two numbers whose bits differ.
    Number {
        /// Recorded.
        expected: f64,
        /// Replayed.
        got: f64,
    },
    /// Anything else, as JSON text.
    Text {
        /// Recorded.
        expected: String,
        /// Replayed.
        got: String,
    },
}

/// The first recorded output the replay did not reproduce.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// 1-based line of the recording.
    pub line: u64,
    /// 1-based episode number within the recording.
    pub episode: u64,
    /// Step within the episode (`0`: the observation after the reset).
    pub step: u64,
    /// What differed.
    pub field: Field,
    /// The observation index, for [`Field::Observation`].
    pub index: Option<usize>,
    /// The two values.
    pub difference: Difference,
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match (self.field, self.index) {
            (Field::Observation, Some(i)) => format!("observation[{i}]"),
            (Field::Observation, None) => "observation length".to_string(),
            (Field::Reward, _) => "reward".to_string(),
            (Field::Terminated, _) => "terminated".to_string(),
            (Field::Truncated, _) => "truncated".to_string(),
            (Field::Info, _) => "info".to_string(),
        };
        write!(
            f,
            "line {}, episode {}, step {}: {what} differs: ",
            self.line, self.episode, self.step
        )?;
        match &self.difference {
            Difference::Number { expected, got } => write!(
                f,
                "recorded {expected:?} ({:#018x}), replayed {got:?} ({:#018x})",
                expected.to_bits(),
                got.to_bits()
            ),
            Difference::Text { expected, got } => write!(f, "recorded {expected}, replayed {got}"),
        }
    }
}

/// What the replay just did, for observers such as the renderer.
#[derive(Debug, Clone, Copy)]
pub enum Event<'a> {
    /// An environment was built from this header.
    Header(&'a Header),
    /// An episode was reset (and its observation verified).
    Reset(&'a ResetLine<'static>),
    /// A step was made (and its outputs verified).
    Step(&'a StepLine<'static>),
}

/// Replays `input`, calling `observe` with the env after every verified line.
///
/// An unreadable or inconsistent recording is an error; a readable one gives a [`Verdict`].
pub fn replay<R: BufRead>(
    input: R,
    mut observe: impl FnMut(&Env, Event<'_>),
) -> Result<Verdict, RecordError> {
    let mut summary = Summary::default();
    let mut env: Option<Env> = None;
    let mut step_in_episode = 0;
    // A step belongs to the last reset of the current environment.
    let mut in_episode = false;
    let format = |line, reason: &str| RecordError::Format {
        line,
        reason: reason.to_string(),
    };
    for item in Reader::new(input) {
        let (line, parsed) = item?;
        match parsed {
            Line::Header(h) => {
                h.check().map_err(|r| format(line, &r))?;
                let built = Env::new(h.scene.clone())
                    .map_err(|source| RecordError::Scene { line, source })?;
                summary.environments += 1;
                in_episode = false;
                observe(env.insert(built), Event::Header(&h));
            }
            Line::Reset(r) => {
                let Some(env) = env.as_mut() else {
                    return Err(format(line, "a reset before any header"));
                };
                reset_like(env, &r).map_err(|source| RecordError::Env {
                    line,
                    what: "reset",
                    source,
                })?;
                summary.episodes += 1;
                step_in_episode = 0;
                in_episode = true;
                let m = compare_obs(&r.observation, env.observation());
                if let Some((index, difference)) = m {
                    let mismatch = at(line, summary.episodes, 0, Field::Observation, index);
                    return Ok(Verdict::Mismatch(summary, mismatch(difference)));
                }
                observe(env, Event::Reset(&r));
            }
            Line::Step(s) => {
                let Some(env) = env.as_mut() else {
                    return Err(format(line, "a step before any header"));
                };
                if !in_episode {
                    return Err(format(line, "a step before any reset"));
                }
                let outcome = env.step(&s.action).map_err(|source| RecordError::Env {
                    line,
                    what: "action",
                    source,
                })?;
                step_in_episode += 1;
                let here = |field, index| at(line, summary.episodes, step_in_episode, field, index);
                let diff = if let Some((index, d)) = compare_obs(&s.observation, env.observation())
                {
                    Some(here(Field::Observation, index)(d))
                } else if s.reward.to_bits() != outcome.reward.to_bits() {
                    Some(here(Field::Reward, None)(Difference::Number {
                        expected: s.reward,
                        got: outcome.reward,
                    }))
                } else if s.terminated != outcome.terminated {
                    Some(here(Field::Terminated, None)(flag(
                        s.terminated,
                        outcome.terminated,
                    )))
                } else if s.truncated != outcome.truncated {
                    Some(here(Field::Truncated, None)(flag(
                        s.truncated,
                        outcome.truncated,
                    )))
                } else if s.info != outcome.info {
                    Some(here(Field::Info, None)(Difference::Text {
                        expected: json(&s.info),
                        got: json(&outcome.info),
                    }))
                } else {
                    None
                };
                if let Some(m) = diff {
                    return Ok(Verdict::Mismatch(summary, m));
                }
                summary.steps += 1;
                observe(env, Event::Step(&s));
            }
        }
    }
    Ok(Verdict::Identical(summary))
}

/// Resets `env` so that its random draws are those of the recorded episode: the generator
/// depends only on the seed in force and the episode index, so earlier episodes need not be
/// replayed, only counted.
fn reset_like(env: &mut Env, r: &ResetLine<'_>) -> Result<(), octopus_sim::EnvError> {
    let plain = ResetOptions::default();
    let first = if r.info.episode == 0 {
        &r.options
    } else {
        &plain
    };
    env.reset(Some(r.info.seed), first)?;
    for k in 1..=r.info.episode {
        let opts = if k == r.info.episode {
            &r.options
        } else {
            &plain
        };
        env.reset(None, opts)?;
    }
    Ok(())
}

fn compare_obs(expected: &[f64], got: &[f64]) -> Option<(Option<usize>, Difference)> {
    if expected.len() != got.len() {
        return Some((
            None,
            Difference::Text {
                expected: expected.len().to_string(),
                got: got.len().to_string(),
            },
        ));
    }
    let i = (0..got.len()).find(|&i| expected[i].to_bits() != got[i].to_bits())?;
    Some((
        Some(i),
        Difference::Number {
            expected: expected[i],
            got: got[i],
        },
    ))
}

fn flag(expected: bool, got: bool) -> Difference {
    Difference::Text {
        expected: expected.to_string(),
        got: got.to_string(),
    }
}

fn at(
    line: u64,
    episode: u64,
    step: u64,
    field: Field,
    index: Option<usize>,
) -> impl FnOnce(Difference) -> Mismatch {
    move |difference| Mismatch {
        line,
        episode,
        step,
        field,
        index,
        difference,
    }
}

/// A value as JSON text, for a mismatch message.
fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_else(|e| format!("<{e}>"))
}
