//! burn's autodiff as an independent oracle for `appo-core`'s hand-written gradients.
//!
//! The same networks and losses are built in burn (CPU `flex` backend, autodiff decorator, `f64`;
//! see `oracle/mod.rs` for the exact definitions) at the very point where `appo-core` evaluated
//! them in `f32`, and the gradients are compared element by element:
//!
//! - `mlp_parameter_and_input_gradients_match_burn`: `Mlp::forward_tile` / `backward_tile`.
//! - `gaussian_log_prob_gradient_matches_burn`: `policy::log_prob` / `log_prob_grad`.
//! - `appo_loss_gradient_matches_burn`, `pdo_loss_gradient_matches_burn`: the objectives'
//!   `∂loss/∂logp` and, through `update::policy_gradient`, every policy parameter — both sides of
//!   APPO's max, every clip region, one and two costs, with and without the entropy bonus.
//! - `focops_loss_gradient_matches_burn`, `p3o_loss_gradient_matches_burn`,
//!   `ipo_and_cppo_pid_loss_gradients_match_burn`: the baselines' losses the same way, with
//!   FOCOPS's `∂loss/∂KL_t` and its KL's gradient through the mean and the log-std, samples on
//!   both sides of its mask and P3O's constraints on both sides of its ReLU.
//! - `critic_gradient_matches_burn`: `update::critic_gradient` with and without the L2 term.
//! - `update_applies_burn_gradients`: the real `update()` loop, its gradients read back through
//!   an invertible first Adam step.
//! - `fisher_vector_product_matches_burn_jacobian`: `trust_region::Fisher::apply` (forward-mode
//!   `J v`, then the backward pass) against `Jᵀ diag(1/σ²) J v` from burn's Jacobian.
//!
//! **Tolerance.** Every gradient element must satisfy
//! `|g_ours − g_burn| ≤ 2e-5 · max(1, |g_burn|)` ([`TOL`]); each comparison prints its worst
//! scaled error (run with `--nocapture` to see them).
//!
//! The oracle is itself checked first (`oracle_matches_direct_f64_and_finite_differences`)
//! against a loop-by-loop `f64` evaluation of the same formulas and central finite differences,
//! so a reference built to the wrong formula cannot agree with a gradient built to the same wrong
//! formula. `burn_autodiff_smoke_f32` checks burn itself against an analytic gradient.

mod oracle;

use appo_core::agent::{Agent, AgentConfig};
use appo_core::nn::{Adam, AdamConfig, Mlp, MlpCache, Parameters, TILE, Tile};
use appo_core::objective::{
    Appo, AppoConfig, CostEstimate, CppoPid, Focops, FocopsConfig, Ipo, IpoConfig, Lagrangian,
    LagrangianConfig, LambdaOptimizer, Objective, P3o, P3oConfig, PidConfig, SampleGrad,
    SampleTerms,
};
use appo_core::policy::{GaussianPolicy, log_prob, log_prob_grad};
use appo_core::rng::Rng;
use appo_core::rollout::Sample;
use appo_core::trust_region::Fisher;
use appo_core::update::{
    SecondLane, TrustRegionWork, UpdateConfig, Workspace, critic_gradient, policy_gradient,
    tiles_for, update,
};
use burn_tensor::{Device, Tensor, TensorData};
use oracle::{
    AppoParams, CLIP_EPS, FocopsParams, P3oParams, PolicyBatch, PolicyLoss, Sizes, TestRng, direct,
    widen,
};

/// The scaled tolerance of the `f32` hand-written gradients against the `f64` oracle. The errors
/// observed are `f32` rounding, at most about 1.2e-6 (the 60 → 64 → 64 → 2 MLP), so this leaves
/// a margin of more than 10× while a 0.1 % error in any one derivative factor (tanh′, ∂logp/∂ls)
/// fails several tests.
const TOL: f64 = 2e-5;

/// burn builds and differentiates on this machine: the gradient of `sum(tanh(x Wᵀ + b))` in `f32`
/// on the `flex` backend, against its analytic value (computed in `f64`), to `1e-5` relative.
#[test]
fn burn_autodiff_smoke_f32() {
    let device = Device::flex().autodiff();
    let (n, i, o) = (3usize, 4usize, 2usize);
    let mut rng = TestRng::new(1);
    let x = rng.vec(n * i, -1.0, 1.0);
    let w = rng.vec(o * i, -1.0, 1.0);
    let b = rng.vec(o, -0.5, 0.5);
    let xt = Tensor::<2>::from_data(TensorData::new(x.clone(), [n, i]), &device).require_grad();
    let wt = Tensor::<2>::from_data(TensorData::new(w.clone(), [o, i]), &device).require_grad();
    let bt = Tensor::<2>::from_data(TensorData::new(b.clone(), [1, o]), &device).require_grad();
    let loss = (xt.clone().matmul(wt.clone().transpose()) + bt.clone())
        .tanh()
        .sum();
    let grads = loss.backward();
    let read = |t: &Tensor<2>| -> Vec<f32> {
        t.grad(&grads)
            .expect("gradient retained")
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 gradient")
    };
    let (gx, gw, gb) = (read(&xt), read(&wt), read(&bt));

    // d/dz tanh(z) = 1 − tanh²(z), z[s][p] = Σ_k x[s][k]·W[p][k] + b[p].
    let mut ex = vec![0.0f64; n * i];
    let mut ew = vec![0.0f64; o * i];
    let mut eb = vec![0.0f64; o];
    for s in 0..n {
        for p in 0..o {
            let z = f64::from(b[p])
                + (0..i)
                    .map(|k| f64::from(x[s * i + k]) * f64::from(w[p * i + k]))
                    .sum::<f64>();
            let dz = 1.0 - z.tanh() * z.tanh();
            eb[p] += dz;
            for k in 0..i {
                ew[p * i + k] += dz * f64::from(x[s * i + k]);
                ex[s * i + k] += dz * f64::from(w[p * i + k]);
            }
        }
    }
    oracle::assert_close("smoke dL/dx", &gx, &ex, 1e-5);
    oracle::assert_close("smoke dL/dW", &gw, &ew, 1e-5);
    oracle::assert_close("smoke dL/db", &gb, &eb, 1e-5);
}

/// The cost offsets `g_i` that put `λ_i/σ + φ_i` (`φ_i = H·L_ci + g_i`) at `hinge_i` for the
/// batch's intended ratios.
fn offsets_for(
    batch: &PolicyBatch,
    lambda: &[f64],
    sigma: f64,
    hinge: &[f64],
    horizon: f64,
) -> Vec<f64> {
    let ratio: Vec<f64> = batch.log_ratio.iter().map(|l| l.exp()).collect();
    let lc = direct::cost_surrogates(
        &ratio,
        &oracle::widen(&batch.cost_adv),
        batch.costs,
        CLIP_EPS,
    );
    (0..batch.costs)
        .map(|i| hinge[i] - lambda[i] / sigma - horizon * lc[i])
        .collect()
}

/// The episodic gaps `g_i` that put P3O's `L_ci + g_i/H` at `hinge_i` for the batch's intended
/// ratios.
fn p3o_offsets(batch: &PolicyBatch, hinge: &[f64], horizon: f64) -> Vec<f64> {
    let ratio: Vec<f64> = batch.log_ratio.iter().map(|l| l.exp()).collect();
    let lc = direct::cost_surrogates(&ratio, &widen(&batch.cost_adv), batch.costs, CLIP_EPS);
    (0..batch.costs)
        .map(|i| horizon * (hinge[i] - lc[i]))
        .collect()
}

/// `KL(π_θ ‖ π_old)` per sample of `batch`, in `f64`, for the mean network `params` and log-std
/// `log_std` against the behaviour policy's means `old_mean` (`[n][A]`) and log-std.
fn direct_kls(
    sizes: Sizes,
    params: &[f64],
    log_std: &[f64],
    batch: &PolicyBatch,
    old_mean: &[f64],
    old_log_std: &[f64],
) -> Vec<f64> {
    let layers = direct::layers(sizes, params);
    let a = sizes.output;
    (0..batch.len())
        .map(|t| {
            let mu = direct::mlp(
                &layers,
                &widen(&batch.obs[t * sizes.input..(t + 1) * sizes.input]),
            );
            direct::kl_new_old(&mu, log_std, &old_mean[t * a..(t + 1) * a], old_log_std)
        })
        .collect()
}

/// The midpoint of the widest gap between consecutive sorted `values` in their middle half,
/// asserting that gap is at least `min_gap`: a mask bound with samples on both sides and none
/// near it.
fn widest_gap(values: &[f64], min_gap: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let (gap, mid) = (n / 4..3 * n / 4)
        .map(|t| (sorted[t + 1] - sorted[t], 0.5 * (sorted[t] + sorted[t + 1])))
        .fold((0.0, 0.0), |best, g| if g.0 > best.0 { g } else { best });
    assert!(gap >= min_gap, "no gap of {min_gap} among {sorted:?}");
    mid
}

/// The oracle agrees with a loop-by-loop `f64` evaluation of the same formulas (loss values to
/// `1e-12` relative) and its gradients with central finite differences of that evaluation
/// (step `1e-5`, to `1e-7 · max(1, |g|)`), for the APPO loss with two costs on opposite sides of
/// the max (both ways round), the PDO loss, the FOCOPS loss with samples on both sides of its mask,
/// the P3O loss with two costs on opposite sides of its ReLU (both ways round) and the critic
/// loss, with samples on every side of the clip range.
#[test]
fn oracle_matches_direct_f64_and_finite_differences() {
    let sizes = Sizes {
        input: 3,
        h1: 5,
        h2: 4,
        output: 2,
    };
    let mut rng = TestRng::new(2);
    let params = oracle::widen(&oracle::random_params(&mut rng, sizes));
    let log_std = oracle::widen(&rng.vec(sizes.output, -0.7, 0.0));
    let batch = PolicyBatch::new(&mut rng, 32, sizes.input, sizes.output, 2);
    let logp_old = oracle::widen(&batch.logp_old(sizes, &params, &log_std));

    let (lambda, sigma) = (vec![0.6, 0.2], 2.0);
    let appo = |hinge: [f64; 2]| {
        PolicyLoss::Appo(AppoParams {
            clip_eps: CLIP_EPS,
            sigma,
            lambda: lambda.clone(),
            offset: offsets_for(&batch, &lambda, sigma, &hinge, 1.0),
            horizon: 1.0,
        })
    };
    let p3o = |hinge: [f64; 2], horizon: f64| {
        PolicyLoss::P3o(P3oParams {
            clip_eps: CLIP_EPS,
            kappa: 3.0,
            offset: p3o_offsets(&batch, &hinge, horizon),
            horizon,
        })
    };
    // A behaviour policy whose means are the batch's under the current one plus noise, and δ in
    // the widest gap of the samples' KLs, so that the finite differences cross no mask edge.
    let layers = direct::layers(sizes, &params);
    let mut old_mean = Vec::new();
    for t in 0..batch.len() {
        let obs = widen(&batch.obs[t * sizes.input..(t + 1) * sizes.input]);
        old_mean.extend(
            direct::mlp(&layers, &obs)
                .iter()
                .map(|m| m + rng.uniform(-0.4, 0.4) as f64),
        );
    }
    let old_log_std: Vec<f64> = log_std.iter().map(|l| l + 0.15).collect();
    let kls = direct_kls(sizes, &params, &log_std, &batch, &old_mean, &old_log_std);
    let kl_bound = widest_gap(&kls, 1e-3);
    let focops = PolicyLoss::Focops(FocopsParams {
        nu: lambda.clone(),
        temperature: 1.5,
        kl_bound,
        old_mean,
        old_log_std,
    });
    let cases = [
        ("APPO, λ/σ + φ = (+0.3, −0.3)", appo([0.3, -0.3])),
        ("APPO, λ/σ + φ = (−0.3, +0.3)", appo([-0.3, 0.3])),
        (
            "PDO",
            PolicyLoss::Pdo {
                lambda: lambda.clone(),
                clip_eps: CLIP_EPS,
            },
        ),
        ("FOCOPS, half the samples masked", focops),
        ("P3O, hinge = (+0.2, −0.2), H = 10", p3o([0.2, -0.2], 10.0)),
        ("P3O, hinge = (−0.2, +0.2), H = 1", p3o([-0.2, 0.2], 1.0)),
    ];
    for (name, kind) in &cases {
        let got = oracle::policy_loss(sizes, &params, &log_std, &batch, &logp_old, kind);
        let want = direct::policy_loss(sizes, &params, &log_std, &batch, &logp_old, kind);
        oracle::assert_close(&format!("{name}: loss"), &[got.loss], &[want], 1e-12);
        let fd_params = direct::finite_differences(&params, 1e-5, |p| {
            direct::policy_loss(sizes, p, &log_std, &batch, &logp_old, kind)
        });
        let fd_log_std = direct::finite_differences(&log_std, 1e-5, |ls| {
            direct::policy_loss(sizes, &params, ls, &batch, &logp_old, kind)
        });
        oracle::assert_nontrivial(name, &got.params);
        oracle::assert_close(&format!("{name}: dθ vs FD"), &got.params, &fd_params, 1e-7);
        oracle::assert_close(
            &format!("{name}: dls vs FD"),
            &got.log_std,
            &fd_log_std,
            1e-7,
        );
        let fd_logp = direct::finite_differences(&logp_old, 1e-5, |old| {
            -direct::policy_loss(sizes, &params, &log_std, &batch, old, kind)
        });
        oracle::assert_close(&format!("{name}: dlogp vs FD"), &got.logp, &fd_logp, 1e-7);
    }

    let critic = Sizes { output: 1, ..sizes };
    let vparams = oracle::widen(&oracle::random_params(&mut rng, critic));
    let target = rng.vec(batch.len(), -2.0, 2.0);
    let got = oracle::critic_loss(critic, &vparams, &batch.obs, &target);
    let want = direct::critic_loss(critic, &vparams, &batch.obs, &target);
    oracle::assert_close("critic: loss", &[got.loss], &[want], 1e-12);
    let fd = direct::finite_differences(&vparams, 1e-5, |p| {
        direct::critic_loss(critic, p, &batch.obs, &target)
    });
    oracle::assert_close("critic: dθ vs FD", &got.params, &fd, 1e-7);
}

// ---------------------------------------------------------------------------------------------
// Glue between appo-core's fixed-size types and the oracle's flat vectors.
// ---------------------------------------------------------------------------------------------

/// The oracle's description of `Mlp<I, H, O>`.
fn sizes<const I: usize, const H: usize, const O: usize>() -> Sizes {
    Sizes {
        input: I,
        h1: H,
        h2: H,
        output: O,
    }
}

/// Every parameter of `p` in visit order (for an `Mlp`: `W1, b1, W2, b2, W3, b3`, row-major).
fn flat<P: Parameters>(p: &P) -> Vec<f32> {
    let mut out = Vec::new();
    p.visit(&mut |s| out.extend_from_slice(s));
    out
}

/// Loads `values` into `p` in visit order.
fn load<P: Parameters>(p: &mut P, values: &[f32]) {
    let mut at = 0;
    p.visit_mut(&mut |s| {
        s.copy_from_slice(&values[at..at + s.len()]);
        at += s.len();
    });
    assert_eq!(at, values.len(), "load: parameter count");
}

/// An `Mlp<I, H, O>` with the oracle's random parameters.
fn random_mlp<const I: usize, const H: usize, const O: usize>(rng: &mut TestRng) -> Mlp<I, H, O> {
    let mut mlp = Mlp::zeroed();
    load(&mut mlp, &oracle::random_params(rng, sizes::<I, H, O>()));
    mlp
}

/// Row `t` of a row-major `[n][N]` slice as an array.
fn row<const N: usize>(values: &[f32], t: usize) -> [f32; N] {
    values[t * N..(t + 1) * N]
        .try_into()
        .expect("row of N values")
}

/// `[f32; M]` from a slice of `f64`.
fn narrow<const M: usize>(values: &[f64]) -> [f32; M] {
    core::array::from_fn(|i| values[i] as f32)
}

/// A random policy `OBS → H → H → ACT` with log-std in `[−0.7, 0)`.
fn random_policy<const OBS: usize, const H: usize, const ACT: usize>(
    rng: &mut TestRng,
) -> GaussianPolicy<OBS, H, ACT> {
    GaussianPolicy {
        mean: random_mlp(rng),
        log_std: narrow(&widen(&rng.vec(ACT, -0.7, 0.0))),
    }
}

/// `logp_old` for `batch` such that, under `policy`, sample `t` has log-ratio `batch.log_ratio[t]`.
fn logp_old_for<const OBS: usize, const H: usize, const ACT: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    batch: &PolicyBatch,
) -> Vec<f32> {
    batch.logp_old(
        sizes::<OBS, H, ACT>(),
        &widen(&flat(&policy.mean)),
        &widen(&policy.log_std),
    )
}

// ---------------------------------------------------------------------------------------------
// The networks and the Gaussian.
// ---------------------------------------------------------------------------------------------

/// `Mlp::forward_tile` + `Mlp::backward_tile` over `n` samples (several tiles, the last one
/// partial) for the upstream gradient `dy`: returns the outputs, the parameter gradient of
/// `Σ_t dy_t · y_t` and the input gradient, sample-major.
fn core_mlp_backward<const I: usize, const H: usize, const O: usize>(
    mlp: &Mlp<I, H, O>,
    x: &[f32],
    dy: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let n = x.len() / I;
    let mut grad = Mlp::<I, H, O>::zeroed();
    let mut y = vec![0.0f32; n * O];
    let mut dx = vec![0.0f32; n * I];
    let mut cache = MlpCache::<H, O>::new();
    for start in (0..n).step_by(TILE) {
        let len = TILE.min(n - start);
        let mut x_tile: Tile<I> = [[0.0; TILE]; I];
        let mut dy_tile = [[0.0f32; TILE]; O];
        for t in 0..len {
            for k in 0..I {
                x_tile[k][t] = x[(start + t) * I + k];
            }
            for o in 0..O {
                dy_tile[o][t] = dy[(start + t) * O + o];
            }
        }
        mlp.forward_tile(&x_tile, &mut cache);
        let mut dx_tile = [[0.0f32; TILE]; I];
        mlp.backward_tile(
            &x_tile,
            &cache,
            &dy_tile,
            len,
            &mut grad,
            Some(&mut dx_tile),
        );
        for t in 0..len {
            for o in 0..O {
                y[(start + t) * O + o] = cache.y[o][t];
            }
            for k in 0..I {
                dx[(start + t) * I + k] = dx_tile[k][t];
            }
        }
    }
    (y, flat(&grad), dx)
}

/// Compares `Mlp<I, H, O>`'s tiled forward pass, parameter gradient and input gradient with burn
/// for the scalar `Σ_t dy_t · y_t`, `dy` random, over `n` samples.
fn check_mlp<const I: usize, const H: usize, const O: usize>(seed: u64, n: usize) {
    let mut rng = TestRng::new(seed);
    let mlp: Mlp<I, H, O> = random_mlp(&mut rng);
    let x = rng.vec(n * I, -1.5, 1.5);
    let dy = rng.vec(n * O, -1.0, 1.0);
    let (y, grad, dx) = core_mlp_backward(&mlp, &x, &dy);

    let device = oracle::device();
    let reference = oracle::Mlp::from_flat(sizes::<I, H, O>(), &widen(&flat(&mlp)), &device);
    let xt = oracle::leaf(&widen(&x), n, I, &device);
    let yt = reference.forward(xt.clone());
    let want_y = oracle::values(yt.clone());
    let loss = (yt * oracle::constant(&widen(&dy), n, O, &device)).sum();
    let grads = loss.backward();
    let want_grad = reference.grads(&grads).flat();
    let want_dx = oracle::grad_of(&xt, &grads);

    let tag = format!("Mlp<{I}, {H}, {O}>, n = {n}");
    oracle::assert_nontrivial(&tag, &want_grad);
    oracle::assert_close(&format!("{tag}: y"), &y, &want_y, TOL);
    oracle::assert_close(&format!("{tag}: dθ"), &grad, &want_grad, TOL);
    oracle::assert_close(&format!("{tag}: dx"), &dx, &want_dx, TOL);
}

/// `Mlp::backward_tile`'s parameter and input gradients equal burn's, within [`TOL`], for a small
/// odd-sized network and for the benchmark's 60 → 64 → 64 → 2, over several tiles with a partial
/// last one.
#[test]
fn mlp_parameter_and_input_gradients_match_burn() {
    check_mlp::<5, 7, 3>(10, 37);
    check_mlp::<60, 64, 2>(11, 50);
    check_mlp::<4, 16, 1>(12, 16);
}

/// `policy::log_prob` and `policy::log_prob_grad` (w.r.t. the mean and the log-std) equal burn's,
/// within [`TOL`], over 64 random (mean, log-std, action) triples with log-std in `[−1.5, 0.5]`.
#[test]
fn gaussian_log_prob_gradient_matches_burn() {
    const A: usize = 3;
    let n = 64;
    let mut rng = TestRng::new(20);
    let mean = rng.vec(n * A, -1.0, 1.0);
    let log_std = rng.vec(n * A, -1.5, 0.5);
    let action = rng.vec(n * A, -2.0, 2.0);
    let (mut lp, mut d_mean, mut d_log_std) = (Vec::new(), Vec::new(), Vec::new());
    for t in 0..n {
        let (m, ls, a) = (
            row::<A>(&mean, t),
            row::<A>(&log_std, t),
            row::<A>(&action, t),
        );
        lp.push(log_prob(&m, &ls, &a));
        let (dm, dls) = log_prob_grad(&m, &ls, &a);
        d_mean.extend_from_slice(&dm);
        d_log_std.extend_from_slice(&dls);
    }

    let device = oracle::device();
    let mt = oracle::leaf(&widen(&mean), n, A, &device);
    // One log-std row per sample, so burn's gradient of Σ_t logp_t is per-sample as well.
    let lst = oracle::leaf(&widen(&log_std), n, A, &device);
    let at = oracle::constant(&widen(&action), n, A, &device);
    let logp = oracle::gaussian_log_prob(mt.clone(), lst.clone(), at);
    let want_lp = oracle::values(logp.clone());
    let grads = logp.sum().backward();
    oracle::assert_close("log_prob", &lp, &want_lp, TOL);
    oracle::assert_close(
        "log_prob_grad d/dμ",
        &d_mean,
        &oracle::grad_of(&mt, &grads),
        TOL,
    );
    oracle::assert_close(
        "log_prob_grad d/dls",
        &d_log_std,
        &oracle::grad_of(&lst, &grads),
        TOL,
    );
}

// ---------------------------------------------------------------------------------------------
// The policy and critic losses, through `update::policy_gradient` and `update::critic_gradient`.
// ---------------------------------------------------------------------------------------------

/// The observations of `samples[order[..]]`, feature-major, one tile per `TILE` samples and the
/// last tile zero-padded (what `update()` gathers into `Workspace::inputs`).
fn gather<const OBS: usize, const ACT: usize, const M: usize>(
    samples: &[Sample<OBS, ACT, M>],
    order: &[u32],
) -> Vec<Tile<OBS>> {
    order
        .chunks(TILE)
        .map(|chunk| {
            let mut x: Tile<OBS> = [[0.0; TILE]; OBS];
            for (t, &idx) in chunk.iter().enumerate() {
                for (feature, &value) in x.iter_mut().zip(&samples[idx as usize].obs) {
                    feature[t] = value;
                }
            }
            x
        })
        .collect()
}

/// Caller-owned memory for one minibatch of `n` samples, as `update::Workspace` borrows it.
struct Work<const OBS: usize, const H: usize, const ACT: usize, const M: usize> {
    order: Vec<u32>,
    inputs: Vec<Tile<OBS>>,
    actor_tiles: Vec<MlpCache<H, ACT>>,
    terms: Vec<SampleTerms<M>>,
    sample_grads: Vec<SampleGrad>,
    critic_tile: MlpCache<H, 1>,
    policy_grad: GaussianPolicy<OBS, H, ACT>,
    critic_grad: Mlp<OBS, H, 1>,
}

impl<const OBS: usize, const H: usize, const ACT: usize, const M: usize> Work<OBS, H, ACT, M> {
    /// Memory for the `n` samples of `samples`, in the identity order `0..n`, with their
    /// observations already gathered.
    fn new(samples: &[Sample<OBS, ACT, M>]) -> Self {
        let n = samples.len();
        let order: Vec<u32> = (0..n as u32).collect();
        Self {
            inputs: gather(samples, &order),
            order,
            actor_tiles: vec![MlpCache::new(); tiles_for(n)],
            terms: vec![SampleTerms::default(); n],
            sample_grads: vec![SampleGrad::default(); n],
            critic_tile: MlpCache::new(),
            policy_grad: GaussianPolicy::zeroed_like(),
            critic_grad: Mlp::zeroed(),
        }
    }

    fn workspace(&mut self) -> Workspace<'_, OBS, H, ACT, M> {
        Workspace {
            order: &mut self.order,
            inputs: &mut self.inputs,
            actor_tiles: &mut self.actor_tiles,
            terms: &mut self.terms,
            sample_grads: &mut self.sample_grads,
            critic_tile: &mut self.critic_tile,
            policy_grad: &mut self.policy_grad,
            critic_grad: &mut self.critic_grad,
            trust_region: TrustRegionWork::default(),
            second: SecondLane::default(),
        }
    }
}

/// The rollout samples `update()` takes for `batch`, with critic targets `targets[0]` (reward)
/// and `targets[1 + i]` (cost `i`); with no targets, the critic targets are zero.
fn rollout_samples<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    batch: &PolicyBatch,
    logp_old: &[f32],
    targets: &[Vec<f32>],
) -> Vec<Sample<OBS, ACT, M>> {
    let target = |k: usize, t: usize| targets.get(k).map_or(0.0, |v| v[t]);
    (0..batch.len())
        .map(|t| {
            let obs = row::<OBS>(&batch.obs, t);
            Sample {
                obs,
                action: row(&batch.act, t),
                mean: policy.mean.forward(&obs),
                log_prob: logp_old[t],
                reward_advantage: batch.adv[t],
                cost_advantage: row(&batch.cost_adv, t),
                reward_return: target(0, t),
                cost_return: core::array::from_fn(|i| target(1 + i, t)),
                ..Sample::ZERO
            }
        })
        .collect()
}

/// The update configuration of these tests: one epoch, one minibatch of `n`, ε = [`CLIP_EPS`],
/// no KL stop, no gradient clipping, wide log-std bounds.
fn test_config(n: usize, entropy_coef: f32, critic_l2: f32) -> UpdateConfig {
    UpdateConfig {
        epochs: 1,
        minibatch: n,
        clip: CLIP_EPS as f32,
        target_kl: None,
        max_grad_norm: 1e30,
        critic_l2,
        entropy_coef,
        log_std_min: -20.0,
        log_std_max: 2.0,
    }
}

/// What `update::policy_gradient` computes for one minibatch holding all of `batch`.
struct CoreGradient<const OBS: usize, const H: usize, const ACT: usize> {
    loss: f32,
    clip_fraction: f32,
    cost_surrogate: Vec<f32>,
    dlogp: Vec<f32>,
    dkl: Vec<f32>,
    grad: GaussianPolicy<OBS, H, ACT>,
}

/// The behaviour policy a KL-reading objective (FOCOPS) measures the current one against: its
/// mean at each sample of a batch (`[n][A]`) and its log-std.
#[derive(Clone, Debug)]
struct OldPolicy {
    mean: Vec<f32>,
    log_std: Vec<f32>,
}

/// What `update::policy_gradient` computes for `objective` on one minibatch holding all of
/// `batch`, with the samples' behaviour means and the behaviour log-std from `old` (by default
/// the policy's own: objectives that do not read the KL ignore them).
fn core_policy_gradient<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    old: Option<&OldPolicy>,
    objective: &dyn Objective<M>,
    costs: &CostEstimate<M>,
    batch: &PolicyBatch,
    logp_old: &[f32],
    entropy_coef: f32,
) -> CoreGradient<OBS, H, ACT> {
    let n = batch.len();
    let mut samples = rollout_samples::<OBS, H, ACT, M>(policy, batch, logp_old, &[]);
    let mut old_log_std = policy.log_std;
    if let Some(old) = old {
        for (t, s) in samples.iter_mut().enumerate() {
            s.mean = row(&old.mean, t);
        }
        old_log_std = row(&old.log_std, 0);
    }
    let config = test_config(n, entropy_coef, 0.0);
    let mut work = Work::<OBS, H, ACT, M>::new(&samples);
    let loss = policy_gradient(
        policy,
        &old_log_std,
        objective,
        &samples,
        0..n,
        costs,
        &config,
        &mut work.workspace(),
    );
    CoreGradient {
        loss: loss.loss,
        clip_fraction: loss.clip_fraction,
        cost_surrogate: loss.cost_surrogate.to_vec(),
        dlogp: work.sample_grads.iter().map(|g| g.log_prob).collect(),
        dkl: work.sample_grads.iter().map(|g| g.kl).collect(),
        grad: work.policy_grad.clone(),
    }
}

/// The APPO objective with multipliers `lambda` and penalty `sigma` in force, having measured
/// `costs`. Its multiplier rules hold still when the update calls them again (λ frozen as in the
/// exterior-point variant, ρ = 1, and a noise bound κ so large it never binds), so the core and
/// the oracle see the same λ and σ.
fn appo_objective<const M: usize>(
    lambda: [f32; M],
    sigma: f32,
    costs: &CostEstimate<M>,
) -> Appo<M> {
    let mut appo = Appo::exterior_point(AppoConfig {
        sigma_init: sigma,
        sigma_max: sigma.max(1.0),
        rho: 1.0,
        noise_step: 1e30,
        // The loss's multiplier is λ itself: the oracle is given λ. (The damping's λ̂ is one
        // scalar per cost in front of the same backward pass; the core's tests check it by hand
        // and by finite differences.)
        damping: 0.0,
        ..AppoConfig::default()
    })
    .expect("valid APPO config");
    appo.before_update(costs);
    appo.set_multipliers(lambda, sigma);
    appo
}

/// The PDO objective with multipliers `lambda`; λ's own learning rate is 0 so `before_update`
/// leaves them as they are.
fn pdo_objective<const M: usize>(lambda: [f32; M]) -> Lagrangian<M> {
    let mut pdo = Lagrangian::new(LagrangianConfig {
        lambda_init: 0.0,
        lambda_lr: 0.0,
        lambda_max: 100.0,
        optimizer: LambdaOptimizer::Sgd,
    });
    pdo.set_lambda(lambda);
    pdo
}

/// The core's cost estimate whose episodic gap `J_c − b` is exactly `gap` (`b = 0`, so the
/// violation is in units of cost).
fn costs_with_gap<const M: usize>(gap: &[f64], horizon: f64) -> CostEstimate<M> {
    CostEstimate {
        episode_cost: narrow(gap),
        limit: [0.0; M],
        horizon: horizon as f32,
    }
}

/// One policy-loss scenario: the objective as appo-core runs it, the oracle's description of the
/// same loss, and the core's cost estimate.
struct Scenario<const M: usize> {
    name: String,
    objective: Box<dyn Objective<M>>,
    reference: PolicyLoss,
    costs: CostEstimate<M>,
    /// APPO: the intended `λ_i/σ + φ_i`; P3O: the intended `L_ci + g_i/H`; checked against the
    /// core's `L_ci` (empty for the others).
    hinge: Vec<f64>,
    /// FOCOPS: the behaviour policy of its KL.
    old: Option<OldPolicy>,
}

/// APPO with `λ = lambda`, `σ = sigma` and the offsets `g_i` chosen so that `λ_i/σ + φ_i` is
/// `hinge_i` at the batch's intended ratios (positive: the penalty is active; negative: the max
/// is 0). `λ`, `σ` and `g` are rounded to `f32` first, so core and oracle see the same values.
fn appo_scenario<const M: usize>(
    batch: &PolicyBatch,
    lambda: [f32; M],
    sigma: f32,
    hinge: [f64; M],
    horizon: f64,
) -> Scenario<M> {
    let lambda64 = widen(&lambda);
    let offset = widen(&narrow::<M>(&offsets_for(
        batch,
        &lambda64,
        f64::from(sigma),
        &hinge,
        horizon,
    )));
    // The core's φ is `(J_c − b) + H·(L_c − mean_t A^c_t)` (a control variate); the oracle's is
    // `H·L_c + g`, so the core's gap is `g + H·mean_t A^c_t`.
    let n = batch.len() as f64;
    let gap: Vec<f64> = (0..M)
        .map(|i| {
            let mean = (0..batch.len())
                .map(|t| f64::from(batch.cost_adv[t * M + i]))
                .sum::<f64>()
                / n;
            offset[i] + horizon * mean
        })
        .collect();
    let costs = costs_with_gap(&gap, horizon);
    Scenario {
        name: format!(
            "APPO M = {M}, H = {horizon}, λ = {lambda:?}, σ = {sigma}, λ/σ + φ ≈ {hinge:?}"
        ),
        objective: Box::new(appo_objective(lambda, sigma, &costs)),
        reference: PolicyLoss::Appo(AppoParams {
            clip_eps: f64::from(CLIP_EPS as f32),
            sigma: f64::from(sigma),
            lambda: lambda64,
            offset: offset.clone(),
            horizon,
        }),
        costs,
        hinge: hinge.to_vec(),
        old: None,
    }
}

/// PDO with multipliers `lambda`.
fn pdo_scenario<const M: usize>(lambda: [f32; M]) -> Scenario<M> {
    Scenario {
        name: format!("PDO M = {M}, λ = {lambda:?}"),
        objective: Box::new(pdo_objective(lambda)),
        reference: PolicyLoss::Pdo {
            lambda: widen(&lambda),
            clip_eps: f64::from(CLIP_EPS as f32),
        },
        costs: costs_with_gap(&[0.0; M], 1.0),
        hinge: Vec::new(),
        old: None,
    }
}

/// Runs `update::policy_gradient` for `scenario` on `policy` and `batch` (one minibatch) and
/// compares the loss, `∂loss/∂logp_t` and the gradient w.r.t. every policy parameter (mean
/// network and log-std) with burn. Returns the worst scaled parameter-gradient error.
fn check_policy_scenario<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    batch: &PolicyBatch,
    scenario: &Scenario<M>,
    entropy_coef: f32,
) -> f64 {
    let logp_old = logp_old_for(policy, batch);
    let core = core_policy_gradient(
        policy,
        scenario.old.as_ref(),
        scenario.objective.as_ref(),
        &scenario.costs,
        batch,
        &logp_old,
        entropy_coef,
    );
    let want = oracle::policy_loss_with_entropy(
        sizes::<OBS, H, ACT>(),
        &widen(&flat(&policy.mean)),
        &widen(&policy.log_std),
        batch,
        &widen(&logp_old),
        &scenario.reference,
        f64::from(entropy_coef),
    );
    let name = if entropy_coef == 0.0 {
        scenario.name.clone()
    } else {
        format!("{}, entropy {entropy_coef}", scenario.name)
    };
    oracle::assert_nontrivial(&name, &want.params);
    // The core sees the clip regions the batch was built with.
    let outside = batch
        .log_ratio
        .iter()
        .filter(|l| (l.exp() - 1.0).abs() > CLIP_EPS)
        .count();
    assert_eq!(
        core.clip_fraction,
        outside as f32 / batch.len() as f32,
        "{name}: clip fraction"
    );
    // ... and the side of the max it was meant to see: λ_i/σ + L_ci + g_i at the intended value.
    if let PolicyLoss::Appo(p) = &scenario.reference {
        for (i, &hinge) in scenario.hinge.iter().enumerate() {
            let got =
                p.lambda[i] / p.sigma + p.horizon * f64::from(core.cost_surrogate[i]) + p.offset[i];
            assert!(
                (got - hinge).abs() < 1e-4,
                "{name}: cost {i}: λ/σ + φ = {got}, meant {hinge}"
            );
        }
    }
    if let PolicyLoss::P3o(p) = &scenario.reference {
        for (i, &hinge) in scenario.hinge.iter().enumerate() {
            let got = f64::from(core.cost_surrogate[i]) + p.offset[i] / p.horizon;
            assert!(
                (got - hinge).abs() < 1e-4,
                "{name}: cost {i}: L_c + g/H = {got}, meant {hinge}"
            );
        }
    }
    if let PolicyLoss::Focops(p) = &scenario.reference {
        let kept = want.kl.iter().filter(|&&d| d != 0.0).count();
        println!(
            "{name}: {kept} of {} samples within δ = {}",
            batch.len(),
            p.kl_bound
        );
        oracle::assert_close(&format!("{name}: dloss/dKL"), &core.dkl, &want.kl, TOL);
    }
    oracle::assert_close(&format!("{name}: loss"), &[core.loss], &[want.loss], TOL);
    oracle::assert_close(
        &format!("{name}: dloss/dlogp"),
        &core.dlogp,
        &want.logp,
        TOL,
    );
    let dls = oracle::assert_close(
        &format!("{name}: dloss/dls"),
        &core.grad.log_std,
        &want.log_std,
        TOL,
    );
    let dtheta = oracle::assert_close(
        &format!("{name}: dloss/dθ"),
        &flat(&core.grad.mean),
        &want.params,
        TOL,
    );
    dls.err.max(dtheta.err)
}

/// Asserts that the batch really has samples below, inside and above the clip range.
fn assert_clip_regions(batch: &PolicyBatch) {
    let eps = CLIP_EPS;
    let below = batch.log_ratio.iter().any(|l| l.exp() < 1.0 - eps);
    let inside = batch.log_ratio.iter().any(|l| (l.exp() - 1.0).abs() < eps);
    let above = batch.log_ratio.iter().any(|l| l.exp() > 1.0 + eps);
    assert!(below && inside && above, "batch misses a clip region");
}

/// The APPO loss (eq. 14–16) through the policy: the loss, `∂loss/∂logp_t` and the gradient
/// w.r.t. every parameter of the mean network and the log-std equal burn's, within [`TOL`], with
/// one cost on each side of the max (`λ/σ + φ = +0.3` and `−0.3`) alone and together, and with
/// samples below, inside and above the clip range for both signs of each advantage.
#[test]
fn appo_loss_gradient_matches_burn() {
    const OBS: usize = 6;
    const H: usize = 16;
    const ACT: usize = 2;
    let mut rng = TestRng::new(30);
    let policy: GaussianPolicy<OBS, H, ACT> = random_policy(&mut rng);

    // One cost: 16 consecutive samples cover every clip region × sign combination.
    let batch1 = PolicyBatch::new(&mut rng, 45, OBS, ACT, 1);
    assert_clip_regions(&batch1);
    let mut worst = 0.0f64;
    for (lambda, sigma, hinge) in [
        (0.8, 2.0, 0.3),
        (0.8, 2.0, -0.3),
        (0.0, 0.5, 0.2),
        (0.0, 0.5, -0.2),
        (3.0, 10.0, 0.05),
    ] {
        for horizon in [1.0, 10.0] {
            let scenario = appo_scenario::<1>(&batch1, [lambda], sigma, [hinge], horizon);
            worst = worst.max(check_policy_scenario(&policy, &batch1, &scenario, 0.0));
        }
    }

    // Two costs, one on each side of the max, both ways round.
    let batch2 = PolicyBatch::new(&mut rng, 64, OBS, ACT, 2);
    assert_clip_regions(&batch2);
    for hinge in [[0.3, -0.3], [-0.3, 0.3], [0.25, 0.4]] {
        let scenario = appo_scenario::<2>(&batch2, [0.6, 0.2], 2.0, hinge, 1.0);
        worst = worst.max(check_policy_scenario(&policy, &batch2, &scenario, 0.0));
    }
    // The entropy bonus enters the log-std gradient.
    let scenario = appo_scenario::<2>(&batch2, [0.6, 0.2], 2.0, [0.3, -0.3], 4.0);
    worst = worst.max(check_policy_scenario(&policy, &batch2, &scenario, 0.05));
    println!("APPO loss: worst scaled error over all scenarios {worst:.3e} (tol {TOL:.0e})");
}

/// The PDO (PPO-Lagrangian) loss through the policy: loss, `∂loss/∂logp_t` and every parameter
/// gradient equal burn's, within [`TOL`], for one and two costs and several λ.
#[test]
fn pdo_loss_gradient_matches_burn() {
    const OBS: usize = 6;
    const H: usize = 16;
    const ACT: usize = 2;
    let mut rng = TestRng::new(40);
    let policy: GaussianPolicy<OBS, H, ACT> = random_policy(&mut rng);
    let batch1 = PolicyBatch::new(&mut rng, 45, OBS, ACT, 1);
    let batch2 = PolicyBatch::new(&mut rng, 64, OBS, ACT, 2);
    let mut worst = 0.0f64;
    for lambda in [0.0, 0.35, 4.0] {
        worst = worst.max(check_policy_scenario(
            &policy,
            &batch1,
            &pdo_scenario::<1>([lambda]),
            0.0,
        ));
    }
    worst = worst.max(check_policy_scenario(
        &policy,
        &batch2,
        &pdo_scenario::<2>([0.6, 1.5]),
        0.0,
    ));
    println!("PDO loss: worst scaled error over all scenarios {worst:.3e} (tol {TOL:.0e})");
}

/// FOCOPS with multipliers `nu`, temperature 1.5 and the mask at `kl_bound`, against `old`; ν's
/// learning rate is 0 so `before_update` leaves it.
fn focops_scenario<const M: usize>(nu: [f32; M], kl_bound: f32, old: &OldPolicy) -> Scenario<M> {
    let mut focops = Focops::new(FocopsConfig {
        kl_bound,
        nu_lr: 0.0,
        ..FocopsConfig::default()
    })
    .expect("valid FOCOPS config");
    focops.set_nu(nu);
    Scenario {
        name: format!("FOCOPS M = {M}, ν = {nu:?}, δ = {kl_bound}"),
        objective: Box::new(focops),
        reference: PolicyLoss::Focops(FocopsParams {
            nu: widen(&nu),
            temperature: f64::from(1.5f32),
            kl_bound: f64::from(kl_bound),
            old_mean: widen(&old.mean),
            old_log_std: widen(&old.log_std),
        }),
        costs: costs_with_gap(&[0.0; M], 1.0),
        hinge: Vec::new(),
        old: Some(old.clone()),
    }
}

/// A behaviour policy for `batch`: `policy`'s means plus noise in `±0.4`, its log-std plus 0.15,
/// and the mask bound δ (rounded to `f32`) in the widest gap of the samples' `KL(π_θ ‖ π_old)`.
fn behaviour_for<const OBS: usize, const H: usize, const ACT: usize>(
    rng: &mut TestRng,
    policy: &GaussianPolicy<OBS, H, ACT>,
    batch: &PolicyBatch,
) -> (OldPolicy, f32) {
    let mut mean = Vec::new();
    for t in 0..batch.len() {
        let m = policy.mean.forward(&row::<OBS>(&batch.obs, t));
        mean.extend(m.iter().map(|m| m + rng.uniform(-0.4, 0.4)));
    }
    let old = OldPolicy {
        mean,
        log_std: policy.log_std.iter().map(|l| l + 0.15).collect(),
    };
    let kls = direct_kls(
        sizes::<OBS, H, ACT>(),
        &widen(&flat(&policy.mean)),
        &widen(&policy.log_std),
        batch,
        &widen(&old.mean),
        &widen(&old.log_std),
    );
    let bound = widest_gap(&kls, 1e-3) as f32;
    (old, bound)
}

/// The FOCOPS loss through the policy, its KL included: loss, `∂loss/∂logp_t`, `∂loss/∂KL_t`
/// and every parameter gradient (the KL's through the mean network and the log-std) equal burn's,
/// within [`TOL`], with about half the samples beyond the mask's bound and none, for one and two
/// costs, with and without the entropy bonus.
#[test]
fn focops_loss_gradient_matches_burn() {
    const OBS: usize = 6;
    const H: usize = 16;
    const ACT: usize = 2;
    let mut rng = TestRng::new(50);
    let policy: GaussianPolicy<OBS, H, ACT> = random_policy(&mut rng);
    let batch1 = PolicyBatch::new(&mut rng, 45, OBS, ACT, 1);
    let batch2 = PolicyBatch::new(&mut rng, 64, OBS, ACT, 2);
    let (old1, bound1) = behaviour_for(&mut rng, &policy, &batch1);
    let (old2, bound2) = behaviour_for(&mut rng, &policy, &batch2);
    let mut worst = 0.0f64;
    for (nu, bound) in [(0.0, bound1), (0.8, bound1), (0.8, 100.0)] {
        let scenario = focops_scenario::<1>([nu], bound, &old1);
        worst = worst.max(check_policy_scenario(&policy, &batch1, &scenario, 0.0));
    }
    let scenario = focops_scenario::<2>([0.6, 1.5], bound2, &old2);
    worst = worst.max(check_policy_scenario(&policy, &batch2, &scenario, 0.0));
    worst = worst.max(check_policy_scenario(&policy, &batch2, &scenario, 0.05));
    println!("FOCOPS loss: worst scaled error over all scenarios {worst:.3e} (tol {TOL:.0e})");
}

/// P3O with `κ` and the gaps `g_i` chosen so that `L_ci + g_i/H` is `hinge_i` at the batch's
/// intended ratios (positive: the ℓ1 term is active).
fn p3o_scenario<const M: usize>(
    batch: &PolicyBatch,
    kappa: f32,
    hinge: [f64; M],
    horizon: f64,
) -> Scenario<M> {
    let offset = widen(&narrow::<M>(&p3o_offsets(batch, &hinge, horizon)));
    Scenario {
        name: format!("P3O M = {M}, H = {horizon}, κ = {kappa}, L_c + g/H ≈ {hinge:?}"),
        objective: Box::new(P3o::new(P3oConfig { kappa }).expect("valid P3O config")),
        reference: PolicyLoss::P3o(P3oParams {
            clip_eps: f64::from(CLIP_EPS as f32),
            kappa: f64::from(kappa),
            offset: offset.clone(),
            horizon,
        }),
        costs: costs_with_gap(&offset, horizon),
        hinge: hinge.to_vec(),
        old: None,
    }
}

/// The P3O loss through the policy: equal to burn's within [`TOL`] with each cost on both sides
/// of the ReLU, alone and together, at H = 1 and H = 10, with samples on every side of the clip.
#[test]
fn p3o_loss_gradient_matches_burn() {
    const OBS: usize = 6;
    const H: usize = 16;
    const ACT: usize = 2;
    let mut rng = TestRng::new(60);
    let policy: GaussianPolicy<OBS, H, ACT> = random_policy(&mut rng);
    let batch1 = PolicyBatch::new(&mut rng, 45, OBS, ACT, 1);
    let batch2 = PolicyBatch::new(&mut rng, 64, OBS, ACT, 2);
    assert_clip_regions(&batch1);
    let mut worst = 0.0f64;
    for hinge in [0.2, -0.2] {
        for horizon in [1.0, 10.0] {
            let scenario = p3o_scenario::<1>(&batch1, 20.0, [hinge], horizon);
            worst = worst.max(check_policy_scenario(&policy, &batch1, &scenario, 0.0));
        }
    }
    for hinge in [[0.3, -0.3], [-0.3, 0.3], [0.25, 0.4]] {
        let scenario = p3o_scenario::<2>(&batch2, 3.0, hinge, 4.0);
        worst = worst.max(check_policy_scenario(&policy, &batch2, &scenario, 0.0));
    }
    println!("P3O loss: worst scaled error over all scenarios {worst:.3e} (tol {TOL:.0e})");
}

/// IPO's and CPPO-PID's losses through the policy are PDO's with their multipliers: IPO's
/// barrier weight `κ/(b − J_c)` computed here in `f64` (inside the cap, and at it), CPPO-PID's
/// λ after a few controller steps.
#[test]
fn ipo_and_cppo_pid_loss_gradients_match_burn() {
    const OBS: usize = 6;
    const H: usize = 16;
    const ACT: usize = 2;
    let mut rng = TestRng::new(70);
    let policy: GaussianPolicy<OBS, H, ACT> = random_policy(&mut rng);
    let batch = PolicyBatch::new(&mut rng, 64, OBS, ACT, 2);
    let limit = [25.0f32, 10.0];
    let mut worst = 0.0f64;
    for episode_cost in [[24.98f32, 9.99], [24.995, 12.0], [5.0, 9.9]] {
        let costs = CostEstimate {
            episode_cost,
            limit,
            horizon: 1000.0,
        };
        let mut ipo = Ipo::<2>::new(IpoConfig::default()).expect("valid IPO config");
        ipo.before_update(&costs);
        let penalty: Vec<f64> = (0..2)
            .map(|i| {
                let p = 0.01 / (f64::from(limit[i]) - f64::from(episode_cost[i]) + 1e-8);
                if (0.0..=1.0).contains(&p) { p } else { 1.0 }
            })
            .collect();
        let scenario = Scenario {
            name: format!("IPO, J_c = {episode_cost:?}, b = {limit:?}"),
            objective: Box::new(ipo),
            reference: PolicyLoss::Pdo {
                lambda: penalty,
                clip_eps: f64::from(CLIP_EPS as f32),
            },
            costs,
            hinge: Vec::new(),
            old: None,
        };
        worst = worst.max(check_policy_scenario(&policy, &batch, &scenario, 0.0));
    }
    let mut pid = CppoPid::<2>::new(PidConfig::default()).expect("valid PID config");
    for j in [[40.0f32, 5.0], [38.0, 14.0], [33.0, 12.0]] {
        pid.before_update(&CostEstimate {
            episode_cost: j,
            limit,
            horizon: 1000.0,
        });
    }
    let lambda = widen(&pid.state().lambda);
    assert!(lambda.iter().all(|&l| l > 0.01), "λ = {lambda:?}");
    let scenario = Scenario {
        name: format!("CPPO-PID, λ = {lambda:?}"),
        objective: Box::new(pid),
        reference: PolicyLoss::Pdo {
            lambda,
            clip_eps: f64::from(CLIP_EPS as f32),
        },
        costs: costs_with_gap(&[0.0; 2], 1.0),
        hinge: Vec::new(),
        old: None,
    };
    worst = worst.max(check_policy_scenario(&policy, &batch, &scenario, 0.0));
    println!("IPO, CPPO-PID losses: worst scaled error {worst:.3e} (tol {TOL:.0e})");
}

/// `update::critic_gradient` — the gradient of `mean_t (V(s_t) − target_t)² + l2·‖θ‖²` — equals
/// burn's, within [`TOL`], with and without the L2 term, for the reward target and a cost target
/// and for a sample order that is not the identity; the MSE it returns matches too.
#[test]
fn critic_gradient_matches_burn() {
    const OBS: usize = 6;
    const H: usize = 16;
    const M: usize = 1;
    let n = 45;
    let mut rng = TestRng::new(60);
    let policy: GaussianPolicy<OBS, H, 2> = random_policy(&mut rng);
    let critic: Mlp<OBS, H, 1> = random_mlp(&mut rng);
    let batch = PolicyBatch::new(&mut rng, n, OBS, 2, M);
    let targets = vec![rng.vec(n, -2.0, 2.0), rng.vec(n, 0.0, 3.0)];
    let samples = rollout_samples::<OBS, H, 2, M>(&policy, &batch, &vec![0.0; n], &targets);
    // Every third sample, then the rest: a minibatch in shuffled order.
    let order: Vec<u32> = (0..n as u32)
        .filter(|t| t % 3 == 0)
        .chain((0..n as u32).filter(|t| t % 3 != 0))
        .collect();
    let obs: Vec<f32> = order
        .iter()
        .flat_map(|&t| row::<OBS>(&batch.obs, t as usize))
        .collect();
    let mut worst = 0.0f64;
    for (k, label) in [(0usize, "reward"), (1, "cost 0")] {
        let ordered_targets: Vec<f32> = order.iter().map(|&t| targets[k][t as usize]).collect();
        for l2 in [0.0f32, 0.01] {
            let mut tile = MlpCache::<H, 1>::new();
            let inputs = gather(&samples, &order);
            let mut grad = Mlp::<OBS, H, 1>::zeroed();
            let target = |s: &Sample<OBS, 2, M>| {
                if k == 0 {
                    s.reward_return
                } else {
                    s.cost_return[0]
                }
            };
            let mse = critic_gradient(
                &critic, &samples, &order, &inputs, target, l2, &mut tile, &mut grad,
            );
            let params = widen(&flat(&critic));
            let want = oracle::critic_loss_l2(
                sizes::<OBS, H, 1>(),
                &params,
                &obs,
                &ordered_targets,
                f64::from(l2),
            );
            let want_mse =
                oracle::critic_loss(sizes::<OBS, H, 1>(), &params, &obs, &ordered_targets);
            let name = format!("critic_gradient, {label} target, l2 = {l2}");
            oracle::assert_nontrivial(&name, &want.params);
            oracle::assert_close(&format!("{name}: MSE"), &[mse], &[want_mse.loss], TOL);
            let w = oracle::assert_close(&format!("{name}: dθ"), &flat(&grad), &want.params, TOL);
            worst = worst.max(w.err);
        }
    }
    println!("critic_gradient: worst scaled error {worst:.3e} (tol {TOL:.0e})");
}

// ---------------------------------------------------------------------------------------------
// The real update loop, as a black box.
// ---------------------------------------------------------------------------------------------

/// Adam with `β1 = β2 = 0` and learning rate = ε = [`PROBE`]: its first step is
/// `Δp = −PROBE·g/(|g| + PROBE)`, which is invertible, so the gradient `update()` applied can be
/// read back from the parameters it moved: `g = −PROBE·Δp/(PROBE − |Δp|)`.
const PROBE: f32 = 1000.0;

fn probe_adam<P: Parameters>() -> Adam<P> {
    Adam::new(AdamConfig {
        lr: PROBE,
        beta1: 0.0,
        beta2: 0.0,
        eps: PROBE,
    })
}

/// The gradient that moved `before` to `after` under [`probe_adam`].
fn gradient_from_step(before: &[f32], after: &[f32]) -> Vec<f32> {
    let probe = f64::from(PROBE);
    before
        .iter()
        .zip(after)
        .map(|(&b, &a)| {
            let step = f64::from(a) - f64::from(b);
            (-probe * step / (probe - step.abs())) as f32
        })
        .collect()
}

/// What `update()` did to every network, as gradients.
struct UpdateGradients {
    policy_loss: f32,
    policy_mean: Vec<f32>,
    policy_log_std: Vec<f32>,
    critics: Vec<Vec<f32>>,
}

/// Runs one `update()` with [`probe_adam`] on every network, and reads back the gradients it
/// applied.
fn run_update<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    policy: &GaussianPolicy<OBS, H, ACT>,
    critics: &[Mlp<OBS, H, 1>],
    objective: &mut dyn Objective<M>,
    costs: &CostEstimate<M>,
    samples: &[Sample<OBS, ACT, M>],
    config: &UpdateConfig,
) -> UpdateGradients {
    let mut agent = Agent::<OBS, H, ACT, M>::new(&AgentConfig::default(), 0);
    agent.policy = policy.clone();
    agent.reward_critic = critics[0].clone();
    for i in 0..M {
        agent.cost_critics[i] = critics[1 + i].clone();
        agent.cost_opts[i] = probe_adam();
    }
    agent.policy_opt = probe_adam();
    agent.reward_opt = probe_adam();

    let mut work = Work::<OBS, H, ACT, M>::new(samples);
    let stats = update(
        &mut agent,
        objective,
        samples,
        costs,
        config,
        &mut Rng::new(5),
        &mut work.workspace(),
    )
    .expect("update runs");
    assert_eq!(stats.epochs, 1);
    assert_eq!(stats.skipped_steps, 0, "a step was skipped");

    let mut after_critics = vec![&agent.reward_critic];
    after_critics.extend(agent.cost_critics.iter());
    UpdateGradients {
        policy_loss: stats.policy_loss,
        policy_mean: gradient_from_step(&flat(&policy.mean), &flat(&agent.policy.mean)),
        policy_log_std: gradient_from_step(&policy.log_std, &agent.policy.log_std),
        critics: critics
            .iter()
            .zip(after_critics)
            .map(|(before, after)| gradient_from_step(&flat(before), &flat(after)))
            .collect(),
    }
}

/// Checks one `update()` (one epoch, one shuffled minibatch holding all `n` samples) against
/// burn: the policy gradient for `scenario` with the entropy bonus, and the gradient of every
/// critic's `MSE + critic_l2·‖θ‖²`. Returns the worst scaled error.
fn check_update<const OBS: usize, const H: usize, const ACT: usize, const M: usize>(
    seed: u64,
    n: usize,
    make: impl Fn(&PolicyBatch) -> Scenario<M>,
) -> f64 {
    let mut rng = TestRng::new(seed);
    let policy: GaussianPolicy<OBS, H, ACT> = random_policy(&mut rng);
    let critics: Vec<Mlp<OBS, H, 1>> = (0..=M).map(|_| random_mlp(&mut rng)).collect();
    let batch = PolicyBatch::new(&mut rng, n, OBS, ACT, M);
    let targets: Vec<Vec<f32>> = (0..=M).map(|_| rng.vec(n, -2.0, 2.0)).collect();
    let logp_old = logp_old_for(&policy, &batch);
    let samples = rollout_samples::<OBS, H, ACT, M>(&policy, &batch, &logp_old, &targets);
    let mut scenario = make(&batch);
    let config = test_config(n, 0.01, 0.01);
    let got = run_update(
        &policy,
        &critics,
        scenario.objective.as_mut(),
        &scenario.costs,
        &samples,
        &config,
    );

    let want = oracle::policy_loss_with_entropy(
        sizes::<OBS, H, ACT>(),
        &widen(&flat(&policy.mean)),
        &widen(&policy.log_std),
        &batch,
        &widen(&logp_old),
        &scenario.reference,
        f64::from(config.entropy_coef),
    );
    let name = format!("update(), {}", scenario.name);
    oracle::assert_nontrivial(&name, &want.params);
    oracle::assert_close(
        &format!("{name}: loss"),
        &[got.policy_loss],
        &[want.loss],
        TOL,
    );
    let mut worst = 0.0f64;
    let mut record = |w: oracle::Worst| worst = worst.max(w.err);
    record(oracle::assert_close(
        &format!("{name}: dθ"),
        &got.policy_mean,
        &want.params,
        TOL,
    ));
    record(oracle::assert_close(
        &format!("{name}: dls"),
        &got.policy_log_std,
        &want.log_std,
        TOL,
    ));
    for (i, (critic, grad)) in critics.iter().zip(&got.critics).enumerate() {
        let want = oracle::critic_loss_l2(
            sizes::<OBS, H, 1>(),
            &widen(&flat(critic)),
            &batch.obs,
            &targets[i],
            f64::from(config.critic_l2),
        );
        let label = if i == 0 {
            "reward critic".to_string()
        } else {
            format!("cost critic {}", i - 1)
        };
        record(oracle::assert_close(
            &format!("{name}: {label} dθ"),
            grad,
            &want.params,
            TOL,
        ));
    }
    worst
}

/// The real `update()` loop applies burn's gradients: one epoch, one (shuffled) minibatch, on
/// APPO (two costs, one on each side of the max, both ways round; one cost active and inactive)
/// and PDO, including the entropy bonus on the log-std and every critic's
/// `MSE + critic_l2·‖θ‖²` (reward critic and each cost critic). The gradients are read back
/// through an invertible first Adam step ([`PROBE`]); tolerance [`TOL`].
#[test]
fn update_applies_burn_gradients() {
    const OBS: usize = 6;
    const H: usize = 16;
    const ACT: usize = 2;
    let mut worst = 0.0f64;
    for hinge in [[0.3, -0.3], [-0.3, 0.3]] {
        worst = worst.max(check_update::<OBS, H, ACT, 2>(50, 45, |b| {
            appo_scenario(b, [0.6, 0.2], 2.0, hinge, 1.0)
        }));
    }
    for hinge in [0.3, -0.3] {
        worst = worst.max(check_update::<OBS, H, ACT, 1>(51, 40, |b| {
            appo_scenario(b, [0.8], 2.0, [hinge], 10.0)
        }));
    }
    worst = worst.max(check_update::<OBS, H, ACT, 2>(52, 45, |_| {
        pdo_scenario([0.6, 1.5])
    }));
    println!("update(): worst scaled error over all scenarios {worst:.3e} (tol {TOL:.0e})");
}

// ---------------------------------------------------------------------------------------------
// The Fisher-vector product of the trust-region methods.
// ---------------------------------------------------------------------------------------------

/// `Fisher::apply` over `n` samples (several tiles, the last one partial) against the same
/// product from burn: the mean block `(1/n) Σ_t J_tᵀ diag(1/σ²) J_t v` with the Jacobian rows
/// `J_tj = ∂μ_tj/∂θ` from one burn backward pass each, the log-std block `2v`, plus `δv`.
///
/// burn 0.22 has no double backward (`AutodiffBackend::grad` returns the gradient as an
/// inner-backend tensor, outside the autodiff graph, so a Hessian-vector product of the KL
/// cannot be taken), hence the Jacobian. The log-std block is the closed form `2`, which the
/// core's own test checks against second differences of the KL.
fn check_fisher<const OBS: usize, const H: usize, const ACT: usize>(seed: u64, n: usize) -> f64 {
    let mut rng = TestRng::new(seed);
    let policy: GaussianPolicy<OBS, H, ACT> = random_policy(&mut rng);
    let direction: GaussianPolicy<OBS, H, ACT> = random_policy(&mut rng);
    let x = rng.vec(n * OBS, -1.5, 1.5);
    let damping = 0.1f32;

    let mut tiles: Vec<Tile<OBS>> = vec![[[0.0; TILE]; OBS]; n.div_ceil(TILE)];
    for t in 0..n {
        for k in 0..OBS {
            tiles[t / TILE][k][t % TILE] = x[t * OBS + k];
        }
    }
    let mut caches = vec![MlpCache::<H, ACT>::new(); tiles.len()];
    let fisher = Fisher::new(&policy, &tiles, n, damping, &mut caches).expect("valid batch");
    let mut product = Box::new(GaussianPolicy::<OBS, H, ACT>::zeroed_like());
    fisher.apply(&direction, &mut product);

    let device = oracle::device();
    let reference =
        oracle::Mlp::from_flat(sizes::<OBS, H, ACT>(), &widen(&flat(&policy.mean)), &device);
    let xt = oracle::constant(&widen(&x), n, OBS, &device);
    let v = widen(&flat(&direction.mean));
    let mut want = vec![0.0f64; v.len()];
    for t in 0..n {
        for j in 0..ACT {
            let mut pick = vec![0.0; n * ACT];
            pick[t * ACT + j] = 1.0;
            let grads = (reference.forward(xt.clone()) * oracle::constant(&pick, n, ACT, &device))
                .sum()
                .backward();
            let jacobian_row = reference.grads(&grads).flat();
            let jv: f64 = jacobian_row.iter().zip(&v).map(|(a, b)| a * b).sum();
            let weight = (-2.0 * f64::from(policy.log_std[j])).exp() / n as f64;
            for (w, &a) in want.iter_mut().zip(&jacobian_row) {
                *w += weight * jv * a;
            }
        }
    }
    for (w, &vi) in want.iter_mut().zip(&v) {
        *w += f64::from(damping) * vi;
    }
    let want_log_std: Vec<f64> = direction
        .log_std
        .iter()
        .map(|&l| (2.0 + f64::from(damping)) * f64::from(l))
        .collect();

    let tag = format!("Fisher, policy {OBS} → {H} → {H} → {ACT}, n = {n}");
    oracle::assert_nontrivial(&tag, &want);
    let mean = oracle::assert_close(
        &format!("{tag}: mean block"),
        &flat(&product.mean),
        &want,
        TOL,
    );
    let log_std = oracle::assert_close(
        &format!("{tag}: log-std block"),
        &product.log_std,
        &want_log_std,
        TOL,
    );
    mean.err.max(log_std.err)
}

/// The Fisher-vector product equals burn's, within [`TOL`], for a small odd-sized policy and for
/// point-goal's 60 → 64 → 64 → 2.
#[test]
fn fisher_vector_product_matches_burn_jacobian() {
    let worst = check_fisher::<5, 7, 3>(60, 21).max(check_fisher::<60, 64, 2>(61, 20));
    println!("Fisher: worst scaled error {worst:.3e} (tol {TOL:.0e})");
}
