//! SIGINT / SIGTERM set a flag the step loop checks between steps, so the
//! run writes a checkpoint and exits cleanly instead of dying mid-write.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALLED: OnceLock<bool> = OnceLock::new();

/// Installs the handler once per process (false if another handler owns the signals).
pub fn install() -> bool {
    *INSTALLED.get_or_init(|| ctrlc::set_handler(|| REQUESTED.store(true, Ordering::SeqCst)).is_ok())
}

pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
