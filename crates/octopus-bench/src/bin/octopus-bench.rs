//! `octopus-bench`: runs the octopus arm benchmarks without the `octopus` CLI.
//!
//! ```text
//! octopus-bench speed|accuracy|stability [--out DIR] [--quick]
//! ```
//!
//! Results go to standard output (a table) and to `DIR` (CSV and SVG; default `docs/bench`).
//! `--quick` runs a small version, to check that everything works. Build with `--release`.

use std::path::PathBuf;
use std::process::ExitCode;

use octopus_bench::{accuracy, speed, stability, AccuracyArgs, SpeedArgs, StabilityArgs};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: octopus-bench speed|accuracy|stability [--out DIR] [--quick]";
    let Some(what) = args.first() else {
        eprintln!("{usage}");
        return ExitCode::from(2);
    };
    let mut out = PathBuf::from("docs/bench");
    let mut quick = false;
    let mut rest = args[1..].iter();
    while let Some(a) = rest.next() {
        match a.as_str() {
            "--out" => match rest.next() {
                Some(d) => out = PathBuf::from(d),
                None => {
                    eprintln!("--out needs a directory\n{usage}");
                    return ExitCode::from(2);
                }
            },
            "--quick" => quick = true,
            other => {
                eprintln!("unknown argument {other:?}\n{usage}");
                return ExitCode::from(2);
            }
        }
    }
    let stdout = &mut std::io::stdout();
    let result = match what.as_str() {
        "speed" => {
            let a = if quick {
                SpeedArgs::quick()
            } else {
                SpeedArgs::default()
            };
            speed(&a, &out, stdout).map(drop)
        }
        "accuracy" => {
            let a = if quick {
                AccuracyArgs::quick()
            } else {
                AccuracyArgs::default()
            };
            accuracy(&a, &out, stdout).map(drop)
        }
        "stability" => {
            let a = if quick {
                StabilityArgs::quick()
            } else {
                StabilityArgs::default()
            };
            stability(&a, &out, stdout).map(drop)
        }
        other => {
            eprintln!("unknown benchmark {other:?}\n{usage}");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("octopus-bench: {e}");
            ExitCode::FAILURE
        }
    }
}
