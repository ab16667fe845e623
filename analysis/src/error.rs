/// What can go wrong in the analysis; each message names the setting, signal or sample.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    #[error("unknown window {name:?} (hann, hamming, blackman, flattop, boxcar, tukey[:alpha])")]
    UnknownWindow { name: String },
    #[error("{got} samples are fewer than nperseg = {nperseg}")]
    TooFewSamples { got: usize, nperseg: usize },
    #[error("noverlap = {noverlap} must be less than nperseg = {nperseg}")]
    BadOverlap { noverlap: usize, nperseg: usize },
    #[error("nfft = {nfft} must be at least nperseg = {nperseg}")]
    BadNfft { nfft: usize, nperseg: usize },
    #[error("invalid setting {name}: {reason}")]
    BadSetting { name: &'static str, reason: String },
    #[error("signals differ in length: {x} and {y} samples")]
    LengthMismatch { x: usize, y: usize },
    #[error("sample {index} of {channel} is {value} (not a finite number)")]
    NonFinite {
        channel: &'static str,
        index: usize,
        value: f64,
    },
    #[error("{channel} is all zero: no spectrum to estimate")]
    AllZero { channel: String },
    #[error("sampling is not uniform: {reason} (pass --resample to resample onto a uniform grid)")]
    NonUniform { reason: String },
}

pub type Result<T, E = AnalysisError> = std::result::Result<T, E>;
