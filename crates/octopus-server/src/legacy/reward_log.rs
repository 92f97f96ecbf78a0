//! The 2006 reward log of `START_LOG`, written only where the operator says.
//!
//! The 2006 server created `name-DATE.log` in its working directory, `name`
//! being whatever the client sent: a path of the client's choosing. Here the
//! operator names a directory (`--legacy-log-dir`) and the server chooses the
//! file name: the client's name reduced to a short, safe label, the time, the
//! connection id and a number unique in the process, created new (never
//! overwriting). The content is the 2006 format: each simulated step's reward
//! and a space, a newline at the end of each episode. Every file and byte is
//! charged to the connection's share of the server's
//! [`DiskQuota`](crate::disk_quota::DiskQuota), which the recordings of
//! protocol v1 draw on too.

use super::format::push_double;
use crate::disk_quota::{QuotaWriter, SessionShare};
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// Longest label taken from the client's name.
const MAX_LABEL: usize = 64;

/// An open reward log.
#[derive(Debug)]
pub struct RewardLog {
    path: PathBuf,
    out: QuotaWriter<BufWriter<File>>,
    text: String,
    scratch: String,
}

impl RewardLog {
    /// Creates a new log in `dir` for the client's `name` on connection `id`,
    /// charged to `share`. A quota reached is an error that
    /// [`quota_exceeded`](crate::disk_quota::quota_exceeded) recognises.
    pub fn create(dir: &Path, name: &str, id: u64, share: &SessionShare) -> io::Result<RewardLog> {
        let secs = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let label = label(name);
        // The number makes the name unique: two START_LOGs in one second
        // used to collide, and the second got no log.
        let (file, out) = share.create(dir, |n| format!("{label}-{secs}-{id}-{n}.log"))?;
        Ok(RewardLog {
            path: dir.join(file),
            out,
            text: String::new(),
            scratch: String::new(),
        })
    }

    /// Where the log is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records one simulated step; the episode's line ends when it is
    /// terminal. The step's text is charged whole or not at all, so a log
    /// stopped by the quota ends after a complete value.
    pub fn step(&mut self, reward: f64, terminal: bool) -> io::Result<()> {
        self.text.clear();
        push_double(&mut self.text, reward, &mut self.scratch);
        self.text.push(' ');
        if terminal {
            self.text.push('\n');
        }
        self.out.write_all(self.text.as_bytes())?;
        if terminal {
            self.out.flush()?;
        }
        Ok(())
    }
}

/// The client's name as a file-name label: ASCII letters, digits, `-` and
/// `_` only (others dropped), at most 64 of them, `agent` if
/// nothing is left. No separator, dot or control character survives, so the
/// label cannot leave the directory or hide the file.
pub fn label(name: &str) -> String {
    let label: String = name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_'))
        .take(MAX_LABEL)
        .collect();
    if label.is_empty() {
        "agent".to_string()
    } else {
        label
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disk_quota::{quota_exceeded, DiskLimits, DiskQuota, QuotaExceeded};

    #[test]
    fn labels_are_safe_file_names() {
        assert_eq!(label("my-agent_2"), "my-agent_2");
        assert_eq!(label("../../etc/passwd"), "etcpasswd");
        assert_eq!(label("/abs\\path\0x"), "abspathx");
        assert_eq!(label("..."), "agent");
        assert_eq!(label(""), "agent");
        assert_eq!(label("ünï côdé"), "ncd");
        assert_eq!(label(&"a".repeat(500)).len(), MAX_LABEL);
    }

    #[test]
    fn the_log_has_the_2006_format_and_a_name_of_its_own() {
        let dir = tempfile::tempdir().unwrap();
        let share = DiskQuota::default().session();
        let mut log = RewardLog::create(dir.path(), "../x/run 1", 7, &share).unwrap();
        // Same label, second and connection: a second file, not a refusal.
        let mut again = RewardLog::create(dir.path(), "../x/run 1", 7, &share).unwrap();
        let path = log.path().to_path_buf();
        assert_ne!(path, again.path());
        assert_eq!(path.parent(), Some(dir.path()));
        let file = path.file_name().unwrap().to_str().unwrap();
        assert!(
            file.starts_with("xrun1-") && file.contains("-7-") && file.ends_with(".log"),
            "{file}"
        );
        for (r, t) in [(-0.01, false), (5.0, false), (7.0, true), (-0.01, false)] {
            log.step(r, t).unwrap();
        }
        again.step(1.0, true).unwrap();
        let again_path = again.path().to_path_buf();
        drop((log, again));
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "-0.01 5.0 7.0 \n-0.01 "
        );
        assert_eq!(std::fs::read_to_string(again_path).unwrap(), "1.0 \n");
        assert_eq!(share.used().bytes, 26);
        assert_eq!(share.used().files, 2);
    }

    #[test]
    fn the_quota_stops_the_log_after_a_whole_value() {
        let dir = tempfile::tempdir().unwrap();
        let quota = DiskQuota::new(DiskLimits {
            max_bytes: 12,
            session_max_bytes: 100,
            ..DiskLimits::default()
        });
        let share = quota.session();
        let mut log = RewardLog::create(dir.path(), "agent", 1, &share).unwrap();
        let mut stopped = None;
        for _ in 0..10 {
            if let Err(e) = log.step(-0.01, false) {
                stopped = Some(e);
                break;
            }
        }
        let e = stopped.expect("the quota stops the log");
        assert_eq!(
            quota_exceeded(&e),
            Some(QuotaExceeded::ServerBytes { limit: 12 })
        );
        let path = log.path().to_path_buf();
        drop(log);
        let text = std::fs::read_to_string(path).unwrap();
        assert_eq!(text, "-0.01 -0.01 ", "two whole values fit in 12 bytes");
    }
}
