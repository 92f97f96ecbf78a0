//! The 2006 text protocol on a second port (`octopus serve --legacy-port`).
//!
//! Agents written for the original octopus-arm server speak a line protocol
//! of commands (`GET_TASK`, `START`, `STEP`, `START_LOG`) and one number per
//! line; protocol/LEGACY.md in the repository describes it with every
//! deviation from 2006. Each connection gets its own environment of
//! [`LegacyConfig::scene`] on its own simulation thread (the
//! [`SimHandle`](crate::session::SimHandle) of protocol v1), and shares the
//! server's connection limit, idle timeout and shutdown signal. The protocol
//! has no error reply, so every refusal is a warning in the log and the end
//! of that one connection.
//!
//! - [`handler`]: one connection: commands, their replies, why it closed.
//! - [`parse`]: numbers as Java's `Scanner` read them.
//! - [`format`](mod@format): doubles as Java's `Double.toString` writes them.
//! - [`reward_log`]: the 2006 reward log, only in an operator-given directory.

pub mod format;
pub mod handler;
pub mod parse;
pub mod reward_log;

use crate::connection::Connection;
use crate::limits::{Config, DEFAULT_LEGACY_SCENE, LEGACY_MAX_LINE_BYTES};
use crate::listen::{accept, AcceptErrors, Shared};
use handler::{Handler, Stop};
use std::sync::Arc;
use tokio::net::TcpListener;
use tracing::{info, warn, Instrument};

/// What every legacy connection gets.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LegacyConfig {
    /// Scene of each connection's environment, a name in the server's
    /// [`Config::scenes`] (default: [`DEFAULT_LEGACY_SCENE`]).
    pub scene: String,
    /// Seed of a connection's first episode; later `START`s draw the next
    /// episodes of it, like protocol v1's `reset` without a seed (default 0).
    pub seed: u64,
    /// Directory for the 2006 reward logs that `START_LOG` asks for, under
    /// server-chosen names; `None` (the default) writes none.
    pub log_dir: Option<std::path::PathBuf>,
    /// How a comma in an action value is read (default: [`Decimal::Auto`],
    /// en_US as in 2006 and a decimal comma where en_US refuses the line).
    pub decimal: parse::Decimal,
    /// A named integration schedule for the scene (`--legacy-schedule`; `None`, the default:
    /// the scene's own integrator, RK4 25 × 0.2 for the built-ins as in 2006). A 2006 agent
    /// cannot send protocol v1's `make` with a `schedule`, so the operator picks it here.
    pub schedule: Option<octopus_sim::Schedule>,
}

impl Default for LegacyConfig {
    fn default() -> Self {
        LegacyConfig {
            scene: DEFAULT_LEGACY_SCENE.to_string(),
            seed: 0,
            log_dir: None,
            decimal: parse::Decimal::default(),
            schedule: None,
        }
    }
}

impl LegacyConfig {
    /// Checks, before the server starts, that the scene exists and fits the
    /// server's limits, so a typo fails at startup instead of on every
    /// connection.
    pub fn validate(&self, config: &Config) -> Result<(), String> {
        let scene = self.scene(config)?;
        if scene.compartments() > config.max_compartments {
            return Err(format!(
                "legacy scene {:?} has {} compartments, over the limit of {}",
                self.scene,
                scene.compartments(),
                config.max_compartments
            ));
        }
        if let Some(dir) = &self.log_dir {
            if !dir.is_dir() {
                return Err(format!(
                    "legacy log directory {} is not a directory",
                    dir.display()
                ));
            }
        }
        Ok(())
    }

    /// The scene every legacy connection steps: the named one, with the schedule applied.
    pub fn scene(&self, config: &Config) -> Result<octopus_sim::Scene, String> {
        let mut scene = config
            .scenes
            .get(&self.scene)
            .map_err(|e| format!("legacy scene {:?} is not available: {e}", self.scene))?;
        if let Some(schedule) = self.schedule {
            scene.apply_schedule(schedule).map_err(|e| {
                format!(
                    "legacy scene {:?} is invalid with schedule {schedule}: {e}",
                    self.scene
                )
            })?;
        }
        Ok(scene)
    }
}

/// A bound listener for the legacy protocol, handed to
/// [`server::run_with`](crate::server::run_with).
#[derive(Debug)]
pub struct LegacyListener {
    /// The socket legacy agents connect to.
    pub listener: TcpListener,
    /// What each connection gets.
    pub config: LegacyConfig,
}

/// What the legacy accept loop shares with the protocol v1 listener.
/// Task ids of legacy connections start here (v1 sessions count up from 1).
const LEGACY_TASK_IDS: u64 = 1 << 62;

impl LegacyListener {
    /// Accepts legacy connections until the future is dropped (at shutdown)
    /// or accepting fails for good.
    pub(crate) async fn run(self, shared: Shared) {
        let legacy = Arc::new(self.config);
        if let Ok(addr) = self.listener.local_addr() {
            info!(%addr, scene = %legacy.scene, "accepting legacy connections");
        }
        let mut next_session: u64 = 1;
        let mut errors = AcceptErrors::default();
        loop {
            let (socket, peer) = accept(&self.listener, &mut errors).await;
            let id = next_session;
            next_session += 1;
            let span = tracing::info_span!(
                "legacy",
                id,
                %peer,
                agent = tracing::field::Empty
            );
            // The 2006 protocol has no way to say "busy": a connection over
            // the limit is closed at once, which its agents saw whenever the
            // one-client server was occupied.
            let Ok(permit) = shared.limit_connections.clone().try_acquire_owned() else {
                let max = shared.config.max_connections;
                span.in_scope(|| warn!(max_connections = max, "connection limit reached; closing"));
                drop(socket);
                continue;
            };
            let handler = Handler {
                id,
                connection: Connection::new(socket, LEGACY_MAX_LINE_BYTES),
                config: shared.config.clone(),
                services: shared.services.clone(),
                legacy: legacy.clone(),
                shutdown: shared.tasks.shutdown(),
                _permit: permit,
                log: None,
                disk: shared.config.disk_quota.session(),
            };
            // Legacy connections have their own numbering; keep their task ids apart.
            shared.tasks.spawn(
                LEGACY_TASK_IDS + id,
                async move {
                    info!("connected");
                    match handler.run().await {
                        Stop::Eof => info!("disconnected"),
                        Stop::Shutdown => info!("closed at shutdown"),
                        Stop::Idle(secs) => info!(idle_timeout_s = secs, "idle timeout; closed"),
                        Stop::Failed(e) => warn!(reason = %e, "closing the connection"),
                    }
                }
                .instrument(span),
            );
        }
    }
}
