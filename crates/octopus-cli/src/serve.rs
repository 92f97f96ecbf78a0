//! `octopus serve`: the server until SIGINT or SIGTERM.

use std::io::{IsTerminal, Write};
use std::process::ExitCode;

use anyhow::Context as _;
use tracing_subscriber::EnvFilter;

use crate::args::ServeArgs;

/// Runs the server until SIGINT or SIGTERM.
pub fn serve(args: ServeArgs) -> ExitCode {
    if let Err(e) = init_logging(args.log_level.as_deref()) {
        eprintln!("octopus: {e:#}");
        return ExitCode::from(2);
    }
    let config = match args.config() {
        Ok(config) => config,
        Err(e) => {
            eprintln!("octopus: {e}");
            return ExitCode::from(2);
        }
    };
    let mut evaluation_mode = None;
    if let (Some(suite), Some(results)) = (&args.evaluate, &args.results) {
        match evaluation(suite, results) {
            Ok(mode) => evaluation_mode = Some(mode),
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
    for entry in config.scenes.files() {
        tracing::info!(scene = %entry.name, file = %entry.origin, "scene file registered");
    }
    if let Some((_, legacy)) = args.legacy(&config) {
        if let Err(e) = legacy.validate(&config) {
            eprintln!("octopus: {e}");
            return ExitCode::from(2);
        }
    }
    raise_file_limit(config.max_connections);
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .on_thread_start(octopus_server::thread_priority::runtime_thread)
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("octopus: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    // The accept loop runs on this thread, inside `block_on`.
    octopus_server::thread_priority::runtime_thread();
    match runtime.block_on(serve_async(&args, config, evaluation_mode)) {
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

async fn serve_async(
    args: &ServeArgs,
    config: octopus_server::Config,
    evaluation: Option<octopus_server::evaluate::EvaluationMode>,
) -> anyhow::Result<()> {
    // Install the signal handlers before announcing the address: a client
    // (or test) may signal as soon as it reads the line, and a signal that
    // arrives before the handler exists would kill the process outright.
    let shutdown = shutdown_signal().context("cannot install signal handlers")?;
    let listener = tokio::net::TcpListener::bind((args.bind.as_str(), args.port))
        .await
        .with_context(|| format!("cannot listen on {}:{}", args.bind, args.port))?;
    let addr = listener.local_addr()?;
    let mut options = octopus_server::server::ServeOptions {
        evaluation,
        ..Default::default()
    };
    if let Some((port, legacy)) = args.legacy(&config) {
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
