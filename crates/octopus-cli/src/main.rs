//! `octopus`: the octopus arm command line.
//!
//! Parses arguments, sets up logging and hands over to the libraries:
//! [`octopus_server::server::run`] for `serve` (mini-redis `src/bin/server.rs`),
//! the simulation, the recorder, the renderer and the benchmarks for the
//! everyday jobs.
//!
//! Exit codes: 0 success, 1 runtime failure (e.g. the port is taken, a scene
//! file is bad for `validate`, `run` or `convert`), 2 bad usage (clap's own
//! errors, an unknown `--scene`, a bad scene file given to `serve`, a
//! non-loopback `--bind` without an access token, or an `OCTOPUS_SIMD` that
//! names no kernel build). A closed stdout counts as
//! success (ripgrep's rule).
#![deny(missing_docs)]

mod args;
mod convert;
mod policy;
mod progress;
mod run;
mod scene_files;
mod scenes;
mod serve;
mod validate;

use args::{Cli, Command};
use clap::Parser;
use std::io::Write;
use std::process::ExitCode;

// NOTE: with glibc's allocator a server that had served a big batch stayed at its peak
// resident size after the session closed; the memory budget counts what sessions hold, so
// the process should give back what they gave back. mimalloc does, once told to purge at
// once (`return_freed_memory`).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc's option numbers (`enum mi_option_e` of its mimalloc.h, the same in v2 and v3;
/// the Rust bindings name only some of them).
const MI_OPTION_ARENA_EAGER_COMMIT: std::ffi::c_int = 4;
const MI_OPTION_PURGE_DELAY: std::ffi::c_int = 15;

/// Makes mimalloc return freed pages to the system at once and commit its arenas on demand.
/// By default it purges freed pages a second later, but only when the thread that owns them
/// allocates again, so an idle server kept 220 MiB of four closed `arm-1000` batches; with
/// these settings it kept 12 MiB (tests/test_governance.py). The hot path allocates nothing
/// per step, so the extra system calls happen only when sessions come and go.
#[allow(unsafe_code)] // the one FFI call of the binary: mimalloc's option setter
fn return_freed_memory() {
    // SAFETY: plain setters of mimalloc's option table, called once before any other thread
    // exists. The current value is checked first, so that a mimalloc whose numbering differs
    // is left alone instead of having some other option changed.
    unsafe {
        let delay = libmimalloc_sys::mi_option_get(MI_OPTION_PURGE_DELAY);
        if delay == 10 || delay == 1000 {
            libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, 0);
            libmimalloc_sys::mi_option_set(MI_OPTION_ARENA_EAGER_COMMIT, 0);
        }
    }
}

fn main() -> ExitCode {
    return_freed_memory();
    let cli = Cli::parse();
    // The simulation ignores a cap it cannot read; a mistyped one is the user's to hear of.
    if let Err(e) = octopus_sim::Simd::env_cap() {
        eprintln!("octopus: {}: {e}", octopus_sim::SIMD_ENV);
        return ExitCode::from(2);
    }
    match cli.command {
        Command::Scenes(args) => outcome(scenes::list(&args)),
        Command::Run(args) => outcome(run::run(&args)),
        Command::Convert(args) => outcome(convert::convert(&args)),
        Command::Validate(args) => match validate::validate(&args) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::FAILURE,
            Err(e) => outcome(Err(e)),
        },
        Command::Serve(args) => serve::serve(*args),
        Command::Bench(args) => bench(&args),
        Command::EvaluateSummary(args) => evaluate_summary(&args.log),
        Command::EvaluateSeeds(args) => evaluate_seeds(&args),
        Command::Replay(args) => replay(&args),
        Command::Render(args) => render(&args),
    }
}

/// Replays a recording; exit 0 when identical, 1 on a mismatch or an unreadable file.
fn replay(args: &args::ReplayArgs) -> ExitCode {
    use octopus_record::Verdict;
    let file = match std::fs::File::open(&args.file) {
        Ok(f) => std::io::BufReader::new(f),
        Err(e) => {
            eprintln!("octopus: cannot open {}: {e}", args.file.display());
            return ExitCode::FAILURE;
        }
    };
    let name = args.file.display();
    match octopus_record::replay(file, |_, _| {}) {
        Ok(Verdict::Identical(s)) => {
            println!(
                "{name}: OK, {} environment(s), {} episode(s), {} steps replayed bit for bit",
                s.environments, s.episodes, s.steps
            );
            ExitCode::SUCCESS
        }
        Ok(Verdict::Mismatch(s, m)) => {
            println!("{name}: MISMATCH after {} identical steps: {m}", s.steps);
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("octopus: {name}: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Exit 0, or 1 with the error (a closed stdout is success).
fn outcome(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let broken_pipe = e
                .downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe);
            if broken_pipe {
                return ExitCode::SUCCESS;
            }
            eprintln!("octopus: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Renders a recording into `--out`, with a progress bar over the frames drawn.
fn render(args: &args::RenderArgs) -> ExitCode {
    use octopus_render::Progress;
    let options = octopus_render::RenderOptions {
        episode: args.episode,
        frames: args.frames,
        still: args.still,
        max_gif_frames: args.max_gif_frames,
        width: args.width,
    };
    let mut bar = indicatif::ProgressBar::hidden();
    let mut on_progress = |p: Progress| match p {
        Progress::Replayed { to_draw } => bar = progress::bar(to_draw as u64, "render"),
        Progress::Drew { drawn } => bar.set_position(drawn as u64),
    };
    let result =
        octopus_render::render_file_with(&args.file, &args.out, &options, &mut on_progress);
    bar.finish_and_clear();
    match result {
        Ok(report) => {
            // One line per file, except the PNG frames: one line for all of them.
            let is_frame = |p: &std::path::Path| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("frame-") && n.ends_with(".png"))
            };
            let mut text = String::new();
            let frames: Vec<_> = report.files.iter().filter(|p| is_frame(p)).collect();
            for path in report.files.iter().filter(|p| !is_frame(p)) {
                text.push_str(&format!("wrote {}\n", path.display()));
            }
            if let (Some(first), Some(last)) = (frames.first(), frames.last()) {
                text.push_str(&format!(
                    "wrote {} frames {} .. {}\n",
                    frames.len(),
                    first.display(),
                    last.display()
                ));
            }
            match std::io::stdout().lock().write_all(text.as_bytes()) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => io_exit(&e),
            }
        }
        Err(e) => {
            eprintln!("octopus: {}: {e}", args.file.display());
            ExitCode::FAILURE
        }
    }
}

/// Prints the score tables of a results log; a log without a single valid line is an error.
fn evaluate_summary(path: &std::path::Path) -> ExitCode {
    use octopus_server::evaluate::{log::parse_log, score::summarize};
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) => {
            eprintln!("octopus: cannot read {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
    };
    // Parsed in chunks of lines, so that a big log shows its progress.
    const CHUNK: usize = 4096;
    let all: Vec<&str> = text.lines().collect();
    let bar = progress::bar(all.len() as u64, "reading");
    let (mut lines, mut bad) = (Vec::new(), Vec::new());
    for (k, chunk) in all.chunks(CHUNK).enumerate() {
        let (ok, torn) = parse_log(&chunk.join("\n"));
        lines.extend(ok);
        bad.extend(torn.into_iter().map(|n| n + k * CHUNK));
        bar.inc(chunk.len() as u64);
    }
    bar.finish_and_clear();
    for n in &bad {
        eprintln!(
            "octopus: {}:{n}: not a results line (torn by a crash?); skipped",
            path.display()
        );
    }
    if lines.is_empty() {
        eprintln!(
            "octopus: {}: no results lines ({} unreadable line(s)): not a results log of \
             `octopus serve --evaluate`, or empty",
            path.display(),
            bad.len()
        );
        return ExitCode::FAILURE;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(summarize(&lines).as_bytes()) {
        return io_exit(&e);
    }
    ExitCode::SUCCESS
}

/// Prints the suite's seeds, or checks a results log against them.
fn evaluate_seeds(args: &args::SeedsArgs) -> ExitCode {
    use octopus_server::evaluate::{log::read_log, suite::Suite, verify};
    let suite = match Suite::load(&args.suite) {
        Ok(suite) => suite,
        Err(e) => {
            eprintln!("octopus: {e}");
            return ExitCode::from(2);
        }
    };
    let mut out = std::io::stdout().lock();
    let Some(log) = &args.check else {
        let mut text = String::from("scene\tepisode\tseed\tseed_hash\n");
        for row in verify::seed_table(&suite) {
            text.push_str(&format!(
                "{}\t{}\t{}\t{}\n",
                row.scene, row.episode, row.seed, row.seed_hash
            ));
        }
        return match out.write_all(text.as_bytes()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => io_exit(&e),
        };
    };
    let (lines, bad) = match read_log(log) {
        Ok(read) => read,
        Err(e) => {
            eprintln!("octopus: cannot read {}: {e}", log.display());
            return ExitCode::FAILURE;
        }
    };
    let check = verify::check_log(&suite, &lines);
    let mut text = String::new();
    for m in &check.mismatches {
        text.push_str(&format!("{}: {m}\n", log.display()));
    }
    text.push_str(&format!(
        "{}: {} episode(s) match suite {:?}, {} do not, {} of other suites, {} unreadable line(s)\n",
        log.display(),
        check.matched,
        suite.name,
        check.mismatches.len(),
        check.other_suites,
        bad.len()
    ));
    if let Err(e) = out.write_all(text.as_bytes()) {
        return io_exit(&e);
    }
    if check.mismatches.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// Runs one benchmark of the octopus-bench library into `--out` (default: a directory in
/// the system's temporary directory, never the committed `docs/bench`).
fn bench(args: &args::BenchArgs) -> ExitCode {
    use octopus_bench::{Benchmark, RunOptions};
    let which = match args.which {
        args::BenchKind::Speed => Benchmark::Speed,
        args::BenchKind::Accuracy => Benchmark::Accuracy,
        args::BenchKind::Stability => Benchmark::Stability,
    };
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("octopus-bench"));
    let options = RunOptions {
        quick: args.quick,
        progress: progress::wanted(),
    };
    match octopus_bench::run(which, options, &dir, &mut std::io::stdout()) {
        Ok(()) => {
            println!("results (CSV, SVG) in {}", dir.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("octopus: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Exit code of an I/O error on stdout: a closed pipe is success.
pub(crate) fn io_exit(e: &std::io::Error) -> ExitCode {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        ExitCode::SUCCESS
    } else {
        eprintln!("octopus: {e}");
        ExitCode::FAILURE
    }
}
