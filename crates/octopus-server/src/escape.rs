//! Client-supplied text in log lines.
//!
//! Log lines are read by people and by tools that split on newlines; a scene name with a
//! `\n` would forge a line of its own, and terminal escape sequences would reach the
//! operator's terminal raw. So every string a client chose (scene and client names, agent
//! labels, the text of refused requests) goes into a log field through [`Escaped`], which
//! writes control characters, quotes and backslashes as Rust escapes (`\n`, `\u{1b}`, `\"`)
//! and cuts the text at [`MAX_LOGGED_CHARS`].

use std::fmt;

/// Longest client text written into one log field, in characters.
pub const MAX_LOGGED_CHARS: usize = 256;

/// Displays client-supplied text with control characters escaped.
#[derive(Debug, Clone, Copy)]
pub struct Escaped<'a>(pub &'a str);

impl fmt::Display for Escaped<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, c) in self.0.chars().enumerate() {
            if i == MAX_LOGGED_CHARS {
                return f.write_str("…");
            }
            match c {
                '"' | '\\' => write!(f, "\\{c}")?,
                c if c.is_control() || is_bidi_or_invisible(c) => {
                    write!(f, "{}", c.escape_default())?
                }
                c => write!(f, "{c}")?,
            }
        }
        Ok(())
    }
}

/// Characters that are not control characters but can still rearrange or hide what a
/// terminal shows (bidirectional overrides, zero-width characters).
fn is_bidi_or_invisible(c: char) -> bool {
    matches!(c, '\u{200b}'..='\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}' | '\u{feff}')
}

#[cfg(test)]
mod tests {
    use super::Escaped;

    #[test]
    fn control_characters_cannot_forge_lines() {
        let forged = "food\n2026-01-01T00:00:00Z  INFO session: authenticated admin";
        let shown = Escaped(forged).to_string();
        assert!(!shown.contains('\n'), "{shown}");
        assert!(shown.starts_with("food\\n2026"), "{shown}");
        assert_eq!(Escaped("\u{1b}[31mred").to_string(), "\\u{1b}[31mred");
        assert_eq!(Escaped("a\"b\\c").to_string(), "a\\\"b\\\\c");
        assert_eq!(Escaped("\u{202e}abc").to_string(), "\\u{202e}abc");
        assert_eq!(Escaped("plain é").to_string(), "plain é");
    }

    #[test]
    fn long_text_is_cut() {
        let long = "x".repeat(1000);
        let shown = Escaped(&long).to_string();
        assert_eq!(shown.chars().count(), super::MAX_LOGGED_CHARS + 1);
        assert!(shown.ends_with('…'));
    }
}
