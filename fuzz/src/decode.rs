//! The `decode` target: arbitrary bytes, cut into lines as the framing does, through
//! `Request::parse`.

use crate::reply;
use octopus_protocol::{ErrorCode, Reply, Request};

/// Checks every UTF-8 line of `data` (lines that are not UTF-8 never reach the parser: the
/// framing refuses them, see the `frame` target).
pub fn run(data: &[u8]) {
    for raw in data.split(|&b| b == b'\n') {
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        if let Ok(line) = std::str::from_utf8(raw) {
            check(line);
        }
    }
}

/// One line: a parsed request must survive a serialize/parse round trip unchanged and carry
/// the line's id; a refused one must give a well-formed error reply with the right id.
pub fn check(line: &str) {
    let expected = reply::expected_id(line);
    match Request::parse(line) {
        Ok(request) => {
            assert_eq!(
                request.id.as_ref().map(|id| id.as_value()),
                expected.as_ref(),
                "parsed id differs from the line's: {line:?}"
            );
            // The server's request type doubles as the clients' builder (command/mod.rs), so
            // what it writes must read back as the same request.
            let text = serde_json::to_string(&request).expect("a parsed request serializes");
            let again = Request::parse(&text)
                .unwrap_or_else(|e| panic!("re-parsing {text} failed: {e:?} (from {line:?})"));
            let text_again = serde_json::to_string(&again).expect("serializes");
            assert_eq!(
                text, text_again,
                "request does not round-trip (from {line:?})"
            );
        }
        Err(e) => {
            assert_ne!(
                e.error.code,
                ErrorCode::Internal,
                "parse says internal: {e:?}"
            );
            let line_out = Reply::error(e.id, e.error).to_line();
            let obj = reply::check_line(&line_out);
            reply::check_id(&obj, expected.as_ref(), line);
        }
    }
}
