//! Bad input and faults as a new user and an adversary would try them (issue 14): each test is
//! one of the defects and fails on the code before its fix.

use std::fs;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::thread;
use std::time::Duration;

use appo_core::agent::{Agent, AgentConfig};
use appo_core::blob::Deployed;
use appo_core::crc::crc32;
use appo_core::env::ActionBounds;
use appo_core::normalize::Normalizer;
use appo_host::trainer::compare::{self, Run};
use appo_host::trainer::config::Config;
use appo_host::trainer::eval::eval_command;
use appo_host::trainer::export::export_command;
use appo_host::trainer::metrics;
use appo_host::trainer::plot::{self, Panel, Series};
use appo_host::trainer::train::{self, Output, RunSummary, TrainOptions};
use appo_host::trainer::{Error, TaskRef};

mod common;
use common::{appo, scratch, stderr, untimed_rows};

fn options(out: &Path, stop_after: Option<u32>) -> TrainOptions {
    TrainOptions {
        out: out.to_owned(),
        threads: 1,
        output: Output::Quiet,
        stop_after,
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

fn resume(dir: &Path, stop_after: Option<u32>) -> Result<RunSummary, Error> {
    train::resume(dir, |_| Ok(()), &options(dir.parent().unwrap(), stop_after))
}

/// A long bandit run of the binary in `out`, killed when dropped.
struct LongRun {
    child: Child,
    run_dir: PathBuf,
}

impl LongRun {
    /// Starts it and waits for its first epoch's JSON line (so it is training, its Ctrl-C handler
    /// installed and its folder made).
    fn start(out: &Path) -> LongRun {
        Self::start_with(out, "steps_per_epoch = 400\n")
    }

    /// [`LongRun::start`] with the configuration file `config`.
    fn start_with(out: &Path, config: &str) -> LongRun {
        let small = out.join("small.toml");
        fs::write(&small, config).unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_appo"))
            .args([
                "train",
                "--task",
                "bandit",
                "--steps",
                "400000000",
                "--json",
            ])
            .args(["--threads", "1", "--out"])
            .arg(out.join("runs"))
            .arg("--config")
            .arg(&small)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.as_mut().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert!(line.contains("\"epoch\":1"), "{line}");
        let run_dir = fs::read_dir(out.join("runs"))
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        LongRun { child, run_dir }
    }

    fn interrupt(&self) {
        let status = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
    }

    /// Sends SIGINT and waits until the run says on stderr that it took it in (two SIGINTs sent
    /// back to back can reach the process as one: the kernel does not queue them).
    fn interrupt_and_wait_for_notice(&mut self) {
        self.interrupt();
        let stderr = self.child.stderr.take().unwrap();
        let (tx, rx) = mpsc::channel();
        thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                if line == train::FIRST_INTERRUPT_NOTICE {
                    let _ = tx.send(line);
                }
            }
        });
        rx.recv_timeout(Duration::from_secs(120))
            .expect("no notice of the first Ctrl-C on stderr");
    }
}

impl Drop for LongRun {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Defect 1: a step budget of more than 2³² epochs is refused, not trained for 0 epochs.
#[test]
fn a_step_budget_beyond_the_epoch_counter_is_refused() {
    let out = scratch("huge-steps");
    let config = Config {
        total_steps: 42_949_672_960_000,
        ..bandit_config()
    };
    let err = train::train(config, &options(&out, None)).unwrap_err();
    assert!(err.to_string().contains("total_steps"), "{err}");
}

/// Defect 2: a second process on a run folder gets an error naming the first.
#[test]
fn a_run_folder_in_use_is_refused_naming_its_holder() {
    let out = scratch("lock");
    let first = LongRun::start(&out);
    let second = appo(&[
        "train",
        "--resume",
        first.run_dir.to_str().unwrap(),
        "--stop-after",
        "1",
        "--quiet",
    ]);
    assert!(!second.status.success());
    let message = stderr(&second);
    assert!(
        message.contains(&format!("pid {}", first.child.id())),
        "{message}"
    );
}

/// Defect 2: rows are kept by epoch number: a metrics file with every epoch written twice (two
/// processes before the lock) resumes to one row per epoch, the same as an uninterrupted run's.
#[test]
fn resume_keeps_one_row_per_epoch_by_its_number() {
    let out = scratch("dup-rows");
    let whole = train::train(bandit_config(), &options(&out, None)).unwrap();
    let stopped = train::train(bandit_config(), &options(&out, Some(2))).unwrap();
    let path = stopped.run_dir.join(metrics::FILE_NAME);
    let text = fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let mut doubled = format!("{}\n", lines.next().unwrap());
    for line in lines {
        doubled.push_str(&format!("{line}\n{line}\n"));
    }
    fs::write(&path, doubled).unwrap();
    resume(&stopped.run_dir, Some(1)).unwrap();
    let rows = untimed_rows(&stopped.run_dir);
    assert_eq!(rows, untimed_rows(&whole.run_dir)[..3]);
}

/// Checks that the exported `policy.rs` compiles under `include!` and `policy.h` compiles with
/// warnings as errors.
fn assert_exported_code_compiles(export: &Path) {
    let wrapper = export.join("wrapper.rs");
    let include = export.join("policy.rs");
    fs::write(
        &wrapper,
        format!(
            "mod policy {{\n    include!({include:?});\n}}\n\
             pub use policy::{{ACT, HIDDEN, OBS, POLICY_BLOB}};\n"
        ),
    )
    .unwrap();
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| "rustc".into());
    let rust = Command::new(rustc)
        .args([
            "--edition",
            "2024",
            "--crate-type",
            "lib",
            "--emit",
            "metadata",
        ])
        .args(["-D", "warnings", "--crate-name", "wrapper", "--out-dir"])
        .arg(export)
        .arg(&wrapper)
        .output()
        .unwrap();
    assert!(rust.status.success(), "policy.rs: {}", stderr(&rust));

    let c_file = export.join("wrapper.c");
    fs::write(
        &c_file,
        "#include \"policy.h\"\nint main(void) { return appo_policy_blob[0] - 0x41; }\n",
    )
    .unwrap();
    let c = Command::new("cc")
        .args(["-fsyntax-only", "-Wall", "-Wextra", "-Werror", "-x", "c"])
        .arg(&c_file)
        .output()
        .unwrap();
    assert!(c.status.success(), "policy.h: {}", stderr(&c));
}

/// Defects 3 and 14: the generated files compile (the Rust module under `include!`, the C
/// header with warnings as errors), also when the run folder's path holds `*/` and newlines
/// around code: nothing of the path can become code.
#[test]
fn exported_code_compiles_and_cannot_be_injected() {
    let out = scratch("inject");
    let run = train::train(bandit_config(), &options(&out, None)).unwrap();
    let plain = out.join("export-plain");
    export_command(&run.run_dir, Some(&plain), false).unwrap();
    assert_exported_code_compiles(&plain);

    let hostile = out
        .join("x*")
        .join("\n#error injected\ncompile_error!(\"injected\");\n/* ");
    fs::create_dir_all(hostile.parent().unwrap()).unwrap();
    fs::rename(&run.run_dir, &hostile).unwrap();
    let export = out.join("export-hostile");
    export_command(&hostile, Some(&export), false).unwrap();
    assert_exported_code_compiles(&export);
}

/// A bandit-sized blob with one weight set to NaN and the checksum recomputed.
fn nan_blob(good: &[u8]) -> Vec<u8> {
    let mut bad = good.to_vec();
    // The payload starts at byte 20: mean [2], std [2], clip, low [1], high [1], then W1.
    let w1 = 20 + 4 * 7;
    bad[w1..w1 + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let body = bad.len() - 4;
    let crc = crc32(&bad[..body]);
    bad[body..].copy_from_slice(&crc.to_le_bytes());
    bad
}

/// A valid blob of another task's sizes (observation 4 instead of the bandit's 2).
fn foreign_blob() -> Vec<u8> {
    let policy = Deployed::<4, 64, 1> {
        normalizer: Normalizer::identity(),
        policy: Agent::<4, 64, 1, 1>::new(&AgentConfig::default(), 1).policy,
        bounds: ActionBounds {
            low: [-1.0],
            high: [1.0],
        },
    };
    let mut bytes = vec![0; Deployed::<4, 64, 1>::LEN];
    policy.encode(&mut bytes).unwrap();
    bytes
}

/// Defect 4: export refuses what eval refuses: a CRC-valid blob with a NaN weight, another
/// task's blob, and (with --checkpoint) a config.toml edited after the run.
#[test]
fn export_validates_what_eval_validates() {
    let out = scratch("export-validates");
    let run = train::train(bandit_config(), &options(&out, None)).unwrap();
    let dir = &run.run_dir;
    let blob_path = dir.join(train::BLOB_FILE);
    let good = fs::read(&blob_path).unwrap();
    let task = TaskRef::from_name("bandit").unwrap();

    fs::write(&blob_path, nan_blob(&good)).unwrap();
    assert!(eval_command(dir, task, 2, 0, None).is_err());
    assert!(export_command(dir, Some(&out.join("e1")), false).is_err());

    fs::write(&blob_path, foreign_blob()).unwrap();
    assert!(eval_command(dir, task, 2, 0, None).is_err());
    assert!(export_command(dir, Some(&out.join("e2")), false).is_err());

    fs::write(&blob_path, &good).unwrap();
    let config_path = dir.join(train::CONFIG_FILE);
    let text = fs::read_to_string(&config_path).unwrap();
    fs::write(&config_path, text.replace("seed = 7", "seed = 8")).unwrap();
    assert!(resume(dir, Some(1)).is_err());
    assert!(export_command(dir, Some(&out.join("e3")), true).is_err());
}

/// Defect 5: an epoch that cannot fit in memory is refused before anything is allocated or
/// created, with an error naming the key (not an abort on a failed allocation).
#[test]
fn an_epoch_larger_than_memory_is_refused_before_any_folder_is_made() {
    let out = scratch("huge-epoch");
    let config = out.join("big.toml");
    fs::write(
        &config,
        "task = \"bandit\"\nsteps_per_epoch = 4000000000\ntotal_steps = 4000000000\n",
    )
    .unwrap();
    let runs = out.join("runs");
    let result = appo(&[
        "train",
        "--config",
        config.to_str().unwrap(),
        "--out",
        runs.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(result.status.code(), Some(1), "{}", stderr(&result));
    assert!(
        stderr(&result).contains("`steps_per_epoch`"),
        "{}",
        stderr(&result)
    );
    assert!(!runs.exists() || fs::read_dir(&runs).unwrap().count() == 0);
}

/// Defect 6: a metrics file whose row of a checkpointed epoch is cut is refused on resume,
/// before any training (the checkpoint is left as it was).
#[test]
fn a_cut_metrics_row_of_a_checkpointed_epoch_is_refused_before_training() {
    let out = scratch("cut-row");
    let run = train::train(bandit_config(), &options(&out, Some(2))).unwrap();
    let path = run.run_dir.join(metrics::FILE_NAME);
    let text = fs::read_to_string(&path).unwrap();
    fs::write(&path, &text[..text.len() - 40]).unwrap();
    let ckpt = run.run_dir.join("checkpoint.bin");
    let before = fs::read(&ckpt).unwrap();
    let err = resume(&run.run_dir, Some(1)).unwrap_err();
    assert!(err.to_string().contains("metrics.csv"), "{err}");
    assert_eq!(fs::read(&ckpt).unwrap(), before);
}

/// Defect 7: a thread count far beyond the machine's cores is refused, naming the flag.
#[test]
fn an_absurd_thread_count_is_refused() {
    let out = scratch("threads");
    let result = appo(&[
        "train",
        "--task",
        "bandit",
        "--steps",
        "400",
        "--threads",
        "10000",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(!result.status.success());
    assert!(stderr(&result).contains("--threads"), "{}", stderr(&result));
}

/// Defect 8: a folder left by a kill before the first checkpoint (config and metrics header
/// only) resumes from the start to the same policy as an uninterrupted run, and a new `appo
/// train` in the same folder reports it.
#[test]
fn a_stub_left_before_the_first_checkpoint_resumes_and_is_reported() {
    let out = scratch("stub");
    let whole = train::train(bandit_config(), &options(&out, None)).unwrap();
    let stub = train::train(bandit_config(), &options(&out, Some(1))).unwrap();
    let dir = &stub.run_dir;
    fs::remove_file(dir.join("checkpoint.bin")).unwrap();
    let _ = fs::remove_file(dir.join("curves.svg"));
    // What a run killed before its first epoch leaves: the header alone.
    let text = fs::read_to_string(dir.join(metrics::FILE_NAME)).unwrap();
    let header = text.lines().next().unwrap().to_owned();
    fs::write(dir.join(metrics::FILE_NAME), header + "\n").unwrap();

    let listed = appo(&[
        "train",
        "--task",
        "bandit",
        "--steps",
        "400",
        "--config",
        &{
            let small = out.join("small.toml");
            fs::write(&small, "steps_per_epoch = 400\n").unwrap();
            small.to_str().unwrap().to_owned()
        },
        "--threads",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(listed.status.success(), "{}", stderr(&listed));
    let name = dir.file_name().unwrap().to_str().unwrap();
    assert!(stderr(&listed).contains(name), "{}", stderr(&listed));

    let done = resume(dir, None).unwrap();
    assert!(done.finished && done.epochs == 6);
    let blob = |d: &Path| fs::read(d.join(train::BLOB_FILE)).unwrap();
    assert_eq!(blob(dir), blob(&whole.run_dir));
    assert_eq!(untimed_rows(dir), untimed_rows(&whole.run_dir));
}

/// Defect 9: `--resume R --config F` applies F over R's configuration: F setting one key to the
/// run's value is no mismatch.
#[test]
fn a_config_file_on_resume_applies_over_the_runs_config() {
    let out = scratch("resume-config");
    let small = out.join("small.toml");
    fs::write(&small, "steps_per_epoch = 400\n").unwrap();
    let first = appo(&[
        "train",
        "--task",
        "bandit",
        "--steps",
        "1200",
        "--config",
        small.to_str().unwrap(),
        "--threads",
        "1",
        "--stop-after",
        "1",
        "--quiet",
        "--out",
        out.join("runs").to_str().unwrap(),
    ]);
    assert!(first.status.success(), "{}", stderr(&first));
    let run_dir = String::from_utf8(first.stdout).unwrap().trim().to_owned();
    let seed = out.join("seed.toml");
    fs::write(&seed, "seed = 0\n").unwrap();
    let again = appo(&[
        "train",
        "--resume",
        &run_dir,
        "--config",
        seed.to_str().unwrap(),
        "--threads",
        "1",
        "--stop-after",
        "1",
        "--quiet",
    ]);
    assert!(again.status.success(), "{}", stderr(&again));
}

/// Defect 10: after Ctrl-C the process stops at the epoch's checkpoint with status 130.
#[test]
fn an_interrupted_run_exits_with_status_130() {
    let out = scratch("sigint");
    let mut run = LongRun::start(&out);
    run.interrupt_and_wait_for_notice();
    let status = run.child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert!(run.run_dir.join("checkpoint.bin").exists());
}

/// Defect 10: a second Ctrl-C ends the process at once, inside the epoch: no row or checkpoint
/// of that epoch is written (an epoch here is 600 000 steps, about a second, while the second
/// signal follows the first one's notice within milliseconds).
#[test]
fn a_second_interrupt_ends_the_process_inside_the_epoch() {
    let out = scratch("sigint-twice");
    let mut run = LongRun::start_with(&out, "steps_per_epoch = 600000\n[update]\niterations = 1\n");
    let checkpoint = fs::read(run.run_dir.join("checkpoint.bin")).unwrap();
    run.interrupt_and_wait_for_notice();
    run.interrupt();
    let status = run.child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert_eq!(untimed_rows(&run.run_dir).len(), 1);
    assert_eq!(
        fs::read(run.run_dir.join("checkpoint.bin")).unwrap(),
        checkpoint
    );
}

/// Defect 10: `--stop-after 0` runs no epoch.
#[test]
fn stop_after_zero_runs_no_epoch() {
    let out = scratch("stop-zero");
    let run = train::train(bandit_config(), &options(&out, Some(0))).unwrap();
    assert!(!run.finished);
    assert_eq!(run.epochs, 0);
    assert_eq!(untimed_rows(&run.run_dir).len(), 0);
}

/// Defect 11: zero evaluation episodes are refused (there is no mean of nothing).
#[test]
fn zero_evaluation_episodes_are_refused() {
    let out = scratch("zero-episodes");
    let config = Config {
        eval_episodes: 0,
        ..bandit_config()
    };
    let err = train::train(config, &options(&out, None)).unwrap_err();
    assert!(err.to_string().contains("eval_episodes"), "{err}");
    let run = train::train(bandit_config(), &options(&out, None)).unwrap();
    let task = TaskRef::from_name("bandit").unwrap();
    assert!(eval_command(&run.run_dir, task, 0, 0, None).is_err());
    let cli = appo(&[
        "eval",
        "--policy",
        run.run_dir.to_str().unwrap(),
        "--episodes",
        "0",
    ]);
    assert!(!cli.status.success());
}

fn synthetic_run(task: &str, limit: f32, cost: f64) -> Run {
    Run {
        dir: PathBuf::from(format!("{task}-{limit}")),
        config: Config {
            task: task.into(),
            cost_limit: Some(limit.into()),
            ..Config::default()
        },
        steps: vec![1.0, 2.0],
        ret: vec![1.0, 2.0],
        cost: vec![cost, cost],
    }
}

/// Defect 12: a folder listed twice is one seed, a group's verdict does not depend on the order
/// of the folders when their limits differ, and table.csv quotes its text fields.
#[test]
fn compare_counts_each_folder_once_judges_by_each_limit_and_quotes_csv() {
    let out = scratch("compare");
    let run = train::train(bandit_config(), &options(&out, None)).unwrap();
    let twice = compare::compare_command(
        &[run.run_dir.clone(), run.run_dir.clone()],
        &out.join("cmp"),
    );
    assert!(twice.is_err() || twice.unwrap().entries[0].seeds == 1);

    let (tight, loose) = (
        synthetic_run("bandit", 1.0, 3.0),
        synthetic_run("bandit", 5.0, 3.0),
    );
    let verdicts = |runs: &[Run]| {
        let mut v: Vec<(u32, bool)> = compare::summarise(runs)
            .entries
            .iter()
            .map(|e| (e.cost_limit as u32, e.satisfies))
            .collect();
        v.sort();
        v
    };
    assert_eq!(
        verdicts(&[tight.clone(), loose.clone()]),
        verdicts(&[loose, tight])
    );

    let csv = compare::summarise(&[synthetic_run("a,b", 1.0, 0.5)]).csv;
    let row = csv.lines().nth(1).unwrap();
    assert!(row.starts_with("\"a,b\","), "{row}");
}

/// Defect 13: a CRC-valid checkpoint with a NaN weight is refused by resume and export.
#[test]
fn a_checkpoint_with_a_nan_weight_is_refused() {
    let out = scratch("nan-ckpt");
    let run = train::train(bandit_config(), &options(&out, Some(1))).unwrap();
    let path = run.run_dir.join("checkpoint.bin");
    let mut bytes = fs::read(&path).unwrap();
    // magic, version, 4 sizes, config length and text, epoch, steps, RNG, the objective's tag and
    // state (each a length and its bytes), obs stats (count, mean [2], m2 [2]), the policy's
    // parameter count: then its first weight.
    let length = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
    let tag = 32 + length(28) + 4 + 8 + 16;
    let state = tag + 4 + length(tag);
    let first = state + 4 + length(state) + 8 + 16 + 16 + 4;
    bytes[first..first + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let body = bytes.len() - 4;
    let crc = crc32(&bytes[..body]);
    bytes[body..].copy_from_slice(&crc.to_le_bytes());
    fs::write(&path, &bytes).unwrap();
    assert!(resume(&run.run_dir, None).is_err());
    assert!(export_command(&run.run_dir, Some(&out.join("e")), true).is_err());
}

/// Defect 14: messages say what and where: the unknown task is named as given, a TOML error
/// names its file, a config mismatch names the key, and an oversized policy file is refused
/// by its size without being read.
#[test]
fn messages_name_the_task_the_file_and_the_key() {
    let err = TaskRef::from_name("nope").unwrap_err().to_string();
    assert!(err.contains("`nope`;") && err.contains("bandit"), "{err}");

    let out = scratch("messages");
    let bad = out.join("bad.toml");
    fs::write(&bad, "steps_per_epoch = = 3\n").unwrap();
    let result = appo(&[
        "train",
        "--config",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stderr(&result).contains("bad.toml"), "{}", stderr(&result));

    let run = train::train(bandit_config(), &options(&out, Some(1))).unwrap();
    let config_path = run.run_dir.join(train::CONFIG_FILE);
    let text = fs::read_to_string(&config_path).unwrap();
    fs::write(&config_path, text.replace("seed = 7", "seed = 8")).unwrap();
    let err = resume(&run.run_dir, None).unwrap_err().to_string();
    assert!(err.contains("`seed`"), "{err}");

    let big = out.join("big.blob");
    fs::File::create(&big).unwrap().set_len(64 << 20).unwrap();
    let task = TaskRef::from_name("bandit").unwrap();
    let err = eval_command(&big, task, 1, 0, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains(&(64u64 << 20).to_string()), "{err}");
}

/// The text of every `<text>` element of an SVG file.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .map(|t| {
            let body = &t[t.find('>').unwrap() + 1..];
            body[..body.find("</text>").unwrap()].trim().to_owned()
        })
        .collect()
}

/// Defect 15: a single run's figure has no legend entry without a label, and step axes read
/// `1 M`, not `1000000`.
#[test]
fn figures_label_every_legend_entry_and_abbreviate_steps() {
    let out = scratch("figures");
    let run = train::train(bandit_config(), &options(&out, None)).unwrap();
    let svg = fs::read_to_string(run.run_dir.join(train::CURVES_FILE)).unwrap();
    let texts = svg_texts(&svg);
    assert!(texts.iter().all(|t| !t.is_empty()), "{texts:?}");

    let path = out.join("steps.svg");
    let panel = Panel {
        title: "steps".into(),
        series: vec![Series {
            label: "a".into(),
            x: vec![0.0, 500_000.0, 1_000_000.0],
            y: vec![0.0, 1.0, 2.0],
            band: None,
            color: 0,
            dashed: false,
        }],
        limit: None,
    };
    plot::figure(&path, "steps", std::slice::from_ref(&panel), 1).unwrap();
    let texts = svg_texts(&fs::read_to_string(&path).unwrap());
    assert!(texts.iter().any(|t| t == "1 M"), "{texts:?}");
    assert!(!texts.iter().any(|t| t.contains("00000")), "{texts:?}");

    // The legend stands clear of the curves: right of every point of every curve.
    let limited = Panel {
        limit: Some(1.5),
        ..panel
    };
    plot::figure(&path, "legend", &[limited], 1).unwrap();
    let svg = fs::read_to_string(&path).unwrap();
    let curve_right = svg
        .split("<polyline")
        .skip(1)
        .flat_map(|p| {
            let points = &p[p.find("points=\"").unwrap() + 8..];
            let points = &points[..points.find('"').unwrap()];
            points
                .split_whitespace()
                .map(|xy| xy.split(',').next().unwrap().parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .fold(f64::MIN, f64::max);
    for label in ["a", "cost limit"] {
        let element = svg
            .split("<text")
            .find(|t| {
                t[t.find('>').unwrap() + 1..]
                    .trim()
                    .starts_with(&format!("{label}\n"))
            })
            .unwrap_or_else(|| panic!("no legend entry {label}"));
        let x: f64 = element[element.find("x=\"").unwrap() + 3..]
            .split('"')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(
            x > curve_right,
            "legend {label} at x {x}, curves reach {curve_right}"
        );
    }
}
