//! Reading a recording from any [`io::BufRead`], line by line.

use std::io::{self, BufRead};

use crate::error::RecordError;
use crate::format::Line;

/// The lines of a recording with their 1-based numbers, parsed one at a time (a recording of
/// a long session never has to fit in memory).
#[derive(Debug)]
pub struct Reader<R> {
    input: R,
    buf: String,
    line: u64,
}

impl<R: BufRead> Reader<R> {
    /// Reads from `input`.
    pub fn new(input: R) -> Reader<R> {
        Reader {
            input,
            buf: String::new(),
            line: 0,
        }
    }

    /// The next line and its number, `Ok(None)` at the end.
    pub fn next_line(&mut self) -> Result<Option<(u64, Line<'static>)>, RecordError> {
        self.buf.clear();
        let n = self.input.read_line(&mut self.buf).map_err(|e| {
            if e.kind() == io::ErrorKind::InvalidData {
                RecordError::Parse {
                    line: self.line + 1,
                    message: "not UTF-8 text".into(),
                }
            } else {
                RecordError::Io(e)
            }
        })?;
        if n == 0 {
            return Ok(None);
        }
        self.line += 1;
        let text = self.buf.trim_end_matches(['\n', '\r']);
        let parsed = serde_json::from_str(text).map_err(|e| RecordError::Parse {
            line: self.line,
            message: e.to_string(),
        })?;
        Ok(Some((self.line, parsed)))
    }
}

impl<R: BufRead> Iterator for Reader<R> {
    type Item = Result<(u64, Line<'static>), RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_line().transpose()
    }
}
