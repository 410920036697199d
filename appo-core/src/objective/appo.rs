//! Augmented Proximal Policy Optimization (Dai, Ji, Yang, Zheng, Pan; AAAI 2023).
//!
//! # The objective
//! With the clipped reward surrogate (eq. 14) and the pessimistic clipped cost surrogates
//! (eq. 15) over a minibatch,
//!
//! ```text
//! L_R(θ)    = mean_t min( r_t(θ)·A^R_t,    clip(r_t(θ), 1−ε, 1+ε)·A^R_t    )      (14)
//! L_ci(θ)   = mean_t max( r_t(θ)·A^ci_t,   clip(r_t(θ), 1−ε, 1+ε)·A^ci_t   )      (15)
//! φ_i(θ)    = L_ci(θ) − b̂_i,      b̂_i = (b_i − J_ci(π_old)) / H
//! L(θ,λ,σ)  = −L_R(θ) + σ/2 · Σ_i ( max{ λ_i/σ + φ_i(θ), 0 }² − λ_i²/σ² )          (16)
//! ```
//!
//! and its gradient (eq. 10) is `−∇L_R + Σ_{i: φ_i ≥ −λ_i/σ} (λ_i + σ φ_i) ∇L_ci`: each cost
//! surrogate is weighted by `(λ_i + σ φ_i)₊`, the multiplier the next update would give.
//!
//! # Sign of b̂
//! The paper prints `b̂ = J_c(π_old) − b`. The constraint it linearises (eq. 4–5) is
//! `φ = J_c(π_old) + surrogate − b ≤ 0`, so `φ = surrogate − (b − J_c(π_old))` and the quantity
//! subtracted from the surrogate is `b − J_c(π_old)`; that is what we use.
//!
//! # One scale for `L_c` and `J_c`
//! `L_ci` is a per-step average of cost advantages; `J_ci` and `b_i` are costs per episode. Eq. (4)
//! bridges them with `1/(1−γ)`, which is exact for discounted costs. The benchmarks' `J_c` is the
//! undiscounted sum over an episode of `H` steps, and the change of that sum under a policy change
//! is, to first order, `H · E_t[r_t A^c_t]` (the sum of the per-step effects over the `H` visited
//! states). We therefore divide the whole constraint by `H` and work on the **per-step scale**:
//! `φ_i = L_ci + (J_ci − b_i)/H`. This keeps `λ_i` in the units PDO's multiplier has (a weight on
//! per-step cost advantages, next to standardised reward advantages, so λ ≈ O(1)), and it puts
//! the violation ν of eq. (17) and its threshold `1/σ` on the same scale. `H` is the task's
//! episode length ([`CostEstimate::horizon`]); for one-step tasks it is 1 and nothing changes.
//!
//! # Multiplier rules (Algorithm 1)
//! After each policy update, with `φ_i` now measured over the whole rollout at the new policy
//! (`L_ci(θ_new) + (J_ci(π_old) − b_i)/H`: the method of multipliers evaluates the constraint at
//! the new iterate):
//!
//! ```text
//! ν   = √ Σ_i max{ (J_ci − b_i)/H, −λ_i/σ }²                                         (17)
//! λ_i ← max{ λ_i + σ φ_i, 0 }                                                         (13)
//! σ   ← min(ρ σ, σ_max)   if ν > 1/σ
//! ```
//!
//! ν uses the multipliers and σ in force during the update (λ^k, σ_k), as eq. (17) writes.
//!
//! # Ablations
//! σ → 0 turns the penalty into the plain Lagrangian term `λ φ` (PDO; see
//! [`super::lagrangian`] for OmniSafe's form), and freezing λ at 0 gives the exterior-point
//! method (EPM) of the paper's Figure 5: [`Appo::exterior_point`].

use super::{
    CostEstimate, Multipliers, Objective, PolicyLoss, SampleTerms, clipped_max, clipped_min, ratio,
};
use crate::math;

/// APPO's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AppoConfig {
    /// Initial multiplier λ_0 for every cost.
    pub lambda_init: f32,
    /// Initial penalty factor σ_0 (> 0).
    pub sigma_init: f32,
    /// Growth factor ρ ≥ 1 applied when ν > 1/σ.
    pub rho: f32,
    /// Upper bound on σ.
    pub sigma_max: f32,
    /// Update λ by eq. (13); `false` is the exterior-point ablation (λ stays 0).
    pub update_lambda: bool,
}

impl Default for AppoConfig {
    fn default() -> Self {
        Self {
            lambda_init: 0.0,
            sigma_init: 1.0,
            rho: 1.05,
            sigma_max: 100.0,
            update_lambda: true,
        }
    }
}

/// A configuration error, naming the field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AppoConfigError {
    /// σ_0 must be finite and positive.
    SigmaInit(f32),
    /// ρ must be finite and at least 1.
    Rho(f32),
    /// σ_max must be finite and at least σ_0.
    SigmaMax(f32),
    /// λ_0 must be finite and non-negative.
    LambdaInit(f32),
}

impl core::fmt::Display for AppoConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::SigmaInit(v) => write!(f, "sigma_init must be > 0, got {v}"),
            Self::Rho(v) => write!(f, "rho must be >= 1, got {v}"),
            Self::SigmaMax(v) => write!(f, "sigma_max must be >= sigma_init, got {v}"),
            Self::LambdaInit(v) => write!(f, "lambda_init must be >= 0, got {v}"),
        }
    }
}

impl core::error::Error for AppoConfigError {}

/// The APPO objective and its multiplier state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Appo<const M: usize> {
    config: AppoConfig,
    state: Multipliers<M>,
}

impl<const M: usize> Appo<M> {
    /// APPO with validated hyper-parameters.
    pub fn new(config: AppoConfig) -> Result<Self, AppoConfigError> {
        if !(config.sigma_init.is_finite() && config.sigma_init > 0.0) {
            return Err(AppoConfigError::SigmaInit(config.sigma_init));
        }
        if !(config.rho.is_finite() && config.rho >= 1.0) {
            return Err(AppoConfigError::Rho(config.rho));
        }
        if !(config.sigma_max.is_finite() && config.sigma_max >= config.sigma_init) {
            return Err(AppoConfigError::SigmaMax(config.sigma_max));
        }
        if !(config.lambda_init.is_finite() && config.lambda_init >= 0.0) {
            return Err(AppoConfigError::LambdaInit(config.lambda_init));
        }
        let lambda = if config.update_lambda {
            config.lambda_init
        } else {
            0.0
        };
        Ok(Self {
            config,
            state: Multipliers::new(lambda, config.sigma_init),
        })
    }

    /// The exterior-point method: APPO's penalty with λ fixed at 0.
    pub fn exterior_point(config: AppoConfig) -> Result<Self, AppoConfigError> {
        Self::new(AppoConfig {
            update_lambda: false,
            ..config
        })
    }

    /// The hyper-parameters.
    pub fn config(&self) -> &AppoConfig {
        &self.config
    }
}

impl<const M: usize> Objective<M> for Appo<M> {
    fn name(&self) -> &'static str {
        if self.config.update_lambda {
            "appo"
        } else {
            "epm"
        }
    }

    fn policy_loss(
        &self,
        costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
        dloss_dlog_prob: &mut [f32],
    ) -> PolicyLoss<M> {
        let n = samples.len() as f32;
        let sigma = self.state.sigma;
        let lambda = self.state.lambda;
        let mut out = PolicyLoss::default();
        // Eq. (14) and (15): minibatch means of the surrogates.
        for s in samples {
            let r = ratio(s.log_ratio);
            out.reward_surrogate += clipped_min(r, s.reward_advantage, clip).0;
            for i in 0..M {
                out.cost_surrogate[i] += clipped_max(r, s.cost_advantage[i], clip).0;
            }
            if (r - 1.0).abs() > clip {
                out.clip_fraction += 1.0;
            }
        }
        out.reward_surrogate /= n;
        out.cost_surrogate.iter_mut().for_each(|c| *c /= n);
        out.clip_fraction /= n;

        // Eq. (16), and the weight (λ_i + σ φ_i)₊ of ∇L_ci from eq. (10).
        let gap = costs.step_gap();
        let mut penalty = 0.0;
        let mut weight = [0.0f32; M];
        for i in 0..M {
            let phi = out.cost_surrogate[i] + gap[i];
            let shifted = math::max(lambda[i] / sigma + phi, 0.0);
            let base = lambda[i] / sigma;
            penalty += 0.5 * sigma * (shifted * shifted - base * base);
            weight[i] = sigma * shifted;
        }
        out.loss = -out.reward_surrogate + penalty;

        for (s, d) in samples.iter().zip(dloss_dlog_prob.iter_mut()) {
            let r = ratio(s.log_ratio);
            let mut dratio = -clipped_min(r, s.reward_advantage, clip).1;
            for i in 0..M {
                dratio += weight[i] * clipped_max(r, s.cost_advantage[i], clip).1;
            }
            // ∂r/∂ln π = r.
            *d = dratio * r / n;
        }
        out
    }

    fn after_update(&mut self, costs: &CostEstimate<M>, cost_surrogate: &[f32; M]) {
        let gap = costs.step_gap();
        let sigma = self.state.sigma;
        // Eq. (17) with λ^k and σ_k.
        let mut nu_sq = 0.0;
        for i in 0..M {
            let v = math::max(gap[i], -self.state.lambda[i] / sigma);
            nu_sq += v * v;
        }
        let nu = math::sqrt(nu_sq);
        // Eq. (13) at the new policy.
        if self.config.update_lambda {
            for i in 0..M {
                let phi = cost_surrogate[i] + gap[i];
                self.state.lambda[i] = math::max(self.state.lambda[i] + sigma * phi, 0.0);
            }
        }
        // Algorithm 1: grow σ while the violation exceeds the threshold ε_k = 1/σ_k.
        if nu > 1.0 / sigma {
            self.state.sigma = math::min(sigma * self.config.rho, self.config.sigma_max);
        }
        self.state.nu = nu;
        self.state.steps += 1;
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

    fn samples() -> [SampleTerms<2>; 5] {
        [
            SampleTerms {
                log_ratio: 0.05,
                reward_advantage: 1.0,
                cost_advantage: [0.5, -0.2],
            },
            SampleTerms {
                log_ratio: 0.4,
                reward_advantage: 1.0,
                cost_advantage: [0.8, 0.3],
            },
            SampleTerms {
                log_ratio: 0.4,
                reward_advantage: -1.0,
                cost_advantage: [-0.6, 0.1],
            },
            SampleTerms {
                log_ratio: -0.4,
                reward_advantage: -0.7,
                cost_advantage: [0.9, -0.4],
            },
            SampleTerms {
                log_ratio: -0.1,
                reward_advantage: 0.7,
                cost_advantage: [-0.3, 0.6],
            },
        ]
    }

    fn appo(lambda: [f32; 2], sigma: f32) -> Appo<2> {
        let mut a = Appo::new(AppoConfig {
            sigma_init: sigma,
            ..Default::default()
        })
        .unwrap();
        a.state.lambda = lambda;
        a
    }

    #[test]
    fn gradient_matches_finite_differences_on_both_sides_of_the_max() {
        let s = samples();
        // Cost 0 active (far above the limit), cost 1 inactive (far below, λ small).
        let costs = CostEstimate {
            episode_cost: [30.0, 0.0],
            limit: [25.0, 25.0],
            horizon: 10.0,
        };
        for sigma in [0.5, 2.0, 10.0] {
            check_gradient(&appo([0.3, 0.01], sigma), &costs, &s, 0.2);
        }
    }

    /// Eq. (10): the policy gradient is `−∇L_R + Σ_i (λ_i + σφ_i)₊ ∇L_ci`.
    #[test]
    fn gradient_is_reward_plus_multiplier_weighted_cost_gradient() {
        let s = samples();
        let clip = 0.2;
        let n = s.len();
        for (episode_cost, lambda) in [([40.0, 10.0], [0.2, 0.0]), ([5.0, 24.0], [0.0, 3.0])] {
            let costs = CostEstimate {
                episode_cost,
                limit: [25.0, 25.0],
                horizon: 10.0,
            };
            let sigma = 4.0;
            let a = appo(lambda, sigma);
            let mut got = [0.0; 5];
            let loss = a.policy_loss(&costs, &s, clip, &mut got);
            let gap = costs.step_gap();
            for t in 0..n {
                let r = ratio(s[t].log_ratio);
                let mut want = -clipped_min(r, s[t].reward_advantage, clip).1;
                for i in 0..2 {
                    let phi = loss.cost_surrogate[i] + gap[i];
                    let w = (lambda[i] + sigma * phi).max(0.0);
                    want += w * clipped_max(r, s[t].cost_advantage[i], clip).1;
                }
                want *= r / n as f32;
                assert!(
                    (got[t] - want).abs() < 1e-6,
                    "sample {t}: {} vs {want}",
                    got[t]
                );
            }
        }
    }

    #[test]
    fn inactive_penalty_contributes_nothing() {
        let s = samples();
        // Far below the limit with λ = 0: the max is 0 and the loss is −L_R alone.
        let costs = CostEstimate {
            episode_cost: [0.0, 0.0],
            limit: [25.0, 25.0],
            horizon: 1.0,
        };
        let a = appo([0.0, 0.0], 3.0);
        let mut d = [0.0; 5];
        let l = a.policy_loss(&costs, &s, 0.2, &mut d);
        assert_eq!(l.loss, -l.reward_surrogate);
    }

    /// λ and σ rules against values computed by hand.
    #[test]
    fn multiplier_rules_step_by_step() {
        let mut a = Appo::<2>::new(AppoConfig {
            lambda_init: 0.5,
            sigma_init: 2.0,
            rho: 1.5,
            sigma_max: 4.0,
            update_lambda: true,
        })
        .unwrap();
        let costs = CostEstimate {
            episode_cost: [30.0, 10.0],
            limit: [25.0, 25.0],
            horizon: 10.0,
        };
        // gap = (0.5, −1.5); ν = √(0.5² + max(−1.5, −0.25)²) = √(0.25 + 0.0625) = 0.5590
        // φ = L_c + gap = (0.1 + 0.5, −0.2 − 1.5) = (0.6, −1.7)
        // λ = (max(0.5 + 2·0.6, 0), max(0.5 − 2·1.7, 0)) = (1.7, 0)
        // ν = 0.559 > 1/σ = 0.5 → σ = 3
        a.after_update(&costs, &[0.1, -0.2]);
        let m = a.multipliers();
        assert!((m.lambda[0] - 1.7).abs() < 1e-6 && m.lambda[1] == 0.0);
        assert!((m.nu - 0.559_017).abs() < 1e-5);
        assert_eq!(m.sigma, 3.0);
        // gap unchanged; ν = √(0.25 + max(−1.5, 0)²) = √(0.25 + 0) = 0.5 > 1/3 → σ = min(4.5, 4)
        // φ = (0 + 0.5, 0 − 1.5): λ = (1.7 + 3·0.5, max(0 − 4.5, 0)) = (3.2, 0)
        a.after_update(&costs, &[0.0, 0.0]);
        let m = a.multipliers();
        assert!((m.lambda[0] - 3.2).abs() < 1e-6 && m.lambda[1] == 0.0);
        assert!((m.nu - 0.5).abs() < 1e-6);
        assert_eq!(m.sigma, 4.0);
        // Satisfied with margin: gap = (−0.5, −1.5), ν = √(max(−0.5, −0.8)² + max(−1.5, 0)²)
        // = 0.5 > 0.25 → σ stays at its bound 4.
        let safe = CostEstimate {
            episode_cost: [20.0, 10.0],
            limit: [25.0, 25.0],
            horizon: 10.0,
        };
        a.after_update(&safe, &[0.0, 0.0]);
        let m = a.multipliers();
        assert!((m.lambda[0] - 1.2).abs() < 1e-6);
        assert_eq!(m.sigma, 4.0);
    }

    #[test]
    fn sigma_stays_when_violation_is_small_and_epm_keeps_lambda_zero() {
        let mut a = Appo::<1>::new(AppoConfig {
            sigma_init: 1.0,
            rho: 2.0,
            ..Default::default()
        })
        .unwrap();
        let costs = CostEstimate {
            episode_cost: [25.5],
            limit: [25.0],
            horizon: 1.0,
        };
        a.after_update(&costs, &[0.0]);
        assert_eq!(a.multipliers().sigma, 1.0);
        assert!((a.multipliers().lambda[0] - 0.5).abs() < 1e-6);
        let mut e = Appo::<1>::exterior_point(AppoConfig::default()).unwrap();
        e.after_update(&costs, &[0.3]);
        assert_eq!(e.multipliers().lambda[0], 0.0);
        assert_eq!(Objective::<1>::name(&e), "epm");
    }

    #[test]
    fn bad_config_is_rejected_by_field() {
        let bad = |c: AppoConfig| Appo::<1>::new(c).unwrap_err();
        assert_eq!(
            bad(AppoConfig {
                sigma_init: 0.0,
                ..Default::default()
            }),
            AppoConfigError::SigmaInit(0.0)
        );
        assert_eq!(
            bad(AppoConfig {
                rho: 0.5,
                ..Default::default()
            }),
            AppoConfigError::Rho(0.5)
        );
        assert!(matches!(
            bad(AppoConfig {
                sigma_max: f32::NAN,
                ..Default::default()
            }),
            AppoConfigError::SigmaMax(_)
        ));
    }
}
