//! The CPU load of the `*_load` rows: one hog process per core, pinned, at SCHED_OTHER,
//! sweeping an 8 MiB buffer (so it competes for the core, the caches and the memory bus), each
//! bounded in time and killed when its rows end.

use crate::sys::{self, Peer};

/// The hog processes; dropping it kills them.
pub struct Load {
    _hogs: Vec<Peer>,
}

impl Load {
    /// Starts one hog on each of `cores` for at most `limit_ms`.
    pub fn start(cores: &[usize], limit_ms: u64) -> Result<Self, String> {
        let hogs = cores
            .iter()
            .map(|c| {
                Peer::spawn(
                    "hog",
                    &[
                        "--core".into(),
                        c.to_string(),
                        "--limit-ms".into(),
                        limit_ms.to_string(),
                    ],
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        std::thread::sleep(std::time::Duration::from_millis(200));
        Ok(Self { _hogs: hogs })
    }
}

/// The hog itself: writes through a buffer larger than the last-level cache until `limit_ns`.
pub fn hog(limit_ns: i64) -> Result<(), String> {
    let mut buf = vec![0u64; 1 << 20];
    let end = sys::now_ns() + limit_ns;
    let mut x = 1u64;
    while sys::now_ns() < end {
        for v in buf.iter_mut().step_by(8) {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
            *v = x;
        }
    }
    std::hint::black_box(&buf);
    Ok(())
}
