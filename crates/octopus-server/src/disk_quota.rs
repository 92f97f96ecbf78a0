//! One disk budget for every file the server writes on its clients' behalf:
//! the episode recordings of `--record-dir` and the 2006 reward logs of
//! `--legacy-log-dir`.
//!
//! Clients decide how much is written (every step is a line, every reset or
//! `START_LOG` a new file), so that is bounded like every other resource: a
//! server-wide quota of bytes and of files ([`DiskLimits`], `--record-max-bytes`
//! and `--record-max-files`) and, so that runaway sessions cannot use it all
//! up, a per-session share of each (by default an eighth), which shrinks as other
//! sessions use the quota: a session may have its share of what the others left
//! (see `share_now`), so any number of greedy sessions leave some of it to the
//! next. The budget counts
//! what this server process wrote since it started, whichever directory it
//! went to; files already in a directory are not counted.
//!
//! - A file is charged before it is created ([`SessionShare::create`]).
//! - Bytes are charged by [`QuotaWriter`] before they are handed on, all or
//!   nothing per write, so the quota is never overshot. Under
//!   [`WholeLines`], each write is a whole line: a recording stopped by the
//!   quota ends after its last complete line and still replays.
//! - Reaching a limit stops that one file; the request that wrote it is
//!   answered as usual (see [`crate::record`] and
//!   [`crate::legacy::reward_log`]), and the log says so at most once per
//!   [`WARN_INTERVAL`].
//!
//! File names are unique without help from the client: [`SessionShare::create`]
//! puts a process-wide counter into every name and opens with `create_new`,
//! so nothing is ever overwritten, and a name that another process already
//! took is skipped for the next number.

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Default server-wide byte quota, 4 GiB. A recorded step of the `food` scene
/// is about 2.5 KB, so this holds about 1.7 million recorded steps (some
/// thousands of full episodes), far more than anyone replays or renders, yet
/// a client writing as fast as the server can step (tens of MB/s) reaches it
/// in a minute or two instead of filling the disk.
pub const DEFAULT_RECORD_MAX_BYTES: u64 = 4 << 30;

/// Default server-wide file quota. One file per recorded episode or
/// `START_LOG`: 50,000 is far beyond a normal run, while a client that resets
/// in a loop (5,000 files in 0.6 s) stops there instead of exhausting the
/// file system's inodes or making the directory unusable.
pub const DEFAULT_RECORD_MAX_FILES: u64 = 50_000;

/// A session's default share of each quota is `1 / SESSION_SHARE_DIVISOR`
/// of it (of what other sessions have left, once they have used some): one
/// runaway session (an episode that never ends, a reset loop) leaves seven
/// eighths to everyone else, and eight of them leave more than half.
pub const SESSION_SHARE_DIVISOR: u64 = 8;

/// Shortest time between two log lines about a reached quota: a client that
/// resets in a loop past the quota must not flood the log.
pub const WARN_INTERVAL: Duration = Duration::from_secs(10);

/// Most names tried for one new file; each try takes the next number, so
/// only files made by another process can make a try fail.
const MAX_NAME_TRIES: u32 = 64;

/// The number in every server-chosen file name: unique within the process,
/// whatever the session, the clock or the kind of file.
static NEXT_FILE_NUMBER: AtomicU64 = AtomicU64::new(1);

/// The quotas, in bytes and files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DiskLimits {
    /// Most bytes the server writes (default: [`DEFAULT_RECORD_MAX_BYTES`]).
    pub max_bytes: u64,
    /// Most files the server creates (default: [`DEFAULT_RECORD_MAX_FILES`]).
    pub max_files: u64,
    /// Most bytes one session (a v1 session or a legacy connection) writes
    /// (default: `max_bytes / SESSION_SHARE_DIVISOR`).
    pub session_max_bytes: u64,
    /// Most files one session creates (default: `max_files / SESSION_SHARE_DIVISOR`).
    pub session_max_files: u64,
}

impl DiskLimits {
    /// Server-wide quotas with the default per-session shares.
    pub fn new(max_bytes: u64, max_files: u64) -> DiskLimits {
        DiskLimits {
            max_bytes,
            max_files,
            session_max_bytes: default_share(max_bytes),
            session_max_files: default_share(max_files),
        }
    }

    /// Checks the limits before the server starts.
    pub fn validate(&self) -> Result<(), String> {
        for (value, flag) in [
            (self.max_bytes, "--record-max-bytes"),
            (self.max_files, "--record-max-files"),
            (self.session_max_bytes, "--record-max-session-bytes"),
            (self.session_max_files, "--record-max-session-files"),
        ] {
            if value == 0 {
                return Err(format!(
                    "{flag} must be at least 1 (to write nothing, leave out \
                     --record-dir and --legacy-log-dir)"
                ));
            }
        }
        Ok(())
    }
}

/// The default share of a quota: a [`SESSION_SHARE_DIVISOR`]th, at least 1.
pub fn default_share(quota: u64) -> u64 {
    (quota / SESSION_SHARE_DIVISOR).max(1)
}

impl Default for DiskLimits {
    fn default() -> Self {
        DiskLimits::new(DEFAULT_RECORD_MAX_BYTES, DEFAULT_RECORD_MAX_FILES)
    }
}

/// Which limit a write or a new file ran into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum QuotaExceeded {
    /// The server-wide byte quota.
    #[error(
        "the server's disk quota of {limit} bytes for recordings and reward logs is used up \
         (--record-max-bytes)"
    )]
    ServerBytes {
        /// [`DiskLimits::max_bytes`].
        limit: u64,
    },
    /// The server-wide file quota.
    #[error(
        "the server's quota of {limit} files for recordings and reward logs is used up \
         (--record-max-files)"
    )]
    ServerFiles {
        /// [`DiskLimits::max_files`].
        limit: u64,
    },
    /// The session's share of the bytes.
    #[error(
        "this session's share of the disk quota, {limit} bytes now, is used up \
         (--record-max-session-bytes, less as other sessions use --record-max-bytes)"
    )]
    SessionBytes {
        /// The share when the write was refused: [`DiskLimits::session_max_bytes`], scaled
        /// down by what other sessions have used.
        limit: u64,
    },
    /// The session's share of the files.
    #[error(
        "this session's share of the file quota, {limit} files now, is used up \
         (--record-max-session-files, less as other sessions use --record-max-files)"
    )]
    SessionFiles {
        /// The share when the file was refused: [`DiskLimits::session_max_files`], scaled
        /// down by what other sessions have used.
        limit: u64,
    },
}

impl From<QuotaExceeded> for io::Error {
    fn from(e: QuotaExceeded) -> io::Error {
        io::Error::other(e)
    }
}

/// The quota a failed write ran into, if that is why it failed.
pub fn quota_exceeded(e: &io::Error) -> Option<QuotaExceeded> {
    e.get_ref()?.downcast_ref::<QuotaExceeded>().copied()
}

/// Bytes and files written so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Usage {
    /// Bytes charged.
    pub bytes: u64,
    /// Files created.
    pub files: u64,
}

#[derive(Debug, Default)]
struct Counters {
    bytes: AtomicU64,
    files: AtomicU64,
}

impl Counters {
    fn bytes(&self) -> &AtomicU64 {
        &self.bytes
    }

    fn files(&self) -> &AtomicU64 {
        &self.files
    }

    fn usage(&self) -> Usage {
        Usage {
            bytes: self.bytes.load(Relaxed),
            files: self.files.load(Relaxed),
        }
    }
}

/// A session's share of a quota now: its configured share (`session_max` of `server_max`)
/// of what the other sessions have left (`server_max - others`), rounded up.
///
/// NOTE: a fixed share let eight sessions that reset in a loop use up the server's whole
/// file quota within 3 s (scripts/hostile.py `recorder`), after which no client could
/// record at all. Scaled by what the others left, each of k greedy sessions levels off at
/// `s / (1 + s (k - 1))` of the quota (s = the configured fraction), so k of them never
/// take it all, and a session alone still gets its whole configured share.
fn share_now(session_max: u64, server_max: u64, others: u64) -> u64 {
    let left = u128::from(server_max.saturating_sub(others));
    let scaled = (u128::from(session_max) * left).div_ceil(u128::from(server_max.max(1)));
    u64::try_from(scaled).unwrap_or(u64::MAX).min(session_max)
}

/// Adds `n` to `counter` unless that would pass `max`.
fn take(counter: &AtomicU64, n: u64, max: u64) -> bool {
    counter
        .fetch_update(Relaxed, Relaxed, |used| {
            used.checked_add(n).filter(|&total| total <= max)
        })
        .is_ok()
}

/// The server's budget. Clones share it: every session's share and every
/// writer charge the same counters.
#[derive(Clone)]
pub struct DiskQuota {
    shared: Arc<Shared>,
}

struct Shared {
    limits: DiskLimits,
    used: Counters,
    start: Instant,
    /// Milliseconds after `start` before which no quota warning is logged.
    next_warning_ms: AtomicU64,
    suppressed: AtomicU64,
}

impl DiskQuota {
    /// A fresh budget with nothing used.
    pub fn new(limits: DiskLimits) -> DiskQuota {
        DiskQuota {
            shared: Arc::new(Shared {
                limits,
                used: Counters::default(),
                start: Instant::now(),
                next_warning_ms: AtomicU64::new(0),
                suppressed: AtomicU64::new(0),
            }),
        }
    }

    /// The limits.
    pub fn limits(&self) -> DiskLimits {
        self.shared.limits
    }

    /// What the whole server has written so far.
    pub fn used(&self) -> Usage {
        self.shared.used.usage()
    }

    /// A new session's share, with nothing used.
    pub fn session(&self) -> SessionShare {
        SessionShare {
            quota: self.clone(),
            used: Arc::new(Counters::default()),
        }
    }

    /// Logs that `what` (e.g. "recording") stopped on a quota, unless such a
    /// line was logged less than [`WARN_INTERVAL`] ago; the next line says
    /// how many were left out.
    pub fn warn(&self, what: &str, file: &str, e: &QuotaExceeded) {
        let shared = &*self.shared;
        let now = u64::try_from(shared.start.elapsed().as_millis()).unwrap_or(u64::MAX);
        let next = shared.next_warning_ms.load(Relaxed);
        let interval = u64::try_from(WARN_INTERVAL.as_millis()).unwrap_or(u64::MAX);
        let due = now >= next
            && shared
                .next_warning_ms
                .compare_exchange(next, now.saturating_add(interval), Relaxed, Relaxed)
                .is_ok();
        if !due {
            shared.suppressed.fetch_add(1, Relaxed);
            return;
        }
        let suppressed = shared.suppressed.swap(0, Relaxed);
        let used = self.used();
        tracing::warn!(
            what,
            file,
            cause = %e,
            used_bytes = used.bytes,
            used_files = used.files,
            similar_lines_suppressed = suppressed,
            "disk quota reached; stopped writing"
        );
    }
}

impl PartialEq for DiskQuota {
    /// Two budgets are equal configurations when their limits are; what
    /// they have used is state, not configuration.
    fn eq(&self, other: &Self) -> bool {
        self.limits() == other.limits()
    }
}

impl Eq for DiskQuota {}

impl Default for DiskQuota {
    fn default() -> Self {
        DiskQuota::new(DiskLimits::default())
    }
}

impl std::fmt::Debug for DiskQuota {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DiskQuota")
            .field("limits", &self.limits())
            .field("used", &self.used())
            .finish()
    }
}

/// One session's share of the budget; clones (e.g. one per open file) share
/// it.
#[derive(Debug, Clone)]
pub struct SessionShare {
    quota: DiskQuota,
    used: Arc<Counters>,
}

impl SessionShare {
    /// What this session has written so far.
    pub fn used(&self) -> Usage {
        self.used.usage()
    }

    /// The server's budget this share draws on.
    pub fn quota(&self) -> &DiskQuota {
        &self.quota
    }

    fn charge(
        &self,
        n: u64,
        pick: fn(&Counters) -> &AtomicU64,
        limits: (u64, u64),
        errors: (fn(u64) -> QuotaExceeded, QuotaExceeded),
    ) -> Result<(), QuotaExceeded> {
        let (session_max, server_max) = limits;
        let (mine, server) = (pick(&self.used), pick(&self.quota.shared.used));
        let server_used = server.load(Relaxed);
        // The server's quota is named first when both are reached: it is the one that
        // says nothing more can be written by anyone.
        if server_used.saturating_add(n) > server_max {
            return Err(errors.1);
        }
        let share = share_now(
            session_max,
            server_max,
            server_used.saturating_sub(mine.load(Relaxed)),
        );
        if !take(mine, n, share) {
            return Err(errors.0(share));
        }
        if !take(server, n, server_max) {
            mine.fetch_sub(n, Relaxed);
            return Err(errors.1);
        }
        Ok(())
    }

    /// Charges `n` bytes to the session and the server, or neither.
    pub fn charge_bytes(&self, n: u64) -> Result<(), QuotaExceeded> {
        let l = self.quota.limits();
        self.charge(
            n,
            Counters::bytes,
            (l.session_max_bytes, l.max_bytes),
            (
                |limit| QuotaExceeded::SessionBytes { limit },
                QuotaExceeded::ServerBytes { limit: l.max_bytes },
            ),
        )
    }

    fn charge_file(&self) -> Result<(), QuotaExceeded> {
        let l = self.quota.limits();
        self.charge(
            1,
            Counters::files,
            (l.session_max_files, l.max_files),
            (
                |limit| QuotaExceeded::SessionFiles { limit },
                QuotaExceeded::ServerFiles { limit: l.max_files },
            ),
        )
    }

    fn refund_file(&self) {
        self.used.files.fetch_sub(1, Relaxed);
        self.quota.shared.used.files.fetch_sub(1, Relaxed);
    }

    /// Creates a new file in `dir`, charged to this share, named by `name`
    /// from a number no other file of this process gets; never overwrites.
    /// Returns the name and a buffered writer that charges every byte.
    pub fn create(
        &self,
        dir: &Path,
        name: impl Fn(u64) -> String,
    ) -> io::Result<(String, QuotaWriter<BufWriter<File>>)> {
        self.charge_file()?;
        let mut taken = None;
        for _ in 0..MAX_NAME_TRIES {
            let file_name = name(NEXT_FILE_NUMBER.fetch_add(1, Relaxed));
            let opened = OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(dir.join(&file_name));
            match opened {
                Ok(file) => {
                    let out = QuotaWriter::new(BufWriter::new(file), self.clone());
                    return Ok((file_name, out));
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => taken = Some(e),
                Err(e) => {
                    self.refund_file();
                    return Err(e);
                }
            }
        }
        self.refund_file();
        Err(taken.unwrap_or_else(|| io::Error::other("no file name left to try")))
    }

    /// Removes a file that [`create`](Self::create) made but nothing was
    /// written to (its first line was over the quota), and gives its file
    /// back: an empty file is no use, and a client must not be able to fill
    /// the directory with them.
    pub fn discard_empty(&self, path: &Path) {
        let empty = std::fs::metadata(path).is_ok_and(|m| m.len() == 0);
        if empty && std::fs::remove_file(path).is_ok() {
            self.refund_file();
        }
    }
}

/// A writer that charges every write to a [`SessionShare`] before handing it
/// on, whole or not at all: a write over the quota fails with
/// [`QuotaExceeded`] (see [`quota_exceeded`]) and nothing of it is written.
#[derive(Debug)]
pub struct QuotaWriter<W> {
    inner: W,
    share: SessionShare,
}

impl<W: Write> QuotaWriter<W> {
    /// Wraps `inner`.
    pub fn new(inner: W, share: SessionShare) -> QuotaWriter<W> {
        QuotaWriter { inner, share }
    }
}

impl<W: Write> Write for QuotaWriter<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.share.charge_bytes(buf.len() as u64)?;
        self.inner.write_all(buf)?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Hands its writer whole lines only, each complete line in one `write`.
/// Over a [`QuotaWriter`], a line is charged (or refused) whole, so a file
/// never ends in the middle of a line. An unfinished line is held back,
/// also by `flush`, and dropped with the writer.
#[derive(Debug)]
pub struct WholeLines<W: Write> {
    inner: W,
    /// The unfinished line; reused, so it grows to the longest line once.
    pending: Vec<u8>,
}

impl<W: Write> WholeLines<W> {
    /// Wraps `inner`.
    pub fn new(inner: W) -> WholeLines<W> {
        WholeLines {
            inner,
            pending: Vec::new(),
        }
    }
}

impl<W: Write> Write for WholeLines<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let Some(end) = buf.iter().rposition(|&b| b == b'\n') else {
            self.pending.extend_from_slice(buf);
            return Ok(buf.len());
        };
        self.pending.extend_from_slice(&buf[..=end]);
        let written = self.inner.write_all(&self.pending);
        self.pending.clear();
        written?;
        self.pending.extend_from_slice(&buf[end + 1..]);
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(max_bytes: u64, max_files: u64, session_bytes: u64, session_files: u64) -> DiskQuota {
        DiskQuota::new(DiskLimits {
            max_bytes,
            max_files,
            session_max_bytes: session_bytes,
            session_max_files: session_files,
        })
    }

    #[test]
    fn defaults_give_each_session_an_eighth() {
        let l = DiskLimits::default();
        assert_eq!(l.max_bytes, 4 * 1024 * 1024 * 1024);
        assert_eq!(l.session_max_bytes, 512 * 1024 * 1024);
        assert_eq!(l.session_max_files, 6_250);
        assert_eq!(DiskLimits::new(3, 5).session_max_files, 1);
        assert!(l.validate().is_ok());
        let e = DiskLimits::new(0, 5).validate().unwrap_err();
        assert!(e.contains("--record-max-bytes"), "{e}");
    }

    #[test]
    fn a_write_is_charged_whole_or_refused_whole() {
        let quota = limits(10, 10, 100, 10);
        let share = quota.session();
        let mut out = QuotaWriter::new(Vec::new(), share.clone());
        out.write_all(b"123456").unwrap();
        let e = out.write_all(b"12345").unwrap_err();
        assert_eq!(
            quota_exceeded(&e),
            Some(QuotaExceeded::ServerBytes { limit: 10 })
        );
        out.write_all(b"1234").unwrap();
        assert_eq!(out.inner, b"1234561234");
        assert_eq!(quota.used().bytes, 10);
        assert_eq!(share.used().bytes, 10);
        // Nothing left, not even one byte.
        assert!(out.write_all(b"x").is_err());
        assert_eq!(quota.used().bytes, 10);
    }

    #[test]
    fn a_session_share_leaves_the_rest_to_others() {
        let quota = limits(100, 10, 30, 10);
        let (greedy, other) = (quota.session(), quota.session());
        // Alone, a session gets its whole share.
        assert!(greedy.charge_bytes(30).is_ok());
        assert_eq!(
            greedy.charge_bytes(1),
            Err(QuotaExceeded::SessionBytes { limit: 30 })
        );
        // The next one gets its share of what is left: 30 % of 70, rounded up.
        assert_eq!(
            other.charge_bytes(22),
            Err(QuotaExceeded::SessionBytes { limit: 21 })
        );
        assert_eq!(other.used().bytes, 0, "a refused write charges nothing");
        assert!(other.charge_bytes(21).is_ok());
        assert_eq!(quota.used().bytes, 51);
        // What the first may have shrinks as the others use the quota.
        assert_eq!(
            greedy.charge_bytes(1),
            Err(QuotaExceeded::SessionBytes { limit: 24 })
        );
        // Over the server's quota, the server's is the limit named, and nothing is
        // charged to the session.
        let third = quota.session();
        assert!(third.charge_bytes(15).is_ok());
        let fourth = quota.session();
        assert_eq!(
            fourth.charge_bytes(40),
            Err(QuotaExceeded::ServerBytes { limit: 100 })
        );
        assert_eq!(fourth.used().bytes, 0);
        assert!(fourth.charge_bytes(11).is_ok());
    }

    #[test]
    fn greedy_sessions_together_leave_a_newcomer_its_share() {
        // The default share, an eighth, of 8,000 files.
        let quota = limits(u64::MAX, 8_000, u64::MAX, 1_000);
        let greedy: Vec<SessionShare> = (0..8).map(|_| quota.session()).collect();
        // Round after round, each takes a file while it may (eight clients resetting in
        // a loop), until none may.
        while greedy.iter().filter(|g| g.charge_file().is_ok()).count() > 0 {}
        // Each levels off near s / (1 + 7 s) of the quota, s = 1/8: 8/15 of 1,000 files.
        let used = quota.used().files;
        for g in &greedy {
            let files = g.used().files;
            assert!((530..=540).contains(&files), "{files}");
        }
        assert!(used <= 8 * 540, "{used}");
        // A newcomer still gets an eighth of what is left.
        let newcomer = quota.session();
        let mut got = 0;
        while newcomer.charge_file().is_ok() {
            got += 1;
        }
        assert!(got >= (8_000 - used) / 9, "{got} of {}", 8_000 - used);
        assert!(quota.used().files < 8_000);
    }

    #[test]
    fn alone_or_with_a_share_of_everything_a_session_may_use_the_whole_quota() {
        let quota = limits(u64::MAX, 10, u64::MAX, 10);
        let (first, second) = (quota.session(), quota.session());
        for _ in 0..6 {
            first.charge_file().unwrap();
        }
        // A share of all of it is all that is left.
        for _ in 0..4 {
            second.charge_file().unwrap();
        }
        assert_eq!(
            second.charge_file(),
            Err(QuotaExceeded::ServerFiles { limit: 10 })
        );
    }

    #[test]
    fn whole_lines_reach_the_writer_in_one_write_each() {
        let quota = limits(12, 10, 12, 10);
        let mut out = WholeLines::new(QuotaWriter::new(Vec::new(), quota.session()));
        // Written in pieces, as serde_json does.
        for piece in ["{\"a\"", ":1}", "\n"] {
            out.write_all(piece.as_bytes()).unwrap();
        }
        out.flush().unwrap();
        assert_eq!(quota.used().bytes, 8);
        // The next line does not fit: refused whole, and nothing partial is
        // left in the file.
        out.write_all(b"{\"b\":").unwrap();
        out.flush().unwrap();
        assert_eq!(quota.used().bytes, 8, "an unfinished line is held back");
        assert!(out.write_all(b"2}\n").is_err());
        assert_eq!(out.inner.inner, b"{\"a\":1}\n");
        out.write_all(b"ok\n").unwrap();
        assert_eq!(out.inner.inner, b"{\"a\":1}\nok\n");
    }

    #[test]
    fn files_are_new_uniquely_named_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        let quota = limits(1000, 3, 1000, 2);
        let share = quota.session();
        // A fixed prefix: only the number makes the names unique.
        let name = |n: u64| format!("f-{n}.txt");
        let (a, _) = share.create(dir.path(), name).unwrap();
        let (b, _) = share.create(dir.path(), name).unwrap();
        assert_ne!(a, b);
        let e = share.create(dir.path(), name).unwrap_err();
        assert_eq!(
            quota_exceeded(&e),
            Some(QuotaExceeded::SessionFiles { limit: 2 })
        );
        let other = quota.session();
        let (c, _) = other.create(dir.path(), name).unwrap();
        let e = other.create(dir.path(), name).unwrap_err();
        assert_eq!(
            quota_exceeded(&e),
            Some(QuotaExceeded::ServerFiles { limit: 3 })
        );
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3);
        // An empty file is given back; a written one is kept.
        share.discard_empty(&dir.path().join(&a));
        std::fs::write(dir.path().join(&c), "x").unwrap();
        other.discard_empty(&dir.path().join(&c));
        assert_eq!(quota.used().files, 2);
        assert!(dir.path().join(&c).exists() && !dir.path().join(&a).exists());
    }

    #[test]
    fn a_name_taken_by_someone_else_is_skipped_never_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let share = DiskQuota::default().session();
        let next = NEXT_FILE_NUMBER.load(Relaxed);
        // Another process's files under the next numbers this one will use.
        for n in next..next + 5 {
            std::fs::write(dir.path().join(format!("x-{n}")), "theirs").unwrap();
        }
        let (name, mut out) = share.create(dir.path(), |n| format!("x-{n}")).unwrap();
        out.write_all(b"mine").unwrap();
        out.flush().unwrap();
        let n: u64 = name.trim_start_matches("x-").parse().unwrap();
        assert!(n >= next + 5, "{name}");
        for n in next..next + 5 {
            let text = std::fs::read_to_string(dir.path().join(format!("x-{n}"))).unwrap();
            assert_eq!(text, "theirs");
        }
        assert_eq!(
            std::fs::read_to_string(dir.path().join(&name)).unwrap(),
            "mine"
        );
    }
}
