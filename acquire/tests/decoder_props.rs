#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Property tests of the wire decoders on random and mutated byte streams: no panic, bounded
//! work, counters that add up, and results that do not depend on how the bytes were chunked.
//! (The coverage-guided fuzz target in `fuzz/` runs the same decoders far longer.)

use acquire::wire::binary::{ChannelSpec, Decoder, Descriptor, Encoder, Encoding, cobs_frame};
use acquire::wire::{self, Event, Format, WireCounters, WireDecoder};
use proptest::prelude::*;

fn descriptor() -> Descriptor {
    let ch = |name: &str, encoding| ChannelSpec {
        name: name.into(),
        unit: "rad".into(),
        encoding,
        scale: 1e-5,
        offset: 0.0,
    };
    Descriptor {
        profile: "props".into(),
        tick_hz: 1_000_000,
        sample_rate_hz: 1000.0,
        channels: vec![
            ch("a", Encoding::I16),
            ch("b", Encoding::I32),
            ch("c", Encoding::F32),
        ],
    }
}

fn valid_stream(n: u32) -> Vec<u8> {
    let d = descriptor();
    let mut enc = Encoder::new();
    let mut wire = vec![0];
    cobs_frame(enc.descriptor_frame(&d).unwrap(), &mut wire);
    for s in 0..n {
        cobs_frame(
            enc.sample_frame(&d, s, s as u64 * 1000, &[s as f64, -(s as f64), 0.5])
                .unwrap(),
            &mut wire,
        );
    }
    wire
}

/// Everything a decoder said, in order, as text (events) plus its counters.
fn decode(mut dec: Box<dyn WireDecoder>, bytes: &[u8], cuts: &[usize]) -> (Vec<String>, WireCounters) {
    let mut events = Vec::new();
    let mut at = 0;
    let mut bounds: Vec<usize> = cuts.iter().map(|&c| c % (bytes.len() + 1)).collect();
    bounds.sort_unstable();
    bounds.push(bytes.len());
    for b in bounds {
        dec.push(&bytes[at..b.max(at)], &mut |e| {
            events.push(match e {
                Event::Sample(s) => format!(
                    "s {} {:?} {:?}",
                    s.seq,
                    s.device_time_s.map(f64::to_bits),
                    s.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                ),
                Event::Descriptor(d) => format!("d {}", d.channels.len()),
                Event::Fault(f) => format!("f {f}"),
            });
        });
        at = b.max(at);
    }
    (events, *dec.counters())
}

fn consistent(c: &WireCounters, n_bytes: usize) {
    assert_eq!(c.bytes, n_bytes as u64);
    assert!(c.resyncs <= c.framing_errors);
    assert!(c.discarded_bytes + c.startup_discarded_bytes <= c.bytes);
}

#[derive(Debug, Clone)]
enum Mutation {
    Flip(usize, u8),
    Delete(usize),
    Insert(usize, u8),
    Zero(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 1u8..=255).prop_map(|(i, m)| Mutation::Flip(i, m)),
        any::<usize>().prop_map(Mutation::Delete),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        any::<usize>().prop_map(Mutation::Zero),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_bytes_never_panic_and_chunking_does_not_matter(
        bytes in proptest::collection::vec(any::<u8>(), 0..3000),
        cuts in proptest::collection::vec(any::<usize>(), 0..8),
    ) {
        for format in [Format::Binary, Format::Text, Format::Auto] {
            let (whole, c1) = decode(wire::decoder(format), &bytes, &[]);
            let (cut, c2) = decode(wire::decoder(format), &bytes, &cuts);
            prop_assert_eq!(&whole, &cut);
            prop_assert_eq!(c1, c2);
            consistent(&c1, bytes.len());
        }
    }

    #[test]
    fn mutated_streams_lose_only_what_was_hit(
        muts in proptest::collection::vec(mutation(), 1..6),
        cuts in proptest::collection::vec(any::<usize>(), 0..8),
    ) {
        let n = 200;
        let mut bytes = valid_stream(n);
        for m in &muts {
            let len = bytes.len();
            match *m {
                Mutation::Flip(i, x) => bytes[i % len] ^= x,
                Mutation::Delete(i) => { bytes.remove(i % len); }
                Mutation::Insert(i, b) => bytes.insert(i % (len + 1), b),
                Mutation::Zero(i) => bytes[i % len] = 0,
            }
        }
        let (whole, c) = decode(Box::new(Decoder::new()), &bytes, &[]);
        let (cut, _) = decode(Box::new(Decoder::new()), &bytes, &cuts);
        prop_assert_eq!(&whole, &cut);
        consistent(&c, bytes.len());
        // Each mutation touches at most two frames (a new delimiter splits one; a lost one
        // joins two); the CRC lets no damaged frame through, so what is yielded is the sent
        // frames in order, and the counter accounts for every one in between.
        let seqs: Vec<u64> = whole
            .iter()
            .filter_map(|e| e.strip_prefix("s ")?.split(' ').next()?.parse().ok())
            .collect();
        prop_assert!(seqs.windows(2).all(|w| w[0] < w[1]));
        prop_assert!(seqs.iter().all(|&s| s < n as u64));
        if c.descriptors == 1 {
            let lost = n as u64 - c.frames;
            prop_assert!(lost <= 2 * muts.len() as u64, "lost {} of {} with {:?}", lost, n, muts);
            if let (Some(first), Some(last)) = (seqs.first(), seqs.last()) {
                prop_assert_eq!(c.frames + c.frames_missing, last - first + 1);
            }
        }
    }
}
