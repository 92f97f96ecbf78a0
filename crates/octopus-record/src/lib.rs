//! # octopus-record
//!
//! Recordings of octopus arm episodes and their bit-for-bit replay.
//!
//! A recording is JSON Lines: a header with the full scene as used (after overrides), the
//! integrator and the clamp setting; then per episode a `reset` line (seed, options, the
//! observation) and one `step` line per action (the action as the env received it and every
//! output: observation, reward, terminated, truncated, info). [`replay()`] rebuilds the env
//! from the header, re-applies every action and compares every output with
//! [`f64::to_bits`].
//!
//! This is its own crate, not a module of octopus-sim, because it is about files: the
//! simulation stays free of I/O, while the server (which records), the CLI (which replays)
//! and the renderer (which re-simulates to draw) all depend on this one small unit.
//!
//! # Layout
//! - [`format`](mod@format): the line types and the format version.
//! - [`writer`]: [`Recorder`], on any `io::Write`.
//! - [`reader`]: [`Reader`], on any `io::BufRead`.
//! - [`replay`](mod@replay): [`replay()`] and its [`Verdict`].
//!
//! # Example
//! ```
//! use octopus_record::{replay, Header, Recorder, Verdict};
//! use octopus_sim::{Env, ResetOptions, Scene};
//! let mut env = Env::new(Scene::builtin("food")?)?;
//! let mut rec = Recorder::new(Vec::new(), &Header::new(&env, false))?;
//! rec.reset_env(&mut env, Some(1), &ResetOptions::default())?;
//! for _ in 0..3 {
//!     rec.step_env(&mut env, &vec![0.5; 36])?;
//! }
//! let file = rec.into_inner();
//! let verdict = replay(file.as_slice(), |_, _| {})?;
//! assert!(matches!(verdict, Verdict::Identical(s) if s.steps == 3));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod error;
pub mod format;
pub mod reader;
pub mod replay;
pub mod writer;

pub use error::RecordError;
pub use format::{Header, Line, ResetLine, StepLine, FORMAT_NAME, FORMAT_VERSION};
pub use reader::Reader;
pub use replay::{replay, Difference, Event, Field, Mismatch, Summary, Verdict};
pub use writer::Recorder;
