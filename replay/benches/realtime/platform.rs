//! `--model platform`: Model C (MODEL.md 4, PROPOSED set, pendulum sensors) replayed through the
//! spline stream ([`PlatformBatches`], as `replay --model platform` runs it) over three
//! uncorrelated band-limited base inputs; the cost of one rhs call alone; the default Tsit5 at
//! rtol 1e-8 and looser settings with their error against rtol 1e-12 over the first minute;
//! then SciPy's solve_ivp on the same equations (tools/bench/scipy_platform.py) over a slice.

use std::hint::black_box;
use std::time::Instant;

use replay::base_motion::BaseMotion;
use replay::engine::ReplaySettings;
use replay::integrate::{Integrator, Stats};
use replay::platform::PlatformParams;
use replay::platform::model::{MECHANICAL, N, OUTPUTS, Platform};
use replay::platform::stream::PlatformBatches;

/// The replay of the whole record (pushed in batches of 10 s, as a file's read is), its frames
/// and the integrator's counts.
fn replay(
    p: &PlatformParams,
    integrator: Integrator,
    t: &[f64],
    u: [&[f64]; 3],
) -> (Vec<[f64; OUTPUTS]>, Stats) {
    let settings = ReplaySettings {
        integrator,
        ..ReplaySettings::default()
    };
    let mut e = PlatformBatches::new(p, &settings).unwrap();
    let mut frames = Vec::with_capacity(t.len());
    let batch = 10_000;
    for i in (0..t.len()).step_by(batch) {
        let j = (i + batch).min(t.len());
        e.push(&t[i..j], [&u[0][i..j], &u[1][i..j], &u[2][i..j]], &mut |f| {
            frames.push(*f)
        })
        .unwrap();
    }
    e.finish(&mut |f| frames.push(*f)).unwrap();
    (frames, e.stats())
}

/// This thread's time on a CPU (s), from /proc/thread-self/schedstat: on a shared machine the
/// wall clock also counts the minutes other processes had the core.
fn cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn max_rel(a: &[[f64; OUTPUTS]], b: &[[f64; OUTPUTS]], k: usize) -> f64 {
    let scale = b.iter().map(|f| f[k].abs()).fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x[k] - y[k]).abs())
        .fold(0.0, f64::max)
        / scale
}

pub fn run(seconds: f64, reps: usize, python: bool, excitation: impl Fn(usize, f64, f64, u64) -> Vec<f64>) {
    let fs = 1000.0;
    let n = (seconds * fs) as usize + 1;
    let t: Vec<f64> = (0..n).map(|i| i as f64 / fs).collect();
    // Vertical 1 mm RMS, pitch and roll 0.5 deg RMS, 5-9 Hz, independent seeds.
    let z = excitation(n, fs, 1e-3, 11);
    let phi = excitation(n, fs, 0.5f64.to_radians(), 12);
    let psi = excitation(n, fs, 0.5f64.to_radians(), 13);
    let p = PlatformParams::default();
    println!(
        "# replay benchmark: Model C (PROPOSED, pendulum sensors), {seconds} s of 1 kHz base noise (5-9 Hz; z0 1 mm, pitch and roll 0.5 deg RMS, uncorrelated)"
    );

    // One rhs call: 1000 states (coordinates and rates of 1e-3) under the first second's base
    // motion, cycled through.
    let model = Platform::new(&p).unwrap();
    let states: Vec<([f64; N], BaseMotion)> = (0..1000)
        .map(|i| {
            let mut x = [0.0; N];
            for (j, v) in x.iter_mut().enumerate() {
                *v = 1e-3 * ((i * 7 + j * 13) as f64).sin();
            }
            let b = BaseMotion {
                u: [z[i], phi[i], psi[i]],
                du: [z[i + 1] - z[i], phi[i + 1] - phi[i], psi[i + 1] - psi[i]].map(|d| d * fs),
                ddu: [0.1, 0.5, -0.5],
            };
            (x, b)
        })
        .collect();
    let calls = 2_000_000;
    let (mut best, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..reps.max(1) {
        let mut dx = [0.0; N];
        let mut acc = 0.0;
        let cpu = cpu_s();
        let start = Instant::now();
        for i in 0..calls {
            let (x, b) = &states[i % states.len()];
            model.rhs(0.0, black_box(x), black_box(b), &mut dx);
            acc += dx[MECHANICAL - 1];
        }
        black_box(acc);
        best = best.min(start.elapsed().as_secs_f64() / calls as f64);
        best_cpu = best_cpu.min((cpu_s() - cpu) / calls as f64);
    }
    println!(
        "rust Platform::rhs: {:.3} us per call wall, {:.3} us on the CPU (best of {})",
        best * 1e6,
        best_cpu * 1e6,
        reps.max(1)
    );

    // Accuracy yardstick: the first minute at rtol 1e-12.
    let slice = ((seconds.min(60.0)) * fs) as usize + 1;
    let us = [&z[..slice], &phi[..slice], &psi[..slice]];
    let (reference, _) = replay(
        &p,
        Integrator::Dopri5 {
            rtol: 1e-12,
            atol: 1e-14,
        },
        &t[..slice],
        us,
    );
    for (name, integrator, full) in [
        (
            "tsit5 rtol 1e-8 atol 1e-10 (default)",
            Integrator::Tsit5 {
                rtol: 1e-8,
                atol: 1e-10,
            },
            true,
        ),
        (
            "tsit5 rtol 1e-7 atol 1e-9",
            Integrator::Tsit5 {
                rtol: 1e-7,
                atol: 1e-9,
            },
            false,
        ),
        (
            "tsit5 rtol 1e-6 atol 1e-8",
            Integrator::Tsit5 {
                rtol: 1e-6,
                atol: 1e-8,
            },
            false,
        ),
        (
            "dopri5 rtol 1e-8 atol 1e-10",
            Integrator::Dopri5 {
                rtol: 1e-8,
                atol: 1e-10,
            },
            false,
        ),
        (
            "rk4 dt 1e-3 (one step a sample)",
            Integrator::Rk4 { dt_s: 1e-3 },
            false,
        ),
        (
            "rk4 dt 5e-4 (two steps a sample)",
            Integrator::Rk4 { dt_s: 5e-4 },
            false,
        ),
    ] {
        // The default over the whole record, the others over the first minute.
        let m = if full { n } else { slice };
        let mut walls = Vec::new();
        let mut cpus = Vec::new();
        let mut out = None;
        for _ in 0..if full { reps.max(1) } else { 1 } {
            let cpu = cpu_s();
            let start = Instant::now();
            out = Some(replay(&p, integrator, &t[..m], [&z[..m], &phi[..m], &psi[..m]]));
            walls.push(start.elapsed().as_secs_f64());
            cpus.push(cpu_s() - cpu);
        }
        let (frames, stats) = out.unwrap();
        walls.sort_by(f64::total_cmp);
        cpus.sort_by(f64::total_cmp);
        let span = (m - 1) as f64 / fs;
        // Up to a second before the slice's end: there the whole record's spline and the
        // slice's (its clamped end) differ.
        let cmp = slice.saturating_sub(1000).max(1);
        let errs: Vec<String> = ["theta_b", "phi_b", "z_b", "beta_x"]
            .iter()
            .enumerate()
            .map(|(k, name)| format!("{name} {:.1e}", max_rel(&frames[..cmp], &reference[..cmp], k)))
            .collect();
        println!(
            "rust {name:<36} {span} s: {:>8.2} s {:>7.0}x real time (best of {}; worst {:.0}x; on the CPU {:.2} s, {:.0}x)  {:.2} rhs/sample, {:.3} steps/sample, {} rejected; first {} s against rtol 1e-12, max error / max |output|: {}",
            walls[0],
            span / walls[0],
            walls.len(),
            span / walls[walls.len() - 1],
            cpus[0],
            span / cpus[0],
            stats.rhs_evals as f64 / (m - 1) as f64,
            stats.steps as f64 / (m - 1) as f64,
            stats.rejected,
            (cmp - 1) as f64 / fs,
            errs.join(", ")
        );
    }

    if python {
        let slice_s = seconds.min(10.0);
        let m = (slice_s * fs) as usize + 1;
        let dir = tempfile::tempdir().unwrap();
        for (name, v) in [("z0", &z), ("phi0", &phi), ("psi0", &psi)] {
            let bytes: Vec<u8> = v[..m].iter().flat_map(|x| x.to_le_bytes()).collect();
            std::fs::write(dir.path().join(format!("{name}.f64")), bytes).unwrap();
        }
        std::fs::write(dir.path().join("params.json"), serde_json::to_string(&p).unwrap()).unwrap();
        let start = Instant::now();
        let (frames, _) = replay(
            &p,
            ReplaySettings::default().integrator,
            &t[..m],
            [&z[..m], &phi[..m], &psi[..m]],
        );
        let rust_wall = start.elapsed().as_secs_f64();
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/bench/scipy_platform.py");
        let out = std::process::Command::new("python3")
            .arg(script)
            .arg(dir.path())
            .arg(fs.to_string())
            .output();
        match out {
            Ok(o) if o.status.success() => {
                // "<method> <span s> <wall s> <rhs calls> <k>:<theta_b>,<phi_b>,<z_b> ..."
                for line in String::from_utf8_lossy(&o.stdout).lines() {
                    let parts: Vec<&str> = line.split_whitespace().collect();
                    if parts.len() < 5 {
                        println!("scipy: {line}");
                        continue;
                    }
                    let span: f64 = parts[1].parse().unwrap_or(f64::NAN);
                    let wall: f64 = parts[2].parse().unwrap_or(f64::NAN);
                    let mut worst = 0.0f64;
                    for sample in &parts[4..] {
                        let (k, vals) = sample.split_once(':').unwrap();
                        let k: usize = k.parse().unwrap();
                        for (j, v) in vals.split(',').enumerate() {
                            let v: f64 = v.parse().unwrap();
                            let scale = frames.iter().map(|f| f[j].abs()).fold(0.0, f64::max);
                            worst = worst.max((v - frames[k][j]).abs() / scale);
                        }
                    }
                    println!(
                        "scipy {:<12} rtol {} over {span} s: {wall:>8.2} s ({:>6.3}x real time, {} rhs calls; 1 h would take {:.0} s; Rust's default on {slice_s} s took {rust_wall:.4} s: {:.0}x faster); theta_b, phi_b, z_b at {} samples agree with Rust's to {worst:.1e} of max |output| over {slice_s} s",
                        parts[0],
                        if parts[0].ends_with("tight") {
                            "1e-12"
                        } else {
                            "1e-8"
                        },
                        span / wall,
                        parts[3],
                        wall * 3600.0 / span,
                        wall / span * slice_s / rust_wall,
                        parts.len() - 4,
                    );
                }
            }
            Ok(o) => println!(
                "scipy baseline failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ),
            Err(e) => println!("scipy baseline not run: {e}"),
        }
    }
}
