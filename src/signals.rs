//! The stop signals as a flag: SIGINT, SIGTERM, SIGHUP (what closing an ssh
//! terminal sends) and SIGQUIT are caught and recorded instead of killing
//! the process, so that `run-hw` sends STOP and keeps its logs, and
//! `simulate` removes its temporary directory, on every way out a person
//! or the system asks for. SIGKILL cannot be caught.
//!
//! `libc` rather than `signal-hook`: `libc` is in the dependency tree
//! anyway, and the handler needed is a few lines that store the signal
//! number in an atomic (async-signal-safe). It is installed without
//! `SA_RESTART`, so a blocking wait returns `EINTR` and a loop reacts within
//! its period rather than at its next timeout. Below every other module:
//! the robot link and the simulation both read it.

use std::io;
use std::sync::atomic::{AtomicI32, Ordering};

/// The signals [`install_stop_signals`] catches.
pub const STOP_SIGNALS: [i32; 4] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGQUIT];

static PENDING_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    PENDING_SIGNAL.store(sig, Ordering::SeqCst);
}

/// Installs handlers for [`STOP_SIGNALS`] that record the signal (see
/// [`pending_signal`]) instead of ending the process.
pub fn install_stop_signals() -> io::Result<()> {
    for sig in STOP_SIGNALS {
        // SAFETY: a zeroed sigaction is valid; the handler has the C ABI and
        // only stores into an atomic. No SA_RESTART: waits return EINTR.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            sa.sa_flags = 0;
            if libc::sigaction(sig, &sa, std::ptr::null_mut()) != 0 {
                return Err(io::Error::last_os_error());
            }
        }
    }
    Ok(())
}

/// The signal received since [`install_stop_signals`], if any.
pub fn pending_signal() -> Option<i32> {
    match PENDING_SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The signal received since [`install_stop_signals`], if any, cleared:
/// it has been answered (`run-hw`'s session ended by it), and only a
/// later one is pending from now on.
pub fn take_pending_signal() -> Option<i32> {
    match PENDING_SIGNAL.swap(0, Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The conventional exit code for a process ended by `sig` (130 for SIGINT,
/// 143 for SIGTERM, 129 for SIGHUP, 131 for SIGQUIT).
pub fn signal_exit_code(sig: i32) -> i32 {
    128 + sig
}

/// The name of a stop signal.
pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        libc::SIGHUP => "SIGHUP",
        libc::SIGQUIT => "SIGQUIT",
        _ => "signal",
    }
}
