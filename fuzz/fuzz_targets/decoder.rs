//! Every wire decoder on arbitrary bytes, fed in arbitrary chunks: no panic, no unbounded
//! allocation (libFuzzer's -rss_limit_mb and -malloc_limit_mb catch those), and the same
//! events whatever the chunking.
#![no_main]

use acquire::wire::{self, Event, Format};
use libfuzzer_sys::fuzz_target;

use std::hash::{Hash, Hasher};

/// A digest of every event in order, and the counters.
fn run(format: Format, data: &[u8], chunk: usize) -> (u64, acquire::wire::WireCounters) {
    let mut dec = wire::decoder(format);
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for c in data.chunks(chunk) {
        dec.push(c, &mut |e| match e {
            Event::Sample(s) => {
                (0u8, s.seq, s.device_time_s.map(f64::to_bits)).hash(&mut h);
                s.values.iter().for_each(|v| v.to_bits().hash(&mut h));
            }
            Event::Descriptor(d) => (1u8, d.channels.len()).hash(&mut h),
            Event::Fault(f) => (2u8, format!("{f:?}")).hash(&mut h),
        });
    }
    (h.finish(), *dec.counters())
}

fuzz_target!(|data: &[u8]| {
    let Some((&first, rest)) = data.split_first() else { return };
    let chunk = 1 + first as usize % 64;
    for format in [Format::Binary, Format::Text, Format::Auto] {
        let whole = run(format, rest, rest.len().max(1));
        let cut = run(format, rest, chunk);
        assert_eq!(whole, cut, "chunking changed the result");
        assert_eq!(whole.1.bytes, rest.len() as u64);
    }
});
