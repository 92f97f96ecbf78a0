//! A running `octopus serve` for the binary's end-to-end tests: started on port 0, its
//! addresses read from the lines it prints first. The one place in the Rust tests that parses
//! them (the Python side has `octopus_arm.spawn_server`).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

/// A running `octopus serve` and the addresses it printed; killed when dropped, so that a
/// failing test leaves no server behind.
pub struct Served {
    /// The server process.
    pub child: Child,
    /// The protocol v1 address (`listening on ADDR`, the first line).
    pub addr: String,
    /// The 2006 text protocol's address (`legacy listening on ADDR`, the second line) when
    /// `--legacy-port` was given.
    // Each test binary compiles this module; `cli` never starts a legacy port.
    #[allow(dead_code)]
    pub legacy: Option<String>,
}

impl Served {
    /// `octopus serve --port 0 ARGS`.
    pub fn start(args: &[&str]) -> Served {
        Served::start_with_env(args, &[])
    }

    /// `octopus serve --port 0 ARGS` with `env` added to its environment.
    pub fn start_with_env(args: &[&str], env: &[(&str, &str)]) -> Served {
        let mut child = Command::new(env!("CARGO_BIN_EXE_octopus"))
            .args(["serve", "--port", "0"])
            .args(args)
            .envs(env.iter().copied())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn octopus");
        let mut out = BufReader::new(child.stdout.take().expect("stdout"));
        let addr = address(&mut out, "listening on ");
        let legacy = args
            .contains(&"--legacy-port")
            .then(|| address(&mut out, "legacy listening on "));
        Served {
            child,
            addr,
            legacy,
        }
    }
}

/// The address on the next line, which must be `PREFIX ADDR`.
fn address(out: &mut impl BufRead, prefix: &str) -> String {
    let mut line = String::new();
    out.read_line(&mut line).expect("read a line of stdout");
    line.trim_end()
        .strip_prefix(prefix)
        .unwrap_or_else(|| panic!("expected `{prefix}ADDR`, got {line:?}"))
        .to_string()
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
