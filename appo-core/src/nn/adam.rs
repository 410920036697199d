//! Adam with bias correction (Kingma & Ba 2014), PyTorch's formula (not its exact rounding:
//! torch updates `m` with `lerp_`, and we multiply by `1/√(1−β2^t)` where it divides).

use super::Parameters;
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

    /// One step: `m ← β1 m + (1−β1) g`, `v ← β2 v + (1−β2) g²`,
    /// `p ← p − (lr / (1−β1^t)) · m / (√v · (1/√(1−β2^t)) + ε)` (PyTorch divides by
    /// `√(1−β2^t)`; multiplying by its reciprocal saves a division per parameter).
    pub fn step(&mut self, params: &mut P, grad: &P) {
        self.step += 1;
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
        } = self.config;
        let bias1 = 1.0 - math::pow(beta1, self.step as f32);
        let bias2 = 1.0 - math::pow(beta2, self.step as f32);
        let step_size = lr / bias1;
        let inv_bias2_sqrt = 1.0 / math::sqrt(bias2);
        P::zip4(params, grad, &mut self.m, &mut self.v, &mut |p, g, m, v| {
            for i in 0..p.len() {
                let gi = g[i];
                m[i] = flush_tiny(beta1 * m[i] + (1.0 - beta1) * gi);
                v[i] = flush_tiny(beta2 * v[i] + (1.0 - beta2) * gi * gi);
                let denom = math::sqrt(v[i]) * inv_bias2_sqrt + eps;
                p[i] -= step_size * m[i] / denom;
            }
        });
    }
}
