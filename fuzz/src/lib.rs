//! What the fuzz targets check, kept out of `fuzz_targets/` so each target is a two-line shim.
//!
//! - [`decode`]: one request line through `Request::parse`; a request round-trips, a refusal
//!   becomes a well-formed error reply.
//! - [`frame`]: bytes through the real `Connection` over loopback, compared with the framing
//!   rules of PROTOCOL.md (split at `\n`, drop one `\r`, UTF-8, length cap).
//! - [`session`]: request lines through the real command dispatch and simulation thread.
//!
//! Every check panics on failure: libFuzzer's panic hook turns that into a crash report.

pub mod decode;
pub mod frame;
pub mod reply;
pub mod session;
