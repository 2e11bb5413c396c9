//! The run's progress as a bridge sees it, for the launcher on the same machine: with
//! `--two-hosts` the launcher shares no iceoryx2 instance with either process (each test host
//! has its own), so it cannot read the controller's telemetry; the plant host's bridge writes
//! the plant time of the newest state it carried into a file the launcher reads, and the fault
//! windows (`funnelrt run --link-down`, `--kill-bridge`) start at a time of the run instead of a
//! time after the launch (which a slow start under load could put after the run's end).
//!
//! The file holds 8 bytes, the time in ns as a little-endian i64, rewritten in place (one
//! `pwrite` per ping, off the sample path).

use std::fs::File;
use std::os::unix::fs::FileExt as _;
use std::path::Path;

use funnelrt_shared::time::Nanos;

/// Bytes of the progress file.
pub const LEN: usize = 8;

/// The bridge's side: writes the newest time over the last.
pub struct Writer {
    file: File,
}

impl Writer {
    /// Creates (or truncates) the file at `path`.
    pub fn create(path: &Path) -> Result<Self, String> {
        File::create(path)
            .map(|file| Self { file })
            .map_err(|e| format!("--progress {}: {e}", path.display()))
    }

    /// Writes `t` over the previous time (a failed write is left to the next ping).
    pub fn write(&self, t: Nanos) {
        let _ = self.file.write_all_at(&t.0.to_le_bytes(), 0);
    }
}

/// The launcher's side: the time in the file at `path`, None while there is none (no file yet,
/// or no state carried yet).
pub fn read(path: &Path) -> Option<Nanos> {
    let bytes = std::fs::read(path).ok()?;
    let word: [u8; LEN] = bytes.get(..LEN)?.try_into().ok()?;
    Some(Nanos(i64::from_le_bytes(word)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newest_time_written_is_the_one_read() {
        let path = std::env::temp_dir().join(format!("funnelrt-progress-{}", std::process::id()));
        let w = Writer::create(&path).unwrap();
        assert_eq!(read(&path), None, "an empty file holds no time yet");
        w.write(Nanos(1_500_000_000));
        w.write(Nanos(2_250_000_000));
        assert_eq!(read(&path), Some(Nanos(2_250_000_000)));
        std::fs::remove_file(&path).unwrap();
        assert_eq!(read(&path), None);
    }
}
