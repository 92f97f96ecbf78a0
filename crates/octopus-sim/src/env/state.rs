//! Saving and restoring the complete env state.

use super::{EnvState, EpisodeStatus};
use crate::error::EnvError;
use crate::task::{TaskState, Tracker};
use crate::Env;

impl Env {
    /// The complete state: restoring it with [`set_state`](Env::set_state) reproduces every
    /// later step bit for bit.
    pub fn state(&self) -> EnvState {
        let task = match &self.tracker {
            Tracker::Food(t) => TaskState {
                eaten: t.eaten.clone(),
                ..TaskState::default()
            },
            Tracker::Target(t) => TaskState {
                progress: t.progress.clone(),
                accomplished: t.accomplished.clone(),
                targets: t.positions.clone(),
                ..TaskState::default()
            },
        };
        EnvState {
            ode: self.y.clone(),
            activations: self.dynamics.activation.clone(),
            elapsed_steps: self.elapsed,
            status: self.status,
            task,
            seed: self.seed,
            episode: self.episode,
        }
    }

    /// Restores a state taken from an env of the same scene. It is checked whole before
    /// anything changes; a refused state leaves the env as it was.
    pub fn set_state(&mut self, s: &EnvState) -> Result<(), EnvError> {
        self.check_state(s)?;
        self.pending = None;
        self.y.copy_from_slice(&s.ode);
        self.dynamics.activation.copy_from_slice(&s.activations);
        self.elapsed = s.elapsed_steps;
        self.status = s.status;
        self.seed = s.seed;
        self.episode = s.episode;
        self.has_reset = s.status != EpisodeStatus::NotStarted;
        let layout = self.dynamics.layout;
        self.dynamics.bodies.active.fill(true);
        match &mut self.tracker {
            Tracker::Food(t) => {
                t.eaten.copy_from_slice(&s.task.eaten);
                for (k, &e) in t.eaten.iter().enumerate() {
                    self.dynamics.bodies.active[layout.food(k)] = !e;
                }
            }
            Tracker::Target(t) => {
                t.progress.copy_from_slice(&s.task.progress);
                t.accomplished.copy_from_slice(&s.task.accomplished);
                t.positions.copy_from_slice(&s.task.targets);
            }
        }
        Ok(())
    }

    fn check_state(&self, s: &EnvState) -> Result<(), EnvError> {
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
        len("ode", s.ode.len(), self.y.len())?;
        if let Some(i) = s.ode.iter().position(|x| !x.is_finite()) {
            return Err(bad("ode", format!("value {i} is not finite")));
        }
        let bound = self.scene.divergence_bound;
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
            self.dynamics.activation.len(),
        )?;
        if let Some(i) = s.activations.iter().position(|a| !(0.0..=1.0).contains(a)) {
            return Err(bad("activations", format!("value {i} is not in [0, 1]")));
        }
        let t = &s.task;
        match &self.tracker {
            Tracker::Food(f) => {
                len("task.eaten", t.eaten.len(), f.eaten.len())?;
                len("task.progress", t.progress.len(), 0)?;
                len("task.accomplished", t.accomplished.len(), 0)?;
                len("task.targets", t.targets.len(), 0)?;
            }
            Tracker::Target(g) => {
                len("task.eaten", t.eaten.len(), 0)?;
                len("task.progress", t.progress.len(), g.node_count())?;
                len("task.accomplished", t.accomplished.len(), g.node_count())?;
                len("task.targets", t.targets.len(), g.positions.len())?;
                if t.targets.iter().flatten().any(|x| !x.is_finite()) {
                    return Err(bad("task.targets", "positions must be finite".into()));
                }
                if let Some(i) = (0..g.node_count()).find(|&i| t.progress[i] > g.max_progress(i)) {
                    return Err(bad(
                        "task.progress",
                        format!("value {i} = {} is out of range", t.progress[i]),
                    ));
                }
            }
        }
        Ok(())
    }
}
