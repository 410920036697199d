//! The proximal update's epochs on two threads, as whole epochs of one network at a time.
//!
//! Within an update the policy, the reward critic and each cost critic are independent chains:
//! each network's steps depend only on its own previous steps, the shared sample order of the
//! epoch and the samples. The only coupling is the KL early stop, which the policy decides after
//! its epoch `e` and which ends every chain after epoch `e`. The per-minibatch schedule of
//! [`super::epochs`] runs the critics beside the policy in each minibatch: with one reward and
//! one cost critic, that is two networks on one thread against one on the other, so a second
//! thread saves a third of the work at best, and each of the `epochs × minibatches` joins costs a
//! synchronisation.
//!
//! Here a *unit* is one network's whole epoch, and a *phase* runs two units of different chains
//! at once, one per lane (the workspace's first lane and its [`super::SecondLane`]). The
//! schedule picks, before each phase, the two runnable units of the earliest epochs (the policy
//! first on a tie), where a unit of epoch `e` is runnable when
//! - the policy has finished epoch `e − 1` (the early stop for `e` is then known) and `e` is
//!   below the number of epochs the update runs;
//! - no chain is still before epoch `e − 1` (so two sample orders, those of `e − 1` and `e`, are
//!   all that is ever needed: the two lanes' order buffers).
//!
//! With one cost critic this runs `P₀|R₀, C₀|P₁, R₁|C₁, P₂|R₂, …`: three phases per two epochs,
//! 1.5 networks' epochs of time per epoch against 2, and one synchronisation per phase.
//!
//! Same bits as the per-minibatch schedule, on any number of threads: every network takes the
//! same steps on the same minibatches in the same order (epoch `e`'s order is the shuffle of epoch
//! `e − 1`'s, drawn from the update's RNG when the first unit of `e` is scheduled, which is after
//! the early stop for `e` is known, so the RNG is drawn as often as before); each running sum is
//! added to in the same order as before; the observations each unit gathers are the same values.
//! `update::tests` compares the two schedules bit for bit.

use super::critic::critic_step;
use super::{Join, Sums, UpdateConfig};
use crate::nn::{Adam, Kernels, Mlp, MlpCache, TILE, Tile};
use crate::objective::CostEstimate;
use crate::rng::Rng;
use crate::rollout::Sample;

use super::policy::ProximalActor;
use super::workspace::gather_with;

/// Which critic a [`CriticChain`] trains: its target.
#[derive(Clone, Copy)]
enum Target {
    Reward,
    Cost(usize),
}

/// One critic's chain: the network, its optimiser, and the sums of its steps.
pub(super) struct CriticChain<'w, const OBS: usize, const H: usize> {
    net: &'w mut Mlp<OBS, H, 1>,
    opt: &'w mut Adam<Mlp<OBS, H, 1>>,
    target: Target,
    loss: f32,
    skipped: u32,
}

/// The memory one unit runs in.
pub(super) struct Lane<'w, const OBS: usize, const H: usize> {
    pub(super) inputs: &'w mut [Tile<OBS>],
    pub(super) tile: &'w mut MlpCache<H, 1>,
    pub(super) grad: &'w mut Mlp<OBS, H, 1>,
}

/// The policy's chain and the sums of its steps.
struct PolicyChain<'w, const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    actor: ProximalActor<'w, OBS, H, ACT, M>,
    sums: Sums<M>,
}

/// One unit of a phase: the chain that steps through an epoch.
enum Unit<'u, 'w, const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    Policy(&'u mut PolicyChain<'w, OBS, H, ACT, M>),
    Critic(&'u mut CriticChain<'w, OBS, H>),
}

/// What the update's two lanes and its networks are, for [`epochs`].
pub(super) struct Chains<'a, 'w, const OBS: usize, const H: usize, const ACT: usize, const M: usize>
{
    pub(super) actor: ProximalActor<'w, OBS, H, ACT, M>,
    pub(super) reward_critic: &'w mut Mlp<OBS, H, 1>,
    pub(super) reward_opt: &'w mut Adam<Mlp<OBS, H, 1>>,
    pub(super) cost_critics: &'w mut [Mlp<OBS, H, 1>; M],
    pub(super) cost_opts: &'w mut [Adam<Mlp<OBS, H, 1>>; M],
    /// The lanes' sample orders; the first holds the identity on entry.
    pub(super) orders: [&'a mut [u32]; 2],
    pub(super) lanes: [Lane<'a, OBS, H>; 2],
}

/// Chain indices: the policy, the reward critic, then cost critic `i` at `2 + i`.
const POLICY: usize = 0;

/// Runs the update's `config.epochs` epochs (fewer after a KL early stop) in phases of two
/// units given to `join`; returns the same sums as [`super::epochs`].
#[allow(clippy::too_many_arguments)]
pub(super) fn epochs<
    J: Join,
    K: Kernels,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    join: &J,
    kernels: &K,
    chains: Chains<'_, '_, OBS, H, ACT, M>,
    samples: &[Sample<OBS, ACT, M>],
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    rng: &mut Rng,
) -> Sums<M> {
    let n = samples.len();
    let Chains {
        actor,
        reward_critic,
        reward_opt,
        cost_critics,
        cost_opts,
        orders: [order_a, order_b],
        lanes: [mut lane_a, mut lane_b],
    } = chains;
    let mut orders = [&mut order_a[..n], &mut order_b[..n]];
    let mut policy = PolicyChain {
        actor,
        sums: Sums::default(),
    };
    let mut reward = CriticChain {
        net: reward_critic,
        opt: reward_opt,
        target: Target::Reward,
        loss: 0.0,
        skipped: 0,
    };
    let mut cost_iter = cost_critics.iter_mut().zip(cost_opts.iter_mut());
    let mut costs_chains: [CriticChain<'_, OBS, H>; M] = core::array::from_fn(|i| {
        let (net, opt) = cost_iter.next().expect("M critics and M optimisers");
        CriticChain {
            net,
            opt,
            target: Target::Cost(i),
            loss: 0.0,
            skipped: 0,
        }
    });

    let chain_count = 2 + M;
    let mut next = NextEpochs {
        policy: 0,
        reward: 0,
        costs: [0; M],
    };
    let mut limit = config.epochs;
    let mut drawn = 0u32;
    loop {
        // Pick the phase's units: the two runnable chains of the earliest epochs.
        let lowest = (0..chain_count).map(|c| next.of(c)).min().unwrap_or(limit);
        let runnable = |c: usize| {
            let e = next.of(c);
            let decided = c == POLICY || next.policy >= e;
            (e < limit && decided && e <= lowest + 1).then_some(e)
        };
        let mut picked = [None::<(u32, usize)>; 2];
        for c in 0..chain_count {
            if let Some(e) = runnable(c) {
                let candidate = (e, c);
                if picked[0].is_none_or(|p| candidate < p) {
                    picked[1] = picked[0];
                    picked[0] = Some(candidate);
                } else if picked[1].is_none_or(|p| candidate < p) {
                    picked[1] = Some(candidate);
                }
            }
        }
        let Some(first) = picked[0] else { break };
        // Draw each epoch's order when its first unit is scheduled: the shuffle of the previous
        // epoch's order, in the other buffer (whose epoch every chain has left).
        for &(e, _) in picked.iter().flatten() {
            if e == drawn {
                if e > 0 {
                    let [a, b] = &mut orders;
                    let (from, to) = if e % 2 == 0 {
                        (&**b, &mut **a)
                    } else {
                        (&**a, &mut **b)
                    };
                    to.copy_from_slice(from);
                }
                rng.shuffle(&mut *orders[(e % 2) as usize]);
                drawn += 1;
            }
        }
        let second = picked[1];
        let (mut unit_a, mut unit_b) = units(
            first.1,
            second.map(|s| s.1),
            &mut policy,
            &mut reward,
            &mut costs_chains,
        );
        let order_of = |e: u32| &*orders[(e % 2) as usize];
        let (order_first, order_second) = (order_of(first.0), second.map(|s| order_of(s.0)));
        let (kl_a, kl_b) = join.join(
            || {
                run(
                    kernels,
                    &mut unit_a,
                    samples,
                    order_first,
                    &mut lane_a,
                    costs,
                    config,
                )
            },
            || match (&mut unit_b, order_second) {
                (Some(unit), Some(order)) => {
                    run(kernels, unit, samples, order, &mut lane_b, costs, config)
                }
                _ => None,
            },
        );
        for &(e, c) in picked.iter().flatten() {
            *next.of_mut(c) = e + 1;
        }
        if let Some(kl) = kl_a.or(kl_b) {
            policy.sums.kl = kl;
            if config.target_kl.is_some_and(|target| kl > target) {
                limit = next.policy;
            }
        }
    }

    let mut sums = policy.sums;
    sums.epochs = limit;
    sums.steps = sums.epochs * n.div_ceil(config.minibatch) as u32;
    sums.reward_critic = reward.loss;
    sums.skipped += reward.skipped;
    for (i, chain) in costs_chains.iter().enumerate() {
        sums.cost_critic[i] = chain.loss;
        sums.skipped += chain.skipped;
    }
    if config.target_kl.is_none() || sums.epochs == 0 {
        sums.kl = policy
            .actor
            .mean_kl(kernels, samples, &mut lane_a.inputs[0]);
    }
    sums
}

/// The next epoch of each chain, by chain index (`2 + M` does not fit a const array on stable
/// Rust, hence the fields and the accessors).
struct NextEpochs<const M: usize> {
    policy: u32,
    reward: u32,
    costs: [u32; M],
}

impl<const M: usize> NextEpochs<M> {
    fn of(&self, c: usize) -> u32 {
        match c {
            POLICY => self.policy,
            1 => self.reward,
            c => self.costs[c - 2],
        }
    }

    fn of_mut(&mut self, c: usize) -> &mut u32 {
        match c {
            POLICY => &mut self.policy,
            1 => &mut self.reward,
            c => &mut self.costs[c - 2],
        }
    }
}

/// The two units of chains `a` and `b` (distinct), borrowed from the chains.
fn units<'u, 'w, const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    a: usize,
    b: Option<usize>,
    policy: &'u mut PolicyChain<'w, OBS, H, ACT, M>,
    reward: &'u mut CriticChain<'w, OBS, H>,
    costs: &'u mut [CriticChain<'w, OBS, H>; M],
) -> (
    Unit<'u, 'w, OBS, H, ACT, M>,
    Option<Unit<'u, 'w, OBS, H, ACT, M>>,
) {
    // Every chain but the policy, by index − 1: the reward critic, then the cost critics.
    let mut policy = Some(policy);
    let mut reward = Some(reward);
    let mut costs: [Option<&'u mut CriticChain<'w, OBS, H>>; M] = costs.each_mut().map(Some);
    let mut take = |c: usize| -> Unit<'u, 'w, OBS, H, ACT, M> {
        match c {
            POLICY => Unit::Policy(policy.take().expect("each chain once")),
            1 => Unit::Critic(reward.take().expect("each chain once")),
            c => Unit::Critic(costs[c - 2].take().expect("each chain once")),
        }
    };
    let first = take(a);
    (first, b.map(take))
}

/// Runs one unit: its network's steps over every minibatch of `order`, gathering each
/// minibatch's observations into the lane. Returns the policy's KL after the epoch when the
/// update has a KL early stop.
fn run<K: Kernels, const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    kernels: &K,
    unit: &mut Unit<'_, '_, OBS, H, ACT, M>,
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
    lane: &mut Lane<'_, OBS, H>,
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
) -> Option<f32> {
    for minibatch in order.chunks(config.minibatch) {
        for (chunk, x) in minibatch.chunks(TILE).zip(lane.inputs.iter_mut()) {
            gather_with(kernels, samples, chunk, x);
        }
        let inputs = &*lane.inputs;
        match unit {
            Unit::Policy(chain) => {
                let (loss, ok) = chain
                    .actor
                    .step(kernels, samples, minibatch, inputs, costs, config);
                chain.sums.add_policy_step(&loss, ok);
            }
            Unit::Critic(chain) => {
                let target = chain.target;
                let (loss, ok) = critic_step(
                    kernels,
                    chain.net,
                    chain.opt,
                    samples,
                    minibatch,
                    inputs,
                    |s| match target {
                        Target::Reward => s.reward_return,
                        Target::Cost(i) => s.cost_return[i],
                    },
                    config,
                    lane.tile,
                    lane.grad,
                );
                chain.loss += loss;
                chain.skipped += u32::from(!ok);
            }
        }
    }
    match unit {
        Unit::Policy(chain) if config.target_kl.is_some() => {
            Some(chain.actor.mean_kl(kernels, samples, &mut lane.inputs[0]))
        }
        _ => None,
    }
}
