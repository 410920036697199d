//! Running a policy in an environment to fill a rollout buffer.

use crate::agent::Agent;
use crate::env::{Env, EnvError};
use crate::normalize::{Normalizer, RunningStats};
use crate::objective::CostEstimate;
use crate::rng::Rng;
use crate::rollout::{RolloutBuffer, Sample};

/// Episode statistics of a rollout.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeLog<const M: usize> {
    /// Episodes that finished.
    pub episodes: u32,
    /// Sum of finished episodes' returns.
    pub return_sum: f64,
    /// Sum of finished episodes' costs.
    pub cost_sum: [f64; M],
    /// Sum of finished episodes' lengths.
    pub length_sum: f64,
    /// Steps of episodes cut by the end of the rollout.
    pub partial_steps: u64,
    /// Costs of those steps.
    pub partial_cost: [f64; M],
    /// Episodes that ended in a physics failure.
    pub failures: u32,
}

impl<const M: usize> Default for EpisodeLog<M> {
    fn default() -> Self {
        Self {
            episodes: 0,
            return_sum: 0.0,
            cost_sum: [0.0; M],
            length_sum: 0.0,
            partial_steps: 0,
            partial_cost: [0.0; M],
            failures: 0,
        }
    }
}

impl<const M: usize> EpisodeLog<M> {
    /// Adds another log (merge worker logs in a fixed order for reproducible sums).
    pub fn merge(&mut self, other: &Self) {
        self.episodes += other.episodes;
        self.return_sum += other.return_sum;
        self.length_sum += other.length_sum;
        self.partial_steps += other.partial_steps;
        self.failures += other.failures;
        for i in 0..M {
            self.cost_sum[i] += other.cost_sum[i];
            self.partial_cost[i] += other.partial_cost[i];
        }
    }

    /// Mean return of finished episodes (NaN when none finished).
    pub fn mean_return(&self) -> f32 {
        (self.return_sum / self.episodes as f64) as f32
    }

    /// `J_c(π_old)` and the limits: the mean cost of finished episodes, or, when no episode
    /// finished, the cut episodes' cost rate times the horizon.
    pub fn cost_estimate(&self, limit: [f32; M], horizon: f32) -> CostEstimate<M> {
        let mut episode_cost = [0.0; M];
        for i in 0..M {
            episode_cost[i] = if self.episodes > 0 {
                (self.cost_sum[i] / self.episodes as f64) as f32
            } else if self.partial_steps > 0 {
                (self.partial_cost[i] / self.partial_steps as f64) as f32 * horizon
            } else {
                0.0
            };
        }
        CostEstimate {
            episode_cost,
            limit,
            horizon,
        }
    }
}

/// Why a rollout stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CollectError {
    /// The environment refused a step.
    Env(EnvError),
    /// The environment returned a non-finite observation component.
    NonFiniteObservation {
        /// Offending component.
        index: usize,
    },
}

impl core::fmt::Display for CollectError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Env(e) => write!(f, "environment error: {e}"),
            Self::NonFiniteObservation { index } => {
                write!(f, "observation component {index} is not finite")
            }
        }
    }
}

impl core::error::Error for CollectError {}

impl From<EnvError> for CollectError {
    fn from(e: EnvError) -> Self {
        Self::Env(e)
    }
}

fn check_obs<const OBS: usize>(obs: &[f32; OBS]) -> Result<(), CollectError> {
    match obs.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(CollectError::NonFiniteObservation { index }),
        None => Ok(()),
    }
}

/// Fills `buffer` with fresh episodes of `agent` in `env`. Every episode starts from
/// `env.reset(next_seed())`; the episode running when the buffer fills is cut and bootstrapped.
/// Raw observations are pushed into `raw_stats` (the caller folds them into the normaliser after
/// the epoch, so the policy sees one frozen normaliser for the whole rollout).
#[allow(clippy::too_many_arguments)]
pub fn collect<E, const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    env: &mut E,
    agent: &Agent<OBS, H, ACT, M>,
    normalizer: &Normalizer<OBS>,
    buffer: &mut RolloutBuffer<'_, OBS, ACT, M>,
    rng: &mut Rng,
    next_seed: &mut dyn FnMut() -> u64,
    raw_stats: &mut RunningStats<OBS>,
) -> Result<EpisodeLog<M>, CollectError>
where
    E: Env<OBS, ACT, M>,
{
    let bounds = env.action_bounds();
    let max_steps = env.max_episode_steps();
    let mut log = EpisodeLog::default();
    let mut raw = env.reset(next_seed());
    check_obs(&raw)?;
    let (mut ep_return, mut ep_cost, mut ep_len) = (0.0f64, [0.0f64; M], 0u32);
    while !buffer.is_full() {
        raw_stats.push(&raw);
        let obs = normalizer.apply(&raw);
        let (action, mean, log_prob) = agent.policy.sample(&obs, rng);
        let (value, cost_value) = agent.values(&obs);
        let step = env.step(&bounds.clamp(&action))?;
        check_obs(&step.obs)?;
        let _ = buffer.push(Sample {
            obs,
            action,
            mean,
            log_prob,
            reward: step.reward,
            cost: step.cost,
            value,
            cost_value,
            ..Sample::ZERO
        });
        ep_return += step.reward as f64;
        for i in 0..M {
            ep_cost[i] += step.cost[i] as f64;
        }
        ep_len += 1;
        let truncated = step.truncated || ep_len >= max_steps;
        if step.terminated || truncated {
            if step.terminated {
                buffer.finish_path(0.0, [0.0; M]);
            } else {
                let (v, vc) = agent.values(&normalizer.apply(&step.obs));
                buffer.finish_path(v, vc);
            }
            log.episodes += 1;
            log.return_sum += ep_return;
            log.length_sum += ep_len as f64;
            log.failures += u32::from(step.failed);
            for i in 0..M {
                log.cost_sum[i] += ep_cost[i];
            }
            (ep_return, ep_cost, ep_len) = (0.0, [0.0; M], 0);
            if !buffer.is_full() {
                raw = env.reset(next_seed());
                check_obs(&raw)?;
            }
        } else {
            raw = step.obs;
            if buffer.is_full() {
                let (v, vc) = agent.values(&normalizer.apply(&raw));
                buffer.finish_path(v, vc);
                log.partial_steps += ep_len as u64;
                for i in 0..M {
                    log.partial_cost[i] += ep_cost[i];
                }
            }
        }
    }
    Ok(log)
}
