//! Stability: the largest stable step of each integrator on each scene, the arm's resonance,
//! and long adversarial episodes.
//!
//! A run is *stable* when, after every action of a stress sequence (random actions, then all
//! ones, then dorsal against ventral alternating every action, then bang-bang at the arm's
//! resonance), the state is finite and not diverged, every compartment's area is within
//! [`AREA_BOUNDS`] of its desired area and every node within [`REACH`] arm lengths of the base.
//! The largest stable step `h = 5 / n` (an action lasts 5 time units) is found by bisection on
//! the steps per action `n`, assuming stability is monotone in the step; for `dopri5`, which
//! chooses its own steps, the largest stable `rtol` is found instead, by bisection on its
//! logarithm.

use std::io::Write;
use std::path::Path;

use octopus_sim::math::{quad_area, v2, Vec2};
use octopus_sim::scene::IntegratorKind;
use octopus_sim::{EndReason, Env, Scene};

use crate::common::{endless, env_of, progress, random_actions, sci, write_csv, write_table};
use crate::BenchError;

/// The bounds on `|A| / |A_des|` of a stable run.
pub const AREA_BOUNDS: [f64; 2] = [0.05, 20.0];
/// How far from the base (in arm lengths) a node of a stable run may go.
pub const REACH: f64 = 3.0;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct StabilityArgs {
    /// Scenes (default: `food`, `legacy-food`, `target`, `legacy-target`).
    pub scenes: Vec<String>,
    /// Actions of each part of the stress sequence (default: 20, so 80 in all).
    pub actions: usize,
    /// Most steps per action tried by the bisection (default: 4096; 128 for `ros2`, whose
    /// steps cost a Jacobian each).
    pub max_steps: u32,
    /// Actions of each long random episode on `food` and `legacy-food` (default: 100,000; 0
    /// skips them).
    pub long_actions: usize,
    /// Draw progress bars on standard error (default: true).
    pub progress: bool,
}

impl Default for StabilityArgs {
    fn default() -> Self {
        StabilityArgs {
            scenes: ["food", "legacy-food", "target", "legacy-target"]
                .map(String::from)
                .to_vec(),
            actions: 20,
            max_steps: 4096,
            long_actions: 100_000,
            progress: true,
        }
    }
}

impl StabilityArgs {
    /// A small run, to check that everything works.
    pub fn quick() -> Self {
        StabilityArgs {
            scenes: vec!["food".into()],
            actions: 5,
            max_steps: 256,
            long_actions: 200,
            ..StabilityArgs::default()
        }
    }
}

/// The stability limit of one integrator on one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct StabilityRow {
    /// Scene name.
    pub scene: String,
    /// Integrator.
    pub method: IntegratorKind,
    /// Fixed-step methods: the largest stable step (infinite when even one step per action is
    /// stable, zero when none tried is). `dopri5`: the largest stable `rtol`.
    pub limit: f64,
    /// Fewest stable steps per action (fixed-step methods).
    pub steps: u32,
    /// `limit / 0.2` for RK4: how far the 2006 default step is inside the stable region.
    pub margin: f64,
}

/// The arm's strongest response to dorsal/ventral bang-bang.
#[derive(Debug, Clone, PartialEq)]
pub struct Resonance {
    /// Scene name.
    pub scene: String,
    /// Half-period (actions per phase) of the strongest response.
    pub half_period: usize,
    /// Tip excursion `(half-period, largest tip distance from its rest position)` for each
    /// half-period tried.
    pub response: Vec<(usize, f64)>,
}

/// A long random episode.
#[derive(Debug, Clone, PartialEq)]
pub struct LongRun {
    /// Scene name.
    pub scene: String,
    /// Actions taken.
    pub actions: usize,
    /// Smallest and largest `|A| / |A_des|` seen.
    pub area: [f64; 2],
    /// Farthest node from the base, in arm lengths.
    pub reach: f64,
    /// True when every state was finite and inside the bounds.
    pub stable: bool,
}

/// Everything found.
#[derive(Debug, Clone, PartialEq)]
pub struct StabilityReport {
    /// The stability map.
    pub rows: Vec<StabilityRow>,
    /// The resonance of each scene.
    pub resonance: Vec<Resonance>,
    /// The long episodes.
    pub long: Vec<LongRun>,
}

/// The scene's geometry, to check the bounds.
struct Bounds {
    desired: Vec<f64>,
    length: f64,
}

impl Bounds {
    fn of(scene: &Scene) -> Self {
        let p = &scene.arm.pairs;
        let desired = p
            .windows(2)
            .map(|w| {
                quad_area(
                    v2(w[0].upper.position),
                    v2(w[1].upper.position),
                    v2(w[1].lower.position),
                    v2(w[0].lower.position),
                )
            })
            .collect();
        let length = p
            .windows(2)
            .map(|w| (v2(w[1].upper.position) - v2(w[0].upper.position)).norm())
            .sum::<f64>()
            .max(1.0);
        Bounds { desired, length }
    }

    /// `(smallest area ratio, largest area ratio, reach in arm lengths)`, NaN if not finite.
    fn measure(&self, env: &Env) -> (f64, f64, f64) {
        let y = env.observation();
        if y.iter().any(|x| !x.is_finite()) {
            return (f64::NAN, f64::NAN, f64::NAN);
        }
        let c = self.desired.len();
        let base = env.dynamics().base;
        let u0 = base.center + Vec2::new(y[0].cos(), y[0].sin()) * base.radius;
        let l0 = base.center * 2.0 - u0;
        let node = |side: usize, j: usize| {
            if j == 0 {
                [u0, l0][side]
            } else {
                let o = 2 + 4 * (side * c + j - 1);
                Vec2::new(y[o], y[o + 1])
            }
        };
        let (mut lo, mut hi, mut reach) = (f64::INFINITY, 0.0f64, 0.0f64);
        for j in 1..=c {
            let a = quad_area(node(0, j - 1), node(0, j), node(1, j), node(1, j - 1));
            let r = a.abs() / self.desired[j - 1].abs();
            lo = lo.min(r);
            hi = hi.max(r);
            for side in 0..2 {
                reach = reach.max((node(side, j) - base.center).norm() / self.length);
            }
        }
        (lo, hi, reach)
    }

    fn inside(&self, m: (f64, f64, f64)) -> bool {
        m.0 >= AREA_BOUNDS[0] && m.1 <= AREA_BOUNDS[1] && m.2 <= REACH
    }
}

/// Dorsal muscles on and ventral off when `on`, the other way round otherwise.
fn side(on: bool, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| match i % 3 {
            0 => on as u8 as f64,
            2 => !on as u8 as f64,
            _ => 0.0,
        })
        .collect()
}

/// The stress sequence: random, all ones, alternating every action, bang-bang at `half`.
fn stress(n: usize, part: usize, half: usize) -> Vec<Vec<f64>> {
    let mut a = random_actions(7, n, part);
    a.extend((0..part).map(|_| vec![1.0; n]));
    a.extend((0..part).map(|k| side(k.is_multiple_of(2), n)));
    a.extend((0..part).map(|k| side((k / half.max(1)).is_multiple_of(2), n)));
    a
}

/// True when `scene` survives `actions` inside the bounds.
fn stable(scene: &Scene, actions: &[Vec<f64>]) -> Result<bool, BenchError> {
    let bounds = Bounds::of(scene);
    let mut env = env_of(scene.clone())?;
    for a in actions {
        let out = env.step(a).expect("an endless episode steps");
        if out.info.reason == Some(EndReason::Diverged) || !bounds.inside(bounds.measure(&env)) {
            return Ok(false);
        }
    }
    Ok(true)
}

fn with_steps(base: &Scene, method: IntegratorKind, n: u32) -> Scene {
    let mut s = base.clone();
    s.integrator.method = method;
    s.integrator.step = 5.0 / n as f64;
    s.integrator.steps_per_action = n;
    s
}

fn with_rtol(base: &Scene, rtol: f64) -> Scene {
    let mut s = base.clone();
    s.integrator.method = IntegratorKind::Dopri5;
    (s.integrator.rtol, s.integrator.atol) = (Some(rtol), Some(rtol * 1e-3));
    s
}

/// The fewest stable steps per action in `1..=max`, by bisection (`None`: not even `max`).
fn fewest_steps(
    base: &Scene,
    method: IntegratorKind,
    max: u32,
    actions: &[Vec<f64>],
) -> Result<Option<u32>, BenchError> {
    if !stable(&with_steps(base, method, max), actions)? {
        return Ok(None);
    }
    if stable(&with_steps(base, method, 1), actions)? {
        return Ok(Some(1));
    }
    let (mut lo, mut hi) = (1u32, max);
    while hi - lo > 1 {
        let mid = ((lo as f64 * hi as f64).sqrt().round() as u32).clamp(lo + 1, hi - 1);
        if stable(&with_steps(base, method, mid), actions)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(Some(hi))
}

/// The largest stable `rtol` in `[1e-10, 1]`, by bisection on its logarithm to a tenth of a
/// decade (0 when not even `1e-10` is stable).
fn largest_rtol(base: &Scene, actions: &[Vec<f64>]) -> Result<f64, BenchError> {
    if stable(&with_rtol(base, 1.0), actions)? {
        return Ok(1.0);
    }
    if !stable(&with_rtol(base, 1e-10), actions)? {
        return Ok(0.0);
    }
    let (mut lo, mut hi) = (-10.0f64, 0.0f64); // stable at lo, not at hi
    while hi - lo > 0.1 {
        let mid = 0.5 * (lo + hi);
        if stable(&with_rtol(base, 10f64.powf(mid)), actions)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(10f64.powf(lo))
}

/// The half-period of dorsal/ventral bang-bang (1 to 8 actions) that moves the tip most.
fn resonance(name: &str, base: &Scene) -> Result<Resonance, BenchError> {
    let n = 3 * base.compartments();
    let c = base.compartments();
    let mut response = Vec::new();
    for half in 1usize..=8 {
        let mut env = env_of(base.clone())?;
        let rest = {
            let y = env.observation();
            Vec2::new(y[2 + 4 * (c - 1)], y[3 + 4 * (c - 1)])
        };
        let mut far = 0.0f64;
        for k in 0usize..48 {
            env.step(&side((k / half).is_multiple_of(2), n))
                .expect("an endless episode steps");
            let y = env.observation();
            let tip = Vec2::new(y[2 + 4 * (c - 1)], y[3 + 4 * (c - 1)]);
            if k >= 16 {
                far = far.max((tip - rest).norm());
            }
        }
        response.push((half, far));
    }
    let half_period = response
        .iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(1, |r| r.0);
    Ok(Resonance {
        scene: name.to_string(),
        half_period,
        response,
    })
}

/// Measures the stability map, the resonances and the long episodes; writes tables to `out`
/// and `stability.csv` to `out_dir`.
pub fn stability(
    args: &StabilityArgs,
    out_dir: &Path,
    out: &mut dyn Write,
) -> Result<StabilityReport, BenchError> {
    let bar = progress((args.scenes.len() * 5) as u64, "stability", args.progress);
    let mut rows = Vec::new();
    let mut resonances = Vec::new();
    for name in &args.scenes {
        let base = endless(name)?;
        bar.set_message(format!("{name} resonance"));
        let res = resonance(name, &base)?;
        let actions = stress(3 * base.compartments(), args.actions, res.half_period);
        resonances.push(res);
        bar.inc(1);
        for method in IntegratorKind::ALL {
            bar.set_message(format!("{name} {}", method.name()));
            let row = if method.is_adaptive() {
                let limit = largest_rtol(&base, &actions)?;
                StabilityRow {
                    scene: name.clone(),
                    method,
                    limit,
                    steps: 0,
                    margin: f64::NAN,
                }
            } else {
                let max = if method == IntegratorKind::Ros2 {
                    args.max_steps.min(128)
                } else {
                    args.max_steps
                };
                let fewest = fewest_steps(&base, method, max, &actions)?;
                let limit = match fewest {
                    Some(1) => f64::INFINITY,
                    Some(n) => 5.0 / n as f64,
                    None => 0.0,
                };
                StabilityRow {
                    scene: name.clone(),
                    method,
                    limit,
                    steps: fewest.unwrap_or(0),
                    margin: if method == IntegratorKind::Rk4 {
                        limit / 0.2
                    } else {
                        f64::NAN
                    },
                }
            };
            rows.push(row);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let mut long = Vec::new();
    for name in ["food", "legacy-food"] {
        if args.long_actions == 0 {
            break;
        }
        long.push(long_run(name, args)?);
    }

    writeln!(out, "{}", crate::machine())?;
    writeln!(
        out,
        "stability map: largest stable step (action = 5 time units; stress sequence of {} actions)\n",
        4 * args.actions
    )?;
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let (limit, steps) = if r.method.is_adaptive() {
                (format!("rtol {}", sci(r.limit)), "adaptive".to_string())
            } else if r.limit == 0.0 {
                ("none found".into(), "-".into())
            } else {
                (format!("{:.4}", r.limit), r.steps.to_string())
            };
            let margin = if r.margin.is_finite() {
                format!("{:.2}x", r.margin)
            } else {
                "".into()
            };
            vec![
                r.scene.clone(),
                r.method.name().to_string(),
                limit,
                steps,
                margin,
            ]
        })
        .collect();
    write_table(
        out,
        &[
            "scene",
            "method",
            "largest stable step",
            "fewest steps/action",
            "margin of 0.2",
        ],
        &cells,
    )?;
    writeln!(
        out,
        "\nresonance: tip excursion under dorsal/ventral bang-bang\n"
    )?;
    let res_cells: Vec<Vec<String>> = resonances
        .iter()
        .map(|r| {
            let resp: Vec<String> = r
                .response
                .iter()
                .map(|(h, d)| format!("{h}: {d:.2}"))
                .collect();
            vec![r.scene.clone(), r.half_period.to_string(), resp.join(", ")]
        })
        .collect();
    write_table(
        out,
        &[
            "scene",
            "resonant half-period (actions)",
            "half-period: tip excursion",
        ],
        &res_cells,
    )?;
    if !long.is_empty() {
        writeln!(out, "\nlong random episodes (RK4 25 x 0.2)\n")?;
        let long_cells: Vec<Vec<String>> = long
            .iter()
            .map(|l| {
                vec![
                    l.scene.clone(),
                    l.actions.to_string(),
                    format!("{:.3} – {:.3}", l.area[0], l.area[1]),
                    format!("{:.3}", l.reach),
                    if l.stable { "yes".into() } else { "NO".into() },
                ]
            })
            .collect();
        write_table(
            out,
            &[
                "scene",
                "actions",
                "area ratio range",
                "reach (arm lengths)",
                "stable",
            ],
            &long_cells,
        )?;
    }
    write_csv(
        &out_dir.join("stability.csv"),
        &[
            "scene",
            "method",
            "limit",
            "fewest_steps_per_action",
            "margin",
        ],
        &rows
            .iter()
            .map(|r| {
                vec![
                    r.scene.clone(),
                    r.method.name().to_string(),
                    format!("{}", r.limit),
                    r.steps.to_string(),
                    format!("{}", r.margin),
                ]
            })
            .collect::<Vec<_>>(),
    )?;
    Ok(StabilityReport {
        rows,
        resonance: resonances,
        long,
    })
}

/// A long random episode at the default settings.
fn long_run(name: &str, args: &StabilityArgs) -> Result<LongRun, BenchError> {
    let scene = endless(name)?;
    let bounds = Bounds::of(&scene);
    let n = 3 * scene.compartments();
    let mut env = env_of(scene)?;
    let bar = progress(args.long_actions as u64, name, args.progress);
    let mut rng_actions = random_actions(11, n, 1000);
    let (mut lo, mut hi, mut reach, mut ok) = (f64::INFINITY, 0.0f64, 0.0f64, true);
    for k in 0..args.long_actions {
        if k % 1000 == 0 && k > 0 {
            rng_actions = random_actions(11 + k as u64, n, 1000);
            bar.set_position(k as u64);
        }
        let out = env
            .step(&rng_actions[k % 1000])
            .expect("an endless episode steps");
        let m = bounds.measure(&env);
        if out.info.reason == Some(EndReason::Diverged) || !m.0.is_finite() {
            ok = false;
            break;
        }
        lo = lo.min(m.0);
        hi = hi.max(m.1);
        reach = reach.max(m.2);
        ok &= bounds.inside(m);
    }
    bar.finish_and_clear();
    Ok(LongRun {
        scene: name.to_string(),
        actions: args.long_actions,
        area: [lo, hi],
        reach,
        stable: ok,
    })
}
