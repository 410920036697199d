//! One epoch of training, written once: collect a rollout with the current policy, estimate
//! `J_c(π_old)`, normalise the advantages, run one update. The host trainer (parallel
//! environment slots), the analytic-CMDP tests and the firmware (one environment) all call
//! [`epoch`]; they differ only in their [`Collector`].

use crate::agent::Agent;
use crate::collect::{CollectError, EpisodeLog, collect};
use crate::env::{CostSum, Env};
use crate::nn::Kernels;
use crate::normalize::{Normalizer, RunningStats};
use crate::objective::{CostEstimate, Objective};
use crate::rng::Rng;
use crate::rollout::{GaeConfig, RolloutBuffer, Sample, normalize_advantages};
use crate::update::{Join, UpdateConfig, UpdateError, UpdateStats, Workspace, update_with};

/// Fills sample storage with fresh episodes of the agent's policy, with GAE computed.
pub trait Collector<const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    /// Why a rollout failed.
    type Error;

    /// Fills `samples` (all of it) and returns the episode statistics. `rng` is the epoch's
    /// RNG, which the update draws from next: a one-environment collector samples its actions
    /// from it; a collector that must not depend on scheduling (the host's parallel slots)
    /// derives its own streams and leaves it alone.
    fn collect(
        &mut self,
        agent: &Agent<OBS, H, ACT, M>,
        samples: &mut [Sample<OBS, ACT, M>],
        rng: &mut Rng,
    ) -> Result<EpisodeLog<M>, Self::Error>;
}

/// The steps per episode `H` that put the per-step cost surrogate on the episodic scale of
/// `J_c` and `b` (see [`crate::objective::appo`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Horizon {
    /// A fixed `H`.
    Fixed(f32),
    /// From the rollout, as [`EpisodeLog::horizon`] gives it: `1/(1−γ)` for a discounted cost,
    /// else the mean length of the finished episodes (`max_steps` when none finished).
    Measured {
        /// How the task sums an episode's costs.
        sum: CostSum,
        /// The task's episode length limit.
        max_steps: u32,
    },
}

impl Horizon {
    /// `H` for a rollout.
    pub fn for_log<const M: usize>(&self, log: &EpisodeLog<M>) -> f32 {
        match *self {
            Self::Fixed(h) => h,
            Self::Measured { sum, max_steps } => log.horizon(sum, max_steps),
        }
    }
}

/// What an epoch needs besides the agent and the objective.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpochConfig<const M: usize> {
    /// The cost limits `b_i`, per episode.
    pub limits: [f32; M],
    /// How `H` is chosen.
    pub horizon: Horizon,
    /// The update's hyper-parameters.
    pub update: UpdateConfig,
}

/// What an epoch did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpochReport<const M: usize> {
    /// The rollout's episodes.
    pub log: EpisodeLog<M>,
    /// `J_c(π_old)`, the limits and `H` the objective saw.
    pub costs: CostEstimate<M>,
    /// The update's statistics.
    pub update: UpdateStats<M>,
}

/// Why an epoch failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpochError<E> {
    /// The rollout failed.
    Collect(E),
    /// The update refused its inputs.
    Update(UpdateError),
}

impl<E: core::fmt::Display> core::fmt::Display for EpochError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Collect(e) => write!(f, "rollout: {e}"),
            Self::Update(e) => write!(f, "update: {e}"),
        }
    }
}

impl<E: core::fmt::Debug + core::fmt::Display> core::error::Error for EpochError<E> {}

/// One epoch: collect into `samples`, then one update of `agent` with `objective`. The update's
/// minibatch steps go through `join` (see [`Join`]) and its tile kernels through `kernels` (see
/// [`Kernels`]); `rng` is the collector's and then the update's (shuffling).
#[allow(clippy::too_many_arguments)]
pub fn epoch<C, J, K, const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    join: &J,
    kernels: &K,
    collector: &mut C,
    agent: &mut Agent<OBS, H, ACT, M>,
    objective: &mut dyn Objective<M>,
    samples: &mut [Sample<OBS, ACT, M>],
    config: &EpochConfig<M>,
    rng: &mut Rng,
    work: &mut Workspace<'_, OBS, H, ACT, M>,
) -> Result<EpochReport<M>, EpochError<C::Error>>
where
    C: Collector<OBS, H, ACT, M>,
    J: Join,
    K: Kernels,
{
    let log = collector
        .collect(agent, samples, rng)
        .map_err(EpochError::Collect)?;
    normalize_advantages(samples);
    let costs = log.cost_estimate(config.limits, config.horizon.for_log(&log));
    let update = update_with(
        join,
        kernels,
        agent,
        objective,
        samples,
        &costs,
        &config.update,
        rng,
        work,
    )
    .map_err(EpochError::Update)?;
    Ok(EpochReport { log, costs, update })
}

/// A [`Collector`] over one environment: every episode starts from `env.reset(next_seed())`,
/// the observation normaliser is frozen for the rollout and the raw observations go into
/// `raw_stats` (fold them into the normaliser after the epoch); actions are sampled from the
/// epoch's RNG.
pub struct EnvCollector<'a, E, S, const OBS: usize> {
    /// The environment.
    pub env: &'a mut E,
    /// The frozen normaliser the policy sees.
    pub normalizer: Normalizer<OBS>,
    /// GAE's discount and λ.
    pub gae: GaeConfig,
    /// The episode seeds.
    pub next_seed: S,
    /// Where the raw observations' statistics go.
    pub raw_stats: &'a mut RunningStats<OBS>,
}

impl<E, S, const OBS: usize, const H: usize, const ACT: usize, const M: usize>
    Collector<OBS, H, ACT, M> for EnvCollector<'_, E, S, OBS>
where
    E: Env<OBS, ACT, M>,
    S: FnMut() -> u64,
{
    type Error = CollectError;

    fn collect(
        &mut self,
        agent: &Agent<OBS, H, ACT, M>,
        samples: &mut [Sample<OBS, ACT, M>],
        rng: &mut Rng,
    ) -> Result<EpisodeLog<M>, CollectError> {
        let mut buffer = RolloutBuffer::new(samples, self.gae);
        collect(
            self.env,
            agent,
            &self.normalizer,
            &mut buffer,
            rng,
            &mut self.next_seed,
            self.raw_stats,
        )
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::sync::Mutex;
    use std::vec::Vec;

    use super::*;
    use crate::agent::AgentConfig;
    use crate::nn::PORTABLE;
    use crate::objective::{
        PolicyLoss, Ppo, SampleGrad, SampleTerms, StateError, StateReader, StateWriter,
    };
    use crate::update::{Sequential, WorkspaceStorage, tiles_for};

    const N: usize = 16;

    /// A rollout of `N` samples with raw advantages `3i + 5` (reward) and `2i + 1` (cost), and a
    /// log of two finished episodes of 4 and 6 steps costing 12 in all; counts its calls.
    struct Fake {
        calls: u32,
        log: EpisodeLog<1>,
    }

    impl Collector<1, 4, 1, 1> for Fake {
        type Error = ();

        fn collect(
            &mut self,
            agent: &Agent<1, 4, 1, 1>,
            samples: &mut [Sample<1, 1, 1>],
            rng: &mut Rng,
        ) -> Result<EpisodeLog<1>, ()> {
            self.calls += 1;
            for (i, s) in samples.iter_mut().enumerate() {
                let obs = [i as f32 / N as f32];
                let (action, mean, log_prob) = agent.policy.sample(&obs, rng);
                *s = Sample {
                    obs,
                    action,
                    mean,
                    log_prob,
                    reward_advantage: 3.0 * i as f32 + 5.0,
                    cost_advantage: [2.0 * i as f32 + 1.0],
                    ..Sample::ZERO
                };
            }
            Ok(self.log)
        }
    }

    /// PPO's loss that records the cost estimate it is given and the advantages it sees.
    #[derive(Default)]
    struct Recording {
        costs: Vec<CostEstimate<1>>,
        advantages: Mutex<Vec<f32>>,
    }

    impl Objective<1> for Recording {
        fn name(&self) -> &'static str {
            "recording"
        }
        fn before_update(&mut self, costs: &CostEstimate<1>) {
            self.costs.push(*costs);
        }
        fn policy_loss(
            &self,
            costs: &CostEstimate<1>,
            samples: &[SampleTerms<1>],
            clip: f32,
            d: &mut [SampleGrad],
        ) -> PolicyLoss<1> {
            let mut seen = self.advantages.lock().unwrap();
            seen.extend(samples.iter().map(|s| s.reward_advantage));
            Ppo.policy_loss(costs, samples, clip, d)
        }
        fn metrics(&self, _: &mut dyn FnMut(&'static str, &[f32])) {}
        fn save_state(&self, _: &mut StateWriter<'_>) -> Result<(), StateError> {
            Ok(())
        }
        fn load_state(&mut self, _: &mut StateReader<'_>) -> Result<(), StateError> {
            Ok(())
        }
    }

    /// One epoch: the collector once, then the advantages standardised (reward) and centred
    /// (cost) before the objective sees them, then `J_c` (the mean finished-episode cost, 6), the
    /// limit and `H` (measured: the mean length 5; or fixed) handed to the objective and reported.
    #[test]
    fn epoch_collects_normalises_and_hands_the_cost_estimate_to_the_objective() {
        let log = EpisodeLog {
            episodes: 2,
            return_sum: 3.0,
            cost_sum: [12.0],
            length_sum: 10.0,
            ..EpisodeLog::default()
        };
        for (horizon, h) in [
            (
                Horizon::Measured {
                    sum: CostSum::Undiscounted,
                    max_steps: 100,
                },
                5.0,
            ),
            (Horizon::Fixed(7.0), 7.0),
        ] {
            let mut agent = Agent::<1, 4, 1, 1>::new(&AgentConfig::default(), 1);
            let mut collector = Fake { calls: 0, log };
            let mut objective = Recording::default();
            let mut samples = [Sample::ZERO; N];
            let mut memory = WorkspaceStorage::<1, 4, 1, 1, N, 8, { tiles_for(8) }>::new();
            let config = EpochConfig {
                limits: [4.0],
                horizon,
                update: UpdateConfig {
                    minibatch: 8,
                    epochs: 1,
                    target_kl: None,
                    ..Default::default()
                },
            };
            let report = epoch(
                &Sequential,
                &PORTABLE,
                &mut collector,
                &mut agent,
                &mut objective,
                &mut samples,
                &config,
                &mut Rng::new(4),
                &mut memory.workspace(),
            )
            .unwrap();
            assert_eq!(collector.calls, 1);
            assert_eq!(report.log, log);
            let want = CostEstimate {
                episode_cost: [6.0],
                limit: [4.0],
                horizon: h,
            };
            assert_eq!(report.costs, want);
            assert_eq!(objective.costs, [want]);
            assert_eq!((report.update.epochs, agent.policy_opt.step), (1, 2));

            let n = N as f64;
            let mean = samples
                .iter()
                .map(|s| s.reward_advantage as f64)
                .sum::<f64>()
                / n;
            let var = samples
                .iter()
                .map(|s| (s.reward_advantage as f64 - mean) * (s.reward_advantage as f64 - mean))
                .sum::<f64>()
                / n;
            assert!(
                mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5,
                "{mean} {var}"
            );
            let cost_mean = samples
                .iter()
                .map(|s| s.cost_advantage[0] as f64)
                .sum::<f64>()
                / n;
            assert!(cost_mean.abs() < 1e-6, "{cost_mean}");
            // Centred, not scaled: neighbours stay 2 apart.
            assert!(
                (samples[1].cost_advantage[0] - samples[0].cost_advantage[0] - 2.0).abs() < 1e-6
            );
            let mut seen = objective.advantages.into_inner().unwrap();
            let mut stored: Vec<f32> = samples.iter().map(|s| s.reward_advantage).collect();
            seen.sort_by(f32::total_cmp);
            stored.sort_by(f32::total_cmp);
            assert_eq!(seen, stored);
        }
    }
}
