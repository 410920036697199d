//! PDO / PPO-Lagrangian (Chow et al. 2017; Ray, Achiam & Amodei 2019), as OmniSafe implements
//! it. APPO reduces to a Lagrangian method at σ = 0; OmniSafe's form differs from that limit in
//! two ways kept here: the combined advantage's `1/(1+λ)` normaliser and Adam on λ.
//!
//! Deviations from OmniSafe: `J_c` is this rollout's mean episode cost (OmniSafe averages a
//! window of the last 100 finished episodes, which adds lag), and λ has an upper bound (OmniSafe:
//! none by default; here 100).
//!
//! Before each policy update the multiplier takes one ascent step on `λ_i (J_ci(π_old) − b_i)`
//! and is projected onto `[0, λ_max]`:
//!
//! ```text
//! SGD:  λ_i ← clamp(λ_i + η (J_ci − b_i), 0, λ_max)
//! Adam: λ_i ← clamp(λ_i − Adam_η(−(J_ci − b_i)), 0, λ_max)      (OmniSafe's default, η = 0.035)
//! ```
//!
//! The policy then maximises the clipped surrogate of the combined advantage
//! `Â_t = (A^R_t − Σ_i λ_i A^ci_t) / (1 + Σ_i λ_i)`, i.e. minimises
//! `−mean_t min(r_t Â_t, clip(r_t) Â_t)`.

use super::{
    CostEstimate, Multipliers, Objective, PolicyLoss, SampleTerms, clipped_max, clipped_min, ratio,
};
use crate::math;

/// How λ climbs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LambdaOptimizer {
    /// Plain projected gradient ascent.
    Sgd,
    /// Adam on the loss `−λ (J_c − b)`, as OmniSafe's `Lagrange` class (β = 0.9, 0.999).
    Adam,
}

/// PDO's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LagrangianConfig {
    /// Initial multiplier (OmniSafe: 0.001).
    pub lambda_init: f32,
    /// Learning rate of λ (OmniSafe: 0.035).
    pub lambda_lr: f32,
    /// Upper bound on λ.
    pub lambda_max: f32,
    /// How λ climbs.
    pub optimizer: LambdaOptimizer,
}

impl Default for LagrangianConfig {
    fn default() -> Self {
        Self {
            lambda_init: 0.001,
            lambda_lr: 0.035,
            lambda_max: 100.0,
            optimizer: LambdaOptimizer::Adam,
        }
    }
}

/// The Lagrangian objective and its multipliers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lagrangian<const M: usize> {
    config: LagrangianConfig,
    state: Multipliers<M>,
}

impl<const M: usize> Lagrangian<M> {
    /// PDO with the given hyper-parameters (λ_0 is clamped into `[0, λ_max]`).
    pub fn new(config: LagrangianConfig) -> Self {
        let lambda = config.lambda_init.clamp(0.0, config.lambda_max);
        Self {
            config,
            state: Multipliers::new(lambda, 0.0),
        }
    }
}

impl<const M: usize> Objective<M> for Lagrangian<M> {
    fn name(&self) -> &'static str {
        "pdo"
    }

    fn before_update(&mut self, costs: &CostEstimate<M>) {
        let LagrangianConfig {
            lambda_lr,
            lambda_max,
            optimizer,
            ..
        } = self.config;
        self.state.steps += 1;
        for i in 0..M {
            let ascent = costs.episode_cost[i] - costs.limit[i];
            let lambda = match optimizer {
                LambdaOptimizer::Sgd => self.state.lambda[i] + lambda_lr * ascent,
                LambdaOptimizer::Adam => {
                    let (beta1, beta2, eps) = (0.9f32, 0.999f32, 1e-8f32);
                    let g = -ascent;
                    let [m, v] = &mut self.state.moments[i];
                    *m = beta1 * *m + (1.0 - beta1) * g;
                    *v = beta2 * *v + (1.0 - beta2) * g * g;
                    let t = self.state.steps as f32;
                    let bias1 = 1.0 - math::pow(beta1, t);
                    let bias2_sqrt = math::sqrt(1.0 - math::pow(beta2, t));
                    self.state.lambda[i]
                        - (lambda_lr / bias1) * *m / (math::sqrt(*v) / bias2_sqrt + eps)
                }
            };
            self.state.lambda[i] = lambda.clamp(0.0, lambda_max);
        }
    }

    fn policy_loss(
        &self,
        _costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
        dloss_dlog_prob: &mut [f32],
    ) -> PolicyLoss<M> {
        let n = samples.len() as f32;
        let lambda = self.state.lambda;
        let mut lambda_sum = 0.0;
        for &l in &lambda {
            lambda_sum += l;
        }
        let scale = 1.0 / (1.0 + lambda_sum);
        let mut out = PolicyLoss::default();
        let mut combined_surrogate = 0.0;
        for (s, d) in samples.iter().zip(dloss_dlog_prob.iter_mut()) {
            let r = ratio(s.log_ratio);
            let mut adv = s.reward_advantage;
            for i in 0..M {
                adv -= lambda[i] * s.cost_advantage[i];
                out.cost_surrogate[i] += clipped_max(r, s.cost_advantage[i], clip).0;
            }
            let combined = adv * scale;
            let (value, dvalue) = clipped_min(r, combined, clip);
            combined_surrogate += value;
            out.reward_surrogate += clipped_min(r, s.reward_advantage, clip).0;
            if (r - 1.0).abs() > clip {
                out.clip_fraction += 1.0;
            }
            *d = -dvalue * r / n;
        }
        out.reward_surrogate /= n;
        out.cost_surrogate.iter_mut().for_each(|c| *c /= n);
        out.clip_fraction /= n;
        out.loss = -combined_surrogate / n;
        out
    }

    fn multipliers(&self) -> Multipliers<M> {
        self.state
    }

    fn set_multipliers(&mut self, multipliers: Multipliers<M>) {
        self.state = multipliers;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objective::test_support::check_gradient;

    #[test]
    fn gradient_matches_finite_differences() {
        let samples = [
            SampleTerms {
                log_ratio: 0.05,
                reward_advantage: 1.0,
                cost_advantage: [0.5],
            },
            SampleTerms {
                log_ratio: 0.4,
                reward_advantage: 1.0,
                cost_advantage: [0.8],
            },
            SampleTerms {
                log_ratio: -0.4,
                reward_advantage: -0.7,
                cost_advantage: [0.9],
            },
            SampleTerms {
                log_ratio: -0.1,
                reward_advantage: 0.7,
                cost_advantage: [-0.3],
            },
        ];
        let mut pdo = Lagrangian::<1>::new(LagrangianConfig::default());
        pdo.state.lambda = [0.8];
        let costs = CostEstimate {
            episode_cost: [30.0],
            limit: [25.0],
            horizon: 1.0,
        };
        check_gradient(&pdo, &costs, &samples, 0.2);
    }

    #[test]
    fn sgd_and_adam_lambda_steps() {
        let costs = CostEstimate {
            episode_cost: [30.0],
            limit: [25.0],
            horizon: 1.0,
        };
        let mut sgd = Lagrangian::<1>::new(LagrangianConfig {
            lambda_init: 0.1,
            lambda_lr: 0.01,
            lambda_max: 1.0,
            optimizer: LambdaOptimizer::Sgd,
        });
        sgd.before_update(&costs);
        assert!((sgd.multipliers().lambda[0] - 0.15).abs() < 1e-7);
        let low = CostEstimate {
            episode_cost: [0.0],
            limit: [25.0],
            horizon: 1.0,
        };
        sgd.before_update(&low);
        assert_eq!(sgd.multipliers().lambda[0], 0.0);
        // Adam's first step moves by lr·sign(gradient): 0.001 + 0.035.
        let mut adam = Lagrangian::<1>::new(LagrangianConfig::default());
        adam.before_update(&costs);
        assert!((adam.multipliers().lambda[0] - 0.036).abs() < 1e-6);
    }
}
