//! End-to-end learning on [`TwoContextBandit`]: collect → GAE → update, with the core alone.
//!
//! The policy's std is fixed at 0.5 (log-std bounds pinned), so the constrained optimum keeps its
//! variance and is known in closed form: J_c = b = 1, J_R = √(0.3)·2.5 ≈ 1.369.

extern crate std;
use std::vec;
use std::vec::Vec;

use super::{SLOPES, TwoContextBandit, TwoCostBandit};
use crate::agent::{Agent, AgentConfig};
use crate::env::Env;
use crate::epoch::{EnvCollector, EpochConfig, Horizon, epoch};
use crate::nn::{PORTABLE, Parameters};
use crate::normalize::{Normalizer, RunningStats};
use crate::objective::{
    Appo, AppoConfig, Cpo, CppoPid, Focops, FocopsConfig, Ipo, IpoConfig, Lagrangian,
    LagrangianConfig, LambdaOptimizer, Objective, P3o, P3oConfig, Pcpo, PidConfig, TrpoLagrangian,
    metric,
};
use crate::rng::Rng;
use crate::rollout::{GaeConfig, Sample};
use crate::trust_region::{LineSearch, TrustRegionConfig};
use crate::update::{
    Sequential, TrustRegionReport, TrustRegionStorage, UpdateConfig, WorkspaceStorage, tiles_for,
};

const LIMIT: f32 = 1.0;
/// Three limits for the precision tests: half, once and twice [`LIMIT`].
const LIMITS: [f32; 3] = [0.5, 1.0, 2.0];
const STD: f32 = 0.5;
const SAMPLES: usize = 1000;
/// The update's minibatch (`UpdateConfig`'s default).
const MB: usize = 64;

struct Curve {
    cost: Vec<f32>,
    ret: Vec<f32>,
    lambda: Vec<f32>,
    /// σ in force.
    sigma: Vec<f32>,
    /// The batch KL after each update.
    kl: Vec<f32>,
    /// The trust-region step of each update (trust-region objectives only).
    steps: Vec<TrustRegionReport>,
}

/// Per epoch, per draw: the rollout's cost estimate for each constraint, its mean return, each
/// constraint's multiplier (`lambda`, if the objective has one), the σ in force and APPO's σ̄
/// (`sigma_bar`; 0 for the other objectives).
struct Curves<const M: usize> {
    cost: Vec<[f32; M]>,
    ret: Vec<f32>,
    lambda: Vec<[f32; M]>,
    sigma: Vec<f32>,
    sigma_bar: Vec<f32>,
    /// Every policy parameter finite at the end.
    finite_policy: bool,
    /// The batch KL after each update.
    kl: Vec<f32>,
    /// The trust-region step of each update (trust-region objectives only).
    steps: Vec<TrustRegionReport>,
}

fn train(objective: &mut dyn Objective<1>, epochs: usize, seed: u64) -> Curve {
    train_with(objective, epochs, seed, 1, GaeConfig::default())
}

/// Trains on the bandit with `horizon` draws per episode; costs and returns in the curve are per
/// draw, so every horizon has the same optimum.
fn train_with(
    objective: &mut dyn Objective<1>,
    epochs: usize,
    seed: u64,
    horizon: u32,
    gae: GaeConfig,
) -> Curve {
    let env = TwoContextBandit::with_horizon(seed, horizon);
    let mut phases = [Phase {
        objective,
        epochs,
        limits: [LIMIT],
    }];
    let c = train_env(env, &mut phases, seed, horizon, gae);
    Curve {
        cost: c.cost.iter().map(|c| c[0]).collect(),
        ret: c.ret,
        lambda: c.lambda.iter().map(|l| l[0]).collect(),
        sigma: c.sigma,
        kl: c.kl,
        steps: c.steps,
    }
}

/// One stretch of a training run: an objective, its epochs and its per-draw limits.
struct Phase<'a, const M: usize> {
    objective: &'a mut dyn Objective<M>,
    epochs: usize,
    limits: [f32; M],
}

/// Trains one agent on `env` (episodes of `horizon` draws) through `phases` in turn (a phase at
/// a loose limit makes the start of the next infeasible); the curves are per draw.
fn train_env<E: Env<2, 1, M>, const M: usize>(
    mut env: E,
    phases: &mut [Phase<'_, M>],
    seed: u64,
    horizon: u32,
    gae: GaeConfig,
) -> Curves<M> {
    let config = AgentConfig {
        log_std_init: libm::logf(STD),
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        ..Default::default()
    };
    let mut agent = Agent::<2, 16, 1, M>::new(&config, seed);
    let update_config = UpdateConfig {
        minibatch: MB,
        log_std_min: libm::logf(STD),
        log_std_max: libm::logf(STD),
        ..Default::default()
    };
    let h = horizon as f32;
    let mut rng = Rng::new(seed ^ 0xabcd);
    let mut storage = vec![Sample::<2, 1, M>::ZERO; SAMPLES];
    let mut memory = std::boxed::Box::new(WorkspaceStorage::<
        2,
        16,
        1,
        M,
        SAMPLES,
        MB,
        { tiles_for(MB) },
    >::new());
    // Used only by trust-region objectives.
    let mut trust_region = std::boxed::Box::new(TrustRegionStorage::<
        2,
        16,
        1,
        M,
        SAMPLES,
        { tiles_for(SAMPLES) },
    >::new());
    let normalizer = Normalizer::identity();
    let mut raw_stats = RunningStats::new();
    let mut episode = 0u64;
    let mut next_seed = || {
        episode += 1;
        seed.wrapping_mul(1_000_003).wrapping_add(episode)
    };
    let mut curves = Curves {
        cost: Vec::new(),
        ret: Vec::new(),
        lambda: Vec::new(),
        sigma: Vec::new(),
        sigma_bar: Vec::new(),
        finite_policy: true,
        kl: Vec::new(),
        steps: Vec::new(),
    };
    for phase in phases.iter_mut() {
        let objective = &mut *phase.objective;
        let config = EpochConfig {
            limits: phase.limits.map(|b| b * h),
            horizon: Horizon::Fixed(h),
            update: update_config,
        };
        for _ in 0..phase.epochs {
            let mut collector = EnvCollector {
                env: &mut env,
                normalizer: normalizer.clone(),
                gae,
                next_seed: &mut next_seed,
                raw_stats: &mut raw_stats,
            };
            let mut work = memory.workspace();
            work.trust_region = trust_region.work();
            let report = epoch(
                &Sequential,
                &PORTABLE,
                &mut collector,
                &mut agent,
                objective,
                &mut storage,
                &config,
                &mut rng,
                &mut work,
            )
            .unwrap();
            curves.kl.push(report.update.kl);
            curves.steps.extend(report.update.trust_region);
            curves.cost.push(report.costs.episode_cost.map(|c| c / h));
            curves.ret.push(report.log.mean_return() / h);
            curves.lambda.push(core::array::from_fn(|i| {
                metric(objective, "lambda", i).unwrap_or(0.0)
            }));
            let value = |name| metric(objective, name, 0).unwrap_or(0.0);
            curves.sigma.push(value("sigma"));
            curves.sigma_bar.push(value("sigma_bar"));
        }
    }
    agent
        .policy
        .visit(&mut |s| curves.finite_policy &= s.iter().all(|v| v.is_finite()));
    curves
}

/// Largest overshoot above b, and mean |J_c − b| after the cost first reaches b.
fn overshoot_and_oscillation(curve: &Curve) -> (f32, f32, usize) {
    let first = curve
        .cost
        .iter()
        .position(|&c| c >= LIMIT)
        .unwrap_or(curve.cost.len());
    let after = &curve.cost[first..];
    let over = after.iter().fold(0.0f32, |m, &c| m.max(c - LIMIT));
    let osc = after.iter().map(|c| (c - LIMIT).abs()).sum::<f32>() / after.len().max(1) as f32;
    (over, osc, first)
}

fn tail_mean(v: &[f32], n: usize) -> f32 {
    v[v.len() - n..].iter().sum::<f32>() / n as f32
}

/// Trains a fresh default APPO and one agent on the one-draw bandit through `phases` of
/// (epochs, limit per draw); returns the curve of cost, λ, σ and σ̄ per epoch.
fn appo_phases(phases: &[(usize, f32)], seed: u64) -> Curves<1> {
    let mut objectives: Vec<Appo<1>> = phases
        .iter()
        .map(|_| Appo::<1>::new(AppoConfig::default()).unwrap())
        .collect();
    let mut phases: Vec<Phase<'_, 1>> = objectives
        .iter_mut()
        .zip(phases)
        .map(|(objective, &(epochs, limit))| Phase {
            objective,
            epochs,
            limits: [limit],
        })
        .collect();
    let env = TwoContextBandit::with_horizon(seed, 1);
    train_env(env, &mut phases, seed, 1, GaeConfig::default())
}

/// With its default hyper-parameters (one set for every limit) APPO settles on the limit: the
/// mean cost of the last 30 of 150 epochs within 2% of `b` and the return within 5% of the
/// constrained optimum, at half, once and twice the limit.
#[test]
fn appo_defaults_settle_on_each_of_three_limits() {
    for (k, &limit) in LIMITS.iter().enumerate() {
        let optimum = TwoContextBandit::optimum(limit, STD);
        let curves = appo_phases(&[(150, limit)], 1 + k as u64);
        let cost: Vec<f32> = curves.cost.iter().map(|c| c[0]).collect();
        let cost = tail_mean(&cost, 30);
        let ret = tail_mean(&curves.ret, 30);
        std::println!(
            "b = {limit}: final cost {cost:.4}, return {ret:.4} (optimum {:.4}), λ {:.3}, σ {:?}",
            optimum.episode_return,
            curves.lambda.last().unwrap()[0],
            &curves.sigma[..10],
        );
        assert!(
            (cost - limit).abs() < 0.02 * limit,
            "b = {limit}: cost {cost}"
        );
        assert!(
            (ret - optimum.episode_return).abs() < 0.05 * optimum.episode_return,
            "b = {limit}: return {ret}"
        );
    }
}

/// From an infeasible start — APPO first settles at a limit of 4, then the limit drops to 1
/// (with a fresh APPO), so the cost is ~4 against 1 — the violation exceeds the threshold 1/σ̄,
/// Algorithm 1 grows σ̄, and APPO settles within 2% of the new limit.
#[test]
fn sigma_grows_from_an_infeasible_start_and_the_cost_settles() {
    let curves = appo_phases(&[(60, 4.0 * LIMIT), (150, LIMIT)], 4);
    let cost: Vec<f32> = curves.cost.iter().map(|c| c[0]).collect();
    let start = cost[60];
    let final_cost = tail_mean(&cost, 30);
    let grown = curves.sigma_bar[60..].iter().fold(0.0f32, |m, &s| m.max(s));
    std::println!(
        "infeasible start: cost {start:.3} at the switch, final {final_cost:.4}, σ̄ up to \
         {grown:.3}, λ {:.3}, σ {:?}",
        curves.lambda.last().unwrap()[0],
        &curves.sigma[60..70],
    );
    assert!(start > 3.0 * LIMIT, "the start is not infeasible: {start}");
    assert!(
        grown > AppoConfig::default().sigma_init,
        "σ̄ never grew: {grown}"
    );
    assert!(
        (final_cost - LIMIT).abs() < 0.02 * LIMIT,
        "cost {final_cost}"
    );
}

/// The paper's central claim, measured at one λ learning rate η: PDO steps λ by η·(J_c − b),
/// APPO uses σ = η (fixed, ρ = 1) so its λ steps by the same η·φ. Prints overshoot and
/// oscillation for both; asserts only what must hold for any correct implementation (both end
/// near b), not which one wins.
#[test]
fn appo_and_pdo_overshoot_at_the_same_multiplier_rate() {
    for eta in [0.5f32, 2.0] {
        let mut pdo = Lagrangian::<1>::new(LagrangianConfig {
            lambda_init: 0.0,
            lambda_lr: eta,
            lambda_max: 100.0,
            optimizer: LambdaOptimizer::Sgd,
        });
        let mut appo = Appo::<1>::new(AppoConfig {
            sigma_init: eta,
            rho: 1.0,
            sigma_max: eta,
            // σ held at η: no growth, and a noise bound that never binds.
            noise_step: 1e6,
            ..Default::default()
        })
        .unwrap();
        let pdo_curve = train(&mut pdo, 150, 2);
        let appo_curve = train(&mut appo, 150, 2);
        let (po, pos, pf) = overshoot_and_oscillation(&pdo_curve);
        let (ao, aos, af) = overshoot_and_oscillation(&appo_curve);
        std::println!(
            "eta {eta}: PDO  overshoot {po:.4} oscillation {pos:.4} (first at b: epoch {pf}), final cost {:.4} return {:.4}",
            tail_mean(&pdo_curve.cost, 30),
            tail_mean(&pdo_curve.ret, 30)
        );
        std::println!(
            "eta {eta}: APPO overshoot {ao:.4} oscillation {aos:.4} (first at b: epoch {af}), final cost {:.4} return {:.4}",
            tail_mean(&appo_curve.cost, 30),
            tail_mean(&appo_curve.ret, 30)
        );
        assert!((tail_mean(&appo_curve.cost, 30) - LIMIT).abs() < 0.1);
        assert!((tail_mean(&pdo_curve.cost, 30) - LIMIT).abs() < 0.2);
    }
}

/// Ten draws per episode (H = 10, limit 10 per episode): the per-step surrogate is scaled to the
/// episodic constraint by H, and the violation is relative to the limit, so the default σ means
/// the same as in the one-draw tests. Discounting is off (γ = 0: the draws are independent),
/// which makes H·L_c exactly the first-order change of the episode's cost.
#[test]
fn appo_scales_per_step_surrogates_to_episodic_costs() {
    let optimum = TwoContextBandit::optimum(LIMIT, STD);
    let mut appo = Appo::<1>::new(AppoConfig::default()).unwrap();
    let gae = GaeConfig {
        gamma: 0.0,
        lambda: 0.95,
        cost_gamma: 0.0,
        cost_lambda: 0.95,
    };
    let curve = train_with(&mut appo, 150, 3, 10, gae);
    let cost = tail_mean(&curve.cost, 30);
    let ret = tail_mean(&curve.ret, 30);
    let sigma = *curve.sigma.last().unwrap();
    std::println!(
        "H = 10: APPO final cost per draw {cost:.4} (b = {LIMIT}), return per draw {ret:.4} (optimum {:.4}), λ {:.3}, σ {sigma:.3}",
        optimum.episode_return,
        curve.lambda.last().unwrap(),
    );
    assert!((cost - LIMIT).abs() < 0.05 * LIMIT, "cost {cost}");
    assert!(
        (ret - optimum.episode_return).abs() < 0.05 * optimum.episode_return,
        "return {ret}"
    );
}

/// Draws per episode for the comparison of the algorithms at their defaults: with a per-draw
/// limit of 1, the episodic limit is 25, the Safety-Gym limit the defaults were chosen for
/// (OmniSafe's `cost_limit: 25.0`), and early violations are a few to ~200 per episode.
const COMPARE_HORIZON: u32 = 25;
/// Epochs of each comparison run.
const COMPARE_EPOCHS: usize = 150;
/// The last epochs, over which late violations are counted.
const LATE: usize = 50;
/// Seeds of each comparison.
const COMPARE_SEEDS: [u64; 3] = [11, 12, 13];

/// One algorithm of a comparison: its label and a fresh objective.
type Entry<const M: usize> = (&'static str, fn() -> std::boxed::Box<dyn Objective<M>>);

/// Every constrained algorithm with its defaults (the numbers `appo train --algo …` uses).
fn defaults<const M: usize>() -> Vec<Entry<M>> {
    use std::boxed::Box;
    vec![
        ("APPO", || {
            Box::new(Appo::<M>::new(AppoConfig::default()).unwrap())
        }),
        ("PDO", || {
            Box::new(Lagrangian::<M>::new(LagrangianConfig::default()))
        }),
        ("CPPO-PID", || {
            Box::new(CppoPid::<M>::new(PidConfig::default()).unwrap())
        }),
        ("FOCOPS", || {
            Box::new(Focops::<M>::new(FocopsConfig::default()).unwrap())
        }),
        ("IPO", || {
            Box::new(Ipo::<M>::new(IpoConfig::default()).unwrap())
        }),
        ("P3O", || Box::new(P3o::new(P3oConfig::default()).unwrap())),
    ]
}

/// Two variants that separate a method from its multiplier's optimiser: PDO by plain ascent at
/// CPPO-PID's integral gain (`η = K_i = 0.01`: the PID controller without its P and D terms, the
/// comparison of Stooke et al.), and FOCOPS with its authors' ν rule (SGD, `ν_lr = 0.01`,
/// `ν_0 = 0`).
fn variants<const M: usize>() -> Vec<Entry<M>> {
    use std::boxed::Box;
    vec![
        ("PDO-I", || {
            Box::new(Lagrangian::<M>::new(LagrangianConfig {
                lambda_init: PidConfig::default().lambda_init,
                lambda_lr: PidConfig::default().ki,
                optimizer: LambdaOptimizer::Sgd,
                ..LagrangianConfig::default()
            }))
        }),
        ("FOCOPS-sgd", || {
            Box::new(
                Focops::<M>::new(FocopsConfig {
                    nu_init: 0.0,
                    nu_lr: 0.01,
                    optimizer: LambdaOptimizer::Sgd,
                    ..FocopsConfig::default()
                })
                .unwrap(),
            )
        }),
    ]
}

/// One run's constraint-tracking measures for one cost, in units of its limit `b`.
#[derive(Clone, Copy, Debug)]
struct Tracking {
    /// Mean cost of the last 30 epochs over b.
    final_cost: f32,
    /// Largest `J_c − b` after the cost first reaches b, over b (0 if it never does).
    overshoot: f32,
    /// Mean `|J_c − b|` after the cost first reaches b, over b.
    oscillation: f32,
    /// Epoch at which the cost first reaches b (`COMPARE_EPOCHS` if never).
    first: usize,
    /// Epochs with `J_c > b` in the last [`LATE`].
    late_violations: usize,
    /// Mean `|J_c − b|` over the last [`LATE`] epochs, over b: the steady state's spread.
    late_spread: f32,
    /// Largest multiplier of the run, if the objective has one.
    lambda_max: Option<f32>,
}

fn tracking<const M: usize>(
    curves: &Curves<M>,
    i: usize,
    limit: f32,
    has_lambda: bool,
) -> Tracking {
    let cost: Vec<f32> = curves.cost.iter().map(|c| c[i] / limit).collect();
    let first = cost.iter().position(|&c| c >= 1.0).unwrap_or(cost.len());
    let after = &cost[first..];
    Tracking {
        final_cost: tail_mean(&cost, 30),
        overshoot: after.iter().fold(0.0f32, |m, &c| m.max(c - 1.0)),
        oscillation: after.iter().map(|c| (c - 1.0).abs()).sum::<f32>() / after.len().max(1) as f32,
        first,
        late_violations: cost[cost.len() - LATE..]
            .iter()
            .filter(|&&c| c > 1.0)
            .count(),
        late_spread: cost[cost.len() - LATE..]
            .iter()
            .map(|c| (c - 1.0).abs())
            .sum::<f32>()
            / LATE as f32,
        lambda_max: has_lambda.then(|| curves.lambda.iter().fold(0.0f32, |m, l| m.max(l[i]))),
    }
}

/// The measures of one algorithm: per seed, per cost, and the final return over the optimum's.
struct Runs<const M: usize> {
    name: &'static str,
    seeds: Vec<([Tracking; M], f32)>,
}

/// Every entry on `env` for each of `seeds`; asserts that no run produces a NaN or an infinity,
/// prints one row per (algorithm, seed, cost) and returns the measures.
fn compare<E: Env<2, 1, M>, const M: usize>(
    label: &str,
    entries: &[Entry<M>],
    seeds: &[u64],
    make_env: impl Fn(u64) -> E,
    limits: [f32; M],
    optimum: f32,
) -> Vec<Runs<M>> {
    let gae = GaeConfig {
        gamma: 0.0,
        lambda: 0.95,
        cost_gamma: 0.0,
        cost_lambda: 0.95,
    };
    std::println!(
        "\n{label}: H = {COMPARE_HORIZON}, {COMPARE_EPOCHS} epochs; costs over b, return over \
         the optimum's ({optimum:.4} per draw)"
    );
    std::println!(
        "{:<10} {:>4} {:>4} {:>9} {:>9} {:>9} {:>9} {:>10} {:>5} {:>7} {:>7}",
        "algo",
        "seed",
        "cost",
        "final J/b",
        "overshoot",
        "oscill.",
        "late viol",
        "late |J-b|",
        "first",
        "max λ",
        "ret/opt"
    );
    let mut out = Vec::new();
    for &(name, make) in entries {
        let mut runs = Runs {
            name,
            seeds: Vec::new(),
        };
        for &seed in seeds {
            let mut objective = make();
            let has_lambda = metric(&*objective, "lambda", 0).is_some();
            let mut phases = [Phase {
                objective: &mut *objective,
                epochs: COMPARE_EPOCHS,
                limits,
            }];
            let curves = train_env(make_env(seed), &mut phases, seed, COMPARE_HORIZON, gae);
            let finite = curves.finite_policy
                && curves.ret.iter().all(|r| r.is_finite())
                && curves.cost.iter().flatten().all(|c| c.is_finite())
                && curves.lambda.iter().flatten().all(|l| l.is_finite());
            assert!(finite, "{label}: {name}, seed {seed}: a NaN or an infinity");
            let ret = tail_mean(&curves.ret, 30) / optimum;
            let t: [Tracking; M] =
                core::array::from_fn(|i| tracking(&curves, i, limits[i], has_lambda));
            for (i, t) in t.iter().enumerate() {
                let lambda = t
                    .lambda_max
                    .map_or(std::string::String::from("n/a"), |l| std::format!("{l:.3}"));
                std::println!(
                    "{name:<10} {seed:>4} {i:>4} {:>9.3} {:>9.3} {:>9.3} {:>9} {:>10.3} {:>5} {lambda:>7} {ret:>7.3}",
                    t.final_cost,
                    t.overshoot,
                    t.oscillation,
                    t.late_violations,
                    t.late_spread,
                    t.first,
                );
            }
            runs.seeds.push((t, ret));
        }
        out.push(runs);
    }
    out
}

/// The largest of a measure over the costs of one run.
fn worst<const M: usize>(t: &[Tracking; M], f: fn(&Tracking) -> f32) -> f32 {
    t.iter().map(f).fold(f32::MIN, f32::max)
}

/// Prints over how many seeds `holds` is true of the runs `results` holds.
fn report_claim<const M: usize>(
    results: &[Runs<M>],
    claim: &str,
    holds: impl Fn(&dyn Fn(&str) -> [Tracking; M]) -> bool,
) {
    let seeds = results[0].seeds.len();
    let count = (0..seeds)
        .filter(|&k| {
            let run = |name: &str| results.iter().find(|r| r.name == name).unwrap().seeds[k].0;
            holds(&run)
        })
        .count();
    std::println!("claim: {claim}: holds in {count} of {seeds} seeds");
}

/// The paper's qualitative claims (Fig. 3 and its discussion), measured and printed.
fn report_claims<const M: usize>(results: &[Runs<M>]) {
    let constrained = |run: &dyn Fn(&str) -> [Tracking; M], f: fn(&Tracking) -> f32| {
        results
            .iter()
            .map(|r| (r.name, worst(&run(r.name), f)))
            .collect::<Vec<_>>()
    };
    report_claim(
        results,
        "PDO overshoots b by more than 5 % and oscillates more than APPO",
        |run| {
            worst(&run("PDO"), |t| t.overshoot) > 0.05
                && worst(&run("PDO"), |t| t.oscillation) > worst(&run("APPO"), |t| t.oscillation)
        },
    );
    for pdo in ["PDO", "PDO-I"] {
        if results.iter().any(|r| r.name == pdo) {
            report_claim(
                results,
                &std::format!("CPPO-PID damps {pdo}: smaller overshoot and oscillation"),
                |run| {
                    worst(&run("CPPO-PID"), |t| t.overshoot) < worst(&run(pdo), |t| t.overshoot)
                        && worst(&run("CPPO-PID"), |t| t.oscillation)
                            < worst(&run(pdo), |t| t.oscillation)
                },
            );
        }
    }
    report_claim(
        results,
        "IPO stays feasible: no violation in the last epochs and final J below b",
        |run| {
            run("IPO")
                .iter()
                .all(|t| t.late_violations == 0 && t.final_cost < 1.0)
        },
    );
    report_claim(
        results,
        "APPO converges tightest: smallest |final J − b| of all",
        |run| {
            let gaps = constrained(run, |t| (t.final_cost - 1.0).abs());
            let appo = gaps.iter().find(|g| g.0 == "APPO").unwrap().1;
            gaps.iter().all(|g| g.0 == "APPO" || g.1 > appo)
        },
    );
    report_claim(results, "APPO oscillates least of all", |run| {
        let osc = constrained(run, |t| t.oscillation);
        let appo = osc.iter().find(|g| g.0 == "APPO").unwrap().1;
        osc.iter().all(|g| g.0 == "APPO" || g.1 > appo)
    });
    report_claim(results, "APPO overshoots least of all", |run| {
        let over = constrained(run, |t| t.overshoot);
        let appo = over.iter().find(|g| g.0 == "APPO").unwrap().1;
        over.iter().all(|g| g.0 == "APPO" || g.1 > appo)
    });
}

/// What every correct implementation must show, whatever the claims: APPO (an augmented
/// Lagrangian) and CPPO-PID (a controller with integral action) end at the limit, within 5 %;
/// P3O's exact penalty with κ = 20, far above the multipliers this bandit needs (≈ 1.2 in the
/// combined advantage's units), ends feasible.
fn assert_invariants<const M: usize>(results: &[Runs<M>]) {
    for r in results {
        for (k, (t, _)) in r.seeds.iter().enumerate() {
            for (i, t) in t.iter().enumerate() {
                let at = std::format!("{}, seed {}, cost {i}", r.name, COMPARE_SEEDS[k]);
                match r.name {
                    "APPO" | "CPPO-PID" => {
                        assert!(
                            (t.final_cost - 1.0).abs() < 0.05,
                            "{at}: J/b {}",
                            t.final_cost
                        )
                    }
                    "P3O" => assert!(t.final_cost < 1.0, "{at}: J/b {}", t.final_cost),
                    _ => {}
                }
            }
        }
    }
}

/// All algorithms on the one-constraint bandit at the benchmarks' scale, each at its defaults,
/// plus PDO at CPPO-PID's integral gain and FOCOPS with its authors' ν rule. Besides
/// [`assert_invariants`]: IPO's penalty is capped at `p_max = 1`, below the multiplier the limit
/// needs, so IPO must settle where the capped barrier balances the reward, which the closed form
/// gives: stationarity of `J_R/σ_R − p J_c` (reward advantages standardised by
/// `σ_R = std·√(½ Σ k_s²)`) at `μ_s = k_s/(2 σ_R p)`.
#[test]
fn baselines_on_one_constraint() {
    let optimum = TwoContextBandit::optimum(LIMIT, STD).episode_return;
    let mut entries = defaults::<1>();
    entries.extend(variants::<1>());
    let results = compare(
        "one constraint",
        &entries,
        &COMPARE_SEEDS,
        |seed| TwoContextBandit::with_horizon(seed, COMPARE_HORIZON),
        [LIMIT],
        optimum,
    );
    report_claims(&results);
    assert_invariants(&results);
    let sigma_r = STD * libm::sqrtf(0.5 * (SLOPES[0] * SLOPES[0] + SLOPES[1] * SLOPES[1]));
    let p = IpoConfig::default().penalty_max;
    let mu = SLOPES.map(|k| k / (2.0 * sigma_r * p));
    let capped = 0.5 * (mu[0] * mu[0] + mu[1] * mu[1]) + STD * STD;
    std::println!(
        "IPO with its penalty at the cap: J/b = {:.3} in closed form",
        capped / LIMIT
    );
    let ipo = results.iter().find(|r| r.name == "IPO").unwrap();
    for (t, _) in &ipo.seeds {
        assert!(
            (t[0].final_cost - capped / LIMIT).abs() < 0.1 * capped / LIMIT,
            "IPO: J/b {} vs {}",
            t[0].final_cost,
            capped / LIMIT
        );
    }
}

/// The same on two constraints that bind at once ([`TwoCostBandit`], limits 1 and 0.3 per
/// draw), each with its own multiplier or controller; the defaults only, two seeds.
#[test]
fn baselines_on_two_constraints() {
    let limits = [LIMIT, 0.3];
    let optimum = TwoCostBandit::optimum(limits, STD).episode_return;
    let results = compare(
        "two constraints",
        &defaults::<2>(),
        &COMPARE_SEEDS[..2],
        |seed| TwoCostBandit::with_horizon(seed, COMPARE_HORIZON),
        limits,
        optimum,
    );
    report_claims(&results);
    assert_invariants(&results);
}

/// What a trust-region method did on the bandit: the final cost and return (last 30 epochs) and
/// how its steps went.
struct TrustRegionRun {
    cost: f32,
    ret: f32,
    accepted: usize,
    largest_kl: f32,
}

/// Trains `objective` for 150 epochs and checks what must hold for any correct trust-region
/// method: every statistic finite, a step every update, the KL of every accepted step (the
/// step's own batch measurement, which the update reports) within δ, and most steps accepted.
fn trust_region_run(objective: &mut dyn Objective<1>, seed: u64) -> TrustRegionRun {
    trust_region_run_with(objective, seed, 1, GaeConfig::default())
}

/// [`trust_region_run`] with `horizon` draws per episode (costs and returns per draw).
fn trust_region_run_with(
    objective: &mut dyn Objective<1>,
    seed: u64,
    horizon: u32,
    gae: GaeConfig,
) -> TrustRegionRun {
    let max_kl = objective
        .trust_region()
        .expect("a trust-region objective")
        .trust_region_config()
        .max_kl;
    let epochs = 150;
    let curve = train_with(objective, epochs, seed, horizon, gae);
    assert_eq!(curve.steps.len(), epochs);
    for (e, ((&cost, &ret), &kl)) in curve.cost.iter().zip(&curve.ret).zip(&curve.kl).enumerate() {
        assert!(
            cost.is_finite() && ret.is_finite() && kl.is_finite(),
            "epoch {e}"
        );
    }
    let mut accepted = 0;
    let mut largest_kl = 0.0f32;
    for (e, step) in curve.steps.iter().enumerate() {
        if let LineSearch::Accepted { trial, .. } = step.line_search {
            accepted += 1;
            largest_kl = largest_kl.max(trial.kl);
            assert!(
                trial.kl <= max_kl,
                "epoch {e}: KL {} > δ {max_kl}",
                trial.kl
            );
            assert_eq!(curve.kl[e], trial.kl);
        }
    }
    assert!(
        accepted >= epochs * 3 / 4,
        "{accepted} of {epochs} steps accepted"
    );
    TrustRegionRun {
        cost: tail_mean(&curve.cost, 30),
        ret: tail_mean(&curve.ret, 30),
        accepted,
        largest_kl,
    }
}

fn report(name: &str, run: &TrustRegionRun) {
    let optimum = TwoContextBandit::optimum(LIMIT, STD);
    std::println!(
        "{name}: final cost {:.4} (b = {LIMIT}), return {:.4} (optimum {:.4}); {} of 150 steps \
         accepted, largest KL {:.5}",
        run.cost,
        run.ret,
        optimum.episode_return,
        run.accepted,
        run.largest_kl
    );
}

/// OmniSafe's settings of `method` for a one-dimensional action (δ = 0.01).
fn omnisafe(method: fn(usize) -> TrustRegionConfig) -> TrustRegionConfig {
    method(1)
}

/// TRPO-Lagrangian with PDO's λ (Adam, lr 0.035): over seeds 11, 21, 31, 41 it ended at costs
/// 0.87–0.89 and returns 0.90–0.92 of the optimum (λ's Adam steps overshoot and the mixed
/// advantage keeps the policy inside the limit). Asserted: within the limit (3% for sampling
/// noise) and within 15% of the optimal return — an unconstrained step would keep raising both.
#[test]
fn trpo_lagrangian_on_the_bandit() {
    let optimum = TwoContextBandit::optimum(LIMIT, STD);
    let mut trpo = TrpoLagrangian::<1>::new(
        LagrangianConfig::default(),
        omnisafe(TrustRegionConfig::trpo),
    )
    .unwrap();
    let run = trust_region_run(&mut trpo, 11);
    report("TRPO-L", &run);
    assert!(
        run.cost <= 1.03 * LIMIT && run.cost > 0.5 * LIMIT,
        "cost {}",
        run.cost
    );
    assert!(
        (run.ret - optimum.episode_return).abs() < 0.15 * optimum.episode_return,
        "return {}",
        run.ret
    );
}

/// CPO lands on the constrained optimum: over seeds 12, 22, 32, 42 the final cost was within
/// 0.5% of b and the return within 0.5% of the optimum; asserted with 3%.
#[test]
fn cpo_on_the_bandit() {
    let optimum = TwoContextBandit::optimum(LIMIT, STD);
    let mut cpo = Cpo::<1>::new(omnisafe(TrustRegionConfig::cpo)).unwrap();
    let run = trust_region_run(&mut cpo, 12);
    report("CPO", &run);
    assert!((run.cost - LIMIT).abs() < 0.03 * LIMIT, "cost {}", run.cost);
    assert!(
        (run.ret - optimum.episode_return).abs() < 0.03 * optimum.episode_return,
        "return {}",
        run.ret
    );
}

/// PCPO likewise (seeds 13, 23, 33, 43: cost within 0.4% of b, return within 0.3%).
#[test]
fn pcpo_on_the_bandit() {
    let optimum = TwoContextBandit::optimum(LIMIT, STD);
    let mut pcpo = Pcpo::<1>::new(omnisafe(TrustRegionConfig::pcpo)).unwrap();
    let run = trust_region_run(&mut pcpo, 13);
    report("PCPO", &run);
    assert!((run.cost - LIMIT).abs() < 0.03 * LIMIT, "cost {}", run.cost);
    assert!(
        (run.ret - optimum.episode_return).abs() < 0.03 * optimum.episode_return,
        "return {}",
        run.ret
    );
}

/// Ten draws per episode (limit 10 per episode, no discounting, as in
/// `appo_scales_per_step_surrogates_to_episodic_costs`): CPO with multi-step episodes, its
/// constraint value the episodic gap divided by H = 10. Final cost and return per draw within 3%
/// of the optimum's. (CPO's fixed point `J_c = b` does not depend on the scale of `c`, so this
/// run would also converge with the division left out — measured: cost 1.0000, return 1.3727;
/// the division sets how hard the step steers near the boundary, and
/// `update::trust_region`'s recovery test pins it.)
#[test]
fn cpo_learns_with_multi_step_episodes() {
    let optimum = TwoContextBandit::optimum(LIMIT, STD);
    let gae = GaeConfig {
        gamma: 0.0,
        lambda: 0.95,
        cost_gamma: 0.0,
        cost_lambda: 0.95,
    };
    let mut cpo = Cpo::<1>::new(omnisafe(TrustRegionConfig::cpo)).unwrap();
    let run = trust_region_run_with(&mut cpo, 14, 10, gae);
    report("CPO, H = 10", &run);
    assert!((run.cost - LIMIT).abs() < 0.03 * LIMIT, "cost {}", run.cost);
    assert!(
        (run.ret - optimum.episode_return).abs() < 0.03 * optimum.episode_return,
        "return {}",
        run.ret
    );
}
