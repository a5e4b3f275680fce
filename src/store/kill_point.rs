//! Test-only kill points: with `GRANJET_TEST_KILL_AT=NAME` (or `NAME:K`) in
//! its environment, the process kills itself with SIGKILL the first (or the
//! K-th) time it reaches the point `NAME`, so that a test can stop it at a
//! moment a timer would rarely hit. The variable is read once, at the first
//! point reached; without it a point costs one load. Not for use outside
//! the test suite: nothing of it is a product or a user setting.
//!
//! Points: `checkpoint` (a checkpoint's temp file written and synced, not yet
//! renamed), `join` (`frames.h5` of a finished job renamed into place,
//! `telemetry.mcap` not yet joined), `done` (both products in place, `DONE`
//! not yet written), `reduce` (half of `granjet reduce`'s outputs written,
//! not yet put in place).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

/// The environment variable naming the point.
pub const VAR: &str = "GRANJET_TEST_KILL_AT";

/// The armed point and the count of reaches it dies at.
fn armed() -> Option<&'static (String, u64)> {
    static ARMED: OnceLock<Option<(String, u64)>> = OnceLock::new();
    ARMED
        .get_or_init(|| {
            let v = std::env::var(VAR).ok()?;
            match v.split_once(':') {
                Some((name, k)) => Some((name.to_string(), k.parse().ok()?)),
                None => Some((v, 1)),
            }
        })
        .as_ref()
}

/// The process reached the point `name`: die here if it is the armed one
/// and this is the armed count.
pub fn reached(name: &str) {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let Some((point, k)) = armed() else {
        return;
    };
    if point == name && COUNT.fetch_add(1, Ordering::SeqCst) + 1 == *k {
        // SAFETY: kill(2) with this process's own pid and a valid signal.
        unsafe {
            libc::kill(libc::getpid(), libc::SIGKILL);
        }
    }
}
