//! Per-session simulation state and the thread that owns it.
//!
//! Creating a big environment and stepping it are CPU-bound and can take
//! long; mini-redis' `db.rs` notes that such critical sections block the
//! reactor and belong elsewhere. So each session gets one dedicated OS
//! thread that owns its [`Session`] (and thus its `Env`) and runs jobs sent
//! over a channel, each answered on a oneshot (the pattern of mini-redis'
//! `buffered_client.rs`). The async handler only awaits the answer, so a
//! slow scene in one session never delays the others.

use crate::error::ProtoError;
use crate::limits::Config;
use octopus_sim::Env;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;
use tokio::sync::{mpsc, oneshot};

/// What a session's simulation thread owns.
#[derive(Debug)]
pub struct Session {
    /// The session id (also in the tracing span).
    pub id: u64,
    /// Server configuration (default scene, limits).
    pub config: Arc<Config>,
    /// The environment made by the last successful `make`.
    pub env: Option<Env>,
    /// The `clamp_actions` setting of that `make`.
    pub clamp_actions: bool,
    /// Records the environment's episodes when the server has a record
    /// directory and the session did not opt out (see [`crate::record`]).
    pub recorder: Option<crate::record::SessionRecorder>,
}

impl Session {
    /// The environment, or `no_env`.
    pub fn env(&mut self) -> Result<&mut Env, ProtoError> {
        self.env.as_mut().ok_or_else(ProtoError::no_env)
    }
}

/// A unit of work for the simulation thread.
type Job = Box<dyn FnOnce(&mut Session) + Send>;

/// Handle to a session's simulation thread.
///
/// Dropping the handle closes the channel; the thread finishes the job it is
/// running (if any), drops the environment and exits. This is the drop guard
/// of mini-redis' `DbDropGuard`, with the channel doing the signalling.
#[derive(Debug)]
pub struct SimHandle {
    jobs: mpsc::Sender<Job>,
}

impl SimHandle {
    /// Starts the simulation thread of session `id`.
    pub fn spawn(id: u64, config: Arc<Config>) -> std::io::Result<SimHandle> {
        // Capacity 1: a connection runs one request at a time anyway.
        let (jobs, mut rx) = mpsc::channel::<Job>(1);
        let span = tracing::Span::current();
        std::thread::Builder::new()
            .name(format!("octopus-session-{id}"))
            .spawn(move || {
                let _entered = span.enter();
                let mut session = Session {
                    id,
                    config,
                    env: None,
                    clamp_actions: false,
                    recorder: None,
                };
                while let Some(job) = rx.blocking_recv() {
                    // A panic in the simulation is a bug, not client input we
                    // can refuse up front. Contain it: the oneshot sender is
                    // dropped during unwinding, so the handler answers
                    // `internal`. The env may be half-updated, so drop it.
                    if catch_unwind(AssertUnwindSafe(|| job(&mut session))).is_err() {
                        tracing::error!("simulation panicked; environment discarded");
                        session.env = None;
                        session.clamp_actions = false;
                        session.recorder = None;
                    }
                }
                tracing::trace!("simulation thread stopped");
            })?;
        Ok(SimHandle { jobs })
    }

    /// Runs `f` on the simulation thread and returns its result.
    pub async fn call<R, F>(&self, f: F) -> Result<R, ProtoError>
    where
        R: Send + 'static,
        F: FnOnce(&mut Session) -> Result<R, ProtoError> + Send + 'static,
    {
        let (tx, rx) = oneshot::channel();
        let job: Job = Box::new(move |session| {
            // The receiver is gone only if the handler itself went away.
            let _ = tx.send(f(session));
        });
        if self.jobs.send(job).await.is_err() {
            return Err(ProtoError::internal("the simulation thread has stopped"));
        }
        match rx.await {
            Ok(result) => result,
            Err(_) => Err(ProtoError::internal(
                "the simulation failed while handling this request (a bug); \
                 the environment was discarded: send make",
            )),
        }
    }
}
