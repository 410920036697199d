//! `appo bench`: end-to-end environment steps per second (rollout + update) in OmniSafe's PPOLag
//! configuration: 20 000 steps per epoch, 40 update iterations, minibatch 64, 64×64 networks.
//!
//! The KL early stop is off so every one of the 40 iterations runs (the slowest case; OmniSafe's
//! early stop can only shorten its update). The peer is OmniSafe 0.5 on SafetyPointGoal1 at
//! 118–130 env-steps/s on one thread of this machine (issue 4).

use std::path::PathBuf;

use super::Error;
use super::config::{Algo, Config};
use super::train::{Output, RunSummary, TrainOptions, train};

/// OmniSafe 0.5's end-to-end figure on one thread (midpoint of 118–130 env-steps/s).
pub const OMNISAFE_STEPS_PER_S: f64 = 124.0;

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
