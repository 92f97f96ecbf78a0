//! Progress bars for the long jobs (bench, render, run, evaluate-summary).
//!
//! A bar is drawn on standard error, and only when standard output is a terminal: output that
//! goes to a file or a pipe is read by a program, which has no use for a bar (and a bar's
//! redraws would interleave with a person's `| tee`).

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// True when progress should be shown at all.
pub fn wanted() -> bool {
    std::io::stdout().is_terminal()
}

/// A bar of `len` units labelled `what` (hidden unless [`wanted`]).
pub fn bar(len: u64, what: &str) -> ProgressBar {
    if !wanted() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>12} [{bar:30}] {pos}/{len} {msg} ({elapsed}, {eta} left)",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}
