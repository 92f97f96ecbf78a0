//! Throughput: actions per second, single thread, default integrator (RK4, 25 steps of 0.2).
//!
//! Each scene runs a fixed action pattern (the one of `octopus-sim`'s throughput example) in
//! an episode that never ends; a calibration run sizes the timed runs to last at least
//! `min_time`, and the best of `repeats` runs is reported with the median. The cost per action
//! of generated arms of several sizes is fitted to `a · C^p` by least squares in log-log.

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::common::{best_of, endless, env_of, pattern, progress, write_csv, write_table};
use crate::plot::{loglog, Panel, Series};
use crate::BenchError;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedArgs {
    /// Scenes measured as built in (default: `food`, `legacy-food`, `target`, `legacy-target`).
    pub scenes: Vec<String>,
    /// Compartments of the generated arms `arm-N` for the scaling fit (default: 10, 20, 50,
    /// 100, 200, 400).
    pub arms: Vec<usize>,
    /// Shortest wall time of one timed run (default: 0.5 s).
    pub min_time: Duration,
    /// Timed runs per scene; the best is reported (default: 5).
    pub repeats: usize,
    /// Draw progress bars on standard error (default: true; hidden anyway when it is not a
    /// terminal).
    pub progress: bool,
}

impl Default for SpeedArgs {
    fn default() -> Self {
        SpeedArgs {
            scenes: ["food", "legacy-food", "target", "legacy-target"]
                .map(String::from)
                .to_vec(),
            arms: vec![10, 20, 50, 100, 200, 400],
            min_time: Duration::from_millis(500),
            repeats: 5,
            progress: true,
        }
    }
}

impl SpeedArgs {
    /// A small run, to check that everything works.
    pub fn quick() -> Self {
        SpeedArgs {
            arms: vec![10, 20],
            min_time: Duration::from_millis(50),
            repeats: 2,
            ..SpeedArgs::default()
        }
    }
}

/// One scene's throughput.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedRow {
    /// Scene name.
    pub scene: String,
    /// Compartments.
    pub compartments: usize,
    /// Actions per second of the best run.
    pub best: f64,
    /// Actions per second of the median run.
    pub median: f64,
}

/// The throughput table and the scaling fit.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedReport {
    /// Every scene measured: the named ones, then the generated arms.
    pub rows: Vec<SpeedRow>,
    /// Fitted exponent `p` of cost per action against compartments over the generated arms
    /// (NaN with fewer than two).
    pub exponent: f64,
}

/// Measures throughput; writes a table to `out`, `speed.csv` and `speed.svg` to `out_dir`.
pub fn speed(
    args: &SpeedArgs,
    out_dir: &Path,
    out: &mut dyn Write,
) -> Result<SpeedReport, BenchError> {
    let names: Vec<String> = args
        .scenes
        .iter()
        .cloned()
        .chain(args.arms.iter().map(|n| format!("arm-{n}")))
        .collect();
    let bar = progress(names.len() as u64, "speed", args.progress);
    let mut rows = Vec::new();
    for name in &names {
        bar.set_message(name.clone());
        rows.push(measure(name, args)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let arm_rows: Vec<&SpeedRow> = rows.iter().skip(args.scenes.len()).collect();
    let exponent = fit_exponent(
        &arm_rows
            .iter()
            .map(|r| (r.compartments as f64, 1.0 / r.best))
            .collect::<Vec<_>>(),
    );

    writeln!(out, "{}", crate::machine())?;
    writeln!(
        out,
        "throughput, single thread, RK4 25 x 0.2 per action, best and median of {} runs of >= {:.1} s\n",
        args.repeats,
        args.min_time.as_secs_f64()
    )?;
    let header = [
        "scene",
        "compartments",
        "actions/s (best)",
        "actions/s (median)",
        "µs/action",
    ];
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.scene.clone(),
                r.compartments.to_string(),
                format!("{:.0}", r.best),
                format!("{:.0}", r.median),
                format!("{:.1}", 1e6 / r.best),
            ]
        })
        .collect();
    write_table(out, &header, &cells)?;
    writeln!(
        out,
        "\nfitted exponent of cost per action against compartments (arm-N): {exponent:.3}"
    )?;
    write_csv(
        &out_dir.join("speed.csv"),
        &[
            "scene",
            "compartments",
            "actions_per_s_best",
            "actions_per_s_median",
            "us_per_action",
        ],
        &cells,
    )?;
    let panel = Panel {
        title: format!("cost per action against compartments (fitted exponent {exponent:.2})"),
        series: vec![Series {
            label: "arm-N, RK4 25 x 0.2".into(),
            points: arm_rows
                .iter()
                .map(|r| (r.compartments as f64, 1e6 / r.best))
                .collect(),
        }],
    };
    loglog(
        &out_dir.join("speed.svg"),
        &[panel],
        1,
        ("compartments", "µs per action"),
    )?;
    Ok(SpeedReport { rows, exponent })
}

/// Best and median throughput of one scene.
fn measure(name: &str, args: &SpeedArgs) -> Result<SpeedRow, BenchError> {
    let scene = endless(name)?;
    let compartments = scene.compartments();
    let mut env = env_of(scene)?;
    let actions = pattern(env.spec().action_space.len());
    let mut k = 0usize;
    let mut run = |env: &mut octopus_sim::Env, count: usize| {
        for _ in 0..count {
            env.step(&actions[k % actions.len()])
                .expect("an endless episode steps");
            k += 1;
        }
    };
    // Warm up and calibrate: a run that lasts at least 50 ms.
    let mut count = 8;
    loop {
        let t = Instant::now();
        run(&mut env, count);
        if t.elapsed() > Duration::from_millis(50) || count > 1 << 24 {
            break;
        }
        count *= 2;
    }
    let per_action = {
        let t = Instant::now();
        run(&mut env, count);
        t.elapsed().as_secs_f64() / count as f64
    };
    let count = ((args.min_time.as_secs_f64() / per_action).ceil() as usize).max(1);
    let mut rates: Vec<f64> = (0..args.repeats.max(1))
        .map(|_| count as f64 / best_of(1, || run(&mut env, count)).as_secs_f64())
        .collect();
    rates.sort_by(f64::total_cmp);
    Ok(SpeedRow {
        scene: name.to_string(),
        compartments,
        best: *rates.last().unwrap_or(&0.0),
        median: rates[rates.len() / 2],
    })
}

/// Least-squares slope of `ln y` against `ln x`.
pub(crate) fn fit_exponent(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return f64::NAN;
    }
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|(x, y)| (x.ln(), y.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_a_power_law() {
        let p: Vec<(f64, f64)> = [10.0, 20.0, 50.0, 400.0]
            .map(|x: f64| (x, 3.0 * x.powf(1.1)))
            .to_vec();
        assert!((fit_exponent(&p) - 1.1).abs() < 1e-12);
    }
}
