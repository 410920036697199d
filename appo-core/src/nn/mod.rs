//! Fixed-size networks with hand-written backprop and forward-mode products, the vector-space
//! operations on their parameters, and the optimiser that serves them all.
//!
//! Activations of a batch are processed in tiles of [`TILE`] samples, stored feature-major
//! (`x[k][t]` is feature `k` of sample `t`), so the inner loops run across independent samples
//! and vectorise. Every sum keeps one fixed order — a neuron's pre-activation adds its bias and
//! then its inputs in index order; a weight gradient adds samples in minibatch order — so the
//! tiled host path and a one-sample device path give the same bits. How each multiply-accumulate
//! rounds ([`MulAdd`]: separately or fused) is the caller's choice, one generic code path for
//! both; which compiled copy of the tile kernels runs is [`Kernels`]'.

mod adam;
mod dense;
mod init;
mod jvp;
mod kernels;
mod mlp;
mod mul_add;
mod params;
pub mod vector;

pub use adam::{Adam, AdamConfig, AdamStep};
pub use dense::{Dense, tile_from_samples, transpose};
pub use init::Init;
pub use kernels::{Kernels, PORTABLE, Portable};
pub use mlp::{Mlp, MlpCache};
pub use mul_add::{Fused, MulAdd, Separate};
pub use params::{
    Parameters, Scalars, Zip4, clip_factor, clip_grad_norm, grad_norm, grad_norm_with,
};

/// Samples per tile of batched computation.
pub const TILE: usize = 16;

/// Feature-major activations of one tile: `tile[k][t]` is feature `k` of sample `t`.
pub type Tile<const F: usize> = [[f32; TILE]; F];
