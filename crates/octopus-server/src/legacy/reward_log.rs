//! The 2006 reward log of `START_LOG`, written only where the operator says.
//!
//! The 2006 server created `name-DATE.log` in its working directory, `name`
//! being whatever the client sent: a path of the client's choosing. Here the
//! operator names a directory (`--legacy-log-dir`) and the server chooses the
//! file name: the client's name reduced to a short, safe label, the time and
//! the connection id, created new (never overwriting). The content is the
//! 2006 format: each simulated step's reward and a space, a newline at the
//! end of each episode.

use super::format::push_double;
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// Longest label taken from the client's name.
const MAX_LABEL: usize = 64;

/// An open reward log.
#[derive(Debug)]
pub struct RewardLog {
    path: PathBuf,
    out: BufWriter<File>,
    text: String,
    scratch: String,
}

impl RewardLog {
    /// Creates a new log in `dir` for the client's `name` on connection `id`.
    pub fn create(dir: &Path, name: &str, id: u64) -> io::Result<RewardLog> {
        let secs = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let path = dir.join(format!("{}-{secs}-{id}.log", label(name)));
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)?;
        Ok(RewardLog {
            path,
            out: BufWriter::new(file),
            text: String::new(),
            scratch: String::new(),
        })
    }

    /// Where the log is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records one simulated step; the episode's line ends when it is terminal.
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
    fn the_log_has_the_2006_format_and_never_overwrites() {
        let dir = std::env::temp_dir().join(format!("octopus-reward-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut log = RewardLog::create(&dir, "../x/run 1", 7).unwrap();
        let path = log.path().to_path_buf();
        assert_eq!(path.parent(), Some(dir.as_path()));
        let file = path.file_name().unwrap().to_str().unwrap();
        assert!(
            file.starts_with("xrun1-") && file.ends_with("-7.log"),
            "{file}"
        );
        for (r, t) in [(-0.01, false), (5.0, false), (7.0, true), (-0.01, false)] {
            log.step(r, t).unwrap();
        }
        drop(log);
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "-0.01 5.0 7.0 \n-0.01 "
        );
        // Same label, second and id: refused rather than overwritten (the
        // second may have ticked, in which case the names differ anyway).
        match RewardLog::create(&dir, "../x/run 1", 7) {
            Err(e) => assert_eq!(e.kind(), io::ErrorKind::AlreadyExists),
            Ok(other) => assert_ne!(other.path(), path.as_path()),
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
