//! The proximal policy step: the objective turns each sample's log-ratio (and KL) into the
//! loss's derivatives, the chain rule runs through the Gaussian log-density (and the KL) into the
//! log-std and, tile by tile, through the mean network, and Adam takes the step.

use super::critic::finite_step;
use super::{UpdateConfig, Workspace, diagnostics};
use crate::math;
use crate::nn::{Adam, Kernels, MlpCache, PORTABLE, Parameters, TILE, Tile};
use crate::objective::{CostEstimate, Objective, PolicyLoss, SampleGrad, SampleTerms};
use crate::policy::{GaussianPolicy, KlTerms, log_prob, log_prob_grad};
use crate::rollout::Sample;

/// The policy, its optimiser, the objective and the memory of the proximal steps.
pub(super) struct ProximalActor<
    'w,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
> {
    pub(super) policy: &'w mut GaussianPolicy<OBS, H, ACT>,
    pub(super) policy_opt: &'w mut Adam<GaussianPolicy<OBS, H, ACT>>,
    pub(super) objective: &'w dyn Objective<M>,
    /// The behaviour policy's log-std.
    pub(super) old_log_std: [f32; ACT],
    pub(super) actor_tiles: &'w mut [MlpCache<H, ACT>],
    pub(super) terms: &'w mut [SampleTerms<M>],
    pub(super) sample_grads: &'w mut [SampleGrad],
    pub(super) policy_grad: &'w mut GaussianPolicy<OBS, H, ACT>,
}

impl<const OBS: usize, const H: usize, const ACT: usize, const M: usize>
    ProximalActor<'_, OBS, H, ACT, M>
{
    /// One clipped Adam step on the minibatch loss of `order` (observations gathered in
    /// `inputs`), then the log-std bounds. Returns the loss and whether the step was taken
    /// (false: non-finite gradient, skipped).
    pub(super) fn step<K: Kernels>(
        &mut self,
        kernels: &K,
        samples: &[Sample<OBS, ACT, M>],
        order: &[u32],
        inputs: &[Tile<OBS>],
        costs: &CostEstimate<M>,
        config: &UpdateConfig,
    ) -> (PolicyLoss<M>, bool) {
        let mut parts = PolicyParts {
            inputs,
            actor_tiles: self.actor_tiles,
            terms: self.terms,
            sample_grads: self.sample_grads,
            policy_grad: self.policy_grad,
        };
        let loss = policy_gradient_parts(
            kernels,
            self.policy,
            &self.old_log_std,
            self.objective,
            samples,
            order,
            costs,
            config,
            &mut parts,
        );
        let ok = finite_step(
            kernels,
            self.policy,
            self.policy_opt,
            parts.policy_grad,
            config.max_grad_norm,
        );
        clamp_log_std(self.policy, config);
        (loss, ok)
    }

    /// The mean KL from the behaviour policy over the whole rollout (`x` is scratch).
    pub(super) fn mean_kl<K: Kernels>(
        &mut self,
        kernels: &K,
        samples: &[Sample<OBS, ACT, M>],
        x: &mut Tile<OBS>,
    ) -> f32 {
        diagnostics::mean_kl(
            kernels,
            self.policy,
            &self.old_log_std,
            samples,
            x,
            &mut self.actor_tiles[0],
        )
    }
}

/// Projects the log-std onto `[log_std_min, log_std_max]` (after every policy step).
pub(super) fn clamp_log_std<const OBS: usize, const H: usize, const ACT: usize>(
    policy: &mut GaussianPolicy<OBS, H, ACT>,
    config: &UpdateConfig,
) {
    for ls in policy.log_std.iter_mut() {
        *ls = math::min(math::max(*ls, config.log_std_min), config.log_std_max);
    }
}

/// The workspace slices the policy step uses.
pub(super) struct PolicyParts<
    'w,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
> {
    pub(super) inputs: &'w [Tile<OBS>],
    pub(super) actor_tiles: &'w mut [MlpCache<H, ACT>],
    pub(super) terms: &'w mut [SampleTerms<M>],
    pub(super) sample_grads: &'w mut [SampleGrad],
    pub(super) policy_grad: &'w mut GaussianPolicy<OBS, H, ACT>,
}

/// The policy loss of the minibatch `work.order[batch]` (observations already gathered into
/// `work.inputs` by [`super::gather`], tile by tile) and its gradient, written into
/// `work.policy_grad`. `old_log_std` is the behaviour policy's (for the per-sample KL of
/// objectives that read it). Panics if `batch` lies outside `work.order` or needs more tiles
/// than the workspace holds (misuse of the API, not bad data: [`super::update`] checks both).
/// The returned loss is the objective's minus `entropy_coef · H(π)`.
#[allow(clippy::too_many_arguments)]
pub fn policy_gradient<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    old_log_std: &[f32; ACT],
    objective: &dyn Objective<M>,
    samples: &[Sample<OBS, ACT, M>],
    batch: core::ops::Range<usize>,
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    work: &mut Workspace<'_, OBS, H, ACT, M>,
) -> PolicyLoss<M> {
    let Workspace {
        order,
        inputs,
        actor_tiles,
        terms,
        sample_grads,
        policy_grad,
        ..
    } = work;
    let mut parts = PolicyParts {
        inputs,
        actor_tiles,
        terms,
        sample_grads,
        policy_grad,
    };
    policy_gradient_parts(
        &PORTABLE,
        policy,
        old_log_std,
        objective,
        samples,
        &order[batch],
        costs,
        config,
        &mut parts,
    )
}

#[allow(clippy::too_many_arguments)]
pub(super) fn policy_gradient_parts<
    K: Kernels,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    kernels: &K,
    policy: &GaussianPolicy<OBS, H, ACT>,
    old_log_std: &[f32; ACT],
    objective: &dyn Objective<M>,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    parts: &mut PolicyParts<'_, OBS, H, ACT, M>,
) -> PolicyLoss<M> {
    let PolicyParts {
        inputs,
        actor_tiles,
        terms,
        sample_grads,
        policy_grad,
    } = parts;
    let n = order.len();
    // The variances of the KL, once per minibatch, and only for objectives that read it.
    let kl_terms = objective
        .uses_kl()
        .then(|| KlTerms::new(old_log_std, &policy.log_std));
    let direction = objective.kl_direction();
    // Forward every tile first: the APPO penalty needs the minibatch means before any gradient.
    for (j, chunk) in order.chunks(TILE).enumerate() {
        let cache = &mut actor_tiles[j];
        policy.mean.forward_tile_with(kernels, &inputs[j], cache);
        for (t, &idx) in chunk.iter().enumerate() {
            let s = &samples[idx as usize];
            let mean: [f32; ACT] = core::array::from_fn(|a| cache.y[a][t]);
            let lp = log_prob(&mean, &policy.log_std, &s.action);
            terms[j * TILE + t] = SampleTerms {
                log_ratio: lp - s.log_prob,
                kl: kl_terms
                    .as_ref()
                    .map_or(0.0, |k| k.kl_in(direction, &s.mean, &mean)),
                reward_advantage: s.reward_advantage,
                cost_advantage: s.cost_advantage,
            };
        }
    }
    let mut loss = objective.policy_loss(costs, &terms[..n], config.clip, &mut sample_grads[..n]);
    loss.loss -= config.entropy_coef * policy.entropy();

    let grad = &mut **policy_grad;
    grad.set_zero();
    for (j, chunk) in order.chunks(TILE).enumerate() {
        let cache = &actor_tiles[j];
        let mut dy = [[0.0; TILE]; ACT];
        for (t, &idx) in chunk.iter().enumerate() {
            let s = &samples[idx as usize];
            let mean: [f32; ACT] = core::array::from_fn(|a| cache.y[a][t]);
            let (d_mean, d_log_std) = log_prob_grad(&mean, &policy.log_std, &s.action);
            let d = sample_grads[j * TILE + t];
            for a in 0..ACT {
                dy[a][t] = d.log_prob * d_mean[a];
                grad.log_std[a] += d.log_prob * d_log_std[a];
            }
            if let Some(k) = &kl_terms {
                let (kl_mean, kl_log_std) = k.grad_in(direction, &s.mean, &mean);
                for a in 0..ACT {
                    dy[a][t] += d.kl * kl_mean[a];
                    grad.log_std[a] += d.kl * kl_log_std[a];
                }
            }
        }
        policy.mean.backward_tile_with(
            kernels,
            &inputs[j],
            cache,
            &dy,
            chunk.len(),
            &mut grad.mean,
            None,
        );
    }
    // Entropy bonus: −c·H(π), ∂H/∂log_std_j = 1.
    for g in grad.log_std.iter_mut() {
        *g -= config.entropy_coef;
    }
    loss
}
