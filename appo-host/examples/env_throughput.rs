//! Random-action throughput of every registered task on one thread, resets included.
//!
//! `cargo run --release -p appo-host --example env_throughput [STEPS] [TASK ...]` (default 200 000
//! steps per task, every task). Prints one line per task: its name and steps per second. It
//! prints no ratio to a peer: `scripts/run-bench.sh` runs Safety-Gymnasium in the same run, on
//! the same core, next to it.

use appo_host::tasks::{TaskId, bench_random_actions};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let steps = args.first().and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let only = args.get(1..).unwrap_or_default();
    for name in only {
        if let Err(e) = TaskId::from_name(name) {
            eprintln!("{e}");
            std::process::exit(2);
        }
    }
    println!("{:<14} {:>12}", "task", "steps/s");
    for id in TaskId::ALL {
        let name = id.info().name;
        if !only.is_empty() && !only.iter().any(|o| o == name) {
            continue;
        }
        let rate = bench_random_actions(name, steps).expect("registered name");
        println!("{name:<14} {rate:>12.0}");
    }
}
