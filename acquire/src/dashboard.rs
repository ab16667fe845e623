//! The live dashboard of a recording run: `analysis::tui` on a thread of its own
//! (`acquire-dashboard`), fed without blocking from the logger's snapshots and tap. It only
//! ever sees copies of what was written, so it cannot lose or delay a frame; when the user
//! quits it, it sets the run's stop flag, as Ctrl-C does. Its markers (`m`) and the warnings
//! it shows (once as they begin, once as they clear) go to the run's `/events`.

use std::sync::atomic::{AtomicBool, Ordering};

use analysis::spectral::Average;
use analysis::tui::{self, ChannelInfo, Dashboard, Event, EventSender, HealthView, Settings, Source};
use vocab::Profile;

use crate::error::{AcquireError, Result};
use crate::logger::{Live, SampleTap};

/// Events the dashboard's queue holds.
const QUEUE_EVENTS: usize = 1024;
/// Frames per second the dashboard draws.
const FPS: f64 = 30.0;

/// The running dashboard.
pub struct LiveDashboard {
    tx: EventSender,
    handle: std::thread::JoinHandle<std::io::Result<()>>,
    channels_sent: bool,
    sensors_sent: bool,
}

impl LiveDashboard {
    /// Takes over the terminal and shows `profile`'s excitation and response (a real rig
    /// without a profile: the tandem rig's fields). `stop` is set when the view ends.
    /// With `live`, the model is stepped beside the measurement (traces, |H1|, fit and FRF
    /// error in the title); the operator's markers (`m`) and the warnings shown go to
    /// `events`, for the run's `/events`.
    pub fn start(
        profile: Option<Profile>,
        average: Average,
        live: Option<analysis::tui::LiveSpec>,
        stop: &'static AtomicBool,
        events: std::sync::mpsc::Sender<datasets::Event>,
    ) -> Result<Self> {
        let mut settings = Settings {
            title: "acquire".into(),
            quit_on_end: true,
            average,
            events: Some(events),
            ..Settings::default()
        };
        // A force stabilizer's or a platform's own pair (the platform's pitch path).
        if let Some(p) = profile {
            settings.excitation = p.excitation_field().into();
            settings.response = p.response_field().into();
        }
        let (tx, rx) = tui::channel(QUEUE_EVENTS);
        let input_tx = tx.clone();
        let handle = std::thread::Builder::new()
            .name("acquire-dashboard".into())
            .spawn(move || {
                let mut app = Dashboard::new(settings);
                if let Some(spec) = live {
                    app = app.with_live_model(spec);
                }
                let r = tui::run(&mut app, &rx, &input_tx, FPS);
                // The user quit (or the run ended): either way the run stops, cleanly.
                stop.store(true, Ordering::SeqCst);
                r
            })
            .map_err(|source| AcquireError::Io {
                what: "starting the dashboard thread".into(),
                source,
            })?;
        Ok(Self {
            tx,
            handle,
            channels_sent: false,
            sensors_sent: false,
        })
    }

    /// Shows a snapshot of the run; the channels once they are known.
    pub fn live(&mut self, l: &Live) {
        if !self.channels_sent && !l.channels.is_empty() {
            let channels = l
                .channels
                .iter()
                .zip(l.units.iter().chain(std::iter::repeat(&String::new())))
                .map(|(n, u)| ChannelInfo::new(n.clone(), u.clone()))
                .collect();
            let fs = if l.health.fs_device_hz > 0.0 {
                l.health.fs_device_hz
            } else {
                l.nominal_rate_hz
            };
            // Not waiting for room: retried on the next snapshot if the queue is full.
            self.channels_sent = self.tx.try_control(Event::Channels {
                source: Source::Measured,
                channels,
                fs_hz: fs,
            });
        }
        if !self.sensors_sent && !l.sensors.is_empty() {
            // A live run's calibrations are judged now (the clock before the epoch: at 0).
            let now_ns = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
            self.sensors_sent = self
                .tx
                .try_control(Event::Sensors(analysis::sensors::SensorsView {
                    sensors: l.sensors.clone(),
                    judged_at_ns: now_ns,
                    judged_at: "today".into(),
                }));
        }
        self.tx.data(Event::Health(health_view(l)));
    }

    /// Shows the confidence meter's latest status (not waiting: the next one comes soon).
    pub fn confidence(&self, status: &tui::ConfidenceStatus, target: &tui::ConfidenceTarget) {
        self.tx
            .data(Event::Confidence(Box::new((status.clone(), target.clone()))));
    }

    /// The logger's tap: every written batch goes to the display (which shows samples only
    /// once it knows the channels).
    pub fn tap(&self) -> Box<SampleTap<'static>> {
        let tx = self.tx.clone();
        Box::new(move |t: &[f64], v: &[f64]| {
            tx.data(Event::Samples {
                source: Source::Measured,
                t_s: t.to_vec(),
                values: v.to_vec(),
            });
        })
    }

    /// Ends the view (if the user has not) and puts the terminal back. A dashboard that
    /// failed is reported on stderr, not as an error: the recording went on without it.
    pub fn finish(self, why: &str) {
        self.tx.control(Event::End(why.into()));
        drop(self.tx);
        // Not eprintln!: the terminal may be the reason the dashboard ended (gone), and the
        // run must still finish.
        use std::io::Write as _;
        let mut err = std::io::stderr();
        match self.handle.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = writeln!(err, "acquire: the dashboard ended ({e}); the recording went on");
            }
            Err(_) => {
                let _ = writeln!(err, "acquire: the dashboard panicked; the recording went on");
            }
        }
    }
}

/// The dashboard's health panel of a snapshot: the recorded counters through the one
/// conversion (`HealthView::from`), and what only the live run knows.
fn health_view(l: &Live) -> HealthView {
    HealthView {
        elapsed_s: l.elapsed_s,
        disconnects: l.disconnects,
        connected: l.connected,
        drift_ppm: l.drift_ppm,
        file: l.file.as_ref().map(|p| p.display().to_string()),
        file_bytes: l.file_bytes,
        last_fault: l.last_fault.clone(),
        limits: l.limits.clone(),
        ..HealthView::from(&l.health)
    }
}
