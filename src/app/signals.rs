//! Stop requests from outside the process: the signals that ask a run, sweep or search to stop
//! cleanly (docs/reference.md, "Signals"), and which one came.
//!
//! Contract: after [`on_stop_signals`], the first SIGINT, SIGTERM, SIGHUP or SIGXCPU sets the
//! given stop flag, which every driver polls, and is remembered; a second one, once the flag is
//! set, ends the process at once with exit code 128 + its number. A signal whose handler cannot
//! be installed keeps its default action.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The signals that ask work to stop cleanly, with their names: Ctrl-C; `kill`, `timeout` and
/// batch schedulers at their time limit (which send SIGKILL after a grace period); a closed
/// terminal; a CPU-time limit.
pub const STOP_SIGNALS: [(i32, &str); 4] = [
    (signal_hook::consts::SIGINT, "SIGINT (Ctrl-C)"),
    (signal_hook::consts::SIGTERM, "SIGTERM"),
    (signal_hook::consts::SIGHUP, "SIGHUP"),
    (signal_hook::consts::SIGXCPU, "SIGXCPU"),
];

/// Which stop signal has arrived, if any.
#[derive(Debug, Clone)]
pub struct Signals {
    which: Arc<AtomicUsize>,
}

/// Route [`STOP_SIGNALS`] to `stop` (see the module doc).
pub fn on_stop_signals(stop: &Arc<AtomicBool>) -> Signals {
    let which = Arc::new(AtomicUsize::new(0));
    for (signal, _) in STOP_SIGNALS {
        // Registered first, so that it sees the flag as it was before this signal set it.
        let _ =
            signal_hook::flag::register_conditional_shutdown(signal, 128 + signal, stop.clone());
        let _ = signal_hook::flag::register_usize(signal, which.clone(), signal as usize);
        let _ = signal_hook::flag::register(signal, stop.clone());
    }
    Signals { which }
}

impl Signals {
    /// The name of the stop signal received and the exit code it calls for (128 + its number).
    pub fn received(&self) -> Option<(&'static str, u8)> {
        let got = self.which.load(Ordering::Relaxed) as i32;
        STOP_SIGNALS
            .iter()
            .find(|(s, _)| *s == got)
            .map(|&(s, name)| (name, (128 + s) as u8))
    }
}
