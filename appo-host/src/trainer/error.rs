//! Why a command failed: one variant per cause, each carrying the file, key or value it is
//! about (and the typed error beneath it, as `source`); text is built only in `Display`.

use core::fmt;
use std::path::{Path, PathBuf};

use appo_core::blob::BlobError;
use appo_core::collect::CollectError;
use appo_core::objective::appo::AppoConfigError;
use appo_core::update::UpdateError;

use super::checkpoint::CheckpointError;
use super::config::{ConfigError, Difference};
use super::eval::EpisodeError;
use super::metrics::MetricsError;

/// What a configuration was compared with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Against {
    /// The command line and `--config` file of a resume.
    Asked,
    /// The configuration stored in the run's checkpoint.
    Checkpoint,
}

/// Why a command failed.
#[derive(Debug)]
pub enum Error {
    /// A file or folder could not be read or written.
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A file is larger than any file of its kind can be; it was not read.
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size in bytes.
        size: u64,
        /// The largest size its kind can have.
        max: u64,
    },
    /// A text file is not UTF-8.
    NotText {
        /// The file.
        path: PathBuf,
    },
    /// A configuration is invalid.
    Config {
        /// The TOML file it came from (none for one built from flags).
        path: Option<PathBuf>,
        /// What is wrong, naming the key.
        source: ConfigError,
    },
    /// A run's configuration is not the one it is compared with.
    ConfigMismatch {
        /// The run folder.
        dir: PathBuf,
        /// What it was compared with.
        against: Against,
        /// Every key that differs.
        differences: Vec<Difference>,
    },
    /// No task has this name.
    UnknownTask {
        /// The name asked for.
        name: String,
    },
    /// The configuration needs more memory than the machine has available.
    Memory {
        /// The key that asks for most of it.
        key: &'static str,
        /// Its value.
        value: u64,
        /// Bytes needed in all.
        needed: u64,
        /// Bytes available (0: unknown, the allocation itself failed).
        available: u64,
    },
    /// More rollout threads than this machine can use.
    Threads {
        /// Threads asked for.
        asked: usize,
        /// The most accepted.
        max: usize,
        /// Cores of this machine.
        cores: usize,
    },
    /// Another process holds the run folder.
    Locked {
        /// The run folder.
        dir: PathBuf,
        /// What the holder wrote into the lock file (its pid and host).
        holder: String,
    },
    /// The folder is not a run folder (it has no `config.toml`).
    NotARun {
        /// The folder.
        dir: PathBuf,
    },
    /// The run has no checkpoint yet, and the command needs one.
    NoCheckpoint {
        /// The run folder.
        dir: PathBuf,
    },
    /// A checkpoint cannot be used.
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// Why.
        source: CheckpointError,
    },
    /// A policy blob is invalid.
    Blob {
        /// The blob file (or the checkpoint it was made from).
        path: PathBuf,
        /// Why.
        source: BlobError,
    },
    /// A valid blob of another task's sizes.
    BlobSizes {
        /// The blob file.
        path: PathBuf,
        /// The task it was meant for.
        task: &'static str,
        /// `[observation, action]` sizes of the task.
        expected: [usize; 2],
        /// `[observation, action]` sizes of the blob.
        found: [u16; 2],
    },
    /// A metrics file cannot be used.
    Metrics {
        /// The file.
        path: PathBuf,
        /// Why.
        source: MetricsError,
    },
    /// An evaluation of zero episodes was asked for.
    NoEpisodes,
    /// `appo eval --policy FILE` without `--task`.
    MissingTask {
        /// The policy file.
        policy: PathBuf,
    },
    /// `appo compare` without run folders.
    NoRuns,
    /// `appo compare` was given the same run folder twice.
    RunListedTwice {
        /// The first spelling.
        first: PathBuf,
        /// The second.
        second: PathBuf,
    },
    /// An environment slot's rollout failed.
    Rollout {
        /// The epoch (from 1).
        epoch: u32,
        /// The slot.
        slot: usize,
        /// Why.
        source: CollectError,
    },
    /// The update failed.
    Update {
        /// The epoch (from 1).
        epoch: u32,
        /// Why.
        source: UpdateError,
    },
    /// An evaluation episode failed.
    Evaluation {
        /// The episode's seed.
        seed: u64,
        /// Why.
        source: EpisodeError,
    },
    /// The core refused the `[appo]` section.
    Objective(AppoConfigError),
    /// A config section of an objective holds a value its constructor refuses.
    Section {
        /// The section, e.g. `cppo_pid`.
        section: &'static str,
        /// The core's error, naming the field.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The objective's state could not be saved for the checkpoint.
    ObjectiveState(appo_core::objective::StateError),
    /// A sweep plan or one of its cells cannot be run; the message names the plan file, the
    /// cell or the key.
    Sweep(String),
    /// `appo bench --peer`: the peer cannot be run, or its run failed; the message says which
    /// file is missing or what the peer printed.
    Peer(String),
    /// A worker thread could not be started.
    Thread {
        /// What it was for.
        what: &'static str,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A worker thread panicked.
    Panicked {
        /// What it was for.
        what: &'static str,
    },
    /// The rollout thread pool could not be built.
    Pool(rayon::ThreadPoolBuildError),
    /// A figure could not be drawn.
    Plot {
        /// The SVG file.
        path: PathBuf,
        /// The drawing backend's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::TooLarge { path, size, max } => write!(
                f,
                "{}: {size} bytes, larger than any file of its kind ({max} bytes); not read",
                path.display()
            ),
            Self::NotText { path } => write!(f, "{}: not UTF-8 text", path.display()),
            Self::Config {
                path: Some(p),
                source,
            } => write!(f, "{}: {source}", p.display()),
            Self::Config { path: None, source } => source.fmt(f),
            Self::ConfigMismatch {
                dir,
                against,
                differences,
            } => {
                let (stored, asked) = match against {
                    Against::Asked => ("in the run", "asked"),
                    Against::Checkpoint => ("in checkpoint.bin", "in config.toml"),
                };
                write!(f, "{}: configuration mismatch: ", dir.display())?;
                for (i, d) in differences.iter().enumerate() {
                    let sep = if i == 0 { "" } else { "; " };
                    write!(
                        f,
                        "{sep}`{}` is {} {stored}, {} {asked}",
                        d.key, d.stored, d.given
                    )?;
                }
                Ok(())
            }
            Self::UnknownTask { name } => {
                write!(f, "unknown task `{name}`; known tasks:")?;
                for task in super::TaskRef::all() {
                    write!(f, " {}", task.info().name)?;
                }
                Ok(())
            }
            Self::Memory {
                key,
                value,
                needed,
                available: 0,
            } => write!(
                f,
                "`{key}` = {value}: an allocation of {} MiB failed",
                needed >> 20
            ),
            Self::Memory {
                key,
                value,
                needed,
                available,
            } => write!(
                f,
                "`{key}` = {value}: this needs {} MiB, the machine has {} MiB available",
                needed >> 20,
                available >> 20
            ),
            Self::Threads { asked, max, cores } => write!(
                f,
                "--threads {asked}: this machine has {cores} cores; use at most {max} \
                 (0: one per core)"
            ),
            Self::Locked { dir, holder } => write!(
                f,
                "{} is in use by {holder}; wait for it or stop it",
                dir.display()
            ),
            Self::NotARun { dir } => {
                write!(f, "{} is not a run folder (no config.toml)", dir.display())
            }
            Self::NoCheckpoint { dir } => write!(
                f,
                "{} has no checkpoint yet (it stopped before its first epoch ended)",
                dir.display()
            ),
            Self::Checkpoint { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Blob { path, source } => write!(f, "{}: {source}", path.display()),
            Self::BlobSizes {
                path,
                task,
                expected,
                found,
            } => write!(
                f,
                "{}: the blob is for observation size {} and action size {}, task {task} has \
                 {} and {}",
                path.display(),
                found[0],
                found[1],
                expected[0],
                expected[1]
            ),
            Self::Metrics { path, source } => write!(f, "{}: {source}", path.display()),
            Self::NoEpisodes => f.write_str("an evaluation needs at least one episode"),
            Self::MissingTask { policy } => write!(
                f,
                "--task is needed when --policy is a file ({})",
                policy.display()
            ),
            Self::NoRuns => f.write_str("compare needs at least one run folder"),
            Self::RunListedTwice { first, second } => write!(
                f,
                "{} and {} are the same run folder; list each run once",
                first.display(),
                second.display()
            ),
            Self::Rollout {
                epoch,
                slot,
                source,
            } => write!(f, "epoch {epoch}, slot {slot}: {source}"),
            Self::Update { epoch, source } => write!(f, "epoch {epoch}: update: {source}"),
            Self::Evaluation { seed, source } => {
                write!(f, "evaluation episode of seed {seed}: {source}")
            }
            Self::Objective(e) => write!(f, "config section [appo]: {e}"),
            Self::ObjectiveState(e) => write!(f, "cannot save the objective's state: {e}"),
            Self::Section { section, source } => write!(f, "config section [{section}]: {source}"),
            Self::Sweep(message) => f.write_str(message),
            Self::Peer(message) => write!(f, "peer benchmark: {message}"),
            Self::Thread { what, source } => write!(f, "cannot start the {what} thread: {source}"),
            Self::Panicked { what } => write!(f, "the {what} thread panicked"),
            Self::Pool(e) => write!(f, "cannot build the rollout thread pool: {e}"),
            Self::Plot { path, source } => write!(f, "{}: cannot draw: {source}", path.display()),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } | Self::Thread { source, .. } => Some(source),
            Self::Config { source, .. } => Some(source),
            Self::Checkpoint { source, .. } => Some(source),
            Self::Blob { source, .. } => Some(source),
            Self::Metrics { source, .. } => Some(source),
            Self::Rollout { source, .. } => Some(source),
            Self::Update { source, .. } => Some(source),
            Self::Evaluation { source, .. } => Some(source),
            Self::Objective(e) => Some(e),
            Self::ObjectiveState(e) => Some(e),
            Self::Section { source, .. } => Some(source.as_ref()),
            Self::Pool(e) => Some(e),
            Self::Plot { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

impl From<ConfigError> for Error {
    fn from(source: ConfigError) -> Self {
        Self::Config { path: None, source }
    }
}

/// Wraps an I/O error with the path it concerns.
pub fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_owned(),
        source,
    }
}

/// Wraps a configuration error with the file it came from.
pub fn config_error(path: &Path) -> impl FnOnce(ConfigError) -> Error + '_ {
    move |source| Error::Config {
        path: Some(path.to_owned()),
        source,
    }
}

/// Wraps a checkpoint error with the checkpoint file.
pub fn checkpoint_error(path: &Path) -> impl FnOnce(CheckpointError) -> Error + '_ {
    move |source| Error::Checkpoint {
        path: path.to_owned(),
        source,
    }
}
