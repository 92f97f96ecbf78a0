//! What one 256-bit and one 512-bit instruction cost on this processor, for the operations
//! of the kernels' ladder: the basis for running it eight compartments at a time in the copy
//! compiled for AVX-512 (`Avx8` in `src/kernel/lanes.rs`, BENCHMARKS.md). Twelve
//! independent chains per operation, so the figures are throughput, not latency.
//!
//! Run: `cargo run --release -p octopus-sim --example lane_width -- [ROUNDS]`. On a
//! processor without AVX-512F and AVX-512VL it says so and stops.

#![allow(unsafe_code)]

#[cfg(target_arch = "x86_64")]
mod widths {
    use std::arch::x86_64::*;
    use std::hint::black_box;
    use std::time::Instant;

    /// Independent chains per measurement (more than the latency of any operation here
    /// divided by its throughput, so that the processor is never waiting on one).
    const CHAINS: usize = 12;

    /// Defines a pair of measurements (`$ymm`, `$zmm`): `CHAINS` values, each replaced by
    /// `$op` applied to it `n` times.
    macro_rules! measure {
        ($ymm:ident, $zmm:ident, |$a:ident, $k:ident| $y:expr, $z:expr) => {
            #[target_feature(enable = "avx2,avx512f,avx512vl")]
            fn $ymm(n: usize, x: f64) -> f64 {
                let mut v = [_mm256_set1_pd(x); CHAINS];
                let $k = _mm256_set1_pd(black_box(1.000_000_1));
                for _ in 0..n {
                    for $a in v.iter_mut() {
                        *$a = $y;
                    }
                }
                // Every chain feeds the result, so that none is dropped as dead code.
                let sum = v
                    .iter()
                    .fold(_mm256_setzero_pd(), |s, a| _mm256_add_pd(s, *a));
                let mut out = [0.0; 4];
                // SAFETY: `out` holds four values.
                unsafe { _mm256_storeu_pd(out.as_mut_ptr(), sum) };
                out.iter().sum()
            }

            #[target_feature(enable = "avx2,avx512f,avx512vl")]
            fn $zmm(n: usize, x: f64) -> f64 {
                let mut v = [_mm512_set1_pd(x); CHAINS];
                let $k = _mm512_set1_pd(black_box(1.000_000_1));
                for _ in 0..n {
                    for $a in v.iter_mut() {
                        *$a = $z;
                    }
                }
                let sum = v
                    .iter()
                    .fold(_mm512_setzero_pd(), |s, a| _mm512_add_pd(s, *a));
                _mm512_reduce_add_pd(sum)
            }
        };
    }

    measure!(
        add_y,
        add_z,
        |a, k| _mm256_add_pd(*a, k),
        _mm512_add_pd(*a, k)
    );
    measure!(
        mul_y,
        mul_z,
        |a, k| _mm256_mul_pd(*a, k),
        _mm512_mul_pd(*a, k)
    );
    measure!(
        div_y,
        div_z,
        |a, k| _mm256_div_pd(*a, k),
        _mm512_div_pd(*a, k)
    );
    // The square root of a value near 1 stays near 1 (no early exit on special values).
    measure!(
        sqrt_y,
        sqrt_z,
        |a, k| _mm256_mul_pd(_mm256_sqrt_pd(*a), k),
        _mm512_mul_pd(_mm512_sqrt_pd(*a), k)
    );
    // The lane indices come from `k`'s bits, which the compiler cannot see, so that it
    // cannot fold the permutations into fewer.
    measure!(
        perm_y,
        perm_z,
        |a, k| _mm256_permutexvar_pd(_mm256_castpd_si256(k), *a),
        _mm512_permutexvar_pd(_mm512_castpd_si512(k), *a)
    );

    /// Nanoseconds per instruction of `f`, best of `rounds`.
    fn best(f: unsafe fn(usize, f64) -> f64, rounds: usize) -> f64 {
        let n = 200_000;
        (0..rounds)
            .map(|r| {
                let t = Instant::now();
                // SAFETY: `run` checked that the processor has AVX2, AVX-512F and AVX-512VL.
                black_box(unsafe { f(n, 1.5 + r as f64 * 1e-3) });
                t.elapsed().as_secs_f64() * 1e9 / (n * CHAINS) as f64
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Prints the table.
    pub fn run(rounds: usize) {
        if !(is_x86_feature_detected!("avx2")
            && is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512vl"))
        {
            println!("this processor has no AVX-512F and AVX-512VL: nothing to compare");
            return;
        }
        type Op = unsafe fn(usize, f64) -> f64;
        let ops: [(&str, Op, Op); 5] = [
            ("add", add_y, add_z),
            ("mul", mul_y, mul_z),
            ("div", div_y, div_z),
            ("sqrt (+ mul)", sqrt_y, sqrt_z),
            ("permute", perm_y, perm_z),
        ];
        println!("ns per instruction, best of {rounds} rounds; {CHAINS} independent chains");
        println!("| operation | 256-bit (4 lanes) | 512-bit (8 lanes) | 512 / 256 |");
        println!("|---|---|---|---|");
        for (name, y, z) in ops {
            let (y, z) = (best(y, rounds), best(z, rounds));
            println!("| {name} | {y:.3} | {z:.3} | {:.2} |", z / y);
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rounds: usize = std::env::args().nth(1).map_or(Ok(7), |s| s.parse())?;
    #[cfg(target_arch = "x86_64")]
    widths::run(rounds.max(1));
    #[cfg(not(target_arch = "x86_64"))]
    println!("not an x86-64 processor: nothing to compare ({rounds} rounds)");
    Ok(())
}
