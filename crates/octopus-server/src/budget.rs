//! Memory budgets: what a session may hold and what the whole server may hold.
//!
//! Every allocation a client can cause in quantity is estimated before it is made (an
//! environment or a batch from [`octopus_sim::EnvCost`], the reply and request buffers it
//! implies) and *reserved* against two limits: the session's share
//! ([`Config::max_session_memory`](crate::Config)) and the server's total
//! ([`Config::max_memory`](crate::Config)). A reservation that does not fit is refused with
//! `over_budget`, naming the estimate and the limit, and nothing is allocated. A
//! [`Reservation`] lives as long as what it pays for and gives the bytes back when dropped, so
//! a closed session's memory returns to the pool at once.
//!
//! Each connection also holds a small *base* reservation for its buffers, taken when it is
//! accepted and counted against the server only: the server refuses connections it could not
//! serve rather than letting one session's environment crowd out another's buffers.

use crate::error::{ErrorCode, ProtoError};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Fraction of the machine's memory the server budgets by default (see
/// [`default_max_memory`]): half, leaving the rest to the system, other processes and the
/// allocator's own overhead.
pub const DEFAULT_MEMORY_FRACTION: f64 = 0.5;

/// Fallback budget when the machine's memory cannot be read: 4 GiB.
pub const FALLBACK_MAX_MEMORY: u64 = 4 << 30;

/// The default server-wide memory budget: [`DEFAULT_MEMORY_FRACTION`] of the memory this
/// process may use, which is the smaller of the machine's (`MemTotal` in `/proc/meminfo`) and
/// the cgroup limit it runs under (`memory.max`, cgroup v2), or [`FALLBACK_MAX_MEMORY`] where
/// neither can be read.
pub fn default_max_memory() -> u64 {
    let total = machine_memory();
    let cgroup = cgroup_memory_limit();
    let available = match (total, cgroup) {
        (Some(t), Some(c)) => t.min(c),
        (Some(t), None) => t,
        (None, Some(c)) => c,
        (None, None) => return FALLBACK_MAX_MEMORY,
    };
    (available as f64 * DEFAULT_MEMORY_FRACTION) as u64
}

/// The default per-session budget: a quarter of the server's, so that no single client can
/// hold more than that while others want memory too.
pub fn default_max_session_memory(max_memory: u64) -> u64 {
    max_memory / 4
}

fn machine_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

fn cgroup_memory_limit() -> Option<u64> {
    let text = std::fs::read_to_string("/sys/fs/cgroup/memory.max").ok()?;
    text.trim().parse().ok()
}

/// Writes a byte count for people: `1.5 GiB`, `12.0 MiB`, `800 B`.
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let mut value = bytes as f64 / 1024.0;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    format!("{value:.1} {}", UNITS[unit])
}

/// The server-wide memory budget.
#[derive(Debug)]
pub struct MemoryBudget {
    limit: u64,
    session_limit: u64,
    used: AtomicU64,
}

impl MemoryBudget {
    /// A budget of `limit` bytes in all, at most `session_limit` per session.
    pub fn new(limit: u64, session_limit: u64) -> Arc<MemoryBudget> {
        Arc::new(MemoryBudget {
            limit,
            session_limit,
            used: AtomicU64::new(0),
        })
    }

    /// The server-wide limit in bytes.
    pub fn limit(&self) -> u64 {
        self.limit
    }

    /// The per-session limit in bytes.
    pub fn session_limit(&self) -> u64 {
        self.session_limit
    }

    /// Bytes reserved now, over all sessions.
    pub fn used(&self) -> u64 {
        self.used.load(Ordering::Relaxed)
    }

    /// Takes `bytes` from the server's budget if they fit.
    fn take(&self, bytes: u64) -> bool {
        self.used
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |used| {
                used.checked_add(bytes).filter(|&total| total <= self.limit)
            })
            .is_ok()
    }

    fn give_back(&self, bytes: u64) {
        self.used.fetch_sub(bytes, Ordering::AcqRel);
    }

    /// A connection's account: `buffers` bytes taken from the server's budget for its
    /// buffers, and an `allowance` it may reserve from without drawing on the shared pool;
    /// `None` when the server cannot afford another connection.
    pub fn open_account(self: &Arc<Self>, buffers: u64, allowance: u64) -> Option<Arc<Account>> {
        if !self.take(buffers + allowance) {
            return None;
        }
        Some(Arc::new(Account {
            budget: self.clone(),
            base: buffers,
            allowance,
            used: Mutex::new(0),
        }))
    }
}

/// One connection's share of the memory budget.
///
/// The server's budget is charged `base + max(used, allowance)`: the allowance is always
/// held, and reservations beyond it come from the shared pool.
#[derive(Debug)]
pub struct Account {
    budget: Arc<MemoryBudget>,
    base: u64,
    allowance: u64,
    used: Mutex<u64>,
}

impl Account {
    /// Bytes this session has reserved for its environments.
    pub fn used(&self) -> u64 {
        *self.lock()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, u64> {
        self.used.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Reserves `bytes` for `what` (e.g. "a batch of 64 arm-100 environments"), or refuses
    /// with `over_budget` naming the estimate and the limit that it does not fit.
    pub fn reserve(self: &Arc<Self>, bytes: u64, what: &str) -> Result<Reservation, ProtoError> {
        let session_limit = self.budget.session_limit.max(self.allowance);
        let mut used = self.lock();
        let total = used.saturating_add(bytes);
        if total > session_limit {
            return Err(ProtoError::new(
                ErrorCode::OverBudget,
                format!(
                    "{what} needs an estimated {} and this session may hold at most {} \
                     (it holds {} now): ask for less",
                    human_bytes(bytes),
                    human_bytes(session_limit),
                    human_bytes(*used),
                ),
            ));
        }
        let delta = total.max(self.allowance) - (*used).max(self.allowance);
        if !self.budget.take(delta) {
            return Err(ProtoError::new(
                ErrorCode::OverBudget,
                format!(
                    "{what} needs an estimated {} and the server's memory budget of {} has \
                     only {} left: try again later or ask for less",
                    human_bytes(bytes),
                    human_bytes(self.budget.limit),
                    human_bytes(self.budget.limit.saturating_sub(self.budget.used())),
                ),
            ));
        }
        *used = total;
        Ok(Reservation {
            account: self.clone(),
            bytes,
        })
    }

    fn release(&self, bytes: u64) {
        let mut used = self.lock();
        let after = used.saturating_sub(bytes);
        let delta = (*used).max(self.allowance) - after.max(self.allowance);
        *used = after;
        self.budget.give_back(delta);
    }
}

impl Drop for Account {
    fn drop(&mut self) {
        let used = *self.lock();
        self.budget.give_back(self.base + used.max(self.allowance));
    }
}

/// Reserved bytes, given back when dropped.
#[derive(Debug)]
pub struct Reservation {
    account: Arc<Account>,
    bytes: u64,
}

impl Reservation {
    /// The reserved bytes.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        self.account.release(self.bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reservations_are_bounded_and_given_back() {
        let budget = MemoryBudget::new(1000, 600);
        let a = budget.open_account(100, 0).unwrap();
        let b = budget.open_account(100, 0).unwrap();
        assert_eq!(budget.used(), 200);
        let ra = a.reserve(500, "x").unwrap();
        // Over the session's share.
        let e = a.reserve(200, "a big thing").unwrap_err();
        assert_eq!(e.code, ErrorCode::OverBudget);
        assert!(
            e.message.contains("a big thing needs an estimated 200 B"),
            "{}",
            e.message
        );
        assert!(e.message.contains("at most 600 B"), "{}", e.message);
        // Over the server's total (200 base + 500 + 400 > 1000).
        let e = b.reserve(400, "y").unwrap_err();
        assert!(
            e.message.contains("server's memory budget"),
            "{}",
            e.message
        );
        assert_eq!(b.used(), 0, "a refusal reserves nothing");
        drop(ra);
        assert_eq!(a.used(), 0);
        let _rb = b.reserve(400, "y").unwrap();
        drop(a);
        assert_eq!(
            budget.used(),
            100 + 400,
            "the base of a closed account is back"
        );
    }

    #[test]
    fn the_allowance_is_held_and_used_first() {
        let budget = MemoryBudget::new(1000, 500);
        let a = budget.open_account(10, 100).unwrap();
        assert_eq!(budget.used(), 110);
        let small = a.reserve(80, "small").unwrap();
        assert_eq!(budget.used(), 110, "within the allowance");
        let more = a.reserve(70, "more").unwrap();
        assert_eq!(budget.used(), 160, "50 beyond the allowance");
        drop(small);
        assert_eq!(budget.used(), 110, "back within the allowance");
        drop(more);
        assert_eq!(budget.used(), 110);
        drop(a);
        assert_eq!(budget.used(), 0);
        // Others cannot take a session's allowance: with 900 held, a small env still fits.
        let big = budget.open_account(0, 0).unwrap();
        let c = budget.open_account(0, 100).unwrap();
        let _hog = big.reserve(500, "hog");
        let _hog2 = budget.open_account(0, 0).unwrap().reserve(400, "hog");
        assert!(c.reserve(100, "food").is_ok());
    }

    #[test]
    fn a_full_server_refuses_connections() {
        let budget = MemoryBudget::new(250, 100);
        let _a = budget.open_account(100, 0).unwrap();
        let _b = budget.open_account(100, 0).unwrap();
        assert!(budget.open_account(100, 0).is_none());
    }

    #[test]
    fn byte_counts_read_well() {
        assert_eq!(human_bytes(800), "800 B");
        assert_eq!(human_bytes(1536), "1.5 KiB");
        assert_eq!(human_bytes(3 << 30), "3.0 GiB");
    }

    #[test]
    fn the_default_is_a_fraction_of_the_machine() {
        let m = default_max_memory();
        assert!(m >= 64 << 20, "{m}");
        if let Some(total) = machine_memory() {
            assert!(m <= total);
        }
    }
}
