//! Forward-mode products through the MLP: `J v`, the derivative of the outputs along a direction
//! `v` in parameter space, where the backward pass gives the other direction, `Jᵀ u`.
//!
//! A dense layer `y = W x + b` moved along `(V, c)` with its input moving along `ẋ` changes at
//! the rate `ẏ = c + V x + W ẋ`; tanh turns a tangent `ṫ` into `(1 − h²) ⊙ ṫ` with `h` its
//! output. The trust-region methods need `J v` for the Fisher-vector product `Jᵀ D J v`
//! (`trust_region::fisher`): one forward-mode pass here, then the existing backward pass.

use super::mlp::tanh_backward;
use super::{Dense, Mlp, MlpCache, Separate, TILE, Tile};

/// Outputs that share one pass over the inputs (as in the dense forward pass).
const BLOCK: usize = 4;

/// `dy[o][t] = dir.b[o] + Σ_k dir.W[o][k]·x[k][t] + Σ_k W[o][k]·dx[k][t]`: the bias, then the
/// direction's weights in `k` order, then the layer's weights in `k` order.
fn dense_tangent<const I: usize, const O: usize>(
    layer: &Dense<I, O>,
    dir: &Dense<I, O>,
    x: &Tile<I>,
    dx: &Tile<I>,
    dy: &mut Tile<O>,
) {
    let mut o = 0;
    while o + BLOCK <= O {
        dense_tangent_rows::<BLOCK, I, O>(layer, dir, x, dx, o, dy);
        o += BLOCK;
    }
    while o < O {
        dense_tangent_rows::<1, I, O>(layer, dir, x, dx, o, dy);
        o += 1;
    }
}

/// Rows `o..o + R` of [`dense_tangent`]: `R` independent accumulators share each input row.
fn dense_tangent_rows<const R: usize, const I: usize, const O: usize>(
    layer: &Dense<I, O>,
    dir: &Dense<I, O>,
    x: &Tile<I>,
    dx: &Tile<I>,
    o: usize,
    dy: &mut Tile<O>,
) {
    let mut acc = [[0.0f32; TILE]; R];
    for b in 0..R {
        acc[b] = [dir.bias[o + b]; TILE];
    }
    for (weights, input) in [(dir, x), (layer, dx)] {
        for k in 0..I {
            let xk = &input[k];
            for b in 0..R {
                let w = weights.weight[o + b][k];
                for t in 0..TILE {
                    acc[b][t] += w * xk[t];
                }
            }
        }
    }
    dy[o..o + R].copy_from_slice(&acc);
}

impl<const I: usize, const H: usize, const O: usize> Mlp<I, H, O> {
    /// Forward-mode product of one tile: writes into `dy` the directional derivative of the
    /// outputs along `direction` (a parameter change of the same shape),
    /// `dy[·][t] = d/dε y(θ + ε·direction; x_t)` at ε = 0, for every sample of the tile.
    /// `cache` must hold [`Mlp::forward_tile`] of `x` at these parameters. The inputs are data,
    /// so the first layer's tangent is `c₁ + V₁ x` (the direction's own forward pass); every sum
    /// keeps the fixed order of [`dense_tangent`], so the result has the same bits for a sample
    /// wherever in a tile it sits.
    pub fn jvp_tile(
        &self,
        direction: &Self,
        x: &Tile<I>,
        cache: &MlpCache<H, O>,
        dy: &mut Tile<O>,
    ) {
        let mut d1 = [[0.0; TILE]; H];
        direction.l1.forward_tile::<Separate>(x, &mut d1);
        tanh_backward(&cache.h1, &mut d1);
        let mut d2 = [[0.0; TILE]; H];
        dense_tangent(&self.l2, &direction.l2, &cache.h1, &d1, &mut d2);
        tanh_backward(&cache.h2, &mut d2);
        dense_tangent(&self.l3, &direction.l3, &cache.h2, &d2, dy);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Init, Parameters, vector};
    use crate::rng::Rng;

    type Net = Mlp<3, 6, 5>;

    fn random_tile<const F: usize>(rng: &mut Rng, scale: f32) -> Tile<F> {
        let mut x = [[0.0; TILE]; F];
        for row in x.iter_mut() {
            for v in row.iter_mut() {
                *v = scale * rng.normal();
            }
        }
        x
    }

    /// Central differences of the forward pass along `v`, step 1e-3, for every output of every
    /// sample of a full tile (five outputs cover the four-row blocks and the remainder rows).
    #[test]
    fn jvp_matches_central_differences_of_the_forward_pass() {
        let mut rng = Rng::new(5);
        let net = Net::init(Init::KaimingUniform, 1.0, &mut rng);
        let mut v = Net::init(Init::KaimingUniform, 1.0, &mut rng);
        v.visit_mut(&mut |s| s.iter_mut().for_each(|x| *x *= 2.0 * rng.normal()));
        let x = random_tile::<3>(&mut rng, 1.5);
        let mut cache = MlpCache::new();
        net.forward_tile(&x, &mut cache);
        let mut dy = [[0.0; TILE]; 5];
        net.jvp_tile(&v, &x, &cache, &mut dy);

        let h = 1e-3f32;
        let moved = |eps: f32| {
            let mut m = net.clone();
            vector::axpy(&mut m, eps, &v);
            m
        };
        let (up, down) = (moved(h), moved(-h));
        let mut worst = 0.0f64;
        for t in 0..TILE {
            let xt = [x[0][t], x[1][t], x[2][t]];
            let (yu, yd) = (up.forward(&xt), down.forward(&xt));
            for o in 0..5 {
                let numeric = (yu[o] as f64 - yd[o] as f64) / (2.0 * h as f64);
                let err = (numeric - dy[o][t] as f64).abs() / (1.0 + numeric.abs());
                worst = worst.max(err);
            }
        }
        assert!(worst < 5e-4, "worst scaled error {worst}");
    }

    /// `J v` is linear in `v`, and a direction that moves only the last bias moves each output by
    /// exactly that bias component.
    #[test]
    fn jvp_is_linear_and_exact_on_the_output_bias() {
        let mut rng = Rng::new(6);
        let net = Net::init(Init::KaimingUniform, 1.0, &mut rng);
        let a = Net::init(Init::KaimingUniform, 1.0, &mut rng);
        let b = Net::init(Init::KaimingUniform, 1.0, &mut rng);
        let x = random_tile::<3>(&mut rng, 1.0);
        let mut cache = MlpCache::new();
        net.forward_tile(&x, &mut cache);
        let jvp = |v: &Net| {
            let mut dy = [[0.0; TILE]; 5];
            net.jvp_tile(v, &x, &cache, &mut dy);
            dy
        };
        let mut sum = a.clone();
        vector::axpy(&mut sum, 3.0, &b);
        let (ja, jb, js) = (jvp(&a), jvp(&b), jvp(&sum));
        for o in 0..5 {
            for t in 0..TILE {
                let want = ja[o][t] + 3.0 * jb[o][t];
                assert!((js[o][t] - want).abs() < 1e-5 * (1.0 + want.abs()));
            }
        }
        let mut bias_only = Net::zeroed();
        bias_only.l3.bias = [0.5, -1.0, 2.0, 0.25, -3.0];
        let j = jvp(&bias_only);
        for o in 0..5 {
            assert!(j[o].iter().all(|&d| d == bias_only.l3.bias[o]));
        }
    }
}
