//! What the benchmarks share: errors, scenes that never end, action sequences, timing, the
//! machine description, progress bars and CSV output.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use octopus_sim::{Env, ResetOptions, Scene, SceneError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Why a benchmark could not run.
#[derive(Debug)]
#[non_exhaustive]
pub enum BenchError {
    /// A scene name or scene setting was refused.
    Scene(SceneError),
    /// Writing the table, a CSV file or a plot failed.
    Io(std::io::Error),
    /// Drawing a plot failed.
    Plot(String),
}

impl std::fmt::Display for BenchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BenchError::Scene(e) => write!(f, "scene: {e}"),
            BenchError::Io(e) => write!(f, "cannot write the results: {e}"),
            BenchError::Plot(e) => write!(f, "cannot draw the plot: {e}"),
        }
    }
}

impl std::error::Error for BenchError {}

impl From<SceneError> for BenchError {
    fn from(e: SceneError) -> Self {
        BenchError::Scene(e)
    }
}

impl From<std::io::Error> for BenchError {
    fn from(e: std::io::Error) -> Self {
        BenchError::Io(e)
    }
}

/// A built-in scene (or `arm-N`) that never ends by itself: nothing is eaten or hit and there
/// is no time limit, so a benchmark measures the physics and nothing else.
pub(crate) fn endless(name: &str) -> Result<Scene, BenchError> {
    let mut scene = Scene::builtin(name)?;
    *scene.task.time_limit_mut() = u64::MAX;
    scene.task.make_endless();
    Ok(scene)
}

/// An env of `scene`, reset with seed 0.
pub(crate) fn env_of(scene: Scene) -> Result<Env, BenchError> {
    let mut env = Env::new(scene)?;
    env.reset(Some(0), &ResetOptions::default())
        .expect("a fresh env resets");
    Ok(env)
}

/// The fixed action pattern of `octopus-sim`'s throughput example: eight actions in turn, each
/// component `((7 i + 3 k) mod 10) / 9`.
pub(crate) fn pattern(n: usize) -> Vec<Vec<f64>> {
    (0..8)
        .map(|k| {
            (0..n)
                .map(|i| ((i * 7 + k * 3) % 10) as f64 / 9.0)
                .collect()
        })
        .collect()
}

/// `count` reproducible random actions (ChaCha8, `seed`), uniform in `[0, 1]`.
pub(crate) fn random_actions(seed: u64, n: usize, count: usize) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| (0..n).map(|_| rng.gen::<f64>()).collect())
        .collect()
}

/// Wall time of `run`, best of `repeats` (at least one).
pub(crate) fn best_of(repeats: usize, mut run: impl FnMut()) -> Duration {
    (0..repeats.max(1))
        .map(|_| {
            let t = Instant::now();
            run();
            t.elapsed()
        })
        .min()
        .unwrap_or_default()
}

/// A progress bar on standard error (hidden when it is not a terminal, or when `show` is off).
pub(crate) fn progress(len: u64, what: &str, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}

/// This machine and build, one line each (for report headers).
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let profile = if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    };
    let simd = format!("{} kernels", octopus_sim::Simd::selected());
    format!(
        "machine: {cpu}, {cores} cores; build: {profile}, {simd}; {} {}",
        std::env::consts::OS,
        std::env::consts::ARCH
    )
}

/// Writes rows of cells as a CSV file (cells are plain numbers and names, never quoted).
pub(crate) fn write_csv(
    path: &Path,
    header: &[&str],
    rows: &[Vec<String>],
) -> Result<(), BenchError> {
    let mut text = header.join(",");
    text.push('\n');
    for r in rows {
        let _ = writeln!(text, "{}", r.join(","));
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(path, text)?;
    Ok(())
}

/// Writes a Markdown table of `rows` under `header`.
pub(crate) fn write_table(
    out: &mut dyn Write,
    header: &[&str],
    rows: &[Vec<String>],
) -> Result<(), BenchError> {
    let width: Vec<usize> = (0..header.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].chars().count())
                .chain([header[c].chars().count()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |cells: &[String]| {
        let padded: Vec<String> = cells
            .iter()
            .zip(&width)
            .map(|(c, w)| format!("{c}{}", " ".repeat(w - c.chars().count())))
            .collect();
        format!("| {} |", padded.join(" | "))
    };
    let head: Vec<String> = header.iter().map(|h| h.to_string()).collect();
    writeln!(out, "{}", line(&head))?;
    let rule: Vec<String> = width.iter().map(|w| "-".repeat(*w)).collect();
    writeln!(out, "{}", line(&rule))?;
    for r in rows {
        writeln!(out, "{}", line(r))?;
    }
    Ok(())
}

/// A number in short scientific notation (`1.2e-9`), or `unstable` for infinity.
pub(crate) fn sci(x: f64) -> String {
    if x.is_infinite() || x.is_nan() {
        "unstable".into()
    } else {
        format!("{x:.2e}")
    }
}
