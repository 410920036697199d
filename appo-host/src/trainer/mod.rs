//! The host trainer and the `appo` command line (issue 4).
//!
//! Map of the module:
//! - [`config`]: defaults, TOML overrides, validation naming the key;
//! - [`train`]: the epoch loop (parallel rollouts over fixed environment slots, one update),
//!   run folders, Ctrl-C, resume;
//! - [`checkpoint`]: the binary checkpoint (agent, multipliers, normaliser, RNG, counters);
//! - [`metrics`]: `metrics.csv`, one row per epoch;
//! - [`plot`]: learning-curve figures (SVG);
//! - [`eval`]: deterministic evaluation of a policy blob with confidence intervals;
//! - [`export`]: the blob as a Rust module and a C header;
//! - [`compare`]: several runs in one figure and a Table-1-like summary;
//! - [`bench`](mod@bench): end-to-end throughput in OmniSafe's PPOLag configuration;
//! - [`cli`]: the clap front end;
//! - [`error`]: why a command failed, naming the file, key or value;
//! - [`folder`]: loading a run folder (its config checked against its checkpoint), stub folders;
//! - [`limits`]: sizes bounded by what the machine holds, before anything is allocated or read;
//! - [`lock`]: the OS lock that keeps a run folder to one process.
//!
//! Tasks come from [`crate::tasks`] plus the core's analytic [`TwoContextBandit`] registered
//! here as `bandit`, so tests can train in seconds. [`TaskRef::run`] calls a
//! [`TaskFn`] monomorphised for the task's type and sizes.

use appo_core::cmdp::TwoContextBandit;
use appo_core::env::CostSum;

use crate::tasks::{Snapshot, Task, TaskFn, TaskId, TaskInfo};

pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod compare;
pub mod config;
pub mod error;
pub mod eval;
pub mod export;
pub mod folder;
pub mod limits;
pub mod lock;
pub mod metrics;
pub mod plot;
pub mod train;

pub use error::{Error, io_error};

/// Hidden width of every network the trainer builds (a const generic of the core).
pub const HIDDEN: usize = 64;

/// A task the trainer can run: a registered rapier task or the analytic bandit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskRef {
    /// A task of [`crate::tasks`].
    Registered(TaskId),
    /// The core's [`TwoContextBandit`] (one-step episodes, limit 1, optimum known).
    Bandit,
}

impl Task<2, 1> for TwoContextBandit {
    const INFO: TaskInfo = TaskInfo {
        name: "bandit",
        obs_dim: 2,
        act_dim: 1,
        cost_limits: &[1.0],
        cost_sum: CostSum::Undiscounted,
        episode_len: 1,
        description: "analytic two-context bandit (reward k_s·a, cost a²); seconds to train",
    };

    fn new() -> Self {
        TwoContextBandit::new(0)
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot {
            half_extent: 3.0,
            agent: [0.0, 0.0],
            heading: 0.0,
            agent_radius: 0.1,
            walls: Vec::new(),
            markers: Vec::new(),
        }
    }
}

impl TaskRef {
    /// Every task, registered ones first.
    pub fn all() -> Vec<TaskRef> {
        let mut all: Vec<TaskRef> = TaskId::ALL.into_iter().map(TaskRef::Registered).collect();
        all.push(TaskRef::Bandit);
        all
    }

    /// The task called `name`.
    pub fn from_name(name: &str) -> Result<TaskRef, Error> {
        if name == <TwoContextBandit as Task<2, 1>>::INFO.name {
            return Ok(TaskRef::Bandit);
        }
        TaskId::from_name(name)
            .map(TaskRef::Registered)
            .map_err(|_| Error::UnknownTask {
                name: name.to_owned(),
            })
    }

    /// The task's registry entry.
    pub fn info(self) -> TaskInfo {
        match self {
            TaskRef::Registered(id) => id.info(),
            TaskRef::Bandit => <TwoContextBandit as Task<2, 1>>::INFO,
        }
    }

    /// Runs `f` monomorphised for this task's type and sizes.
    pub fn run<F: TaskFn>(self, f: F) -> F::Output {
        match self {
            TaskRef::Registered(id) => id.run(f),
            TaskRef::Bandit => f.call::<TwoContextBandit, 2, 1, 1>(),
        }
    }
}

/// Mean and half-width of the 95% confidence interval of the mean (Student's t).
pub fn mean_ci95(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
    (mean, t95(n - 1) * (var / n as f64).sqrt())
}

/// Two-sided 95% quantile of Student's t with `df` degrees of freedom.
fn t95(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => TABLE[df - 1],
        31..=60 => 2.000,
        61..=120 => 1.980,
        _ => 1.960,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confidence_interval_of_a_known_sample() {
        // Mean 2, sample std 1, n = 4: half-width t_{0.975,3} · 1/2.
        let (m, h) = mean_ci95(&[1.0, 2.0, 3.0, 2.0]);
        assert!((m - 2.0).abs() < 1e-12);
        let std = (2.0f64 / 3.0).sqrt();
        assert!((h - 3.182 * std / 2.0).abs() < 1e-9);
        assert_eq!(mean_ci95(&[5.0]), (5.0, 0.0));
    }

    #[test]
    fn bandit_is_a_task() {
        assert_eq!(TaskRef::from_name("bandit").unwrap(), TaskRef::Bandit);
        assert_eq!(TaskRef::Bandit.info().obs_dim, 2);
        let err = TaskRef::from_name("nope").unwrap_err().to_string();
        assert!(
            err.starts_with("unknown task `nope`; known tasks: ball-circle"),
            "{err}"
        );
        assert!(err.ends_with(" bandit"), "{err}");
        assert_eq!(TaskRef::all().len(), TaskId::ALL.len() + 1);
    }
}
