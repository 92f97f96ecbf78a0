//! The part of an environment that is not physics: the task tracker, where the episode is,
//! the seed in force; resetting, checking an action, finishing a step, saving and restoring.
//!
//! [`Env`](super::Env) and the environments of a [`crate::EnvBatch`] share it, so an
//! environment behaves the same whichever way it is stepped.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{EndReason, EnvState, EpisodeStatus, ResetInfo, ResetOptions, StepInfo};
use crate::bodies::Layout;
use crate::error::EnvError;
use crate::forces::Base;
use crate::math::Vec2;
use crate::scene::Scene;
use crate::task::{outside_bounds, uniform, Draw, StepView, Tracker};

/// What the episode logic reads of an env's model.
#[derive(Clone, Copy)]
pub(crate) struct Model<'a> {
    pub scene: &'a Scene,
    pub layout: Layout,
    pub base: &'a Base,
    /// The scene's initial state, before any per-reset randomisation.
    pub initial: &'a [f64],
}

/// One environment's episode.
#[derive(Debug, Clone)]
pub(crate) struct Episode {
    pub tracker: Tracker,
    pub status: EpisodeStatus,
    pub elapsed: u64,
    pub seed: u64,
    pub episode: u64,
    pub has_reset: bool,
}

impl Episode {
    /// No episode yet.
    pub fn new(scene: &Scene) -> Self {
        Episode {
            tracker: scene.task.tracker(),
            status: EpisodeStatus::NotStarted,
            elapsed: 0,
            seed: 0,
            episode: 0,
            has_reset: false,
        }
    }

    /// The scene's initial state (the observation layout), base angle `theta0`.
    pub fn initial_state(scene: &Scene, layout: Layout, theta0: f64) -> Vec<f64> {
        let mut initial = vec![0.0; layout.state_len()];
        initial[0] = theta0;
        let c = layout.compartments;
        for (j, pair) in scene.arm.pairs.iter().enumerate().skip(1) {
            put(
                &mut initial,
                2 + 4 * (j - 1),
                pair.upper.position,
                pair.upper.velocity,
            );
            put(
                &mut initial,
                2 + 4 * (c + j - 1),
                pair.lower.position,
                pair.lower.velocity,
            );
        }
        for (k, body) in scene.task.bodies().iter().enumerate() {
            put(
                &mut initial,
                layout.food_offset(k),
                body.position,
                body.velocity,
            );
        }
        initial
    }

    /// Starts an episode (see [`Env::reset`](super::Env::reset)): writes its first state into
    /// `y`, makes all food `active` and the `activation` zero.
    pub fn reset(
        &mut self,
        m: &Model,
        seed: Option<u64>,
        options: &ResetOptions,
        y: &mut [f64],
        active: &mut [bool],
        activation: &mut [f64],
    ) -> Result<ResetInfo, EnvError> {
        check_options(m, options)?;
        // NOTE: nothing changes until the new episode's state is known to fit the observation
        // bounds: the seed, the counter and the state are computed first and committed at the
        // end, so a refused reset leaves the environment as it was.
        let (seed, episode) = match seed {
            Some(s) => (s, 0),
            None if self.has_reset => (self.seed, self.episode + 1),
            None => (self.seed, self.episode),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(episode);
        let rand = m.scene.randomize;
        let drawn_angle = rand.base_angle.map(|[lo, hi]| uniform(&mut rng, lo, hi));
        let angle = options.base_angle.or(drawn_angle).unwrap_or(0.0);

        // A copy, not `y`: that may hold the state before an action in progress, which a
        // refused reset must leave as it was.
        let mut first = m.initial.to_vec();
        rotate_arm(m, &mut first, angle);
        // NOTE: the task draws into a copy of its tracker, committed with the state.
        let mut tracker = self.tracker.clone();
        let task = &m.scene.task;
        task.reset(
            &mut tracker,
            &mut Draw::new(&mut rng, m.layout, &rand, options, &mut first),
        );
        check_bounds(m, &first, options)?;
        task.check_reset(&tracker, options, m.scene.divergence_bound)?;
        y.copy_from_slice(&first);
        self.tracker = tracker;
        self.seed = seed;
        self.episode = episode;
        self.has_reset = true;
        active.fill(true);
        activation.fill(0.0);
        self.elapsed = 0;
        self.status = EpisodeStatus::Running;
        Ok(ResetInfo {
            seed: self.seed,
            episode: self.episode,
        })
    }

    /// Refuses a step before the first reset or after the episode's end, or with an action
    /// that is not `3C` values in `[0, 1]`.
    pub fn check_step(&self, m: &Model, action: &[f64]) -> Result<(), EnvError> {
        match self.status {
            EpisodeStatus::NotStarted => return Err(EnvError::NoEpisode),
            EpisodeStatus::Over => return Err(EnvError::EpisodeOver),
            EpisodeStatus::Running => {}
        }
        let expected = 3 * m.layout.compartments;
        if action.len() != expected {
            return Err(EnvError::ActionLength {
                got: action.len(),
                expected,
            });
        }
        for (index, &value) in action.iter().enumerate() {
            if !value.is_finite() {
                return Err(EnvError::ActionNotFinite { index, value });
            }
            if !(0.0..=1.0).contains(&value) {
                return Err(EnvError::ActionOutOfRange { index, value });
            }
        }
        Ok(())
    }

    /// The end of a step that took the state from `y_prev` to `y`: divergence (the state goes
    /// back to `y_prev`), the task (eaten food is no longer `active`), the time limit. Fills
    /// `info` (whose lists the caller has emptied) and returns the reward and whether the
    /// episode terminated or was truncated.
    pub fn finish_step(
        &mut self,
        m: &Model,
        y: &mut [f64],
        y_prev: &[f64],
        active: &mut [bool],
        info: &mut StepInfo,
    ) -> (f64, bool, bool) {
        self.elapsed += 1;
        info.elapsed_steps = self.elapsed;
        info.reason = None;
        let step_reward = m.scene.task.step_reward();
        let bound = m.scene.divergence_bound;
        if y.iter().any(|x| !x.is_finite() || x.abs() > bound) {
            // NOTE: the last good state stays the observation, so no NaN ever leaves the env.
            y.copy_from_slice(y_prev);
            self.status = EpisodeStatus::Over;
            info.reason = Some(EndReason::Diverged);
            return (step_reward, true, false);
        }
        let (achieved, done) = self.check_task(m, y, active, info);
        let terminated = done;
        let truncated = !terminated && self.elapsed >= m.scene.task.time_limit();
        if terminated || truncated {
            self.status = EpisodeStatus::Over;
            info.reason = Some(if terminated {
                m.scene.task.complete_reason()
            } else {
                EndReason::TimeLimit
            });
        }
        (achieved.unwrap_or(step_reward), terminated, truncated)
    }

    /// Checks the task on the state `y`: the reward achieved (if any) and whether the task is
    /// complete.
    fn check_task(
        &mut self,
        m: &Model,
        y: &[f64],
        active: &mut [bool],
        info: &mut StepInfo,
    ) -> (Option<f64>, bool) {
        let bodies = m.layout.food(0);
        let mut view = StepView::new(
            y,
            m.layout,
            m.base,
            m.scene.resolved_laws().f32_hit_test,
            &mut active[bodies..],
        );
        let a = m.scene.task.check(&mut self.tracker, &mut view, info);
        (a.reward, a.complete)
    }

    /// The complete state with `y` and `activation` (see [`Env::state`](super::Env::state)).
    pub fn state(&self, m: &Model, y: &[f64], activation: &[f64]) -> EnvState {
        let task = m.scene.task.save(&self.tracker);
        EnvState {
            ode: y.to_vec(),
            activations: activation.to_vec(),
            elapsed_steps: self.elapsed,
            status: self.status,
            task,
            seed: self.seed,
            episode: self.episode,
        }
    }

    /// Restores `s` (checked with [`check_state`](Self::check_state)) into the episode, `y`,
    /// `activation` and the food's `active` flags.
    pub fn set_state(
        &mut self,
        m: &Model,
        s: &EnvState,
        y: &mut [f64],
        activation: &mut [f64],
        active: &mut [bool],
    ) {
        y.copy_from_slice(&s.ode);
        activation.copy_from_slice(&s.activations);
        self.elapsed = s.elapsed_steps;
        self.status = s.status;
        self.seed = s.seed;
        self.episode = s.episode;
        self.has_reset = s.status != EpisodeStatus::NotStarted;
        active.fill(true);
        let bodies = m.layout.food(0);
        m.scene
            .task
            .restore(&mut self.tracker, &s.task, &mut active[bodies..]);
    }

    pub fn check_state(&self, m: &Model, s: &EnvState) -> Result<(), EnvError> {
        let bad = |field: &str, reason: String| EnvError::InvalidState {
            field: field.to_string(),
            reason,
        };
        let len = |field: &str, got: usize, expected: usize| {
            if got == expected {
                Ok(())
            } else {
                Err(bad(field, format!("has {got} values, expected {expected}")))
            }
        };
        len("ode", s.ode.len(), m.layout.state_len())?;
        if let Some(i) = s.ode.iter().position(|x| !x.is_finite()) {
            return Err(bad("ode", format!("value {i} is not finite")));
        }
        let bound = m.scene.divergence_bound;
        if let Some(i) = s.ode.iter().position(|x| x.abs() > bound) {
            return Err(bad(
                "ode",
                format!(
                    "value {i} = {} exceeds the divergence bound {bound}",
                    s.ode[i]
                ),
            ));
        }
        len(
            "activations",
            s.activations.len(),
            3 * m.layout.compartments,
        )?;
        if let Some(i) = s.activations.iter().position(|a| !(0.0..=1.0).contains(a)) {
            return Err(bad("activations", format!("value {i} is not in [0, 1]")));
        }
        check_counters(m, s)?;
        let (t, n) = (&s.task, m.scene.task.saved_lengths(&self.tracker));
        len("task.eaten", t.eaten.len(), n.eaten)?;
        len("task.progress", t.progress.len(), n.progress)?;
        len("task.accomplished", t.accomplished.len(), n.accomplished)?;
        len("task.targets", t.targets.len(), n.targets)?;
        m.scene.task.check_saved(&self.tracker, t, bound)
    }

    /// Writes what the task appends to the observation (see [`Task::observe`]) into `out`.
    ///
    /// [`Task::observe`]: crate::task::Task::observe
    pub fn observe(&self, m: &Model, out: &mut [f64]) {
        m.scene.task.observe(&self.tracker, out);
    }
}

/// The counters must describe an episode this environment could be in: a counter that
/// wrapped or ran past the time limit would never truncate the episode.
fn check_counters(m: &Model, s: &EnvState) -> Result<(), EnvError> {
    let bad = |field: &str, reason: String| EnvError::InvalidState {
        field: field.to_string(),
        reason,
    };
    let limit = m.scene.task.time_limit();
    let steps = s.elapsed_steps;
    match s.status {
        EpisodeStatus::NotStarted if steps != 0 => Err(bad(
            "elapsed_steps",
            format!("is {steps} with status not_started: an episode that has not started has taken no step (expected 0)"),
        )),
        EpisodeStatus::Running if steps >= limit => Err(bad(
            "elapsed_steps",
            format!(
                "is {steps} with status running: a running episode has taken fewer steps than \
                 the time limit {limit} (it is over at {limit})"
            ),
        )),
        EpisodeStatus::Over if steps > limit => Err(bad(
            "elapsed_steps",
            format!("is {steps}, more than the time limit {limit} of this scene"),
        )),
        _ if s.episode == u64::MAX => Err(bad(
            "episode",
            format!(
                "is {}: the next reset would have no episode number left (at most {})",
                u64::MAX,
                u64::MAX - 1
            ),
        )),
        _ => Ok(()),
    }
}

/// Refuses a reset whose state would put a value outside the declared observation bounds
/// (the scene's `divergence_bound`) on the wire (the task checks its own values:
/// `Task::check_reset`). The scene's own draws are checked by scene validation, so a refusal
/// names the option responsible.
fn check_bounds(m: &Model, y: &[f64], o: &ResetOptions) -> Result<(), EnvError> {
    let bound = m.scene.divergence_bound;
    let outside = |v: f64| !v.is_finite() || v.abs() > bound;
    let refuse = |field: &str, what: String| outside_bounds(field, what, bound);
    let layout = m.layout;
    if let Some(i) = y.iter().position(|&v| outside(v)) {
        let food = (0..layout.food).find(|&k| {
            let at = layout.food_offset(k);
            (at..at + 4).contains(&i)
        });
        return Err(match (food, o.base_angle, &o.food_positions) {
            (Some(k), _, Some(ps)) => refuse(
                "food_positions",
                format!("position {k} = [{:?}, {:?}]", ps[k][0], ps[k][1]),
            ),
            (None, Some(a), _) if i == 0 => refuse(
                "base_angle",
                format!("{a:?} turns the base angle to {:?}, which", y[0]),
            ),
            (None, Some(a), _) => refuse(
                "base_angle",
                format!(
                    "{a:?} turns the arm until observation value {i} = {:?}, which",
                    y[i]
                ),
            ),
            _ => refuse(
                "(scene)",
                format!(
                    "the scene's own reset puts observation value {i} at {:?}, which",
                    y[i]
                ),
            ),
        });
    }
    Ok(())
}

fn check_options(m: &Model, o: &ResetOptions) -> Result<(), EnvError> {
    let bad = |field: &str, reason: String| EnvError::InvalidOptions {
        field: field.to_string(),
        reason,
    };
    if let Some(a) = o.base_angle {
        if !a.is_finite() {
            return Err(bad("base_angle", format!("{a} is not a finite number")));
        }
    }
    let lists = [
        ("food_positions", &o.food_positions, m.scene.food_count()),
        (
            "target_positions",
            &o.target_positions,
            m.scene.target_count(),
        ),
    ];
    for (field, list, expected) in lists {
        if let Some(ps) = list {
            if ps.len() != expected {
                return Err(bad(
                    field,
                    format!("has {} positions, expected {expected}", ps.len()),
                ));
            }
            if let Some(i) = ps
                .iter()
                .position(|p| !p[0].is_finite() || !p[1].is_finite())
            {
                return Err(bad(field, format!("position {i} is not finite")));
            }
        }
    }
    Ok(())
}

/// Turns the arm (not the food) rigidly by `angle` about the base centre.
fn rotate_arm(m: &Model, y: &mut [f64], angle: f64) {
    if angle == 0.0 {
        return;
    }
    let (s, c) = angle.sin_cos();
    let rot = |v: Vec2| Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y);
    let center = m.base.center;
    y[0] += angle;
    for slot in 0..2 * m.layout.compartments {
        let o = 2 + 4 * slot;
        let p = center + rot(Vec2::new(y[o], y[o + 1]) - center);
        let v = rot(Vec2::new(y[o + 2], y[o + 3]));
        y[o..o + 4].copy_from_slice(&[p.x, p.y, v.x, v.y]);
    }
}

fn put(y: &mut [f64], o: usize, p: [f64; 2], v: [f64; 2]) {
    y[o..o + 4].copy_from_slice(&[p[0], p[1], v[0], v[1]]);
}
