//! Recording every episode of a session into the operator's directory
//! (`octopus serve --record-dir DIR`), one file per episode.
//!
//! File names are chosen here, from the session id, a timestamp and the
//! episode's index, and never from anything a client sends: a client can
//! only opt out (or, where the operator allows recording, in). Files are
//! created with `create_new`, so nothing is ever overwritten. A write
//! failure never fails the request: it is logged, reported in the reply's
//! `recording_error`, and recording stops until the next reset.

use crate::session::Session;
use octopus_record::{Header, Recorder};
use octopus_sim::{Env, ResetInfo, ResetOptions, StepOutcome};
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// The recorder of one session's current environment.
#[derive(Debug)]
pub struct SessionRecorder {
    dir: PathBuf,
    session: u64,
    /// When the environment was made, in ms since the epoch: distinguishes the
    /// files of successive `make`s of one session.
    made_ms: u128,
    header: Header,
    episodes: u64,
    current: Option<(String, Recorder<BufWriter<File>>)>,
}

impl SessionRecorder {
    /// A recorder for `env` of session `session`, writing into `dir`.
    pub fn new(dir: &Path, session: u64, env: &Env, clamp_actions: bool) -> SessionRecorder {
        let mut header = Header::new(env, clamp_actions);
        header.source = Some(format!("octopus-server session {session}"));
        SessionRecorder {
            dir: dir.to_path_buf(),
            session,
            made_ms: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_millis()),
            header,
            episodes: 0,
            current: None,
        }
    }

    /// Ends the previous episode's file and starts one for this episode.
    /// Returns the new file's name, or what went wrong.
    pub fn reset(
        &mut self,
        seed: Option<u64>,
        options: &ResetOptions,
        info: ResetInfo,
        observation: &[f64],
    ) -> Result<String, String> {
        let previous = self.finish();
        self.episodes += 1;
        let name = format!(
            "session-{:06}-{}-episode-{:04}.jsonl",
            self.session, self.made_ms, self.episodes
        );
        let path = self.dir.join(&name);
        let opened = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(octopus_record::RecordError::from)
            .and_then(|f| Recorder::new(BufWriter::new(f), &self.header))
            .and_then(|mut rec| {
                rec.reset(seed, options, info, observation)?;
                Ok(rec)
            });
        match opened {
            Ok(rec) => {
                tracing::info!(file = %name, "recording episode");
                self.current = Some((name.clone(), rec));
                match previous {
                    Err(e) => Err(e),
                    Ok(()) => Ok(name),
                }
            }
            Err(e) => Err(self.failed(&name, &e)),
        }
    }

    /// Records a step of the current episode; `Some(message)` if that failed
    /// (recording then stops until the next reset).
    pub fn step(
        &mut self,
        action: &[f64],
        outcome: &StepOutcome,
        observation: &[f64],
    ) -> Option<String> {
        let (name, rec) = self.current.as_mut()?;
        match rec.step(action, outcome, observation) {
            Ok(()) => None,
            Err(e) => {
                let name = name.clone();
                self.current = None;
                Some(self.failed(&name, &e))
            }
        }
    }

    /// Flushes and closes the current file.
    fn finish(&mut self) -> Result<(), String> {
        match self.current.take() {
            Some((name, mut rec)) => rec.flush().map_err(|e| self.failed(&name, &e)),
            None => Ok(()),
        }
    }

    fn failed(&self, name: &str, e: &octopus_record::RecordError) -> String {
        tracing::error!(file = %name, cause = %e, "recording failed; recording stops until the next reset");
        format!("recording to {name} failed ({e}); recording stops until the next reset")
    }
}

impl Drop for SessionRecorder {
    /// A disconnect or a new `make` ends the recording: flush what is left
    /// (the error, if any, is logged by `finish`).
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

impl Session {
    /// Records a reset just made: `(file name, error)` for the reply.
    pub(crate) fn record_reset(
        &mut self,
        seed: Option<u64>,
        options: &ResetOptions,
        info: ResetInfo,
        observation: &[f64],
    ) -> (Option<String>, Option<String>) {
        match self
            .recorder
            .as_mut()
            .map(|r| r.reset(seed, options, info, observation))
        {
            None => (None, None),
            Some(Ok(name)) => (Some(name), None),
            Some(Err(e)) => (None, Some(e)),
        }
    }

    /// Records a step just made; the error for the reply, if any.
    pub(crate) fn record_step(
        &mut self,
        action: &[f64],
        outcome: &StepOutcome,
        observation: &[f64],
    ) -> Option<String> {
        self.recorder.as_mut()?.step(action, outcome, observation)
    }
}
