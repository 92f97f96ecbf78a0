//! Which compiled copy of the kernels runs.
//!
//! The kernels are written once, generic over the lane type, and compiled three times: for
//! plain x86-64, for AVX2, and for AVX2 with AVX-512F and AVX-512VL enabled. The third runs
//! the ladder (most of an evaluation) eight compartments at a time in 512-bit registers, which
//! cost what 256-bit ones do on the processors measured (`examples/lane_width.rs`), and the
//! passes around it in the second's four lanes, with 32 vector registers instead of 16 and
//! mask registers for the selects, so fewer values of an evaluation spill to the stack. All
//! three run the same IEEE operations in the same order, so they give the same bits (tested),
//! and the choice is one of speed only: the best the processor has, unless the environment
//! variable `OCTOPUS_SIMD` (`portable`, `avx2`, `avx512`) caps it, as NumPy's
//! `NPY_DISABLE_CPU_FEATURES` does, to compare the copies on one machine or to rule one out.

use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

/// A compiled copy of the kernels, from the plainest to the widest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Simd {
    /// Plain code for the target (on x86-64, SSE2): what the compiler packs by itself.
    Portable,
    /// One 256-bit AVX register per four lanes.
    Avx2,
    /// Compiled with AVX-512F and AVX-512VL: the ladder in eight lanes, 32 registers, mask
    /// registers.
    Avx512,
}

/// The environment variable that caps [`Simd::selected`].
pub const SIMD_ENV: &str = "OCTOPUS_SIMD";

/// A name that is not a [`Simd`] level.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown SIMD level {0:?} (known: portable, avx2, avx512)")]
pub struct UnknownSimd(pub String);

impl Simd {
    /// Every level, plainest first.
    pub const ALL: [Simd; 3] = [Simd::Portable, Simd::Avx2, Simd::Avx512];

    /// The level's name, as `OCTOPUS_SIMD` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Simd::Portable => "portable",
            Simd::Avx2 => "avx2",
            Simd::Avx512 => "avx512",
        }
    }

    /// The widest level this processor can run.
    pub fn supported() -> Simd {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") && has!("avx512f") && has!("avx512vl") {
                return Simd::Avx512;
            }
            if has!("avx2") {
                return Simd::Avx2;
            }
        }
        Simd::Portable
    }

    /// The cap `OCTOPUS_SIMD` sets: `Ok(None)` when unset or empty, an error when it names no
    /// level (a program's front end reports that; [`selected`](Simd::selected) ignores it).
    pub fn env_cap() -> Result<Option<Simd>, UnknownSimd> {
        match std::env::var(SIMD_ENV) {
            Ok(v) if !v.trim().is_empty() => v.parse().map(Some),
            Ok(_) | Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(v)) => {
                Err(UnknownSimd(v.to_string_lossy().into_owned()))
            }
        }
    }

    /// The level the kernels run at: [`supported`](Simd::supported), capped by
    /// `OCTOPUS_SIMD` (read once per process).
    pub fn selected() -> Simd {
        static SELECTED: OnceLock<Simd> = OnceLock::new();
        *SELECTED.get_or_init(|| {
            let best = Simd::supported();
            Simd::env_cap()
                .ok()
                .flatten()
                .map_or(best, |cap| cap.min(best))
        })
    }
}

impl fmt::Display for Simd {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Simd {
    type Err = UnknownSimd;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        Simd::ALL
            .into_iter()
            .find(|l| l.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| UnknownSimd(s.to_owned()))
    }
}

/// Defines a kernel method that runs the generic `$body::<L>` at the receiver's [`Simd`]
/// level (its field `simd`), with the lane type and target features of that level, and the
/// two feature-compiled copies it calls (`$avx2`, `$avx512`). One definition per kernel entry
/// point, so the copies cannot drift apart and a further level is added here once.
macro_rules! simd_method {
    (@copies $s:tt, $body:ident, $avx2:ident, $avx512:ident, ($($recv:tt)*), ($($arg:ident: $ty:ty),*)) => {
        /// The method's body compiled for AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(unsafe_code)]
        unsafe fn $avx2($($recv)*, $($arg: $ty),*) {
            $s.$body::<$crate::kernel::lanes::Avx>($($arg),*)
        }

        /// The method's body compiled for AVX2 with AVX-512's registers.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,avx512f,avx512vl")]
        #[allow(unsafe_code)]
        unsafe fn $avx512($($recv)*, $($arg: $ty),*) {
            $s.$body::<$crate::kernel::lanes::Avx512>($($arg),*)
        }
    };
    (@dispatch $s:tt, $body:ident, $avx2:ident, $avx512:ident, ($($arg:ident),*)) => {
        // SAFETY (both blocks): the receiver's `simd` is at most `Simd::supported()`, so the processor
        // has the features the copy is compiled for, which is all such a function requires
        // of its caller.
        #[allow(unsafe_code)]
        match $s.simd {
            #[cfg(target_arch = "x86_64")]
            $crate::kernel::simd::Simd::Avx512 => unsafe { $s.$avx512($($arg),*) },
            #[cfg(target_arch = "x86_64")]
            $crate::kernel::simd::Simd::Avx2 => unsafe { $s.$avx2($($arg),*) },
            _ => $s.$body::<$crate::kernel::lanes::V4>($($arg),*),
        }
    };
    ($(#[$doc:meta])* $vis:vis fn $name:ident(&mut self $(, $arg:ident: $ty:ty)* $(,)?)
        => $body:ident, copies $avx2:ident, $avx512:ident) => {
        $(#[$doc])*
        $vis fn $name(&mut self, $($arg: $ty),*) {
            simd_method!(@dispatch self, $body, $avx2, $avx512, ($($arg),*))
        }
        simd_method!(@copies self, $body, $avx2, $avx512, (&mut self), ($($arg: $ty),*));
    };
    ($(#[$doc:meta])* $vis:vis fn $name:ident(&self $(, $arg:ident: $ty:ty)* $(,)?)
        => $body:ident, copies $avx2:ident, $avx512:ident) => {
        $(#[$doc])*
        $vis fn $name(&self, $($arg: $ty),*) {
            simd_method!(@dispatch self, $body, $avx2, $avx512, ($($arg),*))
        }
        simd_method!(@copies self, $body, $avx2, $avx512, (&self), ($($arg: $ty),*));
    };
}
pub(crate) use simd_method;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_read_back_and_unknown_names_are_refused() {
        for l in Simd::ALL {
            assert_eq!(l.name().parse::<Simd>(), Ok(l));
            assert_eq!(l.to_string().to_uppercase().parse::<Simd>(), Ok(l));
        }
        let e = "sse9".parse::<Simd>().unwrap_err();
        assert!(e.to_string().contains("\"sse9\""), "{e}");
        assert!(e.to_string().contains("avx512"), "{e}");
    }

    #[test]
    fn the_selected_level_is_the_processors_capped_by_the_environment() {
        let cap = Simd::env_cap().expect("OCTOPUS_SIMD names no level");
        let want = cap.map_or(Simd::supported(), |c| c.min(Simd::supported()));
        assert_eq!(Simd::selected(), want);
        assert!(Simd::Portable < Simd::Avx2 && Simd::Avx2 < Simd::Avx512);
    }
}
