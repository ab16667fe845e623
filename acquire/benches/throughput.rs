#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Acquisition throughput through a real pty (`cargo bench -p acquire --bench throughput`):
//!
//! 1. the raw pty: bytes/s of a plain copy from master to slave, the ceiling;
//! 2. the logger: 10-channel binary frames sent on a fixed schedule, read, decoded and written
//!    to MCAP by the real [`Logger`]. A pty has flow control: a sender is held back, never
//!    loses bytes, so a rate counts as sustained when every frame is recorded and the sender
//!    was never held back by more than 10 ms (what a small device FIFO absorbs);
//! 3. CPU of the real `acquire` binary recording a 1 kHz 16-channel emulated rig (the
//!    emulator in its own process), from the kernel's accounting of the acquire process.
//!
//! Prints a table for docs/BENCHMARKS.md. No assertions: numbers, not pass/fail.

use std::io::{Read, Write};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use acquire::emulator::Pty;
use acquire::logger::{LogOptions, Logger, Output};
use acquire::wire::Format;
use acquire::wire::binary::{ChannelSpec, Descriptor, Encoder, Encoding, cobs_frame};
use serialport::SerialPort;

fn raw_pty_bytes_per_s() -> f64 {
    let (mut master, mut slave) = serialport::TTYPort::pair().unwrap();
    master.set_timeout(Duration::from_secs(5)).unwrap();
    slave.set_timeout(Duration::from_secs(5)).unwrap();
    let total = 256usize << 20;
    let reader = std::thread::Builder::new()
        .name("raw-reader".into())
        .spawn(move || {
            let mut buf = vec![0u8; 1 << 16];
            let mut got = 0;
            let t = Instant::now();
            while got < total {
                got += slave.read(&mut buf).unwrap();
            }
            t.elapsed().as_secs_f64()
        })
        .unwrap();
    let block = vec![0x55u8; 1 << 16];
    let mut sent = 0;
    while sent < total {
        sent += master.write(&block).unwrap();
    }
    total as f64 / reader.join().unwrap()
}

fn descriptor(channels: usize) -> Descriptor {
    Descriptor {
        profile: "bench".into(),
        tick_hz: 1_000_000,
        sample_rate_hz: 1000.0,
        channels: (0..channels)
            .map(|i| ChannelSpec {
                name: format!("ch{i}"),
                unit: "rad".into(),
                encoding: Encoding::I32,
                scale: 1e-6,
                offset: 0.0,
            })
            .collect(),
    }
}

/// Sends `rate` frames/s for `seconds` through a pty into the logger; returns (sent, recorded,
/// bytes/frame, bytes not taken within 1 s, the sender's largest lag behind its schedule [s]).
fn logger_at(rate: f64, seconds: f64) -> (u64, u64, f64, u64, f64) {
    let d = descriptor(10);
    let n = (rate * seconds) as u64;
    let mut enc = Encoder::new();
    let mut wire = vec![0u8];
    cobs_frame(enc.descriptor_frame(&d).unwrap(), &mut wire);
    let header = wire.len();
    let mut offsets = Vec::with_capacity(n as usize + 1);
    for k in 0..n {
        offsets.push(wire.len());
        let v: Vec<f64> = (0..10)
            .map(|c| ((k * 7 + c) % 20_000) as f64 - 10_000.0)
            .collect();
        cobs_frame(enc.sample_frame(&d, k as u32, k * 10, &v).unwrap(), &mut wire);
    }
    offsets.push(wire.len());
    let per_frame = (wire.len() - header) as f64 / n as f64;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench.mcap");
    let mut pty = Pty::open(None).unwrap();
    let mut opts = LogOptions::new(&pty.path().display().to_string(), Output::File(out.clone()));
    opts.format = Format::Binary;
    let stop = AtomicBool::new(false);
    let done = AtomicBool::new(false);
    let (recorded, unheard, lag) = std::thread::scope(|s| {
        let logger = Logger::new(opts, &stop, Some(&done)).unwrap();
        let h = std::thread::Builder::new()
            .name("bench-logger".into())
            .spawn_scoped(s, move || logger.run(&mut |_| {}, &mut |_, _| Ok(())).unwrap())
            .unwrap();
        std::thread::sleep(Duration::from_millis(300)); // the port is open
        let mut unheard = pty.send(&wire[..header], Duration::from_secs(1));
        let t0 = Instant::now();
        let mut k = 0usize;
        let mut lag: f64 = 0.0;
        while k < n as usize {
            let due = ((t0.elapsed().as_secs_f64() * rate) as usize).min(n as usize);
            if due > k {
                unheard += pty.send(&wire[offsets[k]..offsets[due]], Duration::from_secs(1));
                // How late the last of these frames went out against its schedule.
                lag = lag.max(t0.elapsed().as_secs_f64() - due as f64 / rate);
                k = due;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        std::thread::sleep(Duration::from_millis(100));
        done.store(true, Ordering::SeqCst);
        let report = h.join().unwrap();
        (report.health.frames, unheard, lag)
    });
    (n, recorded, per_frame, unheard, lag)
}

fn cpu_of_acquire_at_1khz_16ch(seconds: u64) -> (f64, f64, u64) {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("rig");
    let mut emu = Command::new(env!("CARGO_BIN_EXE_acquire"))
        .args([
            "emulate",
            "--link",
            link.to_str().unwrap(),
            "--fs",
            "1000",
            "--extra-channels",
            "13",
        ])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    while !link.exists() {
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = dir.path().join("cpu.mcap");
    let o = Command::new(env!("CARGO_BIN_EXE_acquire"))
        .args([
            "--port",
            link.to_str().unwrap(),
            "--duration",
            &format!("{seconds}s"),
            "--json",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let _ = emu.kill();
    let _ = emu.wait();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|_| {
        panic!("acquire said: {}", String::from_utf8_lossy(&o.stderr));
    });
    (
        v["cpu_s"].as_f64().unwrap(),
        v["elapsed_s"].as_f64().unwrap(),
        v["health"]["frames"].as_u64().unwrap(),
    )
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let raw = raw_pty_bytes_per_s();
    println!("raw pty copy: {:.1} MB/s", raw / 1e6);
    let seconds = if quick { 1.0 } else { 3.0 };
    let mut best = 0.0;
    let mut per_frame = 0.0;
    for rate in [50e3, 100e3, 150e3, 200e3, 300e3, 400e3, 500e3, 700e3, 1000e3] {
        let (sent, got, bpf, unheard, lag) = logger_at(rate, seconds);
        per_frame = bpf;
        let lost = sent - got.min(sent);
        println!(
            "logger at {:>4.0} k frames/s ({:.1} MB/s on the wire): sent {sent}, recorded {got}, lost {lost}, sender held back at most {:.1} ms",
            rate / 1e3,
            rate * bpf / 1e6,
            lag * 1e3
        );
        if lost == 0 && unheard == 0 && lag <= 0.010 {
            best = rate;
        } else {
            break;
        }
    }
    println!(
        "highest zero-loss rate: {:.0} k frames/s of 10 channels ({:.1} bytes/frame, {:.1} MB/s = {:.0} % of the raw pty)",
        best / 1e3,
        per_frame,
        best * per_frame / 1e6,
        100.0 * best * per_frame / raw
    );
    let secs = if quick { 5 } else { 30 };
    let (cpu, elapsed, frames) = cpu_of_acquire_at_1khz_16ch(secs);
    println!(
        "acquire at 1 kHz, 16 channels: {frames} frames, cpu {cpu:.2} s in {elapsed:.1} s = {:.2} % of a core",
        100.0 * cpu / elapsed
    );
}
