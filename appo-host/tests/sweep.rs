//! `appo sweep` on this machine, end to end through the binary: resuming a killed sweep to the
//! same bits, a failing cell that does not stop the others, what `status` says, and
//! `appo train --run-dir`. Every run is on the analytic `bandit` task (seconds per cell).

use std::fs;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use appo_host::sweep::plan::Plan;
use appo_host::sweep::status::{self, State};

mod common;
use common::{appo, scratch, text, untimed_rows};

/// A plan of `algos` × seeds 0 and 1 on the bandit, `epochs` epochs of 400 steps each.
fn write_plan(dir: &Path, algos: &str, epochs: u32, extra: &str) -> PathBuf {
    let path = dir.join("plan.toml");
    fs::write(
        &path,
        format!(
            "tasks = [\"bandit\"]\nalgos = [{algos}]\nseeds = [0, 1]\nsteps = {}\n\n\
             [overrides]\nsteps_per_epoch = 400\neval_episodes = 16\n\
             [overrides.update]\niterations = 3\n{extra}",
            400 * epochs
        ),
    )
    .unwrap();
    path
}

fn states(plan: &Path) -> Vec<State> {
    let plan = Plan::read(plan).unwrap();
    status::status(&plan).iter().map(|s| s.state).collect()
}

fn same_results(a: &Path, b: &Path) {
    assert_eq!(
        untimed_rows(a),
        untimed_rows(b),
        "{} vs {}",
        a.display(),
        b.display()
    );
    for file in ["policy.blob", "eval.json", "checkpoint.bin"] {
        assert_eq!(
            fs::read(a.join(file)).unwrap(),
            fs::read(b.join(file)).unwrap(),
            "{file} of {}",
            b.display()
        );
    }
}

#[test]
fn killed_sweep_resumes_to_the_same_bits_and_skips_finished_cells() {
    let epochs = 80;
    let whole_dir = scratch("whole");
    let whole = write_plan(&whole_dir, "\"appo\"", epochs, "");
    let out = appo(&["sweep", "run", whole.to_str().unwrap(), "--jobs", "2"]);
    assert!(out.status.success(), "{}", text(&out));
    assert_eq!(states(&whole), [State::Done, State::Done]);

    let dir = scratch("killed");
    let plan = write_plan(&dir, "\"appo\"", epochs, "");
    let p = plan.to_str().unwrap();
    let out = appo(&["sweep", "run", p, "--cell", "0"]);
    assert!(out.status.success(), "{}", text(&out));
    let cell0 = dir.join("plan/bandit/appo/b1/s0");
    let cell1 = dir.join("plan/bandit/appo/b1/s1");
    let finished_before = fs::read(cell0.join("metrics.csv")).unwrap();

    // The whole sweep (runner and child) killed as a crash or a scheduler would, mid-cell.
    let mut sweep = Command::new(env!("CARGO_BIN_EXE_appo"))
        .args(["sweep", "run", p, "--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while fs::read_to_string(cell1.join("metrics.csv")).map_or(0, |t| t.lines().count()) < 4 {
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "cell 1 never started"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let group = format!("-{}", sweep.id());
    assert!(
        Command::new("kill")
            .args(["-KILL", "--", &group])
            .status()
            .unwrap()
            .success()
    );
    sweep.wait().unwrap();
    // The child's lock goes with it once the kernel has torn it down.
    let t0 = Instant::now();
    while states(&plan)[1] == State::Running {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the killed cell still runs"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(states(&plan), [State::Done, State::Interrupted]);

    let out = appo(&["sweep", "run", p, "--jobs", "2"]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(
        log.contains("bandit/appo/b1/s1: resuming from epoch"),
        "{log}"
    );
    assert!(
        log.contains("1 skipped (already done), 1 finished"),
        "{log}"
    );
    assert_eq!(
        fs::read(cell0.join("metrics.csv")).unwrap(),
        finished_before
    );
    // The second attempt continued from the checkpoint rather than starting over.
    let cell_log = fs::read_to_string(cell1.join("sweep.log")).unwrap();
    let attempts: Vec<&str> = cell_log.split("== appo sweep run").skip(1).collect();
    assert_eq!(attempts.len(), 2, "{cell_log}");
    let first_epoch = attempts[1]
        .lines()
        .find_map(|l| l.strip_prefix("{\"epoch\":"))
        .and_then(|rest| rest.split(',').next())
        .map(|n| n.parse::<u32>().unwrap())
        .unwrap();
    // Three metrics rows were written before the kill, so epoch 2's checkpoint was.
    assert!(
        first_epoch >= 3,
        "the resumed attempt began at epoch {first_epoch}"
    );
    assert_eq!(states(&plan), [State::Done, State::Done]);
    for seed in ["s0", "s1"] {
        same_results(
            &whole_dir.join("plan/bandit/appo/b1").join(seed),
            &dir.join("plan/bandit/appo/b1").join(seed),
        );
    }
    // The merged table does not depend on how the cells got done.
    for plan in [&whole, &plan] {
        let out = appo(&["sweep", "table", plan.to_str().unwrap()]);
        assert!(out.status.success(), "{}", text(&out));
    }
    assert_eq!(
        fs::read(whole_dir.join("plan/table/table.csv")).unwrap(),
        fs::read(dir.join("plan/table/table.csv")).unwrap()
    );
}

#[test]
fn a_failing_cell_is_reported_and_the_others_finish() {
    let dir = scratch("failing");
    let plan = write_plan(
        &dir,
        "\"appo\", \"pdo\"",
        3,
        "[algo_overrides.pdo.pdo]\nlambda_lr = -1.0\n",
    );
    let p = plan.to_str().unwrap();
    let out = appo(&["sweep", "run", p, "--jobs", "2"]);
    let log = text(&out);
    assert!(
        !out.status.success(),
        "a failed cell fails the sweep: {log}"
    );
    assert!(
        log.contains("bandit/pdo/b1/s0: FAILED (exit status 1)"),
        "{log}"
    );
    assert!(log.contains("pdo.lambda_lr"), "{log}");
    assert!(log.contains("4 cells: 2 done, 2 failed"), "{log}");
    assert_eq!(
        states(&plan),
        [State::Done, State::Done, State::Failed, State::Failed]
    );
    let out = appo(&["sweep", "status", p]);
    let report = text(&out);
    assert!(out.status.success());
    let line = report
        .lines()
        .find(|l| l.contains("bandit/pdo/b1/s1"))
        .unwrap();
    assert!(
        line.contains("failed") && line.contains("config key `pdo.lambda_lr`"),
        "{report}"
    );

    // The table covers the cells that are done.
    let out = appo(&["sweep", "table", p]);
    let table = text(&out);
    assert!(out.status.success(), "{table}");
    assert!(
        table.contains("appo return") && !table.contains("pdo return"),
        "{table}"
    );

    // Fixed, the failed cells run again; the done ones are not touched.
    fs::write(
        &plan,
        fs::read_to_string(&plan).unwrap().replace("-1.0", "0.1"),
    )
    .unwrap();
    let out = appo(&["sweep", "run", p, "--jobs", "2"]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("2 skipped (already done), 2 finished"));
    assert_eq!(states(&plan), [State::Done; 4]);
}

#[test]
fn status_tells_every_state() {
    let dir = scratch("status");
    let plan = write_plan(&dir, "\"appo\", \"pdo\"", 4, "");
    let p = plan.to_str().unwrap();
    let out = appo(&["sweep", "status", p]);
    let report = text(&out);
    assert!(out.status.success(), "{report}");
    assert!(report.contains("4 cells: 4 missing"), "{report}");
    assert!(
        report.contains("    2  bandit/pdo/b1/s0   missing"),
        "{report}"
    );

    // 0 done, 1 stopped after 2 of 4 epochs, 2 held by another process, 3 never started.
    let out = appo(&["sweep", "run", p, "--cell", "0"]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("bandit/appo/b1/s0: Finished"),
        "{}",
        text(&out)
    );
    let out = appo(&["sweep", "run", p, "--cell", "0"]);
    assert!(
        text(&out).contains("bandit/appo/b1/s0: AlreadyDone"),
        "{}",
        text(&out)
    );
    let out = appo(&[
        "sweep",
        "run",
        p,
        "--cell",
        "bandit/appo/b1/s1",
        "--stop-after",
        "2",
    ]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("bandit/appo/b1/s1: Stopped"),
        "{}",
        text(&out)
    );
    let busy = dir.join("plan/bandit/pdo/b1/s0");
    fs::create_dir_all(&busy).unwrap();
    let lock = status::lock_file(&busy).unwrap();
    lock.lock().unwrap();
    let out = appo(&["sweep", "run", p, "--cell", "2"]);
    assert_eq!(out.status.code(), Some(3), "{}", text(&out));
    assert!(text(&out).contains("another process is training this cell"));

    let out = appo(&["sweep", "status", p]);
    let report = text(&out);
    let row = |id: &str| report.lines().find(|l| l.contains(id)).unwrap().to_owned();
    assert!(row("bandit/appo/b1/s0").contains("done") && row("bandit/appo/b1/s0").contains("4/4"));
    let stopped = row("bandit/appo/b1/s1");
    assert!(
        stopped.contains("interrupted") && stopped.contains("2/4"),
        "{report}"
    );
    assert!(row("bandit/pdo/b1/s0").contains("running"), "{report}");
    assert!(row("bandit/pdo/b1/s1").contains("missing"), "{report}");
    assert!(
        report.contains("4 cells: 1 done, 1 running, 1 interrupted, 1 missing"),
        "{report}"
    );

    // A sweep leaves the locked cell alone; its lock released, the next sweep runs it.
    let out = appo(&["sweep", "run", p, "--jobs", "2"]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("bandit/pdo/b1/s0: running in another process"));
    assert_eq!(
        states(&plan),
        [State::Done, State::Done, State::Running, State::Done]
    );
    drop(lock);
    assert_eq!(states(&plan)[2], State::Missing);

    // An interrupted cell whose plan changed is not resumed under the new settings.
    assert!(
        appo(&["sweep", "run", p, "--cell", "2", "--stop-after", "1"])
            .status
            .success()
    );
    fs::write(
        &plan,
        fs::read_to_string(&plan).unwrap() + "[algo_overrides.pdo.pdo]\nlambda_lr = 0.5\n",
    )
    .unwrap();
    let out = appo(&["sweep", "run", p, "--cell", "2"]);
    assert!(!out.status.success());
    assert!(text(&out).contains("`pdo.lambda_lr`"), "{}", text(&out));
    let out = appo(&["sweep", "status", p]);
    assert!(
        text(&out).contains("configuration mismatch"),
        "{}",
        text(&out)
    );
}

#[test]
fn a_finished_cell_of_an_edited_plan_is_stale_and_kept() {
    let dir = scratch("stale");
    let plan = write_plan(&dir, "\"appo\"", 2, "");
    let p = plan.to_str().unwrap();
    let out = appo(&["sweep", "run", p, "--jobs", "2"]);
    assert!(out.status.success(), "{}", text(&out));
    let cell0 = dir.join("plan/bandit/appo/b1/s0");
    let before = fs::read(cell0.join("metrics.csv")).unwrap();

    // The epoch changes: both finished runs are now another configuration than the plan's.
    fs::write(
        &plan,
        fs::read_to_string(&plan)
            .unwrap()
            .replace("steps_per_epoch = 400", "steps_per_epoch = 200"),
    )
    .unwrap();
    assert_eq!(states(&plan), [State::Stale, State::Stale]);
    let out = appo(&["sweep", "status", p]);
    let report = text(&out);
    assert!(report.contains("2 cells: 2 stale"), "{report}");
    assert!(
        report.contains("`steps_per_epoch` is 400 in the run, 200 asked"),
        "{report}"
    );

    // Neither skipped as done nor trained over: the sweep fails on them and keeps their files.
    let out = appo(&["sweep", "run", p, "--jobs", "2"]);
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    assert!(log.contains("bandit/appo/b1/s0: STALE"), "{log}");
    assert!(
        log.contains("0 skipped (already done), 0 finished, 2 failed"),
        "{log}"
    );
    let out = appo(&["sweep", "run", p, "--cell", "0"]);
    assert!(!out.status.success());
    assert!(
        text(&out).contains("configuration mismatch"),
        "{}",
        text(&out)
    );
    assert_eq!(fs::read(cell0.join("metrics.csv")).unwrap(), before);
    assert!(!cell0.join(status::FAILED_FILE).exists());

    // Nor merged into the table, nor submitted to Slurm.
    let out = appo(&["sweep", "table", p]);
    assert!(!out.status.success());
    assert!(text(&out).contains("no cell is done yet"), "{}", text(&out));
    let out = appo(&["sweep", "submit", p, "--dry-run"]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("2 cell(s) not submitted"), "{log}");
    assert!(log.contains("nothing to submit"), "{log}");

    // Moved away, a stale cell is missing: submitted (here a dry run: the list, no sbatch) and
    // run again under the plan's settings.
    fs::rename(&cell0, dir.join("old-s0")).unwrap();
    let out = appo(&["sweep", "submit", p, "--dry-run"]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("1 cell(s) not submitted"), "{log}");
    assert!(log.contains("1 cell(s); not submitted (dry run)"), "{log}");
    let list = fs::read_to_string(dir.join("plan/slurm/1/cells.txt")).unwrap();
    assert_eq!(list, "bandit/appo/b1/s0\n");
    let out = appo(&["sweep", "run", p, "--cell", "0"]);
    assert!(out.status.success(), "{}", text(&out));
    assert_eq!(states(&plan), [State::Done, State::Stale]);
    assert_eq!(untimed_rows(&cell0).len(), 4);
}

#[test]
fn two_plans_with_one_out_share_their_common_cells() {
    let dir = scratch("shared");
    let plan = write_plan(&dir, "\"appo\"", 2, "");
    let out = appo(&["sweep", "run", plan.to_str().unwrap(), "--cell", "1"]);
    assert!(out.status.success(), "{}", text(&out));
    // Another grid over the same folder: seeds 1 and 2, the bandit's own limit written out.
    let other = dir.join("other.toml");
    fs::write(
        &other,
        fs::read_to_string(&plan).unwrap().replace(
            "seeds = [0, 1]",
            "seeds = [1, 2]\nlimits = [1]\nout = \"plan\"",
        ),
    )
    .unwrap();
    assert_eq!(states(&other), [State::Done, State::Missing]);
    let out = appo(&["sweep", "run", other.to_str().unwrap(), "--jobs", "1"]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        text(&out).contains("1 skipped (already done), 1 finished"),
        "{}",
        text(&out)
    );
    assert_eq!(states(&plan), [State::Missing, State::Done]);
}

#[test]
fn train_run_dir_creates_then_resumes_its_folder() {
    let dir = scratch("run-dir");
    let run = dir.join("fixed");
    let r = run.to_str().unwrap();
    let base = [
        "train",
        "--task",
        "bandit",
        "--seed",
        "5",
        "--steps",
        "2400",
        "--quiet",
        "--run-dir",
        r,
    ];
    let config = dir.join("c.toml");
    fs::write(&config, "steps_per_epoch = 400\n[update]\niterations = 3\n").unwrap();
    let c = config.to_str().unwrap();
    let mut stopped = base.to_vec();
    stopped.extend(["--config", c, "--stop-after", "2"]);
    assert!(appo(&stopped).status.success());
    assert!(run.join("checkpoint.bin").exists() && !run.join("eval.json").exists());
    let mut again = base.to_vec();
    again.extend(["--config", c]);
    let out = appo(&again);
    assert!(out.status.success(), "{}", text(&out));
    assert_eq!(untimed_rows(&run).len(), 6);

    // The same run in a fresh folder of its own gives the same bits.
    let whole = dir.join("whole");
    let mut fresh = base.to_vec();
    fresh[9] = whole.to_str().unwrap();
    fresh.extend(["--config", c]);
    assert!(appo(&fresh).status.success());
    same_results(&whole, &run);

    // Different settings for an existing run are refused, naming the key.
    let mut other = base.to_vec();
    other[4] = "6";
    other.extend(["--config", c]);
    let out = appo(&other);
    assert!(!out.status.success());
    assert!(text(&out).contains("`seed`"), "{}", text(&out));
}
