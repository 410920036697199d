//! Stopping a run: Ctrl-C (or `--stop-after`) asks the loop to stop after the current epoch's
//! checkpoint; a second Ctrl-C ends the process at once.

use std::sync::atomic::{AtomicBool, Ordering};

pub(super) static STOP: AtomicBool = AtomicBool::new(false);

/// Exit status of a process stopped by Ctrl-C (128 + SIGINT, the shells' convention).
pub const INTERRUPTED_EXIT: u8 = 130;

/// Asks every running training loop to stop after its current epoch's checkpoint.
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// Whether a stop was asked for (by Ctrl-C or [`request_stop`]).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Sets `flag`; true when it was set already (the second Ctrl-C).
pub(super) fn second_request(flag: &AtomicBool) -> bool {
    flag.swap(true, Ordering::SeqCst)
}

/// What the first Ctrl-C prints on stderr.
pub const FIRST_INTERRUPT_NOTICE: &str =
    "interrupted: stopping after this epoch's checkpoint (Ctrl-C again to stop at once)";

/// The Ctrl-C handler (it runs on its own thread, not in signal context): the first asks for a
/// stop after the current epoch's checkpoint and says so on stderr; the second ends the process
/// at once with [`INTERRUPTED_EXIT`] (the checkpoint on disk is whole: it is replaced by a
/// rename). Two signals sent before the first is taken in are one to the kernel, so a caller
/// that means two waits for the notice before sending the second.
pub fn interrupt() {
    if second_request(&STOP) {
        std::process::exit(INTERRUPTED_EXIT.into());
    }
    eprintln!("{FIRST_INTERRUPT_NOTICE}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_second_interrupt_is_told_apart() {
        let flag = AtomicBool::new(false);
        assert!(!second_request(&flag));
        assert!(flag.load(Ordering::SeqCst));
        assert!(second_request(&flag));
    }
}
