//! What the algorithms differ in: the policy loss of one minibatch and the multiplier rules.
//!
//! The update loop ([`crate::update`]) owns rollouts, minibatches, critics and every backward
//! pass through the networks. An [`Objective`] sees, for each sample of a minibatch, the
//! log-ratio `ln π_θ(a|s) − ln π_old(a|s)`, the sample's KL between `π_old(·|s)` and `π_θ(·|s)`
//! and the advantages; it returns the loss and the loss's derivatives with respect to each sample's
//! log-probability and KL ([`SampleGrad`]). Its state (λ, σ, a PID controller's memory, …) is its
//! own type, changes only in [`Objective::before_update`] and [`Objective::after_update`], once
//! per epoch of data, and is checkpointed through [`Objective::save_state`] under its
//! [`Objective::name`]. It names its own metrics ([`Objective::metrics`]).
//!
//! The algorithms: [`appo`] (the paper's), [`lagrangian`] (PDO), [`ppo`] (unconstrained), and the
//! paper's first-order baselines [`pid`] (CPPO-PID), [`focops`] (FOCOPS), [`ipo`] (IPO) and
//! [`p3o`] (P3O), and the trust-region ones [`trpo_lagrangian`], [`cpo`] and [`pcpo`] (which
//! share [`single_constraint`]).
//!
//! The policy takes its step in one of two ways. *Proximal* objectives (APPO, PDO, PPO, EPM)
//! have their minibatch loss minimised by Adam inside the critics' minibatch loop. *Trust-region*
//! objectives (TRPO-Lagrangian, CPO, PCPO) return themselves from [`Objective::trust_region`]:
//! the update then takes one trust-region step per update on the whole batch, and the objective
//! decides, through [`TrustRegionObjective`], what the step increases, which constraint it
//! respects, the step's direction and the line search's checks.

pub mod appo;
pub mod cpo;
pub mod focops;
pub mod ipo;
pub mod lagrangian;
pub mod p3o;
pub mod pcpo;
pub mod pid;
pub mod ppo;
pub mod single_constraint;
pub mod state;
pub mod trpo_lagrangian;

pub use appo::{Appo, AppoConfig};
pub use cpo::Cpo;
pub use focops::{Focops, FocopsConfig, FocopsConfigError};
pub use ipo::{Ipo, IpoConfig, IpoConfigError};
pub use lagrangian::{Lagrangian, LagrangianConfig, LambdaOptimizer};
pub use p3o::{P3o, P3oConfig, P3oConfigError};
pub use pcpo::Pcpo;
pub use pid::{CppoPid, PidConfig, PidConfigError};
pub use ppo::Ppo;
pub use state::{StateError, StateReader, StateWriter};
pub use trpo_lagrangian::TrpoLagrangian;

pub use crate::policy::KlDirection;

use crate::math;
use crate::trust_region::{Acceptance, CpoCase, Products, StepCoefficients, TrustRegionConfig};

/// One sample of a minibatch as the objective sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleTerms<const M: usize> {
    /// `ln π_θ(a|s) − ln π_old(a|s)`.
    pub log_ratio: f32,
    /// The KL between `π_old(·|s)` and `π_θ(·|s)`, the way round [`Objective::kl_direction`]
    /// names (`KL(π_old ‖ π_θ)` unless the objective says otherwise); computed only for
    /// objectives whose [`Objective::uses_kl`] is true, else 0.
    pub kl: f32,
    /// Standardised reward advantage `A^R_t`.
    pub reward_advantage: f32,
    /// Centred cost advantages `A^{c_i}_t`.
    pub cost_advantage: [f32; M],
}

impl<const M: usize> Default for SampleTerms<M> {
    fn default() -> Self {
        Self {
            log_ratio: 0.0,
            kl: 0.0,
            reward_advantage: 0.0,
            cost_advantage: [0.0; M],
        }
    }
}

/// The derivatives of a minibatch loss with respect to one sample's terms.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SampleGrad {
    /// `∂loss/∂ln π_θ(a_t|s_t)`.
    pub log_prob: f32,
    /// `∂loss/∂KL_t`; ignored unless [`Objective::uses_kl`].
    pub kl: f32,
}

/// What the rollout says about the constraints of the behaviour policy `π_old`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostEstimate<const M: usize> {
    /// `J_{c_i}(π_old)`: mean cost per episode, summed as the task says (undiscounted, or
    /// discounted for the Run tasks: [`crate::env::CostSum`]).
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

/// One algorithm's loss and multiplier rules. `Send + Sync`, so a host may run the update on a
/// thread pool and compute the policy step on another thread than the critics'.
pub trait Objective<const M: usize>: Send + Sync {
    /// A short name (`appo`, `ppo`, `pdo`, …); also the tag of its state in a checkpoint.
    fn name(&self) -> &'static str;

    /// Whether [`Objective::policy_loss`] reads [`SampleTerms::kl`] (FOCOPS does); the update
    /// computes the per-sample KL and its gradient only then.
    fn uses_kl(&self) -> bool {
        false
    }

    /// Which way round [`SampleTerms::kl`] is taken, when [`Objective::uses_kl`]:
    /// `KL(π_old ‖ π_θ)` unless the objective needs the other (FOCOPS's `KL(π_θ ‖ π_old)`).
    fn kl_direction(&self) -> KlDirection {
        KlDirection::OldToNew
    }

    /// Called once with the new rollout, before any policy step.
    fn before_update(&mut self, costs: &CostEstimate<M>) {
        let _ = costs;
    }

    /// The loss of a minibatch; writes the loss's derivatives for each sample into `grads`
    /// (same length as `samples`).
    fn policy_loss(
        &self,
        costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
        grads: &mut [SampleGrad],
    ) -> PolicyLoss<M>;

    /// Called once after the policy update.
    fn after_update(&mut self, costs: &CostEstimate<M>) {
        let _ = costs;
    }

    /// Visits the objective's metrics in a fixed order, each a name and its values: one value
    /// for a scalar (σ), `M` values for a per-cost quantity (λ_i). The host writes one column
    /// per value.
    fn metrics(&self, visit: &mut dyn FnMut(&'static str, &[f32]));

    /// Writes the state a resumed run needs.
    fn save_state(&self, out: &mut StateWriter<'_>) -> Result<(), StateError>;

    /// Restores a state written by [`Objective::save_state`] of the same objective, validating
    /// every field; on error the objective is unchanged.
    fn load_state(&mut self, input: &mut StateReader<'_>) -> Result<(), StateError>;

    /// The objective as a trust-region method, if it is one (its implementors return
    /// `Some(self)`); `None`, the default, makes the policy step proximal.
    fn trust_region(&self) -> Option<&dyn TrustRegionObjective<M>> {
        None
    }
}

/// What a trust-region method decides. The step itself — full-batch gradients at `θ_old`, the
/// Fisher, conjugate gradient, the line search and the revert — is written once, in
/// [`crate::update`]; the method's file reads as its choices:
///
/// - **What the step increases.** The update evaluates [`Objective::policy_loss`] on the whole
///   batch with ε = ∞ (no clip: the trust region replaces it), so `−loss` is the surrogate the
///   step increases and the line search measures; its gradient at `θ_old` is `g`.
/// - **Which constraint it respects** ([`TrustRegionObjective::constrained_cost`]): cost `i`,
///   whose surrogate `L_ci = mean_t r_t A^ci_t` ([`PolicyLoss::cost_surrogate`] at ε = ∞) has the
///   gradient `b`, and whose constraint value the update passes per step,
///   `c = (J_ci(π_old) − b_i) / H` (see [`StepInputs::constraint`]).
/// - **The step** ([`TrustRegionObjective::plan`]): the coefficients of `F⁻¹g` and `F⁻¹b`, and
///   the checks of the line search.
pub trait TrustRegionObjective<const M: usize>: Objective<M> {
    /// Radius, damping, conjugate gradient, Fisher subsampling and line search.
    fn trust_region_config(&self) -> &TrustRegionConfig;

    /// The cost whose linearised constraint the step respects (`b` and `c` are computed only
    /// then); `None` for a step on `g` alone.
    fn constrained_cost(&self) -> Option<usize>;

    /// The step `a·F⁻¹g + k·F⁻¹b` and the line search's checks, from the products and the
    /// constraint.
    fn plan(&self, inputs: &StepInputs) -> StepPlan;
}

/// The scalars a trust-region step is decided from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInputs {
    /// `q = gᵀF⁻¹g`, `r = gᵀF⁻¹b`, `s = bᵀF⁻¹b` (`r` and `s` are 0 without a constrained cost).
    pub products: Products,
    /// `c = (J_ci(π_old) − b_i) / H`: the constraint value in the per-step units of `bᵀx` (the
    /// change of `L_ci` along `x`), 0 without a constrained cost. `J_c` and `b` are per episode;
    /// to first order an episode's cost changes by `H` times the per-step surrogate (the
    /// argument of [`appo`]'s "One scale for L_c and J_c"), so the linearised constraint
    /// `J_c(π_old) − b + H·bᵀx ≤ 0` reads `c + bᵀx ≤ 0`. Achiam et al.'s code divides by the mean
    /// episode length the same way; OmniSafe does not.
    pub constraint: f32,
    /// `bᵀb` (CPO's test for a negligible cost gradient), 0 without a constrained cost.
    pub cost_grad_sq: f32,
}

/// A trust-region method's step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepPlan {
    /// The coefficients of `F⁻¹g` and `F⁻¹b`.
    pub coefficients: StepCoefficients,
    /// What the line search checks.
    pub acceptance: Acceptance,
    /// CPO's case of the sub-problem (`None` for the other methods).
    pub cpo_case: Option<CpoCase>,
}

/// The value of `objective`'s metric `name` for cost `index` (or its only value), if it has one.
pub fn metric<const M: usize>(
    objective: &dyn Objective<M>,
    name: &str,
    index: usize,
) -> Option<f32> {
    let mut found = None;
    objective.metrics(&mut |n, values| {
        if n == name {
            found = values.get(index).or(values.first()).copied();
        }
    });
    found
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

    /// Central finite-difference check of both derivatives an objective writes (the KL one
    /// only for objectives that read the KL).
    pub fn check_gradient<const M: usize>(
        objective: &dyn Objective<M>,
        costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
    ) {
        let n = samples.len();
        let mut grad = [SampleGrad::default(); 64];
        objective.policy_loss(costs, samples, clip, &mut grad[..n]);
        let mut scratch = [SampleGrad::default(); 64];
        let mut work = [SampleTerms::<M>::default(); 64];
        work[..n].copy_from_slice(samples);
        let h = 1e-3f32;
        for t in 0..n {
            let fields: [fn(&mut SampleTerms<M>) -> &mut f32; 2] =
                [|w| &mut w.log_ratio, |w| &mut w.kl];
            let analytic = [grad[t].log_prob, grad[t].kl];
            for (k, field) in fields.iter().enumerate() {
                if k == 1 && !objective.uses_kl() {
                    continue;
                }
                let base = *field(&mut work[t]);
                let mut loss_at = |v: f32| {
                    *field(&mut work[t]) = v;
                    let loss = objective.policy_loss(costs, &work[..n], clip, &mut scratch[..n]);
                    loss.loss as f64
                };
                let numeric = (loss_at(base + h) - loss_at(base - h)) / (2.0 * h as f64);
                *field(&mut work[t]) = base;
                let err = (numeric - analytic[k] as f64).abs();
                assert!(
                    err < 2e-3 * (1.0 + numeric.abs()),
                    "sample {t}, derivative {k}: analytic {} numeric {numeric}",
                    analytic[k]
                );
            }
        }
    }
}
