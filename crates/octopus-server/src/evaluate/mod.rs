//! Competition evaluation: `octopus serve --evaluate SUITE --results LOG`.
//!
//! Every connecting agent plays the whole suite: the server makes each
//! scene and resets each episode itself, with seeds derived from a secret
//! the agent never sees; the agent may only `hello`, `spec`, `observe`,
//! `step` and `close`. Each finished episode is appended to the results log
//! and on disk before the agent hears of it. PROTOCOL.md section 10 is the
//! agent's view, docs/EVALUATION.md the organiser's.
//!
//! # Layout
//! - [`suite`]: the TOML suite file and its validation.
//! - [`seeds`]: HMAC-SHA256 episode seeds and their public hashes.
//! - [`log`]: the append-only JSON Lines results log.
//! - [`score`]: episode, scene and run scores, and the score table.
//! - [`verify`]: after the secret is revealed, the seed table and the log check.
//! - `agent` and `episode`: one connection's pass through the suite, the
//!   hook the server's connection handler calls.

mod agent;
mod episode;
pub mod log;
pub mod score;
pub mod seeds;
pub mod suite;
pub mod verify;

pub(crate) use agent::AgentRun;

use log::ResultsLog;
use octopus_protocol::{PlanScene, SuitePlan};
use octopus_sim::Env;
use std::fmt;
use std::io::Write;
use std::sync::{Arc, Mutex};
use suite::{Suite, SuiteError};

/// What every agent connection of an evaluation server shares: the suite,
/// the results log and where score tables are printed.
pub struct Evaluation {
    suite: Suite,
    plan: SuitePlan,
    /// Per scene: the lowest step reward (`reward_range[0]`), which scores
    /// the actions an aborted episode did not play.
    floors: Vec<f64>,
    log: Arc<ResultsLog>,
    out: Mutex<Box<dyn Write + Send>>,
}

impl Evaluation {
    /// Prepares a suite for serving: builds each scene once (so a scene the
    /// simulation refuses fails now, not when the first agent arrives).
    /// Score tables go to `out` (the binary passes stdout).
    pub fn new(
        suite: Suite,
        log: ResultsLog,
        out: Box<dyn Write + Send>,
    ) -> Result<Evaluation, SuiteError> {
        let mut scenes = Vec::with_capacity(suite.scenes.len());
        let mut floors = Vec::with_capacity(suite.scenes.len());
        for (i, s) in suite.scenes.iter().enumerate() {
            let env = Env::new(s.scene.clone()).map_err(|e| SuiteError::Invalid {
                field: format!("scenes[{i}].scene"),
                reason: e.to_string(),
            })?;
            let spec = env.spec();
            scenes.push(PlanScene {
                scene: s.label.clone(),
                episodes: s.episodes,
                time_limit: spec.time_limit,
                action_size: spec.action_space.shape.iter().product(),
                observation_size: spec.observation_space.shape.iter().product(),
            });
            floors.push(spec.reward_range[0]);
        }
        let plan = SuitePlan {
            think_time_ms: suite.think_time.as_millis().try_into().unwrap_or(u64::MAX),
            scenes,
        };
        Ok(Evaluation {
            suite,
            plan,
            floors,
            log: Arc::new(log),
            out: Mutex::new(out),
        })
    }

    /// The suite being served.
    pub fn suite(&self) -> &Suite {
        &self.suite
    }

    /// Prints a score table (best effort: a closed stdout must not stop the
    /// evaluation, the log has everything).
    fn print(&self, text: &str) {
        let mut out = self.out.lock().unwrap_or_else(|p| p.into_inner());
        let _ = out.write_all(text.as_bytes());
        let _ = out.flush();
    }
}

impl fmt::Debug for Evaluation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Evaluation")
            .field("suite", &self.suite.name)
            .field("log", &self.log.path())
            .finish_non_exhaustive()
    }
}

/// The evaluation mode of a server ([`ServeOptions::evaluation`](crate::server::ServeOptions::evaluation)):
/// a shared [`Evaluation`].
/// Two modes are equal when they share the same evaluation.
#[derive(Clone, Debug)]
pub struct EvaluationMode(pub Arc<Evaluation>);

impl PartialEq for EvaluationMode {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl Eq for EvaluationMode {}

/// Makes an agent name safe for log lines and tables: at most
/// [`suite::MAX_LABEL_BYTES`] characters from `[A-Za-z0-9._-]`, anything
/// else replaced by `_`; empty becomes `anonymous`.
pub fn sanitize_agent(name: Option<&str>) -> String {
    let cleaned: String = name
        .unwrap_or("")
        .chars()
        .take(suite::MAX_LABEL_BYTES)
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if cleaned.is_empty() {
        "anonymous".to_string()
    } else {
        cleaned
    }
}

#[cfg(test)]
mod tests {
    use super::sanitize_agent;

    #[test]
    fn agent_names_are_sanitized_and_bounded() {
        assert_eq!(sanitize_agent(Some("curl-bot_1.0")), "curl-bot_1.0");
        assert_eq!(sanitize_agent(Some("a b\n\"c\"")), "a_b__c_");
        assert_eq!(sanitize_agent(Some("")), "anonymous");
        assert_eq!(sanitize_agent(None), "anonymous");
        assert_eq!(sanitize_agent(Some(&"x".repeat(500))).len(), 64);
        assert_eq!(sanitize_agent(Some("é")), "_");
    }
}
