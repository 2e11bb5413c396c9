//! `rtt_atomic`: the physical floor. Two processes on two cores bounce a counter through one
//! shared, mmap'd page (two AtomicU64 on separate cache lines), both busy polling. Nothing a
//! transport does can be faster than this cache-line round trip.

use std::fs::OpenOptions;
use std::sync::atomic::{AtomicU64, Ordering};

use hdrhistogram::Histogram;

use crate::RowSpec;
use crate::stats::{self, Row};
use crate::sys::{self, Peer};

/// A shared page holding the ping counter, the pong counter and the peer's ready flag.
struct Page {
    ptr: *mut u8,
}

const PAGE: usize = 4096;
const PING: usize = 0;
const PONG: usize = 128;
const READY: usize = 256;
/// The ping value that tells the peer to exit.
const STOP: u64 = u64::MAX;

impl Page {
    /// Maps `path` (created and sized by the first opener) shared and read-write.
    fn map(path: &str, create: bool) -> Result<Self, String> {
        let f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(create)
            .truncate(create)
            .open(path)
            .map_err(|e| format!("{path}: {e}"))?;
        if create {
            f.set_len(PAGE as u64).map_err(|e| format!("{path}: {e}"))?;
        }
        use std::os::fd::AsRawFd;
        // SAFETY: a fresh shared mapping of a file we hold open; length matches the file.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                PAGE,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                f.as_raw_fd(),
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(format!("mmap {path} failed"));
        }
        Ok(Self { ptr: ptr.cast() })
    }

    fn at(&self, off: usize) -> &AtomicU64 {
        // SAFETY: `off` is 8-aligned and inside the page, which lives as long as `self`.
        unsafe { &*self.ptr.add(off).cast::<AtomicU64>() }
    }
}

impl Drop for Page {
    fn drop(&mut self) {
        // SAFETY: unmapping the mapping made in `map`.
        unsafe { libc::munmap(self.ptr.cast(), PAGE) };
    }
}

/// The measuring side (core `spec.ping_core`); the peer runs [`pong`].
pub fn run(spec: &RowSpec) -> Result<Row, String> {
    let path = format!("/dev/shm/{}-atomic", sys::run_tag());
    let page = Page::map(&path, true)?;
    let peer = Peer::spawn("atomic-pong", &spec.peer_args(&[("--path", &path)]))?;
    let result = measure(&page, spec);
    page.at(PING).store(STOP, Ordering::Release);
    let _ = std::fs::remove_file(&path);
    let hist = result?;
    peer.finish(spec.exit_limit())?;
    Ok(Row::new("rtt_atomic", hist, spec.policy.clone()).with("payload_bytes", 8))
}

fn measure(page: &Page, spec: &RowSpec) -> Result<Histogram<u64>, String> {
    let ready_by = sys::now_ns() + spec.connect_ns();
    while page.at(READY).load(Ordering::Acquire) == 0 {
        if sys::now_ns() > ready_by {
            return Err("atomic peer never became ready".into());
        }
        std::thread::yield_now();
    }
    let mut hist = stats::histogram();
    let (ping, pong) = (page.at(PING), page.at(PONG));
    let warm_until = sys::now_ns() + spec.warmup_ns();
    let end = warm_until + spec.measure_ns();
    let mut seq = 0u64;
    loop {
        seq += 1;
        let t0 = sys::now_ns();
        ping.store(seq, Ordering::Release);
        let mut spins = 0u32;
        while pong.load(Ordering::Acquire) != seq {
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) && sys::now_ns() > t0 + spec.reply_timeout_ns() {
                return Err(format!("atomic peer stopped answering at seq {seq}"));
            }
            std::hint::spin_loop();
        }
        let t1 = sys::now_ns();
        if t0 >= warm_until {
            stats::record(&mut hist, t1 - t0);
        }
        if t1 > end {
            return Ok(hist);
        }
    }
}

/// The echoing side: copies every new ping value into pong until STOP or its time limit.
pub fn pong(path: &str, limit_ns: i64) -> Result<(), String> {
    let page = Page::map(path, false)?;
    let (ping, pong) = (page.at(PING), page.at(PONG));
    page.at(READY).store(1, Ordering::Release);
    let end = sys::now_ns() + limit_ns;
    let mut last = 0u64;
    let mut spins = 0u32;
    loop {
        let v = ping.load(Ordering::Acquire);
        if v != last {
            if v == STOP {
                return Ok(());
            }
            pong.store(v, Ordering::Release);
            last = v;
        } else {
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) && sys::now_ns() > end {
                return Err("atomic pong reached its time limit".into());
            }
            std::hint::spin_loop();
        }
    }
}
