//! A process's recording on disk: its per-cycle log as `<stem>.csv` and its end-of-run report as
//! `<stem>.json`, side by side in the output directory. Written once, after the loop (never
//! inside it), by the controller and the plant process alike.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// A file of a recording that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct RecordingError {
    /// The file (or the directory, when it could not be created).
    pub path: PathBuf,
    /// The underlying error.
    pub source: io::Error,
}

/// Writes `<stem>.csv` with `write_csv` and `<stem>.json` with `report` as pretty JSON into
/// `dir`, creating `dir` if it is missing.
pub fn write_recording(
    dir: &Path,
    stem: &str,
    write_csv: impl FnOnce(&mut dyn Write) -> io::Result<()>,
    report: &impl serde::Serialize,
) -> Result<(), RecordingError> {
    let at = |path: PathBuf| move |source| RecordingError { path, source };
    std::fs::create_dir_all(dir).map_err(at(dir.to_owned()))?;
    let csv = dir.join(format!("{stem}.csv"));
    let file = std::fs::File::create(&csv).map_err(at(csv.clone()))?;
    let mut w = io::BufWriter::new(file);
    write_csv(&mut w)
        .and_then(|()| w.flush())
        .map_err(at(csv))?;
    let json = dir.join(format!("{stem}.json"));
    let mut text = serde_json::to_string_pretty(report)
        .map_err(io::Error::other)
        .map_err(at(json.clone()))?;
    text.push('\n');
    std::fs::write(&json, text).map_err(at(json))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_files_are_written_and_a_blocked_directory_is_named_in_the_error() {
        let dir = std::env::temp_dir().join(format!("funnelrt-recording-{}", std::process::id()));
        let report = serde_json::json!({ "cycles": 3 });
        write_recording(&dir, "unit", |w| writeln!(w, "a,b\n1,2"), &report).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.join("unit.csv")).unwrap(),
            "a,b\n1,2\n"
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("unit.json")).unwrap()).unwrap();
        assert_eq!(json["cycles"], 3);

        // A file where the directory should be: the error names that path.
        let blocked = dir.join("unit.csv").join("sub");
        let err = write_recording(&blocked, "unit", |_| Ok(()), &report).unwrap_err();
        assert_eq!(err.path, blocked);
        assert!(err.to_string().starts_with("cannot write"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
