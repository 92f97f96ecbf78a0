//! Doubles written the way Java's `Double.toString` writes them.
//!
//! 2006 agents read the server's numbers with their own parsers, and some
//! compare them as text (logs, recorded trajectories), so the digits and the
//! layout follow the Java specification (JDK 19 and later, which pins down
//! what older JDKs meant):
//!
//! - `NaN`, `Infinity`, `-Infinity`, `0.0`, `-0.0`;
//! - otherwise the shortest decimal that reads back as the same double (of
//!   those, the one closest to it); when one digit suffices, the closest
//!   decimal of at most two digits, so `Double.MIN_VALUE` is `4.9E-324`;
//! - plain notation with at least one fraction digit for `1e-3 <= |x| <
//!   1e7` (`0.001`, `1234567.0`); below and above, one digit before the point,
//!   at least one after, and `E` with the exponent (`1.0E-5`, `1.0E7`).
//!
//! JDKs before 19 (the 2006 server ran on one) sometimes print a digit more
//! than needed, e.g. `1.15292150460684698E18` for 2^60 where the rule gives
//! `1.152921504606847E18`; both read back as the same double, which is all
//! an agent parsing the value can observe.

use std::fmt::Write as _;

/// Appends `x` to `out` as Java's `Double.toString(x)` does.
///
/// `scratch` is reused between calls so writing an observation costs no
/// allocation once it has grown.
pub fn push_double(out: &mut String, x: f64, scratch: &mut String) {
    if x.is_nan() {
        out.push_str("NaN");
        return;
    }
    if x.is_sign_negative() {
        out.push('-');
    }
    let a = x.abs();
    if a.is_infinite() {
        out.push_str("Infinity");
        return;
    }
    if a == 0.0 {
        out.push_str("0.0");
        return;
    }
    let (digits, exp) = shortest_digits(a, scratch);
    // `value = 0.d1 d2 .. dn × 10^(exp + 1)`: exp is the power of ten of the
    // first digit, so the notation thresholds are plain comparisons.
    if (-3..7).contains(&exp) {
        plain(out, digits, exp);
    } else {
        out.push_str(&digits[..1]);
        out.push('.');
        out.push_str(if digits.len() > 1 { &digits[1..] } else { "0" });
        // Writing an integer to a String cannot fail.
        let _ = write!(out, "E{exp}");
    }
}

/// Java's `Double.toString(x)` as a new string (tests, one-off values).
pub fn double_to_string(x: f64) -> String {
    let mut out = String::new();
    push_double(&mut out, x, &mut String::new());
    out
}

/// Writes `0.d1..dn × 10^(exp+1)` in plain notation, for `-3 <= exp < 7`.
fn plain(out: &mut String, digits: &str, exp: i32) {
    if exp < 0 {
        out.push_str("0.");
        for _ in 0..(-exp - 1) {
            out.push('0');
        }
        out.push_str(digits);
        return;
    }
    let int_len = exp as usize + 1;
    if digits.len() > int_len {
        out.push_str(&digits[..int_len]);
        out.push('.');
        out.push_str(&digits[int_len..]);
    } else {
        out.push_str(digits);
        for _ in digits.len()..int_len {
            out.push('0');
        }
        out.push_str(".0");
    }
}

/// The significant digits (no leading or trailing zeros) and the decimal
/// exponent of the first digit of the decimal Java chooses for a finite,
/// positive `a`. The digits borrow from `scratch`.
fn shortest_digits(a: f64, scratch: &mut String) -> (&str, i32) {
    scratch.clear();
    // Rust's `{:e}` is the shortest round-tripping decimal, closest to `a`
    // among the shortest, the same choice as Java's.
    let _ = write!(scratch, "{a:e}");
    let one_digit = !scratch.contains('.');
    if one_digit {
        // Java's one extra rule: with a one-digit result, any decimal of two
        // digits that rounds to `a` is a candidate too, and the closest wins.
        // The correctly rounded two-digit decimal is the closest of those.
        let one = scratch.len();
        let _ = write!(scratch, "{a:.1e}");
        let two_reads_back = scratch[one..].parse::<f64>().is_ok_and(|v| v == a);
        if two_reads_back {
            scratch.replace_range(..one, "");
        } else {
            scratch.truncate(one);
        }
    }
    let e = scratch.find('e').unwrap_or(scratch.len());
    let exp: i32 = scratch
        .get(e + 1..)
        .and_then(|t| t.parse().ok())
        .unwrap_or(0);
    scratch.truncate(e);
    // `{:e}` writes `d` or `d.ddd`: drop the point and any trailing zeros
    // (the two-digit candidate may end in one).
    if scratch.len() > 1 {
        scratch.remove(1);
    }
    while scratch.len() > 1 && scratch.ends_with('0') {
        scratch.pop();
    }
    (scratch.as_str(), exp)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values and what Java writes for them, from the specification's
    /// examples and rules (thresholds, `E` form, signed zero).
    #[test]
    fn specification_cases() {
        let cases: &[(f64, &str)] = &[
            (1.0, "1.0"),
            (-0.01, "-0.01"),
            (1.0e-5, "1.0E-5"),
            (-0.0, "-0.0"),
            (0.0, "0.0"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "Infinity"),
            (f64::NEG_INFINITY, "-Infinity"),
            (0.001, "0.001"),
            (0.000_999_9, "9.999E-4"),
            (1.0e7, "1.0E7"),
            (9_999_999.0, "9999999.0"),
            (1_234_567.5, "1234567.5"),
            (100.0, "100.0"),
            (0.1, "0.1"),
            (0.5, "0.5"),
            (10.0, "10.0"),
            (123.456, "123.456"),
            (-5.25, "-5.25"),
            (1.0e100, "1.0E100"),
            (1.2345e-7, "1.2345E-7"),
            (f64::MAX, "1.7976931348623157E308"),
            (f64::MIN_POSITIVE, "2.2250738585072014E-308"),
            (5e-324, "4.9E-324"),
            (1.0e-323, "9.9E-324"),
            (0.30000000000000004, "0.30000000000000004"),
            (2.0f64.powi(60), "1.152921504606847E18"),
            (1e23, "1.0E23"),
            (2e23, "2.0E23"),
        ];
        for &(x, want) in cases {
            assert_eq!(double_to_string(x), want, "Double.toString({x:e})");
        }
    }

    #[test]
    fn every_output_reads_back_as_the_same_double() {
        // A deterministic spread of bit patterns over the whole range.
        let mut bits: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..20_000 {
            bits ^= bits << 13;
            bits ^= bits >> 7;
            bits ^= bits << 17;
            let x = f64::from_bits(bits);
            if !x.is_finite() {
                continue;
            }
            let s = double_to_string(x);
            let back: f64 = s.parse().unwrap_or_else(|e| panic!("{s}: {e}"));
            assert_eq!(back.to_bits(), x.to_bits(), "{s}");
            assert!(s.contains('.'), "{s} lacks a fraction part");
        }
    }

    #[test]
    fn scratch_and_output_are_reused() {
        let mut out = String::new();
        let mut scratch = String::new();
        for x in [0.25, -1.0e-9, 3.0] {
            push_double(&mut out, x, &mut scratch);
            out.push('\n');
        }
        assert_eq!(out, "0.25\n-1.0E-9\n3.0\n");
    }

    /// Java's own output for 1390 doubles: specification edge cases, random
    /// bit patterns, random values of every magnitude and observations of
    /// the 2006 reference trajectories. JDK 17 predates the shortest-digits
    /// rule, so where it prints more digits than needed we only require the
    /// same double with fewer digits; and where one digit suffices it does
    /// not look for a closer two-digit decimal (`1.0E-323`, where the rule
    /// gives `9.9E-324`).
    #[test]
    fn agrees_with_jdk17() {
        let table = include_str!("testdata/double_tostring_jdk17.tsv");
        let mut longer_in_jdk17 = Vec::new();
        for line in table.lines().filter(|l| !l.starts_with('#')) {
            let (hex, java) = line.split_once('\t').expect("two columns");
            let x = f64::from_bits(u64::from_str_radix(hex, 16).expect("hex bits"));
            let ours = double_to_string(x);
            if ours == java {
                continue;
            }
            let digits = |s: &str| {
                let m = s.split('E').next().unwrap_or(s);
                m.trim_start_matches(['-', '0', '.'])
                    .replace('.', "")
                    .trim_end_matches('0')
                    .len()
            };
            let back: f64 = ours.parse().expect("our output parses");
            assert!(
                back.to_bits() == x.to_bits()
                    && (digits(&ours) < digits(java) || digits(&ours) == 2),
                "{hex}: ours {ours}, Java {java}"
            );
            assert_eq!(
                ours.contains('E'),
                java.contains('E'),
                "{hex}: notation differs: ours {ours}, Java {java}"
            );
            longer_in_jdk17.push((ours, java.to_string()));
        }
        // JDK 17's extra digits are rare; many would mean a bug of ours.
        assert!(longer_in_jdk17.len() < 20, "{longer_in_jdk17:?}");
    }
}
