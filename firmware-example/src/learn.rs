//! The on-device learning run: a few APPO updates of a small agent on the core's two-context
//! bandit ([`appo_core::cmdp::TwoContextBandit`]), from a fixed seed.
//!
//! The QEMU deployment test in `tests/` compiles this file for the host and compares the
//! multipliers and the weight digest it gets with the ones the firmware prints: the core must
//! learn identically on both. Every buffer lives on this function's stack (35 KiB, `SIZES.md`).

use appo_core::agent::{Agent, AgentConfig};
use appo_core::cmdp::TwoContextBandit;
use appo_core::collect::CollectError;
use appo_core::crc::Crc32;
use appo_core::env::Env;
use appo_core::epoch::{EnvCollector, EpochConfig, EpochError, Horizon, epoch};
use appo_core::nn::{PORTABLE, Parameters};
use appo_core::normalize::{DEFAULT_CLIP, Normalizer, RunningStats};
use appo_core::objective::appo::AppoConfigError;
use appo_core::objective::{Appo, AppoConfig};
use appo_core::rng::Rng;
use appo_core::rollout::{GaeConfig, Sample};
use appo_core::update::{Sequential, UpdateConfig, UpdateError, WorkspaceStorage, tiles_for};

/// Observation size of the bandit (its context, one-hot).
pub const OBS: usize = 2;
/// Action size of the bandit.
pub const ACT: usize = 1;
/// Cost signals of the bandit.
pub const M: usize = 1;
/// Hidden width of the learning agent's networks.
pub const HIDDEN: usize = 16;
/// Steps (one-step episodes) collected per update.
pub const SAMPLES: usize = 128;
/// Samples per minibatch.
pub const MINIBATCH: usize = 32;
/// Updates run.
pub const ITERATIONS: usize = 3;
/// Cost limit `b` per episode; the bandit's constrained optimum spends exactly this.
pub const COST_LIMIT: f32 = 0.25;
/// Seed of the weights, the environment, the sampling and the minibatch order.
pub const SEED: u64 = 2023;

/// What one update left behind.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iteration {
    /// Mean episode return of the rollout the update learned from.
    pub episode_return: f32,
    /// Mean episode cost `J_c(π_old)` of that rollout.
    pub episode_cost: f32,
    /// Lagrange multiplier λ after the update.
    pub lambda: f32,
    /// Penalty factor σ after the update.
    pub sigma: f32,
    /// Epochs the update ran (fewer than configured after a KL early stop).
    pub epochs: u32,
}

/// The learning run's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    /// One entry per update.
    pub iterations: [Iteration; ITERATIONS],
    /// CRC-32 of the little-endian bytes of every parameter of the final agent (policy, reward
    /// critic, cost critic, in the core's visit order).
    pub digest: u32,
}

/// Why the learning run stopped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LearnError {
    /// APPO's configuration was refused.
    Config(AppoConfigError),
    /// A rollout failed.
    Collect(CollectError),
    /// An update failed.
    Update(UpdateError),
}

impl core::fmt::Display for LearnError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "APPO configuration: {e}"),
            Self::Collect(e) => write!(f, "rollout: {e}"),
            Self::Update(e) => write!(f, "update: {e}"),
        }
    }
}

impl core::error::Error for LearnError {}

/// Runs [`ITERATIONS`] rollout-and-update rounds of APPO from [`SEED`].
pub fn run() -> Result<Report, LearnError> {
    let mut env = TwoContextBandit::new(SEED);
    let mut agent = Agent::<OBS, HIDDEN, ACT, M>::new(&AgentConfig::default(), SEED);
    let mut objective = Appo::<M>::new(AppoConfig::default()).map_err(LearnError::Config)?;
    let config = UpdateConfig {
        minibatch: MINIBATCH,
        ..UpdateConfig::default()
    };
    let mut rng = Rng::new(SEED);
    let mut episode = 0u64;
    let mut next_seed = || {
        episode += 1;
        SEED.wrapping_mul(1_000_003).wrapping_add(episode)
    };
    let mut raw_stats = RunningStats::<OBS>::new();
    let mut normalizer = Normalizer::<OBS>::identity();

    let mut storage = [Sample::<OBS, ACT, M>::ZERO; SAMPLES];
    let mut memory =
        WorkspaceStorage::<OBS, HIDDEN, ACT, M, SAMPLES, MINIBATCH, { tiles_for(MINIBATCH) }>::new(
        );
    let epoch_config = EpochConfig {
        limits: [COST_LIMIT],
        horizon: Horizon::Fixed(env.max_episode_steps() as f32),
        update: config,
    };
    let mut iterations = [Iteration {
        episode_return: 0.0,
        episode_cost: 0.0,
        lambda: 0.0,
        sigma: 0.0,
        epochs: 0,
    }; ITERATIONS];
    for slot in iterations.iter_mut() {
        let mut collector = EnvCollector {
            env: &mut env,
            normalizer: normalizer.clone(),
            gae: GaeConfig::default(),
            next_seed: &mut next_seed,
            raw_stats: &mut raw_stats,
        };
        let report = epoch(
            &Sequential,
            &PORTABLE,
            &mut collector,
            &mut agent,
            &mut objective,
            &mut storage,
            &epoch_config,
            &mut rng,
            &mut memory.workspace(),
        )
        .map_err(|e| match e {
            EpochError::Collect(e) => LearnError::Collect(e),
            EpochError::Update(e) => LearnError::Update(e),
        })?;
        normalizer = raw_stats.freeze(DEFAULT_CLIP);
        *slot = Iteration {
            episode_return: report.log.mean_return(),
            episode_cost: report.costs.episode_cost[0],
            lambda: objective.state().lambda[0],
            sigma: objective.state().sigma,
            epochs: report.update.epochs,
        };
    }

    let mut crc = Crc32::new();
    let mut feed = |values: &[f32]| values.iter().for_each(|v| crc.update(&v.to_le_bytes()));
    agent.policy.visit(&mut feed);
    agent.reward_critic.visit(&mut feed);
    agent
        .cost_critics
        .iter()
        .for_each(|critic| critic.visit(&mut feed));
    Ok(Report {
        iterations,
        digest: crc.finish(),
    })
}
