//! Overloads and stuck sensors: the detector is `datasets::overload` (an import of a lab's
//! file counts them as a live run does); the logger feeds it each sample and turns its steps
//! into counts and events.

pub use datasets::overload::{FullScale, OVERLOAD_SHARE, OverloadDetector, Step};
