//! Batched stepping throughput over loopback: environment steps per second
//! for batches of N environments, with the server's simulation threads
//! bounded to 1 and to 2 (`--sim-threads`).
//!
//! ```text
//! cargo build --release -p octopus-cli
//! cargo run --release -p octopus-server --example bench_batch -- \
//!     --bin target/release/octopus --threads 1,2 --counts 1,8,64 --seconds 2 --rounds 5
//! ```
//!
//! `--encoding f64` makes the batches with the compact encoding (PROTOCOL.md 4.12) and sends
//! the actions as one base64 string, as the Python client does.
//!
//! It starts one `BIN serve --port 0 --sim-threads T` per thread count and,
//! `--rounds` times over, for each N and each server in turn (interleaved, so
//! that a change in the machine's load hits every cell alike), makes a batch
//! of the scene (`food`), resets it, then sends batched `step`s of fixed
//! random actions for `--seconds` (after a warm-up); each cell reports the
//! best round. One request is in flight at a time, as for an agent
//! (`--depth 2` keeps two in flight). The client is Rust with the request line prepared once, so the
//! figures measure the server: parse, validate, step, build and write the
//! reply. Steps that `next_step` autoreset spent resetting are not counted,
//! as in Gymnasium's `benchmark_vector_step`. Prints a Markdown table.

use serde::Deserialize;
use serde_json::json;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Args {
    bin: String,
    threads: Vec<usize>,
    counts: Vec<usize>,
    seconds: f64,
    scene: String,
    depth: usize,
    rounds: usize,
    encoding: String,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        bin: "target/release/octopus".into(),
        threads: vec![1, 2],
        counts: vec![1, 8, 64],
        seconds: 5.0,
        scene: "food".into(),
        depth: 1,
        rounds: 3,
        encoding: "json".into(),
    };
    let list = |v: &str| -> Result<Vec<usize>, String> {
        v.split(',')
            .map(|x| x.trim().parse().map_err(|e| format!("{x:?}: {e}")))
            .collect()
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or(format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--bin" => args.bin = value,
            "--threads" => args.threads = list(&value)?,
            "--counts" => args.counts = list(&value)?,
            "--seconds" => args.seconds = value.parse().map_err(|e| format!("{e}"))?,
            "--scene" => args.scene = value,
            "--depth" => args.depth = value.parse().map_err(|e| format!("{e}"))?,
            "--rounds" => args.rounds = value.parse().map_err(|e| format!("{e}"))?,
            "--encoding" => args.encoding = value,
            other => return Err(format!("unknown flag {other}")),
        }
    }
    Ok(args)
}

/// The server process; killed on drop.
struct Server {
    child: Child,
    addr: String,
}

impl Server {
    fn start(bin: &str, threads: usize) -> Result<Server, String> {
        let mut child = Command::new(bin)
            .args(["serve", "--port", "0", "--log-level", "warn"])
            .args(["--sim-threads", &threads.to_string()])
            .stdout(Stdio::piped())
            .stdin(Stdio::null())
            .spawn()
            .map_err(|e| format!("cannot start {bin}: {e}"))?;
        let mut line = String::new();
        let stdout = child.stdout.take().ok_or("no stdout")?;
        BufReader::new(stdout)
            .read_line(&mut line)
            .map_err(|e| e.to_string())?;
        let addr = line
            .trim()
            .strip_prefix("listening on ")
            .ok_or(format!("unexpected first line {line:?}"))?
            .to_string();
        Ok(Server { child, addr })
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Only the end-of-episode flags of a step reply are read.
#[derive(Deserialize)]
struct StepReply {
    data: StepData,
}

#[derive(Deserialize)]
struct StepData {
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

struct Conn {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
    line: String,
}

impl Conn {
    fn open(addr: &str) -> Result<Conn, String> {
        let stream = TcpStream::connect(addr).map_err(|e| e.to_string())?;
        stream.set_nodelay(true).map_err(|e| e.to_string())?;
        let writer = stream.try_clone().map_err(|e| e.to_string())?;
        Ok(Conn {
            reader: BufReader::with_capacity(1 << 20, stream),
            writer,
            line: String::new(),
        })
    }

    fn send(&mut self, line: &[u8]) -> Result<(), String> {
        self.writer.write_all(line).map_err(|e| e.to_string())
    }

    fn recv(&mut self) -> Result<&str, String> {
        self.line.clear();
        self.reader
            .read_line(&mut self.line)
            .map_err(|e| e.to_string())?;
        if self.line.contains("\"error\"") {
            return Err(format!("error reply: {}", self.line.trim()));
        }
        Ok(&self.line)
    }

    fn request(&mut self, v: serde_json::Value) -> Result<serde_json::Value, String> {
        self.send(format!("{v}\n").as_bytes())?;
        serde_json::from_str(self.recv()?).map_err(|e| e.to_string())
    }
}

/// Environment steps per second of batches of `count` on `addr`.
fn measure(
    addr: &str,
    scene: &str,
    count: usize,
    seconds: f64,
    depth: usize,
    encoding: &str,
) -> Result<f64, String> {
    let mut c = Conn::open(addr)?;
    let made = c.request(
        json!({"type": "make", "data": {"scene": scene, "count": count, "encoding": encoding}}),
    )?;
    let n = made["data"]["spec"]["action_space"]["shape"][0]
        .as_u64()
        .ok_or("no action shape")? as usize;
    c.request(json!({"type": "reset", "data": {"seed": 1}}))?;
    // Fixed pseudo-random actions, one per environment, prepared once.
    let mut x: u64 = 0x2006;
    let actions: Vec<Vec<f64>> = (0..count)
        .map(|_| {
            (0..n)
                .map(|_| {
                    x = x
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    (x >> 11) as f64 / (1u64 << 53) as f64
                })
                .collect()
        })
        .collect();
    let line = if encoding == "json" {
        format!(
            "{}\n",
            json!({"type": "step", "data": {"actions": actions}})
        )
    } else {
        use base64::Engine;
        let bytes: Vec<u8> = actions
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let text = base64::engine::general_purpose::STANDARD.encode(bytes);
        format!("{}\n", json!({"type": "step", "data": {"actions": text}}))
    };
    let line = line.as_bytes();
    let mut done_before = vec![false; count];
    let mut round = |c: &mut Conn, count_steps: bool| -> Result<usize, String> {
        let reply: StepReply = serde_json::from_str(c.recv()?).map_err(|e| e.to_string())?;
        let mut stepped = 0;
        for (i, prev) in done_before.iter_mut().enumerate() {
            if !*prev {
                stepped += 1;
            }
            *prev = reply.data.terminated[i] || reply.data.truncated[i];
        }
        Ok(if count_steps { stepped } else { 0 })
    };
    for _ in 0..depth {
        c.send(line)?;
    }
    let warmup = Instant::now();
    while warmup.elapsed() < Duration::from_secs_f64(seconds / 5.0) {
        round(&mut c, false)?;
        c.send(line)?;
    }
    let start = Instant::now();
    let mut steps = 0usize;
    while start.elapsed() < Duration::from_secs_f64(seconds) {
        steps += round(&mut c, true)?;
        c.send(line)?;
    }
    let elapsed = start.elapsed().as_secs_f64();
    for _ in 0..depth {
        round(&mut c, false)?;
    }
    Ok(steps as f64 / elapsed)
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("bench_batch: {e}");
            std::process::exit(2);
        }
    };
    let mut servers = Vec::new();
    for &threads in &args.threads {
        match Server::start(&args.bin, threads) {
            Ok(s) => servers.push(s),
            Err(e) => {
                eprintln!("bench_batch: {e}");
                std::process::exit(1);
            }
        }
    }
    let mut table = vec![vec![0.0f64; args.threads.len()]; args.counts.len()];
    for round in 0..args.rounds {
        for (k, &count) in args.counts.iter().enumerate() {
            for (t, server) in servers.iter().enumerate() {
                let threads = args.threads[t];
                match measure(
                    &server.addr,
                    &args.scene,
                    count,
                    args.seconds,
                    args.depth,
                    &args.encoding,
                ) {
                    Ok(rate) => {
                        eprintln!(
                            "round {round}, threads {threads}, N {count}: {rate:.0} env-steps/s"
                        );
                        table[k][t] = table[k][t].max(rate);
                    }
                    Err(e) => {
                        eprintln!("bench_batch: threads {threads}, N {count}: {e}");
                        std::process::exit(1);
                    }
                }
            }
        }
    }
    let heads: Vec<String> = args
        .threads
        .iter()
        .map(|t| format!("{t} thread{}", if *t == 1 { "" } else { "s" }))
        .collect();
    let ratio = args.threads.len() >= 2;
    print!("| N | {} |", heads.join(" | "));
    println!("{}", if ratio { " ratio |" } else { "" });
    print!("|---|{}", "---|".repeat(heads.len()));
    println!("{}", if ratio { "---|" } else { "" });
    for (k, count) in args.counts.iter().enumerate() {
        let cells: Vec<String> = table[k].iter().map(|r| format!("{r:.0}")).collect();
        print!("| {count} | {} |", cells.join(" | "));
        if ratio {
            let last = table[k][args.threads.len() - 1];
            print!(" {:.2} |", last / table[k][0]);
        }
        println!();
    }
}
