//! Waiting for a fast client's next request by polling its socket for a moment instead of
//! sleeping at once.
//!
//! A client that steps in a loop sends its next request a few tens of microseconds after it
//! read the reply. A runtime thread that went to sleep in `epoll_wait` meanwhile must be woken
//! for that request, and on a virtual machine whose idle vCPUs halt at once (this project's
//! 2-core guests: `guest_halt_poll_ns` is 0) that wake-up is an inter-processor interrupt and
//! a VM exit, most of a round trip (BENCHMARKS.md "One connection"). So after a reply the
//! connection polls its socket (`recv`, non-blocking) for up to [`SpinGate::window`] before
//! it waits the usual way, as the Python client does on its side for the reply.
//!
//! Spinning burns a CPU, so it is bounded four ways: only while the connection's session is
//! the server's only one; at most one connection spins at a time; only while the executor is
//! idle (no simulation work running or waiting, so the CPU would otherwise halt); and a
//! connection spins only while it is *hot*, i.e. its last request came within the window of
//! the reply before it. A client that takes longer (a learner updating its network, a loaded
//! machine) costs no spinning after the first miss; one that keeps the connection hot costs at
//! most the window per request, on one runtime thread.
//!
//! NOTE: only with one session, because on a 2-core machine the spinning thread takes a core
//! from whatever else wants one. Two honest clients in one asyncio process (the alone phase of
//! `scripts/load.py --mode hostile`) made 73,000–90,000 steps in 15 s with any connection
//! allowed to spin against 131,000–140,000 without spinning, p99 0.68–0.83 ms against 0.45 ms:
//! the spinner kept the CPU from the client that was to send the next request. One agent on
//! one connection is the case the spin is for, and there nobody else wants the core.

use crate::exec::Executor;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The default [`SpinGate::window`]: a little longer than a Python client's turnaround
/// between reading a reply and sending the next step (20–60 µs on the 2-core guests).
pub const DEFAULT_REPLY_SPIN: Duration = Duration::from_micros(100);

/// The longest window a configuration may ask for: past this a missed request costs more
/// CPU than the wake-up it would have saved.
pub const MAX_REPLY_SPIN: Duration = Duration::from_millis(1);

/// The server-wide permission to spin: with one session open, one connection at a time,
/// while the executor is idle.
#[derive(Debug)]
pub struct SpinGate {
    window: Duration,
    taken: AtomicBool,
    exec: Executor,
    /// Requests that arrived while their connection spun.
    caught: AtomicU64,
    /// Sessions open now ([`SpinGate::join`]).
    sessions: AtomicUsize,
}

/// A session's place in the count of open sessions; it leaves the count when dropped.
#[derive(Debug)]
pub struct SpinMember(Arc<SpinGate>);

impl Drop for SpinMember {
    fn drop(&mut self) {
        self.0.sessions.fetch_sub(1, Ordering::AcqRel);
    }
}

/// A connection's turn to spin; the next connection may spin once it is dropped.
#[derive(Debug)]
pub struct SpinTurn<'a>(&'a SpinGate);

impl Drop for SpinTurn<'_> {
    fn drop(&mut self) {
        self.0.taken.store(false, Ordering::Release);
    }
}

impl SpinGate {
    /// A gate for connections whose simulation work runs on `exec`; a zero `window` never
    /// lets anyone spin.
    pub fn new(window: Duration, exec: Executor) -> SpinGate {
        SpinGate {
            window,
            taken: AtomicBool::new(false),
            exec,
            caught: AtomicU64::new(0),
            sessions: AtomicUsize::new(0),
        }
    }

    /// How long after a reply a hot connection polls for the next request.
    pub fn window(&self) -> Duration {
        self.window
    }

    /// How many requests arrived while their connection spun (each one a wake-up saved).
    pub fn caught(&self) -> u64 {
        self.caught.load(Ordering::Relaxed)
    }

    /// Counts a request that arrived during a spin.
    pub fn note_caught(&self) {
        self.caught.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts a session as open for as long as the returned member lives.
    pub fn join(self: &Arc<Self>) -> SpinMember {
        self.sessions.fetch_add(1, Ordering::AcqRel);
        SpinMember(self.clone())
    }

    /// The turn to spin, if at most one session is open, nobody else spins and the
    /// executor is idle.
    pub fn enter(&self) -> Option<SpinTurn<'_>> {
        if self.window.is_zero() || self.sessions.load(Ordering::Acquire) > 1 {
            return None;
        }
        self.taken
            .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
            .ok()?;
        let turn = SpinTurn(self);
        self.exec.is_idle().then_some(turn)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nobody_spins_while_a_second_session_is_open() {
        let exec = Executor::start(1).unwrap();
        let gate = Arc::new(SpinGate::new(DEFAULT_REPLY_SPIN, exec.clone()));
        let first = gate.join();
        assert!(gate.enter().is_some(), "one session may spin");
        let second = gate.join();
        assert!(
            gate.enter().is_none(),
            "two sessions: the core may be wanted"
        );
        drop(first);
        assert!(gate.enter().is_some(), "one again once the other has gone");
        drop(second);
        exec.stop();
    }

    #[test]
    fn one_connection_spins_at_a_time_and_none_with_a_zero_window() {
        let exec = Executor::start(1).unwrap();
        let gate = SpinGate::new(DEFAULT_REPLY_SPIN, exec.clone());
        let first = gate
            .enter()
            .expect("an idle executor lets a connection spin");
        assert!(
            gate.enter().is_none(),
            "a second connection must not spin beside the first"
        );
        drop(first);
        assert!(
            gate.enter().is_some(),
            "the turn is free again once given back"
        );
        assert!(SpinGate::new(Duration::ZERO, exec.clone())
            .enter()
            .is_none());
        exec.stop();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn nobody_spins_while_simulation_work_runs() {
        let exec = Executor::start(1).unwrap();
        let gate = SpinGate::new(DEFAULT_REPLY_SPIN, exec.clone());
        let (started_tx, started_rx) = std::sync::mpsc::channel();
        let (release_tx, release_rx) = std::sync::mpsc::channel::<()>();
        let clock = crate::exec::SessionClock::new();
        let worker = exec.clone();
        let job = tokio::spawn(async move {
            worker
                .run_with(
                    &clock,
                    crate::exec::Once::new(move || {
                        started_tx.send(()).unwrap();
                        release_rx.recv().unwrap();
                    }),
                    crate::exec::Units::Long,
                )
                .await
        });
        started_rx
            .recv_timeout(Duration::from_secs(120))
            .expect("the work starts on the worker");
        assert!(
            gate.enter().is_none(),
            "the CPU is busy with simulation work"
        );
        release_tx.send(()).unwrap();
        job.await.unwrap().unwrap();
        // The reply leaves before the worker gives its slot back: wait for the slot.
        let deadline = std::time::Instant::now() + Duration::from_secs(120);
        while gate.enter().is_none() {
            assert!(
                std::time::Instant::now() < deadline,
                "the executor never became idle"
            );
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        exec.stop();
    }
}
