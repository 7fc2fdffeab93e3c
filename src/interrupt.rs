//! Ctrl-C for the long commands (`fly`, `bridge`, `peer`, `paper`, `worker`, `tune`): one handler per
//! process (the `ctrlc` crate allows one), one flag the work polls; [`crate::Error::Interrupted`] is what `main` turns
//! into exit code 130 (128 + SIGINT, what a shell reports for a job ended by Ctrl-C).
//!
//! The first Ctrl-C asks for a clean stop: the running flight stops at its next step, what it
//! recorded is written and marked incomplete, the FMU is terminated. A second one exits at once, for
//! a stop that hangs.

use std::sync::Arc;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

/// Exit code of a command stopped by Ctrl-C.
pub const EXIT_CODE: u8 = 130;

static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// The flag Ctrl-C sets, installing the handler on first use. Only commands that poll it call this,
/// so Ctrl-C keeps its default meaning (end the process) everywhere else.
pub fn flag() -> Arc<AtomicBool> {
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        let installed = ctrlc::set_handler(move || {
            if f.swap(true, Ordering::SeqCst) {
                eprintln!("second Ctrl-C: exiting at once");
                std::process::exit(i32::from(EXIT_CODE));
            }
            eprintln!("Ctrl-C: stopping cleanly (press again to exit at once)");
        });
        if let Err(e) = installed {
            eprintln!("warning: Ctrl-C cannot be handled ({e}); it will end the process abruptly");
        }
        flag
    })
    .clone()
}

/// Whether Ctrl-C was pressed (false when the handler was never installed).
pub fn requested() -> bool {
    FLAG.get().is_some_and(|f| f.load(Ordering::SeqCst))
}
