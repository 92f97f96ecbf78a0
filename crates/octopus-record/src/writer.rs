//! Writing a recording to any [`io::Write`].

use std::borrow::Cow;
use std::io::{self, Write};

use octopus_sim::{Env, ResetInfo, ResetOptions, StepOutcome};

use crate::error::RecordError;
use crate::format::{Header, Line, ResetLine, StepLine};

/// Writes a recording line by line.
///
/// Give it a buffered writer: it flushes at every episode end (and on [`flush`]), so a
/// recording is complete up to the last finished episode even if the process dies later.
/// Around an [`Env`] it is a few calls:
///
/// ```
/// use octopus_record::{Header, Recorder};
/// use octopus_sim::{Env, ResetOptions, Scene};
/// let mut env = Env::new(Scene::builtin("target")?)?;
/// let mut rec = Recorder::new(Vec::new(), &Header::new(&env, false))?;
/// rec.reset_env(&mut env, Some(3), &ResetOptions::default())?;
/// let n = env.spec().action_space.len();
/// rec.step_env(&mut env, &vec![0.2; n])?;
/// let text = String::from_utf8(rec.into_inner())?;
/// assert_eq!(text.lines().count(), 3); // header, reset, step
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// [`flush`]: Recorder::flush
#[derive(Debug)]
pub struct Recorder<W: Write> {
    out: W,
    lines: u64,
    steps: u64,
    episodes: u64,
}

impl<W: Write> Recorder<W> {
    /// Starts a recording with `header`.
    pub fn new(out: W, header: &Header) -> Result<Recorder<W>, RecordError> {
        let mut rec = Recorder {
            out,
            lines: 0,
            steps: 0,
            episodes: 0,
        };
        rec.header(header)?;
        Ok(rec)
    }

    /// Starts a new section for a new environment (e.g. after a session's second `make`).
    pub fn header(&mut self, header: &Header) -> Result<(), RecordError> {
        self.write(&Line::Header(Box::new(header.clone())))?;
        Ok(self.out.flush()?)
    }

    /// Records a reset that the caller made.
    pub fn reset(
        &mut self,
        seed: Option<u64>,
        options: &ResetOptions,
        info: ResetInfo,
        observation: &[f64],
    ) -> Result<(), RecordError> {
        self.episodes += 1;
        self.write(&Line::Reset(ResetLine {
            seed,
            options: options.clone(),
            info,
            observation: Cow::Borrowed(observation),
        }))
    }

    /// Records a step that the caller made: `action` exactly as the env received it.
    /// Flushes when the episode ended.
    pub fn step(
        &mut self,
        action: &[f64],
        outcome: &StepOutcome,
        observation: &[f64],
    ) -> Result<(), RecordError> {
        self.steps += 1;
        self.write(&Line::Step(StepLine {
            action: Cow::Borrowed(action),
            observation: Cow::Borrowed(observation),
            reward: outcome.reward,
            terminated: outcome.terminated,
            truncated: outcome.truncated,
            info: outcome.info.clone(),
        }))?;
        if outcome.terminated || outcome.truncated {
            self.out.flush()?;
        }
        Ok(())
    }

    /// Resets `env` and records it.
    pub fn reset_env(
        &mut self,
        env: &mut Env,
        seed: Option<u64>,
        options: &ResetOptions,
    ) -> Result<ResetInfo, RecordError> {
        let info = env
            .reset(seed, options)
            .map_err(|source| RecordError::Env {
                line: self.lines + 1,
                what: "reset",
                source,
            })?;
        self.reset(seed, options, info, env.observation())?;
        Ok(info)
    }

    /// Steps `env` and records it.
    pub fn step_env(&mut self, env: &mut Env, action: &[f64]) -> Result<StepOutcome, RecordError> {
        let outcome = env.step(action).map_err(|source| RecordError::Env {
            line: self.lines + 1,
            what: "action",
            source,
        })?;
        self.step(action, &outcome, env.observation())?;
        Ok(outcome)
    }

    /// Episodes (resets) recorded so far.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    /// Steps recorded so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Flushes everything written so far.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        Ok(self.out.flush()?)
    }

    /// Flushes and returns the writer.
    pub fn into_inner(mut self) -> W {
        // NOTE: an in-memory writer cannot fail to flush; file users call `flush` first to
        // see the error.
        let _ = self.out.flush();
        self.out
    }

    fn write(&mut self, line: &Line<'_>) -> Result<(), RecordError> {
        serde_json::to_writer(&mut self.out, line).map_err(io::Error::from)?;
        self.out.write_all(b"\n")?;
        self.lines += 1;
        Ok(())
    }
}
