//! `octopus`: the octopus arm command line.
//!
//! Parses arguments, sets up logging and hands over to
//! [`octopus_server::server::run`] (mini-redis `src/bin/server.rs`).
//! Exit codes: 0 success, 1 runtime failure (e.g. the port is taken),
//! 2 bad usage (clap's own errors, an unknown `--scene`, or a non-loopback
//! `--bind` without an access token).
#![deny(missing_docs)]

mod args;

use anyhow::Context as _;
use args::{Cli, Command, ServeArgs};
use clap::Parser;
use std::io::{IsTerminal, Write};
use std::process::ExitCode;
use tracing_subscriber::EnvFilter;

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
    match cli.command {
        Command::Scenes => {
            let mut out = std::io::stdout().lock();
            for name in octopus_sim::BUILTIN_SCENES {
                if let Err(e) = writeln!(out, "{name}") {
                    return io_exit(&e);
                }
            }
            ExitCode::SUCCESS
        }
        Command::Serve(args) => serve(*args),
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

/// Renders a recording into `--out`.
fn render(args: &args::RenderArgs) -> ExitCode {
    let options = octopus_render::RenderOptions {
        episode: args.episode,
        frames: args.frames,
        still: args.still,
        max_gif_frames: args.max_gif_frames,
        width: args.width,
    };
    match octopus_render::render_file(&args.file, &args.out, &options) {
        Ok(report) => {
            for path in &report.files {
                println!("wrote {}", path.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("octopus: {}: {e}", args.file.display());
            ExitCode::FAILURE
        }
    }
}

/// Loads the suite and opens the results log for `serve --evaluate`.
fn evaluation(
    suite: &std::path::Path,
    results: &std::path::Path,
) -> anyhow::Result<octopus_server::evaluate::EvaluationMode> {
    use octopus_server::evaluate::{log::ResultsLog, suite::Suite, Evaluation, EvaluationMode};
    let suite = Suite::load(suite)?;
    let log = ResultsLog::open(results)?;
    tracing::info!(
        suite = %suite.name,
        scenes = suite.scenes.len(),
        episodes = suite.total_episodes(),
        results = %results.display(),
        "evaluation mode"
    );
    let eval = Evaluation::new(suite, log, Box::new(std::io::stdout()))?;
    Ok(EvaluationMode(std::sync::Arc::new(eval)))
}

/// Prints the score tables of a results log.
fn evaluate_summary(path: &std::path::Path) -> ExitCode {
    use octopus_server::evaluate::{log::read_log, score::summarize};
    let (lines, bad) = match read_log(path) {
        Ok(read) => read,
        Err(e) => {
            eprintln!("octopus: cannot read {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
    };
    for n in &bad {
        eprintln!(
            "octopus: {}:{n}: not a results line (torn by a crash?); skipped",
            path.display()
        );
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

/// Runs one benchmark of the octopus-bench library.
fn bench(args: &args::BenchArgs) -> ExitCode {
    use octopus_bench::{AccuracyArgs, SpeedArgs, StabilityArgs};
    let out = &mut std::io::stdout();
    let result = match args.which {
        args::BenchKind::Speed => {
            let a = if args.quick {
                SpeedArgs::quick()
            } else {
                SpeedArgs::default()
            };
            octopus_bench::speed(&a, &args.out, out).map(drop)
        }
        args::BenchKind::Accuracy => {
            let a = if args.quick {
                AccuracyArgs::quick()
            } else {
                AccuracyArgs::default()
            };
            octopus_bench::accuracy(&a, &args.out, out).map(drop)
        }
        args::BenchKind::Stability => {
            let a = if args.quick {
                StabilityArgs::quick()
            } else {
                StabilityArgs::default()
            };
            octopus_bench::stability(&a, &args.out, out).map(drop)
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("octopus: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Raises the soft limit on open files to the hard limit, as servers do: each session
/// holds a socket (and a recording file), and the default soft limit (often 1024) is below
/// what `--max-connections` allows. The server survives running out (its accept loop backs
/// off), but it should not run out early; warn when even the hard limit is tight.
fn raise_file_limit(max_connections: usize) {
    use nix::sys::resource::{getrlimit, setrlimit, Resource};
    let Ok((soft, hard)) = getrlimit(Resource::RLIMIT_NOFILE) else {
        return;
    };
    if soft < hard && setrlimit(Resource::RLIMIT_NOFILE, hard, hard).is_err() {
        tracing::warn!(soft, hard, "cannot raise the open-file limit");
    }
    let limit = getrlimit(Resource::RLIMIT_NOFILE).map_or(soft, |(s, _)| s);
    // A session can hold its socket and a recording; the listeners, logs and runtime
    // need some more.
    let needed = 2 * max_connections as u64 + 64;
    if limit < needed {
        tracing::warn!(
            open_file_limit = limit,
            max_connections,
            "the open-file limit is low for --max-connections: connections beyond it wait \
             (the accept loop backs off) until sessions close"
        );
    }
}

/// Runs the server until SIGINT or SIGTERM.
fn serve(args: ServeArgs) -> ExitCode {
    if let Err(e) = init_logging(args.log_level.as_deref()) {
        eprintln!("octopus: {e:#}");
        return ExitCode::from(2);
    }
    let mut config = match args.config() {
        Ok(config) => config,
        Err(e) => {
            eprintln!("octopus: {e}");
            return ExitCode::from(2);
        }
    };
    if let (Some(suite), Some(results)) = (&args.evaluate, &args.results) {
        match evaluation(suite, results) {
            Ok(mode) => config.evaluation = Some(mode),
            Err(e) => {
                eprintln!("octopus: {e:#}");
                return ExitCode::from(2);
            }
        }
    }
    if let Err(e) = config.validate() {
        eprintln!("octopus: {e}");
        return ExitCode::from(2);
    }
    if let Some((_, legacy)) = args.legacy() {
        if let Err(e) = legacy.validate(&config) {
            eprintln!("octopus: {e}");
            return ExitCode::from(2);
        }
    }
    raise_file_limit(config.max_connections);
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("octopus: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(serve_async(&args, config)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // A closed stdout (e.g. `octopus serve | head -1`) is not a failure.
            if let Some(io) = e.downcast_ref::<std::io::Error>() {
                if io.kind() == std::io::ErrorKind::BrokenPipe {
                    return ExitCode::SUCCESS;
                }
            }
            eprintln!("octopus: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn serve_async(args: &ServeArgs, config: octopus_server::Config) -> anyhow::Result<()> {
    // Install the signal handlers before announcing the address: a client
    // (or test) may signal as soon as it reads the line, and a signal that
    // arrives before the handler exists would kill the process outright.
    let shutdown = shutdown_signal().context("cannot install signal handlers")?;
    let listener = tokio::net::TcpListener::bind((args.bind.as_str(), args.port))
        .await
        .with_context(|| format!("cannot listen on {}:{}", args.bind, args.port))?;
    let addr = listener.local_addr()?;
    let mut options = octopus_server::server::ServeOptions::default();
    if let Some((port, legacy)) = args.legacy() {
        let listener = tokio::net::TcpListener::bind((args.bind.as_str(), port))
            .await
            .with_context(|| format!("cannot listen on {}:{port} (legacy)", args.bind))?;
        options.legacy = Some(octopus_server::legacy::LegacyListener {
            listener,
            config: legacy,
        });
    }
    // Scripts and tests read the port from this line (`--port 0`), so it
    // comes first and is flushed at once; the legacy address comes second.
    {
        let mut out = std::io::stdout().lock();
        writeln!(out, "listening on {addr}")?;
        if let Some(legacy) = &options.legacy {
            writeln!(out, "legacy listening on {}", legacy.listener.local_addr()?)?;
        }
        out.flush()?;
    }
    octopus_server::server::run_with(listener, config, shutdown, options).await?;
    Ok(())
}

/// Registers SIGINT and SIGTERM now and returns a future that completes on
/// the first of them.
#[cfg(unix)]
fn shutdown_signal() -> std::io::Result<impl std::future::Future<Output = ()>> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut interrupt = signal(SignalKind::interrupt())?;
    let mut terminate = signal(SignalKind::terminate())?;
    Ok(async move {
        tokio::select! {
            _ = interrupt.recv() => tracing::info!("received SIGINT"),
            _ = terminate.recv() => tracing::info!("received SIGTERM"),
        }
    })
}

/// Ctrl-C only where there are no Unix signals.
#[cfg(not(unix))]
fn shutdown_signal() -> std::io::Result<impl std::future::Future<Output = ()>> {
    Ok(async {
        if tokio::signal::ctrl_c().await.is_ok() {
            tracing::info!("received Ctrl-C");
        }
    })
}

/// Logs to stderr; `--log-level` wins over RUST_LOG, and `info` is the default.
fn init_logging(level: Option<&str>) -> anyhow::Result<()> {
    let filter = match level {
        Some(level) => {
            EnvFilter::try_new(level).with_context(|| format!("invalid --log-level {level:?}"))?
        }
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // Colour codes only help a person at a terminal, not a log file.
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    Ok(())
}

fn io_exit(e: &std::io::Error) -> ExitCode {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        ExitCode::SUCCESS
    } else {
        eprintln!("octopus: {e}");
        ExitCode::FAILURE
    }
}
