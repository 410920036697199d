//! Observation normalisation: running statistics while training, frozen `f32` for deployment.
//!
//! `normalised = clamp((x − mean) / std, −clip, clip)` with `std = √(var + 1e-8)`; the running
//! mean and variance use Welford's update and Chan's merge in `f64`, and the normalisation itself
//! always runs on the frozen `f32` values, so training and the deployed blob agree bit for bit.

use crate::math;

/// Default clip of normalised observations (OmniSafe and SafePO use ±5).
pub const DEFAULT_CLIP: f32 = 5.0;

/// Running mean and variance per feature.
#[derive(Clone, Debug, PartialEq)]
pub struct RunningStats<const N: usize> {
    /// Samples seen.
    pub count: f64,
    /// Running mean.
    pub mean: [f64; N],
    /// Sum of squared deviations from the mean.
    pub m2: [f64; N],
}

impl<const N: usize> Default for RunningStats<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> RunningStats<N> {
    /// No samples yet.
    pub const fn new() -> Self {
        Self {
            count: 0.0,
            mean: [0.0; N],
            m2: [0.0; N],
        }
    }

    /// Welford's update with one sample.
    pub fn push(&mut self, x: &[f32; N]) {
        self.count += 1.0;
        for i in 0..N {
            let xi = x[i] as f64;
            let delta = xi - self.mean[i];
            self.mean[i] += delta / self.count;
            self.m2[i] += delta * (xi - self.mean[i]);
        }
    }

    /// Chan et al.'s merge: afterwards `self` describes both sample sets. Merging the same parts
    /// in the same order always gives the same bits.
    pub fn merge(&mut self, other: &Self) {
        if other.count == 0.0 {
            return;
        }
        let total = self.count + other.count;
        for i in 0..N {
            let delta = other.mean[i] - self.mean[i];
            self.mean[i] += delta * other.count / total;
            self.m2[i] += other.m2[i] + delta * delta * self.count * other.count / total;
        }
        self.count = total;
    }

    /// Population variance of feature `i` (1 before any sample).
    pub fn variance(&self, i: usize) -> f64 {
        if self.count < 1.0 {
            1.0
        } else {
            self.m2[i] / self.count
        }
    }

    /// The `f32` normaliser these statistics define.
    pub fn freeze(&self, clip: f32) -> Normalizer<N> {
        let mut mean = [0.0; N];
        let mut std = [1.0; N];
        for i in 0..N {
            mean[i] = self.mean[i] as f32;
            std[i] = math::sqrt_f64(self.variance(i) + 1e-8) as f32;
        }
        Normalizer { mean, std, clip }
    }
}

/// A frozen normaliser, as carried by the weight blob.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalizer<const N: usize> {
    /// Mean per feature.
    pub mean: [f32; N],
    /// Standard deviation per feature (positive).
    pub std: [f32; N],
    /// Normalised values are clamped to `[−clip, clip]`.
    pub clip: f32,
}

impl<const N: usize> Normalizer<N> {
    /// The identity (mean 0, std 1) with the default clip.
    pub const fn identity() -> Self {
        Self {
            mean: [0.0; N],
            std: [1.0; N],
            clip: DEFAULT_CLIP,
        }
    }

    /// `clamp((x − mean) / std, −clip, clip)` (by two comparisons: no panic path, whatever the
    /// clip).
    pub fn apply(&self, x: &[f32; N]) -> [f32; N] {
        let mut out = [0.0; N];
        for i in 0..N {
            let z = (x[i] - self.mean[i]) / self.std[i];
            out[i] = math::min(math::max(z, -self.clip), self.clip);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welford_and_merge_match_two_pass() {
        let data: [[f32; 2]; 6] = [
            [1.0, -2.0],
            [2.0, 0.5],
            [4.0, 3.0],
            [0.0, 1.0],
            [8.0, -1.0],
            [3.0, 2.0],
        ];
        let mut all = RunningStats::<2>::new();
        data.iter().for_each(|x| all.push(x));
        let mut a = RunningStats::<2>::new();
        let mut b = RunningStats::<2>::new();
        data[..2].iter().for_each(|x| a.push(x));
        data[2..].iter().for_each(|x| b.push(x));
        a.merge(&b);
        for i in 0..2 {
            let mean: f64 = data.iter().map(|x| x[i] as f64).sum::<f64>() / 6.0;
            let var: f64 = data
                .iter()
                .map(|x| (x[i] as f64 - mean).powi(2))
                .sum::<f64>()
                / 6.0;
            assert!((all.mean[i] - mean).abs() < 1e-12 && (a.mean[i] - mean).abs() < 1e-12);
            assert!((all.variance(i) - var).abs() < 1e-12 && (a.variance(i) - var).abs() < 1e-12);
        }
        let n = all.freeze(5.0);
        let z = n.apply(&[1000.0, f32::from_bits(0x3f80_0000)]);
        assert_eq!(z[0], 5.0);
    }
}
