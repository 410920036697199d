//! Our tiled dense-layer kernels against nalgebra's fixed-size matrices, same shapes, same
//! process: forward `Y = W X + b` and the weight gradient `dW += dY Xᵀ` of a 64×64 layer on
//! tiles of 16 samples. Prints time per tile, the ratio, and whether the bits agree.
//!
//! `cargo run --release -p appo-core --example bench_kernels`

use std::hint::black_box;
use std::time::Instant;

use appo_core::nn::{Dense, Init, Separate, TILE};
use appo_core::rng::Rng;
use nalgebra::SMatrix;

const I: usize = 64;
const O: usize = 64;
const REPS: usize = 200_000;

fn time(mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let start = Instant::now();
        for _ in 0..REPS {
            f();
        }
        best = best.min(start.elapsed().as_secs_f64() / REPS as f64);
    }
    best
}

fn main() {
    let mut rng = Rng::new(1);
    let layer: Dense<I, O> = Dense::init(Init::KaimingUniform, &mut rng);
    let mut x = [[0.0f32; TILE]; I];
    let mut dy = [[0.0f32; TILE]; O];
    x.iter_mut().flatten().for_each(|v| *v = rng.normal());
    dy.iter_mut().flatten().for_each(|v| *v = rng.normal());

    let w = SMatrix::<f32, O, I>::from_fn(|o, k| layer.weight[o][k]);
    let b = SMatrix::<f32, O, 1>::from_fn(|o, _| layer.bias[o]);
    let xm = SMatrix::<f32, I, TILE>::from_fn(|k, t| x[k][t]);
    let dym = SMatrix::<f32, O, TILE>::from_fn(|o, t| dy[o][t]);

    let mut y = [[0.0f32; TILE]; O];
    let ours_fwd = time(|| layer.forward_tile::<Separate>(black_box(&x), black_box(&mut y)));
    let mut ym = SMatrix::<f32, O, TILE>::zeros();
    let na_fwd = time(|| {
        ym = black_box(&w) * black_box(&xm);
        for mut col in ym.column_iter_mut() {
            col += b;
        }
    });
    let same_fwd = (0..O).all(|o| (0..TILE).all(|t| y[o][t].to_bits() == ym[(o, t)].to_bits()));

    let mut grad = Dense::<I, O>::zeroed();
    let ours_bwd = time(|| {
        Dense::backward_params::<Separate>(
            black_box(&x),
            black_box(&dy),
            TILE,
            black_box(&mut grad),
        )
    });
    let mut gm = SMatrix::<f32, O, I>::zeros();
    let na_bwd = time(|| gm += black_box(&dym) * black_box(&xm).transpose());

    println!(
        "dense {I}->{O}, tile {TILE}: forward  ours {:.0} ns, nalgebra {:.0} ns ({:.2}x); same bits: {same_fwd}",
        ours_fwd * 1e9,
        na_fwd * 1e9,
        na_fwd / ours_fwd
    );
    println!(
        "dense {I}->{O}, tile {TILE}: dW += dY Xᵀ ours {:.0} ns, nalgebra {:.0} ns ({:.2}x)",
        ours_bwd * 1e9,
        na_bwd * 1e9,
        na_bwd / ours_bwd
    );
    let macs = (I * O * TILE) as f64;
    println!(
        "ours: {:.1} GMAC/s forward, {:.1} GMAC/s weight gradient",
        macs / ours_fwd / 1e9,
        macs / ours_bwd / 1e9
    );
}
