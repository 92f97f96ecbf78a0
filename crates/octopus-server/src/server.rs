//! The accept loop and the per-connection handler (mini-redis `server.rs`).
//!
//! [`run`] accepts connections until the `shutdown` future completes, then stops accepting
//! and tells every handler to stop: a handler finishes the request it is executing, writes
//! the reply, sends `shutting_down` and closes. What is still running after
//! `Config::shutdown_grace` is cancelled, so shutdown takes at most the grace period (plus
//! a moment), whatever clients do.

use crate::command::Context;
use crate::connection::{Closed, Connection, FrameError};
use crate::error::Error;
use crate::escape::Escaped;
use crate::evaluate::{AgentRun, EvaluationMode};
use crate::exec::Units;
use crate::limits::{
    Config, HALF_CLOSE_GRACE, MAX_LINE_BYTES, PARSE_INLINE_MAX_BYTES, PREAUTH_MAX_LINE_BYTES,
    REFUSAL_DELAY, UNSOLICITED_WRITE_TIMEOUT,
};
use crate::listen::{accept, AcceptErrors, Shared};
use crate::preauth::{PreAuthPool, Ticket};
use crate::session::{panic_message, Services, SimHandle};
use crate::shutdown::{Shutdown, Tasks};
use futures_util::FutureExt;
use octopus_protocol::Command;
use octopus_protocol::{ErrorCode, ProtoError};
use octopus_protocol::{Reply, Request};
use std::future::Future;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::{self, Instant};
use tracing::{debug, error, info, warn, Instrument};

/// Serves protocol v1 on `listener` until `shutdown` completes.
///
/// Returns once every connection has closed (or been cancelled after the grace period).
/// Tests pass any future as `shutdown` (e.g. a oneshot receiver); the binary passes
/// SIGINT/SIGTERM.
pub async fn run(
    listener: TcpListener,
    config: Config,
    shutdown: impl Future,
) -> Result<(), Error> {
    run_with(listener, config, shutdown, ServeOptions::default()).await
}

/// What a server serves besides plain protocol v1: the adapters on the session core.
#[derive(Debug, Default)]
pub struct ServeOptions {
    /// The 2006 text protocol (`--legacy-port`), sharing the connection
    /// limit, idle timeout and shutdown of protocol v1.
    pub legacy: Option<crate::legacy::LegacyListener>,
    /// Evaluation mode: every protocol v1 session plays this suite instead of serving
    /// `make`/`reset` (default: none, a normal server).
    pub evaluation: Option<EvaluationMode>,
}

/// [`run`] with the listeners of `options` as well.
pub async fn run_with(
    listener: TcpListener,
    config: Config,
    shutdown: impl Future,
    options: ServeOptions,
) -> Result<(), Error> {
    config.validate().map_err(Error::Config)?;
    if let Some(legacy) = &options.legacy {
        legacy.config.validate(&config).map_err(Error::Config)?;
    }
    let services = Services::start(&config)?;
    let grace = config.shutdown_grace;
    let shared = Shared {
        limit_connections: Arc::new(Semaphore::new(config.max_connections)),
        config: Arc::new(config),
        services: services.clone(),
        tasks: Tasks::new(),
    };
    let mut server = Listener {
        listener,
        preauth: PreAuthPool::new(shared.config.max_unauthenticated),
        shared: shared.clone(),
        evaluation: options.evaluation,
        next_session: 1,
    };

    // The legacy loop lives inside this select, so it is dropped with the main loop.
    let legacy = options.legacy.map(|l| l.run(shared.clone()));
    let legacy = async move {
        match legacy {
            Some(run) => run.await,
            None => std::future::pending().await,
        }
    };
    tokio::select! {
        () = server.run() => {}
        () = legacy => {}
        _ = shutdown => info!("shutting down"),
    }

    // Stop listening first, so connections attempted during the drain are refused at once
    // instead of waiting in the backlog.
    drop(server);
    shared.tasks.drain();
    if !shared.tasks.wait(grace).await {
        let left = shared.tasks.abort_all();
        warn!(
            sessions = left,
            grace_s = grace.as_secs_f64(),
            "shutdown grace period over; cancelling what is still running"
        );
        shared.tasks.wait(Duration::from_secs(5)).await;
    }
    services.exec.stop();
    info!("all sessions closed");
    Ok(())
}

/// Accepts connections and spawns a [`Handler`] for each.
#[derive(Debug)]
struct Listener {
    listener: TcpListener,
    shared: Shared,
    preauth: Arc<PreAuthPool>,
    evaluation: Option<EvaluationMode>,
    next_session: u64,
}

impl Listener {
    async fn run(&mut self) {
        if let Ok(addr) = self.listener.local_addr() {
            // Which copy of the kernels steps the sessions (`OCTOPUS_SIMD` caps it).
            info!(%addr, kernels = %octopus_sim::Simd::selected(), "accepting connections");
        }
        let mut errors = AcceptErrors::default();
        loop {
            let (socket, peer) = accept(&self.listener, &mut errors).await;
            let session_id = self.next_session;
            self.next_session += 1;
            let span = tracing::info_span!("session", id = session_id, %peer);
            let config = &self.shared.config;

            // With a token, a connection first waits in the pre-authentication pool and
            // takes a session slot only once it authenticates. Without one, it needs a
            // slot now. Reject at once rather than queueing: a client blocked in connect
            // cannot tell a full server from a dead one.
            let (auth, permit) = if config.token.is_some() {
                (Auth::Waiting(self.preauth.admit(session_id)), None)
            } else {
                match self.shared.limit_connections.clone().try_acquire_owned() {
                    Ok(permit) => (Auth::Open, Some(permit)),
                    Err(_) => {
                        let max = config.max_connections;
                        let reject = reject_busy(socket, max);
                        self.shared.tasks.spawn_detached(reject.instrument(span));
                        continue;
                    }
                }
            };
            let max_line = match auth {
                Auth::Waiting(_) => PREAUTH_MAX_LINE_BYTES,
                _ => MAX_LINE_BYTES,
            };
            let mut connection = Connection::new(socket, max_line);
            // Replies to a pipeline go out together; a request short enough to be parsed
            // on this task is all a held reply waits for (see `Connection::hold_replies`).
            connection.hold_replies(PARSE_INLINE_MAX_BYTES);
            let handler = Handler {
                session_id,
                connection,
                shared: self.shared.clone(),
                shutdown: self.shared.tasks.shutdown(),
                eval: self
                    .evaluation
                    .as_ref()
                    .map(|mode| AgentRun::new(mode.0.clone(), session_id)),
                sim: None,
                auth,
                permit,
            };
            self.shared
                .tasks
                .spawn(session_id, watch(session_id, handler.run(), span));
        }
    }
}

/// Runs a connection's task, logging how it ended; a panic outside any command (which
/// `execute` cannot catch) ends only this connection.
fn watch(
    session_id: u64,
    run: impl Future<Output = Result<(), Error>> + Send + 'static,
    span: tracing::Span,
) -> impl Future<Output = ()> + Send + 'static {
    async move {
        match AssertUnwindSafe(run).catch_unwind().await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => debug!(cause = %e, "connection error"),
            Err(payload) => error!(
                session = session_id,
                panic = panic_message(payload.as_ref()),
                "connection task panicked; connection dropped"
            ),
        }
        info!("disconnected");
    }
    .instrument(span)
}

/// Sends the one `busy` line to a connection over the limit and closes it.
async fn reject_busy(socket: TcpStream, max: usize) {
    warn!(max_connections = max, "connection limit reached; rejecting");
    let mut conn = Connection::new(socket, PREAUTH_MAX_LINE_BYTES);
    send_unsolicited(&mut conn, busy(max)).await;
}

fn busy(max: usize) -> ProtoError {
    ProtoError::new(
        ErrorCode::Busy,
        format!("the server already has its maximum of {max} sessions: try again later"),
    )
}

fn out_of_memory() -> ProtoError {
    ProtoError::new(
        ErrorCode::Busy,
        "the server's memory budget cannot take another session now: try again later",
    )
}

/// Writes an error line with no id and closes, giving up after
/// [`UNSOLICITED_WRITE_TIMEOUT`] on a peer that does not read.
async fn send_unsolicited(conn: &mut Connection, error: ProtoError) {
    let line = Reply::error(None, error).to_line();
    let written = time::timeout(UNSOLICITED_WRITE_TIMEOUT, conn.write_line(line)).await;
    if matches!(written, Ok(Ok(()))) {
        conn.linger(UNSOLICITED_WRITE_TIMEOUT).await;
    }
}

/// Where a connection is with the access token.
#[derive(Debug)]
enum Auth {
    /// The server has no token.
    Open,
    /// Waiting for a `hello` with the token, in the pre-authentication pool.
    Waiting(Ticket),
    /// Authenticated.
    Done,
}

/// Runs one session: reads request lines, executes them in order, writes the replies.
#[derive(Debug)]
struct Handler {
    session_id: u64,
    connection: Connection,
    shared: Shared,
    shutdown: Shutdown,
    /// Evaluation mode: this agent's pass through the suite.
    eval: Option<AgentRun>,
    /// The session, once the connection holds a slot (at once without a token, after
    /// authenticating with one).
    sim: Option<SimHandle>,
    auth: Auth,
    /// The session slot, dropped with the handler.
    permit: Option<OwnedSemaphorePermit>,
}

/// Why the handler's wait for the next request ended.
enum Event {
    Line(Result<Option<String>, FrameError>),
    Shutdown,
    Evicted,
    AuthTimeout,
    EvalDeadline,
    Idle,
}

impl Handler {
    async fn run(mut self) -> Result<(), Error> {
        let result = self.serve().await;
        // An evaluation run that ended early writes its remaining lines before the
        // handler (and so the server) is done.
        if let Some(agent) = self.eval.take() {
            agent.end().await;
        }
        result
    }

    async fn serve(&mut self) -> Result<(), Error> {
        info!("connected");
        if matches!(self.auth, Auth::Open) && !self.open_session() {
            send_unsolicited(&mut self.connection, out_of_memory()).await;
            return Ok(());
        }
        let config = self.shared.config.clone();
        let idle = config.idle_timeout;
        let auth_deadline = Instant::now() + config.auth_timeout;
        let mut idle_deadline = idle.map(|d| Instant::now() + d);

        loop {
            let waiting = matches!(self.auth, Auth::Waiting(_));
            let event = {
                let eval_deadline = self.eval.as_ref().and_then(AgentRun::deadline);
                let evicted = async {
                    match &mut self.auth {
                        Auth::Waiting(ticket) => ticket.evicted().await,
                        _ => std::future::pending().await,
                    }
                };
                // `biased`: once shutdown is signalled, no further buffered request is
                // started, even if lines are waiting.
                tokio::select! {
                    biased;
                    () = self.shutdown.recv() => Event::Shutdown,
                    () = evicted => Event::Evicted,
                    () = sleep_until(waiting.then_some(auth_deadline)) => Event::AuthTimeout,
                    () = sleep_until(eval_deadline) => Event::EvalDeadline,
                    // Unauthenticated requests do not keep a connection alive: only the
                    // authentication deadline applies to them.
                    () = sleep_until(idle_deadline.filter(|_| !waiting)) => Event::Idle,
                    read = self.connection.read_line() => Event::Line(read),
                }
            };
            let read = match event {
                Event::Line(read) => read,
                Event::Shutdown => {
                    let error = ProtoError::new(
                        ErrorCode::ShuttingDown,
                        "the server is shutting down: reconnect later",
                    );
                    send_unsolicited(&mut self.connection, error).await;
                    return Ok(());
                }
                Event::Evicted => {
                    info!("unauthenticated pool full; closing the oldest waiting connection");
                    let error = ProtoError::new(
                        ErrorCode::Unauthorized,
                        "too many connections are waiting to authenticate and this one waited \
                         longest: closing it; send hello with the token right after connecting",
                    );
                    send_unsolicited(&mut self.connection, error).await;
                    return Ok(());
                }
                Event::AuthTimeout => {
                    let secs = config.auth_timeout.as_secs_f64();
                    info!(auth_timeout_s = secs, "no authentication in time");
                    let error = ProtoError::new(
                        ErrorCode::Timeout,
                        format!("no accepted hello with the access token within {secs} s: closing"),
                    );
                    send_unsolicited(&mut self.connection, error).await;
                    return Ok(());
                }
                Event::EvalDeadline => {
                    self.flush_held().await?;
                    if let (Some(agent), Some(sim)) = (&mut self.eval, &self.sim) {
                        agent.on_deadline(sim).await;
                    }
                    continue;
                }
                Event::Idle => {
                    let secs = idle.map_or(0, |d| d.as_secs());
                    info!(idle_timeout_s = secs, "idle timeout");
                    let error = ProtoError::new(
                        ErrorCode::Timeout,
                        format!("no request for {secs} s: closing the idle session"),
                    );
                    send_unsolicited(&mut self.connection, error).await;
                    return Ok(());
                }
            };

            let line =
                match read {
                    Ok(Some(line)) => line,
                    Ok(None) => return Ok(()),
                    Err(FrameError::Io(e)) => return Err(e.into()),
                    Err(e @ FrameError::TooLarge { .. }) => {
                        warn!(cause = %e, "broken frame; closing");
                        let max = self.connection.max_line();
                        let error =
                            ProtoError::new(
                                ErrorCode::TooLarge,
                                format!(
                            "{e}: requests are limited to {max} bytes per line{}; closing the \
                             connection",
                            if waiting { " before authenticating" } else { "" }
                        ),
                            );
                        send_unsolicited(&mut self.connection, error).await;
                        return Ok(());
                    }
                    Err(e @ FrameError::NotUtf8(_)) => {
                        warn!(cause = %e, "broken frame; closing");
                        let error = ProtoError::new(
                            ErrorCode::BadFrame,
                            format!("{e}: requests must be UTF-8 JSON; closing the connection"),
                        );
                        send_unsolicited(&mut self.connection, error).await;
                        return Ok(());
                    }
                };

            let parsed = match (&self.sim, line.len() > PARSE_INLINE_MAX_BYTES) {
                // A big line (a batch's actions) is parsed on the executor, charged to its
                // session, so it neither stalls the reactor nor escapes fair scheduling; as
                // a long unit (a scene of 1,000 compartments, 110 KB, is milliseconds of
                // objects to read and check), so it cannot hold every worker.
                (Some(sim), true) => match sim
                    .compute(Units::Long, move || Request::parse(&line))
                    .await
                {
                    Ok(parsed) => parsed,
                    Err(e) => Err(octopus_protocol::RequestError { id: None, error: e }),
                },
                _ => Request::parse(&line),
            };
            let (reply, close) = match parsed {
                Err(e) => {
                    debug!(code = %e.error.code, "refused request");
                    (Reply::error(e.id, e.error), false)
                }
                Ok(Request { id, command }) => {
                    #[cfg(all(feature = "fault-injection", debug_assertions))]
                    crate::fault::in_task(&command);
                    match self.admit(&command) {
                        Err((e, close)) => {
                            warn!(command = command.name(), "unauthorized request");
                            (Reply::error(id, e), close)
                        }
                        Ok(()) => {
                            let was_waiting = matches!(self.auth, Auth::Waiting(_));
                            let outcome = self.execute_watched(id, command).await;
                            let Some((reply, close)) = outcome else {
                                info!("client closed the connection during a request; cancelled");
                                return Ok(());
                            };
                            if was_waiting {
                                self.settle_authentication(&reply);
                            }
                            if !matches!(self.auth, Auth::Waiting(_)) {
                                idle_deadline = idle.map(|d| Instant::now() + d);
                            }
                            (reply, close)
                        }
                    }
                }
            };
            if reply.error_code() == Some(ErrorCode::OverBudget) {
                // See REFUSAL_DELAY: retry loops must not get refusals at full speed; the
                // replies before this one need not wait with it.
                self.flush_held().await?;
                time::sleep(REFUSAL_DELAY).await;
            }
            self.write_reply(reply).await?;
            if let Some(agent) = &mut self.eval {
                agent.reply_written();
            }
            if let Some(sim) = &self.sim {
                let want = sim.line_limit();
                if want != self.connection.max_line() && !matches!(self.auth, Auth::Waiting(_)) {
                    self.connection.set_max_line(want);
                }
                self.connection
                    .set_spin_wanted(sim.step_parallelism() < crate::limits::cores());
            }
            if close {
                self.connection.linger(UNSOLICITED_WRITE_TIMEOUT).await;
                return Ok(());
            }
        }
    }

    /// Opens the session (its memory account); false when the budget cannot take it.
    fn open_session(&mut self) -> bool {
        match SimHandle::open(
            self.session_id,
            self.shared.config.clone(),
            &self.shared.services,
        ) {
            Some(sim) => {
                self.sim = Some(sim);
                self.connection
                    .spin_for_replies(self.shared.services.spin.clone());
                true
            }
            None => {
                warn!("memory budget exhausted; refusing the session");
                false
            }
        }
    }

    /// With an access token, nothing but a `hello` carrying it is served until one has been
    /// accepted. A `hello` with the right token gets a session slot and its session for the
    /// time it is executed; [`Handler::settle_authentication`] keeps them only if the hello
    /// was accepted (a `version_mismatch` leaves the connection unauthenticated). The error
    /// comes with whether the connection must close.
    fn admit(&mut self, command: &Command) -> Result<(), (ProtoError, bool)> {
        if !matches!(self.auth, Auth::Waiting(_)) {
            return Ok(());
        }
        let Some(token) = &self.shared.config.token else {
            return Ok(());
        };
        let hello = match command {
            Command::Hello(h) => h,
            _ => {
                return Err((
                    ProtoError::new(
                        ErrorCode::Unauthorized,
                        "this server requires an access token: send hello with \"token\" first",
                    ),
                    false,
                ))
            }
        };
        if !hello.token.as_deref().is_some_and(|t| token.matches(t)) {
            return Err((
                ProtoError::new(
                    ErrorCode::Unauthorized,
                    if hello.token.is_some() {
                        "wrong access token: send hello with the server's token"
                    } else {
                        "this server requires an access token: send hello with \"token\""
                    },
                ),
                false,
            ));
        }
        let max = self.shared.config.max_connections;
        let Ok(permit) = self.shared.limit_connections.clone().try_acquire_owned() else {
            return Err((busy(max), true));
        };
        self.permit = Some(permit);
        if !self.open_session() {
            self.permit = None;
            return Err((out_of_memory(), true));
        }
        Ok(())
    }

    /// After a `hello` with the right token: authenticated if it was accepted, otherwise
    /// back to waiting without the slot and the session.
    fn settle_authentication(&mut self, reply: &Reply) {
        if matches!(reply, Reply::Ok(_)) {
            info!("authenticated");
            self.auth = Auth::Done;
            self.connection.set_max_line(MAX_LINE_BYTES);
        } else {
            self.sim = None;
            self.permit = None;
        }
    }

    /// Executes a command while watching the connection: if the client closes it while the
    /// request runs, the request is cancelled (its work dropped, its memory freed) and
    /// `None` comes back.
    async fn execute_watched(
        &mut self,
        id: Option<octopus_protocol::Id>,
        command: Command,
    ) -> Option<(Reply, bool)> {
        let Some(sim) = &self.sim else {
            return Some((
                Reply::error(id, ProtoError::internal("no session for this connection")),
                true,
            ));
        };
        let ctx = Context {
            session_id: self.session_id,
            config: &self.shared.config,
            sim,
        };
        let work = execute(id, command, &ctx, &mut self.eval);
        let connection = &mut self.connection;
        let gone = async move {
            // End of file may be a half-close from a client that still reads: it keeps
            // `HALF_CLOSE_GRACE` for the request to finish; a reset is a client gone.
            if connection.closed().await == Closed::EndOfFile {
                time::sleep(HALF_CLOSE_GRACE).await;
            }
        };
        tokio::select! {
            // Work that is already done wins over an end of file that came with it.
            biased;
            done = work => Some(done),
            () = gone => None,
        }
    }

    /// Sends the replies held back for a pipeline, within the write timeout.
    async fn flush_held(&mut self) -> Result<(), Error> {
        let limit = self.shared.config.write_timeout;
        match time::timeout(limit, self.connection.flush_held()).await {
            Ok(res) => Ok(res?),
            Err(_) => Err(self.not_reading(limit)),
        }
    }

    /// The error of a client that did not read its replies within the write timeout.
    fn not_reading(&self, limit: std::time::Duration) -> Error {
        info!(
            write_timeout_s = limit.as_secs_f64(),
            "client did not read its reply; dropped"
        );
        std::io::Error::new(
            std::io::ErrorKind::TimedOut,
            "client did not read its reply",
        )
        .into()
    }

    /// Writes a reply. A client that stops reading would block us forever; bound the
    /// write by the write timeout so such a session is dropped. A big reply is serialized
    /// on the executor.
    async fn write_reply(&mut self, reply: Reply) -> Result<(), Error> {
        let large = reply.is_large();
        if large {
            // Serialising it takes a trip to the executor: the replies before it go first.
            self.flush_held().await?;
        }
        let line = match (&self.sim, large) {
            (Some(sim), true) => sim
                // The observations in a big reply were written as JSON by the steps: what
                // is left is copying them, short work.
                .compute(Units::Worker, move || reply.to_line())
                .await
                .unwrap_or_else(|e| Reply::error(None, e).to_line()),
            _ => reply.to_line(),
        };
        let limit = self.shared.config.write_timeout;
        match time::timeout(limit, self.connection.write_line(line)).await {
            Ok(res) => Ok(res?),
            Err(_) => Err(self.not_reading(limit)),
        }
    }
}

/// Runs one command of a session and turns the outcome into a reply, with whether the
/// connection closes after it.
async fn execute(
    id: Option<octopus_protocol::Id>,
    command: Command,
    ctx: &Context<'_>,
    eval: &mut Option<AgentRun>,
) -> (Reply, bool) {
    let name = command.name();
    let mut close = command.closes_connection();
    let started = Instant::now();
    // A panic while the command runs on this task is contained like one in the
    // simulation: this session gets `internal` and is closed, every other session
    // carries on. (Nothing the command borrows outlives the request, hence
    // AssertUnwindSafe.)
    let applied = AssertUnwindSafe(async {
        #[cfg(all(feature = "fault-injection", debug_assertions))]
        crate::fault::in_command(&command);
        match eval {
            Some(agent) => agent.execute(command, ctx).await,
            None => crate::command::apply(command, ctx).await,
        }
    })
    .catch_unwind()
    .await;
    let reply = match applied {
        Ok(Ok(body)) => Reply::ok(id, body),
        Ok(Err(e)) => {
            debug!(command = name, code = %e.code, message = %Escaped(&e.message), "command failed");
            close |= e.closes_session();
            Reply::error(id, e)
        }
        Err(payload) => {
            error!(
                session = ctx.session_id,
                command = name,
                panic = panic_message(payload.as_ref()),
                "command panicked; closing the session"
            );
            close = true;
            Reply::error(
                id,
                ProtoError::internal(
                    "the server failed while handling this request (a bug, logged); \
                     the session is closed: reconnect and send make",
                ),
            )
        }
    };
    // After a simulation panic the session is gone: close rather than answer every later
    // request with `internal`.
    if ctx.sim.has_failed() {
        close = true;
    }
    debug!(command = name, elapsed = ?started.elapsed(), "request done");
    (reply, close)
}

/// Sleeps until `deadline`, or forever when there is none.
async fn sleep_until(deadline: Option<Instant>) {
    match deadline {
        Some(d) => time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}
