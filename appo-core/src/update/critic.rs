//! One step of a critic: the MSE to the λ-return plus weight decay, its gradient by the MLP's
//! backward pass, a clipped Adam step that skips non-finite gradients.

use super::UpdateConfig;
use crate::nn::{
    Adam, Kernels, Mlp, MlpCache, PORTABLE, Parameters, TILE, Tile, clip_factor, grad_norm_with,
    vector,
};
use crate::rollout::Sample;

/// One Adam step of a critic on the MSE to `target`, plus `critic_l2·‖θ‖²`.
/// Returns the MSE and whether the step was taken (false: non-finite gradient, skipped).
#[allow(clippy::too_many_arguments)]
pub(super) fn critic_step<
    K: Kernels,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    kernels: &K,
    critic: &mut Mlp<OBS, H, 1>,
    opt: &mut Adam<Mlp<OBS, H, 1>>,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    inputs: &[Tile<OBS>],
    target: impl Fn(&Sample<OBS, ACT, M>) -> f32,
    config: &UpdateConfig,
    tile: &mut MlpCache<H, 1>,
    grad: &mut Mlp<OBS, H, 1>,
) -> (f32, bool) {
    let loss = critic_gradient_with(
        kernels,
        critic,
        samples,
        order,
        inputs,
        target,
        config.critic_l2,
        tile,
        grad,
    );
    let ok = finite_step(kernels, critic, opt, grad, config.max_grad_norm);
    (loss, ok)
}

/// Gradient of `mean_t (V(s_t) − target_t)² + l2·‖θ‖²` over `order` (whose observations
/// `inputs` holds, gathered tile by tile), written into `grad`; returns the MSE.
#[allow(clippy::too_many_arguments)]
pub fn critic_gradient<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    critic: &Mlp<OBS, H, 1>,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    inputs: &[Tile<OBS>],
    target: impl Fn(&Sample<OBS, ACT, M>) -> f32,
    l2: f32,
    tile: &mut MlpCache<H, 1>,
    grad: &mut Mlp<OBS, H, 1>,
) -> f32 {
    critic_gradient_with(
        &PORTABLE, critic, samples, order, inputs, target, l2, tile, grad,
    )
}

/// [`critic_gradient`] on the given kernels.
#[allow(clippy::too_many_arguments)]
pub(super) fn critic_gradient_with<
    K: Kernels,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    kernels: &K,
    critic: &Mlp<OBS, H, 1>,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    inputs: &[Tile<OBS>],
    target: impl Fn(&Sample<OBS, ACT, M>) -> f32,
    l2: f32,
    tile: &mut MlpCache<H, 1>,
    grad: &mut Mlp<OBS, H, 1>,
) -> f32 {
    let n = order.len() as f32;
    grad.set_zero();
    let mut loss = 0.0;
    for (chunk, x) in order.chunks(TILE).zip(inputs.iter()) {
        critic.forward_tile_with(kernels, x, tile);
        let mut dy = [[0.0; TILE]; 1];
        for (t, &idx) in chunk.iter().enumerate() {
            let err = tile.y[0][t] - target(&samples[idx as usize]);
            loss += err * err;
            dy[0][t] = 2.0 * err / n;
        }
        critic.backward_tile_with(kernels, x, tile, &dy, chunk.len(), grad, None);
    }
    if l2 > 0.0 {
        vector::axpy_with(kernels, grad, 2.0 * l2, critic);
    }
    loss / n
}

/// Clips and applies a gradient unless it is not finite: the bits of
/// [`crate::nn::clip_grad_norm`] then [`Adam::step_with`], with the clip's scaling done as Adam
/// reads each value (`grad` itself is left unscaled).
pub(super) fn finite_step<K: Kernels, P: Parameters>(
    kernels: &K,
    params: &mut P,
    opt: &mut Adam<P>,
    grad: &P,
    max_norm: f32,
) -> bool {
    let norm = grad_norm_with(kernels, grad);
    if !norm.is_finite() {
        return false;
    }
    opt.step_scaled_with(kernels, params, grad, clip_factor(norm, max_norm));
    true
}

/// The MSEs of one minibatch's critic steps and how many were skipped.
pub(super) struct CriticSteps<const M: usize> {
    pub(super) reward: f32,
    pub(super) cost: [f32; M],
    pub(super) skipped: u32,
}

/// The critics, their optimisers and the memory of their steps.
pub(super) struct Critics<'w, const OBS: usize, const H: usize, const M: usize> {
    pub(super) reward_critic: &'w mut Mlp<OBS, H, 1>,
    pub(super) cost_critics: &'w mut [Mlp<OBS, H, 1>; M],
    pub(super) reward_opt: &'w mut Adam<Mlp<OBS, H, 1>>,
    pub(super) cost_opts: &'w mut [Adam<Mlp<OBS, H, 1>>; M],
    pub(super) tile: &'w mut MlpCache<H, 1>,
    pub(super) grad: &'w mut Mlp<OBS, H, 1>,
}

impl<const OBS: usize, const H: usize, const M: usize> Critics<'_, OBS, H, M> {
    /// One step of the reward critic, then of each cost critic, on the minibatch `order`
    /// (observations gathered in `inputs`).
    pub(super) fn step<K: Kernels, const ACT: usize>(
        &mut self,
        kernels: &K,
        samples: &[Sample<OBS, ACT, M>],
        order: &[u32],
        inputs: &[Tile<OBS>],
        config: &UpdateConfig,
    ) -> CriticSteps<M> {
        let mut out = CriticSteps {
            reward: 0.0,
            cost: [0.0; M],
            skipped: 0,
        };
        let (loss, ok) = critic_step(
            kernels,
            self.reward_critic,
            self.reward_opt,
            samples,
            order,
            inputs,
            |s| s.reward_return,
            config,
            self.tile,
            self.grad,
        );
        out.reward = loss;
        out.skipped += u32::from(!ok);
        for i in 0..M {
            let (loss, ok) = critic_step(
                kernels,
                &mut self.cost_critics[i],
                &mut self.cost_opts[i],
                samples,
                order,
                inputs,
                |s| s.cost_return[i],
                config,
                self.tile,
                self.grad,
            );
            out.cost[i] = loss;
            out.skipped += u32::from(!ok);
        }
        out
    }
}
