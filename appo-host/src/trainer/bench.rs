//! `appo bench`: end-to-end environment steps per second (rollout + update) in OmniSafe's PPOLag
//! configuration: 20 000 steps per epoch, 40 update iterations, minibatch 64, 64×64 networks.
//!
//! The KL early stop is off so every one of the 40 iterations runs (the slowest case; OmniSafe's
//! early stop can only shorten its update). The peer, OmniSafe 0.5's PPOLag on SafetyPointGoal1,
//! is not a figure kept here: `appo bench --peer` runs it ([`run_peer`]) right after ours, on the
//! same CPUs, and prints the ratio of the two.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::Error;
use super::config::{Algo, Config};
use super::train::{Output, RunSummary, TrainOptions, train};

/// What `appo bench` measured.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchReport {
    /// The run it trained (kept for inspection).
    pub run: RunSummary,
    /// Environment steps per second, rollout and update included.
    pub steps_per_s: f64,
}

/// The benchmark configuration for `task`.
pub fn bench_config(task: &str, algo: Algo, epochs: u32) -> Config {
    let mut config = Config {
        task: task.to_owned(),
        algo,
        steps_per_epoch: 20_000,
        total_steps: 20_000 * epochs as u64,
        eval_episodes: 1,
        ..Config::default()
    };
    config.update.iterations = 40;
    config.update.minibatch = 64;
    config.update.target_kl = 0.0;
    config
}

/// Trains `epochs` epochs in the benchmark configuration and times them.
pub fn bench(
    task: &str,
    algo: Algo,
    epochs: u32,
    threads: usize,
    out: PathBuf,
) -> Result<BenchReport, Error> {
    let options = TrainOptions {
        out,
        threads,
        output: Output::Quiet,
        stop_after: None,
    };
    let run = train(bench_config(task, algo, epochs), &options)?;
    let steps_per_s = run.session_steps as f64 / (run.rollout_s + run.update_s);
    Ok(BenchReport { run, steps_per_s })
}

/// Checks that the peer can be run — its script in `peers`, and `python` — before our run
/// spends its minutes; the message names the missing path, resolved from the current folder.
pub fn check_peer(python: &Path, peers: &Path) -> Result<(), String> {
    let script = peers.join(PEER_SCRIPT);
    if !script.is_file() {
        return Err(format!(
            "no {PEER_SCRIPT} in {} (from the current folder {}); pass --peers with the folder of \
             the peer scripts",
            peers.display(),
            std::env::current_dir()
                .map(|d| d.display().to_string())
                .unwrap_or_else(|_| "unknown".to_owned())
        ));
    }
    if !python.is_file() {
        return Err(format!(
            "no Python at {}; run {} to install the peers, or pass --peer-python",
            python.display(),
            peers.join("setup.sh").display()
        ));
    }
    Ok(())
}

/// The peer's script in the peers' folder.
const PEER_SCRIPT: &str = "omnisafe_ppolag.py";

/// Runs the peer, `omnisafe_ppolag.py EPOCHS THREADS` from `peers` (`../shared/peers` in this
/// project) with `python` (the venv `setup.sh` there installs), and returns its end-to-end
/// env-steps/s, or what went wrong. Its log folders go under `runs`.
pub fn run_peer(
    python: &Path,
    peers: &Path,
    epochs: u32,
    threads: usize,
    runs: &Path,
) -> Result<f64, String> {
    let script = peers.join(PEER_SCRIPT);
    let out = Command::new(python)
        .arg(&script)
        .args([epochs.to_string(), threads.to_string()])
        .env("RUNS", runs)
        .output()
        .map_err(|e| format!("{} {}: {e}", python.display(), script.display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(format!(
            "{} exited with {}: {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    peer_steps_per_s(&text).ok_or_else(|| format!("no env-steps/s in the peer's output:\n{text}"))
}

/// The figure of the peer's `TOTAL learn() wall … -> N env-steps/s` line.
fn peer_steps_per_s(output: &str) -> Option<f64> {
    let line = output.lines().find(|l| l.starts_with("TOTAL learn()"))?;
    let before = line.strip_suffix(" env-steps/s")?;
    before.rsplit(' ').next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_peers_figure() {
        let out = "torch threads in use: 1\nTOTAL learn() wall 238.1 s for 40000 env steps -> 168 env-steps/s\ninside";
        assert_eq!(peer_steps_per_s(out), Some(168.0));
        assert_eq!(peer_steps_per_s("TOTAL learn() wall 1 s"), None);
    }

    #[test]
    fn a_missing_peer_is_named_before_the_run() {
        let dir = std::env::temp_dir().join(format!("appo-peer-check-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let python = dir.join("python");
        let e = check_peer(&python, &dir).unwrap_err();
        assert!(
            e.contains("no omnisafe_ppolag.py in") && e.contains("--peers"),
            "{e}"
        );
        std::fs::write(dir.join(PEER_SCRIPT), "").unwrap();
        let e = check_peer(&python, &dir).unwrap_err();
        assert!(e.contains("no Python at") && e.contains("setup.sh"), "{e}");
        std::fs::write(&python, "").unwrap();
        assert_eq!(check_peer(&python, &dir), Ok(()));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
