//! Model variants: which law each force term follows.
//!
//! A variant is data in the scene, not a fork of the code: it names a preset of [`Laws`], and a
//! scene may override single laws to mix them (for instance the described model with the legacy
//! square-root pressure, to study that one difference).

use serde::{Deserialize, Serialize};

/// The two model presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The physics description of 2006, word for word.
    #[default]
    Described,
    /// What the 2006 Java program really computes (`shared/reference/LEGACY-MODEL.md`).
    Legacy,
}

/// Pressure magnitude law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PressureLaw {
    /// `k_p (A − A_des)` along normalised, length-weighted inward vertex normals.
    Linear,
    /// Legacy: `sgn(A) sgn(P) sqrt(|P|)`, `P = k_p (|A| − |A_des|)`, along the unnormalised
    /// rotated edges.
    SquareRoot,
}

/// Fluid friction law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionLaw {
    /// `−k_f |v| v` on every particle.
    Isotropic,
    /// Legacy: arm nodes split velocity along (`k_t`) and across (`k_n`) their proximal edge,
    /// base nodes have none, food is isotropic with `k_n`.
    Anisotropic,
}

/// Muscle law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MuscleLaw {
    /// `(a k_active + k_passive)(L/L_rest − k_length)` above the cut-off, the same constants for
    /// every muscle.
    Plain,
    /// Legacy: constants scaled per muscle (`0.5 w²/L0` longitudinal, `L0` transversal) plus a
    /// linear damper on the length rate.
    ScaledDamped,
}

/// Law of the base pair's angular acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseLaw {
    /// `alpha = atan2(F_tan, r)`.
    Atan2,
    /// Legacy: `alpha = atan2(F_tan, r) / m_U0`.
    Atan2PerMass,
}

/// The resolved law of every term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Laws {
    /// Pressure law.
    pub pressure: PressureLaw,
    /// Friction law.
    pub friction: FrictionLaw,
    /// Muscle law.
    pub muscle: MuscleLaw,
    /// Base law.
    pub base: BaseLaw,
    /// Legacy rounds compartment corners to `f32` before the target hit test.
    pub f32_hit_test: bool,
}

impl Variant {
    /// The laws this preset stands for.
    pub fn laws(self) -> Laws {
        match self {
            Variant::Described => Laws {
                pressure: PressureLaw::Linear,
                friction: FrictionLaw::Isotropic,
                muscle: MuscleLaw::Plain,
                base: BaseLaw::Atan2,
                f32_hit_test: false,
            },
            Variant::Legacy => Laws {
                pressure: PressureLaw::SquareRoot,
                friction: FrictionLaw::Anisotropic,
                muscle: MuscleLaw::ScaledDamped,
                base: BaseLaw::Atan2PerMass,
                f32_hit_test: true,
            },
        }
    }
}

/// Per-term overrides of a variant's laws; an absent entry keeps the variant's law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LawOverrides {
    /// Overrides the pressure law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pressure: Option<PressureLaw>,
    /// Overrides the friction law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<FrictionLaw>,
    /// Overrides the muscle law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub muscle: Option<MuscleLaw>,
    /// Overrides the base law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<BaseLaw>,
}

impl LawOverrides {
    /// True when nothing is overridden (so scene files can leave the table out).
    pub fn is_empty(&self) -> bool {
        *self == LawOverrides::default()
    }

    /// The variant's laws with these overrides applied.
    pub fn resolve(&self, variant: Variant) -> Laws {
        let base = variant.laws();
        Laws {
            pressure: self.pressure.unwrap_or(base.pressure),
            friction: self.friction.unwrap_or(base.friction),
            muscle: self.muscle.unwrap_or(base.muscle),
            base: self.base.unwrap_or(base.base),
            f32_hit_test: base.f32_hit_test,
        }
    }
}
