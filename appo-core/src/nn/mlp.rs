//! A multilayer perceptron with two tanh hidden layers: `y = W3·tanh(W2·tanh(W1·x + b1) + b2) + b3`.

use super::{Dense, Kernels, MulAdd, PORTABLE, Separate, TILE, Tile};
use crate::math;

/// An MLP from `I` inputs through two tanh layers of `H` units to `O` linear outputs.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp<const I: usize, const H: usize, const O: usize> {
    /// Input → first hidden layer.
    pub l1: Dense<I, H>,
    /// First → second hidden layer.
    pub l2: Dense<H, H>,
    /// Second hidden layer → outputs.
    pub l3: Dense<H, O>,
}

/// Activations of one tile kept for the backward pass (the inputs are the caller's, so several
/// networks can share one gathered input tile).
#[derive(Clone, Debug)]
pub struct MlpCache<const H: usize, const O: usize> {
    /// First hidden layer after tanh.
    pub h1: Tile<H>,
    /// Second hidden layer after tanh.
    pub h2: Tile<H>,
    /// Outputs.
    pub y: Tile<O>,
}

impl<const H: usize, const O: usize> MlpCache<H, O> {
    /// A zeroed cache.
    pub const fn new() -> Self {
        Self {
            h1: [[0.0; TILE]; H],
            h2: [[0.0; TILE]; H],
            y: [[0.0; TILE]; O],
        }
    }
}

impl<const H: usize, const O: usize> Default for MlpCache<H, O> {
    fn default() -> Self {
        Self::new()
    }
}

/// `tanh` of every value of a tile. (One flat loop: with a loop per feature row, LLVM may
/// vectorise across rows with gathers.)
#[inline(always)]
pub(super) fn tanh_in_place<A: MulAdd, const F: usize>(tile: &mut Tile<F>) {
    for v in tile.as_flattened_mut() {
        *v = math::tanh_with::<A>(*v);
    }
}

/// `d ← d ⊙ (1 − h²)`, the derivative of tanh expressed through its output.
#[inline(always)]
pub(super) fn tanh_backward<const F: usize>(h: &Tile<F>, d: &mut Tile<F>) {
    for (dv, &hv) in d.as_flattened_mut().iter_mut().zip(h.as_flattened()) {
        *dv *= 1.0 - hv * hv;
    }
}

impl<const I: usize, const H: usize, const O: usize> Mlp<I, H, O> {
    /// All parameters zero.
    pub const fn zeroed() -> Self {
        Self {
            l1: Dense::zeroed(),
            l2: Dense::zeroed(),
            l3: Dense::zeroed(),
        }
    }

    /// Number of scalar parameters.
    pub const PARAMS: usize = H * I + H + H * H + H + O * H + O;

    /// One sample with [`Separate`] rounding (the deployed policy's), computed exactly as each
    /// sample of [`Mlp::forward_tile`].
    pub fn forward(&self, x: &[f32; I]) -> [f32; O] {
        self.forward_with::<Separate>(x)
    }

    /// One sample, computed exactly as each sample of [`Mlp::forward_tile_with`] for the same `A`.
    pub fn forward_with<A: MulAdd>(&self, x: &[f32; I]) -> [f32; O] {
        let mut h1 = [0.0; H];
        self.l1.forward_with::<A>(x, &mut h1);
        h1.iter_mut().for_each(|v| *v = math::tanh_with::<A>(*v));
        let mut h2 = [0.0; H];
        self.l2.forward_with::<A>(&h1, &mut h2);
        h2.iter_mut().for_each(|v| *v = math::tanh_with::<A>(*v));
        let mut y = [0.0; O];
        self.l3.forward_with::<A>(&h2, &mut y);
        y
    }

    /// A tile of samples `x` on the [`PORTABLE`] kernels; fills `cache`.
    pub fn forward_tile(&self, x: &Tile<I>, cache: &mut MlpCache<H, O>) {
        self.forward_tile_with(&PORTABLE, x, cache);
    }

    /// A tile of samples `x` on `kernels`; fills `cache`. Each sample gets the operations of
    /// [`Mlp::forward_with`] with the kernels' rounding.
    pub fn forward_tile_with<K: Kernels>(
        &self,
        kernels: &K,
        x: &Tile<I>,
        cache: &mut MlpCache<H, O>,
    ) {
        kernels.dense_forward(&self.l1, x, &mut cache.h1);
        kernels.tanh(&mut cache.h1);
        kernels.dense_forward(&self.l2, &cache.h1, &mut cache.h2);
        kernels.tanh(&mut cache.h2);
        kernels.dense_forward(&self.l3, &cache.h2, &mut cache.y);
    }

    /// [`Mlp::backward_tile_with`] on the [`PORTABLE`] kernels.
    pub fn backward_tile(
        &self,
        x: &Tile<I>,
        cache: &MlpCache<H, O>,
        dy: &Tile<O>,
        n: usize,
        grad: &mut Self,
        dx: Option<&mut Tile<I>>,
    ) {
        self.backward_tile_with(&PORTABLE, x, cache, dy, n, grad, dx);
    }

    /// Backward pass of one tile: accumulates into `grad` the parameter gradient of
    /// `Σ_t dy[·][t]·y[·][t]` over the first `n` samples, and writes the input gradient into
    /// `dx` when given. `dy` must be zero for samples `n..TILE`.
    #[allow(clippy::too_many_arguments)]
    pub fn backward_tile_with<K: Kernels>(
        &self,
        kernels: &K,
        x: &Tile<I>,
        cache: &MlpCache<H, O>,
        dy: &Tile<O>,
        n: usize,
        grad: &mut Self,
        dx: Option<&mut Tile<I>>,
    ) {
        kernels.dense_backward_params(&cache.h2, dy, n, &mut grad.l3);
        let mut d2 = [[0.0; TILE]; H];
        kernels.dense_backward_input(&self.l3, dy, &mut d2);
        kernels.tanh_backward(&cache.h2, &mut d2);
        kernels.dense_backward_params(&cache.h1, &d2, n, &mut grad.l2);
        let mut d1 = [[0.0; TILE]; H];
        kernels.dense_backward_input(&self.l2, &d2, &mut d1);
        kernels.tanh_backward(&cache.h1, &mut d1);
        kernels.dense_backward_params(x, &d1, n, &mut grad.l1);
        if let Some(dx) = dx {
            kernels.dense_backward_input(&self.l1, &d1, dx);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Init, Parameters};
    use crate::rng::Rng;

    const N: usize = 5;

    struct Case {
        x: Tile<3>,
        cache: MlpCache<6, 2>,
    }

    fn setup() -> (Mlp<3, 6, 2>, Case, Tile<2>) {
        let mut rng = Rng::new(21);
        let mlp = Mlp::init(Init::KaimingUniform, 1.0, &mut rng);
        let mut cache = Case {
            x: [[0.0; TILE]; 3],
            cache: MlpCache::new(),
        };
        let mut cot = [[0.0; TILE]; 2];
        for t in 0..N {
            for k in 0..3 {
                cache.x[k][t] = 2.0 * rng.normal();
            }
            for o in 0..2 {
                cot[o][t] = rng.normal();
            }
        }
        (mlp, cache, cot)
    }

    /// `Σ_t Σ_o cot[o][t]·y[o][t]` in f64 over the valid samples.
    fn objective(mlp: &Mlp<3, 6, 2>, cache: &Case, cot: &Tile<2>) -> f64 {
        let mut sum = 0.0;
        for t in 0..N {
            let x = [cache.x[0][t], cache.x[1][t], cache.x[2][t]];
            let y = mlp.forward(&x);
            for o in 0..2 {
                sum += cot[o][t] as f64 * y[o] as f64;
            }
        }
        sum
    }

    #[test]
    fn tile_forward_matches_single_sample_bits() {
        let (mlp, mut cache, _) = setup();
        mlp.forward_tile(&cache.x, &mut cache.cache);
        for t in 0..N {
            let y = mlp.forward(&[cache.x[0][t], cache.x[1][t], cache.x[2][t]]);
            for o in 0..2 {
                assert_eq!(y[o].to_bits(), cache.cache.y[o][t].to_bits());
            }
        }
    }

    /// Central differences, step 1e-3, for every weight, bias and input of the MLP (which covers
    /// each dense layer's parameter and input gradients and the tanh derivative).
    #[test]
    fn gradients_match_central_differences() {
        let (mlp, mut cache, cot) = setup();
        mlp.forward_tile(&cache.x, &mut cache.cache);
        let mut grad = Mlp::zeroed();
        let mut dx = [[0.0; TILE]; 3];
        mlp.backward_tile(&cache.x, &cache.cache, &cot, N, &mut grad, Some(&mut dx));

        let mut analytic = [0.0f32; Mlp::<3, 6, 2>::PARAMS];
        let mut pos = 0;
        grad.visit(&mut |s| {
            analytic[pos..pos + s.len()].copy_from_slice(s);
            pos += s.len();
        });
        let h = 1e-3f32;
        for p in 0..Mlp::<3, 6, 2>::PARAMS {
            let eval = |delta: f32| {
                let mut m = mlp.clone();
                let mut idx = 0;
                m.visit_mut(&mut |s| {
                    for v in s.iter_mut() {
                        if idx == p {
                            *v += delta;
                        }
                        idx += 1;
                    }
                });
                objective(&m, &cache, &cot)
            };
            let numeric = (eval(h) - eval(-h)) / (2.0 * h as f64);
            let err = (numeric - analytic[p] as f64).abs();
            assert!(
                err < 2e-3 * (1.0 + numeric.abs()),
                "param {p}: {} vs {numeric}",
                analytic[p]
            );
        }
        for t in 0..N {
            for k in 0..3 {
                let mut c = Case {
                    x: cache.x,
                    cache: cache.cache.clone(),
                };
                c.x[k][t] += h;
                let up = objective(&mlp, &c, &cot);
                c.x[k][t] -= 2.0 * h;
                let down = objective(&mlp, &c, &cot);
                let numeric = (up - down) / (2.0 * h as f64);
                assert!((numeric - dx[k][t] as f64).abs() < 2e-3 * (1.0 + numeric.abs()));
            }
        }
    }

    #[test]
    fn padding_samples_contribute_nothing() {
        let (mlp, mut cache, cot) = setup();
        mlp.forward_tile(&cache.x, &mut cache.cache);
        let mut grad = Mlp::zeroed();
        mlp.backward_tile(&cache.x, &cache.cache, &cot, N, &mut grad, None);
        // Garbage in the padding lanes of the input must not change the gradient.
        let mut dirty = Case {
            x: cache.x,
            cache: cache.cache.clone(),
        };
        for k in 0..3 {
            dirty.x[k][N..].fill(1e3);
        }
        mlp.forward_tile(&dirty.x, &mut dirty.cache);
        let mut grad2 = Mlp::zeroed();
        mlp.backward_tile(&dirty.x, &dirty.cache, &cot, N, &mut grad2, None);
        assert_eq!(grad, grad2);
    }
}
