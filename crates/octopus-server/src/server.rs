//! The accept loop and the per-connection handler (mini-redis `server.rs`).
//!
//! [`run`] accepts connections until the `shutdown` future completes, then
//! tells every handler to stop and waits until they all have: a handler
//! finishes the request it is executing, writes the reply, sends
//! `shutting_down` and closes.

use crate::command::{Command, Context};
use crate::connection::{Connection, FrameError};
use crate::error::{Error, ErrorCode, ProtoError};
use crate::evaluate::AgentRun;
use crate::limits::{Config, MAX_ACCEPT_BACKOFF, MAX_LINE_BYTES, UNSOLICITED_WRITE_TIMEOUT};
use crate::protocol::{Reply, Request};
use crate::session::SimHandle;
use crate::shutdown::Shutdown;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, mpsc, OwnedSemaphorePermit, Semaphore};
use tokio::time::{self, Instant};
use tracing::{debug, error, info, warn, Instrument};

/// Serves protocol v1 on `listener` until `shutdown` completes.
///
/// Returns once every connection has closed. Tests pass any future as
/// `shutdown` (e.g. a oneshot receiver); the binary passes SIGINT/SIGTERM.
pub async fn run(
    listener: TcpListener,
    config: Config,
    shutdown: impl Future,
) -> Result<(), Error> {
    config.validate().map_err(Error::Config)?;
    let (notify_shutdown, _) = broadcast::channel(1);
    let (shutdown_complete_tx, mut shutdown_complete_rx) = mpsc::channel(1);

    let mut server = Listener {
        limit_connections: Arc::new(Semaphore::new(config.max_connections)),
        config: Arc::new(config),
        listener,
        notify_shutdown,
        shutdown_complete_tx,
        next_session: 1,
    };

    let result = tokio::select! {
        res = server.run() => res,
        _ = shutdown => {
            info!("shutting down");
            Ok(())
        }
    };
    if let Err(e) = &result {
        error!(cause = %e, "failed to accept");
    }

    // Dropping the broadcast sender signals every handler; dropping our
    // completion sender leaves only the handlers' clones, so `recv` returns
    // `None` once the last handler is gone.
    let Listener {
        listener,
        notify_shutdown,
        shutdown_complete_tx,
        ..
    } = server;
    // Stop listening first, so connections attempted during the drain are
    // refused at once instead of waiting in the backlog.
    drop(listener);
    drop(notify_shutdown);
    drop(shutdown_complete_tx);
    let _ = shutdown_complete_rx.recv().await;
    info!("all sessions closed");
    result
}

/// Accepts connections and spawns a [`Handler`] for each.
#[derive(Debug)]
struct Listener {
    listener: TcpListener,
    config: Arc<Config>,
    /// One permit per open session; the permit moves into the handler task
    /// and is released when it ends.
    limit_connections: Arc<Semaphore>,
    notify_shutdown: broadcast::Sender<()>,
    shutdown_complete_tx: mpsc::Sender<()>,
    next_session: u64,
}

impl Listener {
    async fn run(&mut self) -> Result<(), Error> {
        if let Ok(addr) = self.listener.local_addr() {
            info!(%addr, "accepting connections");
        }
        loop {
            let (socket, peer) = self.accept().await?;
            let session_id = self.next_session;
            self.next_session += 1;
            let span = tracing::info_span!("session", id = session_id, %peer);

            // Reject at once rather than queueing: a client blocked in
            // connect cannot tell a full server from a dead one.
            let permit = match self.limit_connections.clone().try_acquire_owned() {
                Ok(permit) => permit,
                Err(_) => {
                    let max = self.config.max_connections;
                    tokio::spawn(reject_busy(socket, max).instrument(span));
                    continue;
                }
            };
            let handler = Handler {
                session_id,
                connection: Connection::new(socket, MAX_LINE_BYTES),
                config: self.config.clone(),
                shutdown: Shutdown::new(self.notify_shutdown.subscribe()),
                _shutdown_complete: self.shutdown_complete_tx.clone(),
                _permit: permit,
                authenticated: self.config.token.is_none(),
                eval: self
                    .config
                    .evaluation
                    .as_ref()
                    .map(|mode| AgentRun::new(mode.0.clone(), session_id)),
            };
            tokio::spawn(
                async move {
                    info!("connected");
                    if let Err(e) = handler.run().await {
                        debug!(cause = %e, "connection error");
                    }
                    info!("disconnected");
                }
                .instrument(span),
            );
        }
    }

    /// Accepts with exponential backoff on errors (1, 2, 4 .. 64 s), as in
    /// mini-redis: errors like EMFILE are often transient.
    async fn accept(&mut self) -> Result<(TcpStream, SocketAddr), Error> {
        let mut backoff = Duration::from_secs(1);
        loop {
            match self.listener.accept().await {
                Ok(pair) => return Ok(pair),
                Err(e) => {
                    if backoff > MAX_ACCEPT_BACKOFF {
                        return Err(e.into());
                    }
                    warn!(cause = %e, retry_in = ?backoff, "accept failed");
                }
            }
            time::sleep(backoff).await;
            backoff *= 2;
        }
    }
}

/// Sends the one `busy` line to a connection over the limit and closes it.
async fn reject_busy(socket: TcpStream, max: usize) {
    warn!(max_connections = max, "connection limit reached; rejecting");
    let mut conn = Connection::new(socket, MAX_LINE_BYTES);
    let error = ProtoError::new(
        ErrorCode::Busy,
        format!("the server already has its maximum of {max} sessions: try again later"),
    );
    send_unsolicited(&mut conn, error).await;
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

/// Runs one session: reads request lines, executes them in order, writes
/// the replies.
#[derive(Debug)]
struct Handler {
    session_id: u64,
    connection: Connection,
    config: Arc<Config>,
    shutdown: Shutdown,
    /// Evaluation mode: this agent's pass through the suite. Declared before
    /// `_shutdown_complete` so that its drop (which logs an interrupted
    /// episode) finishes before [`run`] can return.
    eval: Option<AgentRun>,
    /// Dropped with the handler; [`run`] waits until all are gone.
    _shutdown_complete: mpsc::Sender<()>,
    /// Dropped with the handler, freeing a connection slot.
    _permit: OwnedSemaphorePermit,
    /// Whether the session presented the access token (always true when the
    /// server has none).
    authenticated: bool,
}

impl Handler {
    async fn run(mut self) -> Result<(), Error> {
        let sim = match SimHandle::spawn(self.session_id, self.config.clone()) {
            Ok(sim) => sim,
            Err(e) => {
                error!(cause = %e, "cannot start the simulation thread");
                let error = ProtoError::internal("the server cannot start a session now");
                send_unsolicited(&mut self.connection, error).await;
                return Err(e.into());
            }
        };
        let idle = self.config.idle_timeout;
        let mut deadline = idle.map(|d| Instant::now() + d);

        loop {
            // `biased`: once shutdown is signalled, no further buffered
            // request is started, even if lines are waiting.
            let read = tokio::select! {
                biased;
                _ = self.shutdown.recv() => {
                    let error = ProtoError::new(
                        ErrorCode::ShuttingDown,
                        "the server is shutting down: reconnect later",
                    );
                    send_unsolicited(&mut self.connection, error).await;
                    return Ok(());
                }
                _ = sleep_until(self.eval.as_ref().and_then(AgentRun::deadline)) => {
                    if let Some(agent) = &mut self.eval {
                        agent.on_deadline(&sim).await;
                    }
                    continue;
                }
                _ = sleep_until(deadline) => {
                    let secs = idle.map_or(0, |d| d.as_secs());
                    info!(idle_timeout_s = secs, "idle timeout");
                    let error = ProtoError::new(
                        ErrorCode::Timeout,
                        format!("no request for {secs} s: closing the idle session"),
                    );
                    send_unsolicited(&mut self.connection, error).await;
                    return Ok(());
                }
                read = self.connection.read_line() => read,
            };

            let line = match read {
                Ok(Some(line)) => line,
                Ok(None) => return Ok(()),
                Err(FrameError::Io(e)) => return Err(e.into()),
                Err(e @ FrameError::TooLarge { .. }) => {
                    warn!(cause = %e, "broken frame; closing");
                    let error = ProtoError::new(
                        ErrorCode::TooLarge,
                        format!(
                            "{e}: requests are limited to {MAX_LINE_BYTES} bytes per line; \
                             closing the connection"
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
            deadline = idle.map(|d| Instant::now() + d);

            let (reply, close) = match Request::parse(&line) {
                Err(e) => {
                    debug!(code = %e.error.code, "refused request");
                    (Reply::error(e.id, e.error), false)
                }
                Ok(Request { id, command }) => match self.authorize(&command) {
                    Ok(()) => self.execute(id, command, &sim).await,
                    Err(e) => {
                        warn!(command = command.name(), "unauthorized request");
                        (Reply::error(id, e), false)
                    }
                },
            };
            self.write_reply(&reply).await?;
            if let Some(agent) = &mut self.eval {
                agent.reply_written();
            }
            if close {
                self.connection.linger(UNSOLICITED_WRITE_TIMEOUT).await;
                return Ok(());
            }
        }
    }

    /// With an access token configured, nothing but a `hello` carrying the
    /// token is served until one has been accepted. A refusal changes
    /// nothing, so the client may retry on the same connection.
    fn authorize(&mut self, command: &Command) -> Result<(), ProtoError> {
        let Some(token) = &self.config.token else {
            return Ok(());
        };
        if self.authenticated {
            return Ok(());
        }
        match command {
            Command::Hello(h) if h.token.as_deref().is_some_and(|t| token.matches(t)) => {
                self.authenticated = true;
                Ok(())
            }
            Command::Hello(h) => Err(ProtoError::new(
                ErrorCode::Unauthorized,
                if h.token.is_some() {
                    "wrong access token: send hello with the server's token"
                } else {
                    "this server requires an access token: send hello with \"token\""
                },
            )),
            _ => Err(ProtoError::new(
                ErrorCode::Unauthorized,
                "this server requires an access token: send hello with \"token\" first",
            )),
        }
    }

    async fn execute(
        &mut self,
        id: Option<crate::protocol::Id>,
        command: Command,
        sim: &SimHandle,
    ) -> (Reply, bool) {
        let name = command.name();
        let close = command.closes_connection();
        let ctx = Context {
            session_id: self.session_id,
            config: &self.config,
            sim,
        };
        let started = Instant::now();
        let result = match &mut self.eval {
            Some(agent) => agent.execute(command, &ctx).await,
            None => command.apply(&ctx).await,
        };
        let reply = match result {
            Ok(body) => Reply::ok(id, body),
            Err(e) => {
                debug!(command = name, code = %e.code, message = %e.message, "command failed");
                Reply::error(id, e)
            }
        };
        debug!(command = name, elapsed = ?started.elapsed(), "request done");
        (reply, close)
    }

    /// Writes a reply. A client that stops reading would block us forever;
    /// bound the write by the idle timeout so such a session is dropped.
    async fn write_reply(&mut self, reply: &Reply) -> Result<(), Error> {
        let line = reply.to_line();
        match self.config.idle_timeout {
            Some(limit) => match time::timeout(limit, self.connection.write_line(line)).await {
                Ok(res) => Ok(res?),
                Err(_) => Err(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    "client did not read its reply",
                )
                .into()),
            },
            None => Ok(self.connection.write_line(line).await?),
        }
    }
}

/// Sleeps until `deadline`, or forever when there is none.
async fn sleep_until(deadline: Option<Instant>) {
    match deadline {
        Some(d) => time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}
