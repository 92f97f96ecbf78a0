//! Per-session simulation state and the thread that owns it.
//!
//! Creating a big environment and stepping it are CPU-bound and can take
//! long; mini-redis' `db.rs` notes that such critical sections block the
//! reactor and belong elsewhere. So each session gets one dedicated OS
//! thread that owns its [`Session`] (and thus its `Env`) and runs jobs sent
//! over a channel, each answered on a oneshot (the pattern of mini-redis'
//! `buffered_client.rs`). The async handler only awaits the answer, so a
//! slow scene in one session never delays the others.

use crate::batch::Batch;
use crate::error::ProtoError;
use crate::limits::{Config, SIM_THREAD_STACK_BYTES};
use octopus_sim::Env;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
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
    /// The `encoding` of that `make` (JSON arrays when it named none).
    pub encoding: crate::encoding::Encoding,
    /// The environments made by the last successful `make` with a `count`;
    /// while there is a batch, `env` is `None`.
    pub batch: Option<Batch>,
    /// Records the environment's episodes when the server has a record
    /// directory and the session did not opt out (see [`crate::record`]).
    pub recorder: Option<crate::record::SessionRecorder>,
}

impl Session {
    /// The environment, or `no_env`; refused in a batched session, so the
    /// commands that work on one environment only say why.
    pub fn env(&mut self) -> Result<&mut Env, ProtoError> {
        if let Some(batch) = &self.batch {
            return Err(ProtoError::single_env_only(batch.len()));
        }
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
    /// Set by the thread when a job panicked; the thread has then stopped.
    failed: Arc<AtomicBool>,
}

impl SimHandle {
    /// Starts the simulation thread of session `id`.
    pub fn spawn(id: u64, config: Arc<Config>) -> std::io::Result<SimHandle> {
        // Capacity 1: a connection runs one request at a time anyway.
        let (jobs, mut rx) = mpsc::channel::<Job>(1);
        let failed = Arc::new(AtomicBool::new(false));
        let failed_flag = failed.clone();
        let span = tracing::Span::current();
        std::thread::Builder::new()
            .name(format!("octopus-session-{id}"))
            .stack_size(SIM_THREAD_STACK_BYTES)
            .spawn(move || {
                let _entered = span.enter();
                let mut session = Session {
                    id,
                    config,
                    env: None,
                    clamp_actions: false,
                    encoding: Default::default(),
                    batch: None,
                    recorder: None,
                };
                while let Some(job) = rx.blocking_recv() {
                    job(&mut session);
                    // After a contained panic (see `call`) nothing this
                    // thread owns can be trusted: stop, dropping the env.
                    if failed_flag.load(Ordering::SeqCst) {
                        break;
                    }
                }
                tracing::trace!("simulation thread stopped");
            })?;
        Ok(SimHandle { jobs, failed })
    }

    /// True once a job has panicked: the thread has stopped and the session
    /// must be closed.
    pub fn has_failed(&self) -> bool {
        self.failed.load(Ordering::SeqCst)
    }

    /// Runs `f` on the simulation thread and returns its result.
    pub async fn call<R, F>(&self, f: F) -> Result<R, ProtoError>
    where
        R: Send + 'static,
        F: FnOnce(&mut Session) -> Result<R, ProtoError> + Send + 'static,
    {
        let (tx, rx) = oneshot::channel();
        let failed = self.failed.clone();
        let job: Job = Box::new(move |session| {
            // A panic in the simulation is a bug, not client input we can
            // refuse up front. Contain it to this session: mark the handle
            // failed *before* answering, so the handler that reads the
            // answer already sees that it must close the connection.
            let result = match catch_unwind(AssertUnwindSafe(|| f(session))) {
                Ok(result) => result,
                Err(payload) => {
                    tracing::error!(
                        session = session.id,
                        panic = panic_message(payload.as_ref()),
                        "simulation panicked; closing the session"
                    );
                    failed.store(true, Ordering::SeqCst);
                    Err(ProtoError::internal(
                        "the simulation failed while handling this request (a server bug, \
                         logged); the session is closed: reconnect and send make",
                    ))
                }
            };
            // The receiver is gone only if the handler itself went away.
            let _ = tx.send(result);
        });
        if self.jobs.send(job).await.is_err() {
            return Err(ProtoError::internal("the simulation thread has stopped"));
        }
        rx.await.unwrap_or_else(|_| {
            Err(ProtoError::internal(
                "the simulation thread stopped while handling this request",
            ))
        })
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
