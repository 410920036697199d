//! What each cell of a sweep is: done, stale, running, failed, interrupted or missing, read from
//! its run folder alone (so it works the same for cells run here and on a cluster's shared file
//! system).
//!
//! - **done**: the folder has `eval.json`, which a run writes only once it reached its budget,
//!   and its `config.toml` is the plan's configuration of the cell;
//! - **stale**: finished, but with another configuration than the plan's (the plan was edited,
//!   or a default changed since): neither skipped as done nor merged into the table, and never
//!   overwritten; its note names every key that differs;
//! - **running**: some process holds the lock on `sweep.lock` (an advisory `flock`, released by
//!   the kernel when that process dies, so a killed run never looks like a running one);
//! - **failed**: the last attempt ended with an error, kept in `sweep-failed.txt`;
//! - **interrupted**: a checkpoint but no evaluation (stopped or killed): resumable;
//! - **missing**: nothing to resume from.

use std::fs::{self, File, OpenOptions};
use std::path::Path;

use super::plan::{Cell, Plan};
use crate::trainer::cli::config_mismatch;
use crate::trainer::train::{self, CONFIG_FILE, EVAL_FILE};
use crate::trainer::{Error, checkpoint, folder, io_error, metrics};

/// File a cell's runner holds locked while it trains.
pub const LOCK_FILE: &str = "sweep.lock";
/// File holding the error of a cell's last attempt.
pub const FAILED_FILE: &str = "sweep-failed.txt";
/// File the output of a cell's attempts is appended to.
pub const LOG_FILE: &str = "sweep.log";

/// The state of one cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum State {
    /// Finished and evaluated.
    Done,
    /// Finished, but trained with a configuration other than the plan's.
    Stale,
    /// A process is training it now.
    Running,
    /// The last attempt failed (the message is in [`CellStatus::note`]).
    Failed,
    /// Stopped or killed after a checkpoint: the next run resumes it.
    Interrupted,
    /// Never started, or stopped before its first checkpoint.
    Missing,
}

impl State {
    /// Every state, in the order totals are printed.
    pub const ALL: [State; 6] = [
        State::Done,
        State::Stale,
        State::Running,
        State::Failed,
        State::Interrupted,
        State::Missing,
    ];

    /// The word `appo sweep status` prints.
    pub const fn name(self) -> &'static str {
        match self {
            State::Done => "done",
            State::Stale => "stale",
            State::Running => "running",
            State::Failed => "failed",
            State::Interrupted => "interrupted",
            State::Missing => "missing",
        }
    }
}

/// One cell's state and progress.
#[derive(Clone, Debug, PartialEq)]
pub struct CellStatus {
    /// The cell's index in the plan.
    pub index: usize,
    /// The cell's id.
    pub id: String,
    /// Its state.
    pub state: State,
    /// Epochs in its metrics so far.
    pub epochs: u32,
    /// Epochs of its budget.
    pub total_epochs: u32,
    /// The error of a failed cell (first line), or what makes a stale one stale.
    pub note: String,
}

/// Opens (creating) a cell's lock file.
pub fn lock_file(dir: &Path) -> Result<File, Error> {
    let path = dir.join(LOCK_FILE);
    OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(io_error(&path))
}

/// True when another process holds the cell's lock.
fn locked(dir: &Path) -> bool {
    if !dir.join(LOCK_FILE).exists() {
        return false;
    }
    match lock_file(dir) {
        Ok(file) => matches!(file.try_lock(), Err(fs::TryLockError::WouldBlock)),
        Err(_) => false,
    }
}

/// Data rows of a metrics file (0 when it is absent).
fn metric_rows(dir: &Path) -> u32 {
    fs::read_to_string(dir.join(metrics::FILE_NAME))
        .map_or(0, |t| t.lines().count().saturating_sub(1) as u32)
}

/// Why the finished run in `dir` is not the plan's `cell`: every key of its `config.toml` that
/// differs from the cell's resolved configuration, or why that file cannot be read. `None`
/// when it is the cell's.
pub fn staleness(dir: &Path, cell: &Cell) -> Option<Error> {
    let stored = match folder::read_config(&dir.join(CONFIG_FILE)) {
        Ok(c) => c,
        Err(e) => return Some(e),
    };
    match train::resolve(cell.config.clone()) {
        Ok(asked) => config_mismatch(dir, &stored, &asked),
        Err(e) => Some(e),
    }
}

/// The state of one cell of `plan`.
pub fn cell_status(plan: &Plan, cell: &Cell) -> CellStatus {
    let dir = plan.dir(cell);
    let failed = fs::read_to_string(dir.join(FAILED_FILE)).ok();
    let finished = dir.join(EVAL_FILE).exists();
    // A finished cell is stale when its configuration is not the plan's (the note names how).
    let stale = if finished {
        staleness(&dir, cell)
    } else {
        None
    };
    let state = if stale.is_some() {
        State::Stale
    } else if finished {
        State::Done
    } else if locked(&dir) {
        State::Running
    } else if failed.is_some() {
        State::Failed
    } else if dir.join(checkpoint::FILE_NAME).exists() {
        State::Interrupted
    } else {
        State::Missing
    };
    CellStatus {
        index: cell.index,
        id: cell.id.clone(),
        state,
        epochs: metric_rows(&dir),
        total_epochs: cell.config.epochs(),
        note: match state {
            State::Failed => failed
                .unwrap_or_default()
                .lines()
                .next()
                .unwrap_or_default()
                .to_owned(),
            State::Stale => stale.map(|e| e.to_string()).unwrap_or_default(),
            _ => String::new(),
        },
    }
}

/// The state of every cell, in plan order.
pub fn status(plan: &Plan) -> Vec<CellStatus> {
    plan.cells.iter().map(|c| cell_status(plan, c)).collect()
}

/// `N cells: a done, b running, …` (states with no cell left out).
pub fn totals(statuses: &[CellStatus]) -> String {
    let parts: Vec<String> = State::ALL
        .iter()
        .filter_map(|&s| {
            let n = statuses.iter().filter(|c| c.state == s).count();
            (n > 0).then(|| format!("{n} {}", s.name()))
        })
        .collect();
    format!("{} cells: {}", statuses.len(), parts.join(", "))
}

/// The table `appo sweep status` prints: one line per cell, then the totals.
pub fn report(statuses: &[CellStatus]) -> String {
    let width = statuses
        .iter()
        .map(|c| c.id.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let mut out = format!(
        "{:>5}  {:<width$}  {:<11}  {:>9}  note\n",
        "index", "cell", "state", "epochs"
    );
    for c in statuses {
        let epochs = format!("{}/{}", c.epochs, c.total_epochs);
        let line = format!(
            "{:>5}  {:<width$}  {:<11}  {:>9}  {}",
            c.index,
            c.id,
            c.state.name(),
            epochs,
            c.note
        );
        out += line.trim_end();
        out.push('\n');
    }
    out += &totals(statuses);
    out.push('\n');
    out
}
