//! Errors that stop the server; the errors a client is told of are
//! [`octopus_protocol::ProtoError`]s.

/// Errors that stop the server (as opposed to errors reported to a client).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Socket I/O failed.
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    /// The configuration is unusable.
    #[error("invalid configuration: {0}")]
    Config(String),
}
