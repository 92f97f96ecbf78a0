//! The results log: append-only JSON Lines, one line per finished episode
//! and one summary line per agent run.
//!
//! Each line is written with a single `write` on a file opened for
//! appending and then `fsync`ed before the caller goes on, so a crash or a
//! `kill -9` loses at most the episode in flight, and lines from agents
//! playing at the same time never interleave (one mutex for the file).

use octopus_protocol::{AgentScore, EpisodeResult};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Why a line could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write the results log {path}: {source}")]
pub struct LogError {
    /// The log file.
    pub path: PathBuf,
    /// The I/O error.
    #[source]
    pub source: io::Error,
}

/// Think time of one episode's steps, in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ThinkStats {
    /// Shortest.
    pub min: f64,
    /// Mean.
    pub mean: f64,
    /// Longest.
    pub max: f64,
}

/// One finished episode (`"kind": "episode"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Suite name.
    pub suite: String,
    /// Agent name (sanitized).
    pub agent: String,
    /// Identifies one agent's pass through the suite (start time and session).
    pub run: String,
    /// The built-in scene the label stands for.
    pub scene_name: String,
    /// `hex(SHA-256(seed))`; the seed itself is never written.
    pub seed_hash: String,
    /// Scene, episode, return, score, steps and how it ended.
    #[serde(flatten)]
    pub result: EpisodeResult,
    /// Think time over the episode's steps; `null` if it had none.
    pub think_ms: Option<ThinkStats>,
    /// Wall time from the episode's first observation being sent to its end.
    pub wall_ms: f64,
    /// When the episode ended, seconds since the Unix epoch.
    pub finished_at: f64,
}

/// The end of an agent's run (`"kind": "summary"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryRecord {
    /// Suite name.
    pub suite: String,
    /// Agent name.
    pub agent: String,
    /// The run, as in its episode lines.
    pub run: String,
    /// True when the agent played every episode (none `not_played`).
    pub complete: bool,
    /// Per-scene and total score.
    #[serde(flatten)]
    pub score: AgentScore,
    /// Wall time of the whole run.
    pub wall_ms: f64,
    /// When the run ended, seconds since the Unix epoch.
    pub finished_at: f64,
}

/// One line of the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LogLine {
    /// A finished episode.
    Episode(EpisodeRecord),
    /// An agent's run ended.
    Summary(SummaryRecord),
}

/// The open log file.
#[derive(Debug)]
pub struct ResultsLog {
    path: PathBuf,
    file: Mutex<File>,
}

impl ResultsLog {
    /// Opens (or creates) the log for appending. If a crash left a partial
    /// last line, a newline is added first so that the next record starts a
    /// line of its own (the partial line stays, and readers skip it).
    pub fn open(path: &Path) -> Result<ResultsLog, LogError> {
        let err = |source| LogError {
            path: path.to_owned(),
            source,
        };
        let mut file = OpenOptions::new()
            .create(true)
            .append(true)
            .read(true)
            .open(path)
            .map_err(err)?;
        let len = file.metadata().map_err(err)?.len();
        if len > 0 {
            let mut last = [0u8; 1];
            file.seek(SeekFrom::Start(len - 1)).map_err(err)?;
            file.read_exact(&mut last).map_err(err)?;
            if last[0] != b'\n' {
                file.write_all(b"\n").map_err(err)?;
                file.sync_data().map_err(err)?;
            }
        }
        Ok(ResultsLog {
            path: path.to_owned(),
            file: Mutex::new(file),
        })
    }

    /// The log's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one line and waits until it is on disk.
    pub fn append(&self, line: &LogLine) -> Result<(), LogError> {
        self.append_all(std::slice::from_ref(line))
    }

    /// Appends lines with one write and waits until they are on disk: the lines of an
    /// agent that left early (hundreds of episodes not played) cost one `fsync`, not one
    /// each.
    pub fn append_all(&self, lines: &[LogLine]) -> Result<(), LogError> {
        let err = |source| LogError {
            path: self.path.clone(),
            source,
        };
        let mut bytes = Vec::new();
        for line in lines {
            serde_json::to_writer(&mut bytes, line)
                .map_err(|e| err(io::Error::new(io::ErrorKind::InvalidData, e)))?;
            bytes.push(b'\n');
        }
        // A poisoned lock only means another writer panicked mid-call; the
        // file itself is still fine to append to.
        let mut file = self.file.lock().unwrap_or_else(|p| p.into_inner());
        file.write_all(&bytes).map_err(err)?;
        file.sync_data().map_err(err)
    }
}

/// Reads a log: every line that parses, plus the 1-based numbers of the
/// lines that do not (a line torn by a crash, or not ours).
pub fn read_log(path: &Path) -> io::Result<(Vec<LogLine>, Vec<usize>)> {
    let text = std::fs::read_to_string(path)?;
    Ok(parse_log(&text))
}

/// [`read_log`] on text already read.
pub fn parse_log(text: &str) -> (Vec<LogLine>, Vec<usize>) {
    let mut lines = Vec::new();
    let mut bad = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<LogLine>(line) {
            Ok(l) => lines.push(l),
            Err(_) => bad.push(i + 1),
        }
    }
    (lines, bad)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(episode: u32) -> LogLine {
        LogLine::Episode(EpisodeRecord {
            suite: "s".into(),
            agent: "a".into(),
            run: "r".into(),
            scene_name: "food".into(),
            seed_hash: "00".into(),
            result: EpisodeResult {
                scene_index: 0,
                scene: "food".into(),
                episode,
                return_: -1.5,
                score: -1.5,
                steps: 3,
                terminated: false,
                truncated: true,
                aborted: false,
                abort_reason: None,
            },
            think_ms: Some(ThinkStats {
                min: 0.1,
                mean: 0.2,
                max: 0.3,
            }),
            wall_ms: 4.0,
            finished_at: 1.0,
        })
    }

    #[test]
    fn lines_round_trip_and_a_torn_tail_is_isolated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        let log = ResultsLog::open(&path).unwrap();
        log.append(&record(0)).unwrap();
        drop(log);
        // Simulate a crash in the middle of a write.
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(br#"{"kind":"episode","suite":"#).unwrap();
        drop(f);
        let log = ResultsLog::open(&path).unwrap();
        log.append(&record(1)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\"return\":-1.5"), "{text}");
        let (lines, bad) = parse_log(&text);
        assert_eq!(lines, vec![record(0), record(1)]);
        assert_eq!(bad, vec![2]);
    }
}
