//! Why the core calls libm and not micromath: worst relative error of each against `f64`, and
//! time per call, for the functions the core needs (micromath has no tanh; the obvious
//! `(e^{2x} − 1)/(e^{2x} + 1)` from its `exp` is measured instead). Same process, same inputs.
//!
//! `cargo run --release -p appo-core --example micromath_error`

use std::hint::black_box;
use std::time::Instant;

use micromath::F32;

fn measure(
    name: &str,
    range: (f32, f32),
    exact: fn(f64) -> f64,
    ours: fn(f32) -> f32,
    micro: fn(f32) -> f32,
) {
    let n = 1_000_000;
    let inputs: Vec<f32> = (0..n)
        .map(|i| range.0 + (range.1 - range.0) * i as f32 / n as f32)
        .collect();
    let worst = |f: fn(f32) -> f32| {
        inputs.iter().fold(0.0f64, |w, &x| {
            let e = exact(x as f64);
            w.max(((f(x) as f64 - e) / e.abs().max(1e-30)).abs())
        })
    };
    let timed = |f: fn(f32) -> f32| {
        let start = Instant::now();
        let mut acc = 0.0f32;
        for &x in &inputs {
            acc += f(black_box(x));
        }
        black_box(acc);
        start.elapsed().as_secs_f64() / n as f64 * 1e9
    };
    println!(
        "{name:5} on [{:>5}, {:>5}]: libm/appo worst rel err {:.1e}, {:.1} ns | micromath {:.1e}, {:.1} ns",
        range.0,
        range.1,
        worst(ours),
        timed(ours),
        worst(micro),
        timed(micro)
    );
}

fn main() {
    measure("exp", (-10.0, 10.0), f64::exp, libm::expf, |x| {
        F32(x).exp().0
    });
    measure("ln", (1e-3, 100.0), f64::ln, libm::logf, |x| F32(x).ln().0);
    measure(
        "sqrt",
        (1e-3, 100.0),
        f64::sqrt,
        appo_core::math::sqrt,
        |x| F32(x).sqrt().0,
    );
    measure("cos", (-6.0, 6.0), f64::cos, libm::cosf, |x| F32(x).cos().0);
    measure("tanh", (-5.0, 5.0), f64::tanh, appo_core::math::tanh, |x| {
        let e = F32(2.0 * x).exp().0;
        (e - 1.0) / (e + 1.0)
    });
}
