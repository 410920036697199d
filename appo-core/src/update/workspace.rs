//! The update's memory: slices the caller owns, a fixed-size store for devices, and a `Vec`-backed
//! one for std users (feature `alloc`). A trust-region objective's step needs more: full-batch
//! per-sample terms, the Fisher's observations and activations, and a few parameter-sized
//! vectors ([`TrustRegionWork`]; [`TrustRegionStorage`] on devices).

use super::UpdateError;
use crate::nn::{Kernels, Mlp, MlpCache, PORTABLE, Parameters, TILE, Tile};
use crate::objective::{SampleGrad, SampleTerms};
use crate::policy::GaussianPolicy;
use crate::rollout::Sample;
use crate::trust_region::{CgScratch, TrustRegionConfig};

/// Caller-provided memory of an update.
pub struct Workspace<'a, const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    /// Sample order; at least as long as the rollout.
    pub order: &'a mut [u32],
    /// The minibatch's observations, gathered once and shared by every network; at least
    /// `ceil(minibatch / TILE)` tiles.
    pub inputs: &'a mut [Tile<OBS>],
    /// Policy activations; at least `ceil(minibatch / TILE)` tiles.
    pub actor_tiles: &'a mut [MlpCache<H, ACT>],
    /// Per-sample objective inputs; at least `minibatch`.
    pub terms: &'a mut [SampleTerms<M>],
    /// Per-sample derivatives of the policy loss; at least `minibatch`.
    pub sample_grads: &'a mut [SampleGrad],
    /// Critic activations of one tile.
    pub critic_tile: &'a mut MlpCache<H, 1>,
    /// Policy gradient.
    pub policy_grad: &'a mut GaussianPolicy<OBS, H, ACT>,
    /// Critic gradient.
    pub critic_grad: &'a mut Mlp<OBS, H, 1>,
    /// The trust-region step's memory; empty ([`TrustRegionWork::default`]) for proximal
    /// objectives.
    pub trust_region: TrustRegionWork<'a, OBS, H, ACT, M>,
    /// A second lane for running two networks' epochs at once ([`super::Join::threads`] ≥ 2);
    /// empty ([`SecondLane::default`]) where the update runs on one thread.
    pub second: SecondLane<'a, OBS, H>,
}

/// The memory of the second of two networks that step at the same time, each through whole
/// epochs of its own (the update's two-thread schedule, `update/chains.rs`): the next epoch's
/// sample order, and the gathered observations and critic scratch of what runs beside the first
/// lane. Every field must be as large as its [`Workspace`] counterpart; otherwise the update
/// takes its per-minibatch schedule (the same bits).
pub struct SecondLane<'a, const OBS: usize, const H: usize> {
    /// A second sample order; at least as long as the rollout.
    pub order: &'a mut [u32],
    /// Gathered observations; at least `ceil(minibatch / TILE)` tiles.
    pub inputs: &'a mut [Tile<OBS>],
    /// Critic activations of one tile.
    pub critic_tile: Option<&'a mut MlpCache<H, 1>>,
    /// Critic gradient.
    pub critic_grad: Option<&'a mut Mlp<OBS, H, 1>>,
}

impl<const OBS: usize, const H: usize> SecondLane<'_, OBS, H> {
    /// The lane's sample order and memory if they suffice for `n` samples and `tiles` input
    /// tiles.
    pub(super) fn lane(
        &mut self,
        n: usize,
        tiles: usize,
    ) -> Option<(&mut [u32], super::chains::Lane<'_, OBS, H>)> {
        if self.order.len() < n || self.inputs.len() < tiles {
            return None;
        }
        let lane = super::chains::Lane {
            inputs: &mut *self.inputs,
            tile: self.critic_tile.as_deref_mut()?,
            grad: self.critic_grad.as_deref_mut()?,
        };
        Some((&mut *self.order, lane))
    }
}

impl<const OBS: usize, const H: usize> Default for SecondLane<'_, OBS, H> {
    /// No memory: the update runs its per-minibatch schedule.
    fn default() -> Self {
        Self {
            order: &mut [],
            inputs: &mut [],
            critic_tile: None,
            critic_grad: None,
        }
    }
}

/// The parameter-sized vectors of one trust-region step, and one tile for streaming the batch.
pub struct TrustRegionVectors<const OBS: usize, const H: usize, const ACT: usize> {
    /// `θ_old`, restored when the line search fails.
    pub theta_old: GaussianPolicy<OBS, H, ACT>,
    /// `g`, the gradient of the surrogate the step increases.
    pub reward_grad: GaussianPolicy<OBS, H, ACT>,
    /// `b`, the gradient of the constrained cost's surrogate.
    pub cost_grad: GaussianPolicy<OBS, H, ACT>,
    /// `F⁻¹g` from conjugate gradient.
    pub reward_direction: GaussianPolicy<OBS, H, ACT>,
    /// `F⁻¹b` from conjugate gradient.
    pub cost_direction: GaussianPolicy<OBS, H, ACT>,
    /// The full step `x`.
    pub step: GaussianPolicy<OBS, H, ACT>,
    /// Conjugate gradient's residual, direction and product.
    pub cg: CgScratch<GaussianPolicy<OBS, H, ACT>>,
    /// One tile of observations of the batch.
    pub tile: Tile<OBS>,
    /// The policy's activations on [`TrustRegionVectors::tile`].
    pub cache: MlpCache<H, ACT>,
}

impl<const OBS: usize, const H: usize, const ACT: usize> TrustRegionVectors<OBS, H, ACT> {
    /// Zeroed vectors.
    pub fn new() -> Self {
        Self {
            theta_old: GaussianPolicy::zeroed_like(),
            reward_grad: GaussianPolicy::zeroed_like(),
            cost_grad: GaussianPolicy::zeroed_like(),
            reward_direction: GaussianPolicy::zeroed_like(),
            cost_direction: GaussianPolicy::zeroed_like(),
            step: GaussianPolicy::zeroed_like(),
            cg: CgScratch::new(),
            tile: [[0.0; TILE]; OBS],
            cache: MlpCache::new(),
        }
    }
}

impl<const OBS: usize, const H: usize, const ACT: usize> Default
    for TrustRegionVectors<OBS, H, ACT>
{
    fn default() -> Self {
        Self::new()
    }
}

/// Caller-provided memory of a trust-region step, for a rollout of `N` samples and a Fisher on
/// `N_F = ceil(N / fvp_sample_freq)` of them ([`TrustRegionConfig::fisher_samples`]).
pub struct TrustRegionWork<'a, const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    /// Per-sample objective inputs of the whole batch; at least `N`.
    pub terms: &'a mut [SampleTerms<M>],
    /// Per-sample derivatives of the loss of the whole batch; at least `N`.
    pub sample_grads: &'a mut [SampleGrad],
    /// The Fisher's observations; at least `ceil(N_F / TILE)` tiles.
    pub fisher_inputs: &'a mut [Tile<OBS>],
    /// The policy's activations on them; as many tiles.
    pub fisher_caches: &'a mut [MlpCache<H, ACT>],
    /// The step's vectors.
    pub vectors: Option<&'a mut TrustRegionVectors<OBS, H, ACT>>,
}

impl<const OBS: usize, const H: usize, const ACT: usize, const M: usize> Default
    for TrustRegionWork<'_, OBS, H, ACT, M>
{
    /// No memory: enough for proximal objectives.
    fn default() -> Self {
        Self {
            terms: &mut [],
            sample_grads: &mut [],
            fisher_inputs: &mut [],
            fisher_caches: &mut [],
            vectors: None,
        }
    }
}

/// Fixed-size storage for a [`TrustRegionWork`], for targets without an allocator: `N` samples
/// and `FT ≥ tiles_for(N_F)` Fisher tiles. Set [`Workspace::trust_region`] of a
/// [`WorkspaceStorage`]'s workspace to [`TrustRegionStorage::work`].
pub struct TrustRegionStorage<
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
    const N: usize,
    const FT: usize,
> {
    terms: [SampleTerms<M>; N],
    sample_grads: [SampleGrad; N],
    fisher_inputs: [Tile<OBS>; FT],
    fisher_caches: [MlpCache<H, ACT>; FT],
    vectors: TrustRegionVectors<OBS, H, ACT>,
}

impl<
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
    const N: usize,
    const FT: usize,
> TrustRegionStorage<OBS, H, ACT, M, N, FT>
{
    /// Zeroed storage.
    pub fn new() -> Self {
        Self {
            terms: [SampleTerms::default(); N],
            sample_grads: [SampleGrad::default(); N],
            fisher_inputs: [[[0.0; TILE]; OBS]; FT],
            fisher_caches: core::array::from_fn(|_| MlpCache::new()),
            vectors: TrustRegionVectors::new(),
        }
    }

    /// The trust-region memory over this storage.
    pub fn work(&mut self) -> TrustRegionWork<'_, OBS, H, ACT, M> {
        TrustRegionWork {
            terms: &mut self.terms,
            sample_grads: &mut self.sample_grads,
            fisher_inputs: &mut self.fisher_inputs,
            fisher_caches: &mut self.fisher_caches,
            vectors: Some(&mut self.vectors),
        }
    }
}

impl<
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
    const N: usize,
    const FT: usize,
> Default for TrustRegionStorage<OBS, H, ACT, M, N, FT>
{
    fn default() -> Self {
        Self::new()
    }
}

/// Fixed-size storage for a [`Workspace`], for targets without an allocator: `N` samples, a
/// minibatch of at most `MB`, and `T ≥ tiles_for(MB)` tiles (stable Rust cannot compute `T`
/// from `MB` in a type; [`update`](crate::update::update) reports a `T` that is too small as
/// [`UpdateError::Workspace`]).
pub struct WorkspaceStorage<
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
    const N: usize,
    const MB: usize,
    const T: usize,
> {
    order: [u32; N],
    inputs: [Tile<OBS>; T],
    actor_tiles: [MlpCache<H, ACT>; T],
    terms: [SampleTerms<M>; MB],
    sample_grads: [SampleGrad; MB],
    critic_tile: MlpCache<H, 1>,
    policy_grad: GaussianPolicy<OBS, H, ACT>,
    critic_grad: Mlp<OBS, H, 1>,
}

impl<
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
    const N: usize,
    const MB: usize,
    const T: usize,
> WorkspaceStorage<OBS, H, ACT, M, N, MB, T>
{
    /// Zeroed storage.
    pub fn new() -> Self {
        Self {
            order: [0; N],
            inputs: [[[0.0; TILE]; OBS]; T],
            actor_tiles: core::array::from_fn(|_| MlpCache::new()),
            terms: [SampleTerms::default(); MB],
            sample_grads: [SampleGrad::default(); MB],
            critic_tile: MlpCache::new(),
            policy_grad: GaussianPolicy::zeroed_like(),
            critic_grad: Mlp::zeroed(),
        }
    }

    /// The workspace over this storage, without trust-region memory.
    pub fn workspace(&mut self) -> Workspace<'_, OBS, H, ACT, M> {
        Workspace {
            order: &mut self.order,
            inputs: &mut self.inputs,
            actor_tiles: &mut self.actor_tiles,
            terms: &mut self.terms,
            sample_grads: &mut self.sample_grads,
            critic_tile: &mut self.critic_tile,
            policy_grad: &mut self.policy_grad,
            critic_grad: &mut self.critic_grad,
            trust_region: TrustRegionWork::default(),
            second: SecondLane::default(),
        }
    }
}

impl<
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
    const N: usize,
    const MB: usize,
    const T: usize,
> Default for WorkspaceStorage<OBS, H, ACT, M, N, MB, T>
{
    fn default() -> Self {
        Self::new()
    }
}

/// Tiles of policy activations a minibatch needs.
pub const fn tiles_for(minibatch: usize) -> usize {
    minibatch.div_ceil(TILE)
}

pub(super) fn check_workspace<
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    n: usize,
    minibatch: usize,
    trust_region: Option<&TrustRegionConfig>,
    work: &Workspace<'_, OBS, H, ACT, M>,
) -> Result<(), UpdateError> {
    if n == 0 {
        return Err(UpdateError::Empty);
    }
    if minibatch == 0 {
        return Err(UpdateError::ZeroMinibatch);
    }
    let mb = minibatch.min(n);
    let need = |field, needed, given| {
        if given < needed {
            Err(UpdateError::Workspace {
                field,
                needed,
                given,
            })
        } else {
            Ok(())
        }
    };
    need("order", n, work.order.len())?;
    need("inputs", tiles_for(mb), work.inputs.len())?;
    need("actor_tiles", tiles_for(mb), work.actor_tiles.len())?;
    need("terms", mb, work.terms.len())?;
    need("sample_grads", mb, work.sample_grads.len())?;
    if let Some(config) = trust_region {
        let tr = &work.trust_region;
        let fisher_tiles = tiles_for(config.fisher_samples(n));
        need("trust_region.terms", n, tr.terms.len())?;
        need("trust_region.sample_grads", n, tr.sample_grads.len())?;
        need(
            "trust_region.fisher_inputs",
            fisher_tiles,
            tr.fisher_inputs.len(),
        )?;
        need(
            "trust_region.fisher_caches",
            fisher_tiles,
            tr.fisher_caches.len(),
        )?;
        need("trust_region.vectors", 1, usize::from(tr.vectors.is_some()))?;
    }
    Ok(())
}

/// Copies the observations of the samples `order` (at most [`TILE`]) into a feature-major input
/// tile, zero-padded: what [`policy_gradient`](crate::update::policy_gradient) and
/// [`critic_gradient`](crate::update::critic_gradient) expect in their inputs.
pub fn gather<const OBS: usize, const ACT: usize, const M: usize>(
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    x: &mut [[f32; TILE]; OBS],
) {
    gather_with(&PORTABLE, samples, order, x);
}

/// [`gather`], the observations turned feature-major by `kernels`
/// ([`Kernels::tile_from_samples`]: pure data movement, the same values on every copy).
pub fn gather_with<K: Kernels, const OBS: usize, const ACT: usize, const M: usize>(
    kernels: &K,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    x: &mut [[f32; TILE]; OBS],
) {
    let zero = [0.0f32; OBS];
    let rows: [&[f32; OBS]; TILE] = core::array::from_fn(|t| {
        order
            .get(t)
            .map_or(&zero, |&idx| &samples[idx as usize].obs)
    });
    kernels.tile_from_samples(&rows, x);
}

/// `Vec`-backed storage for a [`Workspace`] whose sizes are known only at run time (a host's
/// `steps_per_epoch` and minibatch come from its config), with its [`SecondLane`].
#[cfg(feature = "alloc")]
pub struct WorkspaceBuf<const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    order: alloc::vec::Vec<u32>,
    inputs: alloc::vec::Vec<Tile<OBS>>,
    actor_tiles: alloc::vec::Vec<MlpCache<H, ACT>>,
    terms: alloc::vec::Vec<SampleTerms<M>>,
    sample_grads: alloc::vec::Vec<SampleGrad>,
    critic_tile: alloc::boxed::Box<MlpCache<H, 1>>,
    policy_grad: alloc::boxed::Box<GaussianPolicy<OBS, H, ACT>>,
    critic_grad: alloc::boxed::Box<Mlp<OBS, H, 1>>,
    trust_region: TrustRegionBuf<OBS, H, ACT, M>,
    second: SecondLaneBuf<OBS, H>,
}

/// The `Vec`-backed [`SecondLane`] of a [`WorkspaceBuf`].
#[cfg(feature = "alloc")]
struct SecondLaneBuf<const OBS: usize, const H: usize> {
    order: alloc::vec::Vec<u32>,
    inputs: alloc::vec::Vec<Tile<OBS>>,
    critic_tile: alloc::boxed::Box<MlpCache<H, 1>>,
    critic_grad: alloc::boxed::Box<Mlp<OBS, H, 1>>,
}

/// The `Vec`-backed [`TrustRegionWork`] of a [`WorkspaceBuf`] (empty for proximal objectives).
#[cfg(feature = "alloc")]
struct TrustRegionBuf<const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    terms: alloc::vec::Vec<SampleTerms<M>>,
    sample_grads: alloc::vec::Vec<SampleGrad>,
    fisher_inputs: alloc::vec::Vec<Tile<OBS>>,
    fisher_caches: alloc::vec::Vec<MlpCache<H, ACT>>,
    vectors: Option<alloc::boxed::Box<TrustRegionVectors<OBS, H, ACT>>>,
}

#[cfg(feature = "alloc")]
impl<const OBS: usize, const H: usize, const ACT: usize, const M: usize>
    WorkspaceBuf<OBS, H, ACT, M>
{
    /// Storage for updates on `samples` samples with minibatches of at most `minibatch`.
    pub fn new(samples: usize, minibatch: usize) -> Self {
        use alloc::{boxed::Box, vec};
        let mb = minibatch.min(samples).max(1);
        let tiles = tiles_for(mb);
        Self {
            order: vec![0; samples],
            inputs: vec![[[0.0; TILE]; OBS]; tiles],
            actor_tiles: vec![MlpCache::new(); tiles],
            terms: vec![SampleTerms::default(); mb],
            sample_grads: vec![SampleGrad::default(); mb],
            critic_tile: Box::new(MlpCache::new()),
            policy_grad: Box::new(GaussianPolicy::zeroed_like()),
            critic_grad: Box::new(Mlp::zeroed()),
            trust_region: TrustRegionBuf {
                terms: vec![],
                sample_grads: vec![],
                fisher_inputs: vec![],
                fisher_caches: vec![],
                vectors: None,
            },
            second: SecondLaneBuf {
                order: vec![0; samples],
                inputs: vec![[[0.0; TILE]; OBS]; tiles],
                critic_tile: Box::new(MlpCache::new()),
                critic_grad: Box::new(Mlp::zeroed()),
            },
        }
    }

    /// Storage for updates of `objective` on `samples` samples with minibatches of at most
    /// `minibatch`: [`WorkspaceBuf::new`], plus the trust-region memory when the objective is a
    /// trust-region method.
    pub fn for_objective(
        samples: usize,
        minibatch: usize,
        objective: &dyn crate::objective::Objective<M>,
    ) -> Self {
        use alloc::{boxed::Box, vec};
        let mut buf = Self::new(samples, minibatch);
        if let Some(tr) = objective.trust_region() {
            let tiles = tiles_for(tr.trust_region_config().fisher_samples(samples));
            buf.trust_region = TrustRegionBuf {
                terms: vec![SampleTerms::default(); samples],
                sample_grads: vec![SampleGrad::default(); samples],
                fisher_inputs: vec![[[0.0; TILE]; OBS]; tiles],
                fisher_caches: vec![MlpCache::new(); tiles],
                vectors: Some(Box::new(TrustRegionVectors::new())),
            };
        }
        buf
    }

    /// The workspace over this storage.
    pub fn workspace(&mut self) -> Workspace<'_, OBS, H, ACT, M> {
        let tr = &mut self.trust_region;
        Workspace {
            order: &mut self.order,
            inputs: &mut self.inputs,
            actor_tiles: &mut self.actor_tiles,
            terms: &mut self.terms,
            sample_grads: &mut self.sample_grads,
            critic_tile: &mut self.critic_tile,
            policy_grad: &mut self.policy_grad,
            critic_grad: &mut self.critic_grad,
            trust_region: TrustRegionWork {
                terms: &mut tr.terms,
                sample_grads: &mut tr.sample_grads,
                fisher_inputs: &mut tr.fisher_inputs,
                fisher_caches: &mut tr.fisher_caches,
                vectors: tr.vectors.as_deref_mut(),
            },
            second: SecondLane {
                order: &mut self.second.order,
                inputs: &mut self.second.inputs,
                critic_tile: Some(&mut self.second.critic_tile),
                critic_grad: Some(&mut self.second.critic_grad),
            },
        }
    }
}
