//! The per-cycle log of a real-time process (controller and plant alike): rows in a buffer
//! preallocated before the loop that never grows inside it (a row that does not fit is counted
//! as dropped), written as CSV once, after the loop.

use std::io::{self, Write};

/// A row type of a [`BoundedLog`] that can be written as one CSV line.
pub trait CsvRow {
    /// The CSV header line (no newline).
    fn header() -> String;

    /// Appends the row's fields to `line` (no newline).
    fn write_row(&self, line: &mut String);
}

/// Rows in a buffer that never grows inside the loop.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundedLog<R> {
    rows: Vec<R>,
    dropped: u64,
}

impl<R: Copy> BoundedLog<R> {
    /// Room for `rows` rows (allocates here, once).
    pub fn with_capacity(rows: usize) -> Self {
        Self {
            rows: Vec::with_capacity(rows),
            dropped: 0,
        }
    }

    /// A log of rows read back from a file (none dropped).
    pub fn from_rows(rows: Vec<R>) -> Self {
        Self { rows, dropped: 0 }
    }

    /// Appends a row, or counts it as dropped when the room is used up.
    ///
    /// # Allocation
    /// None.
    pub fn push(&mut self, row: &R) {
        if self.rows.len() < self.rows.capacity() {
            self.rows.push(*row);
        } else {
            self.dropped += 1;
        }
    }

    /// The rows recorded.
    pub fn rows(&self) -> &[R] {
        &self.rows
    }

    /// Rows that did not fit.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

impl<R: CsvRow> BoundedLog<R> {
    /// The CSV header of the row type.
    pub fn header() -> String {
        R::header()
    }

    /// Writes the log as CSV: the header, then one line per row.
    pub fn write_csv(&self, out: &mut impl Write) -> io::Result<()> {
        writeln!(out, "{}", R::header())?;
        let mut line = String::new();
        for r in &self.rows {
            line.clear();
            r.write_row(&mut line);
            line.push('\n');
            out.write_all(line.as_bytes())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Copy)]
    struct Row(u32);

    impl CsvRow for Row {
        fn header() -> String {
            "x".into()
        }
        fn write_row(&self, line: &mut String) {
            line.push_str(&self.0.to_string());
        }
    }

    #[test]
    fn a_full_log_counts_the_rows_it_drops_and_writes_the_rest() {
        let mut log = BoundedLog::with_capacity(2);
        for i in 0..5 {
            log.push(&Row(i));
        }
        assert_eq!(log.rows().len(), 2);
        assert_eq!(log.dropped(), 3);
        let mut out = Vec::new();
        log.write_csv(&mut out).unwrap();
        assert_eq!(String::from_utf8(out).unwrap(), "x\n0\n1\n");
    }
}
