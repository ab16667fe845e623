/// What can go wrong in the models, the integrators and the replay engine. Every message is a
/// complete line that names the value, key or time concerned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    #[error("parameter {key}: {reason}")]
    Param { key: String, reason: String },
    #[error("parameter file{}: {reason}", line.map(|l| format!(" line {l}")).unwrap_or_default())]
    ParamFile { reason: String, line: Option<usize> },
    #[error("the {model} model has no parameter set [{model}] in this file")]
    MissingModel { model: &'static str },
    #[error("input has {got} samples; at least {need} are needed")]
    TooFewSamples { got: usize, need: usize },
    #[error("input time stamps are not increasing at sample {index} ({prev_s} s then {t_s} s)")]
    NonMonotonic { index: usize, prev_s: f64, t_s: f64 },
    #[error("input sample {index} of {channel} is {value} (not a finite number)")]
    NonFinite {
        index: usize,
        channel: &'static str,
        value: f64,
    },
    #[error(
        "device counter jumps from {from} to {to} at sample {index} ({missing} samples missing); pass --allow-gaps to replay across it"
    )]
    Gap {
        index: usize,
        from: u64,
        to: u64,
        missing: u64,
    },
    #[error("simulation diverged at t = {t_s} s (state {state})")]
    Diverged { t_s: f64, state: String },
    #[error(
        "step size underflow at t = {t_s} s (h = {h_s} s): the problem is too stiff for these tolerances"
    )]
    StepUnderflow { t_s: f64, h_s: f64 },
    #[error("invalid setting {name}: {reason}")]
    Setting { name: &'static str, reason: String },
}

pub type Result<T, E = ReplayError> = std::result::Result<T, E>;
