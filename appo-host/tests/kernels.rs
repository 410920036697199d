//! Every compiled copy of the kernels this CPU runs gives the same bits: for each rounding, the
//! weights and optimiser state after full updates, the update's losses, and the trained
//! policy's actions on a tile are compared bit for bit across the copies (`Level::available`),
//! and the host's hardware fused rounding against the core's software `Fused`. The
//! trust-region step (CPO) runs each copy's separate rounding whatever the copy's own: its policy
//! has the portable copy's bits under both roundings.

use appo_core::agent::{Agent, AgentConfig};
use appo_core::nn::{Fused, Kernels, MlpCache, MulAdd, Parameters, Portable, Separate, TILE};
use appo_core::objective::{Appo, AppoConfig, CostEstimate, Cpo, Objective};
use appo_core::rng::Rng;
use appo_core::rollout::{Sample, synthetic};
use appo_core::trust_region::TrustRegionConfig;
use appo_core::update::{Sequential, UpdateConfig, UpdateStats, WorkspaceBuf, update_with};
use appo_host::kernels::{Detected, HardwareFused, Level};

// The benchmark's shapes (obs 60 is not a multiple of any vector width: remainders run too).
const OBS: usize = 60;
const H: usize = 64;
const ACT: usize = 2;
const N: usize = 300;
type TestAgent = Agent<OBS, H, ACT, 1>;

/// Everything an update leaves behind, as bits.
#[derive(Debug, PartialEq)]
struct Outcome {
    /// Every network parameter and Adam moment.
    state: Vec<u32>,
    /// The update's losses, KL, clip fraction and entropy.
    stats: Vec<u32>,
    /// The trained policy's mean actions on one tile of observations.
    actions: Vec<u32>,
}

fn rollout(agent: &TestAgent) -> Vec<Sample<OBS, ACT, 1>> {
    let mut rng = Rng::new(7);
    let mut samples = vec![Sample::<OBS, ACT, 1>::ZERO; N];
    synthetic(&agent.policy, &mut rng, &mut samples);
    samples
}

fn bits<P: Parameters>(p: &P, out: &mut Vec<u32>) {
    p.visit(&mut |s| out.extend(s.iter().map(|v| v.to_bits())));
}

fn stat_bits(stats: &UpdateStats<1>) -> Vec<u32> {
    [
        stats.policy_loss,
        stats.reward_surrogate,
        stats.cost_surrogate[0],
        stats.reward_critic_loss,
        stats.cost_critic_loss[0],
        stats.kl,
        stats.clip_fraction,
        stats.entropy,
    ]
    .map(f32::to_bits)
    .to_vec()
}

/// Three APPO updates (3 epochs of minibatch 64, the last one a partial tile) on `kernels`.
fn train<K: Kernels>(kernels: &K) -> Outcome {
    let mut objective = Appo::<1>::new(AppoConfig::default()).expect("default config");
    train_with(kernels, &mut objective)
}

/// Three updates of `objective` on `kernels`.
fn train_with<K: Kernels>(kernels: &K, objective: &mut dyn Objective<1>) -> Outcome {
    let mut agent = Box::new(TestAgent::new(&AgentConfig::default(), 11));
    let samples = rollout(&agent);
    let config = UpdateConfig {
        epochs: 3,
        minibatch: 64,
        ..Default::default()
    };
    let costs = CostEstimate {
        episode_cost: [30.0],
        limit: [25.0],
        horizon: 1000.0,
    };
    let mut memory = WorkspaceBuf::<OBS, H, ACT, 1>::for_objective(N, config.minibatch, objective);
    let mut rng = Rng::new(5);
    let mut stats = Vec::new();
    for _ in 0..3 {
        let s = update_with(
            &Sequential,
            kernels,
            &mut agent,
            objective,
            &samples,
            &costs,
            &config,
            &mut rng,
            &mut memory.workspace(),
        )
        .expect("valid update");
        stats.extend(stat_bits(&s));
    }
    let mut state = Vec::new();
    bits(&agent.policy, &mut state);
    bits(&agent.reward_critic, &mut state);
    bits(&agent.cost_critics[0], &mut state);
    for opt in [&agent.reward_opt, &agent.cost_opts[0]] {
        bits(&opt.m, &mut state);
        bits(&opt.v, &mut state);
    }
    bits(&agent.policy_opt.m, &mut state);
    bits(&agent.policy_opt.v, &mut state);

    let mut x = [[0.0; TILE]; OBS];
    for (k, row) in x.iter_mut().enumerate() {
        for (t, v) in row.iter_mut().enumerate() {
            *v = samples[t].obs[k];
        }
    }
    let mut cache = MlpCache::<H, ACT>::new();
    agent.policy.mean.forward_tile_with(kernels, &x, &mut cache);
    let actions = cache.y.as_flattened().iter().map(|v| v.to_bits()).collect();
    Outcome {
        state,
        stats,
        actions,
    }
}

/// Every available copy with rounding `A` gives the bits of the core's portable copy with `B`.
fn every_copy_matches<A: MulAdd, B: MulAdd>() -> Outcome {
    let want = train(&Portable::<B>::new());
    let levels = Level::available();
    assert!(levels.contains(&Level::Baseline));
    for level in levels {
        let kernels = Detected::<A>::at(level).expect("an available level");
        assert_eq!(train(&kernels), want, "{} differs", level.name());
    }
    want
}

#[test]
fn every_kernel_copy_gives_the_same_bits() {
    println!("kernel copies on this CPU: {:?}", Level::available());
    let separate = every_copy_matches::<Separate, Separate>();
    let fused = every_copy_matches::<HardwareFused, Fused>();
    // The two roundings are different computations: had the fused copies fallen back to
    // separate rounding (or the reverse), these would agree.
    assert_ne!(separate.state, fused.state);
}

/// The policy after three CPO updates (conjugate gradient on the Fisher, line search).
fn cpo_policy<K: Kernels>(kernels: &K) -> Vec<u32> {
    let mut objective = Cpo::<1>::new(TrustRegionConfig::cpo(ACT)).expect("CPO's defaults");
    let outcome = train_with(kernels, &mut objective);
    let mut policy = Vec::new();
    bits(
        &TestAgent::new(&AgentConfig::default(), 11).policy,
        &mut policy,
    );
    let moved = outcome.state[..policy.len()].to_vec();
    // The trust-region step must have moved the policy for the comparison to mean anything.
    assert_ne!(moved, policy, "CPO left the policy where it was");
    moved
}

#[test]
fn the_trust_region_step_has_the_portable_bits_on_every_copy_and_rounding() {
    let want = cpo_policy(&Portable::<Separate>::new());
    assert_eq!(
        cpo_policy(&Portable::<Fused>::new()),
        want,
        "portable fused"
    );
    for level in Level::available() {
        let separate = Detected::<Separate>::at(level).expect("an available level");
        assert_eq!(cpo_policy(&separate), want, "{} separate", level.name());
        let fused = Detected::<HardwareFused>::at(level).expect("an available level");
        assert_eq!(cpo_policy(&fused), want, "{} fused", level.name());
    }
}
