//! The fixed observations the firmware runs its policy on.
//!
//! The QEMU deployment test in `tests/` compiles this file for the host too, so both sides feed the
//! policy exactly these values. The firmware passes each one through `core::hint::black_box`
//! before acting, so LLVM cannot fold the inference into constants and the FPU does the work.

use appo_core::rng::Rng;

/// Number of probe observations.
pub const COUNT: usize = 8;

/// Probe observation `k` (`k < COUNT`), in raw units, before the blob's normaliser:
///
/// - 0: all zeros;
/// - 1: ±10⁶ alternating, far beyond the normaliser's clip;
/// - 2: subnormals and signed zeros;
/// - 3: Gaussian values with the last component NaN, which the policy must refuse with a typed
///   error, on the device as on the host;
/// - 4 and up: Gaussian values with standard deviation 2, drawn from seed `k`.
pub fn observation<const OBS: usize>(k: usize) -> [f32; OBS] {
    const TINY: [f32; 4] = [
        f32::from_bits(1),
        -f32::from_bits(0x007f_ffff),
        -0.0,
        1.0e-39,
    ];
    let mut rng = Rng::new(k as u64);
    core::array::from_fn(|i| match k {
        0 => 0.0,
        1 if i % 2 == 0 => 1.0e6,
        1 => -1.0e6,
        2 => TINY[i % TINY.len()],
        3 if i + 1 == OBS => f32::NAN,
        _ => 2.0 * rng.normal(),
    })
}
