//! How the networks' kernels round a multiply-accumulate `c + a·b`: twice (the product, then the
//! sum: [`Separate`]) or once ([`Fused`], IEEE-754's `fusedMultiplyAdd`).
//!
//! Both are exactly specified, so either gives the same bits on every IEEE-754 target as long as
//! the two sides of a comparison use the same one. Every dense kernel is written once, generic
//! over [`MulAdd`]; the caller picks the rounding.
//!
//! What each costs, measured (see the README's speed section for the commands):
//! - x86-64 has a fused multiply-add in hardware (FMA3, 2013 on); a host may implement
//!   [`MulAdd`] with it (appo-host does, through `f32::mul_add`, inside kernels compiled for the
//!   `fma` feature) and gets the bits of [`Fused`] at the speed of one instruction.
//! - The Cortex-M4F has `VFMA.F32`, but reaching it from Rust needs `f32::mul_add` (std only) or
//!   inline assembly (unsafe, not in this crate); [`Fused`] there is libm's software `fmaf`,
//!   a call of several dozen instructions per multiply-accumulate.
//!
//! So everything that must match a device (the deployed policy's inference, the on-device
//! learning the QEMU test checks) uses [`Separate`], and host training may use a fused
//! [`MulAdd`] of its own.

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
