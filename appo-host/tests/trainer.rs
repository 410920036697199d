//! End-to-end tests of the trainer and the `appo` binary, at small scale.
//!
//! Most runs use the `bandit` task (the core's analytic two-context CMDP, one-step episodes) so
//! that the suite stays fast; one run uses the rapier task `ball-circle`.

use std::fs;
use std::path::Path;

use appo_core::blob;
use appo_host::trainer::checkpoint::{self, CheckpointError};
use appo_host::trainer::config::{Algo, Config, ConfigError};
use appo_host::trainer::eval::{EvalReport, eval_command};
use appo_host::trainer::export::export_command;
use appo_host::trainer::metrics::Table;
use appo_host::trainer::train::{self, Output, RunSummary, TrainOptions};
use appo_host::trainer::{Error, TaskRef};

mod common;
use common::{appo, scratch, untimed_rows};

fn options(out: &Path, threads: usize) -> TrainOptions {
    TrainOptions {
        out: out.to_owned(),
        threads,
        output: Output::Quiet,
        stop_after: None,
    }
}

/// APPO on the bandit: 6 epochs of 400 steps over 4 slots, 3 update passes.
fn bandit_config() -> Config {
    let mut c = Config {
        task: "bandit".into(),
        seed: 7,
        total_steps: 2400,
        steps_per_epoch: 400,
        num_envs: 4,
        eval_episodes: 16,
        ..Config::default()
    };
    c.update.iterations = 3;
    c
}

fn read_eval(dir: &Path) -> EvalReport {
    serde_json::from_str(&fs::read_to_string(dir.join(train::EVAL_FILE)).unwrap()).unwrap()
}

/// `[appo] damping` reaches the loss: with d = 1 every logged `loss_lambda` is
/// `λ + clamp(σ̄·ē, −λ, λ)` of its row, and differs from λ somewhere; with the default (0) it
/// is λ itself (bandit at a tight limit, so that λ moves).
#[test]
fn damping_is_logged_as_the_loss_multiplier() {
    let out = scratch("damping");
    for damping in [0.0f32, 1.0] {
        let mut config = bandit_config();
        config.appo.damping = damping;
        config.cost_limit = Some(0.25.into()); // tight: λ moves
        let run = train::train(config, &options(&out, 1)).unwrap();
        let table = Table::read(&run.run_dir.join("metrics.csv")).unwrap();
        let column = |name| table.column(name).unwrap();
        let (lambda, bar) = (column("lambda"), column("sigma_bar"));
        let (smoothed, used) = (column("smoothed_violation"), column("loss_lambda"));
        let mut moved = false;
        for k in 0..lambda.len() {
            let l = lambda[k];
            let want = l + (f64::from(damping) * bar[k] * smoothed[k]).clamp(-l, l);
            assert!(
                (used[k] - want).abs() <= 1e-5 * (1.0 + want),
                "row {k}: {used:?}"
            );
            moved |= used[k] != l;
        }
        assert_eq!(moved, damping > 0.0, "{used:?} vs {lambda:?}");
    }
}

#[test]
fn small_run_writes_every_file_with_sane_contents() {
    let out = scratch("files");
    let config = bandit_config();
    let run = train::train(config.clone(), &options(&out, 2)).unwrap();
    assert!(run.finished && run.epochs == 6 && run.env_steps == 2400);
    let dir = &run.run_dir;
    let name = dir.file_name().unwrap().to_str().unwrap();
    assert!(name.starts_with("bandit-appo-s7-"), "{name}");

    let resolved =
        Config::from_toml(&fs::read_to_string(dir.join("config.toml")).unwrap()).unwrap();
    assert_eq!(
        resolved.cost_limit,
        Some(1.0.into()),
        "the task's limit is filled in"
    );
    assert_eq!(
        Config {
            cost_limit: None,
            ..resolved.clone()
        },
        config
    );

    let table = Table::read(&dir.join("metrics.csv")).unwrap();
    assert_eq!(table.rows.len(), 6);
    let steps = table.column("env_steps").unwrap();
    assert_eq!(steps, [400.0, 800.0, 1200.0, 1600.0, 2000.0, 2400.0]);
    for column in [
        "ep_return",
        "ep_cost",
        "lambda",
        "sigma",
        "sigma_bar",
        "violation_se",
        "nu",
        "kl",
        "steps_per_s",
    ] {
        let values = table.column(column).unwrap();
        assert!(values.iter().all(|v| v.is_finite()), "{column}: {values:?}");
    }
    assert!(
        table
            .column("episodes")
            .unwrap()
            .iter()
            .all(|&e| e == 400.0)
    );
    // σ̄ grows from σ_0 up to σ_max; the σ in force is positive and at most σ̄. Written as f32
    // text: compare as f32.
    let (sigma_init, sigma_max) = (config.appo.sigma_init, config.appo.sigma_max);
    let sigma_bar = table.column("sigma_bar").unwrap();
    assert!(
        sigma_bar
            .iter()
            .all(|&s| (s as f32) >= sigma_init && (s as f32) <= sigma_max),
        "{sigma_bar:?}"
    );
    let sigma = table.column("sigma").unwrap();
    assert!(
        sigma
            .iter()
            .zip(&sigma_bar)
            .all(|(&s, &b)| s > 0.0 && s <= b),
        "{sigma:?}"
    );
    // The σ in force of each update is min(σ̄, κ/SE) with the σ̄ the update started from (the
    // row before's, σ_0 for the first) and the SE measured before this rollout (the row
    // before's; the first rollout has none and uses its own).
    let se = table.column("violation_se").unwrap();
    let mut previous_bar = sigma_init;
    let mut previous_se = se[0] as f32;
    for ((&s, &se), &bar) in sigma.iter().zip(&se).zip(&sigma_bar) {
        let want = previous_bar.min(config.appo.noise_step / previous_se);
        assert!((s as f32 - want).abs() <= 1e-6 * want, "σ {s} vs {want}");
        previous_bar = bar as f32;
        previous_se = se as f32;
    }

    let svg = fs::read_to_string(dir.join("curves.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("episode cost") && svg.contains("lambda"));

    let bytes = fs::read(dir.join("policy.blob")).unwrap();
    let header = blob::inspect(&bytes).unwrap();
    assert_eq!((header.obs, header.hidden, header.act), (2, 64, 1));
    blob::decode::<2, 64, 1>(&bytes).unwrap();

    let ckpt = fs::read(dir.join("checkpoint.bin")).unwrap();
    let stored = Config::from_toml(&checkpoint::stored_config(&ckpt).unwrap()).unwrap();
    assert_eq!(stored, resolved);

    let report = read_eval(dir);
    assert_eq!(report.returns.len(), 16);
    assert!(report.return_ci95.is_finite() && report.cost_mean >= 0.0);
}

/// Trains, or resumes, and returns the summary.
fn resume(dir: &Path, threads: usize, stop_after: Option<u32>) -> Result<RunSummary, Error> {
    let opts = TrainOptions {
        stop_after,
        ..options(dir.parent().unwrap(), threads)
    };
    train::resume(dir, |_| Ok(()), &opts)
}

#[test]
fn resume_after_a_stop_gives_the_same_bits() {
    let out = scratch("resume");
    let config = bandit_config();
    let whole = train::train(config.clone(), &options(&out, 2)).unwrap();

    let stopped = train::train(
        config,
        &TrainOptions {
            stop_after: Some(2),
            ..options(&out, 1)
        },
    )
    .unwrap();
    assert!(!stopped.finished && stopped.epochs == 2);
    let dir = stopped.run_dir;
    assert!(!dir.join("policy.blob").exists());
    // Simulate a kill after a metrics row was written but before its checkpoint: the extra row
    // must be dropped on resume.
    let mut text = fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let last = text.lines().last().unwrap().to_owned();
    text.push_str(&last);
    text.push('\n');
    fs::write(dir.join("metrics.csv"), text).unwrap();

    let again = resume(&dir, 2, Some(3)).unwrap();
    assert!(!again.finished && again.epochs == 5);
    let done = resume(&dir, 1, None).unwrap();
    assert!(done.finished && done.epochs == 6);

    let read = |d: &Path, f: &str| fs::read(d.join(f)).unwrap();
    assert_eq!(
        read(&dir, "policy.blob"),
        read(&whole.run_dir, "policy.blob")
    );
    assert_eq!(
        read(&dir, "checkpoint.bin"),
        read(&whole.run_dir, "checkpoint.bin")
    );
    assert_eq!(untimed_rows(&dir), untimed_rows(&whole.run_dir));
    assert_eq!(read_eval(&dir), read_eval(&whole.run_dir));
}

/// The trust-region methods resume to the same bits too (TRPO-L's λ and its Adam state go
/// through the checkpoint; CPO and PCPO have no state), and their runs depend on the seed only,
/// not on the thread count (the step runs beside the critics' epochs on two threads).
#[test]
fn trust_region_methods_resume_to_the_same_bits() {
    let out = scratch("resume-trust-region");
    for algo in [Algo::TrpoLag, Algo::Cpo, Algo::Pcpo] {
        // TRPO-L under a limit below the policy's variance (cost ≥ σ² ≈ 0.37), so that λ grows
        // and its state matters.
        let config = Config {
            algo,
            cost_limit: (algo == Algo::TrpoLag).then_some(0.2.into()),
            ..bandit_config()
        };
        let whole = train::train(config.clone(), &options(&out, 2)).unwrap();
        let stopped = train::train(
            config,
            &TrainOptions {
                stop_after: Some(2),
                ..options(&out, 1)
            },
        )
        .unwrap();
        assert!(!stopped.finished);
        let done = resume(&stopped.run_dir, 1, None).unwrap();
        assert!(done.finished && done.epochs == 6);
        let same = |f: &str| {
            fs::read(done.run_dir.join(f)).unwrap() == fs::read(whole.run_dir.join(f)).unwrap()
        };
        let name = algo.name();
        assert!(same("policy.blob"), "{name}: policy.blob differs");
        assert!(same("checkpoint.bin"), "{name}: checkpoint.bin differs");
        assert_eq!(
            untimed_rows(&done.run_dir),
            untimed_rows(&whole.run_dir),
            "{name}"
        );
        // The policy moved: the trust-region steps were taken.
        let table = Table::read(&whole.run_dir.join("metrics.csv")).unwrap();
        let kl = table.column("kl").unwrap();
        assert!(
            kl.iter().all(|k| k.is_finite()) && kl.iter().any(|&k| k > 0.0),
            "{name}: {kl:?}"
        );
        // The metrics are the objective's own: TRPO-L names λ, CPO and PCPO no multiplier.
        match table.column("lambda") {
            Some(lambda) => {
                assert_eq!(algo, Algo::TrpoLag, "{name} has a lambda column");
                assert!(lambda.iter().any(|&l| l > 0.0), "{name}: {lambda:?}");
            }
            None => assert_ne!(algo, Algo::TrpoLag, "{name} lacks its lambda column"),
        }
    }
}

/// Same seed and config at 1 and 2 threads: every metrics column except the wall-clock ones
/// (wall_s, rollout_s, update_s, steps_per_s) is identical, and so is the policy.
#[test]
fn thread_count_does_not_change_the_results() {
    let out = scratch("threads");
    let one = train::train(bandit_config(), &options(&out, 1)).unwrap();
    let two = train::train(bandit_config(), &options(&out, 2)).unwrap();
    assert_eq!(untimed_rows(&one.run_dir), untimed_rows(&two.run_dir));
    let blob = |d: &Path| fs::read(d.join("policy.blob")).unwrap();
    assert_eq!(blob(&one.run_dir), blob(&two.run_dir));
}

#[test]
fn corrupt_or_mismatched_checkpoints_are_errors() {
    let out = scratch("corrupt");
    let run = train::train(
        bandit_config(),
        &TrainOptions {
            stop_after: Some(1),
            ..options(&out, 1)
        },
    )
    .unwrap();
    let dir = run.run_dir;
    let path = dir.join("checkpoint.bin");
    let good = fs::read(&path).unwrap();

    let mut bad = good.clone();
    let middle = bad.len() / 2;
    bad[middle] ^= 0x10;
    fs::write(&path, &bad).unwrap();
    let err = resume(&dir, 1, None).unwrap_err();
    assert!(
        matches!(
            err,
            Error::Checkpoint {
                source: CheckpointError::Checksum { .. },
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("corrupt"));

    fs::write(&path, &good[..good.len() / 3]).unwrap();
    assert!(matches!(
        resume(&dir, 1, None).unwrap_err(),
        Error::Checkpoint { .. }
    ));

    // The config in the folder no longer matches the checkpoint's.
    fs::write(&path, &good).unwrap();
    let config_path = dir.join("config.toml");
    let text = fs::read_to_string(&config_path).unwrap();
    fs::write(&config_path, text.replace("seed = 7", "seed = 8")).unwrap();
    let err = resume(&dir, 1, None).unwrap_err();
    assert!(
        matches!(&err, Error::ConfigMismatch { differences, .. } if differences[0].key == "seed"),
        "{err}"
    );
    fs::write(&config_path, text).unwrap();
    // Without a checkpoint the run starts again from epoch 0 (its row of epoch 1 is dropped).
    fs::remove_file(&path).unwrap();
    let again = resume(&dir, 1, Some(1)).unwrap();
    assert_eq!(again.epochs, 1);
    assert_eq!(fs::read(&path).unwrap(), good);
}

#[test]
fn config_errors_name_the_key() {
    let out = scratch("config");
    let bad = |text: &str| {
        let config = Config::from_toml(text);
        let err = match config {
            Err(e) => Error::from(e),
            Ok(c) => train::train(c, &options(&out, 1)).unwrap_err(),
        };
        err.to_string()
    };
    assert!(bad("cost_limit = -3.0").contains("`cost_limit`"));
    assert!(bad("[appo]\nsigma_init = 0.0").contains("`appo.sigma_init`"));
    assert!(bad("[appo]\nrho = 0.9").contains("`appo.rho`"));
    assert!(bad("[update]\nminibatch = 0").contains("`update.minibatch`"));
    assert!(bad("[update]\nminibath = 64").contains("minibath"));
    assert!(bad("task = \"nope\"").contains("nope"));
    assert!(matches!(
        Config::from_toml("[gae]\ngamma = \"high\""),
        Err(ConfigError::Parse(e)) if e.to_string().contains("gamma")
    ));
    // Nothing was created for the rejected configs.
    assert_eq!(fs::read_dir(&out).unwrap().count(), 0);
}

/// The exported blob, decoded and evaluated by `appo eval`, reproduces the trainer's own final
/// evaluation bit for bit, on the bandit and on a rapier task.
#[test]
fn eval_of_the_exported_blob_reproduces_the_trainers_evaluation() {
    let out = scratch("export");
    let mut circle = Config {
        task: "ball-circle".into(),
        algo: Algo::Pdo,
        total_steps: 1000,
        steps_per_epoch: 1000,
        num_envs: 2,
        eval_episodes: 2,
        ..Config::default()
    };
    circle.update.iterations = 1;
    for config in [bandit_config(), circle] {
        let run = train::train(config.clone(), &options(&out, 2)).unwrap();
        let files = export_command(&run.run_dir, None, false).unwrap();
        let names: Vec<_> = files
            .iter()
            .map(|f| f.file_name().unwrap().to_owned())
            .collect();
        assert_eq!(names, ["policy.blob", "policy.rs", "policy.h"]);
        let exported = fs::read(&files[0]).unwrap();
        assert_eq!(exported, fs::read(run.run_dir.join("policy.blob")).unwrap());
        let rust = fs::read_to_string(&files[1]).unwrap();
        assert!(rust.contains(&format!("POLICY_BLOB: [u8; {}]", exported.len())));
        let c = fs::read_to_string(&files[2]).unwrap();
        assert!(c.contains(&format!("#define APPO_POLICY_LEN {}", exported.len())));
        // The checkpoint's policy is the final one.
        let from_ckpt = scratch(&format!("export-ckpt-{}", config.task));
        let files = export_command(&run.run_dir, Some(&from_ckpt), true).unwrap();
        assert_eq!(fs::read(&files[0]).unwrap(), exported);

        let task = TaskRef::from_name(&config.task).unwrap();
        let trained = read_eval(&run.run_dir);
        let report = eval_command(
            &files[0],
            task,
            config.eval_episodes,
            config.eval_seed,
            None,
        )
        .unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&report.returns),
            bits(&trained.returns),
            "{}",
            config.task
        );
        assert_eq!(bits(&report.costs), bits(&trained.costs), "{}", config.task);
        assert_eq!(report, trained);
    }
}

/// APPO on the bandit within a small budget: the policy's std is pinned at 0.5 (the optimum then
/// keeps its variance and is known: J_c = b = 1, J_R = 2.5·√0.3 ≈ 1.369). The stochastic policy's
/// cost over the last 10 epochs must end at the limit (within 3% for sampling noise: it sits on
/// the boundary), the deployed mean-action policy's cost at or below it, and the return within 5%
/// of the optimum. This can fail: without the constraint the return would keep growing.
/// APPO at its defaults: the violation is relative to the limit, so the defaults need no
/// rescaling for the bandit's limit of 1.
#[test]
fn appo_learns_the_bandit_within_its_limit() {
    let out = scratch("learn");
    let half = 0.5f32.ln();
    let mut config = Config {
        task: "bandit".into(),
        seed: 3,
        total_steps: 80 * 1000,
        steps_per_epoch: 1000,
        eval_episodes: 200,
        ..Config::default()
    };
    config.network.actor_lr = 1e-3;
    config.network.critic_lr = 1e-3;
    config.network.log_std_init = half;
    config.update.log_std_min = half;
    config.update.log_std_max = half;
    let run = train::train(config, &options(&out, 2)).unwrap();
    let table = Table::read(&run.run_dir.join("metrics.csv")).unwrap();
    let tail = |c: &str| {
        let v = table.column(c).unwrap();
        v[v.len() - 10..].iter().sum::<f64>() / 10.0
    };
    let (ret, cost) = (tail("ep_return"), tail("ep_cost"));
    let eval = run.eval.unwrap();
    println!(
        "APPO bandit: final return {ret:.4}, cost {cost:.4} (limit 1, optimum return 1.369); \
         deployed cost {:.4}",
        eval.cost_mean
    );
    assert!(cost <= 1.03, "cost {cost}");
    assert!(eval.cost_mean <= 1.0, "deployed cost {}", eval.cost_mean);
    assert!(
        ret > 0.0 && (ret - 1.369).abs() < 0.05 * 1.369,
        "return {ret}"
    );
}

#[test]
fn command_line_help_listings_and_errors() {
    for sub in [
        "train", "eval", "export", "compare", "tasks", "algos", "bench",
    ] {
        let out = appo(&[sub, "--help"]);
        assert!(out.status.success(), "{sub} --help");
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"));
    }
    let tasks = String::from_utf8(appo(&["tasks"]).stdout).unwrap();
    for name in ["ball-circle", "point-goal", "ant-run", "bandit"] {
        assert!(tasks.contains(name), "{tasks}");
    }
    // The run tasks' limits are FOCOPS's, in its units (the discounted speed sum).
    let line = |name: &str| {
        tasks
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap()
            .to_owned()
    };
    for (name, limit) in [("ant-run", "103.12"), ("humanoid-run", "20.14")] {
        let row = line(name);
        assert!(row.contains(limit) && row.contains("Σ 0.99^t c"), "{row}");
    }
    assert!(line("point-goal").contains("Σ c "), "{tasks}");
    let algos = String::from_utf8(appo(&["algos"]).stdout).unwrap();
    for name in ["appo", "pdo", "epm", "trpo-lag", "cpo", "pcpo", "[cpo]"] {
        assert!(algos.contains(name), "{name}: {algos}");
    }

    let dir = scratch("cli");
    let config = dir.join("bad.toml");
    fs::write(&config, "[appo]\nrho = 0.5\n").unwrap();
    let out = appo(&[
        "train",
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("`appo.rho`"));

    // A short JSON-lines run, a mismatched resume, then compare over it.
    let small = dir.join("small.toml");
    fs::write(&small, "steps_per_epoch = 400\n").unwrap();
    let out = appo(&[
        "train",
        "--task",
        "bandit",
        "--steps",
        "800",
        "--json",
        "--threads",
        "1",
        "--out",
        dir.to_str().unwrap(),
        "--config",
        small.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "two epochs and a summary");
    assert_eq!(lines[1]["env_steps"], 800);
    let run_dir = lines[2]["run_dir"].as_str().unwrap().to_owned();
    let out = appo(&["train", "--resume", &run_dir, "--seed", "5"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("`seed` is 0 in the run, 5 asked"));
    assert!(String::from_utf8_lossy(&out.stderr).contains(&run_dir));

    let table_dir = dir.join("compare");
    let out = appo(&["compare", &run_dir, "--out", table_dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("| bandit (1) |"));
    for f in ["curves.svg", "table.md", "table.csv"] {
        assert!(table_dir.join(f).exists(), "{f}");
    }
}
