//! Projection-Based Constrained Policy Optimization (Yang, Rosca, Narasimhan & Ramadge 2020), in
//! the KL metric: first the TRPO step on the reward surrogate, then its projection onto the
//! linearised cost constraint,
//!
//! ```text
//! x_T = √(2δ/q) · F⁻¹g                                  (reward improvement)
//! x   = x_T − max(0, (bᵀx_T + c)/s) · F⁻¹b              (projection, metric F)
//! ```
//!
//! with `g`, `b`, `q = gᵀF⁻¹g`, `s = bᵀF⁻¹b` as in [`super::cpo`] and `c = (J_c(π_old) − b_lim)/H`
//! per step ([`super::StepInputs::constraint`]); [`crate::trust_region::pcpo_step`] computes the
//! coefficients. A step that would violate the linearised constraint ends on its boundary; one
//! that satisfies it is TRPO's. The line search ([`Acceptance::pcpo`], OmniSafe's CPO search with
//! its default recovery case) checks the batch KL and that the cost surrogate rises by at most
//! `max(−c, 0)`, not the reward.
//!
//! As for CPO, the projection is onto one half-space: [`Pcpo::new`] refuses `M ≠ 1` (projecting
//! onto the intersection of several is a QP PCPO does not specify). No state between updates.
//! What it shares with CPO is in [`super::single_constraint`]; this file is its step.

use super::single_constraint::{SingleConstraint, StepRule};
use super::{StepInputs, StepPlan};
use crate::trust_region::{Acceptance, pcpo_step};

/// PCPO for one cost: [`SingleConstraint::new`] refuses `M ≠ 1`.
pub type Pcpo<const M: usize> = SingleConstraint<M, PcpoStep>;

/// PCPO's step: TRPO's reward step projected onto the linearised constraint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PcpoStep;

impl StepRule for PcpoStep {
    const NAME: &'static str = "pcpo";

    fn plan(inputs: &StepInputs, max_kl: f32) -> StepPlan {
        StepPlan {
            coefficients: pcpo_step(&inputs.products, inputs.constraint, max_kl),
            acceptance: Acceptance::pcpo(inputs.constraint, max_kl),
            cpo_case: None,
        }
    }
}
