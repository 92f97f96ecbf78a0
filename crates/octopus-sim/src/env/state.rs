//! Saving and restoring the complete env state.

use super::EnvState;
use crate::error::EnvError;
use crate::Env;

impl Env {
    /// The complete state: restoring it with [`set_state`](Env::set_state) reproduces every
    /// later step bit for bit.
    pub fn state(&self) -> EnvState {
        self.episode
            .state(&self.model(), &self.y, &self.dynamics.activation)
    }

    /// Restores a state taken from an env of the same scene. It is checked whole before
    /// anything changes; a refused state leaves the env as it was.
    pub fn set_state(&mut self, s: &EnvState) -> Result<(), EnvError> {
        self.episode.check_state(&self.model(), s)?;
        self.pending = None;
        let model = super::Model {
            scene: &self.scene,
            layout: self.dynamics.layout,
            base: &self.dynamics.base,
            initial: &self.initial,
        };
        self.episode.set_state(
            &model,
            s,
            &mut self.y,
            &mut self.dynamics.activation,
            &mut self.dynamics.bodies.active,
        );
        self.refresh_observation();
        Ok(())
    }
}
