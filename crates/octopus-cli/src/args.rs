//! Command-line arguments of `octopus` (clap derive).
//!
//! Two stages, as in ripgrep: clap only checks the shape of the flags here; turning them into
//! a server configuration ([`ServeArgs::config`]) reads the operator's scene files and checks
//! what clap cannot.

use crate::scene_files::{self, Loader};
use clap::{Args, Parser, Subcommand};
use octopus_server::budget::{default_max_memory, default_max_session_memory};
use octopus_server::disk_quota::{default_share, DiskLimits, DiskQuota, DEFAULT_RECORD_MAX_FILES};
use octopus_server::legacy::LegacyConfig;
use octopus_server::limits::{
    default_sim_threads, AccessToken, DEFAULT_AUTH_TIMEOUT_S, DEFAULT_BIND, DEFAULT_IDLE_TIMEOUT_S,
    DEFAULT_LEGACY_SCENE, DEFAULT_MAX_BATCH, DEFAULT_MAX_COMPARTMENTS, DEFAULT_MAX_CONNECTIONS,
    DEFAULT_MAX_FOOD, DEFAULT_MAX_STEP_SECONDS, DEFAULT_MAX_TARGETS, DEFAULT_MAX_UNAUTHENTICATED,
    DEFAULT_PORT, DEFAULT_SHUTDOWN_GRACE_S, DEFAULT_WRITE_TIMEOUT_S, TOKEN_ENV,
};
use octopus_server::reply_spin::{DEFAULT_REPLY_SPIN, MAX_REPLY_SPIN};
use octopus_server::thread_priority::WorkerPriority;
use octopus_server::Config;
use octopus_sim::Variant;
use std::net::IpAddr;
use std::time::Duration;

/// The octopus arm: a networked 2-D arm simulation for reinforcement learning.
#[derive(Debug, Parser)]
#[command(
    name = "octopus",
    version,
    about,
    long_about = None,
    after_help = "Environment: OCTOPUS_SIMD=portable|avx2|avx512 caps which compiled copy of the \
                  force kernels runs (default: the widest the processor has; all give the same \
                  bits)."
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Serve the simulation over TCP (line-delimited JSON, protocol v1).
    Serve(Box<ServeArgs>),
    /// List every scene name (built-ins, the arm-N family, and the scene files given), one per
    /// line: the name, a tab, what it is.
    Scenes(ScenesArgs),
    /// Play episodes of a scene in this process with a simple policy and print their returns.
    Run(RunArgs),
    /// Convert a scene file (TOML, JSON or 2006 XML) to TOML or JSON on stdout.
    Convert(ConvertArgs),
    /// Check scene files (or every scene file in a directory): exit 1 if any is bad, with the
    /// first error of each bad file.
    Validate(ValidateArgs),
    /// Run a benchmark (build with --release): results on stdout, CSV and SVG in --out.
    Bench(BenchArgs),
    /// Print the score table of every agent run in an evaluation results log.
    EvaluateSummary(SummaryArgs),
    /// After a competition, with the secret revealed: print every episode's seed and its hash,
    /// or check a results log against them (exit 1 on any mismatch).
    EvaluateSeeds(SeedsArgs),
    /// Re-simulate a recording and check every output bit for bit (exit 1 on the first
    /// mismatch or an unreadable file).
    Replay(ReplayArgs),
    /// Draw a recording: an animated GIF, an SVG still, a reward plot, optionally PNG frames.
    Render(RenderArgs),
}

/// The model variant named on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum VariantArg {
    /// The 2006 physics description, word for word.
    Described,
    /// What the 2006 Java program computed.
    Legacy,
}

/// What the simulation workers yield to, named on the command line
/// (`octopus_server::thread_priority::WorkerPriority`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WorkerPriorityArg {
    /// `nice` +10: a normal thread gets about nine tenths of a contended core; heavy work
    /// still progresses beside other busy processes.
    Low,
    /// `SCHED_IDLE`: heavy work runs only on CPU time nothing else wants, and yields at once
    /// to light requests and clients; for servers whose clients compete (docs/ROBUSTNESS.md).
    /// Beside another CPU-bound process, heavy work all but stops.
    Idle,
    /// The same priority as the rest of the server.
    Normal,
}

impl From<WorkerPriorityArg> for WorkerPriority {
    fn from(p: WorkerPriorityArg) -> WorkerPriority {
        match p {
            WorkerPriorityArg::Low => WorkerPriority::Low,
            WorkerPriorityArg::Idle => WorkerPriority::Idle,
            WorkerPriorityArg::Normal => WorkerPriority::Normal,
        }
    }
}

impl From<VariantArg> for Variant {
    fn from(v: VariantArg) -> Variant {
        match v {
            VariantArg::Described => Variant::Described,
            VariantArg::Legacy => Variant::Legacy,
        }
    }
}

/// Flags of `octopus scenes`.
#[derive(Debug, Args)]
pub struct ScenesArgs {
    /// Also list the scenes of every scene file in this directory, as `serve --scenes DIR`
    /// registers them (repeatable).
    #[arg(long, value_name = "DIR")]
    pub scenes: Vec<std::path::PathBuf>,
}

/// Flags of `octopus run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// A scene name (built-in or arm-N) or a scene file (.toml, .json, .xml).
    #[arg(value_name = "SCENE|FILE")]
    pub scene: String,
    /// Episodes to play.
    #[arg(long, default_value_t = 1, value_parser = at_least_one_u64)]
    pub episodes: u64,
    /// Seed of the first episode; later episodes are the next episodes of it (as protocol v1's
    /// `reset` without a seed). The random policy draws from it too.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The actions: `zero`, `one`, `random` (uniform in [0, 1]), `constant:X`, or `wave` (a
    /// contraction wave running from base to tip).
    #[arg(long, default_value = "random", value_parser = crate::policy::Policy::parse)]
    pub policy: crate::policy::Policy,
    /// Model variant, replacing the scene's (a 2006 XML file is otherwise `described`).
    #[arg(long, value_enum)]
    pub variant: Option<VariantArg>,
    /// Stop each episode after this many actions even before its time limit.
    #[arg(long, value_parser = at_least_one_u64)]
    pub max_steps: Option<u64>,
    /// Write the episodes as a recording (JSON Lines), for `octopus replay` and
    /// `octopus render`; an existing file is replaced.
    #[arg(long, value_name = "FILE")]
    pub record: Option<std::path::PathBuf>,
}

/// The formats `octopus convert` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OutputFormat {
    /// The scene type as TOML.
    Toml,
    /// The scene type as JSON (the inline scene of protocol v1's `make`).
    Json,
}

/// Flags of `octopus convert`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// The scene file (.toml, .json or .xml; the extension says which).
    pub file: std::path::PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "toml")]
    pub to: OutputFormat,
    /// Model variant of the output (a 2006 XML file is otherwise read as `described`; TOML
    /// and JSON keep theirs).
    #[arg(long, value_enum)]
    pub variant: Option<VariantArg>,
    /// The scene's name in the output [default: the file stem].
    #[arg(long)]
    pub name: Option<String>,
    /// Write to this file instead of stdout.
    #[arg(long, short)]
    pub out: Option<std::path::PathBuf>,
}

/// Flags of `octopus validate`.
#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Scene files, or directories whose scene files are all checked together (as `serve
    /// --scenes DIR` would register them).
    #[arg(required = true, value_name = "FILE|DIR")]
    pub paths: Vec<std::path::PathBuf>,
}

/// Flags of `octopus replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording (JSON Lines, as written by `octopus serve --record-dir`).
    pub file: std::path::PathBuf,
}

/// Flags of `octopus render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The recording.
    pub file: std::path::PathBuf,
    /// Output directory (created if missing).
    #[arg(long, default_value = "render")]
    pub out: std::path::PathBuf,
    /// Which episode of the recording, from 1.
    #[arg(long, default_value_t = 1)]
    pub episode: u64,
    /// Also write every frame as a PNG.
    #[arg(long)]
    pub frames: bool,
    /// The frame (0 = after the reset) to write as SVG and PNG still; default: the last.
    #[arg(long)]
    pub still: Option<usize>,
    /// Most frames in the animation (the episode is subsampled evenly to fit).
    #[arg(long, default_value_t = 120)]
    pub max_gif_frames: usize,
    /// Frame width in pixels (the height follows the scene's aspect ratio).
    #[arg(long, default_value_t = 800)]
    pub width: u32,
}

/// Flags of `octopus evaluate-seeds`.
#[derive(Debug, Args)]
pub struct SeedsArgs {
    /// The suite file (its secret must be readable, as for `serve --evaluate`).
    pub suite: std::path::PathBuf,
    /// Check this results log instead of printing the seeds.
    #[arg(long, value_name = "LOG")]
    pub check: Option<std::path::PathBuf>,
}

/// Flags of `octopus evaluate-summary`.
#[derive(Debug, Args)]
pub struct SummaryArgs {
    /// The results log written by `octopus serve --evaluate SUITE --results LOG`.
    pub log: std::path::PathBuf,
}

/// Flags of `octopus bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Which benchmark.
    #[arg(value_enum)]
    pub which: BenchKind,
    /// Directory for the CSV and SVG outputs [default: octopus-bench in the system's
    /// temporary directory, so that a run never overwrites committed results].
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// A small version, to check that everything works.
    #[arg(long)]
    pub quick: bool,
}

/// The benchmarks of `octopus bench`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum BenchKind {
    /// Actions per second and the cost-against-compartments exponent.
    Speed,
    /// Run time against error for each integrator (work-precision).
    Accuracy,
    /// The largest stable step of each integrator on each scene.
    Stability,
}

/// Flags of `octopus serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to bind.
    #[arg(long, default_value = DEFAULT_BIND)]
    pub bind: String,

    /// TCP port; 0 picks a free port. The bound address is always the first
    /// line of stdout: `listening on ADDR`.
    #[arg(long, default_value_t = DEFAULT_PORT)]
    pub port: u16,

    /// Scene `make` uses when the request names none: a scene name, or a scene file
    /// (.toml, .json, .xml) that is registered under its file stem (a 2006 XML file also as
    /// legacy-STEM, under the legacy model).
    #[arg(long, value_name = "NAME|FILE", default_value = octopus_sim::DEFAULT_SCENE)]
    pub scene: String,

    /// Register every scene file (.toml, .json, .xml) in this directory under its file stem,
    /// so clients can `make` it by name (repeatable). A 2006 XML file NAME.xml gives NAME
    /// (described model) and legacy-NAME (legacy model). Clients never name a path.
    #[arg(long, value_name = "DIR")]
    pub scenes: Vec<std::path::PathBuf>,

    /// Log filter for stderr, e.g. `info` or `octopus_server=debug`.
    /// Overrides RUST_LOG; without either, `info`.
    #[arg(long)]
    pub log_level: Option<String>,

    /// Maximum concurrent sessions; more connections get `busy` and are closed.
    #[arg(long, default_value_t = DEFAULT_MAX_CONNECTIONS, value_parser = at_least_one)]
    pub max_connections: usize,

    /// Seconds without a complete request before a session gets `timeout`
    /// and is closed; 0 disables the timeout.
    #[arg(long, default_value_t = DEFAULT_IDLE_TIMEOUT_S)]
    pub idle_timeout: u64,

    /// Maximum arm compartments per scene.
    #[arg(long, default_value_t = DEFAULT_MAX_COMPARTMENTS)]
    pub max_compartments: usize,

    /// Maximum food items per scene.
    #[arg(long, default_value_t = DEFAULT_MAX_FOOD)]
    pub max_food: usize,

    /// Maximum targets per scene.
    #[arg(long, default_value_t = DEFAULT_MAX_TARGETS)]
    pub max_targets: usize,

    /// Maximum environments per batched `make` (its `count`).
    #[arg(long, default_value_t = DEFAULT_MAX_BATCH, value_parser = at_least_one)]
    pub max_batch: usize,

    /// Worker threads that step the environments of batched sessions, shared
    /// by all sessions [default: the number of cores].
    #[arg(long, value_parser = at_least_one)]
    pub sim_threads: Option<usize>,

    /// What the simulation workers (makes, long steps, batches) yield to: `low` (nice +10),
    /// `idle` (SCHED_IDLE: light requests and clients first, for a server whose clients
    /// compete; heavy work all but stops beside any other busy process) or `normal`.
    #[arg(long, value_enum, default_value = "low")]
    pub worker_priority: WorkerPriorityArg,

    /// Microseconds a connection whose client answers fast polls for the next request after
    /// a reply, instead of sleeping at once (only while its session is the only one and no
    /// simulation work runs; 0: never) [max: 1000].
    #[arg(long, default_value_t = DEFAULT_REPLY_SPIN.as_micros() as u64,
          value_parser = clap::value_parser!(u64).range(0..=MAX_REPLY_SPIN.as_micros() as u64))]
    pub reply_spin_us: u64,

    /// Access token clients must send in `hello` before anything else.
    /// Required to bind an address other than loopback.
    #[arg(long, env = TOKEN_ENV, hide_env_values = true)]
    pub token: Option<String>,

    /// Evaluation mode: every connecting agent plays this suite (TOML, see
    /// docs/EVALUATION.md) and may only step; needs --results.
    #[arg(long, value_name = "SUITE", requires = "results")]
    pub evaluate: Option<std::path::PathBuf>,

    /// The append-only JSON Lines results log of evaluation mode (created if
    /// missing, never truncated).
    #[arg(long, value_name = "LOG", requires = "evaluate")]
    pub results: Option<std::path::PathBuf>,
    /// Also serve the 2006 text protocol (GET_TASK, START, STEP, START_LOG) on
    /// this port of the same address (loopback only: the 2006 protocol has no
    /// access token); 0 picks a free port. Its address is the second line of
    /// stdout: `legacy listening on ADDR`.
    #[arg(long)]
    pub legacy_port: Option<u16>,

    /// Scene of every legacy connection: a scene name, or a scene file registered as for
    /// --scene (a 2006 XML file is served under the legacy model, as the 2006 program ran it).
    #[arg(long, value_name = "NAME|FILE", default_value = DEFAULT_LEGACY_SCENE, requires = "legacy_port")]
    pub legacy_scene: String,

    /// How the legacy port reads a comma in a number: `auto` (en_US as in 2006, and a
    /// decimal comma where en_US refuses, as `0,32`), `point` (en_US only) or `comma` (a
    /// decimal comma only). See protocol/LEGACY.md.
    #[arg(long, value_enum, default_value = "auto", requires = "legacy_port")]
    pub legacy_decimal: DecimalArg,

    /// Named integration schedule for the legacy scene, e.g. `symplectic_euler_75` (as
    /// accurate as the 2006 RK4 on the legacy scenes, with 75 force evaluations per action
    /// instead of 100) [default: the scene's own integrator].
    #[arg(long, value_name = "SCHEDULE", value_parser = parse_schedule, requires = "legacy_port")]
    pub legacy_schedule: Option<octopus_sim::Schedule>,

    /// Seed of each legacy connection's first episode (later STARTs draw the
    /// next episodes of it).
    #[arg(long, default_value_t = 0, requires = "legacy_port")]
    pub legacy_seed: u64,

    /// Directory where START_LOG writes the 2006 reward log, under a name the
    /// server chooses (never the client's path); without it, none is written.
    #[arg(long, requires = "legacy_port")]
    pub legacy_log_dir: Option<std::path::PathBuf>,

    /// Record every episode of every session into this existing directory,
    /// one JSON Lines file per episode (names chosen by the server; replay
    /// with `octopus replay FILE`). Sessions may opt out with `"record": false`.
    #[arg(long)]
    pub record_dir: Option<std::path::PathBuf>,

    /// Most bytes that all recordings and reward logs of this run may take
    /// together, e.g. `4GiB`, `500MB` or `1000000`; past it, recording stops
    /// (steps are still answered, with `recording_error`).
    #[arg(long, default_value = "4GiB", value_parser = parse_bytes)]
    pub record_max_bytes: u64,

    /// Most files (one per recorded episode or START_LOG) that this run may
    /// create.
    #[arg(long, default_value_t = DEFAULT_RECORD_MAX_FILES, value_parser = at_least_one_u64)]
    pub record_max_files: u64,

    /// Most bytes one session may write, so one client cannot use up the
    /// whole quota; less once other sessions have written (a session may have
    /// this share of what they left) [default: an eighth of --record-max-bytes].
    #[arg(long, value_parser = parse_bytes)]
    pub record_max_session_bytes: Option<u64>,

    /// Most files one session may create; less once other sessions have
    /// created files (a session may have this share of what they left)
    /// [default: an eighth of --record-max-files].
    #[arg(long, value_parser = at_least_one_u64)]
    pub record_max_session_files: Option<u64>,

    /// Memory all sessions together may reserve for environments, batches and
    /// buffers, e.g. `8GiB`; a `make` that does not fit gets `over_budget`
    /// [default: half of the machine's memory (or of the cgroup limit)].
    #[arg(long, value_parser = parse_bytes)]
    pub max_memory: Option<u64>,

    /// Memory one session may reserve [default: a quarter of --max-memory].
    #[arg(long, value_parser = parse_bytes)]
    pub max_session_memory: Option<u64>,

    /// CPU seconds one request may use (summed over threads): a request
    /// estimated to need more gets `over_budget`, one that does gets
    /// `deadline_exceeded`.
    #[arg(long, default_value_t = DEFAULT_MAX_STEP_SECONDS, value_parser = positive_seconds)]
    pub max_step_seconds: f64,

    /// Seconds shutdown (SIGINT/SIGTERM) waits for requests in flight and
    /// replies being written; then everything left is cancelled.
    #[arg(long, default_value_t = DEFAULT_SHUTDOWN_GRACE_S)]
    pub shutdown_grace: u64,

    /// Seconds a reply may take to be written before a client that does not
    /// read is dropped.
    #[arg(long, default_value_t = DEFAULT_WRITE_TIMEOUT_S, value_parser = at_least_one_u64)]
    pub write_timeout: u64,

    /// With --token: seconds a connection has to send an accepted hello.
    #[arg(long, default_value_t = DEFAULT_AUTH_TIMEOUT_S, value_parser = at_least_one_u64)]
    pub auth_timeout: u64,

    /// With --token: connections that may wait to authenticate at once (the
    /// oldest is closed to make room for a new one).
    #[arg(long, default_value_t = DEFAULT_MAX_UNAUTHENTICATED, value_parser = at_least_one)]
    pub max_unauthenticated: usize,
}

/// `--legacy-decimal`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DecimalArg {
    /// en_US as in 2006; a decimal comma where en_US refuses the line.
    Auto,
    /// en_US only (`1,000.5` is digit grouping).
    Point,
    /// A decimal comma only (`0,32`; no digit grouping, no point).
    Comma,
}

impl From<DecimalArg> for octopus_server::legacy::parse::Decimal {
    fn from(d: DecimalArg) -> Self {
        use octopus_server::legacy::parse::Decimal;
        match d {
            DecimalArg::Auto => Decimal::Auto,
            DecimalArg::Point => Decimal::Point,
            DecimalArg::Comma => Decimal::Comma,
        }
    }
}

impl ServeArgs {
    /// The server configuration these flags describe (with the operator's scene files read
    /// into its catalogue), or why they are not acceptable.
    pub fn config(&self) -> Result<Config, String> {
        let token = self.token.clone().map(AccessToken::new).transpose()?;
        if token.is_none() && !is_loopback(&self.bind) {
            return Err(format!(
                "binding {} (not loopback) requires an access token: pass --token or set {TOKEN_ENV}",
                self.bind
            ));
        }
        if self.legacy_port.is_some() && !is_loopback(&self.bind) {
            return Err(format!(
                "--legacy-port needs a loopback --bind (got {}): the 2006 protocol cannot \
                 carry the access token, so it would be open to anyone who can reach it",
                self.bind
            ));
        }
        let mut files = Loader::default();
        let fail = |e: anyhow::Error| format!("{e:#}");
        for dir in &self.scenes {
            let names = files.add_dir(dir).map_err(fail)?;
            tracing::debug!(dir = %dir.display(), ?names, "scene files");
        }
        let default_scene = scene_name(&mut files, &self.scene, false)?;
        if self.legacy_port.is_some() {
            scene_name(&mut files, &self.legacy_scene, true)?;
        }
        let max_memory = self.max_memory.unwrap_or_else(default_max_memory);
        Ok(Config {
            default_scene,
            scenes: std::sync::Arc::new(files.into_catalogue()),
            max_connections: self.max_connections,
            idle_timeout: (self.idle_timeout > 0).then(|| Duration::from_secs(self.idle_timeout)),
            max_compartments: self.max_compartments,
            max_food: self.max_food,
            max_targets: self.max_targets,
            token,
            record_dir: self.record_dir.clone(),
            disk_quota: DiskQuota::new(self.disk_limits()),
            max_batch: self.max_batch,
            sim_threads: self.sim_threads.unwrap_or_else(default_sim_threads),
            worker_priority: self.worker_priority.into(),
            reply_spin: Duration::from_micros(self.reply_spin_us),
            max_memory,
            max_session_memory: self
                .max_session_memory
                .unwrap_or_else(|| default_max_session_memory(max_memory)),
            max_step_time: Duration::from_secs_f64(self.max_step_seconds),
            shutdown_grace: Duration::from_secs(self.shutdown_grace),
            write_timeout: Duration::from_secs(self.write_timeout),
            auth_timeout: Duration::from_secs(self.auth_timeout),
            max_unauthenticated: self.max_unauthenticated,
        })
    }

    /// The disk quota of recordings and reward logs.
    fn disk_limits(&self) -> DiskLimits {
        DiskLimits {
            max_bytes: self.record_max_bytes,
            max_files: self.record_max_files,
            session_max_bytes: self
                .record_max_session_bytes
                .unwrap_or_else(|| default_share(self.record_max_bytes)),
            session_max_files: self
                .record_max_session_files
                .unwrap_or_else(|| default_share(self.record_max_files)),
        }
    }

    /// The legacy listener's settings, when `--legacy-port` is given; `config` is the one
    /// [`config`](Self::config) made (its catalogue holds the legacy scene's file).
    pub fn legacy(&self, config: &Config) -> Option<(u16, LegacyConfig)> {
        self.legacy_port.map(|port| {
            let scene = if scene_files::is_file_arg(&self.legacy_scene) {
                let stem = scene_files::stem(std::path::Path::new(&self.legacy_scene));
                config.scenes.legacy_name(&stem).to_string()
            } else {
                self.legacy_scene.clone()
            };
            let config = LegacyConfig {
                scene,
                seed: self.legacy_seed,
                log_dir: self.legacy_log_dir.clone(),
                decimal: self.legacy_decimal.into(),
                schedule: self.legacy_schedule,
            };
            (port, config)
        })
    }
}

/// A schedule by its name (`rk4_25`, `symplectic_euler_75`).
fn parse_schedule(name: &str) -> Result<octopus_sim::Schedule, String> {
    octopus_sim::Schedule::ALL
        .into_iter()
        .find(|s| s.name() == name)
        .ok_or_else(|| {
            format!(
                "unknown schedule {name:?}; known: {}",
                octopus_sim::Schedule::names()
            )
        })
}

/// The scene name a `--scene`-like argument stands for, registering its file first when it
/// names one; `legacy` picks the legacy name of a 2006 XML file.
fn scene_name(files: &mut Loader, arg: &str, legacy: bool) -> Result<String, String> {
    if !scene_files::is_file_arg(arg) {
        return Ok(arg.to_string());
    }
    let names = files
        .add_file(std::path::Path::new(arg))
        .map_err(|e| format!("{e:#}"))?;
    let stem = names.first().cloned().unwrap_or_default();
    Ok(if legacy {
        files.catalogue().legacy_name(&stem).to_string()
    } else {
        stem
    })
}

/// True for addresses only this machine can reach: `localhost` and loopback
/// IPs. Any other name counts as reachable from elsewhere.
fn is_loopback(bind: &str) -> bool {
    bind.eq_ignore_ascii_case("localhost")
        || bind
            .trim_start_matches('[')
            .trim_end_matches(']')
            .parse::<IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// Parses a count that must be at least 1.
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".to_string()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// Parses a count that must be at least 1.
fn at_least_one_u64(s: &str) -> Result<u64, String> {
    match s.parse::<u64>() {
        Ok(0) => Err("must be at least 1".to_string()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// A positive, finite number of seconds.
fn positive_seconds(s: &str) -> Result<f64, String> {
    let x: f64 = s
        .parse()
        .map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if x.is_finite() && x > 0.0 && x < 1e9 {
        Ok(x)
    } else {
        Err(format!("{s} must be a positive number of seconds"))
    }
}

/// Parses a size of at least one byte: a number of bytes, or with a unit
/// (`KiB`, `MiB`, `GiB`, `TiB` are powers of 1024; `KB`, `MB`, `GB`, `TB`
/// powers of 1000).
fn parse_bytes(s: &str) -> Result<u64, String> {
    match s.trim().parse::<bytesize::ByteSize>() {
        Ok(size) if size.as_u64() == 0 => Err("must be at least 1 byte".to_string()),
        Ok(size) => Ok(size.as_u64()),
        Err(e) => Err(format!("{e} (e.g. 4GiB, 500MB, 1000000)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_loopback_addresses_count_as_loopback() {
        for ok in [
            "127.0.0.1",
            "127.1.2.3",
            "::1",
            "[::1]",
            "localhost",
            "LOCALHOST",
        ] {
            assert!(is_loopback(ok), "{ok}");
        }
        for not in ["0.0.0.0", "::", "192.0.2.1", "example.org", ""] {
            assert!(!is_loopback(not), "{not}");
        }
    }

    fn serve(args: &[&str]) -> ServeArgs {
        let cli = Cli::try_parse_from([&["octopus", "serve"], args].concat()).expect("parses");
        match cli.command {
            Command::Serve(a) => *a,
            other => panic!("not serve: {other:?}"),
        }
    }

    #[test]
    fn worker_priority_defaults_to_low_and_takes_idle_and_normal() {
        assert_eq!(
            serve(&[]).config().unwrap().worker_priority,
            WorkerPriority::Low
        );
        for (arg, want) in [
            ("idle", WorkerPriority::Idle),
            ("low", WorkerPriority::Low),
            ("normal", WorkerPriority::Normal),
        ] {
            let config = serve(&["--worker-priority", arg]).config().unwrap();
            assert_eq!(config.worker_priority, want, "{arg}");
        }
        assert!(Cli::try_parse_from(["octopus", "serve", "--worker-priority", "high"]).is_err());
    }

    #[test]
    fn legacy_schedule_takes_a_schedule_name_and_refuses_others() {
        let with = |args: &[&str]| {
            let a = serve(&[&["--legacy-port", "0"], args].concat());
            let config = a.config().unwrap();
            a.legacy(&config).unwrap().1.schedule
        };
        assert_eq!(with(&[]), None);
        assert_eq!(
            with(&["--legacy-schedule", "symplectic_euler_75"]),
            Some(octopus_sim::Schedule::SymplecticEuler75)
        );
        assert_eq!(
            with(&["--legacy-schedule", "rk4_25"]),
            Some(octopus_sim::Schedule::Rk4x25)
        );
        let err = Cli::try_parse_from([
            "octopus",
            "serve",
            "--legacy-port",
            "0",
            "--legacy-schedule",
            "euler_3",
        ])
        .expect_err("unknown name");
        assert!(err.to_string().contains("symplectic_euler_75"), "{err}");
    }

    #[test]
    fn reply_spin_defaults_to_100_us_takes_0_and_refuses_more_than_a_millisecond() {
        let spin = |args: &[&str]| serve(args).config().unwrap().reply_spin;
        assert_eq!(spin(&[]), Duration::from_micros(100));
        assert_eq!(spin(&["--reply-spin-us", "0"]), Duration::ZERO);
        assert_eq!(spin(&["--reply-spin-us", "1000"]), Duration::from_millis(1));
        let over = Cli::try_parse_from(["octopus", "serve", "--reply-spin-us", "1001"]);
        assert!(over.is_err(), "more than a millisecond is refused");
    }

    #[test]
    fn disk_quota_flags_take_sizes_and_default_to_an_eighth_per_session() {
        let limits = serve(&[]).config().unwrap().disk_quota.limits();
        assert_eq!(limits, DiskLimits::default());
        let a = serve(&["--record-max-bytes", "1GiB", "--record-max-files", "80"]);
        let limits = a.config().unwrap().disk_quota.limits();
        assert_eq!((limits.max_bytes, limits.max_files), (1 << 30, 80));
        assert_eq!(
            (limits.session_max_bytes, limits.session_max_files),
            (128 << 20, 10)
        );
        let a = serve(&[
            "--record-max-bytes",
            "500MB",
            "--record-max-session-bytes",
            "1000",
            "--record-max-session-files",
            "3",
        ]);
        let limits = a.config().unwrap().disk_quota.limits();
        assert_eq!(
            (
                limits.max_bytes,
                limits.session_max_bytes,
                limits.session_max_files
            ),
            (500_000_000, 1000, 3)
        );
        for bad in [
            ["--record-max-bytes", "0"],
            ["--record-max-bytes", "lots"],
            ["--record-max-files", "0"],
        ] {
            let args = [&["octopus", "serve"][..], &bad[..]].concat();
            assert!(Cli::try_parse_from(args).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_legacy_port_needs_loopback_even_with_a_token() {
        let a = serve(&["--legacy-port", "0", "--legacy-scene", "legacy-target"]);
        let config = a.config().expect("a valid configuration");
        let (port, legacy) = a.legacy(&config).expect("legacy settings");
        assert_eq!(
            (port, legacy.scene.as_str(), legacy.seed),
            (0, "legacy-target", 0)
        );
        let a = serve(&[
            "--bind",
            "0.0.0.0",
            "--token",
            "s3cret",
            "--legacy-port",
            "0",
        ]);
        let e = a.config().unwrap_err();
        assert!(e.contains("--legacy-port needs a loopback --bind"), "{e}");
        assert!(serve(&["--bind", "0.0.0.0", "--token", "s3cret"])
            .config()
            .is_ok());
        assert!(serve(&[]).legacy(&Config::default()).is_none());
        // The legacy flags mean nothing without the port.
        assert!(Cli::try_parse_from(["octopus", "serve", "--legacy-seed", "3"]).is_err());
    }
}
