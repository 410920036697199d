//! The update's tests: gradients through the whole network, storage kinds, determinism.

extern crate std;
use std::vec;
use std::vec::Vec;

use super::*;
use crate::agent::AgentConfig;
use crate::nn::{Mlp, MlpCache, Parameters};
use crate::objective::{
    Appo, AppoConfig, CppoPid, Focops, FocopsConfig, Ipo, IpoConfig, KlDirection, Lagrangian,
    LagrangianConfig, P3o, P3oConfig, PidConfig, PolicyLoss, Ppo,
};
use crate::objective::{
    SampleGrad, SampleTerms, StateError, StateReader, StateWriter, clipped_max, ratio,
};
use crate::policy::{GaussianPolicy, KlTerms};

const OBS: usize = 3;
const H: usize = 5;
const ACT: usize = 2;
const N: usize = 20;

struct Fixture {
    agent: Agent<OBS, H, ACT, 1>,
    /// The behaviour policy's log-std (the samples' means are its).
    old_log_std: [f32; ACT],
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
            old_log_std: behaviour.log_std,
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
            &self.old_log_std,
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
        d: &mut [SampleGrad],
    ) -> PolicyLoss<1> {
        let _ = costs;
        let n = samples.len() as f32;
        let mut out = PolicyLoss::default();
        for (s, d) in samples.iter().zip(d.iter_mut()) {
            let r = ratio(s.log_ratio);
            let (v, dv) = clipped_max(r, s.cost_advantage[0], clip);
            out.loss += v / n;
            d.log_prob = dv * r / n;
        }
        out
    }
    fn metrics(&self, _: &mut dyn FnMut(&'static str, &[f32])) {}
    fn save_state(&self, _: &mut StateWriter<'_>) -> Result<(), StateError> {
        Ok(())
    }
    fn load_state(&mut self, _: &mut StateReader<'_>) -> Result<(), StateError> {
        Ok(())
    }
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
            noise_margin: 0.15,
            ..Default::default()
        })
        .unwrap();
        appo.before_update(&costs);
        appo.set_multipliers([lambda], sigma);
        let (loss, g_appo) = f.gradient(&policy, &appo, &costs);
        let (_, g_reward) = f.gradient(&policy, &Ppo, &costs);
        let (_, g_cost) = f.gradient(&policy, &CostSurrogate, &costs);
        // φ = (J − b)/b + m + H·(L_c − mean A^c)/b (m the noise margin), the control variate's
        // mean over this minibatch.
        let mean_adv = f.samples.iter().map(|s| s.cost_advantage[0]).sum::<f32>() / N as f32;
        let (b, h) = (costs.limit[0], costs.horizon);
        let margin = appo.state().margin[0];
        let phi = (episode_cost - b) / b + margin + h * (loss.cost_surrogate[0] - mean_adv) / b;
        // The loss's multiplier (λ plus the damping's term at the default d).
        let weight = (appo.loss_multipliers()[0] + sigma * phi).max(0.0);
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
    pdo.set_lambda([0.7]);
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

/// Central differences of the loss of `objective` with respect to every policy parameter, against
/// the analytic gradient, at `policy`.
fn check_parameter_gradient(
    f: &mut Fixture,
    policy: &GaussianPolicy<OBS, H, ACT>,
    objective: &dyn Objective<1>,
    costs: &CostEstimate<1>,
    label: &str,
) {
    let (_, analytic) = f.gradient(policy, objective, costs);
    assert!(
        analytic.iter().any(|g| g.abs() > 1e-3),
        "{label}: gradient is ~0"
    );
    for p in 0..analytic.len() {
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
            f.gradient(&q, objective, costs).0.loss as f64
        };
        let numeric = (shifted(h) - shifted(-h)) / (2.0 * h as f64);
        let err = (numeric - analytic[p] as f64).abs();
        assert!(
            err < 3e-3 * (1.0 + numeric.abs()),
            "{label} param {p}: {} vs {numeric}",
            analytic[p]
        );
    }
}

/// The per-sample `KL(π_θ ‖ π_old)` of the fixture at `policy`, as FOCOPS sees it.
fn new_old_kls(f: &Fixture, policy: &GaussianPolicy<OBS, H, ACT>) -> Vec<f32> {
    let k = KlTerms::new(&f.old_log_std, &policy.log_std);
    f.samples
        .iter()
        .map(|s| k.kl_in(KlDirection::NewToOld, &s.mean, &policy.mean.forward(&s.obs)))
        .collect()
}

/// CPPO-PID, IPO and P3O (both sides of its ReLU) through the whole network: their gradients
/// against central differences of their minibatch losses.
#[test]
fn baseline_parameter_gradients_match_central_differences() {
    let mut f = Fixture::new();
    let policy = f.agent.policy.clone();
    let above = CostEstimate {
        episode_cost: [30.0],
        limit: [25.0],
        horizon: 10.0,
    };
    let below = CostEstimate {
        episode_cost: [0.0],
        ..above
    };
    let mut pid = CppoPid::<1>::new(PidConfig::default()).unwrap();
    for _ in 0..3 {
        pid.before_update(&above);
    }
    let mut ipo = Ipo::<1>::new(IpoConfig::default()).unwrap();
    ipo.before_update(&CostEstimate {
        episode_cost: [24.98],
        ..above
    });
    let p3o = P3o::new(P3oConfig { kappa: 5.0 }).unwrap();
    // The ReLU's argument φ/H at this policy, on either side of 0 by a clear margin.
    for (costs, active) in [(above, true), (below, false)] {
        let (loss, _) = f.gradient(&policy, &p3o, &costs);
        let hinge = costs.constraint(&loss.cost_surrogate)[0] / costs.horizon;
        assert_eq!(hinge > 0.05, active, "P3O hinge {hinge}");
        assert_eq!(hinge < -0.05, !active, "P3O hinge {hinge}");
        check_parameter_gradient(&mut f, &policy, &p3o, &costs, &std::format!("p3o {hinge}"));
    }
    assert!(pid.state().lambda[0] > 0.1 && ipo.penalty()[0] > 0.1);
    check_parameter_gradient(&mut f, &policy, &pid, &above, "cppo-pid");
    check_parameter_gradient(&mut f, &policy, &ipo, &above, "ipo");
}

/// FOCOPS through the whole network, with the KL's gradient through the mean and the log-std:
/// the mask's bound δ sits in the widest gap between the samples' KLs, so that about half the
/// samples are masked and no central-difference step moves one across it.
#[test]
fn focops_parameter_gradient_with_its_kl_matches_central_differences() {
    let mut f = Fixture::new();
    // Halfway between the behaviour policy and the fixture's policy: KLs of order 0.1.
    let mut policy = f.agent.policy.clone();
    let mut behaviour = f.agent.policy.clone();
    let mut rng = Rng::new(8);
    behaviour.visit_mut(&mut |s| s.iter_mut().for_each(|v| *v += 0.3 * rng.normal()));
    policy.visit_mut(&mut |s| s.iter_mut().for_each(|v| *v *= 0.5));
    let mut b = behaviour.clone();
    b.visit_mut(&mut |s| s.iter_mut().for_each(|v| *v *= 0.5));
    Parameters::zip2(&mut policy, &b, &mut |p, q| {
        p.iter_mut().zip(q).for_each(|(p, q)| *p += q)
    });
    let mut kls = new_old_kls(&f, &policy);
    kls.sort_by(f32::total_cmp);
    let (gap, bound) = (N / 4..3 * N / 4)
        .map(|t| (kls[t + 1] - kls[t], 0.5 * (kls[t] + kls[t + 1])))
        .fold(
            (0.0f32, 0.0f32),
            |best, g| if g.0 > best.0 { g } else { best },
        );
    std::println!("FOCOPS: sorted KLs {kls:?}; δ = {bound} in a gap of {gap}");
    assert!(gap > 2e-3, "no clear gap among the KLs: {kls:?}");
    let costs = CostEstimate {
        episode_cost: [30.0],
        limit: [25.0],
        horizon: 10.0,
    };
    let mut focops = Focops::<1>::new(FocopsConfig {
        kl_bound: bound,
        ..FocopsConfig::default()
    })
    .unwrap();
    focops.set_nu([0.6]);
    check_parameter_gradient(&mut f, &policy, &focops, &costs, "focops");
    // With δ above every KL the mask keeps all samples; below every KL it drops all of them.
    for (bound, kept) in [(2.0 * kls[N - 1] + 1.0, true), (0.5 * kls[0], false)] {
        let all = Focops::<1>::new(FocopsConfig {
            kl_bound: bound,
            ..FocopsConfig::default()
        })
        .unwrap();
        let (loss, grad) = f.gradient(&policy, &all, &costs);
        assert_eq!(grad.iter().any(|&g| g != 0.0), kept, "δ = {bound}");
        if kept {
            check_parameter_gradient(&mut f, &policy, &all, &costs, "focops, nothing masked");
        } else {
            assert_eq!(loss.loss, 0.0);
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
    let (mut sample_grads, mut critic_tile) = (vec![SampleGrad::default(); 8], MlpCache::new());
    let (mut policy_grad, mut critic_grad) = (GaussianPolicy::zeroed_like(), Mlp::zeroed());
    let mut work = Workspace {
        order: &mut order,
        inputs: &mut inputs,
        actor_tiles: &mut tiles,
        terms: &mut terms,
        sample_grads: &mut sample_grads,
        critic_tile: &mut critic_tile,
        policy_grad: &mut policy_grad,
        critic_grad: &mut critic_grad,
        trust_region: TrustRegionWork::default(),
        second: SecondLane::default(),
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
        (f.agent, stats, appo.state().lambda[0])
    };
    let (a, sa, la) = run();
    let (b, sb, lb) = run();
    assert_eq!(a, b);
    assert_eq!(sa, sb);
    assert!(sa.epochs >= 1 && sa.kl.is_finite() && la > 0.0 && la == lb);
}

/// The default config with `minibatch`, `epochs` and no KL stop.
fn loop_config(minibatch: usize, epochs: u32) -> UpdateConfig {
    UpdateConfig {
        minibatch,
        epochs,
        target_kl: None,
        ..Default::default()
    }
}

/// `J_c` above its limit, as in the other update tests.
const COSTS: CostEstimate<1> = CostEstimate {
    episode_cost: [30.0],
    limit: [25.0],
    horizon: 10.0,
};

/// PPO's loss that also records, for every minibatch it is called on, which samples it saw
/// (found by their reward advantages, which are distinct in the fixture).
struct Recording {
    advantages: Vec<f32>,
    batches: std::sync::Mutex<Vec<Vec<u32>>>,
}

impl Recording {
    fn new(samples: &[Sample<OBS, ACT, 1>]) -> Self {
        Self {
            advantages: samples.iter().map(|s| s.reward_advantage).collect(),
            batches: std::sync::Mutex::new(Vec::new()),
        }
    }

    fn batches(&self) -> Vec<Vec<u32>> {
        self.batches.lock().unwrap().clone()
    }
}

impl Objective<1> for Recording {
    fn name(&self) -> &'static str {
        "recording"
    }
    fn policy_loss(
        &self,
        costs: &CostEstimate<1>,
        samples: &[SampleTerms<1>],
        clip: f32,
        d: &mut [SampleGrad],
    ) -> PolicyLoss<1> {
        let batch = samples
            .iter()
            .map(|s| {
                let hits: Vec<usize> = (0..self.advantages.len())
                    .filter(|&i| self.advantages[i].to_bits() == s.reward_advantage.to_bits())
                    .collect();
                assert_eq!(hits.len(), 1, "advantage {}", s.reward_advantage);
                hits[0] as u32
            })
            .collect();
        self.batches.lock().unwrap().push(batch);
        Ppo.policy_loss(costs, samples, clip, d)
    }
    fn metrics(&self, _: &mut dyn FnMut(&'static str, &[f32])) {}
    fn save_state(&self, _: &mut StateWriter<'_>) -> Result<(), StateError> {
        Ok(())
    }
    fn load_state(&mut self, _: &mut StateReader<'_>) -> Result<(), StateError> {
        Ok(())
    }
}

/// Two epochs of minibatch 8 over 20 samples: 3 minibatches (8, 8, 4) per epoch, each a slice of
/// a fresh shuffle that visits every sample once, 6 Adam steps on every network; and the result
/// is, bit for bit, those 6 minibatch steps taken by hand in the recorded order (gradient, norm
/// clip, Adam, log-std bounds), not one full-batch step.
#[test]
fn update_takes_one_adam_step_per_minibatch_over_shuffled_epochs() {
    let mut f = Fixture::new();
    let start = f.agent.clone();
    let config = loop_config(8, 2);
    let mut recording = Recording::new(&f.samples);
    let stats = update(
        &mut f.agent,
        &mut recording,
        &f.samples,
        &COSTS,
        &config,
        &mut Rng::new(3),
        &mut f.memory.workspace(),
    )
    .unwrap();
    assert_eq!((stats.epochs, stats.skipped_steps), (2, 0));
    let steps = [
        f.agent.policy_opt.step,
        f.agent.reward_opt.step,
        f.agent.cost_opts[0].step,
    ];
    assert_eq!(steps, [6, 6, 6]);
    let batches = recording.batches();
    let sizes: Vec<usize> = batches.iter().map(Vec::len).collect();
    assert_eq!(sizes, [8, 8, 4, 8, 8, 4]);
    let epoch_orders: Vec<Vec<u32>> = batches.chunks(3).map(|e| e.concat()).collect();
    for order in &epoch_orders {
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..N as u32).collect::<Vec<_>>(), "{order:?}");
    }
    assert_ne!(epoch_orders[0], epoch_orders[1]);
    assert_ne!(epoch_orders[0], (0..N as u32).collect::<Vec<_>>());

    // The same steps by hand, in the recorded order.
    let mut hand = start.clone();
    let old_log_std = start.policy.log_std;
    let mut work = f.memory.workspace();
    for batch in &batches {
        let len = batch.len();
        work.order[..len].copy_from_slice(batch);
        for (chunk, x) in batch.chunks(TILE).zip(work.inputs.iter_mut()) {
            gather(&f.samples, chunk, x);
        }
        policy_gradient(
            &hand.policy,
            &old_log_std,
            &Ppo,
            &f.samples,
            0..len,
            &COSTS,
            &config,
            &mut work,
        );
        assert!(critic::finite_step(
            &crate::nn::PORTABLE,
            &mut hand.policy,
            &mut hand.policy_opt,
            &*work.policy_grad,
            config.max_grad_norm,
        ));
        policy::clamp_log_std(&mut hand.policy, &config);
        let targets: [(&mut Mlp<OBS, H, 1>, &mut crate::nn::Adam<_>, usize); 2] = [
            (&mut hand.reward_critic, &mut hand.reward_opt, 0),
            (&mut hand.cost_critics[0], &mut hand.cost_opts[0], 1),
        ];
        for (critic, opt, which) in targets {
            critic_gradient(
                critic,
                &f.samples,
                batch,
                work.inputs,
                |s| match which {
                    0 => s.reward_return,
                    _ => s.cost_return[0],
                },
                config.critic_l2,
                work.critic_tile,
                work.critic_grad,
            );
            assert!(critic::finite_step(
                &crate::nn::PORTABLE,
                critic,
                opt,
                &*work.critic_grad,
                config.max_grad_norm
            ));
        }
    }
    assert_eq!(hand, f.agent);

    // One full-batch step lands elsewhere.
    let mut g = Fixture::new();
    let full = update(
        &mut g.agent,
        &mut Ppo,
        &g.samples,
        &COSTS,
        &loop_config(N, 1),
        &mut Rng::new(3),
        &mut g.memory.workspace(),
    )
    .unwrap();
    assert_eq!((full.epochs, g.agent.policy_opt.step), (1, 1));
    assert_ne!(g.agent.policy, f.agent.policy);
    assert_ne!(g.agent.reward_critic, f.agent.reward_critic);
}

/// The flattened parameters of `p`.
fn flat<P: Parameters>(p: &P) -> Vec<f32> {
    let mut out = Vec::new();
    p.visit(&mut |s| out.extend_from_slice(s));
    out
}

fn norm(v: &[f32]) -> f64 {
    crate::math::sqrt_f64(v.iter().map(|&x| x as f64 * x as f64).sum::<f64>())
}

/// One full-batch Adam step: Adam's first moment after it is `(1 − β1)·g` for the gradient `g`
/// it was given, so `m / (1 − β1)` is the applied gradient. With `max_grad_norm` far below the
/// raw gradients' norms, every network's applied gradient has norm `max_grad_norm` and the raw
/// gradient's direction; with a large one, it is the raw gradient.
#[test]
fn gradients_are_clipped_to_max_grad_norm_before_adam() {
    let raw = {
        let mut f = Fixture::new();
        let agent = f.agent.clone();
        let (_, policy) = f.gradient(&agent.policy, &Ppo, &COSTS);
        let mut work = f.memory.workspace();
        let order: Vec<u32> = (0..N as u32).collect();
        for (chunk, x) in order.chunks(TILE).zip(work.inputs.iter_mut()) {
            gather(&f.samples, chunk, x);
        }
        let critic = |net: &Mlp<OBS, H, 1>, work: &mut Workspace<'_, OBS, H, ACT, 1>, c: bool| {
            critic_gradient(
                net,
                &f.samples,
                &order,
                work.inputs,
                |s| if c { s.cost_return[0] } else { s.reward_return },
                UpdateConfig::default().critic_l2,
                work.critic_tile,
                work.critic_grad,
            );
            flat(&*work.critic_grad)
        };
        let reward = critic(&agent.reward_critic, &mut work, false);
        let cost = critic(&agent.cost_critics[0], &mut work, true);
        [policy, reward, cost]
    };
    let applied = |max_grad_norm: f32| {
        let mut f = Fixture::new();
        let config = UpdateConfig {
            max_grad_norm,
            ..loop_config(N, 1)
        };
        update(
            &mut f.agent,
            &mut Ppo,
            &f.samples,
            &COSTS,
            &config,
            &mut Rng::new(3),
            &mut f.memory.workspace(),
        )
        .unwrap();
        let a = &f.agent;
        let beta1 = a.policy_opt.config.beta1;
        let moments = [
            flat(&a.policy_opt.m),
            flat(&a.reward_opt.m),
            flat(&a.cost_opts[0].m),
        ];
        moments.map(|m| m.iter().map(|v| v / (1.0 - beta1)).collect::<Vec<f32>>())
    };
    let max = 1e-2;
    for (g, a) in raw.iter().zip(applied(max)) {
        let (raw_norm, applied_norm) = (norm(g), norm(&a));
        assert!(raw_norm > 10.0 * max as f64, "raw norm {raw_norm}");
        assert!(
            (applied_norm - max as f64).abs() < 1e-4 * max as f64,
            "{applied_norm} vs {max}"
        );
        let scale = applied_norm / raw_norm;
        for (gi, ai) in g.iter().zip(&a) {
            let want = *gi as f64 * scale;
            assert!(
                (*ai as f64 - want).abs() < 1e-4 * max as f64,
                "{ai} vs {want}"
            );
        }
    }
    for (g, a) in raw.iter().zip(applied(1e6)) {
        for (gi, ai) in g.iter().zip(&a) {
            assert!((ai - gi).abs() < 1e-5 * (1.0 + gi.abs()), "{ai} vs {gi}");
        }
    }
}

/// The KL early stop: after each epoch the update measures `KL(π_old ‖ π_θ)` over the rollout
/// and stops when it exceeds `target_kl`, strictly. With the KL `k₁` measured after the first
/// epoch as the target it goes on; with the next float below `k₁` it stops right there, with
/// `k₁` reported and the agent as after one epoch; with `None` it runs every epoch.
#[test]
fn kl_early_stop_ends_the_update_only_when_the_kl_exceeds_the_target() {
    let run = |epochs: u32, target_kl: Option<f32>| {
        let mut f = Fixture::new();
        let config = UpdateConfig {
            target_kl,
            ..loop_config(8, epochs)
        };
        let stats = update(
            &mut f.agent,
            &mut Ppo,
            &f.samples,
            &COSTS,
            &config,
            &mut Rng::new(5),
            &mut f.memory.workspace(),
        )
        .unwrap();
        (stats, f.agent)
    };
    let (all, _) = run(10, None);
    assert_eq!(all.epochs, 10);
    let (first, after_one) = run(1, None);
    let k1 = first.kl;
    assert!(k1 > 0.0 && k1.is_finite(), "{k1}");
    let (stopped, agent) = run(10, Some(f32::from_bits(k1.to_bits() - 1)));
    assert_eq!((stopped.epochs, stopped.kl), (1, k1));
    assert_eq!(agent, after_one);
    assert_eq!(agent.policy_opt.step, 3);
    let (tiny, _) = run(10, Some(1e-9));
    assert_eq!(tiny.epochs, 1);
    let (at_target, _) = run(10, Some(k1));
    assert!(at_target.epochs >= 2, "{}", at_target.epochs);
    let (loose, _) = run(10, Some(1e6));
    assert_eq!(loose.epochs, 10);
    assert_eq!(loose.kl, all.kl);
}

/// [`Join`] that claims two threads and runs its closures one after the other, in either order,
/// counting its calls: the two-thread schedule without a second thread.
struct TwoAtOnce {
    b_first: bool,
    calls: core::sync::atomic::AtomicU32,
}

impl Join for TwoAtOnce {
    fn join<A: Send, B: Send>(
        &self,
        a: impl FnOnce() -> A + Send,
        b: impl FnOnce() -> B + Send,
    ) -> (A, B) {
        self.calls
            .fetch_add(1, core::sync::atomic::Ordering::Relaxed);
        if self.b_first {
            let b = b();
            (a(), b)
        } else {
            (a(), b())
        }
    }
    fn threads(&self) -> usize {
        2
    }
}

/// [`Join`] on two real threads.
struct Threads;

impl Join for Threads {
    fn join<A: Send, B: Send>(
        &self,
        a: impl FnOnce() -> A + Send,
        b: impl FnOnce() -> B + Send,
    ) -> (A, B) {
        std::thread::scope(|s| {
            let b = s.spawn(b);
            let a = a();
            (a, b.join().expect("no panic"))
        })
    }
    fn threads(&self) -> usize {
        2
    }
}

/// `N` samples with `M` costs, for an agent like [`Fixture`]'s.
fn samples_with<const M: usize>(seed: u64) -> (Agent<OBS, H, ACT, M>, Vec<Sample<OBS, ACT, M>>) {
    let agent = Agent::new(&AgentConfig::default(), 4);
    let mut rng = Rng::new(seed);
    let mut behaviour = agent.policy.clone();
    behaviour.visit_mut(&mut |s| s.iter_mut().for_each(|v| *v += 0.3 * rng.normal()));
    let samples = (0..N)
        .map(|_| {
            let mut s = Sample::<OBS, ACT, M>::ZERO;
            s.obs = core::array::from_fn(|_| rng.normal());
            let (a, mean, lp) = behaviour.sample(&s.obs, &mut rng);
            (s.action, s.mean, s.log_prob) = (a, mean, lp);
            s.reward_advantage = rng.normal();
            s.cost_advantage = core::array::from_fn(|_| rng.normal());
            s.reward_return = rng.normal();
            s.cost_return = core::array::from_fn(|_| rng.normal());
            s
        })
        .collect();
    (agent, samples)
}

/// One update of APPO with `M` costs under `join`: its stats, the agent, the multiplier state
/// and the RNG's state after it.
fn update_under<J: Join, const M: usize>(
    join: &J,
    config: &UpdateConfig,
) -> (UpdateStats<M>, Agent<OBS, H, ACT, M>, Vec<f32>, [u32; 4]) {
    update_on(join, config, samples_with::<M>(3))
}

/// [`update_under`] on the given agent and samples.
fn update_on<J: Join, const M: usize>(
    join: &J,
    config: &UpdateConfig,
    (mut agent, samples): (Agent<OBS, H, ACT, M>, Vec<Sample<OBS, ACT, M>>),
) -> (UpdateStats<M>, Agent<OBS, H, ACT, M>, Vec<f32>, [u32; 4]) {
    let costs = CostEstimate {
        episode_cost: [30.0; M],
        limit: [25.0; M],
        horizon: 10.0,
    };
    let mut appo = Appo::<M>::new(AppoConfig::default()).unwrap();
    let mut memory = WorkspaceBuf::<OBS, H, ACT, M>::new(N, config.minibatch);
    let mut rng = Rng::new(9);
    let stats = update_with(
        join,
        &PORTABLE,
        &mut agent,
        &mut appo,
        &samples,
        &costs,
        config,
        &mut rng,
        &mut memory.workspace(),
    )
    .unwrap();
    let state = appo.state();
    let multipliers = state.lambda.iter().chain(&[state.sigma]).copied().collect();
    (stats, agent, multipliers, rng.state())
}

/// The two-thread schedule (whole epochs of two networks at a time, `chains.rs`) gives the
/// per-minibatch schedule's bits: stats, every network and optimiser, the multipliers, and the
/// RNG (one shuffle per epoch run), with one or two cost critics, a minibatch that does not
/// divide the rollout, every epoch count up to 5, and the KL early stop after each of the
/// epochs; on two real threads and with its closures run in either order. It takes the phases
/// it promises: with one cost critic three per two epochs, with two, two per epoch.
#[test]
fn two_thread_schedule_gives_the_per_minibatch_bits() {
    fn check<const M: usize>(phases_per_two_epochs: u32) {
        for epochs in 0..=5 {
            let loose = UpdateConfig {
                target_kl: None,
                ..loop_config(7, epochs)
            };
            let reference = update_under::<_, M>(&Sequential, &loose);
            let (stats, ..) = &reference;
            assert_eq!(stats.epochs, epochs);
            let kls = (1..=epochs)
                .map(|e| {
                    update_under::<_, M>(&Sequential, &UpdateConfig { epochs: e, ..loose })
                        .0
                        .kl
                })
                .collect::<Vec<_>>();
            // No stop, then a stop right after each epoch (a target just below its KL).
            let mut targets = vec![None];
            targets.extend(kls.iter().map(|k| Some(f32::from_bits(k.to_bits() - 1))));
            for target_kl in targets {
                let config = UpdateConfig { target_kl, ..loose };
                let per_minibatch = update_under::<_, M>(&Sequential, &config);
                for b_first in [false, true] {
                    let join = TwoAtOnce {
                        b_first,
                        calls: 0.into(),
                    };
                    assert_eq!(update_under::<_, M>(&join, &config), per_minibatch);
                    let run = per_minibatch.0.epochs;
                    if target_kl.is_none() {
                        let phases = join.calls.into_inner();
                        assert_eq!(phases, (run * phases_per_two_epochs).div_ceil(2), "{run}");
                    }
                }
                assert_eq!(update_under::<_, M>(&Threads, &config), per_minibatch);
            }
        }
    }
    check::<1>(3);
    check::<2>(4);
}

/// With non-finite targets and advantages in some samples, every network skips the steps of the
/// minibatches that hold them; the two-thread schedule skips the same steps and counts them the
/// same (the losses it reports are NaN in the same places: compared as text).
#[test]
fn two_thread_schedule_skips_the_same_steps() {
    let poisoned = || {
        let (agent, mut samples) = samples_with::<2>(3);
        samples[5].reward_return = f32::NAN;
        samples[11].cost_return[1] = f32::INFINITY;
        samples[17].reward_advantage = f32::NAN;
        (agent, samples)
    };
    let config = loop_config(7, 3);
    let per_minibatch = update_on(&Sequential, &config, poisoned());
    let join = TwoAtOnce {
        b_first: true,
        calls: 0.into(),
    };
    let two = update_on(&join, &config, poisoned());
    assert!(per_minibatch.0.skipped_steps >= 3, "{:?}", per_minibatch.0);
    assert_eq!(
        std::format!("{:?}", two),
        std::format!("{:?}", per_minibatch)
    );
    assert_eq!(join.calls.into_inner(), 6);
}
