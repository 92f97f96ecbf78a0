//! Recording every episode of a session into the operator's directory
//! (`octopus serve --record-dir DIR`), one file per episode.
//!
//! File names are chosen here, from the session id, the time, a number
//! unique in the process and the episode's index, and never from anything a
//! client sends: a client can only opt out (or, where the operator allows
//! recording, in). Files are created with `create_new`, so nothing is ever
//! overwritten. Every file and byte is charged to the session's share of the
//! server's [`DiskQuota`](crate::disk_quota::DiskQuota) before it is written.
//! A write failure, the quota included, never fails the request: it is
//! logged, reported in the reply's `recording_error`, and recording stops
//! until the next reset. A file stopped by the quota ends after its last
//! complete line, so it still replays.

use crate::disk_quota::{quota_exceeded, QuotaWriter, SessionShare, WholeLines};
use octopus_record::{Header, RecordError, Recorder};
use octopus_sim::{Env, ResetInfo, ResetOptions, StepOutcome};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// What a recording file is written through: whole lines, each charged to
/// the quota before it reaches the buffer.
type Out = WholeLines<QuotaWriter<BufWriter<File>>>;

/// The recorder of one session's current environment.
#[derive(Debug)]
pub struct SessionRecorder {
    dir: PathBuf,
    session: u64,
    share: SessionShare,
    header: Header,
    episodes: u64,
    current: Option<(String, Recorder<Out>)>,
}

impl SessionRecorder {
    /// A recorder for `env` of session `session`, writing into `dir` and
    /// charging `share`.
    pub fn new(
        dir: &Path,
        session: u64,
        share: SessionShare,
        env: &Env,
        clamp_actions: bool,
    ) -> SessionRecorder {
        let mut header = Header::new(env, clamp_actions);
        header.source = Some(format!("octopus-server session {session}"));
        SessionRecorder {
            dir: dir.to_path_buf(),
            session,
            share,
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
        let (session, episode) = (self.session, self.episodes);
        let ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_millis());
        // The number makes the name unique (two makes in one millisecond
        // used to collide); the rest is for people listing the directory.
        let created = self.share.create(&self.dir, |n| {
            format!("session-{session:06}-{ms}-{n:06}-episode-{episode:04}.jsonl")
        });
        let (name, out) = match created {
            Ok(created) => created,
            Err(e) => {
                let what = format!("the file of episode {episode} of session {session}");
                return Err(self.failed(&what, &RecordError::Io(e)));
            }
        };
        let opened = Recorder::new(WholeLines::new(out), &self.header).and_then(|mut rec| {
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
            Err(e) => {
                // Over the quota from the first line: no empty file stays.
                self.share.discard_empty(&self.dir.join(&name));
                Err(self.failed(&name, &e))
            }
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
                // Flush what is complete: the file then replays up to here.
                if let Some((_, mut rec)) = self.current.take() {
                    let _ = rec.flush();
                }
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

    /// Logs a failure and says it for the reply. A quota reached is
    /// expected under a hostile client, so its log line is rate-limited.
    fn failed(&self, name: &str, e: &RecordError) -> String {
        if let Some(quota) = quota_of(e) {
            self.share.quota().warn("recording", name, &quota);
            return format!(
                "recording quota reached: {quota}; recording of {name} stops here until the next reset"
            );
        }
        tracing::error!(file = %name, cause = %e, "recording failed; recording stops until the next reset");
        format!("recording to {name} failed ({e}); recording stops until the next reset")
    }
}

/// The quota behind a recording failure, if that was the cause.
fn quota_of(e: &RecordError) -> Option<crate::disk_quota::QuotaExceeded> {
    match e {
        RecordError::Io(io) => quota_exceeded(io),
        _ => None,
    }
}

impl Drop for SessionRecorder {
    /// A disconnect or a new `make` ends the recording: flush what is left
    /// (the error, if any, is logged by `finish`).
    fn drop(&mut self) {
        let _ = self.finish();
    }
}
