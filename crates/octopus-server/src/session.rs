//! Per-session simulation state and the handle its connection works it through.
//!
//! Creating a big environment and stepping it are CPU-bound and can take long; mini-redis'
//! `db.rs` notes that such critical sections block the reactor and belong elsewhere. Here
//! they go to the server's [`Executor`]: the connection owns its [`Session`] through a
//! [`SimHandle`] and moves it into the work it submits, which gets it back when the work is
//! done (the pattern of mini-redis' `buffered_client.rs`, with ownership instead of a
//! channel). The executor serves all sessions fairly, in slices, and runs cheap work right on
//! the connection's task, so a single step needs no hand-off between threads.

use crate::batch::Batch;
use crate::budget::{Account, MemoryBudget, Reservation};
use crate::exec::{
    CpuBudget, ExecError, Executor, Once, SessionClock, Units, Work, OFF_REACTOR_VALUES,
};
use crate::limits::Config;
use octopus_protocol::ProtoError;
use octopus_sim::{Env, ResetInfo, ResetOptions, StepOutcome};
use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

/// What a session owns: its environment (or batch), its recorder, and the memory reserved
/// for them.
#[derive(Debug)]
pub struct Session {
    /// The session id (also in the tracing span).
    pub id: u64,
    /// Server configuration (default scene, limits).
    pub config: Arc<Config>,
    /// What the last successful `make` made: nothing yet, one environment, or a batch.
    pub mode: Mode,
    /// The `clamp_actions` setting of that `make`.
    pub clamp_actions: bool,
    /// The `encoding` of that `make` (JSON arrays when it named none).
    pub encoding: octopus_protocol::Encoding,
    /// The memory reserved for the environment or batch, its buffers and its recorder;
    /// replaced by each successful `make`.
    pub reservation: Option<Reservation>,
    /// Estimated reference nanoseconds of one `step` of what the session holds (0 before
    /// `make`).
    pub step_ns: f64,
    /// Estimated reference nanoseconds of one integrator step of one environment: the
    /// smallest unit the session's work divides into.
    pub unit_ns: f64,
    /// The longest request line this session accepts (raised by `make` for a batch whose
    /// `step` lines are long).
    pub max_line: usize,
    /// This session's share of the disk quota, kept across `make`s so a new
    /// environment does not bring a fresh share.
    pub disk: crate::disk_quota::SessionShare,
}

impl Session {
    /// A session with nothing made yet.
    pub fn new(id: u64, config: Arc<Config>) -> Session {
        Session {
            id,
            mode: Mode::Idle,
            clamp_actions: false,
            encoding: Default::default(),
            reservation: None,
            step_ns: 0.0,
            unit_ns: 0.0,
            max_line: crate::limits::MAX_LINE_BYTES,
            disk: config.disk_quota.session(),
            config,
        }
    }

    /// The environment, or `no_env`; refused in a batched session, so the
    /// commands that work on one environment only say why.
    pub fn env(&mut self) -> Result<&mut Env, ProtoError> {
        match &mut self.mode {
            Mode::Single(single) => Ok(&mut single.env),
            Mode::Batch(batch) => Err(ProtoError::single_env_only(batch.len())),
            Mode::Idle => Err(ProtoError::no_env()),
        }
    }

    /// The single environment's recorder, if it is recorded (a batch never is).
    fn recorder(&mut self) -> Option<&mut crate::record::SessionRecorder> {
        match &mut self.mode {
            Mode::Single(single) => single.recorder.as_mut(),
            _ => None,
        }
    }

    /// Records a reset just made: `(file name, error)` for the reply.
    pub(crate) fn record_reset(
        &mut self,
        seed: Option<u64>,
        options: &ResetOptions,
        info: ResetInfo,
        observation: &[f64],
    ) -> (Option<String>, Option<String>) {
        let Some(recorder) = self.recorder() else {
            return (None, None);
        };
        match recorder.reset(seed, options, info, observation) {
            Ok(name) => (Some(name), None),
            Err(e) => (None, Some(e)),
        }
    }

    /// Records a step just made; the error for the reply, if any.
    pub(crate) fn record_step(
        &mut self,
        action: &[f64],
        outcome: &StepOutcome,
        observation: &[f64],
    ) -> Option<String> {
        self.recorder()?.step(action, outcome, observation)
    }
}

/// What a session holds, by what its last successful `make` asked for. A session holds one
/// environment or a batch, never both: the type says so, so no command has to check.
#[derive(Debug, Default)]
pub enum Mode {
    /// Nothing made yet: every environment command is `no_env`.
    #[default]
    Idle,
    /// One environment (`make` without `count`).
    Single(Box<Single>),
    /// Several environments stepped together (`make` with `count`); never recorded.
    Batch(Batch),
}

/// A session's single environment and its recorder.
#[derive(Debug)]
pub struct Single {
    /// The environment.
    pub env: Env,
    /// Records the environment's episodes when the server has a record directory and the
    /// session did not opt out (see [`crate::record`]).
    pub recorder: Option<crate::record::SessionRecorder>,
}

/// What the sessions of one server share: the executor and the memory budget.
#[derive(Debug, Clone)]
pub struct Services {
    /// Where simulation work runs.
    pub exec: Executor,
    /// The server-wide memory budget.
    pub memory: Arc<MemoryBudget>,
    /// Which connection may poll for its client's next request (see [`crate::reply_spin`]).
    pub spin: Arc<crate::reply_spin::SpinGate>,
}

impl Services {
    /// Starts the executor (`config.sim_threads` workers) and sets up the budget.
    pub fn start(config: &Config) -> std::io::Result<Services> {
        let exec = Executor::start_at(config.sim_threads, config.worker_priority)?;
        Ok(Services {
            spin: Arc::new(crate::reply_spin::SpinGate::new(
                config.reply_spin,
                exec.clone(),
            )),
            exec,
            memory: MemoryBudget::new(
                config.max_memory,
                crate::budget::process_reserve(config.max_memory),
                config.max_session_memory,
                config.max_connections,
                BUFFER_RESERVATION + SMALL_ENV_ALLOWANCE,
            ),
        })
    }

    /// Process-wide services for a configuration's thread count and budgets, started on
    /// first use: for embedders and tests that open sessions without a server.
    pub fn shared(config: &Config) -> std::io::Result<Services> {
        type Key = (usize, u64, u64, usize, std::time::Duration);
        static ALL: OnceLock<Mutex<HashMap<Key, Services>>> = OnceLock::new();
        let key = (
            config.sim_threads,
            config.max_memory,
            config.max_session_memory,
            config.max_connections,
            config.reply_spin,
        );
        let mut all = ALL
            .get_or_init(Default::default)
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        if let Some(s) = all.get(&key) {
            return Ok(s.clone());
        }
        let s = Services::start(config)?;
        all.insert(key, s.clone());
        Ok(s)
    }
}

/// A connection's handle on its session.
///
/// The session lives here between requests and inside the executor's work while a request
/// runs. If that work is dropped before it finishes (the connection went away), the session
/// goes with it: its memory is freed on the worker, within one slice.
#[derive(Debug)]
pub struct SimHandle {
    session: Mutex<Option<Box<Session>>>,
    exec: Executor,
    clock: Arc<SessionClock>,
    account: Arc<Account>,
    /// Set when a request panicked; the session is then gone and must be closed.
    failed: AtomicBool,
    /// This session in the count that decides whether a connection may spin for its
    /// client's requests (see [`crate::reply_spin`]).
    _spin: crate::reply_spin::SpinMember,
}

/// Memory reserved for a session's buffers when it opens: a full request line, the reply
/// being written and room for the connection's own state.
pub const BUFFER_RESERVATION: u64 = 2 * crate::limits::MAX_LINE_BYTES as u64 + 64 * 1024;

/// Memory every session may use for its environment without drawing on the shared pool,
/// reserved when it opens (enough for a built-in scene or an arm of a few hundred
/// compartments): however much others hold, a session can always make a small environment.
pub const SMALL_ENV_ALLOWANCE: u64 = 2 << 20;

impl SimHandle {
    /// Opens session `id` on `services`; `None` when the memory budget cannot take another
    /// session's buffers.
    pub fn open(id: u64, config: Arc<Config>, services: &Services) -> Option<SimHandle> {
        let account = services
            .memory
            .open_account(BUFFER_RESERVATION, SMALL_ENV_ALLOWANCE)?;
        Some(SimHandle {
            session: Mutex::new(Some(Box::new(Session::new(id, config)))),
            exec: services.exec.clone(),
            clock: SessionClock::new(),
            account,
            failed: AtomicBool::new(false),
            _spin: services.spin.join(),
        })
    }

    /// Opens session `id` on the process-wide [`Services::shared`] of `config` (for tests and
    /// embedders without a server).
    pub fn spawn(id: u64, config: Arc<Config>) -> std::io::Result<SimHandle> {
        let services = Services::shared(&config)?;
        SimHandle::open(id, config, &services)
            .ok_or_else(|| std::io::Error::other("the memory budget cannot take another session"))
    }

    /// True once a request has panicked: the session is gone and must be closed.
    pub fn has_failed(&self) -> bool {
        self.failed.load(Ordering::SeqCst)
    }

    /// Marks the session lost: work that held it (taken out with [`SimHandle::take`]) failed
    /// and dropped it, so the connection closes after this request instead of answering
    /// every later one with `internal`.
    pub fn mark_failed(&self) {
        self.failed.store(true, Ordering::SeqCst);
    }

    /// The longest request line the session accepts now.
    pub fn line_limit(&self) -> usize {
        self.session
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .map_or(crate::limits::MAX_LINE_BYTES, |s| s.max_line)
    }

    /// How many CPU slots one step of what the session holds keeps busy: a batch's parts
    /// (one per slot, at most one per block of lane groups, as `split_for_step` divides
    /// it), else 1.
    pub fn step_parallelism(&self) -> usize {
        let session = self.session.lock().unwrap_or_else(|p| p.into_inner());
        match session.as_ref().map(|s| &s.mode) {
            Some(Mode::Batch(batch)) => batch.parts(self.exec.slots()),
            _ => 1,
        }
    }

    /// The session's memory account.
    pub fn account(&self) -> &Arc<Account> {
        &self.account
    }

    /// The executor the session's work runs on.
    pub fn executor(&self) -> &Executor {
        &self.exec
    }

    /// The session's place in the executor's queue.
    pub fn clock(&self) -> &Arc<SessionClock> {
        &self.clock
    }

    /// Takes the session out for work that moves it elsewhere; put it back with
    /// [`SimHandle::restore`].
    pub fn take(&self) -> Result<Box<Session>, ProtoError> {
        self.session
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
            .ok_or_else(|| ProtoError::internal("the session is not available"))
    }

    /// Puts back a session taken by [`SimHandle::take`].
    pub fn restore(&self, session: Box<Session>) {
        *self.session.lock().unwrap_or_else(|p| p.into_inner()) = Some(session);
    }

    /// Runs `f` on the session as one slice of work on the executor (inline when the
    /// executor is free) and returns its result. For work that is short, or that cannot be
    /// divided; see [`SimHandle::run`] for work in slices.
    pub async fn call<R, F>(&self, f: F) -> Result<R, ProtoError>
    where
        R: Send + 'static,
        F: FnOnce(&mut Session) -> Result<R, ProtoError> + Send + 'static,
    {
        self.run(OnceOnSession(Some(f))).await
    }

    /// Runs sliced work on the session and returns its result. A panic in the work is
    /// contained: this request gets `internal`, the session is dropped and
    /// [`SimHandle::has_failed`] turns true.
    pub async fn run<W: SessionWork>(&self, work: W) -> Result<W::Output, ProtoError> {
        let session = self.take()?;
        let units = work.units(&session);
        let outcome = self
            .exec
            .run_with(
                &self.clock,
                Contained {
                    session: Some(session),
                    work,
                },
                units,
            )
            .await;
        match outcome {
            Ok((Some(session), result)) => {
                self.restore(session);
                result
            }
            Ok((None, result)) => {
                self.failed.store(true, Ordering::SeqCst);
                result
            }
            Err(ExecError::Stopped) => {
                self.failed.store(true, Ordering::SeqCst);
                Err(ProtoError::internal(
                    "the simulation workers stopped while handling this request",
                ))
            }
        }
    }

    /// Runs independent pieces of work on the executor at once (each in slices), charged
    /// to this session, and returns their outputs in order. Dropping the future cancels
    /// them all.
    ///
    /// The parts' units are `units` long; only the first part's first slice may run on the
    /// calling task. A part that is lost (it panicked, or the workers stopped) fails the
    /// request and the session.
    pub async fn run_parts<W: Work>(
        &self,
        parts: Vec<W>,
        units: Units,
    ) -> Result<Vec<W::Output>, ProtoError> {
        let runs = parts
            .into_iter()
            .enumerate()
            .map(|(i, w)| {
                let units = match units {
                    Units::Inline if i > 0 => Units::Worker,
                    other => other,
                };
                self.exec.run_with(&self.clock, w, units)
            })
            .collect::<Vec<_>>();
        let outs = futures_util::future::join_all(runs).await;
        let mut done = Vec::with_capacity(outs.len());
        for out in outs {
            match out {
                Ok(out) => done.push(out),
                Err(_) => {
                    self.failed.store(true, Ordering::SeqCst);
                    return Err(ProtoError::internal(
                        "the simulation failed while handling this request (a server bug, \
                         logged); the session is closed: reconnect and send make",
                    ));
                }
            }
        }
        Ok(done)
    }

    /// Runs a closure that needs no session (parsing a big request, writing a big reply)
    /// on the executor's workers as one unit of length `units`, charged to this session.
    /// Never on the calling task, whatever `units` says: such a closure can take tens of
    /// milliseconds (a 1,000-compartment scene's JSON), which on the reactor would hold up
    /// every connection that shares its thread.
    pub async fn compute<T, F>(&self, units: Units, f: F) -> Result<T, ProtoError>
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let units = match units {
            Units::Inline => Units::Worker,
            other => other,
        };
        self.exec
            .run_with(&self.clock, Once::new(f), units)
            .await
            .map_err(|_| ProtoError::internal("the simulation workers have stopped"))
    }

    /// Runs `f` on `held` (something taken out of the session, or the session itself) and
    /// hands both back: on the executor as a long unit, charged to this session, when
    /// `values` (the numbers `f` reads or writes) is over [`OFF_REACTOR_VALUES`], and on the
    /// calling task otherwise, where a hand-off would cost more than the work. If the
    /// executor fails, `held` is lost with it: the session is marked failed.
    pub async fn with_values<T, R, F>(
        &self,
        values: usize,
        mut held: T,
        f: F,
    ) -> Result<(T, R), ProtoError>
    where
        T: Send + 'static,
        R: Send + 'static,
        F: FnOnce(&mut T) -> R + Send + 'static,
    {
        if values <= OFF_REACTOR_VALUES {
            let out = f(&mut held);
            return Ok((held, out));
        }
        self.compute(Units::Long, move || {
            let out = f(&mut held);
            (held, out)
        })
        .await
        .inspect_err(|_| self.mark_failed())
    }
}

/// Work on a [`Session`] that runs in slices (see [`crate::exec::Work`]).
pub trait SessionWork: Send + 'static {
    /// The result of the work.
    type Output: Send + 'static;

    /// Does the next slice on `session`, stopping at the first unit boundary after `until`;
    /// returns the result once complete.
    fn slice(
        &mut self,
        session: &mut Session,
        until: Instant,
    ) -> Option<Result<Self::Output, ProtoError>>;

    /// The request's CPU budget, if it has one (see [`crate::exec::Work::budget`]).
    fn budget(&self) -> Option<&CpuBudget> {
        None
    }

    /// How long the work's units are, which says where it may run: by default those of
    /// the session's environment (one integrator step, see [`Units::of_unit_ns`]), for work
    /// that touches each environment about once (a reset, an observation, a state).
    ///
    /// NOTE: in a batch that is one unit per environment, in the one slice such work cannot
    /// divide: a reset of 128 `arm-1000` arms, classed by one arm's unit, ran on the
    /// connection's task beside the queue for 40–85 ms and held up every connection its
    /// thread served (measured under scripts/hostile.py's `batch` and `hog` kinds).
    fn units(&self, session: &Session) -> Units {
        let envs = match &session.mode {
            Mode::Batch(batch) => batch.len(),
            Mode::Idle | Mode::Single(_) => 1,
        };
        Units::of_request(session.unit_ns, session.unit_ns * envs as f64)
    }
}

/// A closure as session work of one slice.
struct OnceOnSession<F>(Option<F>);

impl<F, R> SessionWork for OnceOnSession<F>
where
    R: Send + 'static,
    F: FnOnce(&mut Session) -> Result<R, ProtoError> + Send + 'static,
{
    type Output = R;

    fn slice(&mut self, session: &mut Session, _until: Instant) -> Option<Result<R, ProtoError>> {
        self.0.take().map(|f| f(session))
    }
}

/// Session work with the session moved in and panics contained.
struct Contained<W> {
    session: Option<Box<Session>>,
    work: W,
}

impl<W: SessionWork> Work for Contained<W> {
    type Output = (Option<Box<Session>>, Result<W::Output, ProtoError>);

    fn budget(&self) -> Option<&CpuBudget> {
        self.work.budget()
    }

    fn slice(&mut self, until: Instant) -> Option<Self::Output> {
        let Some(session) = self.session.as_mut() else {
            return Some((None, Err(ProtoError::internal("the session is gone"))));
        };
        match catch_unwind(AssertUnwindSafe(|| self.work.slice(session, until))) {
            Ok(None) => None,
            Ok(Some(result)) => Some((self.session.take(), result)),
            Err(payload) => {
                // A panic in the simulation is a bug, not client input we can refuse up
                // front. Nothing the session owns can be trusted: drop it, so the
                // connection closes after answering `internal`.
                tracing::error!(
                    session = session.id,
                    panic = panic_message(payload.as_ref()),
                    "simulation panicked; closing the session"
                );
                self.session = None;
                Some((
                    None,
                    Err(ProtoError::internal(
                        "the simulation failed while handling this request (a server bug, \
                         logged); the session is closed: reconnect and send make",
                    )),
                ))
            }
        }
    }
}

/// The text of a panic payload (`panic!` with a literal or a format string),
/// for the log line that reports a contained panic.
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> &str {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s
    } else {
        "(non-string panic payload)"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use octopus_sim::Scene;

    fn arm() -> Env {
        Env::new(Scene::builtin("arm-1").unwrap()).unwrap()
    }

    /// A batch of `count` one-compartment arms planned for `slots` CPU slots.
    fn batch(count: usize, slots: usize) -> Batch {
        let scene = Scene::builtin("arm-1").unwrap();
        Batch::new(scene, count, slots, Default::default(), Default::default()).unwrap()
    }

    fn closure() -> OnceOnSession<impl FnOnce(&mut Session) -> Result<(), ProtoError>> {
        OnceOnSession(Some(|_: &mut Session| Ok(())))
    }

    /// What decides whether a connection may spin for its client (see
    /// `Connection::set_spin_wanted`): one slot for a single environment, one per part for
    /// a batch.
    #[test]
    fn a_step_keeps_one_slot_per_part_busy() {
        let handle = SimHandle::spawn(1, Arc::new(Config::default())).unwrap();
        let slots = handle.executor().slots();
        assert_eq!(handle.step_parallelism(), 1, "nothing made yet");
        let mut session = handle.take().unwrap();
        session.mode = Mode::Single(Box::new(Single {
            env: arm(),
            recorder: None,
        }));
        handle.restore(session);
        assert_eq!(handle.step_parallelism(), 1);
        // Four environments are one lane group, stepped by one part.
        for (count, want) in [(1, 1), (3, 1), (5, 2.min(slots)), (64, slots)] {
            let mut session = handle.take().unwrap();
            session.mode = Mode::Batch(batch(count, slots));
            handle.restore(session);
            assert_eq!(handle.step_parallelism(), want, "a batch of {count}");
        }
    }

    #[test]
    fn closures_on_a_batch_are_classed_by_every_environment_they_touch() {
        let mut session = Session::new(1, Arc::new(Config::default()));
        // One environment of 20 µs units: a reset of it fits a slice, on the caller's task.
        session.unit_ns = 20_000.0;
        session.mode = Mode::Single(Box::new(Single {
            env: arm(),
            recorder: None,
        }));
        assert_eq!(closure().units(&session), Units::Inline);
        // 8 of them still do (160 µs); 64 (1.28 ms) go to the workers, though each is light.
        session.mode = Mode::Batch(batch(8, 2));
        assert_eq!(closure().units(&session), Units::Inline);
        session.mode = Mode::Batch(batch(64, 2));
        assert_eq!(closure().units(&session), Units::Worker);
    }
}
