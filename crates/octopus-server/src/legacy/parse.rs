//! Numbers read the way the 2006 server's `java.util.Scanner` read them.
//!
//! The server called `nextInt` and `nextDouble` with the JVM's default
//! locale (en_US), so agents of the time may send anything those accept:
//! `1e-3`, `.5`, `5.`, `+0.5`, `NaN`, `Infinity`, `-Infinity`, and digit
//! grouping such as `1,000.5` (groups of exactly three after a first group of
//! one to three digits not starting with 0). We accept the same forms, with
//! two differences: surrounding whitespace (including the `\r` of CRLF) is
//! trimmed first, and only ASCII digits count (Scanner also took other
//! Unicode digits). Scanner's hexadecimal floats (`0x1.8p1`, never written by
//! `Double.toString`) are refused. The decimal value is then converted with
//! correct rounding, as `Double.parseDouble` does.
//!
//! # Decimal commas
//!
//! Agents written against a JVM in a comma locale (de_DE, fr_FR, ...), or
//! that format numbers the way one does (`str(a).replace('.', ',')`), send
//! `0,32`, which the 2006 server of such a machine read as 0.32. Every line
//! holds one number, so a comma can never separate two numbers; it is either
//! en_US digit grouping or a decimal comma. [`Decimal`] says how a comma is
//! read: by default ([`Decimal::Auto`]) a line means what it meant to the
//! en_US server of 2006, and a line that server refused is read with a
//! decimal comma instead. The two readings differ only on lines of the form
//! `d,ddd` (one comma, exactly three digits after it): without an exponent
//! both readings are at least 1 in magnitude with the same sign, so as an
//! action, clamped into [0, 1], they are the same value; with one
//! (`1,234E-5`) they differ, and [`Decimal::Comma`] reads such lines as a
//! comma-locale agent meant them.

/// Why a line is not a number.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum NumberError {
    /// The line is empty (or only whitespace).
    #[error("empty line where a number was expected")]
    Empty,
    /// The line does not have the form of a number.
    #[error("{line:?} is not a number")]
    Syntax {
        /// The offending line (trimmed).
        line: String,
    },
    /// An integer beyond Java's `int` range.
    #[error("{line:?} is outside the range of a 32-bit integer")]
    OutOfRange {
        /// The offending line (trimmed).
        line: String,
    },
}

/// How a comma in a number is read (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Decimal {
    /// As the 2006 server in en_US read it; where that refuses the line, as a
    /// decimal comma (`0,32` is 0.32, `1,000.5` is 1000.5).
    #[default]
    Auto,
    /// Only as the 2006 server in en_US read it (`,` is digit grouping).
    Point,
    /// Only as a decimal comma, as Scanner in a comma locale read it: one
    /// comma at most, no point and no digit grouping (`0,32`, `-1,5E-3`, `,5`).
    Comma,
}

/// Parses one line holding a double, reading a comma as `decimal` says.
pub fn parse_double_with(line: &str, decimal: Decimal) -> Result<f64, NumberError> {
    match decimal {
        Decimal::Point => parse_double(line),
        Decimal::Comma => parse_decimal_comma(line),
        Decimal::Auto => parse_double(line).or_else(|e| match e {
            NumberError::Syntax { .. } if line.contains(',') => {
                parse_decimal_comma(line).map_err(|_| e)
            }
            e => Err(e),
        }),
    }
}

/// Parses a double whose decimal separator is a comma.
fn parse_decimal_comma(line: &str) -> Result<f64, NumberError> {
    let token = nonempty(line)?;
    if token.contains('.') || token.matches(',').count() > 1 {
        return Err(NumberError::Syntax {
            line: token.to_string(),
        });
    }
    // With one comma at most and no point, the point form has no grouping.
    parse_double(&token.replacen(',', ".", 1)).map_err(|_| NumberError::Syntax {
        line: token.to_string(),
    })
}

/// Parses one line as Scanner's `nextDouble` would (after trimming).
pub fn parse_double(line: &str) -> Result<f64, NumberError> {
    let token = nonempty(line)?;
    let syntax = || NumberError::Syntax {
        line: token.to_string(),
    };
    let (negative, body) = split_sign(token);
    if matches!(body, "NaN") {
        return Ok(f64::NAN);
    }
    if matches!(body, "Infinity") {
        return Ok(if negative {
            f64::NEG_INFINITY
        } else {
            f64::INFINITY
        });
    }
    let b = body.as_bytes();
    let mut plain = String::with_capacity(token.len());
    if negative {
        plain.push('-');
    }
    let mut i = numeral(b, &mut plain).ok_or_else(syntax)?;
    let int_digits = i;
    if b.get(i) == Some(&b'.') {
        plain.push('.');
        i += 1;
        let frac = digit_run(&b[i..]);
        plain.push_str(&body[i..i + frac]);
        i += frac;
        // `.` needs digits on at least one side.
        if int_digits == 0 && frac == 0 {
            return Err(syntax());
        }
    } else if int_digits == 0 {
        return Err(syntax());
    }
    if matches!(b.get(i), Some(b'e' | b'E')) {
        let start = i;
        i += 1;
        if matches!(b.get(i), Some(b'+' | b'-')) {
            i += 1;
        }
        let exp = digit_run(&b[i..]);
        if exp == 0 {
            return Err(syntax());
        }
        i += exp;
        plain.push_str(&body[start..i]);
    }
    if i != b.len() {
        return Err(syntax());
    }
    plain.parse::<f64>().map_err(|_| syntax())
}

/// Parses one line as Scanner's `nextInt` would (after trimming).
pub fn parse_int(line: &str) -> Result<i32, NumberError> {
    let token = nonempty(line)?;
    let (negative, body) = split_sign(token);
    let mut plain = String::with_capacity(token.len());
    if negative {
        plain.push('-');
    }
    match numeral(body.as_bytes(), &mut plain) {
        Some(n) if n > 0 && n == body.len() => {}
        _ => {
            return Err(NumberError::Syntax {
                line: token.to_string(),
            })
        }
    }
    plain.parse::<i32>().map_err(|_| NumberError::OutOfRange {
        line: token.to_string(),
    })
}

fn nonempty(line: &str) -> Result<&str, NumberError> {
    match line.trim() {
        "" => Err(NumberError::Empty),
        t => Ok(t),
    }
}

/// Splits off one leading `+` or `-`.
fn split_sign(token: &str) -> (bool, &str) {
    match token.as_bytes().first() {
        Some(b'-') => (true, &token[1..]),
        Some(b'+') => (false, &token[1..]),
        _ => (false, token),
    }
}

/// Matches Scanner's integer numeral at the start of `b`: a run of digits,
/// or grouped digits `d{1,3}(,ddd)+` with a non-zero first digit. Appends
/// the digits (without separators) to `out` and returns the bytes consumed;
/// `Some(0)` when `b` does not start with a digit. `None` for a malformed
/// grouping, which no other reading of the line can repair.
fn numeral(b: &[u8], out: &mut String) -> Option<usize> {
    let run = digit_run(b);
    push_digits(out, &b[..run]);
    if b.get(run) != Some(&b',') {
        return Some(run);
    }
    if !(1..=3).contains(&run) || b[0] == b'0' {
        return None;
    }
    let mut i = run;
    while b.get(i) == Some(&b',') {
        let group = b.get(i + 1..i + 4)?;
        if digit_run(group) != 3 {
            return None;
        }
        push_digits(out, group);
        i += 4;
    }
    // A fourth digit after a group is not a grouping Scanner knows.
    if b.get(i).is_some_and(u8::is_ascii_digit) {
        return None;
    }
    Some(i)
}

fn digit_run(b: &[u8]) -> usize {
    b.iter().take_while(|c| c.is_ascii_digit()).count()
}

fn push_digits(out: &mut String, digits: &[u8]) {
    out.extend(digits.iter().map(|&d| char::from(d)));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lines Java's Scanner accepts (checked with `new Scanner(s)
    /// .useDelimiter("\n").nextDouble()` on OpenJDK 17, en_US) and the value
    /// it returns; `x.to_bits()` is compared, so `-0.0` is not `0.0`.
    #[test]
    fn doubles_scanner_accepts() {
        let cases: &[(&str, f64)] = &[
            ("1e-3", 1e-3),
            (".5", 0.5),
            ("5.", 5.0),
            ("+0.5", 0.5),
            ("-0.0", -0.0),
            ("0", 0.0),
            ("1,000.5", 1000.5),
            ("12,345,678", 12_345_678.0),
            ("1,000,000.25e1", 10_000_002.5),
            ("1.0E-5", 1.0e-5),
            ("5.e2", 500.0),
            ("2E+3", 2000.0),
            ("-1.5e-2", -0.015),
            ("0.30000000000000004", 0.30000000000000004),
            ("4.9E-324", 5e-324),
            ("1e400", f64::INFINITY),
            ("1e-400", 0.0),
            ("Infinity", f64::INFINITY),
            ("+Infinity", f64::INFINITY),
            ("-Infinity", f64::NEG_INFINITY),
            ("007", 7.0),
            // Trimmed here, unlike 2006 (CRLF clients failed there).
            ("  0.25 \r", 0.25),
            ("\t1\t", 1.0),
        ];
        for &(line, want) in cases {
            let got = parse_double(line).unwrap_or_else(|e| panic!("{line:?}: {e}"));
            assert_eq!(got.to_bits(), want.to_bits(), "{line:?} gave {got}");
        }
        assert!(parse_double("NaN").is_ok_and(f64::is_nan));
        assert!(parse_double("-NaN").is_ok_and(f64::is_nan));
    }

    /// Lines Scanner refuses (`InputMismatchException`), refused here too.
    #[test]
    fn doubles_scanner_refuses() {
        for line in [
            "0x1p-1", "1d", "1f", ".", "-", "+", "e5", "1e", "1e+", "1.5.2", "1,00", "1,0000",
            "0,123", "1234,567", ",5", "1,", "nan", "inf", "infinity", "NAN", "1 2", "--1", "+-1",
            "0.5x", "1_000", "\u{221E}",
        ] {
            match parse_double(line) {
                Err(NumberError::Syntax { line: l }) => assert_eq!(l, line.trim()),
                other => panic!("{line:?} should be a syntax error, got {other:?}"),
            }
        }
        assert_eq!(parse_double(""), Err(NumberError::Empty));
        assert_eq!(parse_double(" \r"), Err(NumberError::Empty));
    }

    /// A comma-locale agent's lines (`str(a).replace('.', ',')` in Python).
    #[test]
    fn decimal_commas() {
        let cases: &[(&str, f64)] = &[
            ("0,32", 0.32),
            ("1,0", 1.0),
            ("-0,5", -0.5),
            (",5", 0.5),
            ("5,", 5.0),
            ("0,123", 0.123),
            ("1,5e-05", 1.5e-5),
            ("7,2E3", 7200.0),
            (" 0,25\r", 0.25),
            ("0,30000000000000004", 0.30000000000000004),
        ];
        for &(line, want) in cases {
            for mode in [Decimal::Auto, Decimal::Comma] {
                let got = parse_double_with(line, mode).unwrap_or_else(|e| panic!("{line:?}: {e}"));
                assert_eq!(
                    got.to_bits(),
                    want.to_bits(),
                    "{line:?} in {mode:?} gave {got}"
                );
            }
            assert!(parse_double_with(line, Decimal::Point).is_err(), "{line:?}");
        }
        // What en_US read stays as it was in `Auto`; `Comma` reads the comma as decimal.
        for (line, auto, comma) in [
            ("1,000", Some(1000.0), Some(1.0)),
            ("1,234e-5", Some(0.01234), Some(1.234e-5)),
            ("0.5", Some(0.5), None),
            ("1,000.5", Some(1000.5), None),
            ("12,345,678", Some(12_345_678.0), None),
            ("0,1,2", None, None),
            ("1,2.5", None, None),
            ("0,", Some(0.0), Some(0.0)),
            (",", None, None),
            ("0,x", None, None),
        ] {
            assert_eq!(
                parse_double_with(line, Decimal::Auto).ok(),
                auto,
                "{line:?} auto"
            );
            assert_eq!(
                parse_double_with(line, Decimal::Comma).ok(),
                comma,
                "{line:?} comma"
            );
        }
        // The error names the line as it came.
        assert_eq!(
            parse_double_with("0,1,2", Decimal::Auto),
            Err(NumberError::Syntax {
                line: "0,1,2".into()
            })
        );
    }

    #[test]
    fn ints_as_next_int_reads_them() {
        for (line, want) in [
            ("36", 36),
            ("+36", 36),
            ("-1", -1),
            ("1,000", 1000),
            (" 36\r", 36),
            ("2147483647", i32::MAX),
            ("-2147483648", i32::MIN),
            ("0036", 36),
        ] {
            assert_eq!(parse_int(line), Ok(want), "{line:?}");
        }
        for line in ["36.0", "3e1", "0x24", "1,00", "NaN", "thirty-six", "3 6"] {
            assert!(
                matches!(parse_int(line), Err(NumberError::Syntax { .. })),
                "{line:?}"
            );
        }
        assert_eq!(
            parse_int("2147483648"),
            Err(NumberError::OutOfRange {
                line: "2147483648".to_string()
            })
        );
        assert_eq!(parse_int(""), Err(NumberError::Empty));
    }
}
