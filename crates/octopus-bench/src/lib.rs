//! # octopus-bench
//!
//! Benchmarks of the octopus arm simulation, as the library behind `octopus bench
//! speed|accuracy|stability` ([`run`]). Each entry point takes a plain args struct (with
//! [`Default`] settings: the ones `BENCHMARKS.md` reports), writes a table to the given writer,
//! CSV files and SVG plots to the given directory, and returns the numbers.
//!
//! # Layout
//! - [`speed()`]: actions per second of the built-in scenes and of generated arms, and the fitted
//!   exponent of cost against compartments.
//! - [`accuracy()`]: cost against error for every integrator over a sweep of steps or
//!   tolerances, on several action sequences, against a converged reference; RK4's observed
//!   order; the configuration with the fewest evaluations as accurate as the 2006 default.
//! - [`stability()`]: the largest stable step of each integrator on each scene, the arm's
//!   resonance, and long adversarial episodes.
//!
//! Benchmarks are not tests: nothing here asserts a timing.
//!
//! # Example
//! ```no_run
//! use octopus_bench::{speed, SpeedArgs};
//! let dir = std::env::temp_dir().join("octopus-bench");
//! let report = speed(&SpeedArgs::default(), &dir, &mut std::io::stdout())?;
//! println!("exponent {:.2}", report.exponent);
//! # Ok::<(), octopus_bench::BenchError>(())
//! ```
#![deny(missing_docs)]

pub mod accuracy;
mod common;
mod plot;
pub mod speed;
pub mod stability;

pub use accuracy::{accuracy, AccuracyArgs, AccuracyReport};
pub use common::{machine, BenchError};
pub use speed::{speed, SpeedArgs, SpeedReport};
pub use stability::{stability, StabilityArgs, StabilityReport};

use std::io::Write;
use std::path::Path;

/// The benchmarks of `octopus bench`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Benchmark {
    /// [`speed()`].
    Speed,
    /// [`accuracy()`].
    Accuracy,
    /// [`stability()`].
    Stability,
}

/// How [`run`] runs a benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunOptions {
    /// The small version of the benchmark (its `quick()` arguments), to check that everything
    /// works; otherwise the `Default` arguments that `BENCHMARKS.md` reports.
    pub quick: bool,
    /// Draw progress bars on standard error.
    pub progress: bool,
}

/// Runs one benchmark as `octopus bench` does: the table to `out`, CSV and SVG files into
/// `dir` (created if missing).
pub fn run(
    which: Benchmark,
    options: RunOptions,
    dir: &Path,
    out: &mut dyn Write,
) -> Result<(), BenchError> {
    fn pick<T>(quick: bool, small: fn() -> T, full: fn() -> T) -> T {
        if quick {
            small()
        } else {
            full()
        }
    }
    match which {
        Benchmark::Speed => {
            let mut a = pick(options.quick, SpeedArgs::quick, SpeedArgs::default);
            a.progress = options.progress;
            speed(&a, dir, out).map(drop)
        }
        Benchmark::Accuracy => {
            let mut a = pick(options.quick, AccuracyArgs::quick, AccuracyArgs::default);
            a.progress = options.progress;
            accuracy(&a, dir, out).map(drop)
        }
        Benchmark::Stability => {
            let mut a = pick(options.quick, StabilityArgs::quick, StabilityArgs::default);
            a.progress = options.progress;
            stability(&a, dir, out).map(drop)
        }
    }
}
