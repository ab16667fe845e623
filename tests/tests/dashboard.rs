//! The dashboard in a real terminal (tmux): `acquire --emulate` live, and `analyze tui` over a
//! recording, driven by keys and read back with capture-pane.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::Duration;

use datasets::Recording;
use tests::{Tmux, bin, ok, p};

const WAIT: Duration = Duration::from_secs(30);

fn exit_code(path: &std::path::Path) -> Option<i32> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

fn wait_exit(path: &std::path::Path) -> i32 {
    let t0 = std::time::Instant::now();
    loop {
        if let Some(c) = exit_code(path) {
            return c;
        }
        assert!(t0.elapsed() < WAIT, "no exit code in {}", path.display());
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn acquire_shows_the_live_dashboard_and_q_ends_the_run_cleanly() {
    if !Tmux::available() {
        panic!("tmux is not installed (.ci/run installs it)");
    }
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("live.mcap");
    let code = dir.path().join("exit");
    let cmd = format!(
        "{} --emulate --duration 120s --bit-error-rate 0.002 --out {}; echo $? > {}",
        p(&bin("acquire")),
        p(&run),
        p(&code)
    );
    let t = Tmux::start("live", 200, 60, &cmd);
    t.wait_for(
        &[
            " acquire ",
            " LIVE ",
            "traces",
            "base_angle [deg]",
            "frame_angle [deg]",
            "acquisition health",
            "q quit",
        ],
        WAIT,
    );
    // The spectra fill in, and the injected bit errors show as CRC failures.
    let s = t.wait_for(&[" averages", "|H1| base_angle→frame_angle"], WAIT);
    assert!(s.contains("1000.0") && s.contains("Hz (device)"), "{s}");
    let crc = t.wait_for(&["failures"], WAIT);
    let line = crc.lines().find(|l| l.contains("failures")).unwrap();
    assert!(!line.contains(" 0 failures"), "bit errors were injected: {line}");
    // Keys: help, pause, zoom, expand, channels.
    t.keys(&["?"]);
    t.wait_for(&["choose the channels shown as traces"], WAIT);
    t.keys(&["Escape"]);
    t.wait_gone("choose the channels shown as traces", WAIT);
    t.keys(&["Space"]);
    t.wait_for(&[" PAUSED "], WAIT);
    t.keys(&["+"]);
    t.wait_for(&["window 5.00 s"], WAIT);
    t.keys(&["Tab", "e"]);
    let s = t.wait_gone("acquisition health", WAIT);
    assert!(
        s.contains("averages") && !s.contains("base_angle [deg]"),
        "the PSD alone:\n{s}"
    );
    t.keys(&["Escape", "c"]);
    t.wait_for(&["[x] base_angle_rad", "[x] precession_angle_rad"], WAIT);
    t.keys(&["Down", "Space"]);
    t.wait_for(&["[ ] frame_angle_rad"], WAIT);
    t.keys(&["Escape"]);
    let s = t.wait_gone("[ ] frame_angle_rad", WAIT);
    assert!(
        !s.contains("frame_angle [deg]") && s.contains("precession_angle [deg]"),
        "{s}"
    );
    t.keys(&["Space"]);
    t.wait_for(&[" LIVE "], WAIT);
    // q stops the run: the terminal comes back with the summary, the file is complete.
    t.keys(&["q"]);
    let rc = wait_exit(&code);
    t.wait_for(&["frames over"], WAIT);
    let s = t.history();
    assert!(s.contains(&format!("recorded {}", p(&run))), "{s}");
    assert!(!s.contains("q quit"), "the dashboard is gone:\n{s}");
    assert_eq!(rc, 3, "recorded, with the injected CRC failures: exit 3\n{s}");
    let rec = Recording::open(&run).unwrap();
    assert_eq!(*rec.completeness(), datasets::Completeness::Complete);
    let cols = rec
        .read_columns("/rig/samples", datasets::TimeRange::ALL)
        .unwrap();
    assert!(cols.len() > 2000 && cols.len() < 100_000, "{} frames", cols.len());
}

#[test]
fn a_tiny_terminal_degrades_and_grows_back() {
    let dir = tempfile::tempdir().unwrap();
    let code = dir.path().join("exit");
    let cmd = format!(
        "{} --emulate --duration 60s --out {}; echo $? > {}",
        p(&bin("acquire")),
        p(&dir.path().join("tiny.mcap")),
        p(&code)
    );
    let t = Tmux::start("tiny", 30, 8, &cmd);
    t.wait_for(&["terminal too small"], WAIT);
    t.resize(120, 40);
    t.wait_for(&["traces", "acquisition health"], WAIT);
    t.resize(1, 1);
    std::thread::sleep(Duration::from_millis(500));
    t.resize(100, 30);
    t.wait_for(&["traces"], WAIT);
    // Ctrl-C (a key in raw mode) ends the run as q does.
    t.keys(&["C-c"]);
    assert_eq!(wait_exit(&code), 0);
}

#[test]
fn analyze_tui_plays_a_recording_beside_its_simulation() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.mcap");
    let sim = dir.path().join("run.sim.mcap");
    ok(
        "acquire",
        &["--emulate", "--duration", "12s", "--quiet", "--out", p(&run)],
    );
    ok("replay", &[p(&run), "--out", p(&sim)]);
    let code = dir.path().join("exit");
    let cmd = format!(
        "{} tui {} --sim {} --rate 4; echo $? > {}",
        p(&bin("analyze")),
        p(&run),
        p(&sim),
        p(&code)
    );
    let t = Tmux::start("play", 180, 50, &cmd);
    t.wait_for(
        &[
            "analyze tui · run.mcap",
            " PLAYBACK ×4 ",
            "measured vs simulated",
            "sim ",
        ],
        WAIT,
    );
    // 12 s at four times the pace: the end in about 3 s; the dashboard stays.
    let s = t.wait_for(&["ENDED: end of recording"], WAIT);
    assert!(
        s.contains("t = 12.00 s of 12.00 s") || s.contains("t = 11.99 s of 12.00 s"),
        "{s}"
    );
    assert!(s.contains("averages") && s.contains("γ² 1.00"), "{s}");
    t.keys(&["+", "Space", "Left", "Left"]);
    let s = t.wait_for(&[" PAUSED ", "window 5.00 s"], WAIT);
    assert!(
        s.contains("t = 9.50 s") || s.contains("t = 9.49 s"),
        "two quarter windows back from 12 s:\n{s}"
    );
    t.keys(&["q"]);
    assert_eq!(wait_exit(&code), 0);
    let s = t.wait_gone("q quit", WAIT);
    assert!(!s.contains("traces"), "terminal restored:\n{s}");
}

#[test]
fn closing_the_terminal_ends_the_run_and_keeps_the_file() {
    // An ssh session that drops: the terminal goes away under the live dashboard. The run
    // must end on its own (SIGHUP), with a complete file, and not spin on a dead terminal.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("hangup.mcap");
    let pid_file = dir.path().join("pid");
    let cmd = format!(
        "echo $$ > {}; exec {} --emulate --duration 120s --out {}",
        p(&pid_file),
        p(&bin("acquire")),
        p(&run)
    );
    let t = Tmux::start("hangup", 120, 40, &cmd);
    t.wait_for(&[" LIVE ", "acquisition health"], WAIT);
    std::thread::sleep(Duration::from_secs(2));
    let pid: u32 = std::fs::read_to_string(&pid_file)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    drop(t); // kills the tmux server: the pty is gone
    let t0 = std::time::Instant::now();
    while std::path::Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| s.contains(") Z "))
    {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "acquire still runs 10 s after its terminal closed"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let rec = Recording::open(&run).unwrap();
    assert_eq!(*rec.completeness(), datasets::Completeness::Complete);
    let n = rec
        .read_columns("/rig/samples", datasets::TimeRange::ALL)
        .unwrap()
        .len();
    assert!(n > 1500, "{n} frames");
}

/// The band mean |H| of `output`'s row, column `col` (0 z, 1 pitch, 2 roll) of the matrix
/// table on screen `s`.
fn matrix_cell(s: &str, output: &str, col: usize) -> f64 {
    let line = s
        .lines()
        .skip_while(|l| !l.contains("out\\in"))
        .find(|l| l.contains(&format!("│{output} ")))
        .unwrap_or_else(|| panic!("no {output} row:\n{s}"));
    let cells: Vec<&str> = line.split('(').collect();
    let value = cells[col].split_whitespace().last().unwrap();
    value.parse().unwrap_or_else(|_| panic!("{value:?} in {line}"))
}

#[test]
fn a_live_platform_run_shows_its_h1_matrix() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("platform.mcap");
    let code = dir.path().join("exit");
    let cmd = format!(
        "{} --emulate --profile platform --base-z-std 0.005 --base-std 0.01 --base-correlation 0.5 \
         --duration 120s --out {}; echo $? > {}",
        p(&bin("acquire")),
        p(&run),
        p(&code)
    );
    let t = Tmux::start("platform", 200, 60, &cmd);
    t.wait_for(&["H1 matrix", "base_z_m [m]", "bed_pitch [deg]"], WAIT);
    // With three correlated inputs the matrix needs more than three averages (a few seconds);
    // the cross terms' random error falls as 1/√n_d: read it after 20 averages.
    t.wait_for(&["γ²y:x", " averages ─", "direct paths bold"], WAIT);
    let t0 = std::time::Instant::now();
    let s = loop {
        let s = t.screen();
        let averages = s
            .split(" averages ─")
            .next()
            .and_then(|a| a.split_whitespace().last())
            .and_then(|n| n.parse::<f64>().ok());
        if averages.is_some_and(|n| n >= 20.0) {
            break s;
        }
        assert!(t0.elapsed() < 2 * WAIT, "no 20 averages:\n{s}");
        std::thread::sleep(Duration::from_millis(250));
    };
    // The pitch path is MODEL.md 4.9's |T| of 0.0128 to 0.0165 over 5-9 Hz; its cross terms
    // are two orders smaller (the model's 4.9 cross-transmissions are below 1e-3 there; the
    // estimate's noise floor after 20 averages is about 3e-4, measured 2e-4 after 54).
    let pitch = matrix_cell(&s, "pitch", 1);
    assert!((0.010..0.020).contains(&pitch), "pitch←pitch {pitch}:\n{s}");
    let roll = matrix_cell(&s, "roll", 2);
    assert!((0.010..0.020).contains(&roll), "roll←roll {roll}:\n{s}");
    for (row, col) in [("pitch", 2), ("roll", 1)] {
        let cross = matrix_cell(&s, row, col);
        assert!(cross < 1e-3, "{row} cross term {cross}:\n{s}");
    }
    // Tab reaches it; expanded, one chart per path.
    t.keys(&["Tab", "Tab", "e"]);
    t.wait_for(&["pitch←pitch", "z←roll", "m/rad"], WAIT);
    t.keys(&["Escape", "Tab"]);
    t.wait_for(&["|H1| base_pitch→bed_pitch"], WAIT);
    t.keys(&["q"]);
    assert_eq!(wait_exit(&code), 0);
    let rec = Recording::open(&run).unwrap();
    assert_eq!(*rec.completeness(), datasets::Completeness::Complete);
}
