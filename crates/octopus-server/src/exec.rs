//! The executor: where every session's simulation work runs, fairly and in bounded slices.
//!
//! Simulation work is CPU-bound, so it must not run unbounded on the async reactor, and one
//! client's huge request must not delay another's small one. The executor has a fixed number
//! of *CPU slots* (`Config::sim_threads`, one per core by default) and as many worker threads.
//! Work comes as [`Work`] items that do a *slice* at a time (at most about [`SLICE`] of
//! compute, then they return and can be resumed), so a worker is never held for long.
//!
//! Which slice runs next is decided by *least attained service*: each session has a
//! [`SessionClock`] that counts the CPU time its work has used, and the ready slice of the
//! session that has used the least goes first (the idea of Linux's CFS). A session that was
//! idle re-enters no further back than [`SLEEPER_CREDIT`] behind the others, so a client that
//! steps once in a while is served next, within one slice of whatever runs, while clients
//! that keep the workers busy share what is left evenly.
//!
//! A cheap request does not pay for a hand-off between threads: when a CPU slot is free and
//! nobody who has used less is waiting, [`Executor::run`] runs the first slice right on the
//! calling task (the connection's), which is how a single-environment step is usually served.
//!
//! Cancelling is dropping: when the future of [`Executor::run`] is dropped (the client went
//! away, the server is stopping) the work is marked cancelled and a worker drops it before its
//! next slice, so the memory it holds is freed within one slice.
//!
//! CPU time is measured per thread (`CLOCK_THREAD_CPUTIME_ID`), so accounting and the budgets
//! built on it do not move when other processes load the machine.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

/// The longest a slice of work should compute before it returns to the scheduler. Work
/// checks the clock between its units (an environment's step, or an integrator step of a big
/// one), so a slice ends at most one unit after this.
pub const SLICE: Duration = Duration::from_micros(500);

/// How far behind the busiest sessions a session that was idle may re-enter the queue: it
/// goes before them, but cannot bank idle time to monopolise the workers later.
pub const SLEEPER_CREDIT: Duration = Duration::from_millis(2);

/// A unit of simulation work that runs in slices.
pub trait Work: Send + 'static {
    /// What the work produces.
    type Output: Send + 'static;

    /// Does the next slice, stopping at the first unit boundary after `until`. Returns the
    /// output once the work is complete, `None` while more is left.
    fn slice(&mut self, until: Instant) -> Option<Self::Output>;
}

/// A closure run in one slice: for work that is short by construction (or cannot be divided).
pub struct Once<F>(Option<F>);

impl<F> Once<F> {
    /// Wraps `f`.
    pub fn new(f: F) -> Self {
        Once(Some(f))
    }
}

impl<F, T> Work for Once<F>
where
    F: FnOnce() -> T + Send + 'static,
    T: Send + 'static,
{
    type Output = T;

    fn slice(&mut self, _until: Instant) -> Option<T> {
        self.0.take().map(|f| f())
    }
}

/// The CPU time a session's work has used, in nanoseconds: its place in the queue.
#[derive(Debug, Default)]
pub struct SessionClock {
    used_ns: AtomicU64,
}

impl SessionClock {
    /// A clock at zero.
    pub fn new() -> Arc<SessionClock> {
        Arc::new(SessionClock::default())
    }

    /// CPU nanoseconds used so far (after placement, see [`SLEEPER_CREDIT`]).
    pub fn used_ns(&self) -> u64 {
        self.used_ns.load(Ordering::Relaxed)
    }

    fn charge(&self, ns: u64) {
        self.used_ns.fetch_add(ns, Ordering::Relaxed);
    }

    /// Moves an idle session's clock up to `floor` (never back).
    fn place(&self, floor: u64) -> u64 {
        let prev = self.used_ns.fetch_max(floor, Ordering::Relaxed);
        prev.max(floor)
    }
}

/// Work whose units are estimated to take at most this long may run its first slice on the
/// connection's task (see [`Executor::run_with`]).
pub const INLINE_UNIT: Duration = Duration::from_micros(250);

/// The CPU time one request has used, over all the slices and threads that worked on it,
/// against the limit it may use (`Config::max_step_time`).
#[derive(Debug, Clone)]
pub struct CpuBudget {
    limit_ns: u64,
    used_ns: Arc<AtomicU64>,
}

impl CpuBudget {
    /// A budget of `limit`.
    pub fn new(limit: Duration) -> CpuBudget {
        CpuBudget {
            limit_ns: u64::try_from(limit.as_nanos()).unwrap_or(u64::MAX),
            used_ns: Arc::default(),
        }
    }

    /// Runs `f`, adds the CPU time it took, and says whether the budget is now spent.
    pub fn meter<T>(&self, f: impl FnOnce() -> T) -> (T, bool) {
        let start = thread_cpu_ns();
        let out = f();
        let used = thread_cpu_ns().saturating_sub(start);
        let total = self.used_ns.fetch_add(used, Ordering::Relaxed) + used;
        (out, total > self.limit_ns)
    }

    /// Whether the budget is spent (by any part of the request).
    pub fn spent(&self) -> bool {
        self.used_ns.load(Ordering::Relaxed) > self.limit_ns
    }

    /// CPU time used so far.
    pub fn used(&self) -> Duration {
        Duration::from_nanos(self.used_ns.load(Ordering::Relaxed))
    }

    /// The limit.
    pub fn limit(&self) -> Duration {
        Duration::from_nanos(self.limit_ns)
    }
}

/// Why [`Executor::run`] returned no output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ExecError {
    /// The executor is shutting down (or a worker failed) and dropped the work.
    #[error("the simulation workers have stopped")]
    Stopped,
}

/// A piece of work in the queue, type-erased.
trait Task: Send {
    /// Runs a slice; true when finished (or abandoned).
    fn run(&mut self, until: Instant) -> bool;
}

struct Job<W: Work> {
    work: W,
    reply: Option<oneshot::Sender<W::Output>>,
}

impl<W: Work> Task for Job<W> {
    fn run(&mut self, until: Instant) -> bool {
        match self.work.slice(until) {
            Some(out) => {
                if let Some(tx) = self.reply.take() {
                    // The receiver is gone only when the caller gave up; nothing to do.
                    let _ = tx.send(out);
                }
                true
            }
            None => false,
        }
    }
}

struct Queued {
    key: u64,
    seq: u64,
    clock: Arc<SessionClock>,
    cancelled: Arc<AtomicBool>,
    task: Box<dyn Task>,
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        (self.key, self.seq) == (other.key, other.seq)
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.key, self.seq).cmp(&(other.key, other.seq))
    }
}

#[derive(Default)]
struct State {
    free_slots: usize,
    /// Inline slices a session that is behind may still run while every CPU slot is busy
    /// (see [`Executor::try_inline`]).
    free_behind: usize,
    ready: BinaryHeap<Reverse<Queued>>,
    /// The largest key dispatched so far: the queue's "now" in CPU time.
    virtual_now: u64,
    seq: u64,
    stopping: bool,
}

struct Shared {
    state: Mutex<State>,
    wake: Condvar,
    slots: usize,
    /// Slices run and CPU nanoseconds used, for `stats`.
    slices: AtomicU64,
    busy_ns: AtomicU64,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock cannot leave the queue half-updated (every update
        // is a single push, pop or counter change), so a poisoned lock is still usable.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The worker threads and the fair queue in front of them. Cloning gives another handle.
#[derive(Clone)]
pub struct Executor {
    shared: Arc<Shared>,
}

impl std::fmt::Debug for Executor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Executor")
            .field("slots", &self.shared.slots)
            .finish_non_exhaustive()
    }
}

/// Returns the CPU slot taken for inline work (and wakes a worker if work is waiting).
/// An inline slice's hold on a CPU slot (`behind: false`) or on the allowance of sessions
/// that are behind (`behind: true`); given back on drop.
struct SlotGuard<'a> {
    shared: &'a Shared,
    behind: bool,
}

impl Drop for SlotGuard<'_> {
    fn drop(&mut self) {
        let mut state = self.shared.lock();
        if self.behind {
            state.free_behind += 1;
        } else {
            state.free_slots += 1;
            if !state.ready.is_empty() {
                self.shared.wake.notify_one();
            }
        }
    }
}

/// Marks the work cancelled when the caller's future is dropped before it completed.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl Executor {
    /// Starts `threads` workers (at least one) sharing as many CPU slots.
    pub fn start(threads: usize) -> std::io::Result<Executor> {
        let threads = threads.max(1);
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                free_slots: threads,
                free_behind: threads,
                ..State::default()
            }),
            wake: Condvar::new(),
            slots: threads,
            slices: AtomicU64::new(0),
            busy_ns: AtomicU64::new(0),
        });
        for i in 0..threads {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name(format!("octopus-sim-{i}"))
                .spawn(move || worker(&shared))?;
        }
        Ok(Executor { shared })
    }

    /// CPU slots (= worker threads).
    pub fn slots(&self) -> usize {
        self.shared.slots
    }

    /// Slices run so far and the CPU time they used (for tests and diagnostics).
    pub fn stats(&self) -> (u64, Duration) {
        (
            self.shared.slices.load(Ordering::Relaxed),
            Duration::from_nanos(self.shared.busy_ns.load(Ordering::Relaxed)),
        )
    }

    /// Stops the workers once the queue is empty of runnable work; queued work is dropped.
    pub fn stop(&self) {
        let mut state = self.shared.lock();
        state.stopping = true;
        state.ready.clear();
        self.shared.wake.notify_all();
    }

    /// Runs `work` for the session of `clock` and returns its output.
    ///
    /// The first slice runs on the calling thread when a CPU slot is free and no session
    /// that has used less CPU is waiting; the rest (or all of it) runs on the workers in
    /// fair order. Dropping the returned future cancels the work.
    pub async fn run<W: Work>(
        &self,
        clock: &Arc<SessionClock>,
        work: W,
    ) -> Result<W::Output, ExecError> {
        self.run_with(clock, work, true).await
    }

    /// [`Executor::run`], with the first slice on the calling thread only if `inline` (give
    /// false for work whose first unit may take long, so it never stalls the reactor).
    pub async fn run_with<W: Work>(
        &self,
        clock: &Arc<SessionClock>,
        mut work: W,
        inline: bool,
    ) -> Result<W::Output, ExecError> {
        let key = self.place(clock);
        let slot = if inline { self.try_inline(key) } else { None };
        if let Some(slot) = slot {
            let out = self.run_slice(clock, || work.slice(Instant::now() + SLICE));
            drop(slot);
            if let Some(out) = out {
                return Ok(out);
            }
            // NOTE: yield before queueing the rest, so a long pipeline of inline work on one
            // connection cannot keep the reactor thread from its other tasks.
            tokio::task::consume_budget().await;
        }
        let (tx, rx) = oneshot::channel();
        let cancelled = Arc::new(AtomicBool::new(false));
        let _guard = CancelOnDrop(cancelled.clone());
        self.enqueue(
            clock.clone(),
            cancelled,
            Box::new(Job {
                work,
                reply: Some(tx),
            }),
        );
        rx.await.map_err(|_| ExecError::Stopped)
    }

    /// Places an idle session's clock no further back than [`SLEEPER_CREDIT`] behind the
    /// queue, and returns its key.
    fn place(&self, clock: &SessionClock) -> u64 {
        let now = self.shared.lock().virtual_now;
        // NOTE: a session's first work enters at the queue's now, without the credit. The
        // credit is for sessions that were served and went idle; a client that reconnects
        // for every request (to leave mid-step, say) would otherwise get it each time and
        // keep its heavy first units ahead of the clients that stay.
        let floor = if clock.used_ns() == 0 {
            now
        } else {
            now.saturating_sub(SLEEPER_CREDIT.as_nanos() as u64)
        };
        clock.place(floor)
    }

    /// A slot for a first slice on the caller's thread, if this session is first in line.
    ///
    /// With every CPU slot busy, a session that is *behind* (it has used less than the work
    /// now running, which is what a client that steps now and then is) may still run its
    /// first slice here, up to one such slice per CPU slot at a time. Least attained service
    /// would pick it next anyway; running it at once saves the wait for a running slice to
    /// end and two thread hand-offs, which under load were most of a light step's latency.
    /// The cost is bounded: the machine briefly runs up to twice `--sim-threads` slices,
    /// each at most about [`SLICE`] of work whose units are at most [`INLINE_UNIT`].
    fn try_inline(&self, key: u64) -> Option<SlotGuard<'_>> {
        let mut state = self.shared.lock();
        let first_in_line = state.ready.peek().is_none_or(|Reverse(q)| q.key >= key);
        if !first_in_line || state.stopping {
            return None;
        }
        let behind = if state.free_slots > 0 {
            state.free_slots -= 1;
            false
        } else if key < state.virtual_now && state.free_behind > 0 {
            state.free_behind -= 1;
            true
        } else {
            return None;
        };
        state.virtual_now = state.virtual_now.max(key);
        Some(SlotGuard {
            shared: &self.shared,
            behind,
        })
    }

    fn enqueue(&self, clock: Arc<SessionClock>, cancelled: Arc<AtomicBool>, task: Box<dyn Task>) {
        let mut state = self.shared.lock();
        push(&mut state, clock, cancelled, task);
        self.shared.wake.notify_one();
    }

    /// Runs `f` and charges its CPU time to `clock`.
    fn run_slice<T>(&self, clock: &SessionClock, f: impl FnOnce() -> T) -> T {
        let start = thread_cpu_ns();
        let out = f();
        let used = thread_cpu_ns().saturating_sub(start);
        clock.charge(used);
        self.shared.slices.fetch_add(1, Ordering::Relaxed);
        self.shared.busy_ns.fetch_add(used, Ordering::Relaxed);
        out
    }
}

fn push(
    state: &mut State,
    clock: Arc<SessionClock>,
    cancelled: Arc<AtomicBool>,
    task: Box<dyn Task>,
) {
    state.seq += 1;
    let queued = Queued {
        key: clock.used_ns(),
        seq: state.seq,
        clock,
        cancelled,
        task,
    };
    state.ready.push(Reverse(queued));
}

fn worker(shared: &Shared) {
    loop {
        let mut queued = {
            let mut state = shared.lock();
            loop {
                if state.stopping {
                    return;
                }
                if state.free_slots > 0 {
                    if let Some(Reverse(q)) = state.ready.pop() {
                        state.free_slots -= 1;
                        state.virtual_now = state.virtual_now.max(q.key);
                        break q;
                    }
                }
                state = shared.wake.wait(state).unwrap_or_else(|p| p.into_inner());
            }
        };
        let finished = if queued.cancelled.load(Ordering::Relaxed) {
            true
        } else {
            let start = thread_cpu_ns();
            // A panic in the work is contained to it: the job is dropped (its caller sees
            // `Stopped`, or the work's own catch reports it) and the worker goes on.
            let done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                queued.task.run(Instant::now() + SLICE)
            }))
            .unwrap_or(true);
            let used = thread_cpu_ns().saturating_sub(start);
            queued.clock.charge(used);
            shared.slices.fetch_add(1, Ordering::Relaxed);
            shared.busy_ns.fetch_add(used, Ordering::Relaxed);
            done
        };
        let mut state = shared.lock();
        state.free_slots += 1;
        if !finished && !state.stopping {
            let Queued {
                clock,
                cancelled,
                task,
                ..
            } = queued;
            push(&mut state, clock, cancelled, task);
        } else {
            // Dropped outside the lock would be nicer for big environments, but the drop of
            // a finished job is cheap (its output has moved out); a cancelled one is freed
            // here, which is the point of cancelling.
            drop(state);
            drop(queued);
            state = shared.lock();
        }
        if !state.ready.is_empty() {
            shared.wake.notify_one();
        }
    }
}

/// CPU time of the calling thread, in nanoseconds (0 if the clock cannot be read).
pub fn thread_cpu_ns() -> u64 {
    use nix::time::{clock_gettime, ClockId};
    clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID).map_or(0, |ts| {
        (ts.tv_sec() as u64)
            .saturating_mul(1_000_000_000)
            .saturating_add(ts.tv_nsec() as u64)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Work that spins for `units` units of about 50 µs each, counting them in `log`.
    struct Spin {
        units: u32,
        done: u32,
        tag: usize,
        log: Arc<Mutex<Vec<usize>>>,
    }

    impl Work for Spin {
        type Output = usize;
        fn slice(&mut self, until: Instant) -> Option<usize> {
            loop {
                let t = Instant::now();
                while t.elapsed() < Duration::from_micros(50) {
                    std::hint::spin_loop();
                }
                self.done += 1;
                if self.done == self.units {
                    self.log.lock().unwrap().push(self.tag);
                    return Some(self.tag);
                }
                if Instant::now() >= until {
                    return None;
                }
            }
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn small_work_overtakes_big_work() {
        let exec = Executor::start(1).unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        let hog = SessionClock::new();
        let big = {
            let (exec, hog, log) = (exec.clone(), hog.clone(), log.clone());
            tokio::spawn(async move {
                let work = Spin {
                    units: 4000,
                    done: 0,
                    tag: 0,
                    log,
                };
                exec.run(&hog, work).await
            })
        };
        // Wait until the big work has used some CPU, then submit small work from another
        // session: it must finish before the big work does.
        while hog.used_ns() < 20_000_000 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let small = SessionClock::new();
        let work = Spin {
            units: 5,
            done: 0,
            tag: 1,
            log: log.clone(),
        };
        assert_eq!(exec.run(&small, work).await, Ok(1));
        assert_eq!(big.await.unwrap(), Ok(0));
        assert_eq!(*log.lock().unwrap(), vec![1, 0]);
        exec.stop();
    }

    /// Work done in one short slice that says which thread ran it.
    struct WhereAmI;

    impl Work for WhereAmI {
        type Output = String;
        fn slice(&mut self, _until: Instant) -> Option<String> {
            Some(std::thread::current().name().unwrap_or("").to_string())
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_session_that_is_behind_runs_its_first_slice_while_every_slot_is_busy() {
        let exec = Executor::start(1).unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        // A light session that was served once and went idle.
        let light = SessionClock::new();
        let spin = Spin {
            units: 2,
            done: 0,
            tag: 9,
            log: Arc::default(),
        };
        assert_eq!(exec.run(&light, spin).await, Ok(9));
        let hog = SessionClock::new();
        let big = {
            let (exec, hog, log) = (exec.clone(), hog.clone(), log.clone());
            tokio::spawn(async move {
                let work = Spin {
                    units: 4000,
                    done: 0,
                    tag: 0,
                    log,
                };
                exec.run(&hog, work).await
            })
        };
        while hog.used_ns() < 20_000_000 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        // The only CPU slot is the hog's, yet the light session's slice runs on this task,
        // not on the worker after the hog's slice.
        let thread = exec.run(&light, WhereAmI).await.unwrap();
        assert!(!thread.starts_with("octopus-sim"), "ran on {thread}");
        assert!(log.lock().unwrap().is_empty(), "the hog was still running");
        // The hog finishes as usual.
        assert_eq!(big.await.unwrap(), Ok(0));
        exec.stop();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_new_session_gets_no_sleeper_credit() {
        let exec = Executor::start(1).unwrap();
        let old = SessionClock::new();
        let spin = |tag| Spin {
            units: 2,
            done: 0,
            tag,
            log: Arc::default(),
        };
        exec.run(&old, spin(1)).await.unwrap();
        let hog = SessionClock::new();
        let hog_spin = Spin {
            units: 400,
            done: 0,
            tag: 2,
            log: Arc::default(),
        };
        exec.run(&hog, hog_spin).await.unwrap();
        // After the hog, the queue's now is far ahead: a session that was served before
        // re-enters SLEEPER_CREDIT behind it, a new one at it.
        let credit = SLEEPER_CREDIT.as_nanos() as u64;
        let now = exec.shared.lock().virtual_now;
        assert!(now > 2 * credit, "the hog moved the queue's now ({now} ns)");
        assert_eq!(exec.place(&old), now - credit);
        assert_eq!(exec.place(&SessionClock::new()), now);
        exec.stop();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn dropping_the_future_cancels_the_work() {
        let exec = Executor::start(1).unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        let clock = SessionClock::new();
        let work = Spin {
            units: 1_000_000,
            done: 0,
            tag: 7,
            log: log.clone(),
        };
        let run = exec.run(&clock, work);
        // Give it a few slices, then give up on it.
        let _ = tokio::time::timeout(Duration::from_millis(50), run).await;
        let (slices_then, _) = exec.stats();
        // The worker stops within one slice: soon no more slices run.
        let mut last = slices_then;
        let mut stable = 0;
        while stable < 20 {
            tokio::time::sleep(Duration::from_millis(5)).await;
            let (now, _) = exec.stats();
            if now == last {
                stable += 1;
            } else {
                stable = 0;
                last = now;
            }
        }
        assert!(log.lock().unwrap().is_empty(), "the work never completed");
        // And the executor still serves others.
        let other = SessionClock::new();
        let work = Spin {
            units: 2,
            done: 0,
            tag: 8,
            log: log.clone(),
        };
        assert_eq!(exec.run(&other, work).await, Ok(8));
        exec.stop();
    }

    /// Work of `units` units that counts its progress where the others can see it.
    struct Counted {
        units: u32,
        me: usize,
        progress: Arc<Vec<AtomicU64>>,
        /// The others' progress when this one finished.
        seen: Arc<Mutex<Vec<Vec<u64>>>>,
    }

    impl Work for Counted {
        type Output = ();
        fn slice(&mut self, until: Instant) -> Option<()> {
            loop {
                let t = Instant::now();
                while t.elapsed() < Duration::from_micros(50) {
                    std::hint::spin_loop();
                }
                let done = self.progress[self.me].fetch_add(1, Ordering::SeqCst) + 1;
                if done == u64::from(self.units) {
                    let snapshot = self.progress.iter().map(|p| p.load(Ordering::SeqCst));
                    self.seen.lock().unwrap().push(snapshot.collect());
                    return Some(());
                }
                if Instant::now() >= until {
                    return None;
                }
            }
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn busy_sessions_share_evenly() {
        let exec = Executor::start(1).unwrap();
        let progress: Arc<Vec<AtomicU64>> = Arc::new((0..3).map(|_| AtomicU64::new(0)).collect());
        let seen = Arc::new(Mutex::new(Vec::new()));
        let runs: Vec<_> = (0..3)
            .map(|me| {
                let (exec, progress, seen) = (exec.clone(), progress.clone(), seen.clone());
                tokio::spawn(async move {
                    let clock = SessionClock::new();
                    let work = Counted {
                        units: 400,
                        me,
                        progress,
                        seen,
                    };
                    exec.run(&clock, work).await
                })
            })
            .collect();
        for r in runs {
            r.await.unwrap().unwrap();
        }
        // Served in turns, not one after another: when the first session finished, the
        // others had done at least half of their (equal) work.
        let first = seen.lock().unwrap()[0].clone();
        assert!(first.iter().all(|&p| p >= 200), "{first:?}");
        exec.stop();
    }
}
