//! Spectral benchmark: H1, H2 and coherence of 2 channels x 10 M samples (nperseg 4096, Hann,
//! 50 % overlap), against the bare FFT time of the same segments and SciPy doing welch, welch
//! and csd on the same data (tools/bench/scipy_spectra.py).
//!
//! Run: `cargo bench -p analysis --bench spectra` (`-- --samples N`, `-- --no-python`). The one-core run and the FFT floor are measured
//! interleaved, best of 7 each.
//! Results: docs/BENCHMARKS.md.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a bench binary: fail loudly

use std::time::Instant;

use analysis::frf::Frf;
use analysis::gate::{FaultBreak, FaultKind, Faults, Gate};
use analysis::spectral::{Welch, WelchSettings};

fn noise(n: usize, seed: u64) -> Vec<f64> {
    // seeded uniform in [-0.5, 0.5): variance 1/12
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random::<f64>() - 0.5).collect()
}

fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..runs {
        let start = Instant::now();
        let v = f();
        best = best.min(start.elapsed().as_secs_f64());
        last = Some(v);
    }
    (best, last.unwrap())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args
        .iter()
        .position(|a| a == "--samples")
        .and_then(|i| args.get(i + 1))
        .map_or(10_000_000, |s| s.parse().unwrap());
    let python = !args.iter().any(|a| a == "--no-python");
    let x = noise(n, 1);
    let y: Vec<f64> = x
        .iter()
        .zip(noise(n, 2))
        .map(|(a, b)| 0.8 * a + 0.3 * b)
        .collect();
    let settings = WelchSettings::new(1000.0, 4096);
    let welch = Welch::new(settings).unwrap();
    let k = settings.segments(n);
    println!("# spectra benchmark: 2 x {n} samples, nperseg 4096, Hann, 50 % overlap: {k} segments");

    let run = || {
        let c = welch.cross(&x, &y).unwrap();
        Frf::from_cross(&c, welch.window())
    };
    let (t_all, frf) = best_of(3, run);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    // The floor: the same 2 K real FFTs of 4096 points, nothing else, one thread.
    let mut planner = realfft::RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(4096);
    let mut input = vec![0.0; 4096];
    let mut output = fft.make_output_vec();
    let mut scratch = fft.make_scratch_vec();
    let mut floor = || {
        let mut acc = 0.0;
        for seg in 0..k {
            for sig in [&x, &y] {
                input.copy_from_slice(&sig[seg * 2048..seg * 2048 + 4096]);
                fft.process_with_scratch(&mut input, &mut output, &mut scratch)
                    .unwrap();
                acc += output[1].re;
            }
        }
        acc
    };
    // Interleaved, best of 7 each: this machine's speed drifts from minute to minute.
    let (mut t_one, mut t_fft) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..7 {
        t_one = t_one.min(best_of(1, || one.install(run)).0);
        t_fft = t_fft.min(best_of(1, &mut floor).0);
    }
    // Integrity-gated: a clean gate (one piece, the same segments), and a gate with a fault
    // every 100 s (100 pieces, each on its own grid), against the ungated estimate; on one
    // core, interleaved, best of 7 each.
    let clean = Gate::clean(n);
    let step = n / 100;
    let faulty = Gate {
        faults: Faults {
            frames: n,
            breaks: (1..100)
                .map(|i| FaultBreak {
                    at: i * step,
                    kind: FaultKind::Gap,
                    missing: 10,
                })
                .collect(),
            overloads: Vec::new(),
        },
        pieces: (0..100).map(|i| i * step..((i + 1) * step).min(n)).collect(),
    };
    let (mut t_plain, mut t_clean, mut t_faulty) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut kept = 0;
    for _ in 0..7 {
        t_plain = t_plain.min(best_of(1, || one.install(|| welch.cross(&x, &y).unwrap())).0);
        t_clean = t_clean.min(best_of(1, || one.install(|| welch.cross_gated(&x, &y, &clean).unwrap())).0);
        let (t, (_, g)) = best_of(1, || one.install(|| welch.cross_gated(&x, &y, &faulty).unwrap()));
        t_faulty = t_faulty.min(t);
        kept = g.kept;
    }
    let mid = frf.coherence.len() / 2;
    println!("rust      H1+H2+coherence, all cores  {t_all:>8.4} s");
    println!("rust      cross spectra, one core     {t_plain:>8.4} s");
    println!(
        "gated     clean record, one core      {t_clean:>8.4} s  = {:+.1} % over ungated",
        100.0 * (t_clean / t_plain - 1.0)
    );
    println!(
        "gated     100 pieces, one core        {t_faulty:>8.4} s  = {:+.1} % over ungated ({kept} of {k} segments kept)",
        100.0 * (t_faulty / t_plain - 1.0)
    );
    println!(
        "rust      H1+H2+coherence, one core   {t_one:>8.4} s  = {:.2}x the FFT floor",
        t_one / t_fft
    );
    println!("fft floor 2 x {k} rfft(4096), one core {t_fft:>8.4} s");
    println!(
        "(coherence at mid band {:.4}, |H1| {:.4})",
        frf.coherence[mid],
        frf.h1[mid].norm()
    );

    if python {
        let dir = tempfile::tempdir().unwrap();
        let (xp, yp) = (dir.path().join("x.f64"), dir.path().join("y.f64"));
        std::fs::write(&xp, x.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
        std::fs::write(&yp, y.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/bench/scipy_spectra.py");
        match std::process::Command::new("python3")
            .arg(script)
            .arg(&xp)
            .arg(&yp)
            .output()
        {
            Ok(o) if o.status.success() => {
                let secs: f64 = String::from_utf8_lossy(&o.stdout)
                    .trim()
                    .parse()
                    .unwrap_or(f64::NAN);
                println!(
                    "scipy     welch + welch + csd         {secs:>8.4} s  (Rust all cores {:.1}x faster, one core {:.1}x)",
                    secs / t_all,
                    secs / t_one
                );
            }
            Ok(o) => println!(
                "scipy baseline failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ),
            Err(e) => println!("scipy baseline not run: {e}"),
        }
    }
}
