//! The recording format: JSON Lines, one [`Line`] per line.
//!
//! A recording is a [`Header`] followed by episodes; an episode is a [`ResetLine`] and the
//! [`StepLine`]s after it. A new header may follow (the session built a new environment).
//! The header carries the whole scene as used, after overrides, so a replay never depends on
//! a built-in scene that may have changed since. f64 values round-trip exactly through
//! serde_json (the workspace enables `float_roundtrip`), which is what makes bit-for-bit
//! verification possible.

use std::borrow::Cow;

use octopus_sim::scene::IntegratorSpec;
use octopus_sim::{Env, ResetInfo, ResetOptions, Scene, StepInfo, Variant};
use serde::{Deserialize, Serialize};

/// The `format` field of every header.
pub const FORMAT_NAME: &str = "octopus-recording";

/// The format version this crate writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// One line of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Line<'a> {
    /// Starts a recording, or a new environment within one.
    Header(Box<Header>),
    /// Starts an episode.
    Reset(ResetLine<'a>),
    /// One action and what it produced.
    Step(StepLine<'a>),
}

/// Everything needed to rebuild the environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Always [`FORMAT_NAME`].
    pub format: String,
    /// [`FORMAT_VERSION`] of the writer.
    pub version: u32,
    /// Version of the octopus-sim crate that recorded (informative: a replay with another
    /// version that still agrees bit for bit is fine).
    pub sim_version: String,
    /// The scene's variant (also inside `scene`; repeated for people reading the file).
    pub variant: Variant,
    /// The scene's integrator (also inside `scene`; repeated for the same reason).
    pub integrator: IntegratorSpec,
    /// Whether out-of-range actions were clamped before the env saw them. Recorded actions
    /// are always the ones the env received, so replay does not need it.
    pub clamp_actions: bool,
    /// Who recorded, e.g. `server session 12` (free text, optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// The full scene as used, after overrides.
    pub scene: Scene,
}

impl Header {
    /// The header of a recording of `env`.
    pub fn new(env: &Env, clamp_actions: bool) -> Header {
        let scene = env.scene().clone();
        Header {
            format: FORMAT_NAME.to_string(),
            version: FORMAT_VERSION,
            sim_version: octopus_sim::VERSION.to_string(),
            variant: scene.variant,
            integrator: scene.integrator,
            clamp_actions,
            source: None,
            scene,
        }
    }

    /// Why this header cannot be replayed by this crate, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        if self.format != FORMAT_NAME {
            return Err(format!(
                "format is {:?}, expected {FORMAT_NAME:?}",
                self.format
            ));
        }
        if self.version != FORMAT_VERSION {
            return Err(format!(
                "format version {} is not supported (this build reads version {FORMAT_VERSION})",
                self.version
            ));
        }
        if self.variant != self.scene.variant || self.integrator != self.scene.integrator {
            return Err("the header's variant or integrator differs from its scene's".into());
        }
        Ok(())
    }
}

/// A reset and the observation it produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetLine<'a> {
    /// The seed the reset was called with (`None`: the next episode of the current seed).
    pub seed: Option<u64>,
    /// The reset options.
    #[serde(default)]
    pub options: ResetOptions,
    /// The seed in force and the episode index, which together fix the random draws.
    pub info: ResetInfo,
    /// The observation after the reset.
    pub observation: Cow<'a, [f64]>,
}

/// An action as the env received it and everything the step returned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepLine<'a> {
    /// The action (after clamping, if the session clamps).
    pub action: Cow<'a, [f64]>,
    /// The observation after the step.
    pub observation: Cow<'a, [f64]>,
    /// The step's reward.
    pub reward: f64,
    /// The episode ended inside the task.
    pub terminated: bool,
    /// The episode was cut by the time limit.
    pub truncated: bool,
    /// The step's details.
    pub info: StepInfo,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_round_trip_every_bit() {
        // Values whose shortest decimal forms are long, and the extremes of f64.
        let awkward = vec![
            0.1 + 0.2,
            f64::MIN_POSITIVE,
            f64::MAX,
            -1.0 / 3.0,
            5e-324,
            f64::from_bits(0x3ff0_0000_0000_0001),
        ];
        let line = Line::Step(StepLine {
            action: Cow::Borrowed(&awkward),
            observation: Cow::Borrowed(&awkward),
            reward: -0.01,
            terminated: false,
            truncated: true,
            info: StepInfo {
                elapsed_steps: 3,
                eaten: vec![1],
                targets_hit: vec![],
                reason: None,
            },
        });
        let text = serde_json::to_string(&line).unwrap();
        assert!(text.starts_with(r#"{"kind":"step","#), "{text}");
        let back: Line = serde_json::from_str(&text).unwrap();
        let Line::Step(s) = back else {
            panic!("not a step: {text}")
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&s.observation), bits(&awkward));
        assert_eq!(bits(&s.action), bits(&awkward));
    }

    #[test]
    fn a_header_names_what_it_cannot_read() {
        let env = Env::new(Scene::builtin("target").unwrap()).unwrap();
        let mut h = Header::new(&env, false);
        assert_eq!(h.check(), Ok(()));
        h.version = 99;
        assert!(h.check().unwrap_err().contains("format version 99"));
        h.version = FORMAT_VERSION;
        h.variant = Variant::Legacy;
        assert!(h.check().unwrap_err().contains("variant"));
    }
}
