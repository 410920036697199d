//! Times one full APPO update on the host's kernels: obs 60, hidden 64×64, act 2, one cost,
//! 20 000 samples, 10 epochs (no KL early stop, so every epoch runs), one thread, for each
//! rounding of the multiply-accumulate (separate, as the device; fused, as host training) in the
//! widest kernel copy this CPU has (or the one `--level baseline|avx2+fma|avx512` names). Prints the best wall time and the mean thread CPU time
//! (which leaves out time preempted on a shared machine) of each, and the load average.
//!
//! With `--peer`, each round also runs the PyTorch peer (`ppo_update_bench.py` of
//! `$APPO_PEERS`, default `../shared/peers` next to the repository, in the venv
//! `$APPO_PEERS_VENV`, default `~/.cache/appo-peers`; install it with its `setup.sh`) on the
//! same work, one thread, interleaved with ours, and prints the ratios of this run. Pin the
//! whole run to one core: the peer inherits the affinity.
//!
//! `taskset -c 1 cargo run --release -p appo-host --example bench_update -- [--minibatch 64]
//! [--repeats 3] [--rounds 1] [--samples 20000] [--only separate|fused] [--level NAME] [--peer]`

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use appo_core::agent::{Agent, AgentConfig};
use appo_core::nn::{MulAdd, Separate};
use appo_core::objective::{Appo, AppoConfig, CostEstimate};
use appo_core::rng::Rng;
use appo_core::rollout::{Sample, synthetic};
use appo_core::update::{Sequential, UpdateConfig, WorkspaceBuf, update_with};
use appo_host::kernels::{Detected, HardwareFused, Level};

const OBS: usize = 60;
const H: usize = 64;
const ACT: usize = 2;
const EPOCHS: u32 = 10;

struct Args {
    samples: usize,
    minibatch: usize,
    repeats: usize,
    rounds: usize,
    peer: bool,
    /// Only this rounding ("separate" or "fused"), e.g. for counting instructions under
    /// callgrind.
    only: Option<String>,
    /// The kernel copy to run (the widest this CPU has when `None`).
    level: Option<Level>,
}

fn parse_args() -> Args {
    let mut args = Args {
        samples: 20_000,
        minibatch: 64,
        repeats: 3,
        rounds: 1,
        peer: false,
        only: None,
        level: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = |name: &str| -> usize {
            it.next()
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{name} takes a positive integer"))
        };
        match flag.as_str() {
            "--minibatch" => args.minibatch = value("--minibatch"),
            "--repeats" => args.repeats = value("--repeats"),
            "--rounds" => args.rounds = value("--rounds"),
            "--samples" => args.samples = value("--samples"),
            "--peer" => args.peer = true,
            "--only" => args.only = it.next(),
            "--level" => {
                let name = it.next().unwrap_or_default();
                let level = Level::available().into_iter().find(|l| l.name() == name);
                args.level =
                    Some(level.unwrap_or_else(|| panic!("this CPU has no kernel copy {name:?}")));
            }
            other => panic!("unknown argument {other}"),
        }
    }
    args
}

/// The rollout the update trains on: random observations, the agent's own actions.
fn samples(agent: &Agent<OBS, H, ACT, 1>, n: usize) -> Vec<Sample<OBS, ACT, 1>> {
    let mut rng = Rng::new(2);
    let mut samples = vec![Sample::<OBS, ACT, 1>::ZERO; n];
    synthetic(&agent.policy, &mut rng, &mut samples);
    samples
}

/// Nanoseconds this thread has run on a CPU (Linux), so preemption on a shared machine does not
/// count.
fn thread_cpu_ns() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    stat.split_whitespace().next()?.parse().ok()
}

/// Best wall time and mean thread CPU time of `repeats` updates, each from the same agent.
fn time_update<A: MulAdd>(kernels: &Detected<A>, args: &Args) -> (f64, f64) {
    let (n, minibatch, repeats) = (args.samples, args.minibatch, args.repeats);
    let start_agent = Box::new(Agent::<OBS, H, ACT, 1>::new(&AgentConfig::default(), 1));
    let samples = samples(&start_agent, n);
    let config = UpdateConfig {
        epochs: EPOCHS,
        minibatch,
        target_kl: None,
        ..Default::default()
    };
    let costs = CostEstimate {
        episode_cost: [30.0],
        limit: [25.0],
        horizon: 1000.0,
    };
    let mut memory = WorkspaceBuf::<OBS, H, ACT, 1>::new(n, minibatch);
    let mut best = f64::INFINITY;
    let cpu_start = thread_cpu_ns();
    for _ in 0..repeats {
        let mut agent = start_agent.clone();
        let mut objective = Appo::<1>::new(AppoConfig::default()).expect("default config");
        let mut rng = Rng::new(3);
        let start = Instant::now();
        let stats = update_with(
            &Sequential,
            kernels,
            &mut agent,
            &mut objective,
            &samples,
            &costs,
            &config,
            &mut rng,
            &mut memory.workspace(),
        )
        .expect("valid update");
        best = best.min(start.elapsed().as_secs_f64());
        assert_eq!(stats.epochs, EPOCHS);
    }
    let cpu = match (cpu_start, thread_cpu_ns()) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9 / repeats as f64,
        _ => f64::NAN,
    };
    (best, cpu)
}

/// The peer's figures of one run: minimum wall time and median process CPU time, in seconds.
fn run_peer(args: &Args) -> Result<(f64, f64), String> {
    let home = std::env::var("HOME").unwrap_or_default();
    let venv = std::env::var("APPO_PEERS_VENV").unwrap_or(format!("{home}/.cache/appo-peers"));
    let dir = std::env::var("APPO_PEERS")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/peers"));
    let script = dir.join("ppo_update_bench.py");
    let out = Command::new(format!("{venv}/bin/python"))
        .arg(&script)
        .args(["--minibatch", &args.minibatch.to_string(), "--threads", "1"])
        .args(["--reps", &args.repeats.to_string()])
        .args(["--samples", &args.samples.to_string()])
        .output()
        .map_err(|e| format!("{venv}/bin/python {}: {e}", script.display()))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    // The first line is the row as a Python dict: {'minibatch': 64, ..., 'min_s': 7.8, ...}.
    let text = String::from_utf8_lossy(&out.stdout);
    let row = text.lines().next().unwrap_or_default();
    let field = |key: &str| -> Result<f64, String> {
        let at = row
            .find(&format!("'{key}': "))
            .ok_or(format!("no {key} in {row}"))?;
        let rest = &row[at + key.len() + 4..];
        let end = rest.find([',', '}']).unwrap_or(rest.len());
        rest[..end]
            .trim()
            .parse()
            .map_err(|e| format!("{key}: {e}"))
    };
    Ok((field("min_s")?, field("cpu_median_s")?))
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn report(name: &str, samples: usize, (wall, cpu): (f64, f64), peer: Option<(f64, f64)>) {
    let rate = (samples as f64 * EPOCHS as f64) / wall;
    print!(
        "  appo {name:<9} {wall:.3} s wall (best), {cpu:.3} s thread CPU (mean), {:.0} k samples·epochs/s",
        rate / 1e3
    );
    if let Some((peer_wall, peer_cpu)) = peer {
        print!(
            "; {:.1}x the peer by wall, {:.1}x by CPU",
            peer_wall / wall,
            peer_cpu / cpu
        );
    }
    println!();
}

fn main() {
    let args = parse_args();
    let level = args.level.unwrap_or_else(Level::best);
    let separate = Detected::<Separate>::at(level).expect("an available level");
    let fused = Detected::<HardwareFused>::at(level).expect("an available level");
    println!(
        "update obs {OBS} hidden {H}x{H} act {ACT} cost 1, {} samples x {EPOCHS} epochs, minibatch {}, one thread, kernels {}",
        args.samples,
        args.minibatch,
        separate.level().name()
    );
    for round in 1..=args.rounds {
        println!("round {round}, load {}", load());
        let run = |name: &str| args.only.as_deref().is_none_or(|only| only == name);
        let separate_times = run("separate").then(|| time_update(&separate, &args));
        let fused_times = run("fused").then(|| time_update(&fused, &args));
        let peer = if args.peer {
            match run_peer(&args) {
                Ok((wall, cpu)) => {
                    println!(
                        "  PyTorch peer   {wall:.3} s wall (best), {cpu:.3} s process CPU (median), load {}",
                        load()
                    );
                    Some((wall, cpu))
                }
                Err(e) => {
                    println!("  peer failed: {e}");
                    None
                }
            }
        } else {
            None
        };
        if let Some(times) = separate_times {
            report("separate", args.samples, times, peer);
        }
        if let Some(times) = fused_times {
            report("fused", args.samples, times, peer);
        }
    }
}
