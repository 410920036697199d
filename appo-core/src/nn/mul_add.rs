//! How the networks' kernels round a multiply-accumulate `c + a·b`: twice (the product, then the
//! sum: [`Separate`]) or once ([`Fused`], IEEE-754's `fusedMultiplyAdd`).
//!
//! Both are exactly specified, so either gives the same bits on every IEEE-754 target as long as
//! the two sides of a comparison use the same one. Every dense kernel is written once, generic
//! over [`MulAdd`]; the caller picks the rounding.
//!
//! What each costs, measured on 2026-12-20 (commands in the README's "Speed" section):
//! - Host, where x86-64 has the instruction (FMA3): appo-host implements [`MulAdd`] with
//!   `f32::mul_add`, one `vfmadd` inside its AVX2 and AVX-512 kernel copies, the bits of
//!   [`Fused`]. One benchmark update (obs 60, 64×64, 2 000 samples × 10 epochs, minibatch 64,
//!   AVX2 copy, callgrind): 1 112 M instructions separate, 952 M fused (−14 %; the dense forward
//!   171 M → 93 M, the input gradient 86 M → 47 M, the weight gradient 299 M → 235 M). The
//!   20 000-sample update on the AVX-512 copy of a Zen 5, best wall time at load ≈ 5 on 2
//!   cores: 0.517 s separate, 0.532 s fused at minibatch 64; 0.45–0.47 s and 0.46–0.54 s at
//!   2000: no faster, within noise (the kernels then kept four accumulators per block, half
//!   the FMA's latency on a 16-sample tile; appo-host's AVX-512 copy now keeps more).
//! - Device: the Cortex-M4F has `VFMA.F32`, but reaching it from Rust needs `f32::mul_add`
//!   (std only) or inline assembly (unsafe, not in this crate), so [`Fused`] there is libm's
//!   software `fmaf`. One 64×64 inference in QEMU: 2 431 833 instructions fused against
//!   38 012 separate (64×; about 300 instructions per multiply-accumulate), an estimated
//!   2.86 M cycles against 52 900 (`firmware-example/SIZES.md`).
//!
//! The choice: everything that must match a device uses [`Separate`] on both sides (the
//! deployed policy's inference, the on-device learning the QEMU test checks); host training
//! runs fused kernels (appo-host's trainer), which the device never runs: the same bits on every
//! host copy, fewer instructions, and the option open for kernels shaped for the FMA latency.
//! The tanh of the hidden layers follows the kernels' rounding ([`math::tanh_with`]): fused in
//! host training, 4 % off the minibatch-64 update on a Zen 3 (AVX2 copy, 0.463–0.465 s →
//! 0.442–0.447 s, three interleaved rounds, 2026-12-22), separate wherever a device is involved.

use crate::math;

/// A multiply-accumulate with one fixed rounding.
pub trait MulAdd: Copy + Default + Send + Sync + 'static {
    /// `c + a·b`, rounded as the implementation specifies.
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

/// `c + a·b` with the product rounded to `f32`, then the sum (Rust never contracts `a * b + c`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Separate;

impl MulAdd for Separate {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        c + a * b
    }
}

/// `c + a·b` rounded once ([`math::fma`]: libm's correctly rounded `fmaf`, in software on
/// targets without the instruction).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Fused;

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        math::fma(a, b, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(1 + 2⁻¹²)² − (1 + 2⁻¹¹)`: the exact product `1 + 2⁻¹¹ + 2⁻²⁴` loses its last term when
    /// rounded to `f32`, so only the fused form keeps it.
    #[test]
    fn fused_rounds_once_and_separate_twice() {
        let a = 1.0 + f32::powi(2.0, -12);
        let c = -(1.0 + f32::powi(2.0, -11));
        assert_eq!(Separate::mul_add(a, a, c), 0.0);
        assert_eq!(Fused::mul_add(a, a, c), f32::powi(2.0, -24));
    }
}
