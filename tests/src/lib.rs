//! Helpers for the end-to-end tests: the workspace's binaries, run as separate processes, and
//! a tmux session to run them in a real terminal.
//!
//! The binaries are the ones `cargo test --workspace` builds (each crate's own integration
//! tests make cargo build its binaries); [`bin`] says how to build them when they are missing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// The workspace's target directory for this build's profile.
fn target_dir() -> PathBuf {
    // tests/target/debug/deps/<test>: the test executable's directory is deps/, its parent
    // the profile's directory.
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).unwrap().to_path_buf()
}

/// Path of a workspace binary (`acquire`, `replay`, `analyze`).
pub fn bin(name: &str) -> PathBuf {
    let p = target_dir().join(name);
    assert!(
        p.exists(),
        "{} is not built: run `cargo test --workspace` (or `cargo build --workspace --bins` first)",
        p.display()
    );
    p
}

/// Runs a binary to its end.
pub fn run(name: &str, args: &[&str]) -> Output {
    Command::new(bin(name)).args(args).output().unwrap()
}

/// Runs a binary that must succeed; returns its stdout.
pub fn ok(name: &str, args: &[&str]) -> String {
    let out = run(name, args);
    assert!(
        out.status.success(),
        "{name} {args:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A path as &str (the temp dirs are UTF-8).
pub fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// A tmux server of its own (`-L`), with one window running a command; killed on drop.
pub struct Tmux {
    socket: String,
    conf: PathBuf,
}

impl Tmux {
    /// True when tmux is installed (`.ci/run` installs it).
    pub fn available() -> bool {
        Command::new("tmux")
            .arg("-V")
            .output()
            .is_ok_and(|o| o.status.success())
    }

    /// Starts `command` (run by the shell) in a `w`x`h` terminal; the pane stays after the
    /// command ends, so that its last screen can be read.
    pub fn start(name: &str, w: u16, h: u16, command: &str) -> Self {
        let socket = format!("gyrorig-{name}-{}", std::process::id());
        let conf = std::env::temp_dir().join(format!("{socket}.conf"));
        std::fs::write(
            &conf,
            "set-option -g remain-on-exit on\nset-option -g history-limit 1000\n",
        )
        .unwrap();
        let t = Self { socket, conf };
        let out = t.tmux(&[
            "new-session",
            "-d",
            "-x",
            &w.to_string(),
            "-y",
            &h.to_string(),
            "-s",
            "main",
            command,
        ]);
        assert!(
            out.status.success(),
            "tmux: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        t
    }

    fn tmux(&self, args: &[&str]) -> Output {
        Command::new("tmux")
            .args(["-L", &self.socket, "-f"])
            .arg(&self.conf)
            .args(args)
            .env("TERM", "xterm-256color")
            .output()
            .unwrap()
    }

    /// The visible screen, as text.
    pub fn screen(&self) -> String {
        String::from_utf8_lossy(&self.tmux(&["capture-pane", "-p", "-t", "main"]).stdout).into_owned()
    }

    /// The screen and the lines scrolled off it.
    pub fn history(&self) -> String {
        String::from_utf8_lossy(&self.tmux(&["capture-pane", "-p", "-S", "-", "-t", "main"]).stdout)
            .into_owned()
    }

    /// Sends keys in tmux's names (`q`, `Space`, `Escape`, `Left`, `Tab`, `+`).
    pub fn keys(&self, keys: &[&str]) {
        for k in keys {
            let out = self.tmux(&["send-keys", "-t", "main", k]);
            assert!(out.status.success(), "send-keys {k}");
            std::thread::sleep(Duration::from_millis(150));
        }
    }

    pub fn resize(&self, w: u16, h: u16) {
        let out = self.tmux(&[
            "resize-window",
            "-t",
            "main",
            "-x",
            &w.to_string(),
            "-y",
            &h.to_string(),
        ]);
        assert!(
            out.status.success(),
            "resize: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }

    /// Waits until the screen shows every one of `texts`; panics with the screen if not.
    pub fn wait_for(&self, texts: &[&str], timeout: Duration) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if texts.iter().all(|t| s.contains(t)) {
                return s;
            }
            assert!(
                t0.elapsed() < timeout,
                "waited {timeout:?} for {texts:?}; the screen:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Waits until the screen no longer shows `text`.
    pub fn wait_gone(&self, text: &str, timeout: Duration) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if !s.contains(text) {
                return s;
            }
            assert!(
                t0.elapsed() < timeout,
                "waited {timeout:?} for {text:?} to go:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.tmux(&["kill-server"]);
        let _ = std::fs::remove_file(&self.conf);
    }
}
