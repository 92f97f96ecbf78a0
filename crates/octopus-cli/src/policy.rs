//! The simple policies of `octopus run` (`--policy`).
//!
//! Their own module, below both the flags that parse them (`args.rs`) and the loop that plays
//! them (`run.rs`), so that neither of those imports the other.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// How `run` chooses each action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Policy {
    /// Every activation 0: the relaxed arm.
    Zero,
    /// Every activation 1.
    One,
    /// Uniform in [0, 1], from a ChaCha8 generator seeded with `--seed`.
    Random,
    /// Every activation this value.
    Constant(f64),
    /// Dorsal and ventral muscles contract in antiphase, a wave running from base to tip
    /// (period 20 actions); transversal muscles at one half.
    Wave,
}

impl Policy {
    /// Parses `zero`, `one`, `random`, `wave` or `constant:X` with X in [0, 1].
    pub fn parse(s: &str) -> Result<Policy, String> {
        Ok(match s {
            "zero" => Policy::Zero,
            "one" => Policy::One,
            "random" => Policy::Random,
            "wave" => Policy::Wave,
            _ => {
                let x = s
                    .strip_prefix("constant:")
                    .ok_or_else(|| {
                        format!(
                            "unknown policy {s:?}: expected zero, one, random, wave or constant:X"
                        )
                    })?
                    .parse::<f64>()
                    .map_err(|e| format!("constant:X needs a number X: {e}"))?;
                if !(0.0..=1.0).contains(&x) {
                    return Err(format!("constant:{x}: X must be in [0, 1]"));
                }
                Policy::Constant(x)
            }
        })
    }

    /// Writes the action for step `t` (from 0) of an episode into `action`.
    pub fn act(self, t: u64, rng: &mut ChaCha8Rng, action: &mut [f64]) {
        match self {
            Policy::Zero => action.fill(0.0),
            Policy::One => action.fill(1.0),
            Policy::Constant(x) => action.fill(x),
            Policy::Random => action.iter_mut().for_each(|a| *a = rng.gen::<f64>()),
            Policy::Wave => {
                for (c, m) in action.chunks_mut(3).enumerate() {
                    let phase = std::f64::consts::TAU * (t as f64 / 20.0 - c as f64 / 12.0);
                    let s = 0.5 + 0.5 * phase.sin();
                    m.copy_from_slice(&[s, 0.5, 1.0 - s][..m.len()]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn policies_parse_and_stay_in_range() {
        assert_eq!(Policy::parse("zero"), Ok(Policy::Zero));
        assert_eq!(Policy::parse("constant:0.25"), Ok(Policy::Constant(0.25)));
        for bad in ["constant:1.5", "constant:x", "greedy", "constant:NaN"] {
            assert!(Policy::parse(bad).is_err(), "{bad}");
        }
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for p in [Policy::Random, Policy::Wave, Policy::One, Policy::Zero] {
            for t in 0..40 {
                let mut a = vec![-1.0; 36];
                p.act(t, &mut rng, &mut a);
                assert!(a.iter().all(|x| (0.0..=1.0).contains(x)), "{p:?} at {t}");
            }
        }
    }
}
