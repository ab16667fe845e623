//! Operator markers on a signal (`acquire --mark-on SIGUSR1`): every signal that arrives adds a
//! `marker` event to the run's `/events`, so that a script or a second terminal
//! (`kill -USR1 PID`) can mark a moment without the dashboard, in `--quiet` and `--json` runs
//! too.
//!
//! The signal handler is signal-hook's: it only writes a byte to a self-pipe (async-signal
//! safe, no allocation, no lock); a named thread (`acquire-marks`) reads the pipe and sends one
//! marker per signal to the logger's event queue, stamped with the host clock as frames are.
//! signal-hook is already in the build (crossterm uses it), and its iterator keeps `unsafe`
//! out of this crate. As with every Unix signal, signals sent faster than the thread wakes
//! (microseconds) may merge into one.

use std::sync::mpsc::Sender;

use crate::error::{AcquireError, Result};

/// A signal that can mark a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkSignal {
    Usr1,
    Usr2,
}

impl MarkSignal {
    /// `SIGUSR1` or `SIGUSR2` (also without the `SIG` prefix, any case); anything else is an
    /// error naming the text and what is accepted.
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim().to_ascii_uppercase();
        match t.strip_prefix("SIG").unwrap_or(&t) {
            "USR1" => Ok(Self::Usr1),
            "USR2" => Ok(Self::Usr2),
            _ => Err(format!("{text:?}: not a marker signal (SIGUSR1 or SIGUSR2)")),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Usr1 => "SIGUSR1",
            Self::Usr2 => "SIGUSR2",
        }
    }

    fn number(self) -> i32 {
        match self {
            Self::Usr1 => signal_hook::consts::SIGUSR1,
            Self::Usr2 => signal_hook::consts::SIGUSR2,
        }
    }
}

/// Listens for `signal` for the rest of the process: each one sends a marker to `events`.
pub fn listen(signal: MarkSignal, events: Sender<datasets::Event>) -> Result<()> {
    let io = |source| AcquireError::Io {
        what: format!("listening for {}", signal.name()),
        source,
    };
    let mut signals = signal_hook::iterator::Signals::new([signal.number()]).map_err(io)?;
    std::thread::Builder::new()
        .name("acquire-marks".into())
        .spawn(move || {
            let mut n = 0u64;
            for _ in signals.forever() {
                n += 1;
                let e = datasets::Event::new(
                    now_ns(),
                    datasets::EventKind::Marker,
                    datasets::Level::Info,
                    format!("marker {n} ({})", signal.name()),
                );
                if events.send(e).is_err() {
                    return;
                }
            }
        })
        .map_err(io)?;
    Ok(())
}

/// The host's wall clock [ns since the Unix epoch] (0 before the epoch).
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_two_user_signals_parse_and_others_are_refused() {
        assert_eq!(MarkSignal::parse("SIGUSR1"), Ok(MarkSignal::Usr1));
        assert_eq!(MarkSignal::parse("usr2"), Ok(MarkSignal::Usr2));
        let e = MarkSignal::parse("SIGINT").unwrap_err();
        assert!(e.contains("SIGINT") && e.contains("SIGUSR1 or SIGUSR2"), "{e}");
    }
}
