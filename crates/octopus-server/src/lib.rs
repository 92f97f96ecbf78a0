//! The octopus arm server: protocol v1 over TCP, one simulation per connection.
//!
//! Agents connect over TCP and exchange line-delimited JSON (see
//! `protocol/PROTOCOL.md` in the repository, which is normative). Each
//! connection is a session that owns its own [`octopus_sim::Env`]; the
//! CPU-bound simulation runs on a small pool of workers that serve every session fairly
//! and in short slices, so one big request never stalls the async reactor or the other
//! sessions, and every request is admitted against memory and CPU budgets first
//! (docs/ROBUSTNESS.md, "Resource governance").
//!
//! The layout follows tokio's mini-redis:
//!
//! - [`server`]: the accept loop ([`server::run`]) and the per-connection handler.
//! - [`listen`]: what the listeners share, and the accept loop's error handling.
//! - [`connection`]: line framing with a length cap.
//! - the wire types (requests, replies, errors, the compact encoding) are the
//!   `octopus-protocol` crate's, re-exported as [`protocol`].
//! - [`command`]: one module per command, each parsing and applying itself.
//! - [`session`]: a session's environment and the handle its connection works it through.
//! - [`exec`]: the executor: worker threads, a fair queue of sliced work, cancellation.
//! - [`thread_priority`]: what the server's threads ask of the OS scheduler.
//! - [`budget`]: memory budgets per session and per server.
//! - [`preauth`]: connections waiting to authenticate on a server with a token.
//! - [`escape`]: client-supplied text in log lines.
//! - [`action`]: a client's action, checked once where it enters.
//! - [`batch`]: several environments in one session, stepped together.
//! - [`shutdown`]: the broadcast shutdown signal.
//! - [`limits`]: every limit as a documented constant, plus [`Config`].
//! - [`evaluate`]: competition evaluation mode (suite, seeds, results log, scores).
//! - [`record`]: recording episodes into the operator's directory.
//! - [`disk_quota`]: the budget of bytes and files that recordings and the
//!   legacy reward logs share, and collision-free file names.
//!
//! ```no_run
//! # async fn demo() -> Result<(), octopus_server::Error> {
//! let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
//! octopus_server::server::run(listener, octopus_server::Config::default(), tokio::signal::ctrl_c()).await
//! # }
//! ```
#![deny(missing_docs)]

pub mod action;
pub mod batch;
pub mod budget;
pub mod command;
pub mod connection;
pub mod disk_quota;
pub mod error;
pub mod escape;
pub mod evaluate;
pub mod exec;
// Fault injection exists for tests only (this crate's dev-dependency on itself turns the feature
// on for test builds). An optimised build with it could end up deployed, so it is compiled into
// debug builds only: with the feature in a release build it is simply absent.
#[cfg(all(feature = "fault-injection", debug_assertions))]
pub mod fault;
pub mod legacy;
pub mod limits;
pub mod listen;
pub mod preauth;
pub mod record;
pub mod reply_spin;
pub mod server;
pub mod session;
pub mod shutdown;
pub mod thread_priority;

pub use error::Error;
pub use limits::Config;
pub use octopus_protocol::{ErrorCode, ProtoError, PROTOCOL_VERSION};
