//! A batch gives every environment, bit for bit, what an `Env` of the same scene gives alone:
//! observations, rewards, flags, infos and states, through resets, episode ends (time limits,
//! food eaten, divergence), refused resets, restored states, steps in slices and in chunks, on every built-in
//! scene, a folded arm whose legs repel, both variants, both lane-parallel integrators, and a
//! scene stepped one environment after another (DOPRI5).

use octopus_sim::scene::{Arm, IntegratorKind, Node, NodePair, TaskSpec};
use octopus_sim::{
    BatchError, EndReason, Env, EnvBatch, EpisodeStatus, ResetOptions, Scene, Variant,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A 16-compartment arm folded into a hairpin whose legs are 0.6 apart (inside the repulsion
/// threshold), as in `tests/pruning.rs`.
fn hairpin(variant: Variant) -> Scene {
    let mut centre: Vec<([f64; 2], [f64; 2])> = Vec::new();
    for i in 0..=6 {
        centre.push(([i as f64, 0.5], [0.0, 1.0]));
    }
    for k in 1..=3 {
        let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / 4.0;
        let (s, c) = a.sin_cos();
        centre.push(([6.0 + 0.8 * c, 1.3 + 0.8 * s], [-c, -s]));
    }
    for i in (0..=6).rev() {
        centre.push(([i as f64, 2.1], [0.0, -1.0]));
    }
    let mut scene = Scene::builtin("target").unwrap();
    scene.name = format!("hairpin ({variant:?})");
    scene.variant = variant;
    scene.arm = Arm {
        pairs: centre
            .iter()
            .map(|(p, n)| {
                let node = |s: f64| Node {
                    mass: 1.0,
                    position: [p[0] + s * 0.5 * n[0], p[1] + s * 0.5 * n[1]],
                    velocity: [0.0, 0.0],
                };
                NodePair {
                    upper: node(1.0),
                    lower: node(-1.0),
                }
            })
            .collect(),
    };
    scene.validate().unwrap();
    scene
}

/// How a run steps the batch.
#[derive(Clone, Copy, Debug)]
enum Mode {
    Whole,
    /// Slices of this many integrator steps.
    Slices(u32),
    /// Chunks of this many environments.
    Chunks(usize),
    /// Chunks of this many environments, the last first, each found anew with `nth` for
    /// every slice of 3 integrator steps (as a scheduler that owns the batch does).
    NthChunkSlices(usize),
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Runs `n` environments of `scene` for `actions` steps both ways and compares everything.
fn agree(scene: &Scene, n: usize, actions: usize, seed: u64, mode: Mode) -> Seen {
    let name = &scene.name;
    let mut batch = EnvBatch::new(scene.clone(), n).unwrap();
    let mut lone: Vec<Env> = (0..n).map(|_| Env::new(scene.clone()).unwrap()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut seen = Seen::default();
    let options = |k: usize| ResetOptions {
        base_angle: (k % 3 == 1).then_some(0.05 * k as f64),
        ..ResetOptions::default()
    };
    for (i, env) in lone.iter_mut().enumerate() {
        // Environment 0 is left unstarted for a while: skipped by the batch's steps.
        if i == 0 {
            continue;
        }
        let ctx = format!("{name}: first reset of {i}");
        seen.refused |= !reset_both(env, &mut batch, i, Some(seed + i as u64), &options(i), &ctx);
    }
    let a = batch.spec().action_space.len();
    let mut ended = 0;
    for k in 0..actions {
        if k == 5 {
            lone[0].reset(Some(99), &ResetOptions::default()).unwrap();
            batch.reset(0, Some(99), &ResetOptions::default()).unwrap();
        }
        let flat: Vec<f64> = (0..n * a).map(|_| rng.gen()).collect();
        match mode {
            Mode::Whole => batch.step(&flat).unwrap(),
            Mode::Slices(budget) => {
                batch.begin_step(&flat).unwrap();
                while !batch.continue_step(budget).unwrap() {}
            }
            Mode::Chunks(c) => {
                for mut chunk in batch.chunks_mut(c) {
                    let r = chunk.envs();
                    chunk.step(&flat[r.start * a..r.end * a]).unwrap();
                }
            }
            Mode::NthChunkSlices(c) => {
                let count = batch.chunks_mut(c).len();
                for k in (0..count).rev() {
                    let mut chunk = batch.chunks_mut(c).nth(k).unwrap();
                    let r = chunk.envs();
                    chunk.begin_step(&flat[r.start * a..r.end * a]).unwrap();
                    loop {
                        let mut chunk = batch.chunks_mut(c).nth(k).unwrap();
                        assert_eq!(chunk.envs(), r, "{name}: chunk {k} found again");
                        if chunk.continue_step(3).unwrap() {
                            break;
                        }
                    }
                }
                assert!(batch.chunks_mut(c).nth(count).is_none());
            }
        }
        for i in 0..n {
            let (done, rest) = lone.split_at_mut(i);
            let env = &mut rest[0];
            let ctx = format!("{name} ({mode:?}) env {i} action {k}");
            let running = env.status() == EpisodeStatus::Running;
            match batch.outcome(i) {
                Some(got) => {
                    assert!(running, "{ctx}: stepped while not running");
                    let want = env.step(&flat[i * a..(i + 1) * a]).unwrap();
                    assert_eq!(*got, want, "{ctx}");
                    assert_eq!(got.reward.to_bits(), want.reward.to_bits(), "{ctx}");
                    seen.eaten |= !want.info.eaten.is_empty();
                    seen.diverged |= want.info.reason == Some(EndReason::Diverged);
                }
                None => assert!(!running, "{ctx}: running but skipped"),
            }
            assert_eq!(bits(batch.observation(i)), bits(env.observation()), "{ctx}");
            assert_eq!(batch.status(i), env.status(), "{ctx}");
            if env.status() == EpisodeStatus::Over {
                ended += 1;
                seen.refused |= !reset_both(env, &mut batch, i, None, &options(k), &ctx);
            } else if (k + i) % 37 == 36 {
                // A reset in the middle of an episode.
                let seed = Some(k as u64);
                let started = reset_both(env, &mut batch, i, seed, &ResetOptions::default(), &ctx);
                assert!(started, "{ctx}: the default start refused");
            } else if (k + i) % 53 == 52 {
                // A state restored from another environment of the batch (one already
                // compared after this step).
                let j = i.saturating_sub(1);
                if i > 0 && done[j].status() != EpisodeStatus::NotStarted {
                    let s = batch.state(j);
                    assert_eq!(s, done[j].state(), "{ctx}: state of {j}");
                    batch.set_state(i, &s).unwrap();
                    env.set_state(&s).unwrap();
                }
            }
        }
    }
    for (i, env) in lone.iter().enumerate() {
        assert_eq!(batch.state(i), env.state(), "{name}: final state of {i}");
    }
    assert!(ended > 0, "{name}: no episode ended");
    seen
}

/// Resets environment `i` of `batch` and its lone twin `env` alike and checks that both give
/// the same answer: the same infos, or the same refusal (a reset whose options would start the
/// arm outside the observation bounds is refused, honest spaces, and must change nothing in
/// either). Returns whether the reset was accepted.
fn reset_both(
    env: &mut Env,
    batch: &mut EnvBatch,
    i: usize,
    seed: Option<u64>,
    options: &ResetOptions,
    ctx: &str,
) -> bool {
    let status = env.status();
    let want = env
        .reset(seed, options)
        .map_err(|source| BatchError::Env { index: i, source });
    let got = batch.reset(i, seed, options);
    assert_eq!(got, want, "{ctx}: reset");
    if want.is_err() {
        assert_eq!(
            env.status(),
            status,
            "{ctx}: a refused reset changed the status"
        );
    }
    assert_eq!(
        batch.status(i),
        env.status(),
        "{ctx}: status after the reset"
    );
    assert_eq!(
        bits(batch.observation(i)),
        bits(env.observation()),
        "{ctx}: reset"
    );
    want.is_ok()
}

/// What a run went through.
#[derive(Default)]
struct Seen {
    eaten: bool,
    diverged: bool,
    /// A reset was refused (by both sides alike).
    refused: bool,
}

/// The scenes under test, each with a short time limit so that episodes end mid-run.
fn scenes() -> Vec<Scene> {
    let mut out = Vec::new();
    for name in ["food", "legacy-food", "target", "legacy-target"] {
        out.push(Scene::builtin(name).unwrap());
    }
    out.push(hairpin(Variant::Described));
    out.push(hairpin(Variant::Legacy));
    // Food in the mouth at once (eaten: inactive food), and an arm that leaves a tight bound
    // (diverged: the state goes back).
    let mut eat = Scene::builtin("legacy-food").unwrap();
    eat.name = "legacy food, mouth on the first piece".into();
    if let TaskSpec::Food(f) = &mut eat.task {
        f.mouth.center = [5.0, 3.0];
        f.mouth.radii = [0.5, 0.5];
    }
    out.push(eat);
    let mut tight = Scene::builtin("food").unwrap();
    tight.name = "food, tight divergence bound".into();
    tight.divergence_bound = 12.001;
    out.push(tight);
    let mut se = Scene::builtin("food").unwrap();
    se.name = "food, symplectic Euler".into();
    se.integrator.method = IntegratorKind::SymplecticEuler;
    (se.integrator.step, se.integrator.steps_per_action) = (0.1, 50);
    out.push(se);
    for s in &mut out {
        *s.task.time_limit_mut() = 25;
    }
    out
}

#[test]
fn a_batch_steps_each_environment_as_it_steps_alone() {
    for (k, scene) in scenes().iter().enumerate() {
        let batch = EnvBatch::new(scene.clone(), 1).unwrap();
        assert!(batch.in_lanes(), "{}", scene.name);
        let seen = agree(scene, 6, 110, k as u64, Mode::Whole);
        if scene.name.contains("mouth") {
            assert!(seen.eaten, "{}: nothing eaten", scene.name);
        }
        if scene.name.contains("bound") {
            assert!(seen.diverged, "{}: nothing diverged", scene.name);
            // Its bound lies just past the arm's reach: a turned start is refused.
            assert!(seen.refused, "{}: no reset refused", scene.name);
        }
    }
}

#[test]
fn slices_and_chunks_change_nothing() {
    let scene = &scenes()[1];
    agree(scene, 9, 60, 7, Mode::Slices(7));
    agree(scene, 9, 60, 8, Mode::Chunks(4));
    agree(&scenes()[4], 5, 60, 9, Mode::Chunks(1));
    agree(scene, 11, 60, 10, Mode::NthChunkSlices(4));
    agree(&scenes()[0], 9, 40, 11, Mode::NthChunkSlices(8));
}

#[test]
fn an_adaptive_scene_steps_its_environments_one_by_one() {
    let mut scene = Scene::builtin("food").unwrap();
    scene.name = "food, dopri5".into();
    scene.integrator.method = IntegratorKind::Dopri5;
    if let TaskSpec::Food(f) = &mut scene.task {
        f.time_limit = 15;
    }
    assert!(!EnvBatch::new(scene.clone(), 2).unwrap().in_lanes());
    agree(&scene, 3, 35, 3, Mode::Slices(5));
}

#[test]
fn refusals_change_nothing() {
    let mut batch = EnvBatch::new(Scene::builtin("food").unwrap(), 5).unwrap();
    for i in 0..5 {
        batch
            .reset(i, Some(i as u64), &ResetOptions::default())
            .unwrap();
    }
    let a = batch.spec().action_space.len();
    let before = batch.observations().to_vec();
    let mut actions = vec![0.5; 5 * a];
    assert!(batch.step(&actions[1..]).is_err());
    actions[3 * a + 2] = 1.5;
    let e = batch.step(&actions).unwrap_err();
    assert!(
        matches!(e, octopus_sim::BatchError::Env { index: 3, .. }),
        "{e}"
    );
    assert_eq!(batch.observations(), &before[..]);
    assert!(batch.outcome(0).is_none());
    actions[3 * a + 2] = 0.5;
    batch.begin_step(&actions).unwrap();
    assert!(batch.reset(1, None, &ResetOptions::default()).is_err());
    assert!(batch.begin_step(&actions).is_err());
    assert!(!batch.continue_step(3).unwrap());
    assert!(batch.abandon_step());
    assert_eq!(batch.observations(), &before[..]);
    assert_eq!(batch.status(2), EpisodeStatus::Over);
    assert!(batch.reset(7, None, &ResetOptions::default()).is_err());
}

#[test]
fn an_ended_episode_waits_for_a_reset() {
    for method in [IntegratorKind::Rk4, IntegratorKind::Dopri5] {
        let mut scene = Scene::builtin("food").unwrap();
        scene.integrator.method = method;
        let mut batch = EnvBatch::new(scene, 6).unwrap();
        for i in 1..6 {
            batch
                .reset(i, Some(i as u64), &ResetOptions::default())
                .unwrap();
        }
        let a = batch.spec().action_space.len();
        let actions = vec![0.5; 6 * a];
        batch.begin_step(&actions).unwrap();
        assert!(!batch.continue_step(1).unwrap(), "{method:?}");
        let before = batch.observation(5).to_vec();
        // Ending one abandons the step under way: the others' episodes end with it.
        batch.end_episode(5);
        assert_eq!(batch.observation(5), &before[..], "{method:?}");
        for i in 1..6 {
            assert_eq!(batch.status(i), EpisodeStatus::Over, "{method:?} env {i}");
        }
        batch.end_episode(0);
        assert_eq!(batch.status(0), EpisodeStatus::NotStarted, "{method:?}");
        batch.reset(2, None, &ResetOptions::default()).unwrap();
        batch.step(&actions).unwrap();
        assert!(batch.outcome(2).is_some(), "{method:?}");
        assert!(batch.outcome(3).is_none(), "{method:?}");
        batch.end_episode(2);
        assert_eq!(batch.status(2), EpisodeStatus::Over, "{method:?}");
        batch.reset(4, None, &ResetOptions::default()).unwrap();
        batch.reset(1, None, &ResetOptions::default()).unwrap();
        batch.end_episodes();
        assert_eq!(batch.status(0), EpisodeStatus::NotStarted, "{method:?}");
        for i in 1..6 {
            assert_eq!(batch.status(i), EpisodeStatus::Over, "{method:?} env {i}");
        }
    }
}

#[test]
fn a_batch_built_a_group_at_a_time_is_the_batch_built_at_once() {
    let scene = Scene::builtin("food").unwrap();
    let mut builder = octopus_sim::EnvBatchBuilder::new(scene.clone(), 9).unwrap();
    // Nine environments: two full lane groups and one of one.
    assert!(!builder.build_group());
    assert!(!builder.build_group());
    assert!(builder.build_group());
    assert!(builder.build_group(), "nothing left to build");
    let mut built = builder.finish();
    let mut at_once = EnvBatch::new(scene.clone(), 9).unwrap();
    // A builder finished early builds the rest.
    let mut early = octopus_sim::EnvBatchBuilder::new(scene, 9)
        .unwrap()
        .finish();
    let a = built.spec().action_space.len();
    let actions: Vec<f64> = (0..9 * a).map(|j| (j % 7) as f64 / 7.0).collect();
    for batch in [&mut built, &mut at_once, &mut early] {
        assert_eq!(batch.len(), 9);
        for i in 0..9 {
            batch
                .reset(i, Some(i as u64), &ResetOptions::default())
                .unwrap();
        }
        batch.step(&actions).unwrap();
    }
    assert_eq!(bits(built.observations()), bits(at_once.observations()));
    assert_eq!(bits(early.observations()), bits(at_once.observations()));
}
