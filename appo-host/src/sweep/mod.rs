//! `appo sweep`: a grid of runs (tasks × algorithms × limits × seeds) written once as a plan,
//! run on this machine or as a Slurm job array, and merged into Table 1 and Fig. 2 (issue 12).
//!
//! - [`plan`]: the plan file, its expansion into cells, cell ids and folders;
//! - [`status`]: each cell's state, from its folder alone;
//! - [`local`]: one cell in this process, or all of them `--jobs` child processes at a time;
//! - [`slurm`]: the job array over the unfinished cells;
//! - the table: [`crate::trainer::compare`] over the done cells' folders.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use crate::trainer::config::CostLimits;
use crate::trainer::{Error, compare};

pub mod local;
pub mod plan;
pub mod slurm;
pub mod status;

use plan::{Plan, limit_label};

/// `appo sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// What to do with the plan.
    #[command(subcommand)]
    pub command: SweepCommand,
}

/// The sweep subcommands.
#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Run the plan's unfinished cells here, N processes at a time (or one cell in this process).
    Run(RunArgs),
    /// Say which cells are done, stale, running, failed, interrupted or missing.
    Status(PlanArg),
    /// Submit the unfinished cells to Slurm as one job array.
    Submit(SubmitArgs),
    /// Merge the done cells into Table 1 and the learning curves (Fig. 2).
    Table(TableArgs),
}

/// A plan file.
#[derive(Debug, Args)]
pub struct PlanArg {
    /// The plan (TOML; see the README's "Sweeps" section).
    pub plan: PathBuf,
}

/// `appo sweep run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The plan (TOML; see the README's "Sweeps" section).
    pub plan: PathBuf,
    /// Cells trained at once, each in its own process.
    #[arg(long, default_value_t = 1, conflicts_with = "cell")]
    pub jobs: usize,
    /// Run only this cell, in this process: its index in the plan or its id (`task/algo/bL/sS`).
    #[arg(long)]
    pub cell: Option<String>,
    /// Rollout threads per cell (default: the cores divided among the jobs). Results do not
    /// depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// With --cell: stop after this many epochs of this invocation (resumable), as Ctrl-C would.
    #[arg(long, value_name = "EPOCHS", requires = "cell")]
    pub stop_after: Option<u32>,
}

/// `appo sweep submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The plan (TOML; see the README's "Sweeps" section).
    pub plan: PathBuf,
    /// Slurm partition (default: the plan's [slurm] partition, else the cluster's default).
    #[arg(long)]
    pub partition: Option<String>,
    /// CPUs per cell, also its rollout threads (default: the plan's, else 1).
    #[arg(long)]
    pub cpus: Option<u32>,
    /// Time limit per cell, in Slurm's format (default: the plan's, else the partition's).
    #[arg(long)]
    pub time: Option<String>,
    /// Cells running at once (default: the plan's, else no limit).
    #[arg(long)]
    pub max_parallel: Option<u32>,
    /// Write the cell list and the batch script, but do not call sbatch.
    #[arg(long)]
    pub dry_run: bool,
}

/// `appo sweep table`.
#[derive(Debug, Args)]
pub struct TableArgs {
    /// The plan (TOML; see the README's "Sweeps" section).
    pub plan: PathBuf,
    /// Output folder (default: `table` in the plan's out folder); a plan with several limits gets
    /// one table per limit, in `b<limit>/` under it.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The comparisons of a sweep's done cells: one per limit of the plan (one when the plan lets
/// each task have its own), with the folder it was written to.
pub fn table(plan: &Plan, out: &Path) -> Result<Vec<(PathBuf, compare::Comparison)>, Error> {
    let done = local::done_dirs(plan);
    if done.is_empty() {
        return Err(Error::Sweep(format!(
            "plan {}: no cell is done yet (see `appo sweep status`)",
            plan.path.display()
        )));
    }
    let groups: Vec<(PathBuf, Option<f32>)> = match &plan.limits {
        Some(limits) if limits.len() > 1 => limits
            .iter()
            .map(|&l| (out.join(format!("b{}", limit_label(l))), Some(l)))
            .collect(),
        _ => vec![(out.to_owned(), None)],
    };
    let mut tables = Vec::new();
    for (dir, limit) in groups {
        let dirs: Vec<PathBuf> = plan
            .cells
            .iter()
            .filter(|c| limit.is_none() || c.config.cost_limit == limit.map(CostLimits::from))
            .map(|c| plan.dir(c))
            .filter(|d| done.contains(d))
            .collect();
        if !dirs.is_empty() {
            tables.push((dir.clone(), compare::compare_command(&dirs, &dir)?));
        }
    }
    Ok(tables)
}

fn default_threads(jobs: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (cores / jobs.max(1)).max(1)
}

fn current_exe() -> Result<PathBuf, Error> {
    std::env::current_exe()
        .map_err(|e| Error::Sweep(format!("cannot find this executable's path: {e}")))
}

fn cmd_run(args: &RunArgs) -> Result<(), Error> {
    let plan = Plan::read(&args.plan)?;
    if let Some(key) = &args.cell {
        let cell = plan.cell(key)?;
        // A second handler cannot be installed; then Ctrl-C simply keeps its default.
        let _ = ctrlc::set_handler(crate::trainer::train::request_stop);
        let threads = args.threads.unwrap_or(0);
        return match local::run_cell(&plan, cell, threads, args.stop_after)? {
            local::CellOutcome::Busy => {
                eprintln!("{}: another process is training this cell", cell.id);
                std::process::exit(local::EXIT_BUSY);
            }
            outcome => {
                println!("{}: {outcome:?}", cell.id);
                Ok(())
            }
        };
    }
    let _ = ctrlc::set_handler(local::request_stop);
    let threads = args.threads.unwrap_or_else(|| default_threads(args.jobs));
    let report = local::run_local(&current_exe()?, &plan, args.jobs, threads)?;
    println!(
        "{} skipped (already done), {} finished, {} failed, {} unfinished",
        report.skipped.len(),
        report.finished.len(),
        report.failed.len(),
        report.unfinished.len()
    );
    println!("{}", status::totals(&status::status(&plan)));
    if report.failed.is_empty() {
        Ok(())
    } else {
        let list: Vec<String> = report
            .failed
            .iter()
            .map(|(id, why)| format!("{id} ({why})"))
            .collect();
        Err(Error::Sweep(format!(
            "{} cell(s) failed: {}",
            list.len(),
            list.join("; ")
        )))
    }
}

fn cmd_submit(args: &SubmitArgs) -> Result<(), Error> {
    let plan = Plan::read(&args.plan)?;
    let d = &plan.slurm;
    let options = slurm::SubmitOptions {
        partition: args.partition.clone().or_else(|| d.partition.clone()),
        cpus: args.cpus.or(d.cpus).unwrap_or(1).max(1),
        time: args.time.clone().or_else(|| d.time.clone()),
        max_parallel: args.max_parallel.or(d.max_parallel),
        dry_run: args.dry_run,
    };
    let s = slurm::submit(&current_exe()?, &plan, &options)?;
    if !s.stale.is_empty() {
        println!(
            "{} cell(s) not submitted: finished with another configuration than the plan's \
             (move their folders away to run them again; `appo sweep status` names the keys): {}",
            s.stale.len(),
            s.stale.join(", ")
        );
    }
    if !s.queued.is_empty() {
        println!(
            "{} cell(s) still queued or running from an earlier submission: {}",
            s.queued.len(),
            s.queued.join(", ")
        );
    }
    match (&s.dir, &s.job_id) {
        (None, _) => println!(
            "nothing to submit: {}",
            status::totals(&status::status(&plan))
        ),
        (Some(dir), None) => println!(
            "{} cell(s); not submitted (dry run): sbatch {}",
            s.cells.len(),
            dir.join("sweep.sbatch").display()
        ),
        (Some(dir), Some(id)) => {
            println!(
                "submitted job {id}: {} cell(s), cell list {}",
                s.cells.len(),
                dir.join("cells.txt").display()
            );
        }
    }
    Ok(())
}

/// Runs `appo sweep …`.
pub fn command(args: &SweepArgs) -> Result<(), Error> {
    match &args.command {
        SweepCommand::Run(a) => cmd_run(a),
        SweepCommand::Status(a) => {
            let plan = Plan::read(&a.plan)?;
            print!("{}", status::report(&status::status(&plan)));
            Ok(())
        }
        SweepCommand::Submit(a) => cmd_submit(a),
        SweepCommand::Table(a) => {
            let plan = Plan::read(&a.plan)?;
            let out = a.out.clone().unwrap_or_else(|| plan.out.join("table"));
            let statuses = status::status(&plan);
            for (dir, c) in table(&plan, &out)? {
                print!("{}", c.markdown);
                println!(
                    "written: {}\n",
                    ["table.md", "table.csv", "curves.svg"]
                        .map(|n| dir.join(n).display().to_string())
                        .join(", ")
                );
            }
            println!("{}", status::totals(&statuses));
            Ok(())
        }
    }
}
