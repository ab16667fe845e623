//! Shared by acquire's end-to-end tests: the binary of this build, run without a stdin.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::Path;
use std::process::{Command, Output, Stdio};

/// The `acquire` binary of this build.
pub fn acquire() -> Command {
    Command::new(env!("CARGO_BIN_EXE_acquire"))
}

/// Runs `cmd` with stdin closed and waits for its output.
pub fn run(cmd: &mut Command) -> Output {
    cmd.stdin(Stdio::null()).output().unwrap()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A path as the `&str` an argument wants.
pub fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}
