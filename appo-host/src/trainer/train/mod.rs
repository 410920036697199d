//! The training loop: rollouts over fixed environment slots, one update per epoch, a row of
//! metrics and a checkpoint after each.
//!
//! # Determinism
//! An epoch of `steps_per_epoch` samples is split into `num_envs` contiguous segments of the
//! sample storage, one per *slot*. Slot `e` of epoch `k` has its own task instance, its own
//! action RNG seeded from `(seed, k, e)` and its own sequence of episode seeds, and every one of
//! its episodes starts from `reset` (the episode running when the segment fills is cut and
//! bootstrapped). Slots run on a pool of `threads` threads, but nothing a slot computes depends
//! on which thread runs it or when. Their episode logs and raw-observation statistics are then
//! merged in slot order, the statistics are folded into the running normaliser once (the
//! policy saw one frozen normaliser for the whole epoch), advantages are normalised over the
//! whole storage, and one update runs on it with the update RNG. So the thread count changes
//! wall-clock time only, and since no environment state crosses an epoch boundary, a checkpoint
//! between epochs holds the whole state of the run: resuming gives the same bits.
//!
//! The rooms (private modules): `slots` (the parallel rollout, the core's `Collector`),
//! `objectives` (the objective a config names, its state and metrics: [`make_objective`]),
//! `agent` (fresh networks and the deployable policy: [`fresh_agent`], [`deployed`]), `seeds`
//! (the random streams), `run_dir` (run folders), `stop` (Ctrl-C: [`request_stop`]),
//! `progress` (the bar); this file holds the entry points and the epoch loop.

mod agent;
mod objectives;
mod progress;
mod row;
mod run_dir;
mod seeds;
mod slots;
mod stop;

pub use agent::{blob_bytes, deployed, fresh_agent, normalizer};
pub use objectives::make_objective;
pub use progress::Output;
pub use stop::{FIRST_INTERRUPT_NOTICE, INTERRUPTED_EXIT, interrupt, request_stop, stop_requested};

use objectives::{objective_metrics, objective_state};
use progress::{progress_bar, show_progress};
use row::{Timing, epoch_row};
use run_dir::{append_line, new_run_dir};
use seeds::{STREAM_UPDATE, derive_seed};
use slots::{RayonJoin, Slots, segment_lengths};
use stop::STOP;

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Instant;

use appo_core::epoch::{EpochConfig, EpochError, Horizon, epoch};

use appo_core::normalize::RunningStats;
use appo_core::objective::Objective;
use appo_core::rng::Rng;
use appo_core::rollout::Sample;
use appo_core::update::WorkspaceBuf;

use super::checkpoint::{self, TrainState};
use super::config::{Config, CostLimits};
use super::error::checkpoint_error;
use super::eval::{EvalReport, evaluate};
use super::limits::{self, check_training_memory};
use super::lock::RunLock;
use super::metrics::{self, Row};
use super::{Error, HIDDEN, TaskRef, folder, io_error, plot};
use crate::kernels::{Detected, HardwareFused};
use crate::tasks::{Task, TaskFn};

/// File name of the resolved configuration in a run folder.
pub const CONFIG_FILE: &str = "config.toml";
/// File name of the final policy blob in a run folder.
pub const BLOB_FILE: &str = "policy.blob";
/// File name of the final evaluation in a run folder.
pub const EVAL_FILE: &str = "eval.json";
/// File name of the learning-curve figure in a run folder.
pub const CURVES_FILE: &str = "curves.svg";

/// Seconds between redraws of the learning-curve figure during a run.
const PLOT_INTERVAL_S: u64 = 30;

/// How to run, beside the configuration (nothing here changes the results).
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Folder new run folders are created in.
    pub out: PathBuf,
    /// Rollout threads; 0 means one per core.
    pub threads: usize,
    /// Progress reporting.
    pub output: Output,
    /// Stop (as on Ctrl-C, after a checkpoint) once this many epochs ran in this invocation.
    pub stop_after: Option<u32>,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            out: PathBuf::from("runs"),
            threads: 0,
            output: Output::Progress,
            stop_after: None,
        }
    }
}

/// What a run did.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// The run folder.
    pub run_dir: PathBuf,
    /// Epochs completed (over all sessions of the run).
    pub epochs: u32,
    /// True when the run reached its step budget (false: stopped early, resumable).
    pub finished: bool,
    /// Environment steps completed.
    pub env_steps: u64,
    /// Seconds of rollouts in this session.
    pub rollout_s: f64,
    /// Seconds of updates in this session.
    pub update_s: f64,
    /// Environment steps in this session.
    pub session_steps: u64,
    /// The last epoch's metrics.
    pub last: Option<Row>,
    /// The final evaluation (finished runs only).
    pub eval: Option<EvalReport>,
}

/// Starts a new run of `config` (validated and resolved here) in a fresh folder under
/// `options.out`.
pub fn train(config: Config, options: &TrainOptions) -> Result<RunSummary, Error> {
    let config = resolve(config)?;
    limits::check_threads(options.threads)?;
    let dir = new_run_dir(&options.out, &config)?;
    start_in(config, dir, options)
}

/// Starts a new run of `config` (validated and resolved here) in `dir`, created if absent
/// (`options.out` is not used). Files of an earlier start in `dir` are overwritten: callers resume
/// a folder that has a checkpoint instead (see `appo train --run-dir`).
pub fn train_in_dir(
    config: Config,
    dir: &Path,
    options: &TrainOptions,
) -> Result<RunSummary, Error> {
    let config = resolve(config)?;
    limits::check_threads(options.threads)?;
    fs::create_dir_all(dir).map_err(io_error(dir))?;
    start_in(config, dir.to_owned(), options)
}

fn start_in(config: Config, dir: PathBuf, options: &TrainOptions) -> Result<RunSummary, Error> {
    let lock = RunLock::acquire_new(&dir)?;
    let text = config.to_toml();
    let path = dir.join(CONFIG_FILE);
    fs::write(&path, text).map_err(io_error(&path))?;
    let job = Job {
        config,
        dir,
        options: options.clone(),
        checkpoint: None,
        _lock: lock,
    };
    on_big_stack(job)
}

/// Continues the run in `dir` from its checkpoint (from epoch 0 when it has none yet). `check`
/// sees the run's configuration and rejects it when it is not what the caller asked for.
pub fn resume(
    dir: &Path,
    check: impl FnOnce(&Config) -> Result<(), Error>,
    options: &TrainOptions,
) -> Result<RunSummary, Error> {
    limits::check_threads(options.threads)?;
    if !folder::is_run(dir) {
        return Err(Error::NotARun {
            dir: dir.to_owned(),
        });
    }
    let lock = RunLock::acquire(dir)?;
    let run = folder::load(dir)?;
    check(&run.config)?;
    check_memory(&run.config)?;
    let job = Job {
        config: run.config,
        dir: dir.to_owned(),
        options: options.clone(),
        checkpoint: run.checkpoint,
        _lock: lock,
    };
    on_big_stack(job)
}

/// Validates `config` and fills in the task's cost limit.
pub fn resolve(mut config: Config) -> Result<Config, Error> {
    let task = TaskRef::from_name(&config.task)?;
    config
        .cost_limit
        .get_or_insert_with(|| CostLimits(task.info().cost_limits.to_vec()));
    config.validate()?;
    check_memory(&config)?;
    Ok(config)
}

/// Refuses a valid `config` whose run would not fit in the available memory.
fn check_memory(config: &Config) -> Result<(), Error> {
    let task = TaskRef::from_name(&config.task)?;
    task.run(CheckMemory(config))
}

struct CheckMemory<'a>(&'a Config);

impl TaskFn for CheckMemory<'_> {
    type Output = Result<(), Error>;
    fn call<E: Task<OBS, ACT, M>, const OBS: usize, const ACT: usize, const M: usize>(
        self,
    ) -> Self::Output {
        check_training_memory::<E, OBS, ACT, M>(self.0)
    }
}

struct Job {
    config: Config,
    dir: PathBuf,
    options: TrainOptions,
    checkpoint: Option<Vec<u8>>,
    // Held until the run ends.
    _lock: RunLock,
}

/// Networks and their optimiser states are large fixed-size values; build and move them on a
/// thread with room for them whatever thread the caller runs on (a test harness thread has 2 MiB).
fn on_big_stack(job: Job) -> Result<RunSummary, Error> {
    std::thread::Builder::new()
        .name("appo-train".into())
        .stack_size(256 << 20)
        .spawn(move || {
            let task = TaskRef::from_name(&job.config.task)?;
            task.run(RunJob(&job))
        })
        .map_err(|source| Error::Thread {
            what: "training",
            source,
        })?
        .join()
        .unwrap_or(Err(Error::Panicked { what: "training" }))
}

struct RunJob<'a>(&'a Job);

impl TaskFn for RunJob<'_> {
    type Output = Result<RunSummary, Error>;
    fn call<E: Task<OBS, ACT, M>, const OBS: usize, const ACT: usize, const M: usize>(
        self,
    ) -> Self::Output {
        run::<E, OBS, ACT, M>(self.0)
    }
}

/// The run's state before its next epoch: the checkpoint's (restoring the objective's state
/// into `objective`), or a fresh one from the seed.
fn starting_state<const OBS: usize, const ACT: usize, const M: usize>(
    job: &Job,
    objective: &mut dyn Objective<M>,
) -> Result<TrainState<OBS, ACT, M>, Error> {
    let config = &job.config;
    let path = job.dir.join(checkpoint::FILE_NAME);
    Ok(match &job.checkpoint {
        Some(bytes) => {
            let state = checkpoint::decode::<OBS, ACT, M>(bytes, fresh_agent(config))
                .map_err(checkpoint_error(&path))?
                .1;
            state
                .objective
                .restore(objective)
                .map_err(checkpoint_error(&path))?;
            state
        }
        None => TrainState {
            agent: fresh_agent(config),
            objective: objective_state(objective)?,
            obs_stats: RunningStats::new(),
            update_rng: Rng::new(derive_seed(&[config.seed, STREAM_UPDATE])).state(),
            epoch: 0,
            env_steps: 0,
        },
    })
}

fn run<E: Task<OBS, ACT, M>, const OBS: usize, const ACT: usize, const M: usize>(
    job: &Job,
) -> Result<RunSummary, Error> {
    let config = &job.config;
    let dir = &job.dir;
    let options = &job.options;
    let mut objective = make_objective(config)?;
    let mut state = starting_state::<OBS, ACT, M>(job, &mut *objective)?;
    let metrics_path = dir.join(metrics::FILE_NAME);
    // The header is the run's own: the objective names its metrics, one column per cost.
    let header = Row::template(M, objective_metrics(&*objective)).header();
    let wall_before = if job.checkpoint.is_none() {
        fs::write(&metrics_path, header + "\n").map_err(io_error(&metrics_path))?;
        0.0
    } else {
        metrics::truncate(&metrics_path, state.epoch, &header)?
    };

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.threads)
        .stack_size(16 << 20)
        .build()
        .map_err(Error::Pool)?;
    let total_epochs = config.epochs();
    let segments = segment_lengths(config.steps_per_epoch, config.num_envs);
    let mut envs: Vec<E> = (0..config.num_envs).map(|_| E::new()).collect();
    let mut storage = limits::filled_vec(config.steps_per_epoch, Sample::ZERO, "steps_per_epoch")?;
    let mut memory = WorkspaceBuf::<OBS, HIDDEN, ACT, M>::for_objective(
        config.steps_per_epoch,
        config.update.minibatch,
        &*objective,
    );
    let epoch_config = EpochConfig {
        limits: config.limits::<M>()?,
        horizon: Horizon::Measured {
            sum: envs[0].cost_sum(),
            max_steps: envs[0].max_episode_steps(),
        },
        update: config.update_config(),
    };

    let bar = progress_bar(options, total_epochs, state.epoch);
    let started = Instant::now();
    let mut last_plot = started;
    let mut summary = RunSummary {
        run_dir: dir.clone(),
        epochs: state.epoch,
        finished: false,
        env_steps: state.env_steps,
        rollout_s: 0.0,
        update_s: 0.0,
        session_steps: 0,
        last: None,
        eval: None,
    };
    let mut session_epochs = 0u32;
    // `--stop-after 0`: the folder is made (and resumable), no epoch runs.
    if options.stop_after == Some(0) && state.epoch < total_epochs {
        bar.abandon();
        return Ok(summary);
    }
    while state.epoch < total_epochs {
        let epoch_start = Instant::now();
        let mut slots = Slots {
            envs: &mut envs,
            segments: &segments,
            pool: &pool,
            normalizer: normalizer(config, &state.obs_stats),
            gae: config.gae_config(),
            seed: config.seed,
            epoch: state.epoch as u64,
            raw_stats: RunningStats::new(),
            rollout_s: 0.0,
        };
        let mut rng = Rng::from_state(state.update_rng);
        // The schedule is a function of the epoch alone, so a resumed run continues it exactly.
        state.agent.policy_opt.config.lr = config.actor_lr_at(state.epoch);
        // With two pool threads the update runs whole epochs of two networks at a time
        // (appo_core::update::Join::threads); the bits do not depend on it. The kernels are the
        // widest copy this CPU runs, with fused multiply-adds: the same bits on every copy
        // (crate::kernels), and cheaper than separate rounding (README, "Speed"); the device
        // never runs this update.
        let kernels = Detected::<HardwareFused>::best();
        let report = pool
            .install(|| {
                epoch(
                    &RayonJoin,
                    &kernels,
                    &mut slots,
                    &mut state.agent,
                    &mut *objective,
                    &mut storage,
                    &epoch_config,
                    &mut rng,
                    &mut memory.workspace(),
                )
            })
            .map_err(|e| match e {
                EpochError::Collect(e) => e,
                EpochError::Update(source) => Error::Update {
                    epoch: state.epoch + 1,
                    source,
                },
            })?;
        state.obs_stats.merge(&slots.raw_stats);
        let rollout_s = slots.rollout_s;
        state.update_rng = rng.state();
        state.objective = objective_state(&*objective)?;
        state.epoch += 1;
        state.env_steps += config.steps_per_epoch as u64;
        let update_s = epoch_start.elapsed().as_secs_f64() - rollout_s;
        let row = epoch_row(
            &report,
            &*objective,
            Timing {
                wall_s: wall_before + started.elapsed().as_secs_f64(),
                rollout_s,
                update_s,
                steps_per_s: config.steps_per_epoch as f64 / epoch_start.elapsed().as_secs_f64(),
            },
            (state.epoch, state.env_steps),
        );
        append_line(&metrics_path, &row.csv())?;
        summary.rollout_s += rollout_s;
        summary.update_s += update_s;
        summary.session_steps += config.steps_per_epoch as u64;
        session_epochs += 1;

        let last = state.epoch == total_epochs;
        let stop =
            STOP.load(Ordering::SeqCst) || options.stop_after.is_some_and(|n| session_epochs >= n);
        if last || stop || state.epoch % config.checkpoint_every == 0 {
            let path = dir.join(checkpoint::FILE_NAME);
            checkpoint::write_atomic(&path, &checkpoint::encode(config, &state))
                .map_err(io_error(&path))?;
        }
        // The figure is for watching a long run; redrawing it every epoch would cost more than
        // a small epoch.
        if stop || last_plot.elapsed().as_secs() >= PLOT_INTERVAL_S {
            plot::learning_curves(&metrics_path, &dir.join(CURVES_FILE), &config.task)?;
            last_plot = Instant::now();
        }
        show_progress(options.output, &bar, &row, state.epoch);
        summary.epochs = state.epoch;
        summary.env_steps = state.env_steps;
        summary.last = Some(row);
        if stop && !last {
            bar.abandon_with_message(format!(
                "stopped after epoch {}; continue with `appo train --resume {}`",
                state.epoch,
                dir.display()
            ));
            return Ok(summary);
        }
    }
    bar.finish();
    finish::<E, OBS, ACT, M>(config, dir, &state, summary)
}

/// The end of a finished run: the final blob, its deterministic evaluation and the figure.
fn finish<E: Task<OBS, ACT, M>, const OBS: usize, const ACT: usize, const M: usize>(
    config: &Config,
    dir: &Path,
    state: &TrainState<OBS, ACT, M>,
    mut summary: RunSummary,
) -> Result<RunSummary, Error> {
    let metrics_path = dir.join(metrics::FILE_NAME);
    let policy = deployed::<E, OBS, ACT, M>(config, state);
    let path = dir.join(BLOB_FILE);
    checkpoint::write_atomic(&path, &blob_bytes(&policy)).map_err(io_error(&path))?;
    let report = evaluate::<E, OBS, ACT, M>(&policy, config.eval_episodes, config.eval_seed)?;
    let path = dir.join(EVAL_FILE);
    let json = serde_json::to_string_pretty(&report).expect("a report serialises");
    fs::write(&path, json + "\n").map_err(io_error(&path))?;
    plot::learning_curves(&metrics_path, &dir.join(CURVES_FILE), &config.task)?;
    summary.finished = true;
    summary.eval = Some(report);
    Ok(summary)
}
