//! The PPO-family update, written once: epochs × shuffled minibatches, in each minibatch one step
//! of the reward critic and of every cost critic; and the policy's step, which is one of two
//! kinds. **Proximal** (APPO, PDO, PPO, EPM): one Adam step on the objective's minibatch loss in
//! each minibatch, next to the critics', and the KL early stop after each epoch.
//! **Trust-region** (TRPO-Lagrangian, CPO, PCPO: objectives whose [`Objective::trust_region`] is
//! `Some`): one step per update on the whole batch (the private `trust_region` room: gradients
//! at `θ_old`, Fisher and conjugate gradient from [`crate::trust_region`], the method's plan,
//! the line search that reverts), taken while the critics run their epochs (they touch disjoint
//! parameters). The algorithm only enters through [`Objective`].
//!
//! Memory is the caller's: a [`Workspace`] of slices sized for the rollout and the minibatch, so
//! the same code runs with `Vec`s on the host and `static` arrays on a device.
//!
//! The rooms (private modules): `config` (hyper-parameters, validation, errors: [`UpdateConfig`],
//! [`UpdateError`]), `workspace` (memory: [`Workspace`]), `critic` (a critic's step,
//! [`critic_gradient`]), `policy` (the proximal step: the policy loss's gradient through the
//! Gaussian and the MLP, [`policy_gradient`]), `trust_region` (the trust-region step,
//! [`TrustRegionReport`]), `diagnostics` (whole-rollout measurements), `chains` (the proximal
//! epochs on two threads, whole epochs of two networks at a time, with this file's bits); this
//! file holds the loop.

mod chains;
mod config;
mod critic;
mod diagnostics;
mod policy;
mod trust_region;
mod workspace;

#[cfg(test)]
mod tests;

pub use config::{UpdateConfig, UpdateError};
pub use critic::critic_gradient;
pub use policy::policy_gradient;
pub use trust_region::TrustRegionReport;
#[cfg(feature = "alloc")]
pub use workspace::WorkspaceBuf;
pub use workspace::{
    SecondLane, TrustRegionStorage, TrustRegionVectors, TrustRegionWork, Workspace,
    WorkspaceStorage, gather, tiles_for,
};

use crate::agent::Agent;
use crate::nn::{Kernels, PORTABLE, TILE};
use crate::objective::{CostEstimate, Objective};
use crate::rng::Rng;
use crate::rollout::Sample;
use config::check_config;
use critic::Critics;
use policy::ProximalActor;
use workspace::{check_workspace, gather_with};

/// What one update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateStats<const M: usize> {
    /// Epochs run (fewer than configured after a KL early stop).
    pub epochs: u32,
    /// Mean policy loss over the minibatch steps.
    pub policy_loss: f32,
    /// Mean reward surrogate `L_R` over the minibatch steps.
    pub reward_surrogate: f32,
    /// Mean cost surrogates `L_ci` over the minibatch steps.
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
    /// What the trust-region step did (`None` for proximal objectives). Then `policy_loss`,
    /// `reward_surrogate` and `cost_surrogate` are the unclipped surrogates of the whole batch
    /// at the final policy, `kl` is the batch KL there, and `epochs` counts the critics' passes.
    pub trust_region: Option<TrustRegionReport>,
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

    /// How many closures it can run at once. With two or more (and a workspace with its
    /// [`SecondLane`]), a proximal update runs whole epochs of two networks at a time instead of
    /// the critics beside the policy in each minibatch (`chains.rs`): the same bits, in less
    /// time on two threads.
    fn threads(&self) -> usize {
        1
    }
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
/// thread, with the [`PORTABLE`] kernels (what a device runs). See [`update_with`].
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
        &PORTABLE,
        agent,
        objective,
        samples,
        costs,
        config,
        rng,
        work,
    )
}

/// One full update, with each minibatch's critic steps and proximal policy step (or the critic
/// epochs and the trust-region step) given to `join`, and the networks' tile kernels run by
/// `kernels`. The result does not depend on how `join` schedules them, nor on which compiled
/// copy of the kernels runs; it depends on their rounding ([`crate::nn::MulAdd`]). The
/// trust-region step runs the same copy with [`crate::nn::Separate`] rounding
/// ([`Kernels::separate_rounding`]), whatever the rounding of the rest: the bits of the
/// [`PORTABLE`] kernels it ran on before it had wide copies, so that the trust-region runs
/// under `results/` still reproduce.
#[allow(clippy::too_many_arguments)]
pub fn update_with<
    J: Join,
    K: Kernels,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    join: &J,
    kernels: &K,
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
    let trust_region = objective.trust_region().map(|t| *t.trust_region_config());
    check_workspace(n, config.minibatch, trust_region.as_ref(), work)?;
    for (i, slot) in work.order[..n].iter_mut().enumerate() {
        *slot = i as u32;
    }
    objective.before_update(costs);
    let old_log_std = agent.policy.log_std;

    let Workspace {
        order,
        inputs,
        actor_tiles,
        terms,
        sample_grads,
        critic_tile,
        policy_grad,
        critic_grad,
        trust_region: trust_region_work,
        second,
    } = &mut *work;
    let Agent {
        policy,
        reward_critic,
        cost_critics,
        policy_opt,
        reward_opt,
        cost_opts,
    } = &mut *agent;
    let mut critics = Critics {
        reward_critic,
        cost_critics,
        reward_opt,
        cost_opts,
        tile: critic_tile,
        grad: critic_grad,
    };
    let mut batches = Minibatches {
        order: &mut order[..n],
        inputs,
    };
    let shared: &dyn Objective<M> = &*objective;
    let (sums, trust_region_step) = match shared.trust_region() {
        None => {
            let actor = ProximalActor {
                policy,
                policy_opt,
                objective: shared,
                old_log_std,
                actor_tiles,
                terms,
                sample_grads,
                policy_grad,
            };
            let sums = match second.lane(n, batches.inputs.len()) {
                Some((order_b, lane_b)) if join.threads() >= 2 => {
                    let chains = chains::Chains {
                        actor,
                        reward_critic: &mut *critics.reward_critic,
                        reward_opt: &mut *critics.reward_opt,
                        cost_critics: &mut *critics.cost_critics,
                        cost_opts: &mut *critics.cost_opts,
                        orders: [&mut *batches.order, order_b],
                        lanes: [
                            chains::Lane {
                                inputs: &mut *batches.inputs,
                                tile: &mut *critics.tile,
                                grad: &mut *critics.grad,
                            },
                            lane_b,
                        ],
                    };
                    chains::epochs(join, kernels, chains, samples, costs, config, rng)
                }
                _ => epochs(
                    join,
                    kernels,
                    Some(actor),
                    &mut critics,
                    &mut batches,
                    samples,
                    costs,
                    config,
                    rng,
                ),
            };
            (sums, None)
        }
        Some(method) => {
            let (sums, step) = join.join(
                || {
                    epochs(
                        &Sequential,
                        kernels,
                        None,
                        &mut critics,
                        &mut batches,
                        samples,
                        costs,
                        config,
                        rng,
                    )
                },
                || {
                    trust_region::step(
                        &kernels.separate_rounding(),
                        policy,
                        &old_log_std,
                        method,
                        samples,
                        costs,
                        config,
                        trust_region_work,
                    )
                },
            );
            (sums, Some(step?))
        }
    };
    objective.after_update(costs);

    let steps = sums.steps.max(1) as f32;
    let critic_stats =
        |policy_loss, reward_surrogate, cost_surrogate, kl, clip_fraction, report| UpdateStats {
            epochs: sums.epochs,
            policy_loss,
            reward_surrogate,
            cost_surrogate,
            reward_critic_loss: sums.reward_critic / steps,
            cost_critic_loss: sums.cost_critic.map(|c| c / steps),
            kl,
            clip_fraction,
            entropy: agent.policy.entropy(),
            skipped_steps: sums.skipped,
            trust_region: report,
        };
    Ok(match trust_region_step {
        None => critic_stats(
            sums.policy / steps,
            sums.reward_surrogate / steps,
            sums.cost_surrogate.map(|c| c / steps),
            sums.kl,
            sums.clip_fraction / steps,
            None,
        ),
        Some(step) => critic_stats(
            step.loss.loss,
            step.loss.reward_surrogate,
            step.loss.cost_surrogate,
            step.kl,
            step.loss.clip_fraction,
            Some(step.report),
        ),
    })
}

/// The sample order and the gathered observations of the current minibatch.
struct Minibatches<'w, const OBS: usize> {
    order: &'w mut [u32],
    inputs: &'w mut [crate::nn::Tile<OBS>],
}

/// `config.epochs` shuffled passes of minibatch steps: the critics', and a proximal policy's
/// (given to `join` next to them, then the KL early stop) when `actor` is `Some`.
#[allow(clippy::too_many_arguments)]
fn epochs<
    J: Join,
    K: Kernels,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    join: &J,
    kernels: &K,
    mut actor: Option<ProximalActor<'_, OBS, H, ACT, M>>,
    critics: &mut Critics<'_, OBS, H, M>,
    batches: &mut Minibatches<'_, OBS>,
    samples: &[Sample<OBS, ACT, M>],
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    rng: &mut Rng,
) -> Sums<M> {
    let n = samples.len();
    let mut sums = Sums::<M>::default();
    for _ in 0..config.epochs {
        sums.epochs += 1;
        rng.shuffle(batches.order);
        let mut start = 0;
        while start < n {
            let end = (start + config.minibatch).min(n);
            let order = &batches.order[start..end];
            start = end;
            for (chunk, x) in order.chunks(TILE).zip(batches.inputs.iter_mut()) {
                gather_with(kernels, samples, chunk, x);
            }
            let inputs = &*batches.inputs;
            let (critic, policy) = match actor.as_mut() {
                Some(actor) => {
                    let (critic, policy) = join.join(
                        || critics.step(kernels, samples, order, inputs, config),
                        || actor.step(kernels, samples, order, inputs, costs, config),
                    );
                    (critic, Some(policy))
                }
                None => (critics.step(kernels, samples, order, inputs, config), None),
            };
            sums.reward_critic += critic.reward;
            for i in 0..M {
                sums.cost_critic[i] += critic.cost[i];
            }
            sums.skipped += critic.skipped;
            if let Some((loss, ok)) = policy {
                sums.add_policy_step(&loss, ok);
            }
            sums.steps += 1;
        }
        if let (Some(actor), Some(target)) = (actor.as_mut(), config.target_kl) {
            sums.kl = actor.mean_kl(kernels, samples, &mut batches.inputs[0]);
            if sums.kl > target {
                break;
            }
        }
    }
    if let Some(actor) = actor.as_mut()
        && (config.target_kl.is_none() || sums.epochs == 0)
    {
        sums.kl = actor.mean_kl(kernels, samples, &mut batches.inputs[0]);
    }
    sums
}

struct Sums<const M: usize> {
    epochs: u32,
    kl: f32,
    policy: f32,
    reward_surrogate: f32,
    cost_surrogate: [f32; M],
    clip_fraction: f32,
    reward_critic: f32,
    cost_critic: [f32; M],
    steps: u32,
    skipped: u32,
}

impl<const M: usize> Sums<M> {
    /// Adds one proximal policy step's loss terms (and whether it was skipped).
    fn add_policy_step(&mut self, loss: &crate::objective::PolicyLoss<M>, ok: bool) {
        self.skipped += u32::from(!ok);
        self.policy += loss.loss;
        self.reward_surrogate += loss.reward_surrogate;
        for i in 0..M {
            self.cost_surrogate[i] += loss.cost_surrogate[i];
        }
        self.clip_fraction += loss.clip_fraction;
    }
}

impl<const M: usize> Default for Sums<M> {
    fn default() -> Self {
        Self {
            epochs: 0,
            kl: 0.0,
            policy: 0.0,
            reward_surrogate: 0.0,
            cost_surrogate: [0.0; M],
            clip_fraction: 0.0,
            reward_critic: 0.0,
            cost_critic: [0.0; M],
            steps: 0,
            skipped: 0,
        }
    }
}
