//! The rollout of an epoch over fixed environment slots, on the thread pool (see the module doc
//! of [`super`] for why the results do not depend on the thread count).

use std::time::Instant;

use appo_core::agent::Agent;
use appo_core::collect::{EpisodeLog, collect};
use appo_core::epoch::Collector;
use appo_core::normalize::{Normalizer, RunningStats};
use appo_core::rng::Rng;
use appo_core::rollout::{GaeConfig, RolloutBuffer, Sample};
use appo_core::update::Join;
use rayon::prelude::*;

use super::seeds::{STREAM_ACTIONS, STREAM_EPISODES, derive_seed};
use super::{Error, HIDDEN};
use crate::tasks::Task;

/// `rayon::join` as the core update's [`Join`].
pub(super) struct RayonJoin;

impl Join for RayonJoin {
    fn join<A: Send, B: Send>(
        &self,
        a: impl FnOnce() -> A + Send,
        b: impl FnOnce() -> B + Send,
    ) -> (A, B) {
        rayon::join(a, b)
    }
    /// The threads of the pool it runs in (the trainer calls the update inside `pool.install`).
    fn threads(&self) -> usize {
        rayon::current_num_threads()
    }
}

/// Sizes of the slots' segments: as equal as possible, the first ones one longer.
pub(super) fn segment_lengths(total: usize, slots: usize) -> Vec<usize> {
    (0..slots)
        .map(|e| total / slots + usize::from(e < total % slots))
        .collect()
}

/// The trainer's [`Collector`]: the epoch's samples split into one contiguous segment per
/// environment slot, the slots run on the pool. Each slot draws its actions and episode seeds
/// from streams derived from `(seed, epoch, slot)`, never from the epoch's RNG, so nothing
/// depends on which thread runs a slot; logs and observation statistics merge in slot order.
pub(super) struct Slots<'a, E, const OBS: usize> {
    pub(super) envs: &'a mut [E],
    pub(super) segments: &'a [usize],
    pub(super) pool: &'a rayon::ThreadPool,
    pub(super) normalizer: Normalizer<OBS>,
    pub(super) gae: GaeConfig,
    pub(super) seed: u64,
    /// Epochs done before this one.
    pub(super) epoch: u64,
    /// The raw observations' statistics of this rollout (merged by the caller afterwards).
    pub(super) raw_stats: RunningStats<OBS>,
    /// Seconds the rollout took.
    pub(super) rollout_s: f64,
}

impl<E, const OBS: usize, const ACT: usize, const M: usize> Collector<OBS, HIDDEN, ACT, M>
    for Slots<'_, E, OBS>
where
    E: Task<OBS, ACT, M>,
{
    type Error = Error;

    fn collect(
        &mut self,
        agent: &Agent<OBS, HIDDEN, ACT, M>,
        samples: &mut [Sample<OBS, ACT, M>],
        _epoch_rng: &mut Rng,
    ) -> Result<EpisodeLog<M>, Error> {
        let start = Instant::now();
        let (seed, epoch, gae, frozen) = (self.seed, self.epoch, self.gae, &self.normalizer);
        let mut parts: Vec<(usize, &mut E, &mut [Sample<OBS, ACT, M>])> = Vec::new();
        let mut rest = samples;
        for (slot, (env, &len)) in self.envs.iter_mut().zip(self.segments).enumerate() {
            let (segment, tail) = rest.split_at_mut(len);
            rest = tail;
            parts.push((slot, env, segment));
        }
        let results: Vec<_> = self.pool.install(|| {
            parts
                .into_par_iter()
                .map(|(slot, env, segment)| {
                    let slot = slot as u64;
                    let mut rng = Rng::new(derive_seed(&[seed, epoch, slot, STREAM_ACTIONS]));
                    let mut seeds = Rng::new(derive_seed(&[seed, epoch, slot, STREAM_EPISODES]));
                    let mut next_seed = || seeds.next_u64();
                    let mut stats = RunningStats::new();
                    let mut buffer = RolloutBuffer::new(segment, gae);
                    collect(
                        env,
                        agent,
                        frozen,
                        &mut buffer,
                        &mut rng,
                        &mut next_seed,
                        &mut stats,
                    )
                    .map(|log| (log, stats))
                })
                .collect()
        });
        let mut log = EpisodeLog::<M>::default();
        for (slot, result) in results.into_iter().enumerate() {
            let (slot_log, slot_stats) = result.map_err(|source| Error::Rollout {
                epoch: epoch as u32 + 1,
                slot,
                source,
            })?;
            log.merge(&slot_log);
            self.raw_stats.merge(&slot_stats);
        }
        self.rollout_s = start.elapsed().as_secs_f64();
        Ok(log)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_cover_the_epoch() {
        assert_eq!(segment_lengths(10, 4), vec![3, 3, 2, 2]);
        assert_eq!(segment_lengths(8, 4).iter().sum::<usize>(), 8);
    }
}
