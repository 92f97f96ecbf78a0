//! `close`: end the session.
//!
//! # Format
//!
//! ```text
//! {"id":9,"type":"close"}
//! {"id":9,"type":"close","data":{}}
//! ```
//!
//! The handler closes the connection after writing this reply
//! ([`super::Command::closes_connection`]).

use octopus_protocol::{Empty, ReplyBody};

/// The reply; closing is the handler's job.
pub(crate) fn apply() -> ReplyBody {
    ReplyBody::Close(Empty {})
}
