//! The terminal dashboard: time traces, a streaming PSD and |H1| with coherence, and the
//! acquisition's health, live during a run (`acquire`) or over a recording (`analyze tui`).
//!
//! The shape is the one the best terminal tools have: one closed [`Event`] enum and one loop
//! ([`run`]). Data arrives through a bounded queue ([`EventSender::data`] never blocks, so a slow
//! terminal cannot slow the producer) into bounded ring buffers; the spectra are updated when
//! samples arrive, never while drawing; drawing runs at a fixed rate (at most 30 Hz) and renders
//! from borrowed state (`impl Widget for &Dashboard`). [`Dashboard`] itself knows no terminal,
//! so its rendering and key handling are tested on ratatui's `TestBackend`.
//!
//! The numeric core of `analysis` does not import this module: it is behind the `tui` feature.

mod app;
mod compare;
mod events;
#[cfg(test)]
mod frf_view_tests;
mod live;
mod matrix;
#[cfg(test)]
mod matrix_tests;
mod matrix_view;
mod term;
mod view;

pub use app::{
    ChannelInfo, ConfidenceStatus, ConfidenceTarget, Dashboard, Event, Flow, HealthView, Panel, Playback,
    Settings, Source,
};
pub use compare::segment_samples;
pub use events::{NOTE_MAX, Warning};
pub use live::LiveNumbers;
#[cfg(feature = "live-model")]
pub use live::LiveSpec;
pub use term::{EventSender, channel, run};

/// A live view's average (`--average` of the dashboards): linear or exponential, the two that
/// fold one segment at a time.
pub fn live_average(text: &str) -> Result<crate::spectral::Average, String> {
    let a = crate::spectral::Average::parse(text)?;
    if a.streams() {
        Ok(a)
    } else {
        Err(format!(
            "{a} needs every segment at once: a live view averages linear or exponential:TAU"
        ))
    }
}
