//! What every listener of a server shares, and accepting connections without ever giving up.
//!
//! Protocol v1 (`crate::server`) and the 2006 text protocol (`crate::legacy`) each run an
//! accept loop over these; neither knows the other.

use crate::limits::Config;
use crate::session::Services;
use crate::shutdown::Tasks;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Semaphore;
use tokio::time::{self, Instant};
use tracing::warn;

/// What the listeners of one server share: its configuration, executor and budgets, the
/// session slots and the tasks that shutdown waits for.
#[derive(Debug, Clone)]
pub struct Shared {
    /// The server's configuration.
    pub config: Arc<Config>,
    /// The executor and the memory budget.
    pub services: Services,
    /// One permit per open session; the permit moves into the handler and is released
    /// when it ends.
    pub limit_connections: Arc<Semaphore>,
    /// Every connection's task, for shutdown to wait on (or cancel).
    pub tasks: Tasks,
}

/// Rate limiting for the log lines of accept errors.
#[derive(Debug, Default)]
pub struct AcceptErrors {
    last_logged: Option<Instant>,
    suppressed: u64,
}

/// How often an accept error that keeps happening is logged.
const ACCEPT_ERROR_LOG_INTERVAL: Duration = Duration::from_secs(10);

/// Accepts one connection, however long it takes. Errors never end the listener: running
/// out of file descriptors (`EMFILE`, `ENFILE`) or memory for sockets is a passing state
/// (sessions close and free theirs), so the loop backs off (10 ms doubling to 1 s) and
/// tries again, and logs at most once per [`ACCEPT_ERROR_LOG_INTERVAL`]. Errors about one
/// failed connection (`ECONNABORTED` and the like) are retried at once.
pub async fn accept(listener: &TcpListener, errors: &mut AcceptErrors) -> (TcpStream, SocketAddr) {
    let mut backoff = Duration::from_millis(10);
    loop {
        match listener.accept().await {
            Ok(pair) => return pair,
            Err(e) => {
                let resource = is_resource_exhaustion(&e);
                let now = Instant::now();
                let due = errors
                    .last_logged
                    .is_none_or(|t| now.duration_since(t) >= ACCEPT_ERROR_LOG_INTERVAL);
                if due {
                    warn!(
                        cause = %e,
                        repeated = errors.suppressed,
                        "accept failed; still serving, retrying"
                    );
                    errors.last_logged = Some(now);
                    errors.suppressed = 0;
                } else {
                    errors.suppressed += 1;
                }
                if resource {
                    time::sleep(backoff).await;
                    backoff = (backoff * 2).min(Duration::from_secs(1));
                }
            }
        }
    }
}

fn is_resource_exhaustion(e: &std::io::Error) -> bool {
    use nix::errno::Errno;
    matches!(
        e.raw_os_error().map(Errno::from_raw),
        Some(Errno::EMFILE | Errno::ENFILE | Errno::ENOBUFS | Errno::ENOMEM)
    )
}
