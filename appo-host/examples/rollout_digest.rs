//! A digest of every bit a task's simulation hands out, to compare two builds.
//!
//! `cargo run --release -p appo-host --example rollout_digest [STEPS] [TASK ...]` (default 3 000
//! steps, `ant-run` and `humanoid-run`). Rolls each task out under a fixed seeded sequence of
//! random actions (uniform in ±1.2, so the clamp is exercised, half of the episodes bang-bang at
//! ±1 to drive the joints into their limits), resetting with the next seed whenever an episode
//! ends, and prints one line per task: the number of steps and episodes and an FNV-1a hash of
//! the bits of every observation (the resets' included), reward, cost and end flag. Two builds
//! simulate identically exactly when their lines agree: run it on both and compare.

use appo_core::rng::Rng;
use appo_host::tasks::layout::uniform_in;
use appo_host::tasks::{Task, TaskFn, TaskId};

/// FNV-1a over 32-bit words.
struct Fnv(u64);

impl Fnv {
    fn word(&mut self, w: u32) {
        for byte in w.to_le_bytes() {
            self.0 ^= u64::from(byte);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn floats(&mut self, xs: &[f32]) {
        for x in xs {
            self.word(x.to_bits());
        }
    }
}

/// Steps, episodes and digest of one task's rollout.
struct Digest(u64);

impl TaskFn for Digest {
    type Output = (u64, u64, u64);
    fn call<E: Task<OBS, ACT, M>, const OBS: usize, const ACT: usize, const M: usize>(
        self,
    ) -> (u64, u64, u64) {
        let mut env = E::new();
        let mut rng = Rng::new(0xD16E57);
        let mut hash = Fnv(0xcbf2_9ce4_8422_2325);
        let (mut seed, mut episodes) = (0u64, 1u64);
        let mut bang_bang = false;
        hash.floats(&env.reset(seed));
        for _ in 0..self.0 {
            let action: [f32; ACT] = core::array::from_fn(|_| {
                let a = uniform_in(&mut rng, -1.2, 1.2);
                if bang_bang { a.signum() } else { a }
            });
            let t = env.step(&action).expect("finite actions on a live episode");
            hash.floats(&t.obs);
            hash.floats(&[t.reward]);
            hash.floats(&t.cost);
            hash.word(
                u32::from(t.terminated) | u32::from(t.truncated) << 1 | u32::from(t.failed) << 2,
            );
            if t.terminated || t.truncated {
                seed += 1;
                episodes += 1;
                bang_bang = seed % 2 == 1;
                hash.floats(&env.reset(seed));
            }
        }
        (self.0, episodes, hash.0)
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let steps = args.first().and_then(|s| s.parse().ok()).unwrap_or(3000);
    let default = ["ant-run".to_owned(), "humanoid-run".to_owned()];
    let names = match args.get(1..) {
        Some(names) if !names.is_empty() => names,
        _ => &default[..],
    };
    for name in names {
        let id = TaskId::from_name(name).unwrap_or_else(|e| {
            eprintln!("{e}");
            std::process::exit(2)
        });
        let (steps, episodes, digest) = id.run(Digest(steps));
        println!("{name:<14} steps {steps} episodes {episodes} digest {digest:016x}");
    }
}
