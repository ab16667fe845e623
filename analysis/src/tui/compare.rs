//! A second run beside the first in the transmission view (`analyze tui A.mcap --compare
//! B.mcap`): B's whole-record |H1| and coherence, drawn with A's running estimate, the panel
//! titled with both run ids.

use super::app::{Dashboard, Settings, SpectraView};

/// The compared run, ready to draw.
#[derive(Debug, Clone, Default)]
pub(crate) struct Compared {
    /// The shown run's id, and the compared run's.
    pub reference: String,
    pub label: String,
    pub view: SpectraView,
}

/// Samples per Welch segment of the dashboard at `fs_hz`: `segment_s` rounded up to a power
/// of two (at least 16), so that a second run can be estimated on the dashboard's bins.
pub fn segment_samples(settings: &Settings, fs_hz: f64) -> usize {
    ((settings.segment_s * fs_hz).ceil().max(16.0) as usize).next_power_of_two()
}

impl Dashboard {
    /// Shows run `label`'s |H1| and coherence at `f_hz` (estimated with
    /// [`segment_samples`]) beside the running estimate of run `reference` in the FRF view.
    pub fn set_comparison(
        &mut self,
        reference: &str,
        label: &str,
        f_hz: &[f64],
        h1_abs: &[f64],
        coherence: &[f64],
    ) {
        let (lo, hi) = self.settings.band_hz;
        let mut v = SpectraView::default();
        let (mut n, mut sc, mut sh) = (0usize, 0.0, 0.0);
        for ((&f, &h), &g) in f_hz.iter().zip(h1_abs).zip(coherence) {
            if f <= 0.0 || !h.is_finite() {
                continue;
            }
            if h > 0.0 {
                v.h1.push((f.log10(), h.log10()));
            }
            v.coherence.push((f.log10(), g));
            if f >= lo && f <= hi {
                n += 1;
                sc += g;
                sh += h;
            }
        }
        (v.band_coherence, v.band_h1) = if n > 0 {
            (sc / n as f64, sh / n as f64)
        } else {
            (f64::NAN, f64::NAN)
        };
        self.compared = Some(Compared {
            reference: reference.to_owned(),
            label: label.to_owned(),
            view: v,
        });
    }

    /// The compared run's id, if one is shown.
    pub fn compared_label(&self) -> Option<&str> {
        self.compared.as_ref().map(|c| c.label.as_str())
    }
}
