//! Line framing over a TCP stream, with a length cap.
//!
//! As in mini-redis, a [`Connection`] owns a read buffer and a buffered
//! writer. [`Connection::read_line`] returns the next complete line; a
//! partial line just means "read more" (`Ok(None)` from the internal
//! `parse_line`), never an error. Unlike mini-redis we cap the frame length,
//! because a peer that never sends `\n` would otherwise grow the buffer
//! without bound.

use crate::reply_spin::SpinGate;
use bytes::{Buf, BytesMut};
use std::io;
use std::sync::Arc;
use std::time::Instant;
use tokio::io::{AsyncReadExt, AsyncWriteExt, BufWriter};
use tokio::net::TcpStream;

/// Why no line could be read. `TooLarge` and `NotUtf8` are broken frames:
/// the caller replies and closes, because the stream position is lost.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The line exceeds the cap.
    #[error("request line is longer than {max} bytes")]
    TooLarge {
        /// The cap in bytes.
        max: usize,
    },
    /// The line is not valid UTF-8.
    #[error("request line is not valid UTF-8: {0}")]
    NotUtf8(#[from] std::str::Utf8Error),
    /// The socket failed.
    #[error("I/O error: {0}")]
    Io(#[from] io::Error),
}

/// The kernel send buffer each connection asks for (`SO_SNDBUF`; Linux doubles it for its
/// bookkeeping): replies a client has not read wait there, so this bounds them per connection
/// (kernel memory, and the unread output of a client that stopped reading, which the write
/// timeout then drops once a write blocks).
///
/// NOTE: left to autotuning (up to `net.ipv4.tcp_wmem`'s maximum, 4 MiB by default), a client
/// that shrank its receive buffer after connecting made loopback TCP drop its 64 KiB segments
/// and back off its retransmissions to tens of seconds: its requests then trickled in, every
/// reply fitted the growing send buffer, no write ever blocked, and the server kept a client
/// that never read for minutes (a test that expected the write timeout waited 120 s).
pub const SEND_BUFFER_BYTES: usize = 1024 * 1024;

/// The most of one reply line handed to the kernel before the writing task lets the
/// runtime's other tasks run (see [`Connection::write_line`]).
pub const WRITE_CHUNK: usize = 64 * 1024;

/// A framed connection: reads `\n`-terminated lines, writes lines.
#[derive(Debug)]
pub struct Connection {
    stream: BufWriter<TcpStream>,
    buffer: BytesMut,
    /// How many leading bytes of `buffer` are known to hold no `\n`, so a
    /// long line arriving in many reads is scanned once, not once per read.
    searched: usize,
    max_line: usize,
    /// Set by [`Connection::spin_for_replies`]: poll for the next request after a reply.
    spin: Option<Arc<SpinGate>>,
    /// When the last reply was flushed: a hot connection polls until a window after it.
    replied_at: Option<Instant>,
    /// Whether the last request came within the spin window of the reply before it.
    hot: bool,
    /// Whether the session wants the spin at all ([`Connection::set_spin_wanted`]).
    spin_wanted: bool,
    /// Replies are held back while a next request of at most this many bytes is already
    /// complete in `buffer` ([`Connection::hold_replies`]); 0: never.
    hold_limit: usize,
    /// Whether replies written are waiting in the writer, held back on purpose.
    held: bool,
    /// How many times the writer was flushed to the socket (for the tests).
    flushes: u64,
}

/// What a poll of the socket found (see [`Connection::spin_read`]).
enum Polled {
    Bytes,
    Closed,
    Nothing,
}

impl Connection {
    /// Wraps a socket; lines longer than `max_line` bytes are refused.
    pub fn new(socket: TcpStream, max_line: usize) -> Connection {
        // Replies are complete lines flushed at once; never hold them back to
        // coalesce (request/reply traffic is what Nagle's algorithm hurts).
        if let Err(e) = socket.set_nodelay(true) {
            tracing::debug!(cause = %e, "cannot set TCP_NODELAY");
        }
        if let Err(e) = socket2::SockRef::from(&socket).set_send_buffer_size(SEND_BUFFER_BYTES) {
            tracing::debug!(cause = %e, "cannot set SO_SNDBUF");
        }
        Connection {
            stream: BufWriter::new(socket),
            // 8 KiB covers a typical step request; big inline scenes grow it.
            buffer: BytesMut::with_capacity(8 * 1024),
            searched: 0,
            max_line,
            spin: None,
            replied_at: None,
            hot: true,
            spin_wanted: true,
            hold_limit: 0,
            held: false,
            flushes: 0,
        }
    }

    /// From now on, a reply written while the next request (of at most `limit` bytes) is
    /// already complete in the read buffer is held back in the writer, to go out with the
    /// replies after it; held replies go out as soon as the connection waits for anything:
    /// before it reads from the socket ([`Connection::read_line`] with no complete line
    /// left), while a request runs off this task ([`Connection::closed`]), on
    /// [`Connection::flush_held`], and on shutdown.
    ///
    /// NOTE: a client that pipelines gets its replies a write at a time instead of one
    /// `send` (and one wake-up of its reader) per reply, as Redis answers a pipeline; a
    /// held reply waits at most for the next request's first slice on this task (the
    /// executor's inline slice), since whatever goes to a worker lets `closed` flush.
    pub fn hold_replies(&mut self, limit: usize) {
        self.hold_limit = limit;
    }

    /// Whether the next request is complete in the read buffer and short enough to hold
    /// replies for.
    fn next_line_waiting(&self) -> bool {
        if self.hold_limit == 0 {
            return false;
        }
        let window = self.buffer.len().min(self.hold_limit.saturating_add(1));
        memchr::memchr(b'\n', &self.buffer[..window]).is_some()
    }

    /// Sends the replies held back (see [`Connection::hold_replies`]), if any.
    ///
    /// Cancel safe: what was written stays written, the rest stays held.
    pub async fn flush_held(&mut self) -> io::Result<()> {
        if self.held {
            self.flush().await?;
        }
        Ok(())
    }

    async fn flush(&mut self) -> io::Result<()> {
        self.stream.flush().await?;
        self.held = false;
        self.flushes += 1;
        self.replied_at = Some(Instant::now());
        Ok(())
    }

    /// From now on, after each reply, polls the socket for the next request for up to the
    /// gate's window when the gate allows it (see [`crate::reply_spin`]).
    pub fn spin_for_replies(&mut self, gate: Arc<SpinGate>) {
        self.spin = Some(gate);
    }

    /// Whether to spin for the next requests at all (it still needs the gate's turn).
    ///
    /// NOTE: not while the session's steps keep every core busy (a batch stepped in one
    /// part per core), for the reason the gate spins only with one session: on a 2-core
    /// machine the spinning thread holds a core that the parts want, and a step of theirs
    /// takes a millisecond or more, so the wake-up a spin saves is a few percent of it.
    /// Measured with `bench_batch --threads 2 --counts 8,64 --encoding f64`, 24 runs
    /// interleaved with the spinning build: median +3 % and +9 % at N = 64, +2 % and −2 % at
    /// N = 8, inside this host's noise (pair ratios 0.65–1.97), the same as switching the
    /// spin off (`--reply-spin-us 0`, +9 %). A single environment, a batch of 1, or any
    /// session on fewer simulation threads than cores leaves a core free, and spins as
    /// before.
    pub fn set_spin_wanted(&mut self, wanted: bool) {
        self.spin_wanted = wanted;
    }

    /// Reads the next line without its `\n` (and without a `\r` right before
    /// it). `Ok(None)` means the peer closed the connection; a partial line
    /// left at that point is dropped, since it can never be completed.
    ///
    /// Cancel safe: bytes read so far stay in the buffer, so this can sit in
    /// a `select!` next to the shutdown signal and the idle timer.
    pub async fn read_line(&mut self) -> Result<Option<String>, FrameError> {
        loop {
            if let Some(line) = self.parse_line()? {
                return Ok(Some(line));
            }
            self.flush_held().await?;
            let closed = match self.spin_read().await? {
                Polled::Bytes => continue,
                Polled::Closed => true,
                Polled::Nothing => 0 == self.stream.read_buf(&mut self.buffer).await?,
            };
            if closed {
                if !self.buffer.is_empty() {
                    tracing::debug!(bytes = self.buffer.len(), "peer closed with a partial line");
                }
                return Ok(None);
            }
            if let (Some(gate), Some(replied)) = (&self.spin, self.replied_at) {
                // NOTE: twice the window: what is measured here includes this thread's own
                // wake-up (30–80 µs on the 2-core guests), which the spin is there to save.
                self.hot = replied.elapsed() <= 2 * gate.window();
            }
        }
    }

    /// Polls the socket for what the client sends until the spin window after the last
    /// reply ends, if this connection is hot and the gate gives it the turn.
    ///
    /// NOTE: a plain non-blocking `recv` on the socket, not tokio's `try_read`: that one
    /// answers from the readiness the runtime last saw, which is only updated when a runtime
    /// thread polls for events, so it would not see the request arrive. Between polls the
    /// task yields: the runtime thread then runs its other tasks and polls for their events
    /// (with a zero timeout), so a spin holds up no other connection.
    async fn spin_read(&mut self) -> io::Result<Polled> {
        let (Some(gate), Some(replied)) = (self.spin.clone(), self.replied_at) else {
            return Ok(Polled::Nothing);
        };
        let until = replied + gate.window();
        if !self.spin_wanted || !self.hot || Instant::now() >= until {
            return Ok(Polled::Nothing);
        }
        let Some(_turn) = gate.enter() else {
            return Ok(Polled::Nothing);
        };
        let mut chunk = [0u8; 4096];
        loop {
            let read = {
                let socket = socket2::SockRef::from(self.stream.get_ref());
                io::Read::read(&mut &*socket, &mut chunk)
            };
            match read {
                Ok(0) => return Ok(Polled::Closed),
                Ok(n) => {
                    self.buffer.extend_from_slice(&chunk[..n]);
                    gate.note_caught();
                    return Ok(Polled::Bytes);
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
            if Instant::now() >= until {
                // Missed: the client is slower than the window; wait the usual way and
                // spin again only once a request comes within the window.
                self.hot = false;
                return Ok(Polled::Nothing);
            }
            tokio::task::yield_now().await;
        }
    }

    /// Changes the longest line accepted from now on (a batch's `step` lines can be longer
    /// than the default; an unauthenticated connection's are shorter).
    pub fn set_max_line(&mut self, max_line: usize) {
        self.max_line = max_line;
    }

    /// The longest line accepted now.
    pub fn max_line(&self) -> usize {
        self.max_line
    }

    /// Waits until the peer closes the connection (or it fails), reading what the peer sends
    /// meanwhile into the buffer for later [`Connection::read_line`] calls. Once the buffer
    /// holds more than a full line it stops reading and waits forever (the caller's other
    /// branch decides). For noticing, while a request runs, that its client has gone; it
    /// first sends the replies held back (they must not wait for the request).
    ///
    /// Cancel safe, like [`Connection::read_line`].
    pub async fn closed(&mut self) -> Closed {
        if self.flush_held().await.is_err() {
            return Closed::Failed;
        }
        loop {
            if self.buffer.len() > self.max_line.saturating_add(1) {
                return std::future::pending().await;
            }
            match self.stream.get_mut().read_buf(&mut self.buffer).await {
                Ok(0) => return Closed::EndOfFile,
                Err(_) => return Closed::Failed,
                Ok(_) => {}
            }
        }
    }

    /// Takes one complete line out of the buffer, if there is one.
    fn parse_line(&mut self) -> Result<Option<String>, FrameError> {
        // NOTE: memchr's SIMD search, not a byte loop: a batch's step line is megabytes,
        // scanned on the reactor thread that also serves other connections' light steps.
        let Some(pos) =
            memchr::memchr(b'\n', &self.buffer[self.searched..]).map(|p| p + self.searched)
        else {
            self.searched = self.buffer.len();
            // No terminator yet. Refuse as soon as the buffer can no longer
            // hold a legal line, instead of reading the rest of it.
            if self.buffer.len() > self.max_line {
                return Err(FrameError::TooLarge { max: self.max_line });
            }
            return Ok(None);
        };
        if pos > self.max_line {
            return Err(FrameError::TooLarge { max: self.max_line });
        }
        let raw = self.buffer.split_to(pos);
        self.buffer.advance(1); // the '\n'
        self.searched = 0;
        let raw = match raw.as_ref() {
            [head @ .., b'\r'] => head,
            all => all,
        };
        let line = std::str::from_utf8(raw)?;
        Ok(Some(line.to_owned()))
    }

    /// Writes one line (a `\n` is appended) and flushes it, unless it is held back for
    /// the replies after it ([`Connection::hold_replies`]).
    ///
    /// NOTE: the `\n` never goes out alone: it is appended to the line, whose last write
    /// always carries more than it. Written separately, a line longer than the write buffer
    /// left the lone `\n` waiting on Nagle's algorithm for the peer's delayed ACK (about
    /// 40 ms per large reply).
    ///
    /// A line longer than [`WRITE_CHUNK`] goes out a chunk at a time, and the task yields to
    /// the runtime's other tasks between chunks: over loopback a write runs the receiver's
    /// side of TCP too, so one `write` of a batch's multi-megabyte reply could keep its
    /// runtime thread from other connections' light steps for milliseconds.
    pub async fn write_line(&mut self, mut line: Vec<u8>) -> io::Result<()> {
        line.push(b'\n');
        let mut rest = &line[..];
        // `> WRITE_CHUNK + 1`: what is left for the last write is at least two bytes.
        while rest.len() > WRITE_CHUNK + 1 {
            let (chunk, tail) = rest.split_at(WRITE_CHUNK);
            self.stream.write_all(chunk).await?;
            rest = tail;
            tokio::task::yield_now().await;
        }
        self.stream.write_all(rest).await?;
        if self.next_line_waiting() {
            self.held = true;
            return Ok(());
        }
        self.flush().await
    }

    /// The socket, for per-connection TCP options (the legacy port's quick ACKs).
    pub fn socket(&self) -> &TcpStream {
        self.stream.get_ref()
    }

    /// Closes the sending side so the peer sees end of stream after the last
    /// reply, rather than a reset.
    pub async fn shutdown(&mut self) -> io::Result<()> {
        self.stream.shutdown().await
    }

    /// Closes gracefully: shuts down the sending side, then reads and drops
    /// whatever the peer still sends until it closes too, for at most `max`.
    ///
    /// NOTE: closing a socket that still has unread input makes the kernel
    /// send a reset, and the peer may then lose our last line (the
    /// `too_large` or `close` reply) before reading it. This "lingering
    /// close" is what HTTP servers do for the same reason.
    pub async fn linger(&mut self, max: std::time::Duration) {
        let _ = tokio::time::timeout(max, async {
            let _ = self.stream.shutdown().await;
            let mut scratch = [0u8; 8 * 1024];
            loop {
                match self.stream.get_mut().read(&mut scratch).await {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {}
                }
            }
        })
        .await;
    }
}

/// How [`Connection::closed`] saw the connection end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Closed {
    /// The peer sent end of file: it closed the socket, or only shut down its sending side
    /// (a half-close), which TCP does not let the server tell apart.
    EndOfFile,
    /// The connection failed (a reset): the peer is gone.
    Failed,
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::net::TcpListener;

    /// Two connected ends over loopback.
    async fn pair(max_line: usize) -> (Connection, Connection) {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (client, accepted) = tokio::join!(TcpStream::connect(addr), listener.accept());
        (
            Connection::new(accepted.unwrap().0, max_line),
            Connection::new(client.unwrap(), max_line),
        )
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn lines_longer_than_a_write_chunk_arrive_whole_and_in_order() {
        let (mut server, mut client) = pair(8 * WRITE_CHUNK).await;
        // Lengths either side of the chunk boundaries, with a byte per position that says
        // where it belongs, so a chunk lost, repeated or reordered changes the line.
        let lengths = [
            1,
            WRITE_CHUNK - 1,
            WRITE_CHUNK,
            WRITE_CHUNK + 1,
            3 * WRITE_CHUNK + 7,
        ];
        let lines: Vec<String> = lengths
            .iter()
            .map(|&n| (0..n).map(|i| char::from(b'a' + (i % 26) as u8)).collect())
            .collect();
        let sent = lines.clone();
        let writer = tokio::spawn(async move {
            for line in sent {
                server.write_line(line.into_bytes()).await.unwrap();
            }
        });
        for line in &lines {
            let got = client.read_line().await.unwrap().expect("a line");
            assert_eq!(got.len(), line.len());
            assert!(
                got == *line,
                "a line of {} bytes arrived changed",
                line.len()
            );
        }
        writer.await.unwrap();
    }

    /// Reads what the peer sent into `server`'s buffer until `done` holds (within a
    /// generous deadline), without taking lines out.
    async fn buffer_until(server: &mut Connection, done: impl Fn(&Connection) -> bool) {
        let deadline = Instant::now() + std::time::Duration::from_secs(120);
        while !done(server) {
            assert!(Instant::now() < deadline, "the peer's bytes never arrived");
            // `closed` reads into the buffer; the poll interval only bounds each wait.
            let poll = std::time::Duration::from_millis(10);
            let _ = tokio::time::timeout(poll, server.closed()).await;
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn replies_to_a_pipeline_go_out_in_one_write_and_in_order() {
        use std::io::{BufRead, Write};
        const LINES: usize = 64;
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let mut client = std::net::TcpStream::connect(addr).unwrap();
        let mut server = Connection::new(listener.accept().await.unwrap().0, 1024);
        server.hold_replies(1024);
        let pipeline: String = (0..LINES).map(|k| format!("{{\"id\":{k}}}\n")).collect();
        client.write_all(pipeline.as_bytes()).unwrap();
        // The whole pipeline in the read buffer first (on a loaded machine it may come in
        // several reads), so that every reply but the last has a request waiting after it.
        let len = pipeline.len();
        buffer_until(&mut server, |c| c.buffer.len() >= len).await;
        let peer = std::thread::spawn(move || {
            let mut reader = std::io::BufReader::new(client);
            (0..LINES)
                .map(|_| {
                    let mut reply = String::new();
                    reader.read_line(&mut reply).unwrap();
                    reply
                })
                .collect::<String>()
        });
        for _ in 0..LINES {
            let line = server.read_line().await.unwrap().expect("a line");
            server.write_line(line.into_bytes()).await.unwrap();
        }
        assert_eq!(peer.join().unwrap(), pipeline, "every reply, in order");
        assert_eq!(server.flushes, 1, "the replies went out together");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_held_reply_goes_out_while_the_next_request_runs() {
        use std::io::{BufRead, Write};
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let mut client = std::net::TcpStream::connect(addr).unwrap();
        let mut server = Connection::new(listener.accept().await.unwrap().0, 1024);
        server.hold_replies(1024);
        client.write_all(b"first\nsecond\n").unwrap();
        assert_eq!(server.read_line().await.unwrap().as_deref(), Some("first"));
        // Wait until the second line is in the buffer too (it was written with the first,
        // but may come in a second read), so that the reply is held.
        buffer_until(&mut server, Connection::next_line_waiting).await;
        server.write_line(b"FIRST".to_vec()).await.unwrap();
        assert!(server.held, "the reply waits for the request after it");
        assert_eq!(server.read_line().await.unwrap().as_deref(), Some("second"));
        // The second request now "runs"; the connection watches for the client's close,
        // and the client must get the first reply meanwhile, not after the second.
        let (got, read) = tokio::sync::oneshot::channel();
        let peer = std::thread::spawn(move || {
            let mut reply = String::new();
            std::io::BufReader::new(&client)
                .read_line(&mut reply)
                .unwrap();
            got.send(reply).unwrap();
            client
        });
        let reply = tokio::select! {
            closed = server.closed() => panic!("the client is still there: {closed:?}"),
            reply = tokio::time::timeout(std::time::Duration::from_secs(120), read) => reply,
        };
        assert_eq!(reply.expect("the held reply arrived").unwrap(), "FIRST\n");
        assert!(!server.held);
        drop(peer.join().unwrap());
    }

    /// A server end that spins for its client (the longest window, so that a loaded machine
    /// still lets the client answer within it now and then), and the client's end as a
    /// blocking socket for a thread of its own: a spin holds its runtime thread, so a
    /// client on the same runtime could be kept from its reply for the whole window.
    async fn spinning_pair() -> (
        Connection,
        std::net::TcpStream,
        Arc<SpinGate>,
        crate::exec::Executor,
    ) {
        let exec = crate::exec::Executor::start(1).unwrap();
        let gate = Arc::new(SpinGate::new(
            crate::reply_spin::MAX_REPLY_SPIN,
            exec.clone(),
        ));
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let client = std::net::TcpStream::connect(addr).unwrap();
        client.set_nodelay(true).unwrap();
        let mut server = Connection::new(listener.accept().await.unwrap().0, 1024);
        server.spin_for_replies(gate.clone());
        (server, client, gate, exec)
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_spinning_connection_reads_every_request_whole_and_catches_fast_ones() {
        use std::io::{BufRead, Write};
        let (mut server, client, gate, exec) = spinning_pair().await;
        // At least this many round trips, then on until the spin has caught a request (on a
        // loaded machine the client may miss the window many times in a row), for at most
        // the deadline: progress, not timing.
        const ROUNDS: usize = 300;
        let deadline = Instant::now() + std::time::Duration::from_secs(120);
        let peer_gate = gate.clone();
        let peer = std::thread::spawn(move || {
            let mut reader = std::io::BufReader::new(client.try_clone().unwrap());
            let mut writer = client;
            let mut k = 0;
            while k < ROUNDS || (peer_gate.caught() == 0 && Instant::now() < deadline) {
                let request = format!("{{\"id\":{k},\"pad\":\"{}\"}}\n", "x".repeat(k % 50));
                if k % 3 == 1 {
                    // In two writes: the spin may see the first half alone and must wait
                    // for the rest of the line.
                    let (head, tail) = request.as_bytes().split_at(request.len() / 2);
                    writer.write_all(head).unwrap();
                    std::thread::yield_now();
                    writer.write_all(tail).unwrap();
                } else {
                    writer.write_all(request.as_bytes()).unwrap();
                }
                let mut reply = String::new();
                reader.read_line(&mut reply).unwrap();
                assert_eq!(reply, request, "round {k}");
                k += 1;
            }
            k
        });
        let mut echoed = 0;
        while let Some(line) = server.read_line().await.unwrap() {
            server.write_line(line.into_bytes()).await.unwrap();
            echoed += 1;
        }
        let sent = peer.join().unwrap();
        assert_eq!(echoed, sent, "every request echoed once");
        assert!(
            gate.caught() > 0,
            "no request was caught by the spin in {sent} round trips"
        );
        exec.stop();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_client_that_closes_during_the_spin_ends_the_connection() {
        use std::io::{BufRead, Write};
        let (mut server, mut client, _gate, exec) = spinning_pair().await;
        client.write_all(b"{\"id\":1}\n").unwrap();
        assert_eq!(
            server.read_line().await.unwrap().as_deref(),
            Some("{\"id\":1}")
        );
        server.write_line(b"ok".to_vec()).await.unwrap();
        let peer = std::thread::spawn(move || {
            let mut reply = String::new();
            std::io::BufReader::new(&client)
                .read_line(&mut reply)
                .unwrap();
            assert_eq!(reply, "ok\n");
            drop(client);
        });
        let end = tokio::time::timeout(std::time::Duration::from_secs(120), server.read_line())
            .await
            .expect("the server end noticed the close");
        assert!(matches!(end, Ok(None)), "end of stream, got {end:?}");
        peer.join().unwrap();
        exec.stop();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_connection_whose_session_wants_no_spin_never_spins() {
        use std::io::{BufRead, Write};
        let (mut server, client, gate, exec) = spinning_pair().await;
        server.set_spin_wanted(false);
        // The client answers at once, as in the test above where the spin catches requests;
        // here none may be caught, and every request must still be read whole.
        const ROUNDS: usize = 200;
        let peer = std::thread::spawn(move || {
            let mut reader = std::io::BufReader::new(client.try_clone().unwrap());
            let mut writer = client;
            for k in 0..ROUNDS {
                let request = format!("{{\"id\":{k}}}\n");
                writer.write_all(request.as_bytes()).unwrap();
                let mut reply = String::new();
                reader.read_line(&mut reply).unwrap();
                assert_eq!(reply, request, "round {k}");
            }
        });
        let mut echoed = 0;
        while let Some(line) = server.read_line().await.unwrap() {
            server.write_line(line.into_bytes()).await.unwrap();
            echoed += 1;
        }
        peer.join().unwrap();
        assert_eq!(echoed, ROUNDS, "every request echoed once");
        assert_eq!(gate.caught(), 0, "a connection told not to spin must not");
        exec.stop();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_zero_window_never_spins() {
        let exec = crate::exec::Executor::start(1).unwrap();
        let gate = Arc::new(SpinGate::new(std::time::Duration::ZERO, exec.clone()));
        let (mut server, mut client) = pair(1024).await;
        server.spin_for_replies(gate.clone());
        for k in 0..50 {
            client
                .write_line(format!("{k}").into_bytes())
                .await
                .unwrap();
            let got = server.read_line().await.unwrap().expect("a line");
            assert_eq!(got, format!("{k}"));
            server.write_line(b"ok".to_vec()).await.unwrap();
            client.read_line().await.unwrap().expect("ok");
        }
        assert_eq!(gate.caught(), 0, "a zero window must never spin");
        exec.stop();
    }
}
