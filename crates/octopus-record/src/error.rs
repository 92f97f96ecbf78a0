//! Why a recording could not be written, read or replayed.

use octopus_sim::{EnvError, SceneError};
use thiserror::Error;

/// Why a recording could not be written or read.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The underlying writer or reader failed.
    #[error("recording I/O failed: {0}")]
    Io(#[from] std::io::Error),
    /// A line is not valid JSON of a recording line (often a file cut short mid-line).
    #[error("line {line}: not a recording line (truncated or garbled?): {message}")]
    Parse {
        /// 1-based line number.
        line: u64,
        /// The JSON parser's message.
        message: String,
    },
    /// The lines parse but do not form a recording.
    #[error("line {line}: {reason}")]
    Format {
        /// 1-based line number.
        line: u64,
        /// What was wrong and what was expected.
        reason: String,
    },
    /// The header's scene cannot be built.
    #[error("line {line}: the recorded scene cannot be built: {source}")]
    Scene {
        /// 1-based line number of the header.
        line: u64,
        /// Why.
        source: SceneError,
    },
    /// The environment refused a recorded reset or action.
    #[error("line {line}: the environment refused the recorded {what}: {source}")]
    Env {
        /// 1-based line number.
        line: u64,
        /// `reset` or `action`.
        what: &'static str,
        /// Why.
        source: EnvError,
    },
}
