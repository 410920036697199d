//! Running cells: one cell in this process (`appo sweep run PLAN --cell K`, what a Slurm array
//! task runs), and every unfinished cell on this machine, `jobs` child processes at a time.
//!
//! A cell's runner locks `sweep.lock` in the cell's folder for as long as it trains, so two
//! runners (a local sweep and a cluster job, or two sweeps) never train the same folder at once,
//! and a runner that dies loses its lock with it. It resumes a folder that has a checkpoint and
//! starts the others afresh (see [`run_in_dir`]). Children are copies of the current executable,
//! so a child that dies — killed, out of memory — takes no other cell with it; its output is
//! appended to the cell's `sweep.log`.

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use super::plan::{Cell, Plan};
use super::status::{self, FAILED_FILE, LOG_FILE, State};
use crate::trainer::cli::config_mismatch;
use crate::trainer::config::Config;
use crate::trainer::train::{self, Output, RunSummary, TrainOptions};
use crate::trainer::{Error, checkpoint, io_error};

/// Exit code of a cell runner that found its cell locked by another process.
pub const EXIT_BUSY: i32 = 3;

static STOP_LAUNCHING: AtomicBool = AtomicBool::new(false);

/// Asks [`run_local`] to start no further cells (running ones stop on their own Ctrl-C).
pub fn request_stop() {
    STOP_LAUNCHING.store(true, Ordering::SeqCst);
}

/// Trains `config` in `dir`: resumes it when `dir` has a checkpoint (whose configuration must be
/// `config`, or the error names every key that differs), else starts afresh there.
pub fn run_in_dir(config: Config, dir: &Path, options: &TrainOptions) -> Result<RunSummary, Error> {
    if dir.join(checkpoint::FILE_NAME).exists() {
        let asked = train::resolve(config)?;
        train::resume(
            dir,
            |stored| config_mismatch(dir, stored, &asked).map_or(Ok(()), Err),
            options,
        )
    } else {
        train::train_in_dir(config, dir, options)
    }
}

/// What one cell's runner did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CellOutcome {
    /// The cell was already done; nothing ran.
    AlreadyDone,
    /// Another process holds the cell's lock; nothing ran.
    Busy,
    /// It trained to the end.
    Finished,
    /// It stopped early (Ctrl-C or `stop_after`) after a checkpoint.
    Stopped,
}

/// Runs one cell in this process. A failure is also written to the cell's `sweep-failed.txt`
/// (and the file is removed when an attempt starts), so `appo sweep status` can tell it.
pub fn run_cell(
    plan: &Plan,
    cell: &Cell,
    threads: usize,
    stop_after: Option<u32>,
) -> Result<CellOutcome, Error> {
    let dir = plan.dir(cell);
    fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    let lock = status::lock_file(&dir)?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(fs::TryLockError::WouldBlock) => return Ok(CellOutcome::Busy),
        Err(fs::TryLockError::Error(e)) => return Err(io_error(&dir.join(status::LOCK_FILE))(e)),
    }
    if dir.join(train::EVAL_FILE).exists() {
        // A finished run of another configuration is neither the cell's result nor overwritten.
        return match status::staleness(&dir, cell) {
            None => Ok(CellOutcome::AlreadyDone),
            Some(e) => Err(e),
        };
    }
    let failed = dir.join(FAILED_FILE);
    if failed.exists() {
        fs::remove_file(&failed).map_err(io_error(&failed))?;
    }
    let options = TrainOptions {
        out: plan.out.clone(),
        threads,
        output: Output::Json,
        stop_after,
    };
    match run_in_dir(cell.config.clone(), &dir, &options) {
        Ok(summary) if summary.finished => Ok(CellOutcome::Finished),
        Ok(_) => Ok(CellOutcome::Stopped),
        Err(e) => {
            let text = format!("{e}\n");
            fs::write(&failed, text).map_err(io_error(&failed))?;
            Err(e)
        }
    }
}

/// How a local sweep ended.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LocalReport {
    /// Cells already done before this sweep.
    pub skipped: Vec<String>,
    /// Cells this sweep finished.
    pub finished: Vec<String>,
    /// Cells that failed, with what happened.
    pub failed: Vec<(String, String)>,
    /// Cells left unfinished (stopped, or running in another process).
    pub unfinished: Vec<String>,
}

/// The last non-empty line of a log (where an error message ends up).
fn last_line(path: &Path) -> String {
    fs::read_to_string(path)
        .ok()
        .and_then(|t| {
            t.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_owned)
        })
        .unwrap_or_default()
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit status {code}"),
        (None, Some(signal)) => format!("killed by signal {signal}"),
        _ => "ended abnormally".into(),
    }
}

fn spawn_cell(exe: &Path, plan: &Plan, cell: &Cell, threads: usize) -> Result<Child, Error> {
    let dir = plan.dir(cell);
    fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    let log_path = dir.join(LOG_FILE);
    let mut log = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(io_error(&log_path))?;
    writeln!(
        log,
        "== appo sweep run {} --cell {}",
        plan.path.display(),
        cell.id
    )
    .map_err(io_error(&log_path))?;
    let err = log.try_clone().map_err(io_error(&log_path))?;
    Command::new(exe)
        .args(["sweep", "run"])
        .arg(&plan.path)
        .args(["--cell", &cell.id, "--threads", &threads.to_string()])
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .map_err(io_error(exe))
}

/// Runs every cell of `plan` that is not done, `jobs` child processes of `exe` at a time (each
/// with `threads` rollout threads), printing a line per event. Failed cells are retried,
/// interrupted ones resumed; a cell that fails does not stop the others.
pub fn run_local(
    exe: &Path,
    plan: &Plan,
    jobs: usize,
    threads: usize,
) -> Result<LocalReport, Error> {
    let jobs = jobs.max(1);
    let mut report = LocalReport::default();
    let mut queue: Vec<&Cell> = Vec::new();
    for s in status::status(plan) {
        let cell = &plan.cells[s.index];
        match s.state {
            State::Done => report.skipped.push(cell.id.clone()),
            State::Stale => {
                println!(
                    "{}: STALE, finished with another configuration than the plan's; move its \
                     folder away to run it again: {}",
                    cell.id, s.note
                );
                report
                    .failed
                    .push((cell.id.clone(), format!("stale: {}", s.note)));
            }
            State::Running => {
                println!("{}: running in another process; left alone", cell.id);
                report.unfinished.push(cell.id.clone());
            }
            State::Interrupted => {
                println!("{}: resuming from epoch {}", cell.id, s.epochs);
                queue.push(cell);
            }
            State::Failed | State::Missing => queue.push(cell),
        }
    }
    let total = queue.len();
    println!(
        "sweep {}: {} cells, {} done, {} to run, {jobs} at a time",
        plan.path.display(),
        plan.cells.len(),
        report.skipped.len(),
        total
    );
    let (tx, rx) = mpsc::channel::<(usize, std::io::Result<ExitStatus>, f64)>();
    let mut next = 0;
    let mut running = 0;
    let mut started = 0;
    loop {
        while running < jobs && next < queue.len() && !STOP_LAUNCHING.load(Ordering::SeqCst) {
            let cell = queue[next];
            next += 1;
            match spawn_cell(exe, plan, cell, threads) {
                Ok(mut child) => {
                    started += 1;
                    running += 1;
                    println!("[{started}/{total}] {}: started", cell.id);
                    let tx = tx.clone();
                    let index = next - 1;
                    let t0 = Instant::now();
                    std::thread::spawn(move || {
                        let status = child.wait();
                        let _ = tx.send((index, status, t0.elapsed().as_secs_f64()));
                    });
                }
                Err(e) => {
                    println!("{}: FAILED to start: {e}", cell.id);
                    report.failed.push((cell.id.clone(), e.to_string()));
                }
            }
        }
        if running == 0 {
            break;
        }
        let (index, exit, seconds) = rx.recv().expect("a waiting thread per running child");
        running -= 1;
        let cell = queue[index];
        let dir = plan.dir(cell);
        let exit = match exit {
            Ok(s) => s,
            Err(e) => {
                report
                    .failed
                    .push((cell.id.clone(), format!("cannot wait: {e}")));
                continue;
            }
        };
        let state = status::cell_status(plan, cell).state;
        if exit.success() && state == State::Done {
            println!("{}: done ({seconds:.1} s)", cell.id);
            report.finished.push(cell.id.clone());
        } else if exit.success() || exit.code() == Some(EXIT_BUSY) {
            println!(
                "{}: not finished ({}); run the sweep again to resume",
                cell.id,
                state.name()
            );
            report.unfinished.push(cell.id.clone());
        } else {
            let why = match fs::read_to_string(dir.join(FAILED_FILE)) {
                Ok(text) => text.trim_end().to_owned(),
                Err(_) => last_line(&dir.join(LOG_FILE)),
            };
            println!(
                "{}: FAILED ({}): {why} (log: {})",
                cell.id,
                describe(exit),
                dir.join(LOG_FILE).display()
            );
            report
                .failed
                .push((cell.id.clone(), format!("{}: {why}", describe(exit))));
        }
    }
    for cell in &queue[next..] {
        report.unfinished.push(cell.id.clone());
    }
    Ok(report)
}

/// The folders of the done cells of `plan`, in plan order.
pub fn done_dirs(plan: &Plan) -> Vec<PathBuf> {
    status::status(plan)
        .into_iter()
        .filter(|s| s.state == State::Done)
        .map(|s| plan.dir(&plan.cells[s.index]))
        .collect()
}
