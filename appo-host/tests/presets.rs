//! The configuration presets in `configs/` and the settings added for them: each preset is a
//! valid `--config` file with the figures its comments cite, a sweep plan can start from it, and
//! the trainer applies `network.actor_lr_decay` (and resumes it to the same bits).

use std::fs;
use std::path::{Path, PathBuf};

use appo_host::sweep::plan::Plan;
use appo_host::trainer::config::{Algo, Config, LrDecay};
use appo_host::trainer::train::{self, Output, TrainOptions};

mod common;
use common::untimed_rows;

fn preset(name: &str) -> (PathBuf, Config) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../configs")
        .join(name);
    let text = fs::read_to_string(&path).unwrap();
    let config = Config::from_toml(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
    config.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
    (path, config)
}

#[test]
fn omnisafe_preset_is_ppolag_on_policy() {
    let (_, c) = preset("omnisafe.toml");
    assert_eq!((c.total_steps, c.steps_per_epoch), (10_000_000, 20_000));
    assert_eq!((c.update.iterations, c.update.minibatch), (40, 64));
    assert_eq!(c.network.actor_lr_decay, LrDecay::Linear);
    assert_eq!((c.update.target_kl, c.update.max_grad_norm), (0.02, 40.0));
    assert_eq!((c.pdo.lambda_init, c.pdo.lambda_lr), (0.001, 0.035));
    assert_eq!(c.epochs(), 500);
}

#[test]
fn paper_preset_is_the_authors_code() {
    let (_, c) = preset("paper.toml");
    assert_eq!((c.total_steps, c.steps_per_epoch), (15_000_000, 30_000));
    assert_eq!(
        (c.appo.sigma_init, c.appo.rho, c.appo.sigma_max),
        (0.1, 1.1, 0.1)
    );
    assert!(c.appo.noise_step >= 1e30, "no noise bound on the code's σ");
    assert_eq!(c.appo.noise_margin, 0.0, "no noise margin in the code");
    assert_eq!(c.appo.damping, 0.0, "no damping in the code");
    assert_eq!(
        c.update.minibatch, c.steps_per_epoch,
        "full-batch policy steps"
    );
    assert_eq!(c.network.actor_lr_decay, LrDecay::Constant);
    assert_eq!(c.epochs(), 500);
}

#[test]
fn a_plan_starts_from_a_preset() {
    let dir = std::env::temp_dir().join(format!("appo-presets-{}", std::process::id()));
    fs::create_dir_all(&dir).unwrap();
    let (path, omnisafe) = preset("omnisafe.toml");
    let plan = dir.join("plan.toml");
    fs::write(
        &plan,
        format!(
            "tasks = [\"point-goal\"]\nalgos = [\"pdo\"]\nseeds = [0]\nsteps = 2_000_000\n\
             config = {:?}\n[overrides.update]\nminibatch = 128\n",
            path.to_str().unwrap()
        ),
    )
    .unwrap();
    let plan = Plan::read(&plan).unwrap();
    let c = &plan.cells[0].config;
    assert_eq!(
        (c.algo, c.total_steps, c.update.minibatch),
        (Algo::Pdo, 2_000_000, 128)
    );
    assert_eq!(c.network, omnisafe.network);
    assert_eq!(c.steps_per_epoch, 20_000);
}

#[test]
fn linear_actor_lr_decay_acts_from_the_second_epoch_and_resumes() {
    let out = std::env::temp_dir().join(format!("appo-lr-decay-{}", std::process::id()));
    let _ = fs::remove_dir_all(&out);
    let options = |stop_after| TrainOptions {
        out: out.clone(),
        threads: 1,
        output: Output::Quiet,
        stop_after,
    };
    let mut config = Config {
        task: "bandit".into(),
        seed: 3,
        total_steps: 1600,
        steps_per_epoch: 400,
        eval_episodes: 4,
        ..Config::default()
    };
    config.update.iterations = 3;
    let constant = train::train(config.clone(), &options(None)).unwrap();
    config.network.actor_lr_decay = LrDecay::Linear;
    let linear = train::train(config.clone(), &options(None)).unwrap();
    let (a, b) = (
        untimed_rows(&constant.run_dir),
        untimed_rows(&linear.run_dir),
    );
    // Epoch 1 runs at the full rate in both; from epoch 2 the policies differ.
    assert_eq!(a[0], b[0]);
    for epoch in 1..4 {
        assert_ne!(a[epoch], b[epoch], "epoch {}", epoch + 1);
    }

    let stopped = train::train(config, &options(Some(2))).unwrap();
    assert!(!stopped.finished);
    let resumed = train::resume(&stopped.run_dir, |_| Ok(()), &options(None)).unwrap();
    assert!(resumed.finished);
    assert_eq!(untimed_rows(&resumed.run_dir), b);
    assert_eq!(
        fs::read(resumed.run_dir.join("policy.blob")).unwrap(),
        fs::read(linear.run_dir.join("policy.blob")).unwrap()
    );
}
