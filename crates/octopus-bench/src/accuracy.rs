//! Run time against error.
//!
//! For each scene, several fixed sequences of random actions (ChaCha8, one seed each) are run
//! with every integrator over a sweep of steps (fixed-step methods: steps per action, the
//! action lasting 5 time units as in 2006) or tolerances (`dopri5`: `rtol`, with
//! `atol = rtol / 1000`). The error of a run is measured against a reference run of the same
//! sequence at every action boundary, over the positions of all arm nodes (the base pair
//! placed from `θ`): the RMS and the maximum of the node distances. A configuration's error is
//! the mean of its sequences' RMS errors, with the worst sequence's beside it: one sequence
//! alone can flatter or wrong a schedule. The reference is `dopri5` at a very tight tolerance;
//! its own error is bounded by tightening the tolerance tenfold at a time: the table shows how
//! far each level moves from the next tighter one (the worst sequence).
//!
//! Cost is reported as derivative evaluations per action and as the calling thread's CPU
//! time, not wall time (which counts the time other work holds the CPU), the best of
//! interleaved rounds (every configuration once per round). The "fastest as accurate" pick
//! goes by evaluations, which do not move with load at all: on a shared machine even CPU
//! time moves by tens of percent between runs (caches and cores are shared), enough to flip
//! a pick between schedules a few percent apart. (RK4 with thousands of steps per action is no reference
//! here: the repulsion force jumps at `T_r`, and a fixed step crosses such a jump with a
//! first-order error, while the error control shortens the steps around it.)

use std::io::Write;
use std::path::Path;
use std::time::Duration;

use octopus_sim::math::Vec2;
use octopus_sim::scene::IntegratorKind;
use octopus_sim::{EndReason, Env, Scene};

use crate::common::{endless, env_of, progress, random_actions, sci, write_csv, write_table};
use crate::plot::{loglog, Panel, Series};
use crate::BenchError;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct AccuracyArgs {
    /// Scenes (default: `food`, `legacy-food`, `target`, `legacy-target`).
    pub scenes: Vec<String>,
    /// Actions in the sequence (default: 60).
    pub actions: usize,
    /// Seeds of the action sequences, one sequence each (default: 2006 to 2011). The RK4
    /// order study uses the first.
    pub seeds: Vec<u64>,
    /// Relative tolerances of the reference `dopri5` (`atol = rtol / 1000`), loose to tight;
    /// the tightest is the reference and the others show how it converges (default: 1e-9,
    /// 1e-10, 1e-11).
    pub reference: Vec<f64>,
    /// RK4 steps per action (default: 5, 10, 25, 50, 100, 200, 400).
    pub rk4: Vec<u32>,
    /// Symplectic Euler steps per action (default: 25, 50, 75, then 100 to 3200, doubling).
    pub symplectic_euler: Vec<u32>,
    /// ROS2 steps per action (default: 5, 10, 25, 50, 100).
    pub ros2: Vec<u32>,
    /// `dopri5` relative tolerances (default: 1e-2 to 1e-9, by decades).
    pub dopri5: Vec<f64>,
    /// Timed rounds, each running every configuration on every sequence in turn; a sequence
    /// counts its least CPU time (default: 3; one when a run takes over a second).
    pub repeats: usize,
    /// Also measure RK4's order on the `food` arm with the non-smooth terms switched on and
    /// off (default: true).
    pub order_study: bool,
    /// Draw progress bars on standard error (default: true).
    pub progress: bool,
}

impl Default for AccuracyArgs {
    fn default() -> Self {
        AccuracyArgs {
            scenes: ["food", "legacy-food", "target", "legacy-target"]
                .map(String::from)
                .to_vec(),
            actions: 60,
            seeds: (2006..2012).collect(),
            reference: vec![1e-9, 1e-10, 1e-11],
            rk4: vec![5, 10, 25, 50, 100, 200, 400],
            symplectic_euler: vec![25, 50, 75, 100, 200, 400, 800, 1600, 3200],
            ros2: vec![5, 10, 25, 50, 100],
            dopri5: vec![1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9],
            repeats: 3,
            order_study: true,
            progress: true,
        }
    }
}

impl AccuracyArgs {
    /// A small run, to check that everything works.
    pub fn quick() -> Self {
        AccuracyArgs {
            scenes: vec!["food".into(), "legacy-food".into()],
            actions: 10,
            seeds: vec![2006, 2007],
            reference: vec![1e-8, 1e-9],
            rk4: vec![10, 25, 50],
            symplectic_euler: vec![100, 200],
            ros2: vec![25],
            dopri5: vec![1e-4, 1e-6],
            repeats: 1,
            order_study: false,
            ..AccuracyArgs::default()
        }
    }
}

/// One configuration's cost and error on one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct AccuracyRow {
    /// Scene name.
    pub scene: String,
    /// Integrator.
    pub method: IntegratorKind,
    /// Steps per action (fixed-step methods) or `rtol` (`dopri5`).
    pub setting: f64,
    /// CPU time per action (seconds; each sequence's best run, over all sequences).
    pub seconds_per_action: f64,
    /// Derivative evaluations per action, over all sequences.
    pub evaluations_per_action: f64,
    /// Mean over the sequences of the RMS node position error over all action boundaries
    /// (infinite when a run diverged).
    pub rms: f64,
    /// The largest of the sequences' RMS errors.
    pub worst_rms: f64,
    /// Largest node position error over all sequences.
    pub max: f64,
    /// Each sequence's RMS error, in the order of [`AccuracyArgs::seeds`].
    pub rms_by_sequence: Vec<f64>,
}

/// What one scene's sweep found.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSummary {
    /// Scene name.
    pub scene: String,
    /// How far each reference level is from the next tighter one, on the worst sequence:
    /// `(rtol, RMS, max)`.
    pub reference: Vec<(f64, f64, f64)>,
    /// RK4's observed order: the slope of log error against log step over its three finest
    /// steps.
    pub rk4_order: f64,
    /// The 2006 default (RK4, 25 steps of 0.2).
    pub default: AccuracyRow,
    /// The configuration with the fewest derivative evaluations per action (then the least
    /// CPU time) whose mean and worst-sequence RMS errors are no larger than the default's;
    /// the default itself unless one needs fewer evaluations than it.
    pub fastest: AccuracyRow,
}

/// RK4's convergence on one variant of the `food` arm.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderRow {
    /// What was switched on or off.
    pub case: String,
    /// `(steps per action, RMS error)` against the reference.
    pub errors: Vec<(u32, f64)>,
    /// Slope of log error against log step over the three finest steps.
    pub order: f64,
}

/// The sweep's rows and each scene's summary.
#[derive(Debug, Clone, PartialEq)]
pub struct AccuracyReport {
    /// Every configuration on every scene.
    pub rows: Vec<AccuracyRow>,
    /// Per scene.
    pub scenes: Vec<SceneSummary>,
    /// RK4's order with the non-smooth terms switched on and off.
    pub orders: Vec<OrderRow>,
}

/// Node positions at every action boundary, or `None` when the run diverged; also the CPU
/// time and the derivative evaluations.
struct Run {
    boundaries: Option<Vec<Vec<Vec2>>>,
    seconds: f64,
    evaluations: u64,
}

/// CPU time the calling thread has used: unlike wall time, it does not count the time other
/// processes hold the CPU.
fn thread_cpu() -> Duration {
    use nix::time::{clock_gettime, ClockId};
    let t = clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID).expect("a thread CPU clock");
    Duration::from(t)
}

fn configured(base: &Scene, method: IntegratorKind, setting: f64) -> Scene {
    let mut s = base.clone();
    let i = &mut s.integrator;
    i.method = method;
    if method.is_adaptive() {
        (i.step, i.steps_per_action) = (0.2, 25);
        (i.rtol, i.atol) = (Some(setting), Some(setting * 1e-3));
    } else {
        let n = setting as u32;
        (i.step, i.steps_per_action) = (5.0 / n as f64, n);
    }
    s
}

/// The arm's node positions in the env's current state.
fn nodes(env: &Env) -> Vec<Vec2> {
    let y = env.observation();
    let c = env.scene().compartments();
    let base = env.dynamics().base;
    let u0 = base.center + Vec2::new(y[0].cos(), y[0].sin()) * base.radius;
    let mut out = vec![u0, base.center * 2.0 - u0];
    for s in 0..2 * c {
        out.push(Vec2::new(y[2 + 4 * s], y[3 + 4 * s]));
    }
    out
}

fn run(scene: &Scene, actions: &[Vec<f64>], keep: bool) -> Result<Run, BenchError> {
    let mut env = env_of(scene.clone())?;
    let mut boundaries = Vec::with_capacity(if keep { actions.len() } else { 0 });
    let mut states = Vec::with_capacity(actions.len());
    let t = thread_cpu();
    for a in actions {
        let out = env.step(a).expect("an endless episode steps");
        if out.info.reason == Some(EndReason::Diverged) {
            return Ok(Run {
                boundaries: None,
                seconds: (thread_cpu() - t).as_secs_f64(),
                evaluations: 0,
            });
        }
        if keep {
            states.push(env.observation().to_vec());
        }
    }
    let seconds = (thread_cpu() - t).as_secs_f64();
    // Positions are taken after the timed loop, from the saved states.
    let mut probe = env_of(scene.clone())?;
    for y in states {
        let mut st = probe.state();
        st.ode = y;
        probe.set_state(&st).expect("a state of the same scene");
        boundaries.push(nodes(&probe));
    }
    Ok(Run {
        boundaries: Some(boundaries),
        seconds,
        evaluations: env_evaluations(&env),
    })
}

fn env_evaluations(env: &Env) -> u64 {
    env.integrator_evaluations()
}

/// RMS and max of the node distances between two runs.
fn distance(a: &[Vec<Vec2>], b: &[Vec<Vec2>]) -> (f64, f64) {
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for (x, y) in a.iter().zip(b) {
        for (p, q) in x.iter().zip(y) {
            let d = (p - q).norm();
            sum += d * d;
            max = max.max(d);
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), max)
}

/// Runs the sweep; writes tables to `out`, `accuracy.csv` and `accuracy.svg` to `out_dir`.
pub fn accuracy(
    args: &AccuracyArgs,
    out_dir: &Path,
    out: &mut dyn Write,
) -> Result<AccuracyReport, BenchError> {
    let mut configs: Vec<(IntegratorKind, f64)> = Vec::new();
    configs.extend(args.rk4.iter().map(|&n| (IntegratorKind::Rk4, n as f64)));
    configs.extend(
        args.symplectic_euler
            .iter()
            .map(|&n| (IntegratorKind::SymplecticEuler, n as f64)),
    );
    configs.extend(args.ros2.iter().map(|&n| (IntegratorKind::Ros2, n as f64)));
    configs.extend(args.dopri5.iter().map(|&t| (IntegratorKind::Dopri5, t)));
    if !args.rk4.contains(&25) {
        configs.push((IntegratorKind::Rk4, 25.0));
    }
    let rounds = configs.len() * args.repeats.max(1);
    let total = args.scenes.len() * (rounds + args.seeds.len() * args.reference.len());
    let bar = progress(total as u64, "accuracy", args.progress);
    let mut rows = Vec::new();
    let mut summaries = Vec::new();
    for name in &args.scenes {
        let base = endless(name)?;
        let sequences: Vec<Vec<Vec<f64>>> = args
            .seeds
            .iter()
            .map(|&seed| random_actions(seed, 3 * base.compartments(), args.actions))
            .collect();
        // The reference ladder, per sequence; its spread is reported for the worst sequence.
        let mut references = Vec::new();
        let mut ladder: Vec<(f64, f64, f64)> = Vec::new();
        for actions in &sequences {
            let mut levels = Vec::new();
            for &tol in &args.reference {
                bar.set_message(format!("{name} reference {tol:e}"));
                let r = run(
                    &configured(&base, IntegratorKind::Dopri5, tol),
                    actions,
                    true,
                )?;
                levels.push((tol, r.boundaries.expect("the reference does not diverge")));
                bar.inc(1);
            }
            for (k, w) in levels.windows(2).enumerate() {
                let (rms, max) = distance(&w[0].1, &w[1].1);
                match ladder.get_mut(k) {
                    Some(l) => (l.1, l.2) = (l.1.max(rms), l.2.max(max)),
                    None => ladder.push((w[0].0, rms, max)),
                }
            }
            references.push(levels.pop().expect("a reference level").1);
        }
        // Round 0 runs every configuration once on every sequence and keeps its errors;
        // further rounds only time, interleaved (every configuration once per round, as
        // A B C A B C), so that a change of the machine's state between configurations
        // cannot decide which is faster. Each sequence counts its least CPU time.
        let scenes: Vec<Scene> = configs
            .iter()
            .map(|&(method, setting)| configured(&base, method, setting))
            .collect();
        let mut scene_rows = Vec::new();
        let mut best: Vec<Vec<f64>> = Vec::new();
        for (&(method, setting), scene) in configs.iter().zip(&scenes) {
            bar.set_message(format!("{name} {} {setting}", method.name()));
            let (mut evaluations, mut max) = (0u64, 0.0f64);
            let mut rms_by_sequence = Vec::new();
            let mut seconds = Vec::new();
            for (actions, reference) in sequences.iter().zip(&references) {
                let first = run(scene, actions, true)?;
                seconds.push(first.seconds);
                evaluations += first.evaluations;
                let (rms, m) = match &first.boundaries {
                    Some(b) => distance(b, reference),
                    None => (f64::INFINITY, f64::INFINITY),
                };
                rms_by_sequence.push(rms);
                max = max.max(m);
            }
            let actions = (args.actions * sequences.len()).max(1) as f64;
            scene_rows.push(AccuracyRow {
                scene: name.clone(),
                method,
                setting,
                seconds_per_action: 0.0,
                evaluations_per_action: evaluations as f64 / actions,
                rms: rms_by_sequence.iter().sum::<f64>() / rms_by_sequence.len().max(1) as f64,
                worst_rms: rms_by_sequence.iter().fold(0.0, |a: f64, &b| a.max(b)),
                max,
                rms_by_sequence,
            });
            best.push(seconds);
            bar.inc(1);
        }
        for round in 1..args.repeats {
            for ((&(method, setting), scene), best) in configs.iter().zip(&scenes).zip(&mut best) {
                bar.set_message(format!(
                    "{name} {} {setting} (round {})",
                    method.name(),
                    round + 1
                ));
                for (actions, best) in sequences.iter().zip(best.iter_mut()) {
                    // A run of over a second is timed once: its noise is small beside it.
                    if *best < 1.0 {
                        *best = best.min(run(scene, actions, false)?.seconds);
                    }
                }
                bar.inc(1);
            }
        }
        let actions = (args.actions * sequences.len()).max(1) as f64;
        for (row, best) in scene_rows.iter_mut().zip(&best) {
            row.seconds_per_action = best.iter().sum::<f64>() / actions;
        }
        let default = scene_rows
            .iter()
            .find(|r| r.method == IntegratorKind::Rk4 && r.setting == 25.0)
            .expect("the default is measured")
            .clone();
        let fastest = fewest_evaluations_as_accurate(&scene_rows, &default).clone();
        let mut rk: Vec<(f64, f64)> = scene_rows
            .iter()
            .filter(|r| r.method == IntegratorKind::Rk4 && r.rms.is_finite() && r.rms > 0.0)
            .map(|r| (5.0 / r.setting, r.rms))
            .collect();
        rk.sort_by(|a, b| a.0.total_cmp(&b.0));
        let rk4_order = crate::speed::fit_exponent(&rk[..rk.len().min(3)]);
        summaries.push(SceneSummary {
            scene: name.clone(),
            reference: ladder,
            rk4_order,
            default,
            fastest,
        });
        rows.extend(scene_rows);
    }
    bar.finish_and_clear();
    let orders = if args.order_study {
        order_study(args)?
    } else {
        Vec::new()
    };
    report(args, &rows, &summaries, &orders, out_dir, out)?;
    Ok(AccuracyReport {
        rows,
        scenes: summaries,
        orders,
    })
}

/// The row with the fewest derivative evaluations per action, fewer than `default`'s, whose
/// mean and worst-sequence errors are no larger than `default`'s (CPU time breaks ties), or
/// `default`. Evaluations do not move with the machine's load; CPU time does, on a shared
/// machine by tens of percent between runs, enough to flip a pick between schedules a few
/// percent apart.
fn fewest_evaluations_as_accurate<'a>(
    rows: &'a [AccuracyRow],
    default: &'a AccuracyRow,
) -> &'a AccuracyRow {
    rows.iter()
        .filter(|r| r.rms <= default.rms && r.worst_rms <= default.worst_rms)
        .filter(|r| r.evaluations_per_action < default.evaluations_per_action)
        .min_by(|a, b| {
            a.evaluations_per_action
                .total_cmp(&b.evaluations_per_action)
                .then(a.seconds_per_action.total_cmp(&b.seconds_per_action))
        })
        .unwrap_or(default)
}

/// RK4's observed order on the `food` arm: as built, and with the force terms that are not
/// smooth switched off (repulsion, whose force jumps at `T_r`) or swapped in (the legacy
/// square-root pressure, which is not Lipschitz at the desired area).
fn order_study(args: &AccuracyArgs) -> Result<Vec<OrderRow>, BenchError> {
    use octopus_sim::{PressureLaw, Variant};
    let base = endless("food")?;
    let seed = args.seeds.first().copied().unwrap_or(2006);
    let actions = random_actions(seed, 3 * base.compartments(), args.actions);
    let case = |variant: Variant, repulsion: bool, sqrt: bool| {
        let mut s = base.clone();
        s.variant = variant;
        if !repulsion {
            s.constants.repulsion_constant = 0.0;
        }
        if sqrt {
            s.laws.pressure = Some(PressureLaw::SquareRoot);
        }
        s
    };
    let cases = [
        (
            "described, repulsion off",
            case(Variant::Described, false, false),
        ),
        ("described", case(Variant::Described, true, false)),
        (
            "described + square-root pressure, repulsion off",
            case(Variant::Described, false, true),
        ),
        ("legacy, repulsion off", case(Variant::Legacy, false, false)),
        ("legacy", case(Variant::Legacy, true, false)),
    ];
    let bar = progress(cases.len() as u64, "order", args.progress);
    let mut rows = Vec::new();
    for (name, scene) in cases {
        bar.set_message(name);
        let tightest = *args.reference.last().unwrap_or(&1e-11);
        let reference = run(
            &configured(&scene, IntegratorKind::Dopri5, tightest),
            &actions,
            true,
        )?
        .boundaries
        .expect("the reference does not diverge");
        let mut errors = Vec::new();
        for n in [25u32, 50, 100, 200, 400] {
            let r = run(
                &configured(&scene, IntegratorKind::Rk4, n as f64),
                &actions,
                true,
            )?;
            let rms = r
                .boundaries
                .map_or(f64::INFINITY, |b| distance(&b, &reference).0);
            errors.push((n, rms));
        }
        let pts: Vec<(f64, f64)> = errors
            .iter()
            .filter(|(_, e)| e.is_finite() && *e > 0.0)
            .map(|&(n, e)| (5.0 / n as f64, e))
            .collect();
        let order = crate::speed::fit_exponent(&pts[pts.len().saturating_sub(3)..]);
        rows.push(OrderRow {
            case: name.to_string(),
            errors,
            order,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(rows)
}

fn setting_text(r: &AccuracyRow) -> String {
    if r.method.is_adaptive() {
        format!("rtol {:.0e}", r.setting)
    } else {
        format!("{} x {:.4}", r.setting, 5.0 / r.setting)
    }
}

fn report(
    args: &AccuracyArgs,
    rows: &[AccuracyRow],
    summaries: &[SceneSummary],
    orders: &[OrderRow],
    out_dir: &Path,
    out: &mut dyn Write,
) -> Result<(), BenchError> {
    writeln!(out, "{}", crate::machine())?;
    writeln!(
        out,
        "run time against error: {} sequences of {} random actions (seeds {:?}), node positions at \
         every action boundary; CPU time of the calling thread, best of {} interleaved rounds\n",
        args.seeds.len(),
        args.actions,
        args.seeds,
        args.repeats
    )?;
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.scene.clone(),
                r.method.name().to_string(),
                setting_text(r),
                format!("{:.1}", r.seconds_per_action * 1e6),
                format!("{:.0}", r.evaluations_per_action),
                sci(r.rms),
                sci(r.worst_rms),
                sci(r.max),
            ]
        })
        .collect();
    write_table(
        out,
        &[
            "scene",
            "method",
            "steps x h / tolerance",
            "CPU µs/action",
            "f evals/action",
            "mean RMS error",
            "worst sequence RMS",
            "max error",
        ],
        &cells,
    )?;
    writeln!(
        out,
        "\nreference (dopri5): distance of each tolerance to the next tighter one (worst sequence)\n"
    )?;
    let ref_cells: Vec<Vec<String>> = summaries
        .iter()
        .flat_map(|s| {
            s.reference.iter().map(move |(t, rms, max)| {
                vec![
                    s.scene.clone(),
                    format!("rtol {t:.0e} -> {:.0e}", t / 10.0),
                    sci(*rms),
                    sci(*max),
                ]
            })
        })
        .collect();
    write_table(out, &["scene", "tolerance", "RMS", "max"], &ref_cells)?;
    writeln!(out, "\nsummary\n")?;
    let sum_cells: Vec<Vec<String>> = summaries
        .iter()
        .map(|s| {
            vec![
                s.scene.clone(),
                format!("{:.2}", s.rk4_order),
                sci(s.default.rms),
                sci(s.default.worst_rms),
                format!("{:.1}", s.default.seconds_per_action * 1e6),
                format!("{} {}", s.fastest.method.name(), setting_text(&s.fastest)),
                sci(s.fastest.rms),
                sci(s.fastest.worst_rms),
                format!("{:.0}", s.fastest.evaluations_per_action),
                format!("{:.1}", s.fastest.seconds_per_action * 1e6),
                format!(
                    "{:.2}",
                    s.default.seconds_per_action / s.fastest.seconds_per_action
                ),
            ]
        })
        .collect();
    write_table(
        out,
        &[
            "scene",
            "RK4 order",
            "default mean RMS",
            "default worst",
            "default CPU µs/action",
            "fewest evaluations as accurate (mean and worst)",
            "its mean RMS",
            "its worst",
            "its f evals/action",
            "its CPU µs/action",
            "speed-up",
        ],
        &sum_cells,
    )?;
    writeln!(out, "\nthe default's RMS error on each sequence\n")?;
    let mut header = vec!["scene".to_string()];
    header.extend(args.seeds.iter().map(|s| format!("seed {s}")));
    let cells: Vec<Vec<String>> = summaries
        .iter()
        .map(|s| {
            let mut r = vec![s.scene.clone()];
            r.extend(s.default.rms_by_sequence.iter().map(|&e| sci(e)));
            r
        })
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    write_table(out, &header, &cells)?;
    if !orders.is_empty() {
        writeln!(
            out,
            "\nRK4's observed order on the food arm (RMS error against the reference)\n"
        )?;
        let mut header = vec!["case".to_string()];
        header.extend(orders[0].errors.iter().map(|(n, _)| format!("{n} steps")));
        header.push("order".into());
        let cells: Vec<Vec<String>> = orders
            .iter()
            .map(|o| {
                let mut r = vec![o.case.clone()];
                r.extend(o.errors.iter().map(|(_, e)| sci(*e)));
                r.push(format!("{:.2}", o.order));
                r
            })
            .collect();
        let header: Vec<&str> = header.iter().map(String::as_str).collect();
        write_table(out, &header, &cells)?;
    }
    write_csv(
        &out_dir.join("accuracy.csv"),
        &[
            "scene",
            "method",
            "setting",
            "cpu_us_per_action",
            "evals_per_action",
            "mean_rms",
            "worst_rms",
            "max",
        ],
        &rows
            .iter()
            .map(|r| {
                vec![
                    r.scene.clone(),
                    r.method.name().to_string(),
                    format!("{}", r.setting),
                    format!("{:.3}", r.seconds_per_action * 1e6),
                    format!("{:.1}", r.evaluations_per_action),
                    format!("{:e}", r.rms),
                    format!("{:e}", r.worst_rms),
                    format!("{:e}", r.max),
                ]
            })
            .collect::<Vec<_>>(),
    )?;
    let panels: Vec<Panel> = summaries
        .iter()
        .map(|s| Panel {
            title: s.scene.clone(),
            series: IntegratorKind::ALL
                .iter()
                .map(|&m| Series {
                    label: m.name().to_string(),
                    points: rows
                        .iter()
                        .filter(|r| r.scene == s.scene && r.method == m)
                        .map(|r| (r.seconds_per_action * 1e6, r.rms))
                        .collect(),
                })
                .collect(),
        })
        .collect();
    loglog(
        &out_dir.join("accuracy.svg"),
        &panels,
        2,
        ("CPU µs per action", "mean RMS node position error"),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(
        method: IntegratorKind,
        evaluations: f64,
        cpu_us: f64,
        rms: f64,
        worst: f64,
    ) -> AccuracyRow {
        AccuracyRow {
            scene: "food".into(),
            method,
            setting: evaluations,
            seconds_per_action: cpu_us * 1e-6,
            evaluations_per_action: evaluations,
            rms,
            worst_rms: worst,
            max: worst,
            rms_by_sequence: vec![rms, worst],
        }
    }

    #[test]
    fn the_pick_needs_fewer_evaluations_and_both_errors_no_larger() {
        use IntegratorKind::{Dopri5, Rk4, SymplecticEuler};
        let default = row(Rk4, 100.0, 100.0, 1e-2, 2e-2);
        let mut rows = vec![
            default.clone(),
            // Faster by CPU time at equal evaluations: a tie in evaluations is no win.
            row(SymplecticEuler, 100.0, 50.0, 5e-3, 1e-2),
            // Fewer evaluations and a better mean, but a worse worst sequence.
            row(SymplecticEuler, 50.0, 40.0, 5e-3, 3e-2),
            // Fewer evaluations, as accurate, slow by CPU time (a loaded moment).
            row(SymplecticEuler, 75.0, 120.0, 1e-2, 2e-2),
        ];
        let pick = fewest_evaluations_as_accurate(&rows, &default);
        assert_eq!(
            (pick.method, pick.evaluations_per_action),
            (SymplecticEuler, 75.0)
        );
        // Fewer evaluations still wins over more, whatever the CPU times.
        rows.push(row(Dopri5, 60.0, 500.0, 9e-3, 1e-2));
        let pick = fewest_evaluations_as_accurate(&rows, &default);
        assert_eq!(pick.method, Dopri5);
        // Nothing cheaper is as accurate: the default stays.
        let pick = fewest_evaluations_as_accurate(&rows[..3], &default);
        assert_eq!(pick, &default);
    }
}
