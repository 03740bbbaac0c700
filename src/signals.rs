//! Stopping a run on SIGINT (Ctrl-C), SIGTERM (batch schedulers, `kill`) and SIGHUP (a closed terminal).
//!
//! A signal during set-up (reading the scenario, building bodies and BVHs) ends the process at once: nothing
//! has been written yet, so nothing is left behind. Once the output is being written, the first signal asks the
//! run to stop after the current capture and finish the file; a second one ends the process at once, leaving
//! the `.partial` file for `bodyscan recover`. The exit status is 128 + the signal's number (130, 143, 129),
//! as a shell reports a process killed by that signal.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

/// SIGINT's number: the only signal outside Unix.
const SIGINT: i32 = 2;

/// Where the run is: what a signal does depends on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Nothing written yet: a signal exits at once.
    SetUp,
    /// The output is open: a signal asks for a clean stop, a second one exits.
    Writing,
}

/// The signal state of one `bodyscan run`.
#[derive(Debug)]
pub struct Stop {
    /// Set by the first signal: the run loop stops after the current capture.
    pub requested: AtomicBool,
    /// The first signal's number, 0 for none.
    signal: AtomicI32,
    phase: Mutex<Phase>,
    /// What a second signal's message tells the user to do with the unfinished output.
    unfinished_hint: Mutex<&'static str>,
}

impl Stop {
    /// Installs the handler; from now on a signal stops the process as the module says.
    pub fn install() -> anyhow::Result<Arc<Stop>> {
        let stop = Arc::new(Stop {
            requested: AtomicBool::new(false),
            signal: AtomicI32::new(0),
            phase: Mutex::new(Phase::SetUp),
            unfinished_hint: Mutex::new(
                "`bodyscan recover FILE.mcap.partial -o OUT.mcap` copies what it holds",
            ),
        });
        platform::install(Arc::clone(&stop))?;
        Ok(stop)
    }

    fn phase(&self) -> MutexGuard<'_, Phase> {
        self.phase.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Called by the handler thread for every signal.
    fn on_signal(&self, signal: i32) {
        // Holding the lock while exiting keeps `begin_writing` from opening the output meanwhile.
        let phase = self.phase();
        let first = self
            .signal
            .compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst)
            .is_ok();
        match *phase {
            Phase::SetUp => {
                eprintln!(
                    "bodyscan: {} during set-up: stopped, nothing was written",
                    signal_name(signal)
                );
                std::process::exit(exit_status(signal).into());
            }
            Phase::Writing if first => self.requested.store(true, Ordering::SeqCst),
            Phase::Writing => {
                let hint = *self
                    .unfinished_hint
                    .lock()
                    .unwrap_or_else(|p| p.into_inner());
                eprintln!(
                    "bodyscan: second signal ({}): stopping at once; the output's unfinished `.partial` file is \
                     left: {hint}",
                    signal_name(signal)
                );
                std::process::exit(exit_status(signal).into());
            }
        }
    }

    /// The output is about to be opened: from now on a signal stops the run cleanly. `Err(signal)` if one
    /// came already (the caller then exits without writing).
    pub fn begin_writing(&self) -> Result<(), i32> {
        let mut phase = self.phase();
        match self.signal() {
            Some(signal) => Err(signal),
            None => {
                *phase = Phase::Writing;
                Ok(())
            }
        }
    }

    /// Sets what a second signal's message says to do with the unfinished `.partial` output.
    pub fn set_unfinished_hint(&self, hint: &'static str) {
        *self
            .unfinished_hint
            .lock()
            .unwrap_or_else(|p| p.into_inner()) = hint;
    }

    /// The first signal received, if any.
    pub fn signal(&self) -> Option<i32> {
        Some(self.signal.load(Ordering::SeqCst)).filter(|&s| s != 0)
    }
}

/// The exit status of a run stopped by `signal`: 128 + its number.
pub fn exit_status(signal: i32) -> u8 {
    u8::try_from(128 + signal).unwrap_or(255)
}

/// `SIGINT (Ctrl-C)`, `SIGTERM`, `SIGHUP`.
pub fn signal_name(signal: i32) -> String {
    match signal {
        SIGINT => "SIGINT (Ctrl-C)".to_string(),
        15 => "SIGTERM".to_string(),
        1 => "SIGHUP".to_string(),
        n => format!("signal {n}"),
    }
}

#[cfg(unix)]
mod platform {
    use std::sync::Arc;

    use anyhow::Context as _;
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    use signal_hook::iterator::Signals;

    pub(super) fn install(stop: Arc<super::Stop>) -> anyhow::Result<()> {
        let mut signals = Signals::new([SIGINT, SIGTERM, SIGHUP])
            .context("cannot install the SIGINT/SIGTERM/SIGHUP handler")?;
        std::thread::Builder::new()
            .name("signals".to_string())
            .spawn(move || {
                for signal in signals.forever() {
                    stop.on_signal(signal);
                }
            })
            .context("cannot start the signal-handling thread")?;
        Ok(())
    }
}

#[cfg(not(unix))]
mod platform {
    use std::sync::Arc;

    use anyhow::Context as _;

    pub(super) fn install(stop: Arc<super::Stop>) -> anyhow::Result<()> {
        ctrlc::set_handler(move || stop.on_signal(super::SIGINT))
            .context("cannot install the Ctrl-C handler")
    }
}
