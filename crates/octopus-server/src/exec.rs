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
//! A light request (one that ends within about a slice, [`Units::Inline`]) runs there even
//! when every slot is busy, beside the queue, up to one per CPU slot at a time, so it never
//! waits for someone's heavy work (see [`Executor::try_inline`]).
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

    /// The request's CPU budget, if it has one: the executor charges it with the CPU time
    /// of every slice of this work, with the same clock reading that charges the session's
    /// clock, before the next slice runs; the work looks at it at the start of a slice.
    ///
    /// NOTE: one reading for both, not a meter of the work's own around its stepping: a
    /// `CLOCK_THREAD_CPUTIME_ID` read is a system call (about 0.8 µs on the 2-core guests,
    /// against 0.2 µs for the monotonic clock), and a light step paid four of them.
    fn budget(&self) -> Option<&CpuBudget> {
        None
    }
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

/// Above this many action values (a batch step's input) or observation values (its reply),
/// checking the actions, or gathering and encoding the observations, runs on the executor,
/// charged to the session, instead of on the connection's task. A 64-environment
/// `arm-1000` batch decodes and checks 192,000 action values and packs 512,000 observation
/// values (4 MB) per step: milliseconds each, which on the reactor thread every other
/// connection it serves would wait for. Below it (the Python vector env's batches of
/// `food`: a few thousand values, tens of microseconds) a hand-off to a worker would cost
/// more than the work. Applied by [`crate::session::SimHandle::with_values`].
pub const OFF_REACTOR_VALUES: usize = 16 * 1024;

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

/// Work whose units may take longer than this is *long* (see [`Units::Long`]).
pub const LONG_UNIT: Duration = Duration::from_millis(2);

/// How long one unit of a piece of work (the part it cannot be interrupted in) may take,
/// which decides where it may run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Units {
    /// At most [`INLINE_UNIT`]: the first slice may run on the caller's task, beside the
    /// queue if need be. Steps are classed with [`Units::of_request`] (Inline only if the
    /// whole step ends within about one slice); the session's one-slice closures (`reset`,
    /// `observe`, `get_state`) by the environment's unit, which they are about the size of.
    Inline,
    /// At most [`LONG_UNIT`]: on the workers.
    Worker,
    /// Longer (a big scene's `make`, parsing a big request line, a big arm's implicit
    /// step): on the workers, but never on all of them at once. With at least two CPU
    /// slots one is always free of long units, so work whose units are short waits at
    /// most about a slice whatever others ask for: an indivisible unit cannot be
    /// interrupted, so it must not be able to hold every slot.
    Long,
}

impl Units {
    /// The class of a request whose units are estimated at `unit_ns` and whose whole work
    /// at `total_ns`: [`Units::Inline`] only if it can also end within about one slice.
    ///
    /// Starting a request that needs many slices on the reactor gains it nothing (its end is
    /// decided by the slices that follow on the workers) and costs every connection the
    /// thread serves: with 8 clients each starting a heavy step on a new connection several
    /// times a second, the reactor threads ran those first slices back to back for up to
    /// 19 ms (perf, scripts/hostile.py `leaver`), and a light step waited behind them.
    pub fn of_request(unit_ns: f64, total_ns: f64) -> Units {
        match Units::of_unit_ns(unit_ns) {
            Units::Inline if total_ns > SLICE.as_nanos() as f64 => Units::Worker,
            units => units,
        }
    }

    /// The class of work whose units are estimated at `unit_ns`.
    pub fn of_unit_ns(unit_ns: f64) -> Units {
        if unit_ns <= INLINE_UNIT.as_nanos() as f64 {
            Units::Inline
        } else if unit_ns <= LONG_UNIT.as_nanos() as f64 {
            Units::Worker
        } else {
            Units::Long
        }
    }
}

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

    /// Adds `ns` nanoseconds of CPU time (the executor, after each slice of the work).
    fn charge(&self, ns: u64) {
        self.used_ns.fetch_add(ns, Ordering::Relaxed);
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

    /// The work's CPU budget ([`Work::budget`]).
    fn budget(&self) -> Option<&CpuBudget>;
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

    fn budget(&self) -> Option<&CpuBudget> {
        self.work.budget()
    }
}

struct Queued {
    key: u64,
    seq: u64,
    long: bool,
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
    /// Inline slices of light requests that may still run beside the queue while every CPU
    /// slot is busy (see [`Executor::try_inline`]).
    free_beside: usize,
    ready: BinaryHeap<Reverse<Queued>>,
    /// Work with [`Units::Long`], waiting for a slot it may take.
    ready_long: BinaryHeap<Reverse<Queued>>,
    /// Slots running long units now, and how many may ([`Units::Long`]).
    long_running: usize,
    long_cap: usize,
    /// The queue's "now" in CPU time: never less than a key dispatched or the least key
    /// waiting (see [`State::advance`]).
    virtual_now: u64,
    seq: u64,
    stopping: bool,
}

impl State {
    /// Moves the queue's now up to the least key waiting.
    ///
    /// New sessions enter at now. If now only followed the keys dispatched, a stream of new
    /// sessions with short requests (clients that connect, `make` and leave) would all enter
    /// at the same now, run, leave without moving it, and keep a waiting session that had
    /// used a little more CPU behind them for as long as the stream lasted (measured: one
    /// light step waited 6 s behind 8 such clients). A newcomer must never go ahead of work
    /// already waiting, so now is also at least the head of the queue.
    fn advance(&mut self) {
        if let Some(head) = self.least_waiting() {
            self.virtual_now = self.virtual_now.max(head);
        }
    }

    /// The least key waiting, in either queue.
    fn least_waiting(&self) -> Option<u64> {
        let short = self.ready.peek().map(|Reverse(q)| q.key);
        let long = self.ready_long.peek().map(|Reverse(q)| q.key);
        short.into_iter().chain(long).min()
    }

    /// The least key of the work waiting that a slot could take now (long units only while
    /// fewer than `long_cap` slots run them): what a free slot would run next.
    fn least_runnable(&self) -> Option<u64> {
        let short = self.ready.peek().map(|Reverse(q)| q.key);
        let long = self
            .ready_long
            .peek()
            .filter(|_| self.long_running < self.long_cap)
            .map(|Reverse(q)| q.key);
        short.into_iter().chain(long).min()
    }

    /// Whether any work waits.
    fn has_waiting(&self) -> bool {
        !self.ready.is_empty() || !self.ready_long.is_empty()
    }

    /// Takes the waiting work with the least key that a slot may run now: long units only
    /// while fewer than `long_cap` slots run them.
    fn pop_runnable(&mut self) -> Option<Queued> {
        let long_ok = self.long_running < self.long_cap;
        let short = self.ready.peek().map(|Reverse(q)| (q.key, q.seq));
        let long = self
            .ready_long
            .peek()
            .filter(|_| long_ok)
            .map(|Reverse(q)| (q.key, q.seq));
        let take_long = match (short, long) {
            (_, None) => false,
            (None, Some(_)) => true,
            (Some(s), Some(l)) => l < s,
        };
        let Reverse(q) = if take_long {
            self.ready_long.pop()?
        } else {
            self.ready.pop()?
        };
        if q.long {
            self.long_running += 1;
        }
        Some(q)
    }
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

    /// Charges a slice's CPU time (one reading, see [`Work::budget`]) to its session's
    /// clock and its request's budget, and counts it for `stats`.
    fn charge(&self, clock: &SessionClock, budget: Option<&CpuBudget>, used: u64) {
        clock.charge(used);
        if let Some(budget) = budget {
            budget.charge(used);
        }
        self.slices.fetch_add(1, Ordering::Relaxed);
        self.busy_ns.fetch_add(used, Ordering::Relaxed);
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
/// An inline slice's hold on a CPU slot (`beside: false`) or on the allowance of light
/// requests beside the queue (`beside: true`); given back on drop.
struct SlotGuard<'a> {
    shared: &'a Shared,
    beside: bool,
}

impl Drop for SlotGuard<'_> {
    fn drop(&mut self) {
        let mut state = self.shared.lock();
        if self.beside {
            state.free_beside += 1;
        } else {
            state.free_slots += 1;
            if state.has_waiting() {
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
    /// Whether no simulation work runs or waits: every CPU slot is free, nothing is queued
    /// and no light slice runs beside the queue (see [`crate::reply_spin`]).
    pub fn is_idle(&self) -> bool {
        let state = self.shared.lock();
        state.free_slots == self.shared.slots
            && state.free_beside == self.shared.slots
            && !state.has_waiting()
    }

    /// Starts `threads` workers (at least one) sharing as many CPU slots, at the default
    /// [`WorkerPriority`](crate::thread_priority::WorkerPriority).
    pub fn start(threads: usize) -> std::io::Result<Executor> {
        Executor::start_at(threads, crate::thread_priority::WorkerPriority::default())
    }

    /// Starts `threads` workers (at least one) sharing as many CPU slots, at `priority`.
    pub fn start_at(
        threads: usize,
        priority: crate::thread_priority::WorkerPriority,
    ) -> std::io::Result<Executor> {
        let threads = threads.max(1);
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                free_slots: threads,
                free_beside: threads,
                long_cap: threads.saturating_sub(1).max(1),
                ..State::default()
            }),
            wake: Condvar::new(),
            slots: threads,
            slices: AtomicU64::new(0),
            busy_ns: AtomicU64::new(0),
        });
        let cpus = crate::thread_priority::worker_cpus(threads);
        for i in 0..threads {
            let shared = shared.clone();
            let cpu = cpus.as_ref().map(|c| c[i]);
            std::thread::Builder::new()
                .name(format!("octopus-sim-{i}"))
                .spawn(move || {
                    if let Some(cpu) = cpu {
                        crate::thread_priority::pin_calling_thread(cpu);
                    }
                    crate::thread_priority::simulation_worker(priority);
                    worker(&shared)
                })?;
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
        state.ready_long.clear();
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
        self.run_with(clock, work, Units::Inline).await
    }

    /// [`Executor::run`] for work whose units are `units` long: the first slice on the
    /// calling thread only for [`Units::Inline`] (so a long unit never stalls the reactor),
    /// long units on at most all workers but one.
    pub async fn run_with<W: Work>(
        &self,
        clock: &Arc<SessionClock>,
        mut work: W,
        units: Units,
    ) -> Result<W::Output, ExecError> {
        let key = self.place(clock);
        let slot = if units == Units::Inline {
            self.try_inline(key)
        } else {
            None
        };
        // NOTE: light work whose first slice here was cut short is still light. Its slice
        // ends by the wall clock, so on a loaded machine a step of a small arm often needs a
        // second; queued at its session's own clock it waited behind every heavy session
        // until they had caught up with what it had attained beside the queue (measured: up
        // to 1.7 s for a 1 ms step, behind 8 clients stepping 1,000-compartment arms).
        let light = units == Units::Inline;
        if let Some(slot) = slot {
            let start = thread_cpu_ns();
            let out = work.slice(Instant::now() + SLICE);
            let used = thread_cpu_ns().saturating_sub(start);
            self.shared.charge(clock, work.budget(), used);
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
            units == Units::Long,
            light,
        );
        rx.await.map_err(|_| ExecError::Stopped)
    }

    /// Places an idle session's clock no further back than [`SLEEPER_CREDIT`] behind the
    /// queue, and returns its key.
    fn place(&self, clock: &SessionClock) -> u64 {
        let now = self.shared.lock().virtual_now;
        // NOTE: a session's first work enters a slice after the queue's now, without the
        // credit. The credit is for sessions that were served and went idle; a client that
        // reconnects for every request (to leave mid-step, say) would otherwise get it each
        // time and keep its heavy first units ahead of the clients that stay. The slice puts
        // it behind whoever waits at now, and makes a stream of newcomers move now on, so a
        // session that waits is reached (see `State::advance`).
        let floor = if clock.used_ns() == 0 {
            now.saturating_add(SLICE.as_nanos() as u64)
        } else {
            now.saturating_sub(SLEEPER_CREDIT.as_nanos() as u64)
        };
        clock.place(floor)
    }

    /// A slot for a first slice on the caller's thread: a free CPU slot if this session is
    /// first in line, or else, for light work, one of the allowances beside the queue.
    ///
    /// Light work ([`Units::Inline`]: a request that can end within about one slice, see
    /// [`Units::of_request`]) runs here at once while every CPU slot is busy, whoever waits,
    /// up to one such slice per CPU slot at a time. Queued, it would wait for a running slice
    /// to end, a worker to wake and the OS to run it beside someone's heavy work: under load
    /// that was most of a light step's latency, and the order least attained service gives
    /// did not save it. A client that reconnects for every heavy request enters as a new
    /// session, with no service attained; a client that steps a small arm all the time has
    /// attained more, so it queued behind the first slices of every newcomer (measured with
    /// 8 `leaver`s of scripts/hostile.py: an honest step's p99 went from 1 ms to 20 ms, and
    /// to 2.5–4 ms with light work beside the queue). The cost is bounded: the machine
    /// briefly runs up to twice `--sim-threads` slices, the extra ones light requests of at
    /// most about [`SLICE`]; heavy requests (and the rest of any request that did not end
    /// in its slice) are served in least-attained-service order on the workers.
    fn try_inline(&self, key: u64) -> Option<SlotGuard<'_>> {
        let mut state = self.shared.lock();
        if state.stopping {
            return None;
        }
        // NOTE: long work held back by `long_cap` does not count: it cannot take the free
        // slot, and a light step that queued behind it waited for a worker to wake (under
        // load, the OS's time slice of someone else's heavy work) for a slot that was free.
        let first_in_line = state.least_runnable().is_none_or(|least| least >= key);
        let beside = if state.free_slots > 0 && first_in_line {
            state.free_slots -= 1;
            // First in line: the queue's now moves to it, as it would for a worker's pick.
            state.virtual_now = state.virtual_now.max(key);
            false
        } else if state.free_beside > 0 {
            state.free_beside -= 1;
            // NOTE: not now. Work beside the queue runs out of the queue's order; its key
            // (a light session's clock, often far ahead of the heavy sessions') moving now
            // would place the queue's newcomers and light work behind every waiting slice.
            true
        } else {
            return None;
        };
        Some(SlotGuard {
            shared: &self.shared,
            beside,
        })
    }

    fn enqueue(
        &self,
        clock: Arc<SessionClock>,
        cancelled: Arc<AtomicBool>,
        task: Box<dyn Task>,
        long: bool,
        light: bool,
    ) {
        let mut state = self.shared.lock();
        // Light work that found no room beside the queue, or whose slice there was cut
        // short, enters at most a slice after the queue's now, as a newcomer would: what its session was served beside the queue is
        // charged to its clock, and a client that steps a small arm all the time would
        // otherwise be far ahead of now and wait behind every heavy session's slices until
        // they caught up (measured: 2 s, once, among 21,000 steps of 1 ms).
        let key = if light {
            clock
                .used_ns()
                .min(state.virtual_now.saturating_add(SLICE.as_nanos() as u64))
        } else {
            clock.used_ns()
        };
        push(&mut state, key, clock, cancelled, task, long);
        self.shared.wake.notify_one();
    }
}

fn push(
    state: &mut State,
    key: u64,
    clock: Arc<SessionClock>,
    cancelled: Arc<AtomicBool>,
    task: Box<dyn Task>,
    long: bool,
) {
    state.seq += 1;
    let queued = Queued {
        key,
        seq: state.seq,
        long,
        clock,
        cancelled,
        task,
    };
    if long {
        state.ready_long.push(Reverse(queued));
    } else {
        state.ready.push(Reverse(queued));
    }
    state.advance();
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
                    if let Some(q) = state.pop_runnable() {
                        state.free_slots -= 1;
                        state.virtual_now = state.virtual_now.max(q.key);
                        state.advance();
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
            shared.charge(&queued.clock, queued.task.budget(), used);
            done
        };
        let mut state = shared.lock();
        state.free_slots += 1;
        if queued.long {
            state.long_running -= 1;
        }
        if !finished && !state.stopping {
            let Queued {
                clock,
                cancelled,
                task,
                long,
                ..
            } = queued;
            push(&mut state, clock.used_ns(), clock, cancelled, task, long);
        } else {
            // Dropped outside the lock would be nicer for big environments, but the drop of
            // a finished job is cheap (its output has moved out); a cancelled one is freed
            // here, which is the point of cancelling.
            drop(state);
            drop(queued);
            state = shared.lock();
        }
        if state.has_waiting() {
            // NOTE: all, not one: a worker woken for long work it may not take would go
            // back to sleep and leave the short work that another could run waiting.
            shared.wake.notify_all();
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

    /// Work that burns CPU until it sees its budget spent at the start of a slice, and
    /// answers how many slices that took and how much CPU it was charged.
    struct UntilSpent {
        budget: CpuBudget,
        slices: u32,
    }

    impl Work for UntilSpent {
        type Output = (u32, Duration);
        fn slice(&mut self, until: Instant) -> Option<(u32, Duration)> {
            if self.budget.spent() {
                return Some((self.slices, self.budget.used()));
            }
            self.slices += 1;
            while Instant::now() < until {
                std::hint::spin_loop();
            }
            None
        }
        fn budget(&self) -> Option<&CpuBudget> {
            Some(&self.budget)
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn every_slice_is_charged_to_the_work_s_budget() {
        let exec = Executor::start(1).unwrap();
        let clock = SessionClock::new();
        let limit = Duration::from_millis(3);
        for units in [Units::Inline, Units::Worker] {
            let budget = CpuBudget::new(limit);
            let work = UntilSpent {
                budget: budget.clone(),
                slices: 0,
            };
            let before = clock.used_ns();
            // Without the charges the work would spin for ever: the test then times out.
            let (slices, used) =
                tokio::time::timeout(Duration::from_secs(120), exec.run_with(&clock, work, units))
                    .await
                    .expect("the budget was charged")
                    .unwrap();
            assert!(used > limit, "{units:?}: charged {used:?}");
            // The budget and the session's clock are charged with the same readings, the
            // clock with the final slice too.
            let charged = Duration::from_nanos(clock.used_ns() - before);
            assert!(
                charged >= used,
                "{units:?}: clock {charged:?}, budget {used:?}"
            );
            assert!(
                slices >= 2,
                "{units:?}: {slices} slices of at most SLICE each"
            );
        }
        exec.stop();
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
    async fn light_work_runs_beside_the_queue_while_every_slot_is_busy() {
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
        while hog.used_ns() < 20_000_000 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        // A session that has used far more CPU than the hog (least attained service would
        // put it after the hog's every slice), with light work, and a newcomer waiting in
        // the queue ahead of it.
        let light = SessionClock::new();
        light.charge(10_000_000_000);
        let newcomer = {
            let exec = exec.clone();
            tokio::spawn(async move {
                exec.run_with(&SessionClock::new(), WhereAmI, Units::Worker)
                    .await
            })
        };
        while exec.shared.lock().ready.is_empty() && !newcomer.is_finished() {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        // The only CPU slot is the hog's, yet the light session's slice runs on this task,
        // not on the worker after the hog's slice.
        let thread = exec.run(&light, WhereAmI).await.unwrap();
        assert!(!thread.starts_with("octopus-sim"), "ran on {thread}");
        assert!(log.lock().unwrap().is_empty(), "the hog was still running");
        // The queued work and the hog finish as usual, on the worker.
        let queued = newcomer.await.unwrap().unwrap();
        assert!(queued.starts_with("octopus-sim"), "ran on {queued}");
        assert_eq!(big.await.unwrap(), Ok(0));
        exec.stop();
    }

    /// Work that holds its slot until told to finish, whatever its slice's deadline.
    struct Held(std::sync::mpsc::Receiver<()>);

    impl Work for Held {
        type Output = ();
        fn slice(&mut self, _until: Instant) -> Option<()> {
            let _ = self.0.recv();
            Some(())
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn light_work_cut_short_beside_the_queue_queues_near_now() {
        let exec = Executor::start(1).unwrap();
        // The only slot is taken until the test lets go, so the queue holds still.
        let (release, held) = std::sync::mpsc::channel();
        let hog = {
            let exec = exec.clone();
            tokio::spawn(async move {
                exec.run_with(&SessionClock::new(), Held(held), Units::Worker)
                    .await
            })
        };
        while exec.shared.lock().free_slots > 0 {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        // A session 10 s of CPU ahead of everyone runs light work beside the queue whose
        // slice is cut short (a request estimated at one slice that the wall clock ended).
        let ten_s = 10_000_000_000;
        let light = SessionClock::new();
        light.charge(ten_s);
        let rest = {
            let (exec, light) = (exec.clone(), light.clone());
            tokio::spawn(async move {
                let work = Spin {
                    units: 40,
                    done: 0,
                    tag: 1,
                    log: Arc::default(),
                };
                exec.run(&light, work).await
            })
        };
        let (key, now) = loop {
            let queued = {
                let state = exec.shared.lock();
                state
                    .ready
                    .iter()
                    .find(|Reverse(q)| Arc::ptr_eq(&q.clock, &light))
                    .map(|Reverse(q)| (q.key, state.virtual_now))
            };
            if let Some(queued) = queued {
                break queued;
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
        };
        // Its rest waits a slice after the queue's now, not at its own clock (which put it
        // behind every slice the others needed to catch up with it), and running beside
        // the queue did not move the queue's now to its clock.
        assert!(light.used_ns() > ten_s);
        assert!(
            now < ten_s,
            "the queue's now moved to the light session's clock: {now}"
        );
        assert!(
            key <= now + SLICE.as_nanos() as u64,
            "queued at {key}, now {now}"
        );
        release.send(()).unwrap();
        assert_eq!(hog.await.unwrap(), Ok(()));
        assert_eq!(rest.await.unwrap(), Ok(1));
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
        // re-enters SLEEPER_CREDIT behind it, a new one a slice after it.
        let credit = SLEEPER_CREDIT.as_nanos() as u64;
        let now = exec.shared.lock().virtual_now;
        assert!(now > 2 * credit, "the hog moved the queue's now ({now} ns)");
        assert_eq!(exec.place(&old), now - credit);
        assert_eq!(
            exec.place(&SessionClock::new()),
            now + SLICE.as_nanos() as u64
        );
        exec.stop();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stream_of_new_sessions_does_not_starve_one_that_waits() {
        let exec = Executor::start(1).unwrap();
        let spin = |units, tag| Spin {
            units,
            done: 0,
            tag,
            log: Arc::default(),
        };
        // A session that has used more CPU than anyone else so far...
        let old = SessionClock::new();
        exec.run(&old, spin(40, 1)).await.unwrap();
        // ...waits with a request while new sessions keep arriving, each with a short one:
        // four clients that connect, ask, leave and come back, so some always wait.
        let stop = Arc::new(AtomicBool::new(false));
        let streams: Vec<_> = (0..4)
            .map(|_| {
                let (exec, stop) = (exec.clone(), stop.clone());
                tokio::spawn(async move {
                    while !stop.load(Ordering::Relaxed) {
                        let clock = SessionClock::new();
                        exec.run_with(&clock, spin(2, 3), Units::Worker)
                            .await
                            .unwrap();
                    }
                })
            })
            .collect();
        // Let the stream fill the queue, then ask (on the workers, as a heavy request would).
        while exec.stats().0 < 50 {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        let (slices_before, _) = exec.stats();
        let out = exec.run_with(&old, spin(4, 2), Units::Worker).await;
        let (slices_after, _) = exec.stats();
        stop.store(true, Ordering::Relaxed);
        for s in streams {
            s.await.unwrap();
        }
        assert_eq!(out, Ok(2));
        // Each newcomer enters a slice later than the one before, so the waiting session is
        // served after a few dozen of their slices, not after the stream ends (before the
        // fix: every slice of the test's run, thousands).
        let ran = slices_after - slices_before;
        assert!(
            ran < 200,
            "{ran} slices ran before the waiting session was served"
        );
        exec.stop();
    }

    /// Work of `units` units of `unit` each (spinning), that logs its tag when done.
    struct Units3 {
        unit: Duration,
        units: u32,
        tag: usize,
        log: Arc<Mutex<Vec<usize>>>,
    }

    impl Work for Units3 {
        type Output = ();
        fn slice(&mut self, until: Instant) -> Option<()> {
            loop {
                let t = Instant::now();
                while t.elapsed() < self.unit {
                    std::hint::spin_loop();
                }
                self.units -= 1;
                if self.units == 0 {
                    self.log.lock().unwrap().push(self.tag);
                    return Some(());
                }
                if Instant::now() >= until {
                    return None;
                }
            }
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn long_units_never_hold_every_worker() {
        let exec = Executor::start(2).unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        // Two sessions with long units (30 ms each, more than the test lasts, so the state
        // looked at below holds however slowly a loaded machine gets there)...
        let longs: Vec<_> = (0..2)
            .map(|tag| {
                let (exec, log) = (exec.clone(), log.clone());
                tokio::spawn(async move {
                    let work = Units3 {
                        unit: Duration::from_millis(30),
                        units: 10_000,
                        tag,
                        log,
                    };
                    exec.run_with(&SessionClock::new(), work, Units::Long).await
                })
            })
            .collect();
        loop {
            {
                let state = exec.shared.lock();
                assert!(state.long_running < 2, "every worker runs a long unit");
                if state.long_running == 1 && state.ready_long.len() == 1 {
                    break;
                }
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        // ...and short work from a session that has used far more CPU than both: least
        // attained service puts it last, yet the worker kept from long units takes it.
        let ahead = SessionClock::new();
        ahead.charge(10_000_000_000);
        let short = Units3 {
            unit: Duration::from_micros(50),
            units: 4,
            tag: 9,
            log: log.clone(),
        };
        exec.run_with(&ahead, short, Units::Worker).await.unwrap();
        assert_eq!(
            *log.lock().unwrap(),
            vec![9],
            "done while both long works still run"
        );
        // Dropping the long works cancels them.
        for l in longs {
            l.abort();
        }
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
