//! Constrained Policy Optimization (Achiam, Held, Tamar & Abbeel 2017), as its authors'
//! implementation approximates it: one step per update from the linear-quadratic model of the
//! constrained problem around `θ_old`,
//!
//! ```text
//! max_x  gᵀx   subject to   c + bᵀx ≤ 0,   ½ xᵀF x ≤ δ
//! ```
//!
//! with `g` the gradient of the reward surrogate `L_R = mean_t r_t A^R_t`, `b` that of the cost
//! surrogate `L_c = mean_t r_t A^c_t`, `F` the Fisher of the batch-mean KL and
//! `c = (J_c(π_old) − b_lim)/H` the constraint value per step (see
//! [`super::StepInputs::constraint`]). Its dual gives `x = (F⁻¹g − ν F⁻¹b)/λ` from
//! `q = gᵀF⁻¹g`, `r = gᵀF⁻¹b`, `s = bᵀF⁻¹b` ([`crate::trust_region::cpo_step`], in the
//! reward-gradient sign convention); when no point of the trust region satisfies the linearised
//! constraint, the **infeasible recovery** `x = −√(2δ/s) F⁻¹b` only decreases the cost.
//!
//! The line search ([`Acceptance::cpo`]) keeps the first fraction of `x` whose batch KL is
//! within δ, whose cost surrogate rises by at most `max(−c, 0)` (the slack of a satisfied
//! constraint, none for a violated one) and, except in the recovery cases, whose reward surrogate
//! did not decrease; if none passes, the policy stays at `θ_old`.
//!
//! **One constraint.** The closed form solves the sub-problem for a single linear constraint;
//! with several, the dual has no closed form, and stepping on one of them (the most violated,
//! say) would step blindly across the others. So CPO here is for `M = 1`: [`Cpo::new`] refuses
//! any other `M` with [`TrustRegionError::Costs`](crate::trust_region::TrustRegionError::Costs).
//!
//! CPO carries no state between updates: no multiplier, nothing to checkpoint. What it shares
//! with PCPO is in [`super::single_constraint`]; this file is its step.

use super::single_constraint::{SingleConstraint, StepRule};
use super::{StepInputs, StepPlan};
use crate::trust_region::{Acceptance, cpo_step};

/// CPO for one cost: [`SingleConstraint::new`] refuses `M ≠ 1`.
pub type Cpo<const M: usize> = SingleConstraint<M, CpoStep>;

/// CPO's step: the closed-form solution of the dual, or the infeasible recovery.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CpoStep;

impl StepRule for CpoStep {
    const NAME: &'static str = "cpo";

    fn plan(inputs: &StepInputs, max_kl: f32) -> StepPlan {
        let cpo = cpo_step(
            &inputs.products,
            inputs.constraint,
            inputs.cost_grad_sq,
            max_kl,
        );
        StepPlan {
            coefficients: cpo.step,
            acceptance: Acceptance::cpo(cpo.case, inputs.constraint, max_kl),
            cpo_case: Some(cpo.case),
        }
    }
}
