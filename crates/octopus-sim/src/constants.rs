//! The physical constants of a scene.

use serde::{Deserialize, Serialize};

/// Every tweakable physical constant. Defaults are the 2006 values (`settings.xml`); each field
/// says which law reads it. Names are the snake_case forms used in scene files and in overrides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Constants {
    /// Gravitational acceleration `a_g`; also the buoyancy acceleration (default: `0.01`).
    pub gravity: f64,
    /// Water surface height `y_surf`: buoyancy acts strictly below it (default: `5`).
    pub surface_level: f64,
    /// Isotropic quadratic fluid friction `k_f` of the described model (default: `1`, the 2006
    /// program's isotropic coefficient, which is its perpendicular one).
    pub fluid_friction: f64,
    /// Legacy anisotropic friction along the proximal edge, `k_t` (default: `0.2`).
    pub friction_tangential: f64,
    /// Legacy friction across the proximal edge, `k_n`; also legacy food friction (default: `1`).
    pub friction_perpendicular: f64,
    /// Pressure constant `k_p` (default: `10`).
    pub pressure: f64,
    /// Muscle contraction constant `k_active` (default: `0.1`).
    pub muscle_active: f64,
    /// Passive muscle fibre constant `k_passive` (default: `0.05`).
    pub muscle_passive: f64,
    /// Minimum normalised length `k_length` below which a muscle exerts no force (default: `0.4`).
    pub muscle_min_length: f64,
    /// Legacy muscle damping on the length rate; negative in 2006 (default: `-0.3`).
    pub muscle_damping: f64,
    /// Repulsion constant `k_r` (default: `0.04`).
    pub repulsion_constant: f64,
    /// Repulsion power `p_r` (default: `2.3`).
    pub repulsion_power: f64,
    /// Repulsion threshold distance `T_r`; pairs closer than this repel (default: `0.7`).
    pub repulsion_threshold: f64,
}

impl Default for Constants {
    fn default() -> Self {
        Constants {
            gravity: 0.01,
            surface_level: 5.0,
            fluid_friction: 1.0,
            friction_tangential: 0.2,
            friction_perpendicular: 1.0,
            pressure: 10.0,
            muscle_active: 0.1,
            muscle_passive: 0.05,
            muscle_min_length: 0.4,
            muscle_damping: -0.3,
            repulsion_constant: 0.04,
            repulsion_power: 2.3,
            repulsion_threshold: 0.7,
        }
    }
}

/// Lists every constant once; `entries` and `get_mut` are generated from this list so that
/// a new constant cannot be forgotten in one of them.
macro_rules! constant_names {
    ($($name:ident),* $(,)?) => {
        /// Number of constants.
        pub const COUNT: usize = [$(stringify!($name)),*].len();

        /// Every constant as `(name, value)`, in declaration order (for validation and
        /// overrides).
        pub fn entries(&self) -> [(&'static str, f64); Self::COUNT] {
            [$((stringify!($name), self.$name)),*]
        }

        /// A mutable reference to the constant called `name`, if there is one.
        pub fn get_mut(&mut self, name: &str) -> Option<&mut f64> {
            match name {
                $(stringify!($name) => Some(&mut self.$name),)*
                _ => None,
            }
        }
    };
}

impl Constants {
    constant_names!(
        gravity,
        surface_level,
        fluid_friction,
        friction_tangential,
        friction_perpendicular,
        pressure,
        muscle_active,
        muscle_passive,
        muscle_min_length,
        muscle_damping,
        repulsion_constant,
        repulsion_power,
        repulsion_threshold,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_entry_is_reachable_by_name() {
        let mut c = Constants::default();
        for (name, value) in Constants::default().entries() {
            assert_eq!(*c.get_mut(name).unwrap(), value, "{name}");
        }
        assert!(c.get_mut("buoyancy").is_none());
        // Every field is listed: the serialized struct has exactly these keys.
        let json = serde_json::to_value(Constants::default()).unwrap();
        let mut keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut names: Vec<&str> = c.entries().iter().map(|(n, _)| *n).collect();
        keys.sort();
        names.sort();
        assert_eq!(keys, names);
    }
}
