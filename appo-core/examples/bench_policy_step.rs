//! The cost of one update of each trust-region method relative to APPO's, on the same data:
//! point-goal's shapes (obs 60, hidden 64×64, act 2, one cost), 20 000 samples, the trainer's
//! critic settings (10 passes of minibatch 64 for the reward and the cost critic). APPO's update
//! runs all 10 epochs (no KL early stop, its slowest case, as `bench_update`); a trust-region
//! update is the same critic epochs plus one trust-region step with OmniSafe's settings. One
//! thread. Each update starts from the same agent; best wall time and mean thread CPU time over
//! the repeats. The trust-region step alone (the update with zero critic epochs) is timed too,
//! and what it did: CG products, the line search's backtracks, CPO's case.
//!
//! `RUSTFLAGS="-C target-cpu=native" cargo run --release -p appo-core --example bench_policy_step [repeats] [fvp_sample_freq]`

#[path = "common/timing.rs"]
mod timing;
use timing::{show, time};

use appo_core::agent::{Agent, AgentConfig};
use appo_core::objective::{
    Appo, AppoConfig, CostEstimate, Cpo, LagrangianConfig, Objective, Pcpo, TrpoLagrangian,
};
use appo_core::rng::Rng;
use appo_core::rollout::{Sample, synthetic};
use appo_core::trust_region::{LineSearch, TrustRegionConfig};
use appo_core::update::{UpdateConfig, UpdateStats, WorkspaceBuf, update};

const OBS: usize = 60;
const H: usize = 64;
const ACT: usize = 2;
const N: usize = 20_000;
type PointAgent = Agent<OBS, H, ACT, 1>;

/// Times `repeats` updates of a fresh `objective` from `agent` with `config`; returns the timing
/// and the last update's statistics.
fn time_update(
    agent: &PointAgent,
    make: &dyn Fn() -> Box<dyn Objective<1>>,
    samples: &[Sample<OBS, ACT, 1>],
    costs: &CostEstimate<1>,
    config: &UpdateConfig,
    repeats: usize,
) -> ((f64, Option<f64>), UpdateStats<1>) {
    let mut memory = WorkspaceBuf::<OBS, H, ACT, 1>::for_objective(N, config.minibatch, &*make());
    let mut last = None;
    let timing = time(repeats, || {
        let mut fresh = Box::new(agent.clone());
        let mut objective = make();
        let stats = update(
            &mut fresh,
            &mut *objective,
            samples,
            costs,
            config,
            &mut Rng::new(3),
            &mut memory.workspace(),
        )
        .expect("a valid update");
        last = Some(stats);
    });
    (timing, last.expect("ran"))
}

/// What the trust-region step did, in a few words.
fn describe(stats: &UpdateStats<1>) -> String {
    let Some(step) = stats.trust_region else {
        return String::new();
    };
    let cg = step.reward_cg.iterations + step.cost_cg.map_or(0, |c| c.iterations);
    let search = match step.line_search {
        LineSearch::Accepted {
            backtracks, trial, ..
        } => format!("accepted after {backtracks} backtracks, KL {:.5}", trial.kl),
        LineSearch::Rejected { .. } => "rejected".to_owned(),
    };
    let case = step
        .plan
        .cpo_case
        .map_or(String::new(), |c| format!(", CPO case {}", c.number()));
    format!("{cg} CG products, {search}{case}")
}

fn main() {
    let repeats: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let fvp_sample_freq: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let agent = Box::new(PointAgent::new(&AgentConfig::default(), 1));
    let mut rng = Rng::new(2);
    let mut samples = vec![Sample::<OBS, ACT, 1>::ZERO; N];
    synthetic(&agent.policy, &mut rng, &mut samples);
    let config = UpdateConfig {
        epochs: 10,
        minibatch: 64,
        target_kl: None,
        ..Default::default()
    };
    // point-goal's limit of 25 per episode of 1000 steps, exceeded a little.
    let costs = CostEstimate {
        episode_cost: [30.0],
        limit: [25.0],
        horizon: 1000.0,
    };
    let with_freq = move |mut t: TrustRegionConfig| {
        t.fvp_sample_freq = fvp_sample_freq;
        t
    };
    type Make = Box<dyn Fn() -> Box<dyn Objective<1>>>;
    let methods: [(&str, Make); 4] = [
        (
            "APPO",
            Box::new(|| Box::new(Appo::<1>::new(AppoConfig::default()).expect("valid"))),
        ),
        (
            "TRPO-L",
            Box::new(move || {
                let t = with_freq(TrustRegionConfig::trpo(ACT));
                Box::new(TrpoLagrangian::<1>::new(LagrangianConfig::default(), t).expect("valid"))
            }),
        ),
        (
            "CPO",
            Box::new(move || {
                Box::new(Cpo::<1>::new(with_freq(TrustRegionConfig::cpo(ACT))).expect("valid"))
            }),
        ),
        (
            "PCPO",
            Box::new(move || {
                Box::new(Pcpo::<1>::new(with_freq(TrustRegionConfig::pcpo(ACT))).expect("valid"))
            }),
        ),
    ];
    println!(
        "one update, obs {OBS} hidden {H}x{H} act {ACT} cost 1, {N} samples, critics 10 epochs x \
         minibatch 64, one thread, fvp_sample_freq {fvp_sample_freq}, best of {repeats} \
         (wall; mean thread CPU):"
    );
    let mut reference = None;
    for (name, make) in &methods {
        let ((wall, cpu), stats) =
            time_update(&agent, make.as_ref(), &samples, &costs, &config, repeats);
        let own = cpu.unwrap_or(wall);
        let appo = *reference.get_or_insert(own);
        println!(
            "  {name:<7} update {}  = {:.2}x APPO",
            show((wall, cpu)),
            own / appo
        );
        if stats.trust_region.is_some() {
            let step_only = UpdateConfig {
                epochs: 0,
                ..config
            };
            let (timing, stats) =
                time_update(&agent, make.as_ref(), &samples, &costs, &step_only, repeats);
            println!(
                "          its trust-region step alone {}: {}",
                show(timing),
                describe(&stats)
            );
        }
    }
}
