//! One legacy connection: its commands, their replies, and why it ended.
//!
//! # Format
//!
//! ```text
//! C: GET_TASK          S: 106 \n 36
//! C: START             S: 0 \n 106 \n θ \n ω \n ..        (terminal, n, the observation)
//! C: STEP \n 36 \n 0.5 \n .. (36 values)
//!                      S: -0.01 \n 0 \n 106 \n ..       (reward, terminal, n, observation)
//! C: START_LOG \n name S: (nothing)
//! ```

use super::format::push_double;
use super::parse::{parse_double_with, parse_int, NumberError};
use super::reward_log::RewardLog;
use super::LegacyConfig;
use crate::connection::{Connection, FrameError};
use crate::disk_quota::{quota_exceeded, SessionShare};
use crate::limits::{Config, LEGACY_MAX_VALUES};
use crate::session::{Mode, SimHandle, Single};
use crate::shutdown::Shutdown;
use octopus_protocol::ProtoError;
use octopus_sim::{Env, EpisodeStatus, ResetOptions};
use std::sync::Arc;
use tokio::sync::OwnedSemaphorePermit;
use tokio::time::{self, Instant};
use tracing::{debug, info, warn};

/// Why a legacy connection was closed.
#[derive(Debug)]
pub enum Stop {
    /// The agent closed the connection between commands (the normal end).
    Eof,
    /// The server is shutting down.
    Shutdown,
    /// No line for the idle timeout (seconds).
    Idle(u64),
    /// A malformed request or a failure: logged, then the connection closes.
    Failed(LegacyError),
}

/// What was wrong with a legacy request, for the log (the protocol has no
/// error reply).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LegacyError {
    /// A command line that is none of the four commands.
    #[error("unknown command {0:?}: expected GET_TASK, START, STEP or START_LOG")]
    UnknownCommand(String),
    /// An empty line where a command was expected (2006 ended the session too).
    #[error("empty line where a command was expected")]
    EmptyLine,
    /// The agent closed the connection in the middle of a command.
    #[error("end of stream in the middle of {0}")]
    Eof(&'static str),
    /// The count line of `STEP` is not an integer.
    #[error("STEP count: {0}")]
    BadCount(NumberError),
    /// A negative count.
    #[error("STEP count {0} is negative")]
    NegativeCount(i32),
    /// More values announced than the protocol allows.
    #[error(
        "STEP count {got} is over the limit of {max} (\"Encountered oversized array\" in 2006)"
    )]
    Oversized {
        /// The announced count.
        got: i32,
        /// [`LEGACY_MAX_VALUES`].
        max: usize,
    },
    /// A count other than the scene's action dimension.
    #[error("STEP count {got} is not the action dimension {expected} of this task")]
    ActionLength {
        /// The announced count.
        got: usize,
        /// `nAction` of `GET_TASK`.
        expected: usize,
    },
    /// An action value that is not a number.
    #[error("STEP value {index}: {source}")]
    BadValue {
        /// 0-based index in the action.
        index: usize,
        /// What the parser said.
        source: NumberError,
    },
    /// An action value that is NaN, which would poison the simulation.
    #[error("STEP value {index} is NaN: send a number (it is clamped into [0, 1])")]
    NotANumber {
        /// 0-based index in the action.
        index: usize,
    },
    /// A line over the length cap, or not UTF-8.
    #[error("{0}")]
    Frame(FrameError),
    /// The simulation refused or failed (a server bug).
    #[error("simulation: {0}")]
    Sim(ProtoError),
    /// Writing to the agent failed or timed out.
    #[error("write failed: {0}")]
    Io(std::io::Error),
}

/// Runs one legacy connection.
#[derive(Debug)]
pub(crate) struct Handler {
    pub(crate) id: u64,
    pub(crate) connection: Connection,
    pub(crate) config: Arc<Config>,
    pub(crate) legacy: Arc<LegacyConfig>,
    pub(crate) services: crate::session::Services,
    pub(crate) shutdown: Shutdown,
    /// Dropped with the handler, freeing a connection slot.
    pub(crate) _permit: OwnedSemaphorePermit,
    /// The reward log of the last `START_LOG`, with `--legacy-log-dir`.
    pub(crate) log: Option<RewardLog>,
    /// This connection's share of the disk quota, for its reward logs.
    pub(crate) disk: SessionShare,
}

/// The environment's sizes, fixed for the connection.
#[derive(Debug, Clone, Copy)]
struct Task {
    n_state: usize,
    n_action: usize,
}

impl Handler {
    /// Serves commands until the agent leaves, a request is malformed, the
    /// session idles out or the server stops.
    pub(crate) async fn run(mut self) -> Stop {
        let Some(sim) = SimHandle::open(self.id, self.config.clone(), &self.services) else {
            return Stop::Failed(LegacyError::Io(std::io::Error::other(
                "the server's memory budget cannot take another session",
            )));
        };
        let task = match self.make_env(&sim).await {
            Ok(task) => task,
            Err(e) => return Stop::Failed(LegacyError::Sim(e)),
        };
        let mut deadline = self.next_deadline();
        let mut first = true;
        self.quick_ack();
        loop {
            let line = match self.read_line(&mut deadline).await {
                Ok(line) => line,
                Err(stop) => return stop,
            };
            let command = line.trim();
            let result = match command {
                "GET_TASK" => self.get_task(task).await,
                "START" => self.start(&sim).await,
                "STEP" => self.step(&sim, task, &mut deadline).await,
                "START_LOG" => self.start_log(&mut deadline).await,
                // Java's Scanner skipped one newline at the very start.
                "" if first => Ok(()),
                "" => Err(Stop::Failed(LegacyError::EmptyLine)),
                other => Err(Stop::Failed(LegacyError::UnknownCommand(other.to_string()))),
            };
            if let Err(stop) = result {
                return stop;
            }
            first = false;
        }
    }

    /// Builds the connection's environment on its simulation thread.
    async fn make_env(&self, sim: &SimHandle) -> Result<Task, ProtoError> {
        let legacy = self.legacy.clone();
        let config = self.config.clone();
        sim.call(move |session| {
            let scene = legacy
                .scene(&config)
                .map_err(|e| ProtoError::internal(format!("legacy scene: {e}")))?;
            let env =
                Env::new(scene).map_err(|e| ProtoError::internal(format!("legacy scene: {e}")))?;
            let task = Task {
                n_state: env.observation().len(),
                n_action: env.spec().action_space.shape.iter().product(),
            };
            session.mode = Mode::Single(Box::new(Single {
                env,
                recorder: None,
            }));
            Ok(task)
        })
        .await
    }

    async fn get_task(&mut self, task: Task) -> Result<(), Stop> {
        self.write(format!("{}\n{}", task.n_state, task.n_action))
            .await
    }

    /// `START`: a new episode; the first of the connection uses the
    /// configured seed, later ones the next episodes of it.
    async fn start(&mut self, sim: &SimHandle) -> Result<(), Stop> {
        let seed = self.legacy.seed;
        let observation = sim
            .call(move |session| {
                let env = session.env()?;
                let first = env.status() == EpisodeStatus::NotStarted;
                env.reset(first.then_some(seed), &ResetOptions::default())?;
                Ok(env.observation().to_vec())
            })
            .await
            .map_err(|e| Stop::Failed(LegacyError::Sim(e)))?;
        let mut out = String::from("0\n");
        push_values(&mut out, &observation);
        self.write(out).await
    }

    /// `STEP`: reads the count and the values, applies them, replies.
    async fn step(
        &mut self,
        sim: &SimHandle,
        task: Task,
        deadline: &mut Option<Instant>,
    ) -> Result<(), Stop> {
        let fail = |e| Stop::Failed(e);
        let line = self.expect_line(deadline, "STEP").await?;
        let n = parse_int(&line).map_err(|e| fail(LegacyError::BadCount(e)))?;
        // Checked before any value is read: the agent gets its answer (the
        // closed connection) at once instead of waiting to send n lines.
        let got = usize::try_from(n).map_err(|_| fail(LegacyError::NegativeCount(n)))?;
        if got > LEGACY_MAX_VALUES {
            return Err(fail(LegacyError::Oversized {
                got: n,
                max: LEGACY_MAX_VALUES,
            }));
        }
        if got != task.n_action {
            return Err(fail(LegacyError::ActionLength {
                got,
                expected: task.n_action,
            }));
        }
        let mut action = Vec::with_capacity(got);
        for index in 0..got {
            let line = self.expect_line(deadline, "STEP").await?;
            let x = parse_double_with(&line, self.legacy.decimal)
                .map_err(|source| fail(LegacyError::BadValue { index, source }))?;
            if x.is_nan() {
                return Err(fail(LegacyError::NotANumber { index }));
            }
            // As in 2006: out-of-range values, infinities included, are clamped.
            action.push(x.clamp(0.0, 1.0));
        }
        let seed = self.legacy.seed;
        let (simulated, reward, terminal, observation) = sim
            .call(move |session| {
                let env = session.env()?;
                match env.status() {
                    // A fresh connection's environment is at its initial
                    // state, like the 2006 server's right after start-up.
                    EpisodeStatus::NotStarted => {
                        env.reset(Some(seed), &ResetOptions::default())?;
                    }
                    // 2006: a terminal task answers with the frozen state,
                    // terminal, reward 0, and simulates nothing.
                    EpisodeStatus::Over => {
                        return Ok((false, 0.0, true, env.observation().to_vec()))
                    }
                    EpisodeStatus::Running => {}
                }
                let outcome = env.step(&action)?;
                let terminal = outcome.terminated || outcome.truncated;
                Ok((true, outcome.reward, terminal, env.observation().to_vec()))
            })
            .await
            .map_err(|e| fail(LegacyError::Sim(e)))?;
        if let (true, Some(log)) = (simulated, &mut self.log) {
            // A failing log costs the log, never the session (2006 crashed).
            if let Err(e) = log.step(reward, terminal) {
                let path = log.path().display().to_string();
                match quota_exceeded(&e) {
                    Some(quota) => self.disk.quota().warn("reward log", &path, &quota),
                    None => warn!(%path, cause = %e, "reward log failed; stopped"),
                }
                self.log = None;
            }
        }
        let mut out = String::new();
        push_double(&mut out, reward, &mut String::new());
        out.push_str(if terminal { "\n1\n" } else { "\n0\n" });
        push_values(&mut out, &observation);
        self.write(out).await
    }

    /// `START_LOG name`: 2006 wrote `name-DATE.log` where the client said;
    /// a client never chooses a path here, so the name labels the connection
    /// in the log and, with `--legacy-log-dir`, names a reward log there.
    async fn start_log(&mut self, deadline: &mut Option<Instant>) -> Result<(), Stop> {
        let line = self.expect_line(deadline, "START_LOG").await?;
        let name = line.trim();
        tracing::Span::current().record("agent", name);
        let Some(dir) = &self.legacy.log_dir else {
            info!(agent = ?name, "START_LOG: agent label recorded (no file is written)");
            return Ok(());
        };
        // Replaces the previous log: 2006 kept adding observers instead.
        self.log = match RewardLog::create(dir, name, self.id, &self.disk) {
            Ok(log) => {
                info!(agent = ?name, path = %log.path().display(), "START_LOG: reward log");
                Some(log)
            }
            Err(e) => {
                match quota_exceeded(&e) {
                    // Rate-limited: a loop of START_LOGs past the quota
                    // must not flood the log.
                    Some(quota) => {
                        let dir = dir.display().to_string();
                        self.disk.quota().warn("reward log", &dir, &quota);
                    }
                    None => {
                        warn!(agent = ?name, dir = %dir.display(), cause = %e, "cannot create the reward log");
                    }
                }
                None
            }
        };
        Ok(())
    }

    fn next_deadline(&self) -> Option<Instant> {
        self.config.idle_timeout.map(|d| Instant::now() + d)
    }

    /// The next line, unless the connection is to end; a complete line
    /// restarts the idle timer.
    async fn read_line(&mut self, deadline: &mut Option<Instant>) -> Result<String, Stop> {
        let read = tokio::select! {
            biased;
            _ = self.shutdown.recv() => return Err(Stop::Shutdown),
            _ = sleep_until(*deadline) => {
                return Err(Stop::Idle(self.config.idle_timeout_s()));
            }
            read = self.connection.read_line() => read,
        };
        match read {
            Ok(Some(line)) => {
                debug!(line = ?line, "received");
                *deadline = self.next_deadline();
                Ok(line)
            }
            Ok(None) => Err(Stop::Eof),
            Err(FrameError::Io(e)) => Err(Stop::Failed(LegacyError::Io(e))),
            Err(e) => Err(Stop::Failed(LegacyError::Frame(e))),
        }
    }

    /// A line that must come: end of stream here is a truncated command.
    async fn expect_line(
        &mut self,
        deadline: &mut Option<Instant>,
        during: &'static str,
    ) -> Result<String, Stop> {
        match self.read_line(deadline).await {
            Err(Stop::Eof) => Err(Stop::Failed(LegacyError::Eof(during))),
            other => other,
        }
    }

    /// Leaves the socket's interactive ("ping-pong") acknowledgement mode, so
    /// that the agent's next segment is acknowledged at once instead of after
    /// the delayed-ACK timer (40 ms on Linux).
    ///
    /// NOTE: 2006 agents write every line with its own `send` and leave
    /// Nagle's algorithm on, so after `STEP` they hold the count and the values
    /// back until `STEP` is acknowledged; and having just written a reply, the
    /// kernel delays that acknowledgement, hoping to piggyback it on data we
    /// cannot send before the values arrive: 40 ms per step, 22 steps/s.
    /// Linux leaves quick-ACK mode again by itself, so this is re-armed after
    /// every reply (BENCHMARKS.md, "Legacy port"; protocol/LEGACY.md, "Speed").
    fn quick_ack(&self) {
        quick_ack(self.connection.socket());
    }

    /// Writes a reply, bounded by the idle timeout so an agent that stops
    /// reading cannot hold the session forever.
    async fn write(&mut self, reply: String) -> Result<(), Stop> {
        let write = self.connection.write_line(reply.into_bytes());
        let result = match self.config.idle_timeout {
            Some(limit) => time::timeout(limit, write).await.unwrap_or_else(|_| {
                Err(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    "the agent did not read its reply",
                ))
            }),
            None => write.await,
        };
        result.map_err(|e| Stop::Failed(LegacyError::Io(e)))?;
        self.quick_ack();
        Ok(())
    }
}

/// Sets `TCP_QUICKACK` (see [`Handler::quick_ack`]).
#[cfg(any(target_os = "linux", target_os = "android"))]
fn quick_ack(socket: &tokio::net::TcpStream) {
    if let Err(e) = socket2::SockRef::from(socket).set_tcp_quickack(true) {
        debug!(cause = %e, "cannot set TCP_QUICKACK");
    }
}

/// Elsewhere there is no `TCP_QUICKACK`; the server's own `TCP_NODELAY` and
/// one write per reply are all it can do.
#[cfg(not(any(target_os = "linux", target_os = "android")))]
fn quick_ack(_socket: &tokio::net::TcpStream) {}

/// Appends `n` and then each value on its own line (no final newline).
fn push_values(out: &mut String, values: &[f64]) {
    out.push_str(&values.len().to_string());
    let mut scratch = String::new();
    for &v in values {
        out.push('\n');
        push_double(out, v, &mut scratch);
    }
}

/// Sleeps until `deadline`, or forever when there is none.
async fn sleep_until(deadline: Option<Instant>) {
    match deadline {
        Some(d) => time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}
