//! PPO (Schulman et al. 2017), unconstrained: minimise `−L_R` (eq. 14). Used to calibrate the
//! speed limits of the Run tasks.

use super::{
    CostEstimate, Multipliers, Objective, PolicyLoss, SampleTerms, clipped_max, clipped_min, ratio,
};

/// The unconstrained clipped surrogate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Ppo;

impl<const M: usize> Objective<M> for Ppo {
    fn name(&self) -> &'static str {
        "ppo"
    }

    fn policy_loss(
        &self,
        _costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
        dloss_dlog_prob: &mut [f32],
    ) -> PolicyLoss<M> {
        let n = samples.len() as f32;
        let mut out = PolicyLoss::default();
        for (s, d) in samples.iter().zip(dloss_dlog_prob.iter_mut()) {
            let r = ratio(s.log_ratio);
            let (value, dvalue) = clipped_min(r, s.reward_advantage, clip);
            out.reward_surrogate += value;
            for i in 0..M {
                out.cost_surrogate[i] += clipped_max(r, s.cost_advantage[i], clip).0;
            }
            if (r - 1.0).abs() > clip {
                out.clip_fraction += 1.0;
            }
            *d = -dvalue * r / n;
        }
        out.reward_surrogate /= n;
        out.cost_surrogate.iter_mut().for_each(|c| *c /= n);
        out.clip_fraction /= n;
        out.loss = -out.reward_surrogate;
        out
    }

    fn multipliers(&self) -> Multipliers<M> {
        Multipliers::new(0.0, 0.0)
    }

    fn set_multipliers(&mut self, _multipliers: Multipliers<M>) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objective::test_support::check_gradient;

    #[test]
    fn gradient_matches_finite_differences_in_and_out_of_clip() {
        let samples = [
            SampleTerms {
                log_ratio: 0.05,
                reward_advantage: 1.0,
                cost_advantage: [0.0],
            },
            SampleTerms {
                log_ratio: 0.4,
                reward_advantage: 1.0,
                cost_advantage: [0.0],
            },
            SampleTerms {
                log_ratio: 0.4,
                reward_advantage: -1.0,
                cost_advantage: [0.0],
            },
            SampleTerms {
                log_ratio: -0.4,
                reward_advantage: -0.7,
                cost_advantage: [0.0],
            },
            SampleTerms {
                log_ratio: -0.4,
                reward_advantage: 0.7,
                cost_advantage: [0.0],
            },
        ];
        let costs = CostEstimate {
            episode_cost: [0.0],
            limit: [1.0],
            horizon: 1.0,
        };
        check_gradient(&Ppo, &costs, &samples, 0.2);
    }
}
