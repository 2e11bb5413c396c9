//! Whole-line writes to stderr. `eprintln!` writes each formatted piece with its own write(2),
//! so the lines of two processes that share one stderr pipe (the two bridges and the two
//! real-time processes a launcher starts) can come out interleaved; a line written in one
//! write(2) below the pipe's atomic size (4 KiB on Linux) never is.

use std::io::Write as _;

/// Writes `line` and a newline to stderr in one write(2) (errors ignored: stderr is where an
/// error would be reported). Not for the per-cycle path: it allocates the joined line.
pub fn say_line(line: &str) {
    let mut text = String::with_capacity(line.len() + 1);
    text.push_str(line);
    text.push('\n');
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}
