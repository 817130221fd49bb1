//! SIGINT / SIGTERM set a flag the step loop checks between steps, so the
//! run writes a checkpoint and exits cleanly instead of dying mid-write. The
//! signal is remembered, so that the command can exit with the shell's code
//! for it (130 for SIGINT, 143 for SIGTERM) and a script can tell an
//! interrupted run from a finished one.

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::OnceLock;

/// The signal that asked to stop (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);
static INSTALLED: OnceLock<bool> = OnceLock::new();

pub const SIGINT: i32 = 2;
pub const SIGTERM: i32 = 15;

/// Installs the handlers once per process (false if they could not be).
pub fn install() -> bool {
    *INSTALLED.get_or_init(platform::install)
}

pub fn requested() -> bool {
    SIGNAL.load(Ordering::SeqCst) != 0
}

/// The signal received, if any.
pub fn signal() -> Option<i32> {
    Some(SIGNAL.load(Ordering::SeqCst)).filter(|&s| s != 0)
}

/// The exit code a shell reports for a process ended by `signal` (128 + n).
pub fn exit_code(signal: i32) -> i32 {
    128 + signal
}

pub fn signal_name(signal: i32) -> &'static str {
    match signal {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        _ => "a signal",
    }
}

#[cfg(unix)]
mod platform {
    use super::SIGNAL;
    use std::sync::atomic::Ordering;

    extern "C" fn on_signal(signal: libc::c_int) {
        // Only an atomic store: async-signal-safe.
        SIGNAL.store(signal, Ordering::SeqCst);
    }

    pub fn install() -> bool {
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        // SAFETY: the handler only performs an atomic store.
        unsafe {
            [libc::SIGINT, libc::SIGTERM]
                .iter()
                .all(|&s| libc::signal(s, handler) != libc::SIG_ERR)
        }
    }
}

#[cfg(not(unix))]
mod platform {
    use super::{SIGINT, SIGNAL};
    use std::sync::atomic::Ordering;

    pub fn install() -> bool {
        ctrlc::set_handler(|| SIGNAL.store(SIGINT, Ordering::SeqCst)).is_ok()
    }
}
