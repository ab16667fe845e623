//! Writes the lab folder of `tests/catalog.rs` for a benchmark of `datasets list`:
//! `cargo run -p datasets --example lab_catalog -- DIR [N]` (N = 10000 by default).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // a benchmark's fixture

#[path = "../tests/common/lab.rs"]
mod lab;

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(args.next().expect("usage: lab_catalog DIR [N]"));
    let n = args.next().map_or(10_000, |n| n.parse().expect("N is a count"));
    let runs = lab::plan(&dir, n);
    lab::write_all(&runs);
    println!("wrote {} files below {}", runs.len(), dir.display());
}
