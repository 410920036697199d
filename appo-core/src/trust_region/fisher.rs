//! The Fisher-vector product of the diagonal Gaussian policy, `(F + δI) v`, without forming `F`.
//!
//! `F` is the Hessian at `θ = θ_old` of the mean KL divergence over a batch of observations,
//! `K(θ) = (1/N) Σ_t KL(π_old(·|s_t) ‖ π_θ(·|s_t))` with the KL of [`crate::policy::kl`] (summed
//! over action dimensions). For `π = N(μ(s), diag σ²)` with `σ = exp(log_std)`,
//!
//! ```text
//! KL_t = Σ_j [ ls_j − ls_old_j + (σ_old_j² + (μ_old_tj − μ_tj)²) / (2σ_j²) − ½ ]
//! ∂²KL_t/∂μ_tj²       = 1/σ_j²                   at θ_old
//! ∂²KL_t/∂ls_j²       = 2σ_old_j²/σ_j² = 2        at θ_old
//! ∂²KL_t/∂μ_tj ∂ls_j  = 2(μ_tj − μ_old_tj)/σ_j² = 0 at θ_old
//! ```
//!
//! so `F` is block-diagonal: the mean network's block is the Gauss–Newton form
//! `(1/N) Σ_t J_tᵀ diag(1/σ²) J_t` (`J_t = ∂μ(s_t)/∂θ_mean`: a forward-mode pass gives `J_t v`,
//! the network's backward pass then `J_tᵀ u`), and the log-std block is `2I`. The damping `δ`
//! (`cg_damping`) is added to both, as OmniSafe's `_fvp` returns `Fv + δv`.

use crate::math;
use crate::nn::{Kernels, MlpCache, PORTABLE, Parameters, Portable, Separate, TILE, Tile, vector};
use crate::policy::GaussianPolicy;

/// Why a [`Fisher`] operator could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FisherError {
    /// No observations.
    Empty,
    /// The damping is negative or not finite.
    Damping,
    /// A slice is too short: its name, the length needed and the length given.
    Workspace {
        /// Which slice (`inputs` or `caches`).
        field: &'static str,
        /// Length needed.
        needed: usize,
        /// Length given.
        given: usize,
    },
}

impl core::fmt::Display for FisherError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Empty => f.write_str("no observations for the Fisher-vector product"),
            Self::Damping => f.write_str("`cg_damping` must be finite and non-negative"),
            Self::Workspace {
                field,
                needed,
                given,
            } => write!(
                f,
                "Fisher workspace `{field}` holds {given} tiles, needs {needed}"
            ),
        }
    }
}

impl core::error::Error for FisherError {}

/// `v ↦ (F + δI) v` at the policy `θ_old` on a batch of observations: the operator conjugate
/// gradient inverts. Building it runs the mean network forward once over the batch and keeps the
/// activations; each [`Fisher::apply`] is then one forward-mode and one backward pass per tile,
/// on the kernels `K` ([`PORTABLE`] unless built by [`Fisher::new_with`]).
pub struct Fisher<
    'a,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    K: Kernels = Portable<Separate>,
> {
    kernels: &'a K,
    policy: &'a GaussianPolicy<OBS, H, ACT>,
    inputs: &'a [Tile<OBS>],
    caches: &'a [MlpCache<H, ACT>],
    samples: usize,
    damping: f32,
}

impl<'a, const OBS: usize, const H: usize, const ACT: usize> Fisher<'a, OBS, H, ACT> {
    /// The operator at `policy` (`θ_old`) on the first `samples` observations of `inputs` (tiles
    /// filled as by `update::gather`, zero-padded or not: lanes past `samples` are ignored), with
    /// damping `damping`. `caches` (at least one per tile) receives the forward activations.
    pub fn new(
        policy: &'a GaussianPolicy<OBS, H, ACT>,
        inputs: &'a [Tile<OBS>],
        samples: usize,
        damping: f32,
        caches: &'a mut [MlpCache<H, ACT>],
    ) -> Result<Self, FisherError> {
        Fisher::new_with(&PORTABLE, policy, inputs, samples, damping, caches)
    }
}

impl<'a, const OBS: usize, const H: usize, const ACT: usize, K: Kernels>
    Fisher<'a, OBS, H, ACT, K>
{
    /// [`Fisher::new`], with the passes run by `kernels`: the same bits on every copy of
    /// kernels with the same rounding.
    pub fn new_with(
        kernels: &'a K,
        policy: &'a GaussianPolicy<OBS, H, ACT>,
        inputs: &'a [Tile<OBS>],
        samples: usize,
        damping: f32,
        caches: &'a mut [MlpCache<H, ACT>],
    ) -> Result<Self, FisherError> {
        if samples == 0 {
            return Err(FisherError::Empty);
        }
        if !(damping.is_finite() && damping >= 0.0) {
            return Err(FisherError::Damping);
        }
        let tiles = samples.div_ceil(TILE);
        for (field, given) in [("inputs", inputs.len()), ("caches", caches.len())] {
            if given < tiles {
                return Err(FisherError::Workspace {
                    field,
                    needed: tiles,
                    given,
                });
            }
        }
        for (x, cache) in inputs[..tiles].iter().zip(caches.iter_mut()) {
            policy.mean.forward_tile_with(kernels, x, cache);
        }
        Ok(Self {
            kernels,
            policy,
            inputs: &inputs[..tiles],
            caches: &caches[..tiles],
            samples,
            damping,
        })
    }

    /// Observations the operator averages over.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// `out ← (F + δI) v`. The mean block sums the tiles in order through the backward pass's
    /// fixed order, so the result does not depend on anything but the batch and `v`.
    pub fn apply(&self, v: &GaussianPolicy<OBS, H, ACT>, out: &mut GaussianPolicy<OBS, H, ACT>) {
        out.set_zero();
        // diag(1/σ²)/N: the KL's curvature in the mean, and the batch average.
        let inv_n = 1.0 / self.samples as f32;
        let weight: [f32; ACT] =
            core::array::from_fn(|j| math::exp(-2.0 * self.policy.log_std[j]) * inv_n);
        for (tile, (x, cache)) in self.inputs.iter().zip(self.caches).enumerate() {
            let n = (self.samples - tile * TILE).min(TILE);
            let mut u = [[0.0; TILE]; ACT];
            self.policy
                .mean
                .jvp_tile_with(self.kernels, &v.mean, x, cache, &mut u);
            for (row, &w) in u.iter_mut().zip(&weight) {
                for (t, value) in row.iter_mut().enumerate() {
                    // The backward pass wants zero cotangents on the padding lanes.
                    *value = if t < n { *value * w } else { 0.0 };
                }
            }
            self.policy
                .mean
                .backward_tile_with(self.kernels, x, cache, &u, n, &mut out.mean, None);
        }
        for j in 0..ACT {
            out.log_std[j] = 2.0 * v.log_std[j];
        }
        vector::axpy(out, self.damping, v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Init, Mlp};
    use crate::policy::kl;
    use crate::rng::Rng;
    use crate::trust_region::test_support::{dense_fisher, flatten, mean_kl, unflatten};

    const OBS: usize = 3;
    const H: usize = 4;
    const ACT: usize = 2;
    type Policy = GaussianPolicy<OBS, H, ACT>;
    const P: usize = Mlp::<OBS, H, ACT>::PARAMS + ACT;
    /// Two tiles, the second partly filled.
    const N: usize = TILE + 5;

    struct Case {
        policy: Policy,
        inputs: [Tile<OBS>; 2],
    }

    fn case(seed: u64) -> Case {
        let mut rng = Rng::new(seed);
        let policy = Policy {
            mean: Mlp::init(Init::KaimingUniform, 1.0, &mut rng),
            log_std: [-0.3, 0.4],
        };
        let mut inputs = [[[0.0; TILE]; OBS]; 2];
        for t in 0..2 * TILE {
            for k in 0..OBS {
                // Garbage past sample N: the operator must ignore those lanes.
                let scale = if t < N { 1.5 } else { 1e3 };
                inputs[t / TILE][k][t % TILE] = scale * rng.normal();
            }
        }
        Case { policy, inputs }
    }

    #[test]
    fn oracle_kl_matches_the_policy_kl() {
        let c = case(11);
        let mut moved: [f64; P] = flatten(&c.policy);
        moved[2] += 0.3;
        moved[P - 1] -= 0.2;
        let new: Policy = unflatten(&moved);
        let mut want = 0.0f64;
        for t in 0..N {
            let x: [f32; OBS] = core::array::from_fn(|k| c.inputs[t / TILE][k][t % TILE]);
            let (mo, mn) = (c.policy.mean.forward(&x), new.mean.forward(&x));
            want += kl(&mo, &c.policy.log_std, &mn, &new.log_std) as f64;
        }
        want /= N as f64;
        let old: [f64; P] = flatten(&c.policy);
        let got = mean_kl::<OBS, H, ACT>(&old, &moved, &c.inputs, N);
        assert!((got - want).abs() < 1e-5 * (1.0 + want), "{got} vs {want}");
    }

    /// Every column of `F + δI` (unit directions cover each mean weight and bias and both
    /// log-stds, and the zero mean/log-std cross block), and a random direction, against the
    /// dense Fisher from second differences of the mean KL.
    #[test]
    fn fisher_vector_product_matches_the_kl_hessian() {
        let c = case(7);
        let dense: [[f64; P]; P] = dense_fisher(&c.policy, &c.inputs, N);
        let damping = 0.1;
        let mut caches = [MlpCache::new(), MlpCache::new()];
        let fisher = Fisher::new(&c.policy, &c.inputs, N, damping, &mut caches).unwrap();
        let mut out = Policy::zeroed_like();
        let mut rng = Rng::new(3);
        let mut directions = [[0.0f64; P]; P + 1];
        for i in 0..P {
            directions[i][i] = 1.0;
        }
        directions[P] = core::array::from_fn(|_| rng.normal() as f64);
        let scale = dense.iter().flatten().fold(0.0f64, |m, &v| m.max(v.abs()));
        let mut worst = 0.0f64;
        for d in &directions {
            let v: Policy = unflatten(d);
            fisher.apply(&v, &mut out);
            let got: [f64; P] = flatten(&out);
            for i in 0..P {
                let want: f64 =
                    (0..P).map(|j| dense[i][j] * d[j]).sum::<f64>() + damping as f64 * d[i];
                worst = worst.max((got[i] - want).abs() / scale);
            }
        }
        assert!(
            worst < 1e-4,
            "worst error {worst} of the largest entry {scale}"
        );
        // The log-std block is exactly 2 + δ on the diagonal.
        assert!((dense[P - 1][P - 1] - 2.0).abs() < 1e-4);
    }

    #[test]
    fn bad_arguments_are_errors() {
        let c = case(1);
        let mut caches = [MlpCache::new(), MlpCache::new()];
        let err = |r: Result<Fisher<'_, OBS, H, ACT>, FisherError>| r.err();
        assert_eq!(
            err(Fisher::new(&c.policy, &c.inputs, 0, 0.1, &mut caches)),
            Some(FisherError::Empty)
        );
        assert_eq!(
            err(Fisher::new(&c.policy, &c.inputs, N, f32::NAN, &mut caches)),
            Some(FisherError::Damping)
        );
        assert_eq!(
            err(Fisher::new(
                &c.policy,
                &c.inputs,
                3 * TILE,
                0.1,
                &mut caches
            )),
            Some(FisherError::Workspace {
                field: "inputs",
                needed: 3,
                given: 2
            })
        );
        assert_eq!(
            err(Fisher::new(&c.policy, &c.inputs, N, 0.1, &mut caches[..1])),
            Some(FisherError::Workspace {
                field: "caches",
                needed: 2,
                given: 1
            })
        );
    }
}
