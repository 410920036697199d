//! Tile transposition with AVX-512 and AVX2 shuffles (the core's [`transpose`] moves one value
//! at a time: LLVM does not turn its fixed swaps into shuffles). Pure data movement, so the bits of
//! every kernel that reads the result are the core's; `tests/kernels.rs` checks them through
//! whole updates (inputs of 60 features, so an overlapping last block, and hidden layers of 64).

use appo_core::nn::{TILE, Tile, tile_from_samples, transpose};
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Where the 16 × 16 blocks of `F ≥ 16` features start: every 16, the last one moved back to end
/// at `F` (overlapping the one before, as in the core).
fn block_starts<const F: usize>() -> impl Iterator<Item = usize> {
    (0..F.div_ceil(TILE)).map(|b| (b * TILE).min(F - TILE))
}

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
    for k0 in block_starts::<F>() {
        // SAFETY: rows `k0..k0 + 16` of `x` exist (k0 + 16 ≤ F) and hold 16 values each.
        let rows: [__m512; 16] =
            std::array::from_fn(|i| unsafe { _mm512_loadu_ps(x[k0 + i].as_ptr()) });
        for (t, col) in block(rows).into_iter().enumerate() {
            // SAFETY: `xs[t][k0..k0 + 16]` lies inside the row (k0 + 16 ≤ F).
            unsafe { _mm512_storeu_ps(xs[t][k0..].as_mut_ptr(), col) };
        }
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
    for k0 in block_starts::<F>() {
        // SAFETY: `xs[t][k0..k0 + 16]` lies inside the row (k0 + 16 ≤ F).
        let rows: [__m512; 16] =
            std::array::from_fn(|t| unsafe { _mm512_loadu_ps(xs[t][k0..].as_ptr()) });
        for (j, col) in block(rows).into_iter().enumerate() {
            // SAFETY: row `k0 + j` of `x` exists and holds 16 values.
            unsafe { _mm512_storeu_ps(x[k0 + j].as_mut_ptr(), col) };
        }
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

/// [`transpose`] with AVX2 shuffles: each 16 × 16 block as four 8 × 8 quarters of 24 shuffles.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn transpose_avx2<const F: usize>(x: &Tile<F>, xs: &mut [[f32; F]; TILE]) {
    if F < TILE {
        transpose(x, xs);
        return;
    }
    for k0 in block_starts::<F>() {
        for (g, c) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            // Input rows k0 + 8g.., samples 8c..: become samples 8c.., inputs k0 + 8g...
            // SAFETY: rows `k0 + 8g + i < F` of `x`, values `8c..8c + 8` of 16.
            let quarter: [__m256; 8] = std::array::from_fn(|i| unsafe {
                _mm256_loadu_ps(x[k0 + 8 * g + i][8 * c..].as_ptr())
            });
            for (i, row) in quarter8(quarter).into_iter().enumerate() {
                // SAFETY: `xs[8c + i][k0 + 8g..k0 + 8g + 8]` lies inside the row (k0 + 16 ≤ F).
                unsafe { _mm256_storeu_ps(xs[8 * c + i][k0 + 8 * g..].as_mut_ptr(), row) };
            }
        }
    }
}

/// [`tile_from_samples`] in the blocks of [`transpose_avx2`].
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn tile_from_samples_avx2<const F: usize>(
    xs: &[&[f32; F]; TILE],
    x: &mut Tile<F>,
) {
    if F < TILE {
        tile_from_samples(xs, x);
        return;
    }
    for k0 in block_starts::<F>() {
        for (g, c) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            // Samples 8g.., inputs k0 + 8c..: become inputs k0 + 8c.., samples 8g...
            // SAFETY: `xs[8g + i][k0 + 8c..k0 + 8c + 8]` lies inside the row (k0 + 16 ≤ F).
            let quarter: [__m256; 8] = std::array::from_fn(|i| unsafe {
                _mm256_loadu_ps(xs[8 * g + i][k0 + 8 * c..].as_ptr())
            });
            for (i, row) in quarter8(quarter).into_iter().enumerate() {
                // SAFETY: row `k0 + 8c + i < F` of `x`, values `8g..8g + 8` of 16.
                unsafe { _mm256_storeu_ps(x[k0 + 8 * c + i][8 * g..].as_mut_ptr(), row) };
            }
        }
    }
}

/// The transpose of 8 rows of 8: pairs of rows interleaved by value, then by pairs of values,
/// then the 128-bit halves exchanged.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn quarter8(r: [__m256; 8]) -> [__m256; 8] {
    let t: [__m256; 8] = std::array::from_fn(|i| {
        let (a, b) = (r[i & !1], r[i | 1]);
        if i % 2 == 0 {
            _mm256_unpacklo_ps(a, b)
        } else {
            _mm256_unpackhi_ps(a, b)
        }
    });
    // u[4h + j] holds columns j and j + 4 of rows 4h..4h + 4: the low (even j) or high pairs of
    // t[4h + j/2] and t[4h + j/2 + 2].
    let u: [__m256; 8] = std::array::from_fn(|i| {
        let (h, j) = (i / 4, i % 4);
        let (a, b) = (t[4 * h + j / 2], t[4 * h + j / 2 + 2]);
        if j % 2 == 0 {
            _mm256_shuffle_ps::<0x44>(a, b)
        } else {
            _mm256_shuffle_ps::<0xee>(a, b)
        }
    });
    std::array::from_fn(|i| {
        let (lo, hi) = (u[i % 4], u[i % 4 + 4]);
        if i < 4 {
            _mm256_permute2f128_ps::<0x20>(lo, hi)
        } else {
            _mm256_permute2f128_ps::<0x31>(lo, hi)
        }
    })
}
