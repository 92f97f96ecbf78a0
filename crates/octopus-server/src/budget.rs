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

use octopus_protocol::{ErrorCode, ProtoError};
use std::sync::{Arc, Mutex};

/// Fraction of the machine's memory the server budgets by default (see
/// [`default_max_memory`]): half, leaving the rest to the system, other processes and the
/// allocator's own overhead.
pub const DEFAULT_MEMORY_FRACTION: f64 = 0.5;

/// What the budget keeps for the server process itself, outside every reservation: its code,
/// the runtime and the workers' stacks and the allocator's metadata (an idle release server
/// holds 17–21 MiB), and the free pages the allocator keeps for reuse, which count in its
/// resident size (see [`process_reserve`]).
pub const PROCESS_BASE: u64 = 32 << 20;

/// The part of the budget kept for the process: [`PROCESS_BASE`] and a thirty-second of the
/// budget for the allocator's retained pages, at most a quarter of it.
///
/// NOTE: without it, reservations could fill the whole budget and the process's own memory
/// came on top: 8 clients holding the largest `arm-1000` batches a 1 GiB budget admits
/// (scripts/hostile.py `batch`) took the server to 1,004–1,025 MiB resident.
pub fn process_reserve(limit: u64) -> u64 {
    (PROCESS_BASE + limit / 32).min(limit / 4)
}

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
///
/// Besides the limit, the pool keeps room for the connections that are not open yet: every
/// one of the server's `slots` (`--max-connections`) must be able to open an account of
/// `slot_bytes` (its buffers and small-environment allowance) however much the open ones
/// hold, so clients that reserve all they may cannot turn a newcomer away with `busy` (up to
/// half the budget is kept so).
#[derive(Debug)]
pub struct MemoryBudget {
    limit: u64,
    /// Bytes of `limit` no reservation may take (the process's own, see [`process_reserve`]).
    process: u64,
    session_limit: u64,
    slots: u64,
    slot_bytes: u64,
    pool: Mutex<Pool>,
}

/// What is reserved now: bytes, and accounts open.
#[derive(Debug, Default)]
struct Pool {
    used: u64,
    open: u64,
}

impl MemoryBudget {
    /// A budget of `limit` bytes in all, `process` of which are kept for the process itself
    /// (see [`process_reserve`]), at most `session_limit` per session, that keeps
    /// `slot_bytes` for each of `slots` connections until they open.
    pub fn new(
        limit: u64,
        process: u64,
        session_limit: u64,
        slots: usize,
        slot_bytes: u64,
    ) -> Arc<MemoryBudget> {
        Arc::new(MemoryBudget {
            limit,
            process,
            session_limit,
            slots: slots as u64,
            slot_bytes,
            pool: Mutex::new(Pool::default()),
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
        self.lock().used
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Pool> {
        // Every update is a pair of additions done under the lock: a panic elsewhere
        // cannot leave it half-made.
        self.pool.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Bytes kept for connections that are not open yet.
    fn kept(&self, pool: &Pool) -> u64 {
        self.kept_for(self.slots.saturating_sub(pool.open))
    }

    /// Bytes kept for `slots` connections to come (at most half the budget, so that a server
    /// given less memory than all its connections would take still lets sessions use the
    /// other half) and for the process itself.
    fn kept_for(&self, slots: u64) -> u64 {
        slots
            .saturating_mul(self.slot_bytes)
            .min(self.limit / 2)
            .saturating_add(self.process)
    }

    /// Takes `bytes` from the shared pool (beyond an account's allowance) if they fit
    /// beside what is kept for connections not open yet.
    fn take(&self, bytes: u64) -> bool {
        let mut pool = self.lock();
        let kept = self.kept(&pool);
        match pool
            .used
            .checked_add(bytes)
            .and_then(|u| u.checked_add(kept))
        {
            Some(total) if total <= self.limit => {
                pool.used += bytes;
                true
            }
            _ => false,
        }
    }

    /// What the shared pool could still give, beside what is kept for newcomers.
    fn available(&self) -> u64 {
        let pool = self.lock();
        self.limit
            .saturating_sub(pool.used)
            .saturating_sub(self.kept(&pool))
    }

    fn give_back(&self, bytes: u64, closing: bool) {
        let mut pool = self.lock();
        pool.used = pool.used.saturating_sub(bytes);
        if closing {
            pool.open = pool.open.saturating_sub(1);
        }
    }

    /// A connection's account: `buffers` bytes taken from the server's budget for its
    /// buffers, and an `allowance` it may reserve from without drawing on the shared pool;
    /// `None` when the server cannot afford another connection.
    pub fn open_account(self: &Arc<Self>, buffers: u64, allowance: u64) -> Option<Arc<Account>> {
        {
            let mut pool = self.lock();
            let bytes = buffers.saturating_add(allowance);
            // A connection takes its own slot's share of what was kept; beyond the slots
            // (or with a bigger account) it needs room like any other reservation.
            let kept_after = self.kept_for(self.slots.saturating_sub(pool.open + 1));
            match pool
                .used
                .checked_add(bytes)
                .and_then(|u| u.checked_add(kept_after))
            {
                Some(total) if total <= self.limit => {
                    pool.used += bytes;
                    pool.open += 1;
                }
                _ => return None,
            }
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
                     only {} left for it (the rest is held by sessions or kept for \
                     connections to come): try again later or ask for less",
                    human_bytes(bytes),
                    human_bytes(self.budget.limit),
                    human_bytes(self.budget.available()),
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
        self.budget.give_back(delta, false);
    }
}

impl Drop for Account {
    fn drop(&mut self) {
        let used = *self.lock();
        self.budget
            .give_back(self.base + used.max(self.allowance), true);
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
        let budget = MemoryBudget::new(1000, 0, 600, 0, 0);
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
        let budget = MemoryBudget::new(1000, 0, 500, 0, 0);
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
    fn the_process_reserve_is_never_reserved() {
        let budget = MemoryBudget::new(1000, 100, 1000, 0, 0);
        let a = budget.open_account(0, 0).unwrap();
        let e = a.reserve(901, "a batch").unwrap_err();
        assert!(e.message.contains("only 900 B left"), "{}", e.message);
        let _held = a.reserve(900, "a batch").unwrap();
        assert!(budget.open_account(1, 0).is_none());
        // The default: the base and a thirty-second, at most a quarter.
        assert_eq!(process_reserve(1 << 30), (32 << 20) + (32 << 20));
        assert_eq!(process_reserve(64 << 20), 16 << 20);
    }

    #[test]
    fn a_full_server_refuses_connections() {
        let budget = MemoryBudget::new(250, 0, 100, 0, 0);
        let _a = budget.open_account(100, 0).unwrap();
        let _b = budget.open_account(100, 0).unwrap();
        assert!(budget.open_account(100, 0).is_none());
    }

    #[test]
    fn room_is_kept_for_connections_not_open_yet() {
        // Three connection slots of 110 bytes each (10 buffers, 100 allowance).
        let budget = MemoryBudget::new(1000, 0, 1000, 3, 110);
        let hog = budget.open_account(10, 100).unwrap();
        // 1000 - 110 (the hog's own) - 2 × 110 (kept for the two slots to come) = 670 more.
        let e = hog.reserve(100 + 671, "a hog's batch").unwrap_err();
        assert_eq!(e.code, ErrorCode::OverBudget);
        assert!(e.message.contains("only 670 B left"), "{}", e.message);
        let _held = hog.reserve(100 + 670, "a hog's batch").unwrap();
        assert_eq!(budget.available(), 0);
        // However much the hog holds, the other slots still open and get their allowance.
        let b = budget.open_account(10, 100).unwrap();
        let c = budget.open_account(10, 100).unwrap();
        assert!(b.reserve(100, "food").is_ok());
        assert!(c.reserve(100, "food").is_ok());
        // Beyond the slots, connections need room like anything else.
        assert!(budget.open_account(10, 100).is_none());
        drop(b);
        assert!(
            budget.open_account(10, 100).is_some(),
            "a closed connection's slot is kept again"
        );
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
