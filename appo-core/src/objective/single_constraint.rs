//! What CPO and PCPO share: a trust-region step against one linearised cost constraint, with no
//! state between updates.
//!
//! Both take PPO's surrogates unclipped (the trust region bounds the step instead), both refuse
//! `M ≠ 1` (their step has a closed form for one half-space only), neither has a multiplier or
//! anything to checkpoint. They differ only in the step they take and what its line search
//! checks: that is a [`StepRule`], written in [`super::cpo`] and [`super::pcpo`].

use super::{
    CostEstimate, Objective, PolicyLoss, Ppo, SampleGrad, SampleTerms, StateError, StateReader,
    StateWriter, StepInputs, StepPlan, TrustRegionObjective,
};
use crate::trust_region::{TrustRegionConfig, TrustRegionError};
use core::marker::PhantomData;

/// The step of a single-constraint trust-region method.
pub trait StepRule: Copy + core::fmt::Debug + PartialEq + Send + Sync {
    /// The algorithm's name in checkpoints and metrics.
    const NAME: &'static str;

    /// The coefficients of `F⁻¹g` and `F⁻¹b` and the line search's checks, from the scalars
    /// of this update and the trust-region radius `max_kl`.
    fn plan(inputs: &StepInputs, max_kl: f32) -> StepPlan;
}

/// A trust-region method for one cost, stepping by the rule `R`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SingleConstraint<const M: usize, R> {
    trust_region: TrustRegionConfig,
    rule: PhantomData<R>,
}

impl<const M: usize, R: StepRule> SingleConstraint<M, R> {
    /// The method with validated trust-region settings; `M` must be 1.
    pub fn new(trust_region: TrustRegionConfig) -> Result<Self, TrustRegionError> {
        if M != 1 {
            return Err(TrustRegionError::Costs { m: M });
        }
        trust_region.validate()?;
        Ok(Self {
            trust_region,
            rule: PhantomData,
        })
    }
}

impl<const M: usize, R: StepRule> Objective<M> for SingleConstraint<M, R> {
    fn name(&self) -> &'static str {
        R::NAME
    }

    /// PPO's surrogates, which at ε = ∞ are `L_R` and `L_c` unclipped.
    fn policy_loss(
        &self,
        costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
        grads: &mut [SampleGrad],
    ) -> PolicyLoss<M> {
        Ppo.policy_loss(costs, samples, clip, grads)
    }

    /// No multipliers: no metrics.
    fn metrics(&self, _visit: &mut dyn FnMut(&'static str, &[f32])) {}

    /// No state.
    fn save_state(&self, _out: &mut StateWriter<'_>) -> Result<(), StateError> {
        Ok(())
    }

    fn load_state(&mut self, _input: &mut StateReader<'_>) -> Result<(), StateError> {
        Ok(())
    }

    fn trust_region(&self) -> Option<&dyn TrustRegionObjective<M>> {
        Some(self)
    }
}

impl<const M: usize, R: StepRule> TrustRegionObjective<M> for SingleConstraint<M, R> {
    fn trust_region_config(&self) -> &TrustRegionConfig {
        &self.trust_region
    }

    fn constrained_cost(&self) -> Option<usize> {
        Some(0)
    }

    fn plan(&self, inputs: &StepInputs) -> StepPlan {
        R::plan(inputs, self.trust_region.max_kl)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Cpo, Pcpo};
    use super::*;

    #[test]
    fn only_one_cost_and_valid_settings() {
        assert!(Cpo::<1>::new(TrustRegionConfig::cpo(2)).is_ok());
        assert!(Pcpo::<1>::new(TrustRegionConfig::pcpo(2)).is_ok());
        assert_eq!(
            Cpo::<2>::new(TrustRegionConfig::cpo(2)),
            Err(TrustRegionError::Costs { m: 2 })
        );
        assert_eq!(
            Pcpo::<3>::new(TrustRegionConfig::pcpo(2)),
            Err(TrustRegionError::Costs { m: 3 })
        );
        assert_eq!(
            Cpo::<0>::new(TrustRegionConfig::cpo(2)),
            Err(TrustRegionError::Costs { m: 0 })
        );
        let mut bad = TrustRegionConfig::cpo(2);
        bad.max_kl = -1.0;
        assert_eq!(
            Pcpo::<1>::new(bad),
            Err(TrustRegionError::Config { field: "max_kl" })
        );
    }

    #[test]
    fn names_and_no_state() {
        let cpo = Cpo::<1>::new(TrustRegionConfig::cpo(2)).unwrap();
        let pcpo = Pcpo::<1>::new(TrustRegionConfig::pcpo(2)).unwrap();
        assert_eq!(Objective::<1>::name(&cpo), "cpo");
        assert_eq!(Objective::<1>::name(&pcpo), "pcpo");
        assert_eq!(cpo.constrained_cost(), Some(0));
        assert!(Objective::<1>::trust_region(&pcpo).is_some());
        let mut names = 0;
        cpo.metrics(&mut |_, _| names += 1);
        assert_eq!(names, 0);
    }
}
