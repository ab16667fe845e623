//! The one loop on a real terminal: events in, frames out at a fixed rate.

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use std::io::Stdout;

use ratatui::Terminal;
use ratatui::backend::CrosstermBackend;
use ratatui::crossterm::cursor::Show;
use ratatui::crossterm::event as ct;
use ratatui::crossterm::terminal as ct_term;

use super::app::{Dashboard, Event, Flow};

/// The producers' end of the dashboard's queue.
#[derive(Clone)]
pub struct EventSender {
    tx: SyncSender<Event>,
    dropped: Arc<AtomicU64>,
}

impl EventSender {
    /// Data (samples, health): never blocks; when the display has fallen behind the event is
    /// dropped and counted. Returns false once the dashboard has gone.
    pub fn data(&self, ev: Event) -> bool {
        match self.tx.try_send(ev) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }

    /// Control (keys, channels, the end): waits for room. False once the dashboard has gone.
    pub fn control(&self, ev: Event) -> bool {
        self.tx.send(ev).is_ok()
    }

    /// Control that must not wait: true if it was queued (retry later if not).
    pub fn try_control(&self, ev: Event) -> bool {
        self.tx.try_send(ev).is_ok()
    }

    /// Data events dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A bounded queue for the dashboard (`capacity` events).
pub fn channel(capacity: usize) -> (EventSender, Receiver<Event>) {
    let (tx, rx) = sync_channel(capacity.max(1));
    (
        EventSender {
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
        },
        rx,
    )
}

/// Puts the terminal back, quietly: on a terminal that is gone (a closed ssh session) there is
/// nothing to restore and nowhere to say so. (`ratatui::restore` reports its failure with
/// `eprintln!`, which panics when stderr is that same dead terminal.)
fn restore() {
    let _ = ct_term::disable_raw_mode();
    let _ = ratatui::crossterm::execute!(std::io::stdout(), ct_term::LeaveAlternateScreen, Show);
}

/// Puts the terminal back however the loop ends (return, error or unwinding panic).
struct Restore;

impl Drop for Restore {
    fn drop(&mut self) {
        restore();
    }
}

/// Raw mode, the alternate screen, and a panic hook that restores the terminal first.
fn init() -> io::Result<Terminal<CrosstermBackend<Stdout>>> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            restore();
            previous(info);
        }));
    });
    ct_term::enable_raw_mode()?;
    if let Err(e) = ratatui::crossterm::execute!(std::io::stdout(), ct_term::EnterAlternateScreen) {
        restore();
        return Err(e);
    }
    Terminal::new(CrosstermBackend::new(std::io::stdout())).inspect_err(|_| restore())
}

/// Runs the dashboard on this process's terminal until `q` (or the producer's end when the
/// settings say so, or every sender gone). Draws at `fps` (capped at 30). The terminal is
/// restored on return, on error and on panic (a hook installed once).
pub fn run(app: &mut Dashboard, rx: &Receiver<Event>, tx: &EventSender, fps: f64) -> io::Result<()> {
    let mut terminal = init()?;
    let _restore = Restore;
    let stop = Arc::new(AtomicBool::new(false));
    let input = {
        let stop = Arc::clone(&stop);
        let tx = tx.clone();
        std::thread::Builder::new()
            .name("dashboard-input".into())
            .spawn(move || input_loop(&tx, &stop))?
    };
    let period = Duration::from_secs_f64(1.0 / fps.clamp(1.0, 30.0));
    let mut next = Instant::now();
    let result = (|| -> io::Result<()> {
        loop {
            if Instant::now() >= next {
                app.set_display_drops(tx.dropped());
                terminal.draw(|f| f.render_widget(&*app, f.area()))?;
                next = Instant::now() + period;
            }
            match rx.recv_timeout(next.saturating_duration_since(Instant::now())) {
                Ok(ev) => {
                    if app.handle(ev) == Flow::Quit {
                        return Ok(());
                    }
                    // Take what else is waiting, up to the next frame.
                    while Instant::now() < next {
                        let Ok(ev) = rx.try_recv() else { break };
                        if app.handle(ev) == Flow::Quit {
                            return Ok(());
                        }
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
        }
    })();
    // Not joined: once the terminal is gone (a closed ssh session) crossterm's poll never
    // returns (crossterm-rs/crossterm#793), and the run must still end. The thread only sends
    // to the queue; it ends with the process, or at its next poll.
    stop.store(true, Ordering::Relaxed);
    drop(input);
    result
}

fn input_loop(tx: &EventSender, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        match ct::poll(Duration::from_millis(50)) {
            Ok(true) => {}
            Ok(false) => continue,
            Err(_) => return,
        }
        let ev = match ct::read() {
            Ok(ct::Event::Key(k)) if k.kind != ct::KeyEventKind::Release => Event::Key(k),
            Ok(ct::Event::Resize(..)) => Event::Resize,
            Ok(_) => continue,
            Err(_) => return,
        };
        // Wait for room, but not past the loop's end (it no longer drains the queue then).
        let mut ev = ev;
        loop {
            match tx.tx.try_send(ev) {
                Ok(()) => break,
                Err(TrySendError::Full(back)) => {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    ev = back;
                    std::thread::sleep(Duration::from_millis(2));
                }
                Err(TrySendError::Disconnected(_)) => return,
            }
        }
    }
}
