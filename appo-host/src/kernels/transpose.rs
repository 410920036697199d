//! Tile transposition with AVX-512 shuffles (the core's [`transpose`] moves one value at a
//! time: LLVM does not turn its fixed swaps into shuffles). Pure data movement, so the bits of
//! every kernel that reads the result are the core's; `tests/kernels.rs` checks them through
//! whole updates (inputs of 60 features, so an overlapping last block, and hidden layers of 64).

use appo_core::nn::{TILE, Tile, tile_from_samples, transpose};
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// [`transpose`] in 16 × 16 blocks of 64 shuffles each (a last block that would run past `F`
/// overlaps the one before, as in the core; fewer than 16 features take the core's path).
///
/// # Safety
/// The CPU must have AVX-512 F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn transpose_avx512<const F: usize>(x: &Tile<F>, xs: &mut [[f32; F]; TILE]) {
    if F < TILE {
        transpose(x, xs);
        return;
    }
    let mut k = 0;
    while k < F {
        let k0 = k.min(F - TILE);
        // SAFETY: rows `k0..k0 + 16` of `x` exist (k0 + 16 ≤ F) and hold 16 values each.
        let rows: [__m512; 16] =
            std::array::from_fn(|i| unsafe { _mm512_loadu_ps(x[k0 + i].as_ptr()) });
        let cols = block(rows);
        for (t, col) in cols.into_iter().enumerate() {
            // SAFETY: `xs[t][k0..k0 + 16]` lies inside the row (k0 + 16 ≤ F).
            unsafe { _mm512_storeu_ps(xs[t][k0..].as_mut_ptr(), col) };
        }
        k = k0 + TILE;
    }
}

/// [`tile_from_samples`] in the blocks of [`transpose_avx512`].
///
/// # Safety
/// The CPU must have AVX-512 F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn tile_from_samples_avx512<const F: usize>(
    xs: &[&[f32; F]; TILE],
    x: &mut Tile<F>,
) {
    if F < TILE {
        tile_from_samples(xs, x);
        return;
    }
    let mut k = 0;
    while k < F {
        let k0 = k.min(F - TILE);
        // SAFETY: `xs[t][k0..k0 + 16]` lies inside the row (k0 + 16 ≤ F).
        let rows: [__m512; 16] =
            std::array::from_fn(|t| unsafe { _mm512_loadu_ps(xs[t][k0..].as_ptr()) });
        for (j, col) in block(rows).into_iter().enumerate() {
            // SAFETY: row `k0 + j` of `x` exists and holds 16 values.
            unsafe { _mm512_storeu_ps(x[k0 + j].as_mut_ptr(), col) };
        }
        k = k0 + TILE;
    }
}

/// The transpose of 16 rows of 16: column `t` of the input as row `t`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
fn block(r: [__m512; 16]) -> [__m512; 16] {
    // Pairs of rows interleaved by value, then by pairs of values: each 128-bit lane of row
    // `4g + j` holds a 4 × 4 block (rows 4g..4g+4, the lane's four columns) with its column
    // `j` of each lane.
    let mut t = [_mm512_setzero_ps(); 16];
    for i in 0..8 {
        t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
        t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
    }
    let mut u = [_mm512_setzero_ps(); 16];
    for g in 0..4 {
        let (a, b, c, d) = (
            _mm512_castps_pd(t[4 * g]),
            _mm512_castps_pd(t[4 * g + 1]),
            _mm512_castps_pd(t[4 * g + 2]),
            _mm512_castps_pd(t[4 * g + 3]),
        );
        u[4 * g] = _mm512_castpd_ps(_mm512_unpacklo_pd(a, c));
        u[4 * g + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(a, c));
        u[4 * g + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(b, d));
        u[4 * g + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(b, d));
    }
    // Then the 128-bit lanes: lanes 0 and 2 of two rows, lanes 1 and 3, twice over.
    let mut v = [_mm512_setzero_ps(); 16];
    for g in [0, 8] {
        for j in 0..4 {
            v[g + j] = _mm512_shuffle_f32x4::<0x88>(u[g + j], u[g + j + 4]);
            v[g + j + 4] = _mm512_shuffle_f32x4::<0xdd>(u[g + j], u[g + j + 4]);
        }
    }
    let mut w = [_mm512_setzero_ps(); 16];
    for j in 0..8 {
        w[j] = _mm512_shuffle_f32x4::<0x88>(v[j], v[j + 8]);
        w[j + 8] = _mm512_shuffle_f32x4::<0xdd>(v[j], v[j + 8]);
    }
    w
}
