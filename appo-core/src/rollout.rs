//! The rollout buffer over caller-provided storage, GAE, and advantage normalisation.
//!
//! The buffer never allocates: the caller hands it a slice (a `static` array on a device, a `Vec`
//! on the host). Several buffers may fill disjoint parts of one slice, one per environment, and
//! the update then sees the whole slice in a fixed order.

/// One stored step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample<const OBS: usize, const ACT: usize, const M: usize> {
    /// Normalised observation the policy saw.
    pub obs: [f32; OBS],
    /// Sampled action (before the environment clipped it).
    pub action: [f32; ACT],
    /// Mean action of the behaviour policy (for the KL early stop).
    pub mean: [f32; ACT],
    /// `log π_old(action | obs)`.
    pub log_prob: f32,
    /// Reward received.
    pub reward: f32,
    /// Costs received.
    pub cost: [f32; M],
    /// Reward critic's value of `obs`.
    pub value: f32,
    /// Cost critics' values of `obs`.
    pub cost_value: [f32; M],
    /// GAE reward advantage (standardised by [`normalize_advantages`]).
    pub reward_advantage: f32,
    /// GAE cost advantages (centred by [`normalize_advantages`]).
    pub cost_advantage: [f32; M],
    /// Target of the reward critic: advantage + value (the λ-return).
    pub reward_return: f32,
    /// Targets of the cost critics.
    pub cost_return: [f32; M],
}

impl<const OBS: usize, const ACT: usize, const M: usize> Sample<OBS, ACT, M> {
    /// An all-zero sample, to fill storage.
    pub const ZERO: Self = Self {
        obs: [0.0; OBS],
        action: [0.0; ACT],
        mean: [0.0; ACT],
        log_prob: 0.0,
        reward: 0.0,
        cost: [0.0; M],
        value: 0.0,
        cost_value: [0.0; M],
        reward_advantage: 0.0,
        cost_advantage: [0.0; M],
        reward_return: 0.0,
        cost_return: [0.0; M],
    };
}

/// Discount and GAE parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaeConfig {
    /// Reward discount γ.
    pub gamma: f32,
    /// Reward GAE λ.
    pub lambda: f32,
    /// Cost discount.
    pub cost_gamma: f32,
    /// Cost GAE λ.
    pub cost_lambda: f32,
}

impl Default for GaeConfig {
    /// OmniSafe's defaults: γ = 0.99, λ = 0.95 for reward and cost.
    fn default() -> Self {
        Self {
            gamma: 0.99,
            lambda: 0.95,
            cost_gamma: 0.99,
            cost_lambda: 0.95,
        }
    }
}

/// The buffer is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferFull;

impl core::fmt::Display for BufferFull {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("rollout buffer is full")
    }
}

impl core::error::Error for BufferFull {}

/// A fixed-capacity buffer of samples with GAE computed per finished path.
pub struct RolloutBuffer<'a, const OBS: usize, const ACT: usize, const M: usize> {
    samples: &'a mut [Sample<OBS, ACT, M>],
    len: usize,
    path_start: usize,
    gae: GaeConfig,
}

impl<'a, const OBS: usize, const ACT: usize, const M: usize> RolloutBuffer<'a, OBS, ACT, M> {
    /// An empty buffer whose capacity is `storage.len()`.
    pub fn new(storage: &'a mut [Sample<OBS, ACT, M>], gae: GaeConfig) -> Self {
        Self {
            samples: storage,
            len: 0,
            path_start: 0,
            gae,
        }
    }

    /// Stored samples.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True when no more samples fit.
    pub fn is_full(&self) -> bool {
        self.len == self.samples.len()
    }

    /// Stores a sample; advantages and returns are filled by [`RolloutBuffer::finish_path`].
    pub fn push(&mut self, sample: Sample<OBS, ACT, M>) -> Result<(), BufferFull> {
        let slot = self.samples.get_mut(self.len).ok_or(BufferFull)?;
        *slot = sample;
        self.len += 1;
        Ok(())
    }

    /// Closes the current path. `last_value` and `last_cost_value` are the critics' values of the
    /// state after the last stored step: zero when the episode terminated, the bootstrap value
    /// when it was truncated or cut by the end of the rollout.
    ///
    /// GAE (Schulman et al. 2015): `δ_t = r_t + γ V(s_{t+1}) − V(s_t)`,
    /// `A_t = δ_t + γλ A_{t+1}`, and the critic target is `A_t + V(s_t)`.
    pub fn finish_path(&mut self, last_value: f32, last_cost_value: [f32; M]) {
        let path = &mut self.samples[self.path_start..self.len];
        let GaeConfig {
            gamma,
            lambda,
            cost_gamma,
            cost_lambda,
        } = self.gae;
        let mut next_value = last_value;
        let mut next_cost_value = last_cost_value;
        let mut adv = 0.0f32;
        let mut cost_adv = [0.0f32; M];
        for s in path.iter_mut().rev() {
            let delta = s.reward + gamma * next_value - s.value;
            adv = delta + gamma * lambda * adv;
            s.reward_advantage = adv;
            s.reward_return = adv + s.value;
            next_value = s.value;
            for i in 0..M {
                let delta = s.cost[i] + cost_gamma * next_cost_value[i] - s.cost_value[i];
                cost_adv[i] = delta + cost_gamma * cost_lambda * cost_adv[i];
                s.cost_advantage[i] = cost_adv[i];
                s.cost_return[i] = cost_adv[i] + s.cost_value[i];
                next_cost_value[i] = s.cost_value[i];
            }
        }
        self.path_start = self.len;
    }

    /// The stored samples.
    pub fn samples(&self) -> &[Sample<OBS, ACT, M>] {
        &self.samples[..self.len]
    }

    /// Empties the buffer for the next epoch.
    pub fn clear(&mut self) {
        self.len = 0;
        self.path_start = 0;
    }
}

/// A synthetic rollout for benchmarks and cross-path tests: standard-normal observations, the
/// policy's own sampled actions, standard-normal advantages and reward returns, cost returns
/// uniform in [0, 1), then [`normalize_advantages`] as the update expects.
pub fn synthetic<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &crate::policy::GaussianPolicy<OBS, H, ACT>,
    rng: &mut crate::rng::Rng,
    samples: &mut [Sample<OBS, ACT, M>],
) {
    for s in samples.iter_mut() {
        s.obs = core::array::from_fn(|_| rng.normal());
        (s.action, s.mean, s.log_prob) = policy.sample(&s.obs, rng);
        s.reward_advantage = rng.normal();
        s.cost_advantage = core::array::from_fn(|_| rng.normal());
        s.reward_return = rng.normal();
        s.cost_return = core::array::from_fn(|_| rng.uniform());
    }
    normalize_advantages(samples);
}

/// Standardises reward advantages (`(A − mean) / (std + 1e-8)`) and centres cost advantages
/// (`A − mean`), as OmniSafe and SafePO do. Sums run in `f64` in slice order.
pub fn normalize_advantages<const OBS: usize, const ACT: usize, const M: usize>(
    samples: &mut [Sample<OBS, ACT, M>],
) {
    let n = samples.len();
    if n == 0 {
        return;
    }
    let mut sum = 0.0f64;
    let mut cost_sum = [0.0f64; M];
    for s in samples.iter() {
        sum += s.reward_advantage as f64;
        for i in 0..M {
            cost_sum[i] += s.cost_advantage[i] as f64;
        }
    }
    let mean = sum / n as f64;
    let mut sq = 0.0f64;
    for s in samples.iter() {
        let d = s.reward_advantage as f64 - mean;
        sq += d * d;
    }
    let std = crate::math::sqrt_f64(sq / n as f64);
    let mean32 = mean as f32;
    let inv = (1.0 / (std + 1e-8)) as f32;
    let mut cost_mean = [0.0f32; M];
    for i in 0..M {
        cost_mean[i] = (cost_sum[i] / n as f64) as f32;
    }
    for s in samples.iter_mut() {
        s.reward_advantage = (s.reward_advantage - mean32) * inv;
        for i in 0..M {
            s.cost_advantage[i] -= cost_mean[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The direct O(T²) definition: `A_t = Σ_l (γλ)^l δ_{t+l}`.
    fn slow_gae(rewards: &[f32], values: &[f32], last: f32, gamma: f64, lambda: f64) -> [f64; 5] {
        let n = rewards.len();
        let v = |t: usize| {
            if t == n {
                last as f64
            } else {
                values[t] as f64
            }
        };
        let mut out = [0.0; 5];
        for t in 0..n {
            let mut acc = 0.0;
            for l in 0..n - t {
                let delta = rewards[t + l] as f64 + gamma * v(t + l + 1) - v(t + l);
                acc += (gamma * lambda).powi(l as i32) * delta;
            }
            out[t] = acc;
        }
        out
    }

    #[test]
    fn gae_matches_direct_sum_for_reward_and_cost() {
        let rewards = [1.0, -0.5, 2.0, 0.25, 1.5];
        let costs = [0.0, 1.0, 1.0, 0.0, 1.0];
        let values = [0.3, 0.1, -0.2, 0.7, 0.4];
        let cost_values = [0.5, 0.9, 0.2, 0.1, 0.0];
        let gae = GaeConfig {
            gamma: 0.9,
            lambda: 0.8,
            cost_gamma: 0.95,
            cost_lambda: 0.5,
        };
        let mut storage = [Sample::<1, 1, 1>::ZERO; 8];
        let mut buf = RolloutBuffer::new(&mut storage, gae);
        for t in 0..5 {
            let mut s = Sample::ZERO;
            s.reward = rewards[t];
            s.cost = [costs[t]];
            s.value = values[t];
            s.cost_value = [cost_values[t]];
            buf.push(s).unwrap();
        }
        buf.finish_path(0.6, [0.3]);
        let want = slow_gae(&rewards, &values, 0.6, 0.9, 0.8);
        let want_c = slow_gae(&costs, &cost_values, 0.3, 0.95, 0.5);
        for (t, s) in buf.samples().iter().enumerate() {
            assert!((s.reward_advantage as f64 - want[t]).abs() < 1e-5);
            assert!((s.reward_return as f64 - want[t] - values[t] as f64).abs() < 1e-5);
            assert!((s.cost_advantage[0] as f64 - want_c[t]).abs() < 1e-5);
        }
    }

    #[test]
    fn paths_are_independent_and_capacity_is_enforced() {
        let mut storage = [Sample::<1, 1, 1>::ZERO; 3];
        let mut buf = RolloutBuffer::new(&mut storage, GaeConfig::default());
        let mut s = Sample::ZERO;
        s.reward = 1.0;
        buf.push(s).unwrap();
        buf.finish_path(0.0, [0.0]);
        buf.push(s).unwrap();
        buf.push(s).unwrap();
        assert_eq!(buf.push(s), Err(BufferFull));
        buf.finish_path(0.0, [0.0]);
        // Terminal single step: A = r.
        assert_eq!(buf.samples()[0].reward_advantage, 1.0);
        assert!((buf.samples()[1].reward_advantage - (1.0 + 0.99 * 0.95)).abs() < 1e-6);
    }

    #[test]
    fn advantage_normalisation() {
        let mut samples = [Sample::<1, 1, 1>::ZERO; 4];
        for (i, s) in samples.iter_mut().enumerate() {
            s.reward_advantage = i as f32;
            s.cost_advantage = [2.0 * i as f32];
        }
        normalize_advantages(&mut samples);
        let mean: f32 = samples.iter().map(|s| s.reward_advantage).sum::<f32>() / 4.0;
        let var: f32 = samples
            .iter()
            .map(|s| s.reward_advantage.powi(2))
            .sum::<f32>()
            / 4.0;
        assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5);
        assert_eq!(samples[0].cost_advantage[0], -3.0);
    }
}
