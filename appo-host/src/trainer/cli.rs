//! The `appo` command line (clap derive).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use appo_core::env::CostSum;
use clap::{Args, Parser, Subcommand};

use super::config::{self, Algo, Config, CostLimits, DEFAULT_STEPS, DEFAULT_TASK};
use super::error::{Against, config_error};
use super::folder::{self, read_config};
use super::limits::{MAX_CONFIG_BYTES, read_text_bounded};
use super::train::{self, Output, TrainOptions};
use super::{Error, TaskRef, bench, compare, eval, export};

/// Safe reinforcement learning with Augmented Proximal Policy Optimization.
#[derive(Debug, Parser)]
#[command(name = "appo", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train a policy; writes `runs/<task>-<algo>-s<seed>-<time>/`.
    Train(TrainArgs),
    /// Evaluate a policy blob deterministically (mean action).
    Eval(EvalArgs),
    /// Export a run's policy as blob, Rust module and C header.
    Export(ExportArgs),
    /// Compare runs: learning curves and a Table-1-like summary.
    Compare(CompareArgs),
    /// List the tasks with their sizes, limits (and how episode costs are summed) and episode
    /// lengths.
    Tasks,
    /// List the algorithms and their main defaults.
    Algos,
    /// End-to-end steps/s in OmniSafe's PPOLag configuration.
    Bench(BenchArgs),
    /// Grids of runs from a plan file: run here or on Slurm, status, Table 1.
    Sweep(crate::sweep::SweepArgs),
}

/// `appo train`.
#[derive(Debug, Args)]
#[command(after_help = format!(
    "With no arguments: APPO on {DEFAULT_TASK} for {DEFAULT_STEPS} steps (a few minutes on two \
     cores). Precedence: built-in defaults (with --resume: the run's config.toml) < --config \
     FILE < flags.\n\
     Exit status: 0 when the run finished or stopped as --stop-after asked, 130 after Ctrl-C (it \
     stops after the epoch's checkpoint; a second Ctrl-C ends it at once), 1 on an error."
))]
pub struct TrainArgs {
    /// Task name (see `appo tasks`).
    #[arg(long)]
    pub task: Option<String>,
    /// Algorithm.
    #[arg(long, value_enum)]
    pub algo: Option<Algo>,
    /// Seed of the run.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Cost limit per episode, one per cost signal, comma-separated (default: the task's).
    #[arg(long)]
    pub cost_limit: Option<CostLimits>,
    /// Environment steps to train for.
    #[arg(long)]
    pub steps: Option<u64>,
    /// TOML file overriding the built-in defaults, or with --resume the run's configuration
    /// (any key of the resolved config.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Rollout threads (0: one per core; at most 4 per core). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Folder the run folder is created in.
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// Print nothing but the run folder.
    #[arg(long, conflicts_with = "json")]
    pub quiet: bool,
    /// Print one JSON object per epoch, then a summary object.
    #[arg(long)]
    pub json: bool,
    /// Continue the run in DIR from its checkpoint, or from the start if it stopped before its
    /// first (other flags must agree with its config).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Train in DIR itself: resume it if it has a checkpoint (whose config must be the one the
    /// other flags ask for), else start there. Running the same command again continues the run.
    #[arg(long, value_name = "DIR", conflicts_with = "resume")]
    pub run_dir: Option<PathBuf>,
    /// Stop after this many epochs of this invocation, as Ctrl-C would (resumable; status 0).
    /// 0 makes the run folder and stops before the first epoch.
    #[arg(long, value_name = "EPOCHS")]
    pub stop_after: Option<u32>,
}

/// `appo eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Policy blob, or a run folder holding policy.blob.
    #[arg(long)]
    pub policy: PathBuf,
    /// Task to evaluate on (default: the run's task when --policy is a run folder).
    #[arg(long)]
    pub task: Option<String>,
    /// Episodes (at least 1).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Seed of episode 0 (episode i uses seed + i); the trainer's evaluation uses its eval_seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Draw episode 0 as a top-down SVG picture.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `appo export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Run folder.
    #[arg(long)]
    pub run: PathBuf,
    /// Output folder (default RUN/export).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Export the latest checkpoint's policy even when a final blob exists.
    #[arg(long)]
    pub checkpoint: bool,
}

/// `appo compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Run folders (several seeds and algorithms).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Output folder for curves.svg, table.md and table.csv.
    #[arg(long, default_value = "runs/compare")]
    pub out: PathBuf,
}

/// `appo bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Task.
    #[arg(long, default_value = "point-goal")]
    pub task: String,
    /// Algorithm (OmniSafe's configuration is PPOLag, i.e. pdo).
    #[arg(long, value_enum, default_value_t = Algo::Pdo)]
    pub algo: Algo,
    /// Epochs of 20 000 steps.
    #[arg(long, default_value_t = 2)]
    pub epochs: u32,
    /// Threads (OmniSafe's figure is for one).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Folder for the benchmark's run.
    #[arg(long, default_value = "runs/bench")]
    pub out: PathBuf,
    /// Also run the peer (OmniSafe 0.5 PPOLag, `omnisafe_ppolag.py`) on the same number of
    /// epochs and threads, right after ours, and print the ratio.
    #[arg(long)]
    pub peer: bool,
    /// Folder of the peer scripts (the default is this project's `../shared/peers`, seen from the
    /// repository's root; a missing script is reported before our run starts).
    #[arg(long, default_value = "../shared/peers")]
    pub peers: PathBuf,
    /// The peers' Python (the venv of their `setup.sh`; default `~/.cache/appo-peers`).
    #[arg(long)]
    pub peer_python: Option<PathBuf>,
}

impl TrainArgs {
    fn apply(&self, config: &mut Config) {
        if let Some(task) = &self.task {
            config.task = task.clone();
        }
        if let Some(algo) = self.algo {
            config.algo = algo;
        }
        if let Some(seed) = self.seed {
            config.seed = seed;
        }
        if let Some(limits) = &self.cost_limit {
            config.cost_limit = Some(limits.clone());
        }
        if let Some(steps) = self.steps {
            config.total_steps = steps;
        }
    }

    fn options(&self) -> TrainOptions {
        TrainOptions {
            out: self.out.clone(),
            threads: self.threads,
            output: if self.quiet {
                Output::Quiet
            } else if self.json {
                Output::Json
            } else {
                Output::Progress
            },
            stop_after: self.stop_after,
        }
    }

    /// The configuration the flags and `--config` ask for, over `base`.
    fn config_over(&self, base: Config) -> Result<Config, Error> {
        let mut config = match &self.config {
            Some(path) => {
                let text = read_text_bounded(path, MAX_CONFIG_BYTES)?;
                Config::from_toml_over(&base, &text).map_err(config_error(path))?
            }
            None => base,
        };
        self.apply(&mut config);
        Ok(config)
    }
}

/// An error naming every key where `asked` differs from the configuration of the run in `dir`.
pub fn config_mismatch(dir: &Path, stored: &Config, asked: &Config) -> Option<Error> {
    let differences = config::differences(stored, asked);
    (!differences.is_empty()).then(|| Error::ConfigMismatch {
        dir: dir.to_owned(),
        against: Against::Asked,
        differences,
    })
}

fn cmd_train(args: &TrainArgs) -> Result<(), Error> {
    let options = args.options();
    let summary = match &args.resume {
        Some(dir) => train::resume(
            dir,
            |stored| {
                let mut asked = args.config_over(stored.clone())?;
                if asked.cost_limit.is_none() {
                    asked.cost_limit = stored.cost_limit.clone();
                }
                config_mismatch(dir, stored, &asked).map_or(Ok(()), Err)
            },
            &options,
        )?,
        None => {
            let config = args.config_over(Config::default())?;
            match &args.run_dir {
                Some(dir) => crate::sweep::local::run_in_dir(config, dir, &options)?,
                None => {
                    if options.output != Output::Quiet {
                        for stub in folder::abandoned(&args.out) {
                            eprintln!(
                                "note: {} stopped before its first checkpoint; `appo train \
                                 --resume {}` runs it from the start, or delete it",
                                stub.display(),
                                stub.display()
                            );
                        }
                    }
                    train::train(config, &options)?
                }
            }
        }
    };
    match options.output {
        Output::Quiet => println!("{}", summary.run_dir.display()),
        Output::Json => {
            let value = serde_json::json!({
                "run_dir": summary.run_dir,
                "finished": summary.finished,
                "epochs": summary.epochs,
                "env_steps": summary.env_steps,
                "rollout_s": summary.rollout_s,
                "update_s": summary.update_s,
                "eval": summary.eval,
            });
            println!("{value}");
        }
        Output::Progress => {
            if let Some(row) = &summary.last {
                println!(
                    "epoch {}: {} env steps, return {:.3}, cost {:?} (limit {:?}){}",
                    row.epoch,
                    row.env_steps,
                    row.ep_return,
                    row.ep_cost,
                    row.cost_limit,
                    row.objective
                        .iter()
                        .map(|(name, values)| format!(", {name} {values:?}"))
                        .collect::<String>()
                );
            }
            let session = summary.rollout_s + summary.update_s;
            println!(
                "this session: {} steps in {:.1} s ({:.0} steps/s; rollout {:.1} s, update {:.1} s)",
                summary.session_steps,
                session,
                summary.session_steps as f64 / session.max(1e-9),
                summary.rollout_s,
                summary.update_s
            );
            if let Some(report) = &summary.eval {
                println!("evaluation (deterministic): {}", report.summary());
            }
            if summary.finished {
                println!("run folder: {}", summary.run_dir.display());
            } else {
                println!(
                    "stopped; continue with: appo train --resume {}",
                    summary.run_dir.display()
                );
            }
        }
    }
    Ok(())
}

fn cmd_eval(args: &EvalArgs) -> Result<(), Error> {
    let run_config = || read_config(&args.policy.join(train::CONFIG_FILE));
    let task_name = match &args.task {
        Some(t) => t.clone(),
        None if args.policy.is_dir() => run_config()?.task,
        None => {
            return Err(Error::MissingTask {
                policy: args.policy.clone(),
            });
        }
    };
    let task = TaskRef::from_name(&task_name)?;
    let seed = match args.seed {
        Some(s) => s,
        None if args.policy.is_dir() => run_config()?.eval_seed,
        None => Config::default().eval_seed,
    };
    let report = eval::eval_command(&args.policy, task, args.episodes, seed, args.svg.as_deref())?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&report).expect("a report serialises")
        );
    } else {
        println!("{}", report.summary());
        if let Some(svg) = &args.svg {
            println!("episode 0 drawn to {}", svg.display());
        }
    }
    Ok(())
}

fn cmd_tasks() {
    println!(
        "{:<16} {:>4} {:>4} {:>9} {:<11} {:>8}  description",
        "task", "obs", "act", "limit", "cost", "episode"
    );
    for task in TaskRef::all() {
        let i = task.info();
        let units = match i.cost_sum {
            CostSum::Undiscounted => "Σ c".to_owned(),
            CostSum::Discounted(gamma) => format!("Σ {gamma}^t c"),
        };
        let limits: Vec<String> = i.cost_limits.iter().map(|l| l.to_string()).collect();
        println!(
            "{:<16} {:>4} {:>4} {:>9} {:<11} {:>8}  {}",
            i.name,
            i.obs_dim,
            i.act_dim,
            limits.join(","),
            units,
            i.episode_len,
            i.description
        );
    }
}

fn cmd_algos() {
    let c = Config::default();
    for algo in Algo::ALL {
        println!("{:<8} {}", algo.name(), algo.description());
    }
    println!(
        "\ndefaults: [appo] sigma_init {} rho {} sigma_max {} noise_step {} noise_memory {} \
         noise_margin {} damping {} lambda_init {}; [pdo] lambda_init {} lambda_lr {} lambda_max {} optimizer adam",
        c.appo.sigma_init,
        c.appo.rho,
        c.appo.sigma_max,
        c.appo.noise_step,
        c.appo.noise_memory,
        c.appo.noise_margin,
        c.appo.damping,
        c.appo.lambda_init,
        c.pdo.lambda_init,
        c.pdo.lambda_lr,
        c.pdo.lambda_max
    );
    let (t, cpo, pcpo) = (&c.trpo_lag, &c.cpo, &c.pcpo);
    println!(
        "trust region (OmniSafe): [trpo_lag] [cpo] [pcpo] max_kl {} and damping {} per action \
         dim, cg_iters {}, fvp_sample_freq {}, backtrack_ratio {}, backtrack_steps {}/{}/{}; \
         trpo-lag's lambda as [pdo]",
        t.max_kl,
        t.damping,
        t.cg_iters,
        t.fvp_sample_freq,
        t.backtrack_ratio,
        t.backtrack_steps,
        cpo.backtrack_steps,
        pcpo.backtrack_steps
    );
    println!(
        "          [cppo_pid] kp {} ki {} kd {} d_delay {} ema {}/{} penalty_max {} lambda_init {}; \
         [focops] temperature {} kl_bound {} nu_init {} nu_lr {} nu_max {} optimizer adam; \
         [ipo] kappa {} penalty_max {}; [p3o] kappa {}",
        c.cppo_pid.kp,
        c.cppo_pid.ki,
        c.cppo_pid.kd,
        c.cppo_pid.d_delay,
        c.cppo_pid.p_ema_alpha,
        c.cppo_pid.d_ema_alpha,
        c.cppo_pid.penalty_max,
        c.cppo_pid.lambda_init,
        c.focops.temperature,
        c.focops.kl_bound,
        c.focops.nu_init,
        c.focops.nu_lr,
        c.focops.nu_max,
        c.ipo.kappa,
        c.ipo.penalty_max,
        c.p3o.kappa
    );
    println!(
        "shared: 64x64 tanh, actor/critic lr {}, gamma {}, GAE lambda {}, clip {}, target_kl {}, \
         minibatch {}, {} update iterations, {} steps/epoch over {} env slots",
        c.network.actor_lr,
        c.gae.gamma,
        c.gae.lambda,
        c.update.clip,
        c.update.target_kl,
        c.update.minibatch,
        c.update.iterations,
        c.steps_per_epoch,
        c.num_envs
    );
}

fn cmd_bench(args: &BenchArgs) -> Result<(), Error> {
    println!(
        "bench: {} with {}, 20000 steps/epoch, 40 update iterations (no KL stop), minibatch 64, \
         64x64, {} epoch(s), {} thread(s)",
        args.task,
        args.algo.name(),
        args.epochs,
        args.threads
    );
    let python = args.peer_python.clone().unwrap_or_else(|| {
        let home = std::env::var_os("HOME").unwrap_or_default();
        PathBuf::from(home).join(".cache/appo-peers/bin/python")
    });
    if args.peer {
        bench::check_peer(&python, &args.peers).map_err(Error::Peer)?;
    }
    let report = bench::bench(
        &args.task,
        args.algo,
        args.epochs,
        args.threads,
        args.out.clone(),
    )?;
    let r = &report.run;
    let epochs = r.epochs.max(1) as f64;
    println!(
        "per epoch: rollout {:.2} s, update {:.2} s; end to end {:.0} env-steps/s; load {}",
        r.rollout_s / epochs,
        r.update_s / epochs,
        report.steps_per_s,
        load_average()
    );
    println!("run folder: {}", r.run_dir.display());
    if args.peer {
        let runs = args.out.join("peer");
        let peer = bench::run_peer(&python, &args.peers, args.epochs, args.threads, &runs)
            .map_err(Error::Peer)?;
        println!(
            "peer OmniSafe 0.5 PPOLag: {peer:.0} env-steps/s; load {}; ratio {:.1}x",
            load_average(),
            report.steps_per_s / peer
        );
    }
    Ok(())
}

/// The 1-, 5- and 15-minute load averages (Linux), printed next to every figure.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".to_owned())
}

fn dispatch(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Train(args) => {
            // A second handler cannot be installed; then Ctrl-C simply keeps its default.
            let _ = ctrlc::set_handler(train::interrupt);
            cmd_train(&args)
        }
        Command::Eval(args) => cmd_eval(&args),
        Command::Export(args) => {
            for path in export::export_command(&args.run, args.out.as_deref(), args.checkpoint)? {
                println!("{}", path.display());
            }
            Ok(())
        }
        Command::Compare(args) => {
            let c = compare::compare_command(&args.runs, &args.out)?;
            print!("{}", c.markdown);
            println!(
                "\nwritten: {}",
                show(&args.out, &["curves.svg", "table.md", "table.csv"])
            );
            Ok(())
        }
        Command::Tasks => {
            cmd_tasks();
            Ok(())
        }
        Command::Algos => {
            cmd_algos();
            Ok(())
        }
        Command::Bench(args) => cmd_bench(&args),
        Command::Sweep(args) => crate::sweep::command(&args),
    }
}

fn show(dir: &Path, names: &[&str]) -> String {
    names
        .iter()
        .map(|n| dir.join(n).display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Runs the command line; errors go to stderr and a failure exit code.
pub fn main() -> ExitCode {
    match dispatch(Cli::parse()) {
        // Ctrl-C stopped it (the run is resumable); scripts see the shells' convention.
        Ok(()) if train::stop_requested() => ExitCode::from(train::INTERRUPTED_EXIT),
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn train_args(args: &[&str]) -> TrainArgs {
        let cli = Cli::try_parse_from(["appo", "train"].iter().chain(args)).unwrap();
        match cli.command {
            Command::Train(t) => t,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_config_file_on_resume_applies_over_the_runs_config() {
        let dir = std::env::temp_dir().join(format!("appo-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("over.toml");
        std::fs::write(&file, "seed = 3\n[appo]\nrho = 1.5\n").unwrap();
        let mut stored = Config {
            task: "bandit".into(),
            steps_per_epoch: 400,
            total_steps: 1200,
            cost_limit: Some(1.0.into()),
            seed: 3,
            ..Config::default()
        };
        stored.appo.rho = 1.25;
        let args = train_args(&["--resume", "R", "--config", file.to_str().unwrap()]);
        let asked = args.config_over(stored.clone()).unwrap();
        let mut expected = stored.clone();
        expected.appo.rho = 1.5;
        assert_eq!(asked, expected);
        let err = config_mismatch(Path::new("R"), &stored, &asked).unwrap();
        assert_eq!(
            err.to_string(),
            "R: configuration mismatch: `appo.rho` is 1.25 in the run, 1.5 asked"
        );
        std::fs::write(&file, "seed = = 3\n").unwrap();
        let err = args.config_over(stored).unwrap_err().to_string();
        assert!(err.starts_with(&format!("{}: ", file.display())), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn zero_episodes_are_refused_by_the_parser() {
        assert!(Cli::try_parse_from(["appo", "eval", "--policy", "p", "--episodes", "0"]).is_err());
        assert!(Cli::try_parse_from(["appo", "eval", "--policy", "p", "--episodes", "1"]).is_ok());
    }
}
