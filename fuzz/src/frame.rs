//! The `frame` target: bytes sent over a loopback socket into the server's real
//! [`Connection`], compared line by line with a model of the framing rules.

use octopus_server::connection::{Connection, FrameError};
use std::io::Write;
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::OnceLock;
use tokio::runtime::Runtime;

/// Longest input sent in one case. The whole input must fit the loopback socket buffers, so
/// the client can write it all before the server side starts reading.
pub const MAX_INPUT: usize = 16 * 1024;

/// What the framing should make of a byte stream.
#[derive(Debug, PartialEq, Eq)]
pub enum Outcome {
    /// These lines, then end of stream (a trailing partial line is dropped).
    Lines(Vec<String>),
    /// These lines, then a line over the cap.
    TooLarge(Vec<String>),
    /// These lines, then a line that is not UTF-8.
    NotUtf8(Vec<String>),
}

/// The framing rules of PROTOCOL.md section 2, written plainly: lines end at `\n`, one `\r`
/// before it is dropped, a line may be at most `max_line` bytes (a `\r` counts), and must be
/// UTF-8. A partial line longer than the cap is refused without waiting for its end.
pub fn model(data: &[u8], max_line: usize) -> Outcome {
    let mut lines = Vec::new();
    let mut rest = data;
    loop {
        let Some(pos) = rest.iter().position(|&b| b == b'\n') else {
            return if rest.len() > max_line {
                Outcome::TooLarge(lines)
            } else {
                Outcome::Lines(lines)
            };
        };
        if pos > max_line {
            return Outcome::TooLarge(lines);
        }
        let raw = &rest[..pos];
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        match std::str::from_utf8(raw) {
            Ok(s) => lines.push(s.to_owned()),
            Err(_) => return Outcome::NotUtf8(lines),
        }
        rest = &rest[pos + 1..];
    }
}

struct Loopback {
    runtime: Runtime,
    listener: TcpListener,
}

fn loopback() -> &'static Loopback {
    static LOOPBACK: OnceLock<Loopback> = OnceLock::new();
    LOOPBACK.get_or_init(|| Loopback {
        runtime: tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .build()
            .expect("tokio runtime"),
        listener: TcpListener::bind("127.0.0.1:0").expect("bind loopback"),
    })
}

/// Runs one case. The first byte picks the line cap (1..=256) so that short inputs reach the
/// `too_large` paths; the rest is the stream.
pub fn run(data: &[u8]) {
    let Some((&cap, stream)) = data.split_first() else {
        return;
    };
    if stream.len() > MAX_INPUT {
        return;
    }
    let max_line = usize::from(cap) + 1;
    let lb = loopback();
    let addr = lb.listener.local_addr().expect("local addr");
    let mut client = TcpStream::connect(addr).expect("connect");
    let (server_side, _) = lb.listener.accept().expect("accept");
    client.write_all(stream).expect("write");
    client.shutdown(Shutdown::Write).expect("shutdown");

    let actual = lb.runtime.block_on(async move {
        server_side.set_nonblocking(true).expect("nonblocking");
        let socket = tokio::net::TcpStream::from_std(server_side).expect("tokio socket");
        let mut conn = Connection::new(socket, max_line);
        let mut lines = Vec::new();
        loop {
            match conn.read_line().await {
                Ok(Some(line)) => lines.push(line),
                Ok(None) => return Outcome::Lines(lines),
                Err(FrameError::TooLarge { max }) => {
                    assert_eq!(max, max_line, "too_large names another cap");
                    return Outcome::TooLarge(lines);
                }
                Err(FrameError::NotUtf8(_)) => return Outcome::NotUtf8(lines),
                Err(FrameError::Io(e)) => panic!("loopback I/O failed: {e}"),
            }
        }
    });
    drop(client);
    assert_eq!(actual, model(stream, max_line), "max_line {max_line}");
}
