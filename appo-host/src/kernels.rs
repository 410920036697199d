//! The core's tile kernels compiled for this CPU's widest vector unit, chosen at run time.
//!
//! The binary is built for the x86-64 baseline (SSE2), so it starts on any x86-64 machine. The
//! core's kernels (`Dense`'s tile methods, the forward-mode tangent of the trust-region methods, tanh and its derivative on a tile, Adam's step on a
//! tensor) are generic and `#[inline(always)]`: here they are instantiated inside functions
//! compiled for AVX2 + FMA and for AVX-512, next to the core's baseline copy (`Portable`), and
//! [`Detected`] calls the widest copy the CPU has (`is_x86_feature_detected!`, once, at
//! construction). Every copy runs the same scalar
//! operations in the same order, vectorised across a tile's samples, so the bits depend on the
//! rounding `A` alone, never on the copy; `tests/kernels.rs` runs every copy this machine has and
//! compares weights, losses and actions bit for bit.
//!
//! Hand-written `#[target_feature]` functions rather than a crate such as `multiversion`: the
//! test must be able to run each copy by name (`multiversion` picks the best one for the
//! caller), the copies are three one-line calls per kernel, and the only `unsafe` is calling a
//! copy whose features [`Level::available`] has just detected.
//!
//! What the wide copies do beyond compiling the core's loops for their unit, none of which
//! changes a bit: more rows per dense block on AVX-512 (twelve zmm accumulators in the forward
//! and input-gradient kernels, 8 rows × 32 inputs in the weight gradient: enough to cover the
//! FMA's latency; AVX2 keeps four rows of two ymm each), the tile transpositions of the
//! weight gradient and of gathering the observations as AVX-512 or AVX2 shuffles (`transpose`;
//! the core moves them one value at a time), and Adam with the CPU's square root (`f32::sqrt`,
//! correctly rounded like the core's software one).
//!
//! [`HardwareFused`] is the fused rounding for host training: `f32::mul_add`, one `vfmadd`
//! inside the AVX2 and AVX-512 copies, the C library's correctly rounded `fmaf` in the baseline
//! copy; the same bits as the core's software `Fused` everywhere.
#![allow(unsafe_code)]

use std::marker::PhantomData;

use appo_core::nn::{
    AdamStep, Dense, Kernels, MulAdd, PORTABLE, Portable, Separate, TILE, Tile, vector,
};

#[cfg(target_arch = "x86_64")]
mod transpose;

/// `c + a·b` rounded once by `f32::mul_add` (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HardwareFused;

impl MulAdd for HardwareFused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// A compiled copy of the kernels: the instruction set it was compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// The x86-64 baseline (SSE2), or whatever the build target is on other architectures.
    Baseline,
    /// AVX2 and FMA (x86-64-v3).
    Avx2,
    /// AVX-512 F (with AVX2 and FMA).
    Avx512,
}

impl Level {
    /// The copies this CPU can run, narrowest first.
    pub fn available() -> Vec<Level> {
        let mut levels = vec![Level::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                levels.push(Level::Avx2);
                if std::is_x86_feature_detected!("avx512f") {
                    levels.push(Level::Avx512);
                }
            }
        }
        levels
    }

    /// The widest copy this CPU can run.
    pub fn best() -> Level {
        *Level::available()
            .last()
            .expect("the baseline is always available")
    }

    /// Its name, as the benchmarks print it.
    pub fn name(self) -> &'static str {
        match self {
            Level::Baseline => "baseline",
            Level::Avx2 => "avx2+fma",
            Level::Avx512 => "avx512",
        }
    }
}

/// The kernels with rounding `A`, in the copy for one [`Level`] the CPU has.
#[derive(Debug)]
pub struct Detected<A> {
    level: Level,
    rounding: PhantomData<A>,
}

impl<A> Clone for Detected<A> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<A> Copy for Detected<A> {}

impl<A: MulAdd> Detected<A> {
    /// The widest copy this CPU runs.
    pub fn best() -> Self {
        Self {
            level: Level::best(),
            rounding: PhantomData,
        }
    }

    /// The copy for `level`, if this CPU runs it.
    pub fn at(level: Level) -> Option<Self> {
        Level::available().contains(&level).then_some(Self {
            level,
            rounding: PhantomData,
        })
    }

    /// The copy this runs.
    pub fn level(&self) -> Level {
        self.level
    }
}

impl<A: MulAdd> Default for Detected<A> {
    fn default() -> Self {
        Self::best()
    }
}

/// The kernels compiled with `#[target_feature(enable = $features)]`, one function each (not
/// inlined into each other, so that each loop nest is vectorised on its own), with the dense
/// forward and input-gradient kernels' rows per block `$block` and the weight gradient's blocks
/// of `$grad_rows` rows × `$width` inputs: as many independent accumulators as the unit's
/// registers hold (a block's accumulators are independent sums, so this changes no bit). The
/// AVX-512 figures are measured on a Zen 5 (`bench_update`, minibatch 64, fused, best of five,
/// interleaved runs): 8 forward rows against 4, 0.243 s against 0.272 s (16 spilled: 0.280 s);
/// 12 against 8, 0.200–0.210 s against 0.202–0.216 s; weight-gradient blocks 8 × 32 against
/// 8 × 16, 0.198–0.200 s against 0.212–0.215 s.
#[cfg(target_arch = "x86_64")]
macro_rules! compiled_for {
    ($name:ident, $features:literal, $block:literal, $grad_rows:literal, $width:literal, $transpose:path, $from_samples:path) => {
        mod $name {
            use super::*;

            #[target_feature(enable = $features)]
            pub(super) fn dense_forward<A: MulAdd, const I: usize, const O: usize>(
                layer: &Dense<I, O>,
                x: &Tile<I>,
                y: &mut Tile<O>,
            ) {
                layer.forward_tile_by::<A, $block>(x, y);
            }

            #[target_feature(enable = $features)]
            pub(super) fn dense_backward_params<A: MulAdd, const I: usize, const O: usize>(
                x: &Tile<I>,
                dy: &Tile<O>,
                n: usize,
                grad: &mut Dense<I, O>,
            ) {
                let mut xs = [[0.0f32; I]; TILE];
                // SAFETY: this copy runs only where its features (which include the
                // transposition's) were detected.
                #[allow(unused_unsafe)]
                unsafe {
                    $transpose(x, &mut xs)
                };
                Dense::backward_params_sample_major_by::<A, $grad_rows, $width>(&xs, dy, n, grad);
            }

            #[target_feature(enable = $features)]
            pub(super) fn dense_backward_input<A: MulAdd, const I: usize, const O: usize>(
                layer: &Dense<I, O>,
                dy: &Tile<O>,
                dx: &mut Tile<I>,
            ) {
                layer.backward_input_by::<A, $block>(dy, dx);
            }

            #[target_feature(enable = $features)]
            pub(super) fn dense_tangent<A: MulAdd, const I: usize, const O: usize>(
                layer: &Dense<I, O>,
                dir: &Dense<I, O>,
                x: &Tile<I>,
                dx: &Tile<I>,
                dy: &mut Tile<O>,
            ) {
                layer.tangent_tile_by::<A, $block>(dir, x, dx, dy);
            }

            #[target_feature(enable = $features)]
            pub(super) fn tanh<A: MulAdd, const F: usize>(tile: &mut Tile<F>) {
                Portable::<A>::new().tanh(tile);
            }

            #[target_feature(enable = $features)]
            pub(super) fn tanh_backward<const F: usize>(h: &Tile<F>, d: &mut Tile<F>) {
                PORTABLE.tanh_backward(h, d);
            }

            #[target_feature(enable = $features)]
            pub(super) fn tile_from_samples<const F: usize>(
                rows: &[&[f32; F]; TILE],
                x: &mut Tile<F>,
            ) {
                // SAFETY: as for the transposition above.
                #[allow(unused_unsafe)]
                unsafe {
                    $from_samples(rows, x)
                };
            }

            #[target_feature(enable = $features)]
            pub(super) fn dot_lanes(lanes: &mut [f32; vector::LANES], x: &[f32], y: &[f32]) {
                vector::dot_lanes(lanes, x, y);
            }

            #[target_feature(enable = $features)]
            pub(super) fn axpy(y: &mut [f32], alpha: f32, x: &[f32]) {
                vector::axpy_slice(y, alpha, x);
            }

            #[target_feature(enable = $features)]
            pub(super) fn adam(
                step: &AdamStep,
                p: &mut [f32],
                g: &[f32],
                m: &mut [f32],
                v: &mut [f32],
            ) {
                // The CPU's correctly rounded square root: the bits of the core's software one.
                step.apply_with(p, g, m, v, f32::sqrt);
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
// AVX2: four rows of two ymm each; AVX-512: see the macro's doc.
compiled_for!(
    avx2,
    "avx2,fma",
    4,
    4,
    16,
    super::transpose::transpose_avx2,
    super::transpose::tile_from_samples_avx2
);
#[cfg(target_arch = "x86_64")]
compiled_for!(
    avx512,
    "avx512f,avx2,fma",
    12,
    8,
    32,
    super::transpose::transpose_avx512,
    super::transpose::tile_from_samples_avx512
);

/// Calls `$kernel` of the copy for `$self.level` with `$args`; the baseline is the core's
/// [`Portable`] copy.
macro_rules! dispatch {
    ($self:ident, $kernel:ident $(::<$($generic:ty),*>)?, $($arg:expr),*) => {
        match $self.level {
            // SAFETY: `Detected` holds a level only when `Level::available` found its features.
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => unsafe { avx2::$kernel $(::<$($generic),*>)? ($($arg),*) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => unsafe { avx512::$kernel $(::<$($generic),*>)? ($($arg),*) },
            _ => Portable::<A>::new().$kernel($($arg),*),
        }
    };
}

impl<A: MulAdd> Kernels for Detected<A> {
    type SeparateRounding = Detected<Separate>;

    fn separate_rounding(&self) -> Detected<Separate> {
        Detected {
            level: self.level,
            rounding: PhantomData,
        }
    }

    fn dense_forward<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        x: &Tile<I>,
        y: &mut Tile<O>,
    ) {
        dispatch!(self, dense_forward::<A, I, O>, layer, x, y)
    }

    fn dense_backward_params<const I: usize, const O: usize>(
        &self,
        x: &Tile<I>,
        dy: &Tile<O>,
        n: usize,
        grad: &mut Dense<I, O>,
    ) {
        dispatch!(self, dense_backward_params::<A, I, O>, x, dy, n, grad)
    }

    fn dense_backward_input<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        dy: &Tile<O>,
        dx: &mut Tile<I>,
    ) {
        dispatch!(self, dense_backward_input::<A, I, O>, layer, dy, dx)
    }

    fn dense_tangent<const I: usize, const O: usize>(
        &self,
        layer: &Dense<I, O>,
        dir: &Dense<I, O>,
        x: &Tile<I>,
        dx: &Tile<I>,
        dy: &mut Tile<O>,
    ) {
        dispatch!(self, dense_tangent::<A, I, O>, layer, dir, x, dx, dy)
    }

    fn tanh<const F: usize>(&self, tile: &mut Tile<F>) {
        dispatch!(self, tanh::<A, F>, tile)
    }

    fn tanh_backward<const F: usize>(&self, h: &Tile<F>, d: &mut Tile<F>) {
        dispatch!(self, tanh_backward::<F>, h, d)
    }

    fn tile_from_samples<const F: usize>(&self, rows: &[&[f32; F]; TILE], x: &mut Tile<F>) {
        dispatch!(self, tile_from_samples::<F>, rows, x)
    }

    fn dot_lanes(&self, lanes: &mut [f32; vector::LANES], x: &[f32], y: &[f32]) {
        dispatch!(self, dot_lanes, lanes, x, y)
    }

    fn axpy(&self, y: &mut [f32], alpha: f32, x: &[f32]) {
        dispatch!(self, axpy, y, alpha, x)
    }

    fn adam(&self, step: &AdamStep, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        dispatch!(self, adam, step, p, g, m, v)
    }
}
