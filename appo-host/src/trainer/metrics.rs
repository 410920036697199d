//! `metrics.csv`: one row per epoch. The same row is printed as a JSON line in `--json` mode.
//!
//! Floats are written with Rust's shortest round-trip formatting, so two runs that computed the
//! same bits write the same text. The columns in [`TIMING_COLUMNS`] are wall-clock measurements
//! and differ between any two runs; every other column is a function of the seed and config.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Error, io_error};

/// File name of the metrics in a run folder.
pub const FILE_NAME: &str = "metrics.csv";

/// Columns that measure wall-clock time.
pub const TIMING_COLUMNS: [&str; 4] = ["wall_s", "rollout_s", "update_s", "steps_per_s"];

/// One epoch's metrics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Epoch number, from 1.
    pub epoch: u32,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Seconds since the run started (summed over resumed sessions).
    pub wall_s: f64,
    /// Seconds of this epoch's rollout.
    pub rollout_s: f64,
    /// Seconds of this epoch's update.
    pub update_s: f64,
    /// Environment steps per second of this epoch, rollout and update included.
    pub steps_per_s: f64,
    /// Episodes finished in this epoch.
    pub episodes: u32,
    /// Mean return of the finished episodes (NaN when none finished).
    pub ep_return: f32,
    /// Mean cost of the finished episodes (NaN when none finished).
    pub ep_cost: f32,
    /// Mean length of the finished episodes.
    pub ep_length: f32,
    /// `J_c(π_old)` as the objective saw it (cut episodes extrapolated when none finished).
    pub cost_estimate: f32,
    /// The cost limit.
    pub cost_limit: f32,
    /// λ after the update.
    pub lambda: f32,
    /// σ after the update (APPO, EPM).
    pub sigma: f32,
    /// ν of the update (APPO, EPM).
    pub nu: f32,
    /// Mean policy loss.
    pub policy_loss: f32,
    /// Mean reward surrogate `L_R`.
    pub reward_surrogate: f32,
    /// Cost surrogate `L_c` at the new policy.
    pub cost_surrogate: f32,
    /// Mean reward-critic MSE.
    pub value_loss: f32,
    /// Mean cost-critic MSE.
    pub cost_value_loss: f32,
    /// `KL(π_old ‖ π_new)`.
    pub kl: f32,
    /// Fraction of clipped ratios.
    pub clip_fraction: f32,
    /// Policy entropy.
    pub entropy: f32,
    /// Update passes run (fewer than configured after a KL early stop).
    pub update_iters: u32,
    /// Minibatch steps skipped for a non-finite gradient.
    pub skipped_steps: u32,
    /// Episodes that ended in a physics failure.
    pub failures: u32,
}

/// The CSV header line (no newline).
pub fn header() -> String {
    [
        "epoch",
        "env_steps",
        "wall_s",
        "rollout_s",
        "update_s",
        "steps_per_s",
        "episodes",
        "ep_return",
        "ep_cost",
        "ep_length",
        "cost_estimate",
        "cost_limit",
        "lambda",
        "sigma",
        "nu",
        "policy_loss",
        "reward_surrogate",
        "cost_surrogate",
        "value_loss",
        "cost_value_loss",
        "kl",
        "clip_fraction",
        "entropy",
        "update_iters",
        "skipped_steps",
        "failures",
    ]
    .join(",")
}

impl Row {
    /// The CSV line of this row (no newline), columns as in [`header`].
    pub fn csv(&self) -> String {
        let r = self;
        format!(
            "{},{},{:.3},{:.3},{:.3},{:.1},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.epoch,
            r.env_steps,
            r.wall_s,
            r.rollout_s,
            r.update_s,
            r.steps_per_s,
            r.episodes,
            r.ep_return,
            r.ep_cost,
            r.ep_length,
            r.cost_estimate,
            r.cost_limit,
            r.lambda,
            r.sigma,
            r.nu,
            r.policy_loss,
            r.reward_surrogate,
            r.cost_surrogate,
            r.value_loss,
            r.cost_value_loss,
            r.kl,
            r.clip_fraction,
            r.entropy,
            r.update_iters,
            r.skipped_steps,
            r.failures,
        )
    }
}

/// A parsed `metrics.csv`: column names and rows of numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Column names.
    pub columns: Vec<String>,
    /// Values, one `Vec` per row, in column order.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Reads a metrics file.
    pub fn read(path: &Path) -> Result<Table, Error> {
        let text = std::fs::read_to_string(path).map_err(io_error(path))?;
        let mut lines = text.lines();
        let columns: Vec<String> = lines
            .next()
            .ok_or_else(|| Error::Usage(format!("{} is empty", path.display())))?
            .split(',')
            .map(str::to_owned)
            .collect();
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            let row: Result<Vec<f64>, _> = line.split(',').map(str::parse::<f64>).collect();
            match row {
                Ok(r) if r.len() == columns.len() => rows.push(r),
                _ => {
                    return Err(Error::Usage(format!(
                        "{}: line {} is not a metrics row",
                        path.display(),
                        i + 2
                    )));
                }
            }
        }
        Ok(Table { columns, rows })
    }

    /// The values of column `name`, one per row.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let j = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[j]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_row_have_the_same_columns() {
        let row = Row {
            epoch: 1,
            env_steps: 10,
            wall_s: 0.5,
            rollout_s: 0.25,
            update_s: 0.25,
            steps_per_s: 20.0,
            episodes: 0,
            ep_return: f32::NAN,
            ep_cost: f32::NAN,
            ep_length: f32::NAN,
            cost_estimate: 0.0,
            cost_limit: 1.0,
            lambda: 0.0,
            sigma: 1.0,
            nu: 0.0,
            policy_loss: 0.0,
            reward_surrogate: 0.0,
            cost_surrogate: 0.0,
            value_loss: 0.0,
            cost_value_loss: 0.0,
            kl: 0.0,
            clip_fraction: 0.0,
            entropy: 0.0,
            update_iters: 1,
            skipped_steps: 0,
            failures: 0,
        };
        assert_eq!(row.csv().split(',').count(), header().split(',').count());
        let columns: Vec<_> = header().split(',').map(str::to_owned).collect();
        for t in TIMING_COLUMNS {
            assert!(columns.iter().any(|c| c == t));
        }
        let json = serde_json::to_value(&row).unwrap();
        assert_eq!(json.as_object().unwrap().len(), columns.len());
    }
}
