//! Adam with bias correction (Kingma & Ba 2014), PyTorch's formula (not its exact rounding:
//! torch updates `m` with `lerp_`, and we multiply by `1/√(1−β2^t)` where it divides).

use super::{Kernels, PORTABLE, Parameters};
use crate::math;

/// Adam's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// Decay of the first moment.
    pub beta1: f32,
    /// Decay of the second moment.
    pub beta2: f32,
    /// Added to the denominator.
    pub eps: f32,
}

impl AdamConfig {
    /// PyTorch's defaults with the given learning rate.
    pub const fn with_lr(lr: f32) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Parameters smaller than this ([`math::FLUSH`], 2⁻⁶⁴) after a step are set to zero.
///
/// Weight decay under Adam (the critics' `critic_l2`, OmniSafe's `critic_norm_coef`) shrinks
/// every weight that gets no data gradient geometrically: the weights of a constant-zero
/// observation feature, and whole hidden units once their signal is lost. Measured on
/// `appo bench` (point-goal, 2 epochs): cost-critic weights of the four always-zero features at
/// 5e-28, 4.7% of the critics' hidden activations below 1e-20, and the products with them
/// subnormal, each a microcode assist on x86; the update took 6.5–6.6 s per epoch. With this
/// flush (and [`math::tanh`]'s) it takes 4.3–5.0 s; with the CPU's flush-to-zero mode switched
/// on instead (a diagnostic only: it changes bits) 4.0–4.5 s. A weight of 2⁻⁶⁴ is noise next to
/// the sums of normal size it enters.
const PARAM_FLUSH: f32 = math::FLUSH;

/// Moments smaller than this are set to zero.
const TINY: f32 = 1e-30;

/// Flushes a moment below [`TINY`] to zero. A parameter whose gradient stays zero (the weights of
/// a constant observation feature) decays its moments geometrically through the subnormal range
/// for thousands of steps, and on x86 every operation on a subnormal costs a microcode assist:
/// measured, an update 1.56× slower with 20 of 60 features constant. The flush is ordinary code,
/// so the device computes the same bits; a moment of 1e-30 moves a parameter by < 1e-22.
#[inline]
fn flush_tiny(x: f32) -> f32 {
    if x.abs() < TINY { 0.0 } else { x }
}

/// Optimiser state for a parameter set of type `P`.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam<P> {
    /// First moment estimate.
    pub m: P,
    /// Second moment estimate.
    pub v: P,
    /// Steps taken.
    pub step: u32,
    /// Hyper-parameters.
    pub config: AdamConfig,
}

impl<P: Parameters> Adam<P> {
    /// Fresh state.
    pub fn new(config: AdamConfig) -> Self {
        Self {
            m: P::zeroed_like(),
            v: P::zeroed_like(),
            step: 0,
            config,
        }
    }

    /// One step on the [`PORTABLE`] kernels: see [`Adam::step_with`].
    pub fn step(&mut self, params: &mut P, grad: &P) {
        self.step_with(&PORTABLE, params, grad);
    }

    /// One step: `m ← β1 m + (1−β1) g`, `v ← β2 v + (1−β2) g²`,
    /// `p ← p − (lr / (1−β1^t)) · m / (√v · (1/√(1−β2^t)) + ε)` (PyTorch divides by
    /// `√(1−β2^t)`; multiplying by its reciprocal saves a division per parameter), each tensor
    /// by `kernels` ([`AdamStep::apply`]; the same bits on every implementation).
    pub fn step_with<K: Kernels>(&mut self, kernels: &K, params: &mut P, grad: &P) {
        self.step_scaled_with(kernels, params, grad, 1.0);
    }

    /// [`Adam::step_with`] on the gradient `grad_scale · grad`, each value scaled as Adam reads
    /// it: the same bits as scaling `grad` in place first (a gradient-norm clip) and then
    /// stepping, one pass over the gradient fewer. A scale of 1 leaves every value as it is.
    pub fn step_scaled_with<K: Kernels>(
        &mut self,
        kernels: &K,
        params: &mut P,
        grad: &P,
        grad_scale: f32,
    ) {
        self.step += 1;
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
        } = self.config;
        let bias1 = 1.0 - math::pow(beta1, self.step as f32);
        let bias2 = 1.0 - math::pow(beta2, self.step as f32);
        let step = AdamStep {
            beta1,
            beta2,
            eps,
            step_size: lr / bias1,
            inv_bias2_sqrt: 1.0 / math::sqrt(bias2),
            grad_scale,
        };
        P::zip4(params, grad, &mut self.m, &mut self.v, &mut |p, g, m, v| {
            kernels.adam(&step, p, g, m, v);
        });
    }
}

/// The constants of one Adam step, the same for every value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamStep {
    beta1: f32,
    beta2: f32,
    eps: f32,
    /// `lr / (1 − β1^t)`.
    step_size: f32,
    /// `1 / √(1 − β2^t)`.
    inv_bias2_sqrt: f32,
    /// What each gradient value is multiplied by before use (the clip's factor, or 1).
    grad_scale: f32,
}

impl AdamStep {
    /// The step on matching tensors: parameters `p`, gradient `g`, moments `m` and `v`, with
    /// [`math::sqrt`].
    #[inline(always)]
    pub fn apply(&self, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        self.apply_with(p, g, m, v, math::sqrt);
    }

    /// [`AdamStep::apply`] with the square root `sqrt`, which must be IEEE-754's correctly
    /// rounded one (as [`math::sqrt`] is) for the same bits: a host passes its CPU's
    /// instruction (`f32::sqrt`, a vector `vsqrtps` across the values), which costs a fraction
    /// of the software form.
    #[inline(always)]
    pub fn apply_with(
        &self,
        p: &mut [f32],
        g: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        sqrt: impl Fn(f32) -> f32,
    ) {
        let Self {
            beta1,
            beta2,
            eps,
            step_size,
            inv_bias2_sqrt,
            grad_scale,
        } = *self;
        let n = p.len().min(g.len()).min(m.len()).min(v.len());
        let (p, g, m, v) = (&mut p[..n], &g[..n], &mut m[..n], &mut v[..n]);
        for i in 0..n {
            let gi = g[i] * grad_scale;
            m[i] = flush_tiny(beta1 * m[i] + (1.0 - beta1) * gi);
            v[i] = flush_tiny(beta2 * v[i] + (1.0 - beta2) * gi * gi);
            let denom = sqrt(v[i]) * inv_bias2_sqrt + eps;
            let updated = p[i] - step_size * m[i] / denom;
            p[i] = if updated.abs() < PARAM_FLUSH {
                0.0
            } else {
                updated
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Dense;

    #[test]
    fn pure_weight_decay_reaches_zero_without_subnormals() {
        let mut params = Dense::<1, 1>::zeroed();
        params.weight[0][0] = 1e-3;
        params.bias[0] = -0.5;
        let mut opt = Adam::new(AdamConfig::with_lr(3e-4));
        let mut grad = Dense::<1, 1>::zeroed();
        let mut steps = 0;
        while params.weight[0][0] != 0.0 && steps < 200_000 {
            // The only gradient is the L2 term 2·l2·w, as for a constant-zero feature.
            grad.weight[0][0] = 2e-3 * params.weight[0][0];
            grad.bias[0] = 2e-3 * params.bias[0];
            opt.step(&mut params, &grad);
            for x in [params.weight[0][0], opt.m.weight[0][0], opt.v.weight[0][0]] {
                assert!(!x.is_subnormal(), "subnormal after {steps} steps");
            }
            steps += 1;
        }
        assert_eq!(params.weight[0][0], 0.0, "not flushed in {steps} steps");
    }

    #[test]
    fn normal_sized_steps_are_not_touched_by_the_flush() {
        let mut params = Dense::<1, 1>::zeroed();
        params.weight[0][0] = 0.25;
        let mut grad = Dense::<1, 1>::zeroed();
        grad.weight[0][0] = -0.5;
        let config = AdamConfig::with_lr(3e-4);
        let mut opt = Adam::new(config);
        opt.step(&mut params, &grad);
        // Step 1 by hand: m = 0.1·g, v = 0.001·g², bias corrections 0.1 and 0.001.
        let g = -0.5f32;
        let m = (1.0 - config.beta1) * g;
        let v = (1.0 - config.beta2) * g * g;
        let step_size = config.lr / (1.0 - config.beta1);
        let denom = math::sqrt(v) * (1.0 / math::sqrt(1.0 - config.beta2)) + config.eps;
        assert_eq!(
            params.weight[0][0].to_bits(),
            (0.25 - step_size * m / denom).to_bits()
        );
        // The bias saw a zero gradient and a zero parameter: it stays exactly zero.
        assert_eq!(params.bias[0].to_bits(), 0.0f32.to_bits());
    }
}
