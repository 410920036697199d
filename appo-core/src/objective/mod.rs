//! What the algorithms differ in: the policy loss of one minibatch and the multiplier rules.
//!
//! The update loop ([`crate::update`]) owns rollouts, minibatches, critics and every backward
//! pass through the networks. An [`Objective`] sees, for each sample of a minibatch, the
//! log-ratio `ln π_θ(a|s) − ln π_old(a|s)` and the advantages; it returns the loss and the
//! derivative of the loss with respect to each sample's log-probability. Its multipliers
//! (λ, σ, …) change only in [`Objective::before_update`] and [`Objective::after_update`], once
//! per epoch of data.

pub mod appo;
pub mod lagrangian;
pub mod ppo;

pub use appo::{Appo, AppoConfig};
pub use lagrangian::{Lagrangian, LagrangianConfig, LambdaOptimizer};
pub use ppo::Ppo;

use crate::math;

/// One sample of a minibatch as the objective sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleTerms<const M: usize> {
    /// `ln π_θ(a|s) − ln π_old(a|s)`.
    pub log_ratio: f32,
    /// Standardised reward advantage `A^R_t`.
    pub reward_advantage: f32,
    /// Centred cost advantages `A^{c_i}_t`.
    pub cost_advantage: [f32; M],
}

impl<const M: usize> Default for SampleTerms<M> {
    fn default() -> Self {
        Self {
            log_ratio: 0.0,
            reward_advantage: 0.0,
            cost_advantage: [0.0; M],
        }
    }
}

/// What the rollout says about the constraints of the behaviour policy `π_old`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostEstimate<const M: usize> {
    /// `J_{c_i}(π_old)`: mean undiscounted cost per episode.
    pub episode_cost: [f32; M],
    /// The limits `b_i`, per episode.
    pub limit: [f32; M],
    /// Steps per episode `H` that turn an episodic cost gap into a per-step one (see
    /// [`appo`] for why).
    pub horizon: f32,
}

impl<const M: usize> CostEstimate<M> {
    /// The linearised constraints of eq. (4–5) in episodic units,
    /// `φ_i = J_ci(π_old) + H·L_ci − b_i`, for cost surrogates `L_ci` (see [`appo`]).
    pub fn constraint(&self, cost_surrogate: &[f32; M]) -> [f32; M] {
        let mut phi = [0.0; M];
        for i in 0..M {
            phi[i] = self.episode_cost[i] + self.horizon * cost_surrogate[i] - self.limit[i];
        }
        phi
    }
}

/// The loss of one minibatch and its parts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyLoss<const M: usize> {
    /// The value minimised.
    pub loss: f32,
    /// `L_R`: the clipped reward surrogate (eq. 14).
    pub reward_surrogate: f32,
    /// `L_{c_i}`: the pessimistic clipped cost surrogates (eq. 15).
    pub cost_surrogate: [f32; M],
    /// Fraction of samples whose ratio lies outside `[1 − ε, 1 + ε]`.
    pub clip_fraction: f32,
}

impl<const M: usize> Default for PolicyLoss<M> {
    fn default() -> Self {
        Self {
            loss: 0.0,
            reward_surrogate: 0.0,
            cost_surrogate: [0.0; M],
            clip_fraction: 0.0,
        }
    }
}

/// The multiplier state of an objective: everything that must be checkpointed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Multipliers<const M: usize> {
    /// Lagrange multipliers λ_i.
    pub lambda: [f32; M],
    /// Penalty factor σ (APPO); 0 for methods without one.
    pub sigma: f32,
    /// Last constraint-violation degree ν (eq. 17); 0 for methods without one.
    pub nu: f32,
    /// Optimiser state of each λ_i (Adam's first and second moment, for PDO).
    pub moments: [[f32; 2]; M],
    /// Multiplier updates made.
    pub steps: u32,
}

impl<const M: usize> Multipliers<M> {
    /// Every multiplier `lambda`, σ = `sigma`, nothing else.
    pub const fn new(lambda: f32, sigma: f32) -> Self {
        Self {
            lambda: [lambda; M],
            sigma,
            nu: 0.0,
            moments: [[0.0; 2]; M],
            steps: 0,
        }
    }
}

/// One algorithm's loss and multiplier rules. `Send + Sync`, so a host may run the update on a
/// thread pool and compute the policy step on another thread than the critics'.
pub trait Objective<const M: usize>: Send + Sync {
    /// A short name (`appo`, `ppo`, `pdo`, …).
    fn name(&self) -> &'static str;

    /// Called once with the new rollout, before any policy step.
    fn before_update(&mut self, costs: &CostEstimate<M>) {
        let _ = costs;
    }

    /// The loss of a minibatch; writes `∂loss/∂ln π_θ(a_t|s_t)` for each sample into
    /// `dloss_dlog_prob` (same length as `samples`).
    fn policy_loss(
        &self,
        costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
        dloss_dlog_prob: &mut [f32],
    ) -> PolicyLoss<M>;

    /// Called once after the policy update with the cost surrogates `L_{c_i}(θ_new)` measured
    /// over the whole rollout.
    fn after_update(&mut self, costs: &CostEstimate<M>, cost_surrogate: &[f32; M]) {
        let _ = (costs, cost_surrogate);
    }

    /// The current multipliers.
    fn multipliers(&self) -> Multipliers<M>;

    /// Restores multipliers from a checkpoint.
    fn set_multipliers(&mut self, multipliers: Multipliers<M>);
}

/// PPO's pessimistic surrogate for a quantity to maximise (eq. 14):
/// `min(r·A, clip(r, 1−ε, 1+ε)·A)` and its derivative with respect to `r`.
#[inline]
pub fn clipped_min(ratio: f32, advantage: f32, clip: f32) -> (f32, f32) {
    let unclipped = ratio * advantage;
    let clipped = clip_ratio(ratio, clip) * advantage;
    if unclipped <= clipped {
        (unclipped, advantage)
    } else {
        (clipped, 0.0)
    }
}

/// The pessimistic surrogate for a cost to minimise (eq. 15):
/// `max(r·A, clip(r, 1−ε, 1+ε)·A)` and its derivative with respect to `r`.
#[inline]
pub fn clipped_max(ratio: f32, advantage: f32, clip: f32) -> (f32, f32) {
    let unclipped = ratio * advantage;
    let clipped = clip_ratio(ratio, clip) * advantage;
    if unclipped >= clipped {
        (unclipped, advantage)
    } else {
        (clipped, 0.0)
    }
}

/// `clip(r, 1 − ε, 1 + ε)` by comparisons (no panic path for any ε).
#[inline]
fn clip_ratio(ratio: f32, clip: f32) -> f32 {
    math::min(math::max(ratio, 1.0 - clip), 1.0 + clip)
}

/// The importance ratio `r = exp(log_ratio)`.
#[inline]
pub fn ratio(log_ratio: f32) -> f32 {
    math::exp(log_ratio)
}

#[cfg(test)]
pub(crate) mod test_support {
    use super::*;

    /// Central finite-difference check of `dloss_dlog_prob` for an objective.
    pub fn check_gradient<const M: usize>(
        objective: &dyn Objective<M>,
        costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
    ) {
        let n = samples.len();
        let mut grad = [0.0f32; 64];
        objective.policy_loss(costs, samples, clip, &mut grad[..n]);
        let mut scratch = [0.0f32; 64];
        let mut work = [SampleTerms::<M>::default(); 64];
        work[..n].copy_from_slice(samples);
        for t in 0..n {
            let h = 1e-3f32;
            work[t].log_ratio = samples[t].log_ratio + h;
            let up = objective
                .policy_loss(costs, &work[..n], clip, &mut scratch[..n])
                .loss as f64;
            work[t].log_ratio = samples[t].log_ratio - h;
            let down = objective
                .policy_loss(costs, &work[..n], clip, &mut scratch[..n])
                .loss as f64;
            work[t].log_ratio = samples[t].log_ratio;
            let numeric = (up - down) / (2.0 * h as f64);
            let err = (numeric - grad[t] as f64).abs();
            assert!(
                err < 2e-3 * (1.0 + numeric.abs()),
                "sample {t}: analytic {} numeric {numeric}",
                grad[t]
            );
        }
    }
}
