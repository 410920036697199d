//! The one place that computes transcendental functions.
//!
//! Every call goes to the pure-Rust `libm` crate, never to the platform's `std` math, so the
//! workstation and the Cortex-M compute the same bits for the same inputs (glibc's `tanhf`, for
//! one, differs from libm's on about 4% of inputs). Rust never contracts `a * b + c` into a fused
//! multiply-add, so plain arithmetic elsewhere is reproducible as written.

/// Hyperbolic tangent.
#[inline]
pub fn tanh(x: f32) -> f32 {
    libm::tanhf(x)
}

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

/// Square root (correctly rounded on every IEEE-754 target).
#[inline]
pub fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}

/// Square root in double precision, for running statistics.
#[inline]
pub fn sqrt_f64(x: f64) -> f64 {
    libm::sqrt(x)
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

/// `ln(2π) / 2`, the constant term of a unit Gaussian's log-density.
pub const HALF_LN_2PI: f32 = 0.918_938_5;

/// `x` raised to `y`.
#[inline]
pub fn pow(x: f32, y: f32) -> f32 {
    libm::powf(x, y)
}
