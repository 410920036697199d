//! The trust-region policy step, written once for every [`TrustRegionObjective`]
//! (TRPO-Lagrangian, CPO, PCPO). On the whole batch, at the behaviour policy `θ_old`:
//!
//! 1. **Surrogates.** Every sample's terms (log-ratio, KL, advantages), then one call of
//!    [`Objective::policy_loss`] with ε = ∞: `L = −loss + c_H·H(π)` is the surrogate the step
//!    increases (`c_H` the entropy coefficient), `L_ci` its cost surrogates.
//! 2. **Gradients.** `g = ∇L` from the loss's per-sample derivatives; for the constrained cost
//!    `i`, `b = ∇L_ci` with the per-sample derivative `r_t A^ci_t / N` of `mean_t r_t A^ci_t`.
//!    One backward pass each through each tile's forward pass. A log-std pinned by its bounds
//!    (`log_std_min = log_std_max`) is not a parameter: its entries are zero.
//! 3. **Directions.** The [`Fisher`] on every `fvp_sample_freq`-th observation,
//!    `F⁻¹g` and `F⁻¹b` by [`conjugate_gradient`], `q = gᵀF⁻¹g`, `r = gᵀF⁻¹b`, `s = bᵀF⁻¹b`, and
//!    the constraint per step, `c = (J_ci(π_old) − b_i)/H` (the same bridge as APPO's between
//!    the per-step surrogate and the episodic cost: see [`StepInputs::constraint`]).
//! 4. **Plan.** The objective's coefficients of `F⁻¹g` and `F⁻¹b` and the line search's checks.
//! 5. **Line search.** `θ_old + α·step` for `α = 1, ρ, ρ², …` (log-std projected onto its
//!    bounds), each measured on the batch: the mean KL and the changes of `L` and `L_ci`. The first
//!    that passes is kept; if none does (or the plan is not finite), `θ_old` is restored bit for
//!    bit.
//!
//! The policy's Adam state is not touched, and the proximal step's settings (`clip`,
//! `max_grad_norm`, `target_kl`) do not apply: the trust region bounds this step, and the critics
//! of a trust-region update run all their epochs (as in OmniSafe's TRPO family).

use super::policy::clamp_log_std;
use super::{UpdateConfig, UpdateError, gather};
use crate::nn::vector::{axpy, copy, dot};
use crate::nn::{Kernels, MlpCache, Parameters, TILE, Tile};
use crate::objective::{
    CostEstimate, Objective, PolicyLoss, SampleGrad, SampleTerms, StepInputs, StepPlan,
    TrustRegionObjective, ratio,
};
use crate::policy::{GaussianPolicy, KlTerms, log_prob, log_prob_grad};
use crate::rollout::Sample;
use crate::trust_region::{
    CgReport, Fisher, FisherError, LineSearch, Products, Trial, backtrack, conjugate_gradient,
};

use super::workspace::{TrustRegionVectors, TrustRegionWork};

/// What one trust-region step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrustRegionReport {
    /// What the plan was decided from: `q`, `r`, `s`, the per-step constraint value and `bᵀb`.
    pub inputs: StepInputs,
    /// The objective's plan.
    pub plan: StepPlan,
    /// Conjugate gradient for `F⁻¹g`.
    pub reward_cg: CgReport,
    /// Conjugate gradient for `F⁻¹b` (`None` without a constrained cost).
    pub cost_cg: Option<CgReport>,
    /// The line search's outcome (`Rejected { last: None }` when the plan was not finite).
    pub line_search: LineSearch,
}

impl TrustRegionReport {
    /// Whether the policy moved.
    pub fn accepted(&self) -> bool {
        matches!(self.line_search, LineSearch::Accepted { .. })
    }
}

/// The step's result: the surrogates and batch KL at the final policy, and the report.
pub(super) struct TrustRegionStep<const M: usize> {
    pub(super) loss: PolicyLoss<M>,
    pub(super) kl: f32,
    pub(super) report: TrustRegionReport,
}

/// The surrogates and the mean KL of the whole batch at one policy.
#[derive(Clone, Copy)]
struct Evaluation<const M: usize> {
    /// The objective's loss (minus the entropy bonus) and surrogates, at ε = ∞.
    loss: PolicyLoss<M>,
    /// `KL(π_old ‖ π_θ)`, the batch mean.
    kl: f32,
}

/// One trust-region step of `policy` (the behaviour policy on entry, whose log-std is
/// `old_log_std`) on `samples`; see the module's doc. `work` must have passed
/// `check_workspace` for this batch and `objective`'s settings.
#[allow(clippy::too_many_arguments)]
pub(super) fn step<
    K: Kernels,
    const OBS: usize,
    const H: usize,
    const ACT: usize,
    const M: usize,
>(
    kernels: &K,
    policy: &mut GaussianPolicy<OBS, H, ACT>,
    old_log_std: &[f32; ACT],
    objective: &dyn TrustRegionObjective<M>,
    samples: &[Sample<OBS, ACT, M>],
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    work: &mut TrustRegionWork<'_, OBS, H, ACT, M>,
) -> Result<TrustRegionStep<M>, UpdateError> {
    let settings = *objective.trust_region_config();
    let n = samples.len();
    let TrustRegionWork {
        terms,
        sample_grads,
        fisher_inputs,
        fisher_caches,
        vectors,
    } = work;
    let v: &mut TrustRegionVectors<OBS, H, ACT> =
        vectors.as_deref_mut().ok_or(UpdateError::Workspace {
            field: "trust_region.vectors",
            needed: 1,
            given: 0,
        })?;
    let (terms, sample_grads) = (&mut terms[..n], &mut sample_grads[..n]);
    let constrained = match objective.constrained_cost() {
        Some(i) if i >= M => {
            return Err(UpdateError::Config {
                field: "constrained_cost",
            });
        }
        other => other,
    };
    copy(&mut v.theta_old, policy);

    // 1–2: surrogates and gradients at θ_old.
    let objective_loss: &dyn Objective<M> = objective;
    let before = evaluate(
        kernels,
        policy,
        old_log_std,
        objective_loss,
        samples,
        costs,
        config,
        terms,
        sample_grads,
        &mut v.tile,
        &mut v.cache,
    );
    gradients(
        kernels,
        policy,
        samples,
        terms,
        sample_grads,
        constrained,
        config,
        v,
    );

    // 3: directions and products, with the Fisher at θ_old.
    let fisher_n = settings.fisher_samples(n);
    gather_strided(samples, settings.fvp_sample_freq, fisher_n, fisher_inputs);
    let fisher = Fisher::new_with(
        kernels,
        policy,
        fisher_inputs,
        fisher_n,
        settings.damping,
        fisher_caches,
    )
    .map_err(|e| match e {
        FisherError::Empty => UpdateError::Empty,
        FisherError::Damping => UpdateError::Config { field: "damping" },
        FisherError::Workspace { needed, given, .. } => UpdateError::Workspace {
            field: "trust_region.fisher_inputs",
            needed,
            given,
        },
    })?;
    let reward_cg = conjugate_gradient(
        |d, out| fisher.apply(d, out),
        &v.reward_grad,
        &mut v.reward_direction,
        &mut v.cg,
        &settings.cg,
    );
    let q = dot(&v.reward_grad, &v.reward_direction);
    let (inputs, cost_cg) = match constrained {
        None => (
            StepInputs {
                products: Products { q, r: 0.0, s: 0.0 },
                constraint: 0.0,
                cost_grad_sq: 0.0,
            },
            None,
        ),
        Some(i) => {
            let report = conjugate_gradient(
                |d, out| fisher.apply(d, out),
                &v.cost_grad,
                &mut v.cost_direction,
                &mut v.cg,
                &settings.cg,
            );
            let products = Products {
                q,
                r: dot(&v.reward_grad, &v.cost_direction),
                s: dot(&v.cost_grad, &v.cost_direction),
            };
            // J_c and b are per episode, bᵀx per step: H bridges them (StepInputs::constraint).
            let constraint = (costs.episode_cost[i] - costs.limit[i]) / costs.horizon;
            let inputs = StepInputs {
                products,
                constraint,
                cost_grad_sq: dot(&v.cost_grad, &v.cost_grad),
            };
            (inputs, Some(report))
        }
    };

    // 4: the method's plan.
    let plan = objective.plan(&inputs);
    plan.coefficients
        .combine(&v.reward_direction, &v.cost_direction, &mut v.step);

    // 5: the line search; every trial starts again from θ_old.
    let mut last = before;
    let line_search = if plan.coefficients.is_finite() {
        backtrack(&settings.backtracking, &plan.acceptance, |fraction| {
            copy(policy, &v.theta_old);
            axpy(policy, fraction, &v.step);
            clamp_log_std(policy, config);
            last = evaluate(
                kernels,
                policy,
                old_log_std,
                objective_loss,
                samples,
                costs,
                config,
                terms,
                sample_grads,
                &mut v.tile,
                &mut v.cache,
            );
            Trial {
                kl: last.kl,
                reward_improvement: before.loss.loss - last.loss.loss,
                cost_change: constrained.map_or(0.0, |i| {
                    last.loss.cost_surrogate[i] - before.loss.cost_surrogate[i]
                }),
            }
        })
    } else {
        LineSearch::Rejected { last: None }
    };
    let at = match line_search {
        LineSearch::Accepted { .. } => last,
        LineSearch::Rejected { .. } => {
            copy(policy, &v.theta_old);
            before
        }
    };
    Ok(TrustRegionStep {
        loss: at.loss,
        kl: at.kl,
        report: TrustRegionReport {
            inputs,
            plan,
            reward_cg,
            cost_cg,
            line_search,
        },
    })
}

/// The terms of every sample at `policy`, tile by tile, then the objective's loss of the whole
/// batch at ε = ∞ (its per-sample derivatives into `sample_grads`), and the batch-mean KL summed
/// in sample order in f64.
#[allow(clippy::too_many_arguments)]
fn evaluate<K: Kernels, const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    kernels: &K,
    policy: &GaussianPolicy<OBS, H, ACT>,
    old_log_std: &[f32; ACT],
    objective: &dyn Objective<M>,
    samples: &[Sample<OBS, ACT, M>],
    costs: &CostEstimate<M>,
    config: &UpdateConfig,
    terms: &mut [SampleTerms<M>],
    sample_grads: &mut [SampleGrad],
    tile: &mut Tile<OBS>,
    cache: &mut MlpCache<H, ACT>,
) -> Evaluation<M> {
    let kl_terms = KlTerms::new(old_log_std, &policy.log_std);
    let mut kl_sum = 0.0f64;
    for_each_tile(samples, tile, |start, chunk, tile| {
        policy.mean.forward_tile_with(kernels, tile, cache);
        for (t, s) in chunk.iter().enumerate() {
            let mean: [f32; ACT] = core::array::from_fn(|a| cache.y[a][t]);
            let kl = kl_terms.kl(&s.mean, &mean);
            kl_sum += kl as f64;
            terms[start + t] = SampleTerms {
                log_ratio: log_prob(&mean, &policy.log_std, &s.action) - s.log_prob,
                kl,
                reward_advantage: s.reward_advantage,
                cost_advantage: s.cost_advantage,
            };
        }
    });
    // ε = ∞: the trust region, not the clip, bounds the step.
    let mut loss = objective.policy_loss(costs, terms, f32::INFINITY, sample_grads);
    loss.loss -= config.entropy_coef * policy.entropy();
    Evaluation {
        loss,
        kl: (kl_sum / samples.len() as f64) as f32,
    }
}

/// `g = ∇L` into `v.reward_grad` and, for a constrained cost `i`, `b = ∇L_ci` into
/// `v.cost_grad`, at `policy`, from the terms and loss derivatives [`evaluate`] left there.
#[allow(clippy::too_many_arguments)]
fn gradients<K: Kernels, const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    kernels: &K,
    policy: &GaussianPolicy<OBS, H, ACT>,
    samples: &[Sample<OBS, ACT, M>],
    terms: &[SampleTerms<M>],
    sample_grads: &[SampleGrad],
    constrained: Option<usize>,
    config: &UpdateConfig,
    v: &mut TrustRegionVectors<OBS, H, ACT>,
) {
    let TrustRegionVectors {
        reward_grad,
        cost_grad,
        tile,
        cache,
        ..
    } = v;
    reward_grad.set_zero();
    cost_grad.set_zero();
    let inv_n = 1.0 / samples.len() as f32;
    for_each_tile(samples, tile, |start, chunk, tile| {
        policy.mean.forward_tile_with(kernels, tile, cache);
        let mut dg = [[0.0; TILE]; ACT];
        let mut db = [[0.0; TILE]; ACT];
        for (t, s) in chunk.iter().enumerate() {
            let k = start + t;
            let mean: [f32; ACT] = core::array::from_fn(|a| cache.y[a][t]);
            let (d_mean, d_log_std) = log_prob_grad(&mean, &policy.log_std, &s.action);
            // ∂L/∂ln π = −∂loss/∂ln π.
            let wg = -sample_grads[k].log_prob;
            for a in 0..ACT {
                dg[a][t] = wg * d_mean[a];
                reward_grad.log_std[a] += wg * d_log_std[a];
            }
            if let Some(i) = constrained {
                // ∂(mean_t r_t A^ci_t)/∂ln π_t = r_t A^ci_t / N.
                let wb = ratio(terms[k].log_ratio) * s.cost_advantage[i] * inv_n;
                for a in 0..ACT {
                    db[a][t] = wb * d_mean[a];
                    cost_grad.log_std[a] += wb * d_log_std[a];
                }
            }
        }
        let len = chunk.len();
        let net = &policy.mean;
        net.backward_tile_with(kernels, tile, cache, &dg, len, &mut reward_grad.mean, None);
        if constrained.is_some() {
            net.backward_tile_with(kernels, tile, cache, &db, len, &mut cost_grad.mean, None);
        }
    });
    // The entropy bonus c_H·H(π) is part of L: ∂H/∂log_std_j = 1.
    for g in reward_grad.log_std.iter_mut() {
        *g += config.entropy_coef;
    }
    // Bounds that pin the log-std make it a constant, not a parameter of the step: the Fisher is
    // block-diagonal, so zero entries here keep the directions, and the step, off it. (Leaving
    // them in would spend the KL budget, and the linearised constraint, on a change the
    // projection onto the bounds then undoes.)
    if config.log_std_min == config.log_std_max {
        reward_grad.log_std = [0.0; ACT];
        cost_grad.log_std = [0.0; ACT];
    }
}

/// Calls `f(start, chunk, tile)` for the batch's consecutive chunks of [`TILE`] samples, in
/// order, with their observations gathered into `tile`.
fn for_each_tile<const OBS: usize, const ACT: usize, const M: usize>(
    samples: &[Sample<OBS, ACT, M>],
    tile: &mut Tile<OBS>,
    mut f: impl FnMut(usize, &[Sample<OBS, ACT, M>], &Tile<OBS>),
) {
    let mut index = [0u32; TILE];
    for (j, chunk) in samples.chunks(TILE).enumerate() {
        let start = j * TILE;
        for (t, slot) in index.iter_mut().enumerate().take(chunk.len()) {
            *slot = (start + t) as u32;
        }
        gather(samples, &index[..chunk.len()], tile);
        f(start, chunk, tile);
    }
}

/// The observations of samples `0, stride, 2·stride, …` (`count` of them) into `tiles`.
fn gather_strided<const OBS: usize, const ACT: usize, const M: usize>(
    samples: &[Sample<OBS, ACT, M>],
    stride: usize,
    count: usize,
    tiles: &mut [Tile<OBS>],
) {
    let mut index = [0u32; TILE];
    for (j, x) in tiles.iter_mut().take(count.div_ceil(TILE)).enumerate() {
        let first = j * TILE;
        let len = (count - first).min(TILE);
        for (t, slot) in index.iter_mut().enumerate().take(len) {
            *slot = ((first + t) * stride) as u32;
        }
        gather(samples, &index[..len], x);
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::vec;
    use std::vec::Vec;

    use super::*;
    use crate::agent::{Agent, AgentConfig};
    use crate::nn::{Mlp, PORTABLE};
    use crate::objective::{
        Cpo, LagrangianConfig, Pcpo, StateError, StateReader, StateWriter, TrpoLagrangian,
    };
    use crate::rng::Rng;
    use crate::rollout::normalize_advantages;
    use crate::trust_region::test_support::{flatten, mean_kl};
    use crate::trust_region::{CpoCase, TrustRegionConfig};
    use crate::update::{TrustRegionStorage, WorkspaceBuf, WorkspaceStorage, tiles_for, update};

    const OBS: usize = 3;
    const H: usize = 8;
    const ACT: usize = 2;
    /// Three tiles, the last partly filled.
    const N: usize = 40;
    const P: usize = Mlp::<OBS, H, ACT>::PARAMS + ACT;
    type TestAgent = Agent<OBS, H, ACT, 1>;

    /// An agent and a batch drawn from its own policy (the behaviour policy is `θ_old`, as in
    /// training), with advantages that reward moving the mean along one direction and charge
    /// cost for another, plus noise.
    fn fixture(seed: u64) -> (TestAgent, Vec<Sample<OBS, ACT, 1>>) {
        let agent = Agent::new(
            &AgentConfig {
                policy_output_gain: 1.0,
                ..Default::default()
            },
            seed,
        );
        let mut rng = Rng::new(seed + 100);
        let mut samples = vec![Sample::ZERO; N];
        for s in samples.iter_mut() {
            s.obs = core::array::from_fn(|_| rng.normal());
            let (a, mean, lp) = agent.policy.sample(&s.obs, &mut rng);
            (s.action, s.mean, s.log_prob) = (a, mean, lp);
            let d = [a[0] - mean[0], a[1] - mean[1]];
            s.reward_advantage = d[0] + 0.5 * d[1] + 0.3 * rng.normal();
            s.cost_advantage = [d[0] - d[1] + 0.3 * rng.normal()];
            s.reward_return = rng.normal();
            s.cost_return = [rng.normal()];
        }
        normalize_advantages(&mut samples);
        (agent, samples)
    }

    fn config() -> UpdateConfig {
        UpdateConfig {
            epochs: 2,
            minibatch: 8,
            ..Default::default()
        }
    }

    fn costs(episode_cost: f32) -> CostEstimate<1> {
        CostEstimate {
            episode_cost: [episode_cost],
            limit: [1.0],
            horizon: 1.0,
        }
    }

    fn trpo_lag(lambda_init: f32) -> TrpoLagrangian<1> {
        let lagrangian = LagrangianConfig {
            lambda_init,
            ..Default::default()
        };
        TrpoLagrangian::new(lagrangian, TrustRegionConfig::trpo(ACT)).unwrap()
    }

    /// Every sample's observation, in tiles (for the f64 KL oracle).
    fn batch_tiles(samples: &[Sample<OBS, ACT, 1>]) -> Vec<Tile<OBS>> {
        let mut tiles = vec![[[0.0; TILE]; OBS]; tiles_for(samples.len())];
        let order: Vec<u32> = (0..samples.len() as u32).collect();
        for (chunk, x) in order.chunks(TILE).zip(tiles.iter_mut()) {
            gather(samples, chunk, x);
        }
        tiles
    }

    fn bits(policy: &GaussianPolicy<OBS, H, ACT>) -> Vec<u32> {
        let mut out = Vec::new();
        policy.visit(&mut |s| out.extend(s.iter().map(|v| v.to_bits())));
        out
    }

    /// One update of `objective` on the fixture, with `Vec` memory.
    fn run(
        objective: &mut dyn Objective<1>,
        agent: &mut TestAgent,
        samples: &[Sample<OBS, ACT, 1>],
        costs: &CostEstimate<1>,
    ) -> crate::update::UpdateStats<1> {
        let mut memory = WorkspaceBuf::<OBS, H, ACT, 1>::for_objective(N, 8, objective);
        update(
            agent,
            objective,
            samples,
            costs,
            &config(),
            &mut Rng::new(5),
            &mut memory.workspace(),
        )
        .unwrap()
    }

    /// `g` and `b` against central differences of `L = −loss` and `L_c` (both through
    /// [`evaluate`]) in every parameter, with λ mixing the advantages and an entropy bonus.
    #[test]
    fn gradients_match_central_differences_of_the_surrogates() {
        let (agent, samples) = fixture(1);
        let objective = trpo_lag(0.7);
        let costs = costs(2.0);
        let config = UpdateConfig {
            entropy_coef: 0.05,
            ..config()
        };
        let mut terms = vec![SampleTerms::default(); N];
        let mut grads = vec![SampleGrad::default(); N];
        let mut v = std::boxed::Box::new(TrustRegionVectors::<OBS, H, ACT>::new());
        let old = agent.policy.log_std;
        let at = |policy: &GaussianPolicy<OBS, H, ACT>,
                  terms: &mut [SampleTerms<1>],
                  grads: &mut [SampleGrad],
                  v: &mut TrustRegionVectors<OBS, H, ACT>| {
            let e = evaluate(
                &PORTABLE,
                policy,
                &old,
                &objective,
                &samples,
                &costs,
                &config,
                terms,
                grads,
                &mut v.tile,
                &mut v.cache,
            );
            (-e.loss.loss as f64, e.loss.cost_surrogate[0] as f64)
        };
        at(&agent.policy, &mut terms, &mut grads, &mut v);
        gradients(
            &PORTABLE,
            &agent.policy,
            &samples,
            &terms,
            &grads,
            Some(0),
            &config,
            &mut v,
        );
        let g: [f64; P] = flatten(&v.reward_grad);
        let b: [f64; P] = flatten(&v.cost_grad);
        let h = 1e-3f32;
        for p in 0..P {
            let mut shifted = |delta: f32| {
                let mut q = agent.policy.clone();
                let mut idx = 0;
                q.visit_mut(&mut |s| {
                    for x in s.iter_mut() {
                        if idx == p {
                            *x += delta;
                        }
                        idx += 1;
                    }
                });
                at(&q, &mut terms, &mut grads, &mut v)
            };
            let (up, down) = (shifted(h), shifted(-h));
            let numeric = [
                (up.0 - down.0) / (2.0 * h as f64),
                (up.1 - down.1) / (2.0 * h as f64),
            ];
            for (analytic, numeric) in [(g[p], numeric[0]), (b[p], numeric[1])] {
                let err = (analytic - numeric).abs() / (1.0 + numeric.abs());
                assert!(
                    err < 3e-3,
                    "param {p}: analytic {analytic} numeric {numeric}"
                );
            }
        }
    }

    /// Each method, feasible and violated: the line search accepts a step, the policy moves, and
    /// the batch KL at the new policy — the step's own figure and an f64 oracle that shares no
    /// code with it — is within δ. TRPO and feasible CPO also did not lower their surrogate.
    #[test]
    fn accepted_steps_stay_within_the_trust_region() {
        for episode_cost in [0.5f32, 1.5] {
            let mut objectives: [(std::boxed::Box<dyn Objective<1>>, f32); 3] = [
                (
                    std::boxed::Box::new(trpo_lag(0.3)),
                    TrustRegionConfig::trpo(ACT).max_kl,
                ),
                (
                    std::boxed::Box::new(Cpo::<1>::new(TrustRegionConfig::cpo(ACT)).unwrap()),
                    TrustRegionConfig::cpo(ACT).max_kl,
                ),
                (
                    std::boxed::Box::new(Pcpo::<1>::new(TrustRegionConfig::pcpo(ACT)).unwrap()),
                    TrustRegionConfig::pcpo(ACT).max_kl,
                ),
            ];
            for (objective, max_kl) in objectives.iter_mut() {
                let (mut agent, samples) = fixture(2);
                let old = agent.policy.clone();
                let stats = run(&mut **objective, &mut agent, &samples, &costs(episode_cost));
                let report = stats.trust_region.expect("a trust-region step");
                let name = objective.name();
                let LineSearch::Accepted { trial, .. } = report.line_search else {
                    panic!("{name}, J_c {episode_cost}: rejected {report:?}");
                };
                assert_ne!(bits(&agent.policy), bits(&old), "{name}");
                assert!(
                    trial.kl <= *max_kl && stats.kl == trial.kl,
                    "{name}: {trial:?}"
                );
                let oracle = mean_kl::<OBS, H, ACT>(
                    &flatten::<_, P>(&old),
                    &flatten::<_, P>(&agent.policy),
                    &batch_tiles(&samples),
                    N,
                );
                assert!(
                    oracle <= *max_kl as f64 * (1.0 + 1e-4) && oracle > 1e-3 * *max_kl as f64,
                    "{name}: oracle KL {oracle} vs δ {max_kl}"
                );
                // The step measured the KL it was bounded by correctly.
                assert!(
                    (trial.kl as f64 - oracle).abs() <= 1e-3 * oracle,
                    "{name}: step's KL {} vs oracle {oracle}",
                    trial.kl
                );
                let feasible_cpo = report.plan.cpo_case.is_some_and(|c| c.number() > 1);
                if name == "trpo-lag" || feasible_cpo {
                    assert!(trial.reward_improvement >= 0.0, "{name}: {trial:?}");
                }
                assert!(stats.policy_loss.is_finite() && stats.reward_critic_loss.is_finite());
            }
        }
    }

    /// A trust-region method whose line search can accept nothing: CPO with a negative radius
    /// in its checks.
    struct NeverAccepts(Cpo<1>);

    impl Objective<1> for NeverAccepts {
        fn name(&self) -> &'static str {
            "never"
        }
        fn policy_loss(
            &self,
            costs: &CostEstimate<1>,
            samples: &[SampleTerms<1>],
            clip: f32,
            grads: &mut [SampleGrad],
        ) -> PolicyLoss<1> {
            self.0.policy_loss(costs, samples, clip, grads)
        }
        fn metrics(&self, _: &mut dyn FnMut(&'static str, &[f32])) {}
        fn save_state(&self, _: &mut StateWriter<'_>) -> Result<(), StateError> {
            Ok(())
        }
        fn load_state(&mut self, _: &mut StateReader<'_>) -> Result<(), StateError> {
            Ok(())
        }
        fn trust_region(&self) -> Option<&dyn TrustRegionObjective<1>> {
            Some(self)
        }
    }

    impl TrustRegionObjective<1> for NeverAccepts {
        fn trust_region_config(&self) -> &TrustRegionConfig {
            self.0.trust_region_config()
        }
        fn constrained_cost(&self) -> Option<usize> {
            self.0.constrained_cost()
        }
        fn plan(&self, inputs: &StepInputs) -> StepPlan {
            let mut plan = self.0.plan(inputs);
            plan.acceptance.max_kl = -1.0;
            plan
        }
    }

    /// Every fraction rejected: the policy is `θ_old` to the bit, the critics still trained, and
    /// the statistics are those of `θ_old`.
    #[test]
    fn a_failed_line_search_restores_theta_bit_for_bit() {
        let (mut agent, samples) = fixture(3);
        let before = agent.clone();
        let mut objective = NeverAccepts(Cpo::new(TrustRegionConfig::cpo(ACT)).unwrap());
        let stats = run(&mut objective, &mut agent, &samples, &costs(0.5));
        let report = stats.trust_region.unwrap();
        assert!(
            matches!(report.line_search, LineSearch::Rejected { last: Some(t) } if t.kl > 0.0),
            "{report:?}"
        );
        assert!(!report.accepted());
        assert_eq!(bits(&agent.policy), bits(&before.policy));
        assert_eq!(agent.policy_opt, before.policy_opt);
        assert_ne!(agent.reward_critic, before.reward_critic);
        assert!(stats.kl.abs() < 1e-6, "KL at θ_old: {}", stats.kl);
    }

    /// Far above the limit (490 per episode of H = 10 steps: c = 49 per step, against a trust
    /// region that can lower the cost surrogate by ~√(2δs)), CPO takes the recovery step
    /// `−√(2δ/s)·F⁻¹b`: no reward direction, the cost surrogate falls, the reward need not
    /// improve. Far below it, the constraint is inactive and the step is TRPO's.
    #[test]
    fn cpo_recovers_when_infeasible_and_is_trpo_when_inactive() {
        let config = TrustRegionConfig::cpo(ACT);
        let episodic = |episode_cost| CostEstimate {
            episode_cost: [episode_cost],
            limit: [10.0],
            horizon: 10.0,
        };
        let (mut agent, samples) = fixture(4);
        let stats = run(
            &mut Cpo::<1>::new(config).unwrap(),
            &mut agent,
            &samples,
            &episodic(500.0),
        );
        let report = stats.trust_region.unwrap();
        // The episodic gap on the scale of the per-step surrogate.
        assert_eq!(report.inputs.constraint, 49.0);
        assert_eq!(report.plan.cpo_case, Some(CpoCase::InfeasibleRecovery));
        assert_eq!(report.plan.coefficients.reward, 0.0);
        assert!(report.plan.coefficients.cost < 0.0);
        assert!(!report.plan.acceptance.require_improvement);
        let LineSearch::Accepted { trial, .. } = report.line_search else {
            panic!("{report:?}");
        };
        assert!(
            trial.cost_change < 0.0 && trial.kl <= config.max_kl,
            "{trial:?}"
        );

        let (mut agent, samples) = fixture(4);
        let stats = run(
            &mut Cpo::<1>::new(config).unwrap(),
            &mut agent,
            &samples,
            &episodic(0.0),
        );
        let report = stats.trust_region.unwrap();
        assert_eq!(report.inputs.constraint, -1.0);
        assert_eq!(report.plan.cpo_case, Some(CpoCase::Inactive));
        assert_eq!(report.plan.coefficients.cost, 0.0);
        assert!(report.accepted());
    }

    /// The device's fixed-size storage gives the step of the `Vec` storage, bit for bit; the
    /// Fisher sees every third sample when `fvp_sample_freq = 3`; a workspace without
    /// trust-region memory is refused, naming the slice.
    #[test]
    fn storage_kinds_subsampling_and_missing_memory() {
        let mut config = TrustRegionConfig::cpo(ACT);
        config.fvp_sample_freq = 3;
        let costs = costs(0.9);
        let (mut a, samples) = fixture(5);
        let mut b = a.clone();
        run(
            &mut Cpo::<1>::new(config).unwrap(),
            &mut a,
            &samples,
            &costs,
        );

        const FT: usize = tiles_for(N.div_ceil(3));
        let mut storage = std::boxed::Box::new(WorkspaceStorage::<OBS, H, ACT, 1, N, 8, 1>::new());
        let mut tr = std::boxed::Box::new(TrustRegionStorage::<OBS, H, ACT, 1, N, FT>::new());
        let mut work = storage.workspace();
        work.trust_region = tr.work();
        update(
            &mut b,
            &mut Cpo::<1>::new(config).unwrap(),
            &samples,
            &costs,
            &self::config(),
            &mut Rng::new(5),
            &mut work,
        )
        .unwrap();
        assert_eq!(bits(&a.policy), bits(&b.policy));
        assert_eq!(a, b);
        let fisher = &work.trust_region.fisher_inputs;
        for j in 0..N.div_ceil(3) {
            for k in 0..OBS {
                assert_eq!(
                    fisher[j / TILE][k][j % TILE],
                    samples[3 * j].obs[k],
                    "sample {j}"
                );
            }
        }

        let mut bare = storage.workspace();
        let err = update(
            &mut b,
            &mut Cpo::<1>::new(config).unwrap(),
            &samples,
            &costs,
            &self::config(),
            &mut Rng::new(5),
            &mut bare,
        );
        assert_eq!(
            err,
            Err(UpdateError::Workspace {
                field: "trust_region.terms",
                needed: N,
                given: 0
            })
        );
    }
}
