//! What the update measures over the whole rollout rather than a minibatch: the mean KL of the
//! early stop.

use super::workspace::gather;
use crate::nn::{Kernels, MlpCache, TILE, Tile};
use crate::policy::{GaussianPolicy, kl};
use crate::rollout::Sample;

/// Mean `KL(π_old ‖ π_θ)` over the whole rollout, summed in sample order (f64), with `x` and
/// `cache` as scratch for one tile.
pub(super) fn mean_kl<
    K: Kernels,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    kernels: &K,
    policy: &GaussianPolicy<OBS, H, ACT>,
    old_log_std: &[f32; ACT],
    samples: &[Sample<OBS, ACT, M>],
    x: &mut Tile<OBS>,
    cache: &mut MlpCache<H, ACT>,
) -> f32 {
    let mut kl_sum = 0.0f64;
    let mut index = [0u32; TILE];
    let mut start = 0;
    while start < samples.len() {
        let end = (start + TILE).min(samples.len());
        for (t, slot) in index.iter_mut().enumerate().take(end - start) {
            *slot = (start + t) as u32;
        }
        gather(samples, &index[..end - start], x);
        policy.mean.forward_tile_with(kernels, x, cache);
        for (t, s) in samples[start..end].iter().enumerate() {
            let mean: [f32; ACT] = core::array::from_fn(|a| cache.y[a][t]);
            kl_sum += kl(&s.mean, old_log_std, &mean, &policy.log_std) as f64;
        }
        start = end;
    }
    (kl_sum / samples.len() as f64) as f32
}
