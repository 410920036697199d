//! The PPO-family update, written once: epochs × shuffled minibatches; in each minibatch one
//! step of the reward critic, of every cost critic and of the policy; the KL early stop after each
//! epoch. The algorithm only enters through [`Objective`].
//!
//! Memory is the caller's: a [`Workspace`] of slices sized for the rollout and the minibatch, so
//! the same code runs with `Vec`s on the host and `static` arrays on a device.

use crate::agent::Agent;
use crate::math;
use crate::nn::{Mlp, MlpCache, Parameters, TILE, Tile, clip_grad_norm};
use crate::objective::{
    CostEstimate, Multipliers, Objective, PolicyLoss, SampleTerms, clipped_max, ratio,
};
use crate::policy::{GaussianPolicy, kl, log_prob, log_prob_grad};
use crate::rng::Rng;
use crate::rollout::Sample;

/// Hyper-parameters of the update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateConfig {
    /// Passes over the rollout.
    pub epochs: u32,
    /// Samples per minibatch (the last minibatch of an epoch may be smaller).
    pub minibatch: usize,
    /// PPO clip ε.
    pub clip: f32,
    /// Stop after an epoch whose mean `KL(π_old ‖ π_θ)` exceeds this; `None` never stops.
    pub target_kl: Option<f32>,
    /// Global gradient-norm clip of every network.
    pub max_grad_norm: f32,
    /// L2 coefficient on critic weights (OmniSafe's `critic_norm_coef`).
    pub critic_l2: f32,
    /// Entropy bonus coefficient.
    pub entropy_coef: f32,
    /// Lower bound of the policy's log-std (a floor keeps exploration alive).
    pub log_std_min: f32,
    /// Upper bound of the policy's log-std.
    pub log_std_max: f32,
}

impl Default for UpdateConfig {
    /// PPO defaults: 10 epochs (OmniSafe's PPOLag uses 40 update iterations; the host trainer
    /// sets that), minibatch 64, ε = 0.2, target KL 0.02, gradient-norm clip 40, critic L2 0.001.
    fn default() -> Self {
        Self {
            epochs: 10,
            minibatch: 64,
            clip: 0.2,
            target_kl: Some(0.02),
            max_grad_norm: 40.0,
            critic_l2: 0.001,
            entropy_coef: 0.0,
            log_std_min: -20.0,
            log_std_max: 2.0,
        }
    }
}

/// Why an update could not run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpdateError {
    /// No samples.
    Empty,
    /// The minibatch size is zero.
    ZeroMinibatch,
    /// A hyper-parameter or cost estimate is out of its domain (named as the field).
    Config {
        /// The offending field.
        field: &'static str,
    },
    /// A workspace slice is too short: its name, the length needed and the length given.
    Workspace {
        /// Which slice.
        field: &'static str,
        /// Length needed.
        needed: usize,
        /// Length given.
        given: usize,
    },
}

impl core::fmt::Display for UpdateError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Empty => f.write_str("no samples to update on"),
            Self::ZeroMinibatch => f.write_str("minibatch size must be positive"),
            Self::Config { field } => write!(f, "`{field}` is out of range"),
            Self::Workspace {
                field,
                needed,
                given,
            } => {
                write!(f, "workspace `{field}` holds {given}, needs {needed}")
            }
        }
    }
}

impl core::error::Error for UpdateError {}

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
    /// Per-sample `∂loss/∂ln π`; at least `minibatch`.
    pub dlog_prob: &'a mut [f32],
    /// Critic activations of one tile.
    pub critic_tile: &'a mut MlpCache<H, 1>,
    /// Policy gradient.
    pub policy_grad: &'a mut GaussianPolicy<OBS, H, ACT>,
    /// Critic gradient.
    pub critic_grad: &'a mut Mlp<OBS, H, 1>,
}

/// Fixed-size storage for a [`Workspace`], for targets without an allocator: `N` samples, a
/// minibatch of at most `MB`, and `T ≥ tiles_for(MB)` tiles (stable Rust cannot compute `T`
/// from `MB` in a type; [`update`] reports a `T` that is too small as [`UpdateError::Workspace`]).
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
    dlog_prob: [f32; MB],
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
            terms: [SampleTerms {
                log_ratio: 0.0,
                reward_advantage: 0.0,
                cost_advantage: [0.0; M],
            }; MB],
            dlog_prob: [0.0; MB],
            critic_tile: MlpCache::new(),
            policy_grad: GaussianPolicy::zeroed_like(),
            critic_grad: Mlp::zeroed(),
        }
    }

    /// The workspace over this storage.
    pub fn workspace(&mut self) -> Workspace<'_, OBS, H, ACT, M> {
        Workspace {
            order: &mut self.order,
            inputs: &mut self.inputs,
            actor_tiles: &mut self.actor_tiles,
            terms: &mut self.terms,
            dlog_prob: &mut self.dlog_prob,
            critic_tile: &mut self.critic_tile,
            policy_grad: &mut self.policy_grad,
            critic_grad: &mut self.critic_grad,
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

/// What one update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateStats<const M: usize> {
    /// Epochs run (fewer than configured after a KL early stop).
    pub epochs: u32,
    /// Mean policy loss over the minibatch steps.
    pub policy_loss: f32,
    /// Mean reward surrogate `L_R` over the minibatch steps.
    pub reward_surrogate: f32,
    /// Cost surrogates `L_ci` over the whole rollout at the final policy.
    pub cost_surrogate: [f32; M],
    /// Mean reward-critic loss (MSE, without the L2 term).
    pub reward_critic_loss: f32,
    /// Mean cost-critic losses.
    pub cost_critic_loss: [f32; M],
    /// `KL(π_old ‖ π_θ)` over the rollout at the final policy.
    pub kl: f32,
    /// Mean fraction of clipped ratios.
    pub clip_fraction: f32,
    /// Policy entropy at the end.
    pub entropy: f32,
    /// Minibatch steps skipped because a gradient was not finite.
    pub skipped_steps: u32,
    /// The objective's multipliers after its rules ran.
    pub multipliers: Multipliers<M>,
}

/// Runs two independent closures, possibly at the same time. Within a minibatch the critics'
/// steps and the policy's step touch disjoint parameters and read the same samples, so running
/// them on two threads changes no bit; a host passes `rayon::join`, a device [`Sequential`].
pub trait Join {
    /// Runs `a` and `b` and returns both results.
    fn join<A: Send, B: Send>(
        &self,
        a: impl FnOnce() -> A + Send,
        b: impl FnOnce() -> B + Send,
    ) -> (A, B);
}

/// [`Join`] on one thread: `a`, then `b`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sequential;

impl Join for Sequential {
    fn join<A: Send, B: Send>(
        &self,
        a: impl FnOnce() -> A + Send,
        b: impl FnOnce() -> B + Send,
    ) -> (A, B) {
        (a(), b())
    }
}

/// One full update of `agent` on `samples` (advantages already computed and normalised), on one
/// thread. See [`update_with`].
pub fn update<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    agent: &mut Agent<OBS, H, ACT, M>,
    objective: &mut dyn Objective<M>,
    samples: &[Sample<OBS, ACT, M>],
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    rng: &mut Rng,
    work: &mut Workspace<'_, OBS, H, ACT, M>,
) -> Result<UpdateStats<M>, UpdateError> {
    update_with(
        &Sequential,
        agent,
        objective,
        samples,
        costs,
        config,
        rng,
        work,
    )
}

/// One full update, with each minibatch's critic steps and policy step given to `join`. The
/// result does not depend on how `join` schedules them.
#[allow(clippy::too_many_arguments)]
pub fn update_with<J: Join, const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    join: &J,
    agent: &mut Agent<OBS, H, ACT, M>,
    objective: &mut dyn Objective<M>,
    samples: &[Sample<OBS, ACT, M>],
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    rng: &mut Rng,
    work: &mut Workspace<'_, OBS, H, ACT, M>,
) -> Result<UpdateStats<M>, UpdateError> {
    let n = samples.len();
    check_config(config, costs.horizon)?;
    check_workspace(n, config.minibatch, work)?;
    for (i, slot) in work.order[..n].iter_mut().enumerate() {
        *slot = i as u32;
    }
    objective.before_update(costs);
    let old_log_std = agent.policy.log_std;

    let mut sums = Sums::<M>::default();
    let mut epochs = 0;
    let mut last_pass = RolloutPass {
        kl: 0.0,
        cost_surrogate: [0.0; M],
    };
    for _ in 0..config.epochs {
        epochs += 1;
        rng.shuffle(&mut work.order[..n]);
        let mut start = 0;
        while start < n {
            let end = (start + config.minibatch).min(n);
            let batch = start..end;
            start = end;
            let Workspace {
                order,
                inputs,
                actor_tiles,
                terms,
                dlog_prob,
                critic_tile,
                policy_grad,
                critic_grad,
            } = &mut *work;
            let order = &order[batch];
            for (chunk, x) in order.chunks(TILE).zip(inputs.iter_mut()) {
                gather(samples, chunk, x);
            }
            let inputs = &**inputs;
            let Agent {
                policy,
                reward_critic,
                cost_critics,
                policy_opt,
                reward_opt,
                cost_opts,
            } = &mut *agent;
            let objective = &*objective;
            let critics = || {
                let mut out = CriticSteps {
                    reward: 0.0,
                    cost: [0.0; M],
                    skipped: 0,
                };
                let (loss, ok) = critic_step(
                    reward_critic,
                    reward_opt,
                    samples,
                    order,
                    inputs,
                    |s| s.reward_return,
                    config,
                    critic_tile,
                    critic_grad,
                );
                out.reward = loss;
                out.skipped += u32::from(!ok);
                for i in 0..M {
                    let (loss, ok) = critic_step(
                        &mut cost_critics[i],
                        &mut cost_opts[i],
                        samples,
                        order,
                        inputs,
                        |s| s.cost_return[i],
                        config,
                        critic_tile,
                        critic_grad,
                    );
                    out.cost[i] = loss;
                    out.skipped += u32::from(!ok);
                }
                out
            };
            let actor = || {
                let mut parts = PolicyParts {
                    inputs,
                    actor_tiles,
                    terms,
                    dlog_prob,
                    policy_grad,
                };
                let loss = policy_gradient_parts(
                    policy, objective, samples, order, costs, config, &mut parts,
                );
                let ok = finite_step(policy, policy_opt, parts.policy_grad, config.max_grad_norm);
                for ls in policy.log_std.iter_mut() {
                    *ls = math::min(math::max(*ls, config.log_std_min), config.log_std_max);
                }
                (loss, ok)
            };
            let (critic, (loss, ok)) = join.join(critics, actor);
            sums.reward_critic += critic.reward;
            for i in 0..M {
                sums.cost_critic[i] += critic.cost[i];
            }
            sums.skipped += critic.skipped + u32::from(!ok);
            sums.policy += loss.loss;
            sums.reward_surrogate += loss.reward_surrogate;
            sums.clip_fraction += loss.clip_fraction;
            sums.steps += 1;
        }
        if let Some(target) = config.target_kl {
            last_pass = rollout_pass(&agent.policy, &old_log_std, samples, config.clip, work);
            if last_pass.kl > target {
                break;
            }
        }
    }
    if config.target_kl.is_none() || epochs == 0 {
        last_pass = rollout_pass(&agent.policy, &old_log_std, samples, config.clip, work);
    }
    objective.after_update(costs, &last_pass.cost_surrogate);

    let steps = sums.steps.max(1) as f32;
    Ok(UpdateStats {
        epochs,
        policy_loss: sums.policy / steps,
        reward_surrogate: sums.reward_surrogate / steps,
        cost_surrogate: last_pass.cost_surrogate,
        reward_critic_loss: sums.reward_critic / steps,
        cost_critic_loss: sums.cost_critic.map(|c| c / steps),
        kl: last_pass.kl,
        clip_fraction: sums.clip_fraction / steps,
        entropy: agent.policy.entropy(),
        skipped_steps: sums.skipped,
        multipliers: objective.multipliers(),
    })
}

struct Sums<const M: usize> {
    policy: f32,
    reward_surrogate: f32,
    clip_fraction: f32,
    reward_critic: f32,
    cost_critic: [f32; M],
    steps: u32,
    skipped: u32,
}

impl<const M: usize> Default for Sums<M> {
    fn default() -> Self {
        Self {
            policy: 0.0,
            reward_surrogate: 0.0,
            clip_fraction: 0.0,
            reward_critic: 0.0,
            cost_critic: [0.0; M],
            steps: 0,
            skipped: 0,
        }
    }
}

fn check_config(config: &UpdateConfig, horizon: f32) -> Result<(), UpdateError> {
    let positive = |v: f32| v.is_finite() && v > 0.0;
    let checks = [
        ("clip", positive(config.clip)),
        ("target_kl", config.target_kl.is_none_or(positive)),
        ("max_grad_norm", positive(config.max_grad_norm)),
        (
            "critic_l2",
            config.critic_l2.is_finite() && config.critic_l2 >= 0.0,
        ),
        ("entropy_coef", config.entropy_coef.is_finite()),
        (
            "log_std_min",
            config.log_std_min.is_finite() && config.log_std_min <= config.log_std_max,
        ),
        ("log_std_max", config.log_std_max.is_finite()),
        ("horizon", positive(horizon)),
    ];
    match checks.iter().find(|(_, ok)| !ok) {
        Some(&(field, _)) => Err(UpdateError::Config { field }),
        None => Ok(()),
    }
}

fn check_workspace<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    n: usize,
    minibatch: usize,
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
    need("dlog_prob", mb, work.dlog_prob.len())
}

/// Copies the observations of the samples `order` (at most [`TILE`]) into a feature-major input
/// tile, zero-padded: what [`policy_gradient`] and [`critic_gradient`] expect in their inputs.
pub fn gather<const OBS: usize, const ACT: usize, const M: usize>(
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    x: &mut [[f32; TILE]; OBS],
) {
    let n = order.len().min(TILE);
    for (t, &idx) in order[..n].iter().enumerate() {
        let obs = &samples[idx as usize].obs;
        for k in 0..OBS {
            x[k][t] = obs[k];
        }
    }
    for row in x.iter_mut() {
        row[n..].fill(0.0);
    }
}

/// One Adam step of a critic on the MSE to `target`, plus `critic_l2·‖θ‖²`.
/// Returns the MSE and whether the step was taken (false: non-finite gradient, skipped).
#[allow(clippy::too_many_arguments)]
fn critic_step<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    critic: &mut Mlp<OBS, H, 1>,
    opt: &mut crate::nn::Adam<Mlp<OBS, H, 1>>,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    inputs: &[Tile<OBS>],
    target: impl Fn(&Sample<OBS, ACT, M>) -> f32,
    config: &UpdateConfig,
    tile: &mut MlpCache<H, 1>,
    grad: &mut Mlp<OBS, H, 1>,
) -> (f32, bool) {
    let loss = critic_gradient(
        critic,
        samples,
        order,
        inputs,
        target,
        config.critic_l2,
        tile,
        grad,
    );
    let ok = finite_step(critic, opt, grad, config.max_grad_norm);
    (loss, ok)
}

/// Gradient of `mean_t (V(s_t) − target_t)² + l2·‖θ‖²` over `order` (whose observations
/// `inputs` holds, gathered tile by tile), written into `grad`; returns the MSE.
#[allow(clippy::too_many_arguments)]
pub fn critic_gradient<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    critic: &Mlp<OBS, H, 1>,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    inputs: &[Tile<OBS>],
    target: impl Fn(&Sample<OBS, ACT, M>) -> f32,
    l2: f32,
    tile: &mut MlpCache<H, 1>,
    grad: &mut Mlp<OBS, H, 1>,
) -> f32 {
    let n = order.len() as f32;
    grad.set_zero();
    let mut loss = 0.0;
    for (chunk, x) in order.chunks(TILE).zip(inputs.iter()) {
        critic.forward_tile(x, tile);
        let mut dy = [[0.0; TILE]; 1];
        for (t, &idx) in chunk.iter().enumerate() {
            let err = tile.y[0][t] - target(&samples[idx as usize]);
            loss += err * err;
            dy[0][t] = 2.0 * err / n;
        }
        critic.backward_tile(x, tile, &dy, chunk.len(), grad, None);
    }
    if l2 > 0.0 {
        let c = 2.0 * l2;
        Mlp::zip2(grad, critic, &mut |g, p| {
            for (gi, &pi) in g.iter_mut().zip(p.iter()) {
                *gi += c * pi;
            }
        });
    }
    loss / n
}

/// Clips and applies a gradient unless it is not finite.
fn finite_step<P: Parameters>(
    params: &mut P,
    opt: &mut crate::nn::Adam<P>,
    grad: &mut P,
    max_norm: f32,
) -> bool {
    let norm = clip_grad_norm(grad, max_norm);
    if !norm.is_finite() {
        return false;
    }
    opt.step(params, grad);
    true
}

struct CriticSteps<const M: usize> {
    reward: f32,
    cost: [f32; M],
    skipped: u32,
}

/// The workspace slices the policy step uses.
struct PolicyParts<'w, const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    inputs: &'w [Tile<OBS>],
    actor_tiles: &'w mut [MlpCache<H, ACT>],
    terms: &'w mut [SampleTerms<M>],
    dlog_prob: &'w mut [f32],
    policy_grad: &'w mut GaussianPolicy<OBS, H, ACT>,
}

/// The policy loss of the minibatch `work.order[batch]` (observations already gathered into
/// `work.inputs` by [`gather`], tile by tile) and its gradient, written into `work.policy_grad`.
/// Panics if `batch` lies outside `work.order` or needs more tiles than the workspace holds
/// (misuse of the API, not bad data: [`update`] checks both). The returned loss is the
/// objective's minus `entropy_coef · H(π)`: the objective gives `∂loss/∂ln π` per sample, and the chain rule runs
/// through the Gaussian log-density into the log-std and, tile by tile, through the mean network.
pub fn policy_gradient<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    objective: &dyn Objective<M>,
    samples: &[Sample<OBS, ACT, M>],
    batch: core::ops::Range<usize>,
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    work: &mut Workspace<'_, OBS, H, ACT, M>,
) -> PolicyLoss<M> {
    let Workspace {
        order,
        inputs,
        actor_tiles,
        terms,
        dlog_prob,
        policy_grad,
        ..
    } = work;
    let mut parts = PolicyParts {
        inputs,
        actor_tiles,
        terms,
        dlog_prob,
        policy_grad,
    };
    policy_gradient_parts(
        policy,
        objective,
        samples,
        &order[batch],
        costs,
        config,
        &mut parts,
    )
}

fn policy_gradient_parts<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    objective: &dyn Objective<M>,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    parts: &mut PolicyParts<'_, OBS, H, ACT, M>,
) -> PolicyLoss<M> {
    let PolicyParts {
        inputs,
        actor_tiles,
        terms,
        dlog_prob,
        policy_grad,
    } = parts;
    let n = order.len();
    // Forward every tile first: the APPO penalty needs the minibatch means before any gradient.
    for (j, chunk) in order.chunks(TILE).enumerate() {
        let cache = &mut actor_tiles[j];
        policy.mean.forward_tile(&inputs[j], cache);
        for (t, &idx) in chunk.iter().enumerate() {
            let s = &samples[idx as usize];
            let mean: [f32; ACT] = core::array::from_fn(|a| cache.y[a][t]);
            let lp = log_prob(&mean, &policy.log_std, &s.action);
            terms[j * TILE + t] = SampleTerms {
                log_ratio: lp - s.log_prob,
                reward_advantage: s.reward_advantage,
                cost_advantage: s.cost_advantage,
            };
        }
    }
    let mut loss = objective.policy_loss(costs, &terms[..n], config.clip, &mut dlog_prob[..n]);
    loss.loss -= config.entropy_coef * policy.entropy();

    let grad = &mut **policy_grad;
    grad.set_zero();
    for (j, chunk) in order.chunks(TILE).enumerate() {
        let cache = &actor_tiles[j];
        let mut dy = [[0.0; TILE]; ACT];
        for (t, &idx) in chunk.iter().enumerate() {
            let s = &samples[idx as usize];
            let mean: [f32; ACT] = core::array::from_fn(|a| cache.y[a][t]);
            let (d_mean, d_log_std) = log_prob_grad(&mean, &policy.log_std, &s.action);
            let d = dlog_prob[j * TILE + t];
            for a in 0..ACT {
                dy[a][t] = d * d_mean[a];
                grad.log_std[a] += d * d_log_std[a];
            }
        }
        policy
            .mean
            .backward_tile(&inputs[j], cache, &dy, chunk.len(), &mut grad.mean, None);
    }
    // Entropy bonus: −c·H(π), ∂H/∂log_std_j = 1.
    for g in grad.log_std.iter_mut() {
        *g -= config.entropy_coef;
    }
    loss
}

struct RolloutPass<const M: usize> {
    kl: f32,
    cost_surrogate: [f32; M],
}

/// Mean `KL(π_old ‖ π_θ)` and the cost surrogates over the whole rollout, in sample order.
fn rollout_pass<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    old_log_std: &[f32; ACT],
    samples: &[Sample<OBS, ACT, M>],
    clip: f32,
    work: &mut Workspace<'_, OBS, H, ACT, M>,
) -> RolloutPass<M> {
    let cache = &mut work.actor_tiles[0];
    let x = &mut work.inputs[0];
    let mut kl_sum = 0.0f64;
    let mut cost_sum = [0.0f64; M];
    let mut index = [0u32; TILE];
    let mut start = 0;
    while start < samples.len() {
        let end = (start + TILE).min(samples.len());
        for (t, slot) in index.iter_mut().enumerate().take(end - start) {
            *slot = (start + t) as u32;
        }
        gather(samples, &index[..end - start], x);
        policy.mean.forward_tile(x, cache);
        for (t, s) in samples[start..end].iter().enumerate() {
            let mean: [f32; ACT] = core::array::from_fn(|a| cache.y[a][t]);
            kl_sum += kl(&s.mean, old_log_std, &mean, &policy.log_std) as f64;
            let r = ratio(log_prob(&mean, &policy.log_std, &s.action) - s.log_prob);
            for i in 0..M {
                cost_sum[i] += clipped_max(r, s.cost_advantage[i], clip).0 as f64;
            }
        }
        start = end;
    }
    let n = samples.len() as f64;
    RolloutPass {
        kl: (kl_sum / n) as f32,
        cost_surrogate: cost_sum.map(|c| (c / n) as f32),
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::vec;
    use std::vec::Vec;

    use super::*;
    use crate::agent::AgentConfig;
    use crate::objective::{Appo, AppoConfig, Lagrangian, LagrangianConfig, PolicyLoss, Ppo};

    const OBS: usize = 3;
    const H: usize = 5;
    const ACT: usize = 2;
    const N: usize = 20;

    struct Fixture {
        agent: Agent<OBS, H, ACT, 1>,
        samples: Vec<Sample<OBS, ACT, 1>>,
        memory: WorkspaceStorage<OBS, H, ACT, 1, N, N, { tiles_for(N) }>,
    }

    impl Fixture {
        fn new() -> Self {
            let agent = Agent::new(
                &AgentConfig {
                    policy_output_gain: 1.0,
                    ..Default::default()
                },
                4,
            );
            let mut rng = Rng::new(8);
            let mut samples = vec![Sample::ZERO; N];
            // Behaviour policy = a perturbed copy, so ratios spread in and out of the clip range.
            let mut behaviour = agent.policy.clone();
            behaviour.visit_mut(&mut |s| s.iter_mut().for_each(|v| *v += 0.3 * rng.normal()));
            for s in samples.iter_mut() {
                s.obs = core::array::from_fn(|_| rng.normal());
                let (a, mean, lp) = behaviour.sample(&s.obs, &mut rng);
                (s.action, s.mean, s.log_prob) = (a, mean, lp);
                s.reward_advantage = rng.normal();
                s.cost_advantage = [rng.normal()];
                s.reward_return = rng.normal();
                s.cost_return = [rng.normal()];
            }
            Self {
                agent,
                samples,
                memory: WorkspaceStorage::new(),
            }
        }

        /// Loss and flattened gradient of `objective` at `policy`.
        fn gradient(
            &mut self,
            policy: &GaussianPolicy<OBS, H, ACT>,
            objective: &dyn Objective<1>,
            costs: &CostEstimate<1>,
        ) -> (PolicyLoss<1>, Vec<f32>) {
            let mut work = self.memory.workspace();
            for (i, slot) in work.order.iter_mut().enumerate() {
                *slot = i as u32;
            }
            for (chunk, x) in work.order.chunks(TILE).zip(work.inputs.iter_mut()) {
                gather(&self.samples, chunk, x);
            }
            let config = UpdateConfig::default();
            let loss = policy_gradient(
                policy,
                objective,
                &self.samples,
                0..N,
                costs,
                &config,
                &mut work,
            );
            let mut flat = Vec::new();
            work.policy_grad.visit(&mut |s| flat.extend_from_slice(s));
            (loss, flat)
        }
    }

    /// The minibatch mean of the cost surrogate alone, as an objective: its gradient is ∇L_c.
    struct CostSurrogate;

    impl Objective<1> for CostSurrogate {
        fn name(&self) -> &'static str {
            "cost-surrogate"
        }
        fn policy_loss(
            &self,
            costs: &CostEstimate<1>,
            samples: &[SampleTerms<1>],
            clip: f32,
            d: &mut [f32],
        ) -> PolicyLoss<1> {
            let _ = costs;
            let n = samples.len() as f32;
            let mut out = PolicyLoss::default();
            for (s, d) in samples.iter().zip(d.iter_mut()) {
                let r = ratio(s.log_ratio);
                let (v, dv) = clipped_max(r, s.cost_advantage[0], clip);
                out.loss += v / n;
                *d = dv * r / n;
            }
            out
        }
        fn multipliers(&self) -> Multipliers<1> {
            Multipliers::new(0.0, 0.0)
        }
        fn set_multipliers(&mut self, _: Multipliers<1>) {}
    }

    /// Eq. (10) through the whole network: ∇L_APPO = −∇L_R + (λ + σφ)₊ ∇L_c, with the
    /// penalty active and inactive.
    #[test]
    fn appo_parameter_gradient_is_reward_gradient_plus_weighted_cost_gradient() {
        let mut f = Fixture::new();
        let policy = f.agent.policy.clone();
        for (episode_cost, lambda, sigma) in [
            (40.0f32, 0.5f32, 2.0f32),
            (0.0, 0.0, 2.0),
            (24.0, 3.0, 10.0),
        ] {
            let costs = CostEstimate {
                episode_cost: [episode_cost],
                limit: [25.0],
                horizon: 10.0,
            };
            let mut appo = Appo::<1>::new(AppoConfig {
                sigma_init: sigma,
                sigma_max: 10.0,
                ..Default::default()
            })
            .unwrap();
            let mut m = appo.multipliers();
            m.lambda = [lambda];
            appo.set_multipliers(m);
            let (loss, g_appo) = f.gradient(&policy, &appo, &costs);
            let (_, g_reward) = f.gradient(&policy, &Ppo, &costs);
            let (_, g_cost) = f.gradient(&policy, &CostSurrogate, &costs);
            let phi = costs.constraint(&loss.cost_surrogate)[0];
            let weight = (lambda + sigma * phi).max(0.0);
            for i in 0..g_appo.len() {
                let want = g_reward[i] + weight * g_cost[i];
                assert!(
                    (g_appo[i] - want).abs() < 1e-5 * (1.0 + want.abs()),
                    "param {i}: {} vs {want}",
                    g_appo[i]
                );
            }
        }
    }

    /// Central differences of each objective's minibatch loss with respect to every policy
    /// parameter (weights, biases, log-std), through the Gaussian and the MLP.
    #[test]
    fn policy_gradients_match_central_differences() {
        let mut f = Fixture::new();
        let policy = f.agent.policy.clone();
        let costs = CostEstimate {
            episode_cost: [30.0],
            limit: [25.0],
            horizon: 10.0,
        };
        let mut pdo = Lagrangian::<1>::new(LagrangianConfig::default());
        let mut m = pdo.multipliers();
        m.lambda = [0.7];
        pdo.set_multipliers(m);
        let appo = Appo::<1>::new(AppoConfig {
            sigma_init: 0.3,
            sigma_max: 1.0,
            lambda_init: 0.2,
            ..Default::default()
        })
        .unwrap();
        let objectives: [&dyn Objective<1>; 3] = [&appo, &pdo, &Ppo];
        for objective in objectives {
            let (_, analytic) = f.gradient(&policy, objective, &costs);
            let count = analytic.len();
            for p in 0..count {
                let h = 1e-3f32;
                let mut shifted = |delta: f32| {
                    let mut q = policy.clone();
                    let mut idx = 0;
                    q.visit_mut(&mut |s| {
                        for v in s.iter_mut() {
                            if idx == p {
                                *v += delta;
                            }
                            idx += 1;
                        }
                    });
                    f.gradient(&q, objective, &costs).0.loss as f64
                };
                let numeric = (shifted(h) - shifted(-h)) / (2.0 * h as f64);
                let err = (numeric - analytic[p] as f64).abs();
                assert!(
                    err < 3e-3 * (1.0 + numeric.abs()),
                    "{} param {p}: {} vs {numeric}",
                    objective.name(),
                    analytic[p]
                );
            }
        }
    }

    #[test]
    fn static_storage_gives_the_same_update_as_slices() {
        let costs = CostEstimate {
            episode_cost: [30.0],
            limit: [25.0],
            horizon: 10.0,
        };
        let config = UpdateConfig {
            minibatch: 8,
            ..Default::default()
        };
        let mut f = Fixture::new();
        let mut g = Fixture::new();
        let mut storage = WorkspaceStorage::<OBS, H, ACT, 1, N, 8, 1>::new();
        let mut appo = Appo::<1>::new(AppoConfig::default()).unwrap();
        let a = update(
            &mut f.agent,
            &mut appo,
            &f.samples,
            &costs,
            &config,
            &mut Rng::new(1),
            &mut storage.workspace(),
        );
        let mut appo = Appo::<1>::new(AppoConfig::default()).unwrap();
        let (mut order, mut inputs) = (vec![0u32; N], vec![[[0.0; TILE]; OBS]; 1]);
        let (mut tiles, mut terms) = (vec![MlpCache::new(); 1], vec![SampleTerms::default(); 8]);
        let (mut dlog_prob, mut critic_tile) = (vec![0.0; 8], MlpCache::new());
        let (mut policy_grad, mut critic_grad) = (GaussianPolicy::zeroed_like(), Mlp::zeroed());
        let mut work = Workspace {
            order: &mut order,
            inputs: &mut inputs,
            actor_tiles: &mut tiles,
            terms: &mut terms,
            dlog_prob: &mut dlog_prob,
            critic_tile: &mut critic_tile,
            policy_grad: &mut policy_grad,
            critic_grad: &mut critic_grad,
        };
        let b = update(
            &mut g.agent,
            &mut appo,
            &g.samples,
            &costs,
            &config,
            &mut Rng::new(1),
            &mut work,
        );
        assert_eq!(a, b);
        assert_eq!(f.agent, g.agent);
    }

    #[test]
    fn update_runs_is_deterministic_and_reports_bad_workspace() {
        let run = || {
            let mut f = Fixture::new();
            let mut appo = Appo::<1>::new(AppoConfig::default()).unwrap();
            let costs = CostEstimate {
                episode_cost: [30.0],
                limit: [25.0],
                horizon: 10.0,
            };
            let config = UpdateConfig {
                minibatch: 8,
                ..Default::default()
            };
            let mut rng = Rng::new(1);
            let mut work = f.memory.workspace();
            let stats = update(
                &mut f.agent,
                &mut appo,
                &f.samples,
                &costs,
                &config,
                &mut rng,
                &mut work,
            )
            .unwrap();
            let short = update(
                &mut f.agent,
                &mut appo,
                &f.samples,
                &costs,
                &UpdateConfig {
                    minibatch: 0,
                    ..config
                },
                &mut rng,
                &mut work,
            );
            assert_eq!(short, Err(UpdateError::ZeroMinibatch));
            assert_eq!(
                update(
                    &mut f.agent,
                    &mut appo,
                    &[],
                    &costs,
                    &config,
                    &mut rng,
                    &mut work
                ),
                Err(UpdateError::Empty)
            );
            let mut few = [0u32; 3];
            work.order = &mut few;
            let err = update(
                &mut f.agent,
                &mut appo,
                &f.samples,
                &costs,
                &config,
                &mut rng,
                &mut work,
            );
            assert_eq!(
                err,
                Err(UpdateError::Workspace {
                    field: "order",
                    needed: N,
                    given: 3
                })
            );
            (f.agent, stats)
        };
        let (a, sa) = run();
        let (b, sb) = run();
        assert_eq!(a, b);
        assert_eq!(sa, sb);
        assert!(sa.epochs >= 1 && sa.kl.is_finite() && sa.multipliers.lambda[0] > 0.0);
    }
}
