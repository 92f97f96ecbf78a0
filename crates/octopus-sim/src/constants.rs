//! The physical constants of a scene.
//!
//! One table, [`constants!`] below, declares each constant once: its doc (unit, which law reads
//! it), its name in scene files and overrides, and its 2006 default. The struct, its `Default`,
//! [`Constants::entries`] and [`Constants::get_mut`] are generated from it, so a force term's new
//! constant is one line here (and, if the 2006 `settings.xml` names it, one in `scene/xml.rs`).

use serde::{Deserialize, Serialize};

/// Declares the constants: `/// doc` then `name: default,` for each.
macro_rules! constants {
    ($($(#[doc = $doc:expr])+ $name:ident: $default:expr,)*) => {
        /// Every tweakable physical constant. Defaults are the 2006 values (`settings.xml`); each
        /// field says which law reads it. Names are the snake_case forms used in scene files and
        /// in overrides.
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct Constants {
            $($(#[doc = $doc])+ pub $name: f64,)*
        }

        impl Default for Constants {
            fn default() -> Self {
                Constants { $($name: $default,)* }
            }
        }

        impl Constants {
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
        }
    };
}

constants! {
    /// Gravitational acceleration `a_g`; also the buoyancy acceleration (default: `0.01`).
    gravity: 0.01,
    /// Water surface height `y_surf`: buoyancy acts strictly below it (default: `5`).
    surface_level: 5.0,
    /// Isotropic quadratic fluid friction `k_f` of the described model (default: `1`, the 2006
    /// program's isotropic coefficient, which is its perpendicular one).
    fluid_friction: 1.0,
    /// Legacy anisotropic friction along the proximal edge, `k_t` (default: `0.2`).
    friction_tangential: 0.2,
    /// Legacy friction across the proximal edge, `k_n`; also legacy food friction (default: `1`).
    friction_perpendicular: 1.0,
    /// Pressure constant `k_p` (default: `10`).
    pressure: 10.0,
    /// Muscle contraction constant `k_active` (default: `0.1`).
    muscle_active: 0.1,
    /// Passive muscle fibre constant `k_passive` (default: `0.05`).
    muscle_passive: 0.05,
    /// Minimum normalised length `k_length` below which a muscle exerts no force (default: `0.4`).
    muscle_min_length: 0.4,
    /// Legacy muscle damping on the length rate; negative in 2006 (default: `-0.3`).
    muscle_damping: -0.3,
    /// Repulsion constant `k_r` (default: `0.04`).
    repulsion_constant: 0.04,
    /// Repulsion power `p_r` (default: `2.3`).
    repulsion_power: 2.3,
    /// Repulsion threshold distance `T_r`; pairs closer than this repel (default: `0.7`).
    repulsion_threshold: 0.7,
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
