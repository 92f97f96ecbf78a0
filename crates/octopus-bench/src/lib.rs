//! # octopus-bench
//!
//! Benchmarks of the octopus arm simulation, as a library the `octopus` CLI calls (`octopus
//! bench speed|accuracy|stability`) and a small binary, `octopus-bench`, that runs them on its
//! own. Each entry point takes a plain args struct (with [`Default`] settings: the ones
//! `BENCHMARKS.md` reports), writes a table to the given writer, CSV files and SVG plots to the
//! given directory, and returns the numbers.
//!
//! # Layout
//! - [`speed()`]: actions per second of the built-in scenes and of generated arms, and the fitted
//!   exponent of cost against compartments.
//! - [`accuracy()`]: run time against error for every integrator over a sweep of steps or
//!   tolerances, against a converged reference; RK4's observed order; the fastest
//!   configuration as accurate as the 2006 default.
//! - [`stability()`]: the largest stable step of each integrator on each scene, the arm's
//!   resonance, and long adversarial episodes.
//!
//! Benchmarks are not tests: nothing here asserts a timing.
//!
//! # Example
//! ```no_run
//! use octopus_bench::{speed, SpeedArgs};
//! let report = speed(&SpeedArgs::default(), std::path::Path::new("docs/bench"), &mut std::io::stdout())?;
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
