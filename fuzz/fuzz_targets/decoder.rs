//! Every wire decoder on arbitrary bytes, fed in arbitrary chunks: no panic, no unbounded
//! allocation (libFuzzer's -rss_limit_mb and -malloc_limit_mb catch those), and the same
//! events whatever the chunking.
#![no_main]

use acquire::wire::{self, Event, Format};
use libfuzzer_sys::fuzz_target;

fn run(format: Format, data: &[u8], chunk: usize) -> (Vec<String>, acquire::wire::WireCounters) {
    let mut dec = wire::decoder(format);
    let mut events = Vec::new();
    for c in data.chunks(chunk) {
        dec.push(c, &mut |e| {
            events.push(match e {
                Event::Sample(s) => format!("{} {:?} {:?}", s.seq, s.device_time_s.map(f64::to_bits), s.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>()),
                Event::Descriptor(d) => format!("d{}", d.channels.len()),
                Event::Fault(f) => f.to_string(),
            })
        });
    }
    (events, *dec.counters())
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
