//! The one place that computes transcendental functions.
//!
//! Every call goes to the pure-Rust `libm` crate or to arithmetic written here, never to the
//! platform's `std` math, so the workstation and the Cortex-M compute the same bits for the same
//! inputs (glibc's `tanhf`, for one, differs from libm's on about 4% of inputs). Rust never
//! contracts `a * b + c` into a fused multiply-add, and IEEE-754 rounds `+ − × ÷ √` exactly, so
//! plain arithmetic is reproducible as written.

use crate::nn::{MulAdd, Separate};

/// Hyperbolic tangent: a [13/6] rational minimax approximation on `[−7.905, 7.905]` (the
/// coefficients of Eigen's `generic_fast_tanh_float`), `x` itself below `4e-4`, `±1` beyond.
///
/// Error against `f64` tanh, over every positive `f32`: at most 4.49e-7 absolute, 8 ulp, at
/// x ≈ 5.9 ([`TANH_MAX_ERROR`] is what the test enforces on a grid). It is odd and bounded by
/// 1 − 2⁻²⁴, but not exactly monotone (ulp-level dips, e.g. at the switch to `x` below 4e-4):
/// harmless for an activation. libm's `tanhf`
/// is more exact (≈1 ulp) but calls `expm1f` behind branches, which does not vectorise and took
/// half of a training update's time; this form is branch-free arithmetic, vectorises across a
/// tile on the host, and gives the same bits on every IEEE-754 target.
#[inline]
pub fn tanh(x: f32) -> f32 {
    tanh_with::<Separate>(x)
}

/// [`tanh`] with the multiply-accumulates of its two polynomials rounded by `A`: with
/// [`Separate`] it is [`tanh`]; with a fused `A` it is what the host's training kernels run (see
/// `nn::mul_add`), within the same error bound (tested), nine roundings fewer and a shorter
/// chain of dependent operations before the division.
#[inline(always)]
pub fn tanh_with<A: MulAdd>(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const P: [f32; 7] = [
        4.893_524_6e-3,
        6.372_619e-4,
        1.485_722_4e-5,
        5.122_297e-8,
        -8.604_672e-11,
        2.000_188e-13,
        -2.760_768_5e-16,
    ];
    const Q: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347_1e-4, 1.198_258_4e-6];
    // Below 4e-4 the result is `x` itself: evaluate the rational form at 0 there, so that no
    // intermediate (`x²`, `P[6]·x²`, …) is subnormal.
    let small = x.abs() < 4e-4;
    let c = if small { 0.0 } else { x.clamp(-CLAMP, CLAMP) };
    let x2 = c * c;
    let mut p = P[6];
    for &a in P[..6].iter().rev() {
        p = A::mul_add(p, x2, a);
    }
    p *= c;
    let mut q = Q[3];
    for &b in Q[..3].iter().rev() {
        q = A::mul_add(q, x2, b);
    }
    if !small {
        p / q
    } else if x.abs() < FLUSH {
        0.0f32.copysign(x)
    } else {
        x
    }
}

/// 2⁻⁶⁴: [`tanh`] returns ±0 for inputs below it, and Adam sets parameters below it to 0
/// (`nn::Adam`). Values that small are noise next to anything of normal size, but products of two
/// of them are subnormal, and on x86 every operation on a subnormal costs a microcode assist
/// (see `nn::Adam` for what that cost in training). Flushing is ordinary code, so every target
/// computes the same bits.
pub const FLUSH: f32 = f32::from_bits(0x1F80_0000);

/// Largest absolute error of [`tanh`] against the exact value, as tested.
pub const TANH_MAX_ERROR: f32 = 4.5e-7;

/// Natural exponential.
#[inline]
pub fn exp(x: f32) -> f32 {
    libm::expf(x)
}

/// Natural logarithm.
#[inline]
pub fn ln(x: f32) -> f32 {
    libm::logf(x)
}

/// Square root, correctly rounded, in branch-free arithmetic that vectorises.
///
/// IEEE-754 defines one correct result, so this returns the same bits as libm's `sqrtf` (checked
/// on every mantissa of two binades and on random inputs in the tests). libm reaches it through an
/// inline `sqrtss` on x86 (one value at a time) and a bit-by-bit loop on the Cortex-M; Adam takes
/// a square root per parameter per step, so here it is computed in `f64` lanes instead:
/// `1/√x` by the classic bit-trick seed and three Newton steps `y ← y (1.5 − ½ x y²)` (relative
/// error < 1e-10), then `r = x·y` rounded to `f32` and corrected by one ulp where `x` lies beyond
/// the square of the midpoint to a neighbour (squares of 25-bit midpoints are exact in `f64`).
#[inline]
pub fn sqrt(x: f32) -> f32 {
    let xd = x as f64;
    let mut y = f64::from_bits(0x5fe6_eb50_c7b5_37a9u64.wrapping_sub(xd.to_bits() >> 1));
    y *= 1.5 - 0.5 * xd * y * y;
    y *= 1.5 - 0.5 * xd * y * y;
    y *= 1.5 - 0.5 * xd * y * y;
    let r = (xd * y) as f32;
    let bits = r.to_bits();
    let up = f32::from_bits(bits.wrapping_add(1));
    let down = f32::from_bits(bits.wrapping_sub(1));
    let mid_up = 0.5 * (r as f64 + up as f64);
    let mid_down = 0.5 * (r as f64 + down as f64);
    let rounded = if xd > mid_up * mid_up {
        up
    } else if xd < mid_down * mid_down {
        down
    } else {
        r
    };
    // Zero (keeping its sign), negatives, NaN and infinity as IEEE-754 defines them.
    if x > 0.0 && x < f32::INFINITY {
        rounded
    } else if x == 0.0 || x == f32::INFINITY {
        x
    } else {
        f32::NAN
    }
}

/// Square root in double precision, for running statistics.
#[inline]
pub fn sqrt_f64(x: f64) -> f64 {
    libm::sqrt(x)
}

/// `x·y + z` rounded once (IEEE-754 `fusedMultiplyAdd`): libm's `fmaf`, exact on every
/// target, in software where the target has no fused instruction (see `nn::MulAdd`).
#[inline]
pub fn fma(x: f32, y: f32, z: f32) -> f32 {
    libm::fmaf(x, y, z)
}

/// Cosine.
#[inline]
pub fn cos(x: f32) -> f32 {
    libm::cosf(x)
}

/// Sine.
#[inline]
pub fn sin(x: f32) -> f32 {
    libm::sinf(x)
}

/// `max(x, y)` by one comparison. `f32::max` lowers to LLVM's `maxnum`, which may return either
/// zero for `max(−0, +0)` and so is not specified to the bit; this is. A NaN `x` gives `y`.
#[inline]
pub fn max(x: f32, y: f32) -> f32 {
    if x > y { x } else { y }
}

/// `min(x, y)` by one comparison (see [`max`]). A NaN `x` gives `y`.
#[inline]
pub fn min(x: f32, y: f32) -> f32 {
    if x < y { x } else { y }
}

/// `ln(2π) / 2`, the constant term of a unit Gaussian's log-density.
pub const HALF_LN_2PI: f32 = 0.918_938_5;

/// `x` raised to `y`.
#[inline]
pub fn pow(x: f32, y: f32) -> f32 {
    libm::powf(x, y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Fused;

    #[test]
    fn sqrt_is_correctly_rounded() {
        // Every mantissa of [1, 4): both exponent parities, which is all the structure √ has.
        let start = 1.0f32.to_bits();
        let end = 4.0f32.to_bits();
        for bits in start..end {
            let x = f32::from_bits(bits);
            assert_eq!(sqrt(x).to_bits(), libm::sqrtf(x).to_bits(), "{x:e}");
        }
        let mut state = 0x1234_5678u32;
        for _ in 0..2_000_000 {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            let x = f32::from_bits(state & 0x7fff_ffff);
            if x.is_nan() {
                // NaN payloads are not specified; ours is always the canonical quiet NaN.
                assert!(sqrt(x).is_nan());
            } else {
                assert_eq!(sqrt(x).to_bits(), libm::sqrtf(x).to_bits(), "{x:e}");
            }
        }
        for x in [
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            1e-45,
            f32::MAX,
            f32::INFINITY,
            1.0,
            4.0,
        ] {
            assert_eq!(sqrt(x).to_bits(), libm::sqrtf(x).to_bits(), "{x:e}");
        }
        assert!(sqrt(-1.0).is_nan() && sqrt(f32::NAN).is_nan() && sqrt(f32::NEG_INFINITY).is_nan());
    }

    #[test]
    fn tanh_error_bound_and_shape() {
        tanh_bound_and_shape::<Separate>();
        tanh_bound_and_shape::<Fused>();
    }

    /// [`tanh_with`]'s error bound, oddness, range and small-input rule for one rounding.
    fn tanh_bound_and_shape<A: MulAdd>() {
        let tanh = tanh_with::<A>;
        let n = 400_000;
        let mut worst = 0.0f64;
        for i in 0..=n {
            let x = -10.0 + 20.0 * i as f32 / n as f32;
            let err = (tanh(x) as f64 - libm::tanh(x as f64)).abs();
            worst = worst.max(err);
        }
        assert!(worst <= TANH_MAX_ERROR as f64, "worst {worst}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(1e-5), 1e-5);
        assert_eq!(tanh(-30.0), -tanh(30.0));
        assert!(tanh(30.0) <= 1.0 && tanh(30.0) > 0.999_999);
        assert!(tanh(f32::NAN).is_nan());
        // Tiny inputs flush to a zero of their sign instead of producing subnormal activations.
        assert_eq!(FLUSH, 2.0f32.powi(-64));
        assert_eq!(tanh(FLUSH), FLUSH);
        assert_eq!(tanh(3e-4), 3e-4);
        assert_eq!(tanh(FLUSH * 0.5).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh(-1e-30).to_bits(), (-0.0f32).to_bits());
        assert_eq!(tanh(f32::from_bits(1)).to_bits(), 0.0f32.to_bits());
    }

    /// The switch to `x` itself is strictly below 4e-4: at 4e-4 the rational form runs (three
    /// ulp below `x`, the documented dip), one float below it the result is `x`.
    #[test]
    fn tanh_returns_x_strictly_below_the_switch() {
        let at = 4e-4f32;
        let below = f32::from_bits(at.to_bits() - 1);
        assert_eq!(tanh(below).to_bits(), below.to_bits());
        assert_eq!(tanh(at).to_bits(), at.to_bits() - 3);
        assert_eq!(tanh(-at).to_bits(), (-at).to_bits() - 3);
        assert_eq!(tanh_with::<Fused>(below).to_bits(), below.to_bits());
    }

    /// The fused form is Horner's rule with one rounding per step, written out here with
    /// [`fma`]; the separate form is [`tanh`]. They differ in the last bits of some values.
    #[test]
    fn fused_tanh_is_horner_with_one_rounding_per_step() {
        let by_hand = |x: f32| {
            let c = x.clamp(-7.905_311, 7.905_311);
            let y = c * c;
            let mut p = -2.760_768_5e-16;
            for a in [2.000_188e-13, -8.604_672e-11, 5.122_297e-8, 1.485_722_4e-5] {
                p = fma(p, y, a);
            }
            p = fma(fma(p, y, 6.372_619e-4), y, 4.893_524_6e-3) * c;
            let q = fma(
                fma(fma(1.198_258_4e-6, y, 1.185_347_1e-4), y, 2.268_434_6e-3),
                y,
                4.893_525e-3,
            );
            p / q
        };
        let mut differ = 0;
        for i in 0..=20_000 {
            let x = -9.0 + 18.0 * i as f32 / 20_000.0;
            if x.abs() < 4e-4 {
                continue;
            }
            assert_eq!(
                tanh_with::<Fused>(x).to_bits(),
                by_hand(x).to_bits(),
                "x = {x}"
            );
            assert_eq!(tanh_with::<Separate>(x).to_bits(), tanh(x).to_bits());
            differ += usize::from(tanh(x) != tanh_with::<Fused>(x));
        }
        assert!(differ > 100, "only {differ} of 20 000 values differ");
    }
}
