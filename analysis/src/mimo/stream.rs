//! The spectral matrix of a stream: [`Welch::spectral_matrix`] fed a piece at a time (the
//! dashboard's H1 matrix of a platform run, live or played back).

use crate::error::{AnalysisError, Result};
use crate::spectral::{Average, BLOCK, C64, Scratch, Welch, WelchSettings};

use super::{SpectralMatrix, Sums, add_segment, add_sums, zero_sums};

/// Sums the segments of q inputs and p outputs as they arrive. Memory is one segment per
/// channel (plus the samples of the piece fed) and the sums, whatever the length of the
/// stream. The sums are added in exactly the order of [`Welch::spectral_matrix`] (blocks of
/// [`BLOCK`] segments, each summed from zero, then the blocks in order), so [`matrix`] over a
/// whole record equals `spectral_matrix` on it bit for bit however it was cut into pieces.
/// The linear (mean) average only: the H1 matrix's degrees of freedom are those of a mean.
///
/// [`matrix`]: MatrixStream::matrix
pub struct MatrixStream {
    welch: Welch,
    q: usize,
    p: usize,
    /// Per channel (inputs, then outputs): samples from the next segment's start on.
    carry: Vec<Vec<f64>>,
    scratch: Scratch,
    spec: Vec<Vec<C64>>,
    block: Sums,
    in_block: usize,
    total: Sums,
    segments: usize,
    /// The segment counts of the runs ended by [`MatrixStream::restart`] (those with any).
    runs: Vec<usize>,
}

impl std::fmt::Debug for MatrixStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MatrixStream")
            .field("inputs", &self.q)
            .field("outputs", &self.p)
            .field("segments", &self.segments)
            .finish_non_exhaustive()
    }
}

impl MatrixStream {
    /// A stream of `inputs` inputs and `outputs` outputs on `settings` (a mean average).
    pub fn new(settings: WelchSettings, inputs: usize, outputs: usize) -> Result<Self> {
        if settings.average != Average::Mean {
            return Err(AnalysisError::BadSetting {
                name: "average",
                reason: format!(
                    "the H1 matrix is estimated with the linear (mean) average, not {}",
                    settings.average
                ),
            });
        }
        if inputs == 0 {
            return Err(AnalysisError::NoChannels { what: "input" });
        }
        if outputs == 0 {
            return Err(AnalysisError::NoChannels { what: "output" });
        }
        let welch = Welch::new(settings)?;
        let bins = welch.bins();
        Ok(Self {
            scratch: welch.scratch(),
            spec: vec![vec![C64::new(0.0, 0.0); bins]; inputs + outputs],
            carry: vec![Vec::new(); inputs + outputs],
            block: zero_sums(inputs, outputs, bins),
            total: zero_sums(inputs, outputs, bins),
            in_block: 0,
            segments: 0,
            runs: Vec::new(),
            q: inputs,
            p: outputs,
            welch,
        })
    }

    /// Feeds a piece of every channel (all of one length), refusing non-finite samples (an
    /// error, and nothing is taken).
    pub fn push(&mut self, inputs: &[&[f64]], outputs: &[&[f64]]) -> Result<()> {
        if inputs.len() != self.q {
            return Err(AnalysisError::BadSetting {
                name: "inputs",
                reason: format!("{} fed to a stream of {}", inputs.len(), self.q),
            });
        }
        if outputs.len() != self.p {
            return Err(AnalysisError::BadSetting {
                name: "outputs",
                reason: format!("{} fed to a stream of {}", outputs.len(), self.p),
            });
        }
        let n = super::check_channels(inputs, outputs)?;
        for (channel, v) in inputs
            .iter()
            .map(|v| ("input", v))
            .chain(outputs.iter().map(|v| ("output", v)))
        {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(AnalysisError::NonFinite {
                    channel,
                    index: i,
                    value: v[i],
                });
            }
        }
        if n == 0 {
            return Ok(());
        }
        for (c, v) in self.carry.iter_mut().zip(inputs.iter().chain(outputs)) {
            c.extend_from_slice(v);
        }
        self.segments_ready();
        Ok(())
    }

    /// Sums the segments that lie whole in the carried samples and keeps the samples from the
    /// next segment's start on.
    fn segments_ready(&mut self) {
        let n = self.welch.settings().nperseg;
        let step = n - self.welch.settings().noverlap();
        let mut first = 0;
        while self.carry[0].len() >= first + n {
            for (c, data) in self.carry.iter().enumerate() {
                self.welch
                    .transform(&data[first..first + n], &mut self.scratch, false);
                self.spec[c].copy_from_slice(&self.scratch.spec_x);
            }
            add_segment(&mut self.block, &self.spec, self.q, self.p);
            self.in_block += 1;
            self.segments += 1;
            if self.in_block == BLOCK {
                add_sums(&mut self.total, &self.block);
                self.block = zero_sums(self.q, self.p, self.welch.bins());
                self.in_block = 0;
            }
            first += step;
        }
        if first > 0 {
            for c in &mut self.carry {
                c.drain(..first.min(c.len()));
            }
        }
    }

    /// A fault: the partial segment is dropped and the grid starts again with the next sample
    /// (the sums so far are kept, as a new run).
    pub fn restart(&mut self) {
        for c in &mut self.carry {
            c.clear();
        }
        let ended: usize = self.runs.iter().sum();
        if self.segments > ended {
            self.runs.push(self.segments - ended);
        }
    }

    /// Segments summed so far.
    pub fn segments(&self) -> usize {
        self.segments
    }

    /// The segment counts of the runs so far, the current one last (if it has any).
    pub fn runs(&self) -> Vec<usize> {
        let mut runs = self.runs.clone();
        let ended: usize = runs.iter().sum();
        if self.segments > ended {
            runs.push(self.segments - ended);
        }
        runs
    }

    /// The window the segments are weighted with (for [`super::Mimo::estimate`]).
    pub fn window(&self) -> &[f64] {
        self.welch.window()
    }

    /// The spectral matrix of the segments so far.
    pub fn matrix(&self) -> Result<SpectralMatrix> {
        if self.segments == 0 {
            return Err(AnalysisError::TooFewSamples {
                got: self.carry[0].len(),
                nperseg: self.welch.settings().nperseg,
            });
        }
        let mut sums = self.total.clone();
        if self.in_block > 0 {
            add_sums(&mut sums, &self.block);
        }
        self.welch
            .matrix_of_sums(sums, self.q, self.p, self.segments, &self.runs())
            .ok_or_else(|| AnalysisError::BadSetting {
                name: "input",
                reason: "the spectra overflowed (values too large to square)".into(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(n: usize, seed: u64) -> Vec<f64> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| rng.random::<f64>() - 0.5).collect()
    }

    /// Three correlated inputs, two outputs, in pieces of uneven lengths.
    fn channels(n: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let (a, b, c, e) = (noise(n, 11), noise(n, 12), noise(n, 13), noise(n, 14));
        let x = vec![
            a.clone(),
            (0..n).map(|i| 0.6 * a[i] + b[i]).collect(),
            (0..n).map(|i| c[i] - 0.3 * b[i]).collect(),
        ];
        let y = vec![
            (0..n)
                .map(|i| 0.8 * x[0][i] + 0.1 * x[1][i.saturating_sub(2)] + 0.05 * e[i])
                .collect(),
            (0..n).map(|i| 0.02 * x[0][i] - 0.5 * x[2][i]).collect(),
        ];
        (x, y)
    }

    #[test]
    fn a_stream_fed_in_pieces_is_the_whole_records_matrix_bit_for_bit() {
        let n = 40_000;
        let (x, y) = channels(n);
        let settings = WelchSettings::new(1000.0, 256);
        let welch = Welch::new(settings).unwrap();
        let xs: Vec<&[f64]> = x.iter().map(|v| v.as_slice()).collect();
        let ys: Vec<&[f64]> = y.iter().map(|v| v.as_slice()).collect();
        let whole = welch.spectral_matrix(&xs, &ys).unwrap();
        assert!(
            whole.segments > 2 * BLOCK,
            "more than two blocks: {}",
            whole.segments
        );
        let mut s = MatrixStream::new(settings, 3, 2).unwrap();
        let (mut at, mut len) = (0, 1);
        while at < n {
            let b = (at + len).min(n);
            let xi: Vec<&[f64]> = x.iter().map(|v| &v[at..b]).collect();
            let yi: Vec<&[f64]> = y.iter().map(|v| &v[at..b]).collect();
            s.push(&xi, &yi).unwrap();
            at = b;
            len = (len * 7 + 3) % 997;
        }
        assert_eq!(s.segments(), whole.segments);
        assert_eq!(s.matrix().unwrap(), whole);
    }

    #[test]
    fn bad_pieces_are_refused_whole_and_a_restart_starts_a_run() {
        let (x, y) = channels(3000);
        let mut s = MatrixStream::new(WelchSettings::new(1000.0, 256), 3, 2).unwrap();
        assert!(matches!(s.matrix(), Err(AnalysisError::TooFewSamples { .. })));
        let xs: Vec<&[f64]> = x.iter().map(|v| &v[..1000]).collect();
        let ys: Vec<&[f64]> = y.iter().map(|v| &v[..1000]).collect();
        s.push(&xs, &ys).unwrap();
        let k = s.segments();
        assert_eq!(k, WelchSettings::new(1000.0, 256).segments(1000));
        let mut bad = y[1][1000..1100].to_vec();
        bad[7] = f64::NAN;
        let xb: Vec<&[f64]> = x.iter().map(|v| &v[1000..1100]).collect();
        let err = s.push(&xb, &[&y[0][1000..1100], &bad]).unwrap_err();
        assert!(matches!(err, AnalysisError::NonFinite { index: 7, .. }), "{err}");
        assert!(matches!(
            s.push(&xb[..2], &[&y[0][..100]]),
            Err(AnalysisError::BadSetting { .. })
        ));
        assert_eq!(s.segments(), k, "nothing taken");
        s.restart();
        let xs: Vec<&[f64]> = x.iter().map(|v| &v[1000..3000]).collect();
        let ys: Vec<&[f64]> = y.iter().map(|v| &v[1000..3000]).collect();
        s.push(&xs, &ys).unwrap();
        let k2 = WelchSettings::new(1000.0, 256).segments(2000);
        assert_eq!(s.runs(), vec![k, k2]);
        assert_eq!(s.matrix().unwrap().segments, k + k2);
        let exp = WelchSettings {
            average: Average::Exponential { tau_s: 5.0 },
            ..WelchSettings::new(1000.0, 256)
        };
        assert!(MatrixStream::new(exp, 3, 2).is_err());
    }
}
