//! A multilayer perceptron with two tanh hidden layers: `y = W3·tanh(W2·tanh(W1·x + b1) + b2) + b3`.

use super::{Dense, TILE, Tile};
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

/// Activations of one tile kept for the backward pass.
#[derive(Clone, Debug)]
pub struct MlpCache<const I: usize, const H: usize, const O: usize> {
    /// Inputs.
    pub x: Tile<I>,
    /// First hidden layer after tanh.
    pub h1: Tile<H>,
    /// Second hidden layer after tanh.
    pub h2: Tile<H>,
    /// Outputs.
    pub y: Tile<O>,
}

impl<const I: usize, const H: usize, const O: usize> MlpCache<I, H, O> {
    /// A zeroed cache.
    pub const fn new() -> Self {
        Self {
            x: [[0.0; TILE]; I],
            h1: [[0.0; TILE]; H],
            h2: [[0.0; TILE]; H],
            y: [[0.0; TILE]; O],
        }
    }
}

impl<const I: usize, const H: usize, const O: usize> Default for MlpCache<I, H, O> {
    fn default() -> Self {
        Self::new()
    }
}

fn tanh_in_place<const F: usize>(tile: &mut Tile<F>) {
    for row in tile.iter_mut() {
        for v in row.iter_mut() {
            *v = math::tanh(*v);
        }
    }
}

/// `d ← d ⊙ (1 − h²)`, the derivative of tanh expressed through its output.
fn tanh_backward<const F: usize>(h: &Tile<F>, d: &mut Tile<F>) {
    for (dr, hr) in d.iter_mut().zip(h.iter()) {
        for (dv, &hv) in dr.iter_mut().zip(hr.iter()) {
            *dv *= 1.0 - hv * hv;
        }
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

    /// One sample, computed exactly as each sample of [`Mlp::forward_tile`].
    pub fn forward(&self, x: &[f32; I]) -> [f32; O] {
        let mut h1 = [0.0; H];
        self.l1.forward(x, &mut h1);
        h1.iter_mut().for_each(|v| *v = math::tanh(*v));
        let mut h2 = [0.0; H];
        self.l2.forward(&h1, &mut h2);
        h2.iter_mut().for_each(|v| *v = math::tanh(*v));
        let mut y = [0.0; O];
        self.l3.forward(&h2, &mut y);
        y
    }

    /// A tile of samples (`cache.x` must hold the inputs); fills the rest of `cache`.
    pub fn forward_tile(&self, cache: &mut MlpCache<I, H, O>) {
        self.l1.forward_tile(&cache.x, &mut cache.h1);
        tanh_in_place(&mut cache.h1);
        self.l2.forward_tile(&cache.h1, &mut cache.h2);
        tanh_in_place(&mut cache.h2);
        self.l3.forward_tile(&cache.h2, &mut cache.y);
    }

    /// Backward pass of one tile: accumulates into `grad` the parameter gradient of
    /// `Σ_t dy[·][t]·y[·][t]` over the first `n` samples, and writes the input gradient into
    /// `dx` when given. `dy` must be zero for samples `n..TILE`.
    pub fn backward_tile(
        &self,
        cache: &MlpCache<I, H, O>,
        dy: &Tile<O>,
        n: usize,
        grad: &mut Self,
        dx: Option<&mut Tile<I>>,
    ) {
        self.l3.backward_params(&cache.h2, dy, n, &mut grad.l3);
        let mut d2 = [[0.0; TILE]; H];
        self.l3.backward_input(dy, &mut d2);
        tanh_backward(&cache.h2, &mut d2);
        self.l2.backward_params(&cache.h1, &d2, n, &mut grad.l2);
        let mut d1 = [[0.0; TILE]; H];
        self.l2.backward_input(&d2, &mut d1);
        tanh_backward(&cache.h1, &mut d1);
        self.l1.backward_params(&cache.x, &d1, n, &mut grad.l1);
        if let Some(dx) = dx {
            self.l1.backward_input(&d1, dx);
        }
    }
}
