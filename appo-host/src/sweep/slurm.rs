//! `appo sweep submit`: the unfinished cells of a plan as one Slurm job array.
//!
//! Each submission gets a folder `<out>/slurm/<n>/` (n = 1, 2, …) holding `cells.txt` (line
//! `i + 1` is the id of the cell array index `i` runs), the batch script `sweep.sbatch`,
//! `job_id` once `sbatch` accepted it, and Slurm's own per-task output `<i>.out` (its messages,
//! such as a time-limit cancellation). A task runs `appo sweep run PLAN --cell ID` and appends its
//! output to the cell's `sweep.log`, as a local sweep does; the run folders must be on a file
//! system the nodes share. Cells that are done, running, or still queued by an earlier
//! submission (asked of `squeue`) are not submitted again, nor are stale ones (finished with
//! another configuration: their jobs would only fail).

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::plan::Plan;
use super::status::{self, LOG_FILE, State};
use crate::trainer::{Error, io_error};

/// How to submit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SubmitOptions {
    /// `--partition`; `None`: the cluster's default.
    pub partition: Option<String>,
    /// `--cpus-per-task`, also each cell's rollout threads.
    pub cpus: u32,
    /// `--time`; `None`: the partition's default.
    pub time: Option<String>,
    /// Tasks running at once (`%P`); `None`: no limit.
    pub max_parallel: Option<u32>,
    /// Write the files but do not call `sbatch`.
    pub dry_run: bool,
}

/// What a submission did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Submission {
    /// The submission's folder (`None` when nothing needed submitting).
    pub dir: Option<PathBuf>,
    /// The cells submitted, in array-index order.
    pub cells: Vec<String>,
    /// Cells not submitted because an earlier submission still has them queued or running.
    pub queued: Vec<String>,
    /// Cells not submitted because they finished with another configuration than the plan's
    /// (see [`State::Stale`]): a job would only fail on them.
    pub stale: Vec<String>,
    /// The job id `sbatch` gave (`None` for a dry run or an empty submission).
    pub job_id: Option<String>,
}

/// Quotes a string for a POSIX shell.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn path_str(path: &Path) -> Result<&str, Error> {
    path.to_str()
        .ok_or_else(|| Error::Sweep(format!("{} is not UTF-8", path.display())))
}

/// The batch script of a submission.
pub fn script(
    exe: &Path,
    plan: &Plan,
    dir: &Path,
    cells: usize,
    options: &SubmitOptions,
) -> Result<String, Error> {
    let name = plan
        .path
        .file_stem()
        .map_or_else(|| "sweep".into(), |s| s.to_string_lossy().into_owned());
    let mut array = format!("0-{}", cells.saturating_sub(1));
    if let Some(p) = options.max_parallel {
        array += &format!("%{p}");
    }
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name=appo-{name}\n");
    s += &format!("#SBATCH --array={array}\n");
    s += &format!("#SBATCH --cpus-per-task={}\n", options.cpus);
    s += "#SBATCH --ntasks=1\n";
    if let Some(p) = &options.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    if let Some(t) = &options.time {
        s += &format!("#SBATCH --time={t}\n");
    }
    s += &format!("#SBATCH --output={}/%a.out\n", path_str(dir)?);
    s += "# Written by `appo sweep submit`: array task i runs the cell on line i+1 of cells.txt.\n";
    s += "set -euo pipefail\n";
    s += &format!(
        "cell=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" {})\n",
        sh_quote(path_str(&dir.join("cells.txt"))?)
    );
    s += &format!("out={}\n", sh_quote(path_str(&plan.out)?));
    s += "mkdir -p \"$out/$cell\"\n";
    s += &format!("exec >>\"$out/$cell/{LOG_FILE}\" 2>&1\n");
    s += "echo \"== slurm job ${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID} on $(hostname)\"\n";
    s += &format!(
        "exec {} sweep run {} --cell \"$cell\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"\n",
        sh_quote(path_str(exe)?),
        sh_quote(path_str(&plan.path)?)
    );
    Ok(s)
}

/// Cells an earlier submission of this plan still has pending or running, per `squeue`.
fn queued_cells(slurm_dir: &Path) -> BTreeSet<String> {
    let mut queued = BTreeSet::new();
    let Ok(entries) = fs::read_dir(slurm_dir) else {
        return queued;
    };
    for entry in entries.flatten() {
        let dir = entry.path();
        let (Ok(job), Ok(cells)) = (
            fs::read_to_string(dir.join("job_id")),
            fs::read_to_string(dir.join("cells.txt")),
        ) else {
            continue;
        };
        let cells: Vec<&str> = cells.lines().collect();
        // `-r` lists each array task on its own line; `%K` is its index. A job Slurm has
        // forgotten (finished long ago) makes squeue fail or print nothing: no cell is queued.
        let Ok(out) = Command::new("squeue")
            .args(["-h", "-r", "-j", job.trim(), "-o", "%K"])
            .output()
        else {
            continue;
        };
        if !out.status.success() {
            continue;
        }
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            if let Some(id) = line.trim().parse::<usize>().ok().and_then(|i| cells.get(i)) {
                queued.insert((*id).to_owned());
            }
        }
    }
    queued
}

/// The next free `<out>/slurm/<n>` folder, created.
fn new_submission_dir(slurm_dir: &Path) -> Result<PathBuf, Error> {
    fs::create_dir_all(slurm_dir).map_err(io_error(slurm_dir))?;
    for n in 1.. {
        let dir = slurm_dir.join(n.to_string());
        match fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io_error(&dir)(e)),
        }
    }
    unreachable!("some number is free")
}

/// Writes (and unless `dry_run`, submits) a job array over the cells of `plan` that are not
/// done, running or queued. `exe` is the `appo` the nodes run.
pub fn submit(exe: &Path, plan: &Plan, options: &SubmitOptions) -> Result<Submission, Error> {
    let slurm_dir = plan.out.join("slurm");
    let queued_before = queued_cells(&slurm_dir);
    let mut cells = Vec::new();
    let mut queued = Vec::new();
    let mut stale = Vec::new();
    for s in status::status(plan) {
        match s.state {
            State::Done | State::Running => {}
            State::Stale => stale.push(s.id),
            _ if queued_before.contains(&s.id) => queued.push(s.id),
            _ => cells.push(s.id),
        }
    }
    if cells.is_empty() {
        return Ok(Submission {
            dir: None,
            cells,
            queued,
            stale,
            job_id: None,
        });
    }
    let dir = new_submission_dir(&slurm_dir)?;
    let list = dir.join("cells.txt");
    fs::write(&list, cells.join("\n") + "\n").map_err(io_error(&list))?;
    let script_path = dir.join("sweep.sbatch");
    let text = script(exe, plan, &dir, cells.len(), options)?;
    fs::write(&script_path, text).map_err(io_error(&script_path))?;
    let mut job_id = None;
    if !options.dry_run {
        let out = Command::new("sbatch")
            .arg("--parsable")
            .arg(&script_path)
            .output()
            .map_err(|e| {
                Error::Sweep(format!(
                    "cannot run sbatch ({e}); is Slurm installed? The script is {}",
                    script_path.display()
                ))
            })?;
        if !out.status.success() {
            return Err(Error::Sweep(format!(
                "sbatch {} failed: {}",
                script_path.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        // `--parsable` prints `id` or `id;cluster`.
        let text = String::from_utf8_lossy(&out.stdout);
        let id = text.trim().split(';').next().unwrap_or_default().to_owned();
        let path = dir.join("job_id");
        fs::write(&path, format!("{id}\n")).map_err(io_error(&path))?;
        job_id = Some(id);
    }
    Ok(Submission {
        dir: Some(dir),
        cells,
        queued,
        stale,
        job_id,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn script_runs_the_listed_cell() {
        let plan = Plan::parse(
            "tasks = [\"bandit\"]\nalgos = [\"appo\", \"pdo\"]\nseeds = [0, 1]\n",
            Path::new("/p/it's.toml"),
        )
        .unwrap();
        let options = SubmitOptions {
            partition: Some("cpu".into()),
            cpus: 2,
            time: Some("1:00:00".into()),
            max_parallel: Some(3),
            dry_run: true,
        };
        let s = script(
            Path::new("/bin/appo"),
            &plan,
            Path::new("/p/s/1"),
            4,
            &options,
        )
        .unwrap();
        for line in [
            "#SBATCH --array=0-3%3\n",
            "#SBATCH --cpus-per-task=2\n",
            "#SBATCH --partition=cpu\n",
            "#SBATCH --time=1:00:00\n",
            "#SBATCH --output=/p/s/1/%a.out\n",
            "cell=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" '/p/s/1/cells.txt')\n",
            "exec '/bin/appo' sweep run '/p/it'\\''s.toml' --cell \"$cell\"",
        ] {
            assert!(s.contains(line), "{line}\n{s}");
        }
        let no_limits = SubmitOptions {
            partition: None,
            time: None,
            max_parallel: None,
            ..options
        };
        let s = script(
            Path::new("/bin/appo"),
            &plan,
            Path::new("/p/s/1"),
            4,
            &no_limits,
        )
        .unwrap();
        assert!(s.contains("--array=0-3\n") && !s.contains("--partition") && !s.contains("--time"));
    }
}
