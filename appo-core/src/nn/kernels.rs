//! Which compiled form of the kernels an update runs.
//!
//! The layer kernels ([`Dense`]'s tile methods, the tanh of a tile and its derivative) and
//! Adam's per-value step are written once, generic over the rounding of a multiply-accumulate
//! ([`MulAdd`]), and `#[inline(always)]`. [`Kernels`] is how the networks call them:
//! [`Portable`] runs them as compiled for this crate's target; a host can implement [`Kernels`]
//! with copies compiled for wider vector units and pick one at run time (appo-host's `kernels`
//! module: AVX2 + FMA or AVX-512, found by CPU feature detection). Every copy runs the same
//! operations in the same order, whatever the vector width, so every implementation with the
//! same [`MulAdd`] gives the same bits.

use core::marker::PhantomData;

use super::adam::AdamStep;
use super::mlp::{tanh_backward, tanh_in_place};
use super::{Dense, MulAdd, Separate, TILE, Tile, tile_from_samples, vector};

/// The kernels the networks and Adam call.
pub trait Kernels: Sync {
    /// This copy of the kernels with [`Separate`] rounding.
    type SeparateRounding: Kernels;

    /// This copy of the kernels with [`Separate`] rounding: the trust-region step's (see
    /// `update::update_with`).
    fn separate_rounding(&self) -> Self::SeparateRounding;

    /// [`Dense::forward_tile`].
    fn dense_forward<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        x: &Tile<I>,
        y: &mut Tile<O>,
    );

    /// [`Dense::backward_params`].
    fn dense_backward_params<const I: usize, const O: usize>(
        &self,
        x: &Tile<I>,
        dy: &Tile<O>,
        n: usize,
        grad: &mut Dense<I, O>,
    );

    /// [`Dense::backward_input`].
    fn dense_backward_input<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        dy: &Tile<O>,
        dx: &mut Tile<I>,
    );

    /// [`Dense::tangent_tile`]: a layer's forward-mode product on a tile.
    fn dense_tangent<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        dir: &Dense<I, O>,
        x: &Tile<I>,
        dx: &Tile<I>,
        dy: &mut Tile<O>,
    );

    /// `tanh` of every value of a tile.
    fn tanh<const F: usize>(&self, tile: &mut Tile<F>);

    /// `d ← d ⊙ (1 − h²)`, tanh's derivative through its output `h`.
    fn tanh_backward<const F: usize>(&self, h: &Tile<F>, d: &mut Tile<F>);

    /// [`tile_from_samples`]: sample-major rows into a feature-major tile.
    fn tile_from_samples<const F: usize>(&self, rows: &[&[f32; F]; TILE], x: &mut Tile<F>);

    /// [`vector::dot_lanes`]: one tensor's partial sums of a dot product.
    fn dot_lanes(&self, lanes: &mut [f32; vector::LANES], x: &[f32], y: &[f32]);

    /// [`vector::axpy_slice`]: `y ← y + alpha·x` on matching tensors.
    fn axpy(&self, y: &mut [f32], alpha: f32, x: &[f32]);

    /// [`AdamStep::apply`] on matching tensors.
    fn adam(&self, step: &AdamStep, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]);
}

/// The kernels as compiled for the build target, with rounding `A`.
#[derive(Debug)]
pub struct Portable<A>(PhantomData<A>);

impl<A> Portable<A> {
    /// The kernels with rounding `A`.
    pub const fn new() -> Self {
        Self(PhantomData)
    }
}

impl<A> Clone for Portable<A> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<A> Copy for Portable<A> {}

impl<A> Default for Portable<A> {
    fn default() -> Self {
        Self::new()
    }
}

/// What a device runs, and what the host runs to match it: [`Separate`] rounding.
pub const PORTABLE: Portable<Separate> = Portable::new();

impl<A: MulAdd> Kernels for Portable<A> {
    type SeparateRounding = Portable<Separate>;

    fn separate_rounding(&self) -> Portable<Separate> {
        PORTABLE
    }

    #[inline(always)]
    fn dense_forward<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        x: &Tile<I>,
        y: &mut Tile<O>,
    ) {
        layer.forward_tile::<A>(x, y);
    }

    #[inline(always)]
    fn dense_backward_params<const I: usize, const O: usize>(
        &self,
        x: &Tile<I>,
        dy: &Tile<O>,
        n: usize,
        grad: &mut Dense<I, O>,
    ) {
        Dense::backward_params::<A>(x, dy, n, grad);
    }

    #[inline(always)]
    fn dense_backward_input<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        dy: &Tile<O>,
        dx: &mut Tile<I>,
    ) {
        layer.backward_input::<A>(dy, dx);
    }

    #[inline(always)]
    fn dense_tangent<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        dir: &Dense<I, O>,
        x: &Tile<I>,
        dx: &Tile<I>,
        dy: &mut Tile<O>,
    ) {
        layer.tangent_tile::<A>(dir, x, dx, dy);
    }

    #[inline(always)]
    fn tanh<const F: usize>(&self, tile: &mut Tile<F>) {
        tanh_in_place::<A, F>(tile);
    }

    #[inline(always)]
    fn tanh_backward<const F: usize>(&self, h: &Tile<F>, d: &mut Tile<F>) {
        tanh_backward(h, d);
    }

    #[inline(always)]
    fn tile_from_samples<const F: usize>(&self, rows: &[&[f32; F]; TILE], x: &mut Tile<F>) {
        tile_from_samples(rows, x);
    }

    #[inline(always)]
    fn dot_lanes(&self, lanes: &mut [f32; vector::LANES], x: &[f32], y: &[f32]) {
        vector::dot_lanes(lanes, x, y);
    }

    #[inline(always)]
    fn axpy(&self, y: &mut [f32], alpha: f32, x: &[f32]) {
        vector::axpy_slice(y, alpha, x);
    }

    #[inline(always)]
    fn adam(&self, step: &AdamStep, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        step.apply(p, g, m, v);
    }
}
