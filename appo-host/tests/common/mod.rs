//! Helpers the host's integration tests share: scratch folders, the `appo` binary, and metrics
//! compared without their wall-clock columns. Each test crate uses a part of them.
#![allow(dead_code)]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use appo_host::trainer::metrics::{self, TIMING_COLUMNS};

/// A fresh, empty folder under the system temp dir, named after the test crate, this process
/// and `name`.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "appo-{}-{}-{name}",
        env!("CARGO_CRATE_NAME"),
        std::process::id()
    ));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the `appo` binary with `args`.
pub fn appo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_appo"))
        .args(args)
        .output()
        .expect("the appo binary runs")
}

/// What a command printed: stdout, then stderr.
pub fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

/// What a command printed on stderr.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The rows of a run folder's metrics without the wall-clock columns.
pub fn untimed_rows(dir: &Path) -> Vec<Vec<String>> {
    let text = fs::read_to_string(dir.join(metrics::FILE_NAME)).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<bool> = header.iter().map(|c| !TIMING_COLUMNS.contains(c)).collect();
    lines
        .map(|l| {
            l.split(',')
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(v, _)| v.to_owned())
                .collect()
        })
        .collect()
}
