//! Format auto-detection: holds the first bytes of a link until its wire form is clear, then
//! hands everything to that form's decoder. The one leaf that knows both forms.

use super::binary::Decoder;
use super::text::TextDecoder;
use super::{Descriptor, Event, Format, WireCounters, WireDecoder};

/// Bytes an auto-detecting decoder looks at before it decides for binary.
pub const AUTO_DETECT_BYTES: usize = 8192;

/// The decoder for a format.
pub fn decoder(format: Format) -> Box<dyn WireDecoder> {
    match format {
        Format::Binary => Box::new(Decoder::new()),
        Format::Text => Box::new(TextDecoder::new()),
        Format::Auto => Box::new(AutoDecoder::default()),
    }
}

/// Holds the first bytes until the form is clear, then hands everything to that decoder.
#[derive(Default)]
struct AutoDecoder {
    held: Vec<u8>,
    inner: Option<Box<dyn WireDecoder>>,
    /// The counters while undecided: only the bytes held.
    empty: WireCounters,
}

impl AutoDecoder {
    /// Decided by the first decisive byte of the first [`AUTO_DETECT_BYTES`], in order, so
    /// that the choice never depends on how the bytes were chunked: a zero byte means binary;
    /// a second newline with only printable text before it means text.
    fn decide(held: &[u8]) -> Option<Format> {
        let mut newlines = 0;
        let mut printable = true;
        for &b in held.iter().take(AUTO_DETECT_BYTES) {
            match b {
                0 => return Some(Format::Binary),
                b'\n' => {
                    newlines += 1;
                    if newlines == 2 && printable {
                        return Some(Format::Text);
                    }
                }
                b'\r' | b'\t' | 0x20..0x7f => {}
                _ => printable = false,
            }
        }
        (held.len() >= AUTO_DETECT_BYTES).then_some(Format::Binary)
    }
}

impl WireDecoder for AutoDecoder {
    fn push(&mut self, bytes: &[u8], sink: &mut dyn FnMut(Event<'_>)) {
        if let Some(inner) = &mut self.inner {
            inner.push(bytes, sink);
            return;
        }
        self.held.extend_from_slice(bytes);
        self.empty.bytes = self.held.len() as u64;
        if let Some(format) = Self::decide(&self.held) {
            let mut inner = decoder(format);
            inner.push(&std::mem::take(&mut self.held), sink);
            self.inner = Some(inner);
        }
    }
    fn counters(&self) -> &WireCounters {
        self.inner.as_ref().map_or(&self.empty, |d| d.counters())
    }
    fn reset_link(&mut self) {
        match &mut self.inner {
            Some(d) => d.reset_link(),
            None => {
                self.held.clear();
                self.empty = WireCounters::default();
            }
        }
    }
    fn descriptor(&self) -> Option<&Descriptor> {
        self.inner.as_ref().and_then(|d| d.descriptor())
    }
}
