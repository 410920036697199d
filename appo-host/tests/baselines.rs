//! The first-order baselines (CPPO-PID, FOCOPS, IPO, P3O) through the trainer: each trains on the
//! `bandit` task, is listed by `appo algos`, and resumes from a checkpoint to the same bits (its
//! objective state — PID memory, ν and its Adam moments, the barrier's penalty — survives the
//! checkpoint).

use std::fs;
use std::path::Path;
use std::process::Command;

use appo_host::trainer::config::{Algo, Config};
use appo_host::trainer::train::{self, Output, TrainOptions};

mod common;
use common::scratch;

const BASELINES: [Algo; 4] = [Algo::CppoPid, Algo::Focops, Algo::Ipo, Algo::P3o];

fn options(out: &Path, stop_after: Option<u32>) -> TrainOptions {
    TrainOptions {
        out: out.to_owned(),
        threads: 2,
        output: Output::Quiet,
        stop_after,
    }
}

/// `algo` on the bandit: 5 epochs of 400 steps over 4 slots, 3 update passes, with a limit the
/// initial policy violates (its cost is `std² ≈ 0.37` per episode), so the multipliers work.
fn bandit_config(algo: Algo) -> Config {
    let mut c = Config {
        task: "bandit".into(),
        algo,
        seed: 3,
        cost_limit: Some(0.1.into()),
        total_steps: 2000,
        steps_per_epoch: 400,
        num_envs: 4,
        eval_episodes: 8,
        ..Config::default()
    };
    c.update.iterations = 3;
    // A delay line of 2, so that the resumed run reads entries the checkpoint restored.
    c.cppo_pid.d_delay = 2;
    c
}

/// The `lambda` column of a run's metrics, if the objective names one.
fn lambda_column(dir: &Path) -> Option<Vec<f64>> {
    let text = fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|&c| c == "lambda")?;
    Some(
        lines
            .map(|l| l.split(',').nth(col).unwrap().parse().unwrap())
            .collect(),
    )
}

/// Stopped after two epochs and resumed, each baseline ends with the policy, checkpoint and
/// evaluation of the uninterrupted run; its multiplier (where it has one) is logged and positive.
#[test]
fn each_baseline_trains_and_resumes_to_the_same_bits() {
    for algo in BASELINES {
        let out = scratch(algo.name());
        let config = bandit_config(algo);
        let whole = train::train(config.clone(), &options(&out, None)).unwrap();
        assert!(whole.finished, "{}", algo.name());
        let stopped = train::train(config, &options(&out, Some(2))).unwrap();
        assert!(!stopped.finished && stopped.epochs == 2, "{}", algo.name());
        let resumed = train::resume(&stopped.run_dir, |_| Ok(()), &options(&out, None)).unwrap();
        assert!(resumed.finished && resumed.epochs == 5, "{}", algo.name());
        for file in ["policy.blob", "checkpoint.bin", train::EVAL_FILE] {
            assert_eq!(
                fs::read(stopped.run_dir.join(file)).unwrap(),
                fs::read(whole.run_dir.join(file)).unwrap(),
                "{}: {file}",
                algo.name()
            );
        }
        // The metrics columns are the objective's own: P3O has no multiplier, so no λ column.
        let Some(lambda) = lambda_column(&whole.run_dir) else {
            assert_eq!(algo, Algo::P3o, "{} has no lambda column", algo.name());
            continue;
        };
        assert!(
            lambda.iter().all(|l| l.is_finite() && *l >= 0.0),
            "{lambda:?}"
        );
        // The limit is violated throughout, so every multiplier is positive.
        assert!(
            lambda.iter().all(|&l| l > 0.0),
            "{}: λ {lambda:?}",
            algo.name()
        );
    }
}

/// Every `--algo` builds the objective of its name (the name also tags its checkpoint state).
#[test]
fn each_algo_builds_its_objective() {
    for algo in Algo::ALL {
        let objective = train::make_objective::<1>(&bandit_config(algo)).unwrap();
        assert_eq!(objective.name(), algo.name());
    }
}

/// `appo algos` lists every baseline; `--algo <name>` parses for each.
#[test]
fn command_line_lists_and_accepts_each_baseline() {
    let appo = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_appo"))
            .args(args)
            .output()
            .expect("the appo binary runs")
    };
    let listing = String::from_utf8(appo(&["algos"]).stdout).unwrap();
    for algo in BASELINES {
        assert!(
            listing.lines().any(|l| l.starts_with(algo.name())),
            "{listing}"
        );
        let out = appo(&["train", "--algo", algo.name(), "--help"]);
        assert!(out.status.success(), "{}", algo.name());
    }
    let out = appo(&["train", "--algo", "cppo_pid", "--help"]);
    assert!(!out.status.success());
}
