//! `f64` lanes side by side, portable or as AVX registers (four, and eight for the ladder of
//! the AVX-512 copy).
//!
//! The kernels work four compartments (or nodes) at a time on contiguous, padded arrays and
//! are written once, generic over [`Lane`]: [`V4`] is a plain `[f64; 4]` (the compiler packs
//! what its cost model allows), [`Avx`] is one AVX register per value. Every operation is the
//! IEEE operation of each lane (no fused multiply-add, no reassociation), so both give exactly
//! the item-at-a-time results.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Lanes of `f64` side by side and the arithmetic of the ladder's expressions, whatever the
/// width: four for the chunks every pass uses ([`Lane`]), eight for the ladder of the copy
/// compiled for AVX-512 ([`Avx8`]).
pub(crate) trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// One flag per lane.
    type Mask: Copy;
    /// How many lanes.
    const WIDTH: usize;
    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// Square roots.
    fn sqrt(self) -> Self;
    /// Absolute values.
    fn abs(self) -> Self;
    /// `self > o`.
    fn gt(self, o: Self) -> Self::Mask;
    /// `self != 0`.
    fn nonzero(self) -> Self::Mask;
    /// Lanes `i..i + WIDTH` that are below `n`.
    fn below(i: usize, n: usize) -> Self::Mask;
    /// `a && b`.
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `a && !b`.
    fn and_not(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// True when some flag is set.
    fn any(m: Self::Mask) -> bool;
    /// `self` where `m`, else `o`.
    fn select(self, m: Self::Mask, o: Self) -> Self;
    /// The lanes moved up by one, the last lane of `prev` in front (`[prev₃, cur₀, cur₁,
    /// cur₂]` for four).
    fn shift_in(prev: Self, cur: Self) -> Self;
    /// `self` where `m`, else a positive zero.
    #[inline(always)]
    fn or_zero(self, m: Self::Mask) -> Self {
        self.select(m, Self::splat(0.0))
    }
    /// Each lane times `k`.
    #[inline(always)]
    fn scale(self, k: f64) -> Self {
        self * Self::splat(k)
    }
    /// `Math.signum` of each lane, `0` for zero and NaN ([`crate::math::sgn`]): `1` above
    /// zero, `−1` below, from two comparisons that are false for NaN.
    #[inline(always)]
    fn sgn(self) -> Self {
        let z = Self::splat(0.0);
        let pos = Self::splat(1.0).select(self.gt(z), z);
        Self::splat(-1.0).select(z.gt(self), pos)
    }
}

/// Four lanes of `f64` and the memory operations of the kernels' passes.
pub(crate) trait Lane: Lanes {
    /// The lanes the ladder runs in ([`Ladder::run`](super::ladder::Ladder::run)).
    type Ladder: Chunked;
    /// `s[i..i + 4]`.
    fn load(s: &[f64], i: usize) -> Self;
    /// Writes the lanes to `s[i..i + 4]`.
    fn store(self, s: &mut [f64], i: usize);
    /// The four values of `a`.
    fn get(a: &[f64; 4]) -> Self;
    /// Writes the lanes to `a`.
    fn put(self, a: &mut [f64; 4]);
    /// `[x, self₁, self₂, self₃]`: lane 0 replaced by `x`, in registers (a scalar store into
    /// a vector just stored, read back as a vector, would stall on store forwarding).
    fn with_first(self, x: f64) -> Self;
    /// The 4 × 4 transpose: lane `k` of output `i` is lane `i` of input `k` (four state slots
    /// `(x, y, vx, vy)` to four lanes of each component, and back).
    fn transpose(a: [Self; 4]) -> [Self; 4];
    /// Lane-wise minimum that ignores a NaN in `self` (`f64::min(acc, self)` for an `acc`
    /// that is not NaN).
    fn min_into(self, acc: Self) -> Self;
    /// Lane-wise maximum that ignores a NaN in `self`.
    fn max_into(self, acc: Self) -> Self;
    /// The smallest lane.
    fn min_lane(self) -> f64;
    /// The largest lane.
    fn max_lane(self) -> f64;
}

/// Lanes that a pass reads from arrays as whole chunks of `WIDTH` slots, and writes into
/// sections of whole chunks of four.
pub(crate) trait Chunked: Lanes {
    /// `WIDTH` slots.
    type Chunk;
    /// The first `n` chunks of `s`.
    fn chunks(s: &[f64], n: usize) -> &[Self::Chunk];
    /// The lanes of chunk `c`.
    fn read(c: &Self::Chunk) -> Self;
    /// The lanes of part `part` of eight values (`part` < `8 / WIDTH`).
    fn read_part(a: &[f64; 8], part: usize) -> Self;
    /// Writes the lanes into chunk `q` of `out`, a section of whole fours: the lanes that
    /// fall past its end (the upper half of a last chunk of eight) are not written.
    fn write(self, out: &mut [[f64; 4]], q: usize);
}

/// The first `n` chunks of four of `s`.
#[inline(always)]
pub(crate) fn quads(s: &[f64], n: usize) -> &[[f64; 4]] {
    &s.as_chunks::<4>().0[..n]
}

/// The first `n` chunks of four of `s`, mutable.
#[inline(always)]
pub(crate) fn quads_mut(s: &mut [f64], n: usize) -> &mut [[f64; 4]] {
    &mut s.as_chunks_mut::<4>().0[..n]
}

/// Four values in an array.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct V4(pub [f64; 4]);

impl V4 {
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        V4(self.0.map(f))
    }

    #[inline(always)]
    fn zip(self, o: V4, f: impl Fn(f64, f64) -> f64) -> Self {
        V4(std::array::from_fn(|k| f(self.0[k], o.0[k])))
    }
}

impl Lanes for V4 {
    type Mask = [bool; 4];
    const WIDTH: usize = 4;

    #[inline(always)]
    fn splat(x: f64) -> Self {
        V4([x; 4])
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    #[inline(always)]
    fn abs(self) -> Self {
        self.map(f64::abs)
    }

    #[inline(always)]
    fn sgn(self) -> Self {
        self.map(crate::math::sgn)
    }

    #[inline(always)]
    fn gt(self, o: Self) -> Self::Mask {
        std::array::from_fn(|k| self.0[k] > o.0[k])
    }

    #[inline(always)]
    fn nonzero(self) -> Self::Mask {
        self.0.map(|x| x != 0.0)
    }

    #[inline(always)]
    fn below(i: usize, n: usize) -> Self::Mask {
        std::array::from_fn(|k| i + k < n)
    }

    #[inline(always)]
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask {
        std::array::from_fn(|k| a[k] && b[k])
    }

    #[inline(always)]
    fn and_not(a: Self::Mask, b: Self::Mask) -> Self::Mask {
        std::array::from_fn(|k| a[k] && !b[k])
    }

    #[inline(always)]
    fn any(m: Self::Mask) -> bool {
        m.contains(&true)
    }

    #[inline(always)]
    fn select(self, m: Self::Mask, o: Self) -> Self {
        V4(std::array::from_fn(
            |k| if m[k] { self.0[k] } else { o.0[k] },
        ))
    }

    #[inline(always)]
    fn shift_in(prev: Self, cur: Self) -> Self {
        V4([prev.0[3], cur.0[0], cur.0[1], cur.0[2]])
    }
}

impl Lane for V4 {
    type Ladder = V4;

    #[inline(always)]
    fn load(s: &[f64], i: usize) -> Self {
        let a: &[f64; 4] = s[i..i + 4].try_into().expect("four lanes");
        V4(*a)
    }

    #[inline(always)]
    fn store(self, s: &mut [f64], i: usize) {
        s[i..i + 4].copy_from_slice(&self.0);
    }

    #[inline(always)]
    fn get(a: &[f64; 4]) -> Self {
        V4(*a)
    }

    #[inline(always)]
    fn put(self, a: &mut [f64; 4]) {
        *a = self.0;
    }

    #[inline(always)]
    fn with_first(self, x: f64) -> Self {
        V4([x, self.0[1], self.0[2], self.0[3]])
    }

    #[inline(always)]
    fn transpose(a: [Self; 4]) -> [Self; 4] {
        std::array::from_fn(|i| V4(std::array::from_fn(|k| a[k].0[i])))
    }

    #[inline(always)]
    fn min_into(self, acc: Self) -> Self {
        acc.zip(self, f64::min)
    }

    #[inline(always)]
    fn max_into(self, acc: Self) -> Self {
        acc.zip(self, f64::max)
    }

    #[inline(always)]
    fn min_lane(self) -> f64 {
        self.0.into_iter().fold(f64::INFINITY, f64::min)
    }

    #[inline(always)]
    fn max_lane(self) -> f64 {
        self.0.into_iter().fold(f64::NEG_INFINITY, f64::max)
    }
}

impl Chunked for V4 {
    type Chunk = [f64; 4];

    #[inline(always)]
    fn chunks(s: &[f64], n: usize) -> &[[f64; 4]] {
        quads(s, n)
    }

    #[inline(always)]
    fn read(c: &[f64; 4]) -> Self {
        V4(*c)
    }

    #[inline(always)]
    fn read_part(a: &[f64; 8], part: usize) -> Self {
        V4(a.as_chunks::<4>().0[part & 1])
    }

    #[inline(always)]
    fn write(self, out: &mut [[f64; 4]], q: usize) {
        out[q] = self.0;
    }
}

macro_rules! binary {
    ($ty:ty, $trait:ident, $method:ident, $op:tt, $f:expr) => {
        impl $trait for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $method(self, o: $ty) -> $ty {
                $f(self, o)
            }
        }
    };
}

binary!(V4, Add, add, +, |a: V4, b| a.zip(b, |x, y| x + y));
binary!(V4, Sub, sub, -, |a: V4, b| a.zip(b, |x, y| x - y));
binary!(V4, Mul, mul, *, |a: V4, b| a.zip(b, |x, y| x * y));
binary!(V4, Div, div, /, |a: V4, b| a.zip(b, |x, y| x / y));

impl Neg for V4 {
    type Output = V4;
    #[inline(always)]
    fn neg(self) -> V4 {
        self.map(|a| -a)
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
use avx::Avx8;
#[cfg(target_arch = "x86_64")]
pub(crate) use avx::{Avx, Avx512};

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx {
    //! SAFETY (for every `unsafe` block below): these are AVX instructions (AVX-512F for
    //! [`Avx8`]), which are sound to execute on a processor that has them. `Avx` values are
    //! only created by kernels instantiated for `Avx`, and those run only inside the kernels'
    //! copies compiled for AVX2 or AVX-512 (`derivative_avx2`, `derivative_avx512` and their
    //! kind); [`Avx512`] and [`Avx8`] values only in the copies compiled for AVX-512. Those
    //! copies are only called at a `Simd` level the processor supports (`Simd::supported`,
    //! from `is_x86_feature_detected!`). Loads and stores go through arrays, or slices checked
    //! to hold four (or eight) elements.

    use super::{Chunked, Lane, Lanes};
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Four values in an AVX register, in the copy compiled for AVX2.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx(__m256d);

    /// Four values in an AVX register, in the copy compiled for AVX-512: the same operations
    /// as [`Avx`], but its ladder runs eight compartments at a time ([`Avx8`]).
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx512(__m256d);

    /// The four-lane operations of `$ty`, one AVX register per value.
    macro_rules! four_lanes {
        ($ty:ident, $ladder:ty) => {
            impl Lanes for $ty {
                type Mask = __m256d;
                const WIDTH: usize = 4;

                #[inline(always)]
                fn splat(x: f64) -> Self {
                    $ty(unsafe { _mm256_set1_pd(x) })
                }

                #[inline(always)]
                fn sqrt(self) -> Self {
                    $ty(unsafe { _mm256_sqrt_pd(self.0) })
                }

                #[inline(always)]
                fn abs(self) -> Self {
                    // Clears the sign bit, as `f64::abs` does.
                    $ty(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
                }

                #[inline(always)]
                fn gt(self, o: Self) -> Self::Mask {
                    unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) }
                }

                #[inline(always)]
                fn nonzero(self) -> Self::Mask {
                    unsafe { _mm256_cmp_pd::<_CMP_NEQ_UQ>(self.0, _mm256_setzero_pd()) }
                }

                #[inline(always)]
                fn below(i: usize, n: usize) -> Self::Mask {
                    // Lane k: n − i > k, as 64-bit integers (all ones where true).
                    let left = n.saturating_sub(i).min(4) as i64;
                    unsafe {
                        let k = _mm256_setr_epi64x(0, 1, 2, 3);
                        _mm256_castsi256_pd(_mm256_cmpgt_epi64(_mm256_set1_epi64x(left), k))
                    }
                }

                #[inline(always)]
                fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask {
                    unsafe { _mm256_and_pd(a, b) }
                }

                #[inline(always)]
                fn and_not(a: Self::Mask, b: Self::Mask) -> Self::Mask {
                    unsafe { _mm256_andnot_pd(b, a) }
                }

                #[inline(always)]
                fn any(m: Self::Mask) -> bool {
                    unsafe { _mm256_movemask_pd(m) != 0 }
                }

                #[inline(always)]
                fn select(self, m: Self::Mask, o: Self) -> Self {
                    $ty(unsafe { _mm256_blendv_pd(o.0, self.0, m) })
                }

                #[inline(always)]
                fn shift_in(prev: Self, cur: Self) -> Self {
                    unsafe {
                        // Lane k of the permutation takes lane (imm >> 2k) & 3: [cur3, cur0,
                        // cur1, cur2] and [prev3; 4]; then lane 0 comes from the second.
                        let c = _mm256_permute4x64_pd::<0b10_01_00_11>(cur.0);
                        let p = _mm256_permute4x64_pd::<0b11_11_11_11>(prev.0);
                        $ty(_mm256_blend_pd::<0b0001>(c, p))
                    }
                }
            }

            impl Lane for $ty {
                type Ladder = $ladder;

                #[inline(always)]
                fn load(s: &[f64], i: usize) -> Self {
                    let s = &s[i..i + 4];
                    $ty(unsafe { _mm256_loadu_pd(s.as_ptr()) })
                }

                #[inline(always)]
                fn store(self, s: &mut [f64], i: usize) {
                    let s = &mut s[i..i + 4];
                    unsafe { _mm256_storeu_pd(s.as_mut_ptr(), self.0) }
                }

                #[inline(always)]
                fn get(a: &[f64; 4]) -> Self {
                    $ty(unsafe { _mm256_loadu_pd(a.as_ptr()) })
                }

                #[inline(always)]
                fn put(self, a: &mut [f64; 4]) {
                    unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) }
                }

                #[inline(always)]
                fn transpose(a: [Self; 4]) -> [Self; 4] {
                    unsafe {
                        let [r0, r1, r2, r3] = a.map(|v| v.0);
                        // [a0 b0 a2 b2], [a1 b1 a3 b3] per pair of rows, then the 128-bit
                        // halves.
                        let (t0, t1) = (_mm256_unpacklo_pd(r0, r1), _mm256_unpackhi_pd(r0, r1));
                        let (t2, t3) = (_mm256_unpacklo_pd(r2, r3), _mm256_unpackhi_pd(r2, r3));
                        [
                            $ty(_mm256_permute2f128_pd::<0x20>(t0, t2)),
                            $ty(_mm256_permute2f128_pd::<0x20>(t1, t3)),
                            $ty(_mm256_permute2f128_pd::<0x31>(t0, t2)),
                            $ty(_mm256_permute2f128_pd::<0x31>(t1, t3)),
                        ]
                    }
                }

                #[inline(always)]
                fn min_into(self, acc: Self) -> Self {
                    // `vminpd` returns its second operand when either is NaN.
                    $ty(unsafe { _mm256_min_pd(self.0, acc.0) })
                }

                #[inline(always)]
                fn max_into(self, acc: Self) -> Self {
                    $ty(unsafe { _mm256_max_pd(self.0, acc.0) })
                }

                #[inline(always)]
                fn min_lane(self) -> f64 {
                    let mut a = [0.0; 4];
                    self.put(&mut a);
                    a.into_iter().fold(f64::INFINITY, f64::min)
                }

                #[inline(always)]
                fn max_lane(self) -> f64 {
                    let mut a = [0.0; 4];
                    self.put(&mut a);
                    a.into_iter().fold(f64::NEG_INFINITY, f64::max)
                }

                #[inline(always)]
                fn with_first(self, x: f64) -> Self {
                    $ty(unsafe { _mm256_blend_pd::<0b0001>(self.0, _mm256_set1_pd(x)) })
                }
            }

            impl Chunked for $ty {
                type Chunk = [f64; 4];

                #[inline(always)]
                fn chunks(s: &[f64], n: usize) -> &[[f64; 4]] {
                    super::quads(s, n)
                }

                #[inline(always)]
                fn read(c: &[f64; 4]) -> Self {
                    Self::get(c)
                }

                #[inline(always)]
                fn read_part(a: &[f64; 8], part: usize) -> Self {
                    // NOTE: `& 1`, so that the index needs no bounds check.
                    Self::get(&a.as_chunks::<4>().0[part & 1])
                }

                #[inline(always)]
                fn write(self, out: &mut [[f64; 4]], q: usize) {
                    self.put(&mut out[q]);
                }
            }

            binary!($ty, Add, add, _mm256_add_pd);
            binary!($ty, Sub, sub, _mm256_sub_pd);
            binary!($ty, Mul, mul, _mm256_mul_pd);
            binary!($ty, Div, div, _mm256_div_pd);

            impl Neg for $ty {
                type Output = $ty;
                #[inline(always)]
                fn neg(self) -> $ty {
                    // Flips the sign bit, as `-x` does.
                    $ty(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
                }
            }
        };
    }

    macro_rules! binary {
        ($ty:ident, $trait:ident, $method:ident, $intrinsic:ident) => {
            impl $trait for $ty {
                type Output = $ty;
                #[inline(always)]
                fn $method(self, o: $ty) -> $ty {
                    $ty(unsafe { $intrinsic(self.0, o.0) })
                }
            }
        };
    }

    four_lanes!(Avx, Avx);
    four_lanes!(Avx512, Avx8);

    /// Eight values in an AVX-512 register: the ladder of the copy compiled for AVX-512, on
    /// processors whose 512-bit instructions cost what 256-bit ones do (measured on the AMD
    /// EPYC guest of BENCHMARKS.md: additions, multiplications, square roots, divisions and
    /// permutations take the same time per instruction), so that eight compartments cost
    /// about what four did.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx8(__m512d);

    impl Lanes for Avx8 {
        type Mask = __mmask8;
        const WIDTH: usize = 8;

        #[inline(always)]
        fn splat(x: f64) -> Self {
            Avx8(unsafe { _mm512_set1_pd(x) })
        }

        #[inline(always)]
        fn sqrt(self) -> Self {
            Avx8(unsafe { _mm512_sqrt_pd(self.0) })
        }

        #[inline(always)]
        fn abs(self) -> Self {
            // Clears the sign bit, as `f64::abs` does.
            Avx8(unsafe { _mm512_abs_pd(self.0) })
        }

        #[inline(always)]
        fn gt(self, o: Self) -> Self::Mask {
            unsafe { _mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, o.0) }
        }

        #[inline(always)]
        fn nonzero(self) -> Self::Mask {
            unsafe { _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(self.0, _mm512_setzero_pd()) }
        }

        #[inline(always)]
        fn below(i: usize, n: usize) -> Self::Mask {
            let left = n.saturating_sub(i).min(8);
            ((1u16 << left) - 1) as u8
        }

        #[inline(always)]
        fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask {
            a & b
        }

        #[inline(always)]
        fn and_not(a: Self::Mask, b: Self::Mask) -> Self::Mask {
            a & !b
        }

        #[inline(always)]
        fn any(m: Self::Mask) -> bool {
            m != 0
        }

        #[inline(always)]
        fn select(self, m: Self::Mask, o: Self) -> Self {
            // Lanes of the second operand where the mask is set.
            Avx8(unsafe { _mm512_mask_blend_pd(m, o.0, self.0) })
        }

        #[inline(always)]
        fn shift_in(prev: Self, cur: Self) -> Self {
            unsafe {
                // Index k < 8 takes lane k of `cur`, 8 + k lane k of `prev`.
                let idx = _mm512_setr_epi64(15, 0, 1, 2, 3, 4, 5, 6);
                Avx8(_mm512_permutex2var_pd(cur.0, idx, prev.0))
            }
        }
    }

    impl Chunked for Avx8 {
        type Chunk = [f64; 8];

        #[inline(always)]
        fn chunks(s: &[f64], n: usize) -> &[[f64; 8]] {
            &s.as_chunks::<8>().0[..n]
        }

        #[inline(always)]
        fn read(c: &[f64; 8]) -> Self {
            Avx8(unsafe { _mm512_loadu_pd(c.as_ptr()) })
        }

        #[inline(always)]
        fn read_part(a: &[f64; 8], _part: usize) -> Self {
            Self::read(a)
        }

        #[inline(always)]
        fn write(self, out: &mut [[f64; 4]], q: usize) {
            // Two stores of four: the passes after read the section four slots at a time
            // (a load from one store forwards; one from half a store waits for it to land),
            // and the last chunk's upper half lies past a section that holds an odd number
            // of fours.
            unsafe {
                _mm256_storeu_pd(out[2 * q].as_mut_ptr(), _mm512_castpd512_pd256(self.0));
                if let Some(hi) = out.get_mut(2 * q + 1) {
                    _mm256_storeu_pd(hi.as_mut_ptr(), _mm512_extractf64x4_pd::<1>(self.0));
                }
            }
        }
    }

    macro_rules! binary8 {
        ($trait:ident, $method:ident, $intrinsic:ident) => {
            impl $trait for Avx8 {
                type Output = Avx8;
                #[inline(always)]
                fn $method(self, o: Avx8) -> Avx8 {
                    Avx8(unsafe { $intrinsic(self.0, o.0) })
                }
            }
        };
    }

    binary8!(Add, add, _mm512_add_pd);
    binary8!(Sub, sub, _mm512_sub_pd);
    binary8!(Mul, mul, _mm512_mul_pd);
    binary8!(Div, div, _mm512_div_pd);

    impl Neg for Avx8 {
        type Output = Avx8;
        #[inline(always)]
        fn neg(self) -> Avx8 {
            // Flips the sign bit, as `-x` does (AVX-512F has the integer XOR only).
            unsafe {
                let sign = _mm512_set1_epi64(i64::MIN);
                Avx8(_mm512_castsi512_pd(_mm512_xor_si512(
                    _mm512_castpd_si512(self.0),
                    sign,
                )))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lanes<L: Lane>(x: [f64; 4]) -> [f64; 4] {
        let mut out = [0.0; 4];
        let a = L::load(&x, 0);
        let b = L::splat(3.0);
        let r = ((a * a + b) / b).sqrt() - a.abs() + (-a).sgn();
        let m = L::and(a.gt(L::splat(1.0)), a.nonzero());
        r.select(m, a).or_zero(L::below(0, 3)).store(&mut out, 0);
        let mut shifted = [0.0; 4];
        L::shift_in(L::splat(9.0), a).put(&mut shifted);
        assert_eq!(shifted, [9.0, x[0], x[1], x[2]]);
        let rows: [L; 4] =
            std::array::from_fn(|i| L::get(&std::array::from_fn(|k| (4 * i + k) as f64)));
        let cols = L::transpose(rows);
        let mut c1 = [0.0; 4];
        cols[1].put(&mut c1);
        assert_eq!(c1, [1.0, 5.0, 9.0, 13.0]);
        let mut back = [0.0; 4];
        L::transpose(cols)[2].put(&mut back);
        assert_eq!(back, [8.0, 9.0, 10.0, 11.0]);
        let mut mask = [0.0; 4];
        a.or_zero(L::below(5, 7)).put(&mut mask);
        assert_eq!(mask, [x[0], x[1], 0.0, 0.0]);
        let m = a.min_into(L::splat(f64::INFINITY)).min_lane();
        assert_eq!(m, -2.5);
        assert_eq!(L::splat(f64::NAN).max_into(a).max_lane(), 3.0);
        out
    }

    #[test]
    fn lanes_compute_the_scalar_expressions() {
        let x: [f64; 4] = [0.1, 1.7, -2.5, 3.0];
        let want: [f64; 4] = std::array::from_fn(|k| {
            let a = x[k];
            let r = ((a * a + 3.0) / 3.0).sqrt() - a.abs() + crate::math::sgn(-a);
            if k < 3 {
                if a > 1.0 {
                    r
                } else {
                    a
                }
            } else {
                0.0
            }
        });
        assert_eq!(lanes::<V4>(x), want);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            assert_eq!(lanes::<Avx>(x), want);
        }
    }

    /// The ladder's eight lanes compute the same scalar expressions, and a chunk written into
    /// a section of an odd number of fours leaves the slots past it alone.
    #[cfg(target_arch = "x86_64")]
    #[test]
    #[allow(unsafe_code)]
    fn eight_lanes_compute_the_scalar_expressions() {
        if !std::arch::is_x86_feature_detected!("avx512f") {
            return;
        }
        #[target_feature(enable = "avx2,avx512f,avx512vl")]
        fn run(x: [f64; 8]) -> [[f64; 4]; 3] {
            let a = Avx8::read(&x);
            let b = Avx8::splat(3.0);
            let r = ((a * a + b) / b).sqrt() - a.abs() + (-a).sgn();
            let m = Avx8::and(a.gt(Avx8::splat(1.0)), a.nonzero());
            let r = r.select(m, a).or_zero(Avx8::below(8, 13));
            let mut out = [[f64::NAN; 4]; 3];
            r.write(&mut out, 0);
            Avx8::shift_in(Avx8::splat(9.0), a).write(&mut out, 1);
            out
        }
        let x: [f64; 8] = [0.1, 1.7, -2.5, 3.0, -0.0, 0.0, 2.0, -7.25];
        let want: Vec<f64> = (0..8)
            .map(|k| {
                let a = x[k];
                let r = ((a * a + 3.0) / 3.0).sqrt() - a.abs() + crate::math::sgn(-a);
                match (k < 5, a > 1.0 && a != 0.0) {
                    (false, _) => 0.0,
                    (true, true) => r,
                    (true, false) => a,
                }
            })
            .collect();
        // SAFETY: the processor has AVX-512F (checked above).
        let out = unsafe { run(x) };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(out[..2].as_flattened()), bits(&want));
        assert_eq!(out[2], [9.0, x[0], x[1], x[2]]);
    }
}
