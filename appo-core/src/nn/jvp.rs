//! Forward-mode products through the MLP: `J v`, the derivative of the outputs along a direction
//! `v` in parameter space, where the backward pass gives the other direction, `Jᵀ u`.
//!
//! A dense layer `y = W x + b` moved along `(V, c)` with its input moving along `ẋ` changes at
//! the rate `ẏ = c + V x + W ẋ`; tanh turns a tangent `ṫ` into `(1 − h²) ⊙ ṫ` with `h` its
//! output. The trust-region methods need `J v` for the Fisher-vector product `Jᵀ D J v`
//! (`trust_region::fisher`): one forward-mode pass here, then the existing backward pass.
//! [`Dense::tangent_tile`] is a kernel like the layer's forward pass ([`Kernels::dense_tangent`]),
//! so a host runs it in its wide copies.

use super::{Dense, Kernels, Mlp, MlpCache, MulAdd, PORTABLE, TILE, Tile};

/// Outputs that share one pass over the inputs (as in the dense forward pass).
const BLOCK: usize = 4;

impl<const I: usize, const O: usize> Dense<I, O> {
    /// [`Dense::tangent_tile_by`] with the default block.
    #[inline(always)]
    pub fn tangent_tile<A: MulAdd>(&self, dir: &Self, x: &Tile<I>, dx: &Tile<I>, dy: &mut Tile<O>) {
        self.tangent_tile_by::<A, BLOCK>(dir, x, dx, dy);
    }

    /// The layer's tangent on a tile, `dy[o][t] = dir.b[o] + Σ_k dir.W[o][k]·x[k][t] +
    /// Σ_k W[o][k]·dx[k][t]`: the bias, then the direction's weights in `k` order, then the
    /// layer's in `k` order, each term added by `A`. `R` outputs share each input row (what is
    /// left, `BLOCK` and then one at a time); the blocking changes no bit, each output's sum
    /// keeps its order.
    #[inline(always)]
    pub fn tangent_tile_by<A: MulAdd, const R: usize>(
        &self,
        dir: &Self,
        x: &Tile<I>,
        dx: &Tile<I>,
        dy: &mut Tile<O>,
    ) {
        let mut o = 0;
        while o + R <= O {
            self.tangent_rows::<A, R>(dir, x, dx, o, dy);
            o += R;
        }
        while R > BLOCK && o + BLOCK <= O {
            self.tangent_rows::<A, BLOCK>(dir, x, dx, o, dy);
            o += BLOCK;
        }
        while o < O {
            self.tangent_rows::<A, 1>(dir, x, dx, o, dy);
            o += 1;
        }
    }

    /// Rows `o..o + R` of [`Dense::tangent_tile_by`]: `R` independent accumulators.
    #[inline(always)]
    fn tangent_rows<A: MulAdd, const R: usize>(
        &self,
        dir: &Self,
        x: &Tile<I>,
        dx: &Tile<I>,
        o: usize,
        dy: &mut Tile<O>,
    ) {
        let mut acc = [[0.0f32; TILE]; R];
        for b in 0..R {
            acc[b] = [dir.bias[o + b]; TILE];
        }
        for (weights, input) in [(dir, x), (self, dx)] {
            for k in 0..I {
                let xk = &input[k];
                for b in 0..R {
                    let w = weights.weight[o + b][k];
                    for t in 0..TILE {
                        acc[b][t] = A::mul_add(w, xk[t], acc[b][t]);
                    }
                }
            }
        }
        dy[o..o + R].copy_from_slice(&acc);
    }
}

impl<const I: usize, const H: usize, const O: usize> Mlp<I, H, O> {
    /// [`Mlp::jvp_tile_with`] on the [`PORTABLE`] kernels.
    pub fn jvp_tile(
        &self,
        direction: &Self,
        x: &Tile<I>,
        cache: &MlpCache<H, O>,
        dy: &mut Tile<O>,
    ) {
        self.jvp_tile_with(&PORTABLE, direction, x, cache, dy);
    }

    /// Forward-mode product of one tile on `kernels`: writes into `dy` the directional
    /// derivative of the outputs along `direction` (a parameter change of the same shape),
    /// `dy[·][t] = d/dε y(θ + ε·direction; x_t)` at ε = 0, for every sample of the tile.
    /// `cache` must hold the forward pass of `x` at these parameters. The inputs are data, so
    /// the first layer's tangent is `c₁ + V₁ x` (the direction's own forward pass); every sum
    /// keeps the fixed order of [`Dense::tangent_tile_by`], so the result has the same bits for a
    /// sample wherever in a tile it sits, and on every copy of kernels with the same rounding.
    pub fn jvp_tile_with<K: Kernels>(
        &self,
        kernels: &K,
        direction: &Self,
        x: &Tile<I>,
        cache: &MlpCache<H, O>,
        dy: &mut Tile<O>,
    ) {
        let mut d1 = [[0.0; TILE]; H];
        kernels.dense_forward(&direction.l1, x, &mut d1);
        kernels.tanh_backward(&cache.h1, &mut d1);
        let mut d2 = [[0.0; TILE]; H];
        kernels.dense_tangent(&self.l2, &direction.l2, &cache.h1, &d1, &mut d2);
        kernels.tanh_backward(&cache.h2, &mut d2);
        kernels.dense_tangent(&self.l3, &direction.l3, &cache.h2, &d2, dy);
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::vec::Vec;

    use super::*;
    use crate::nn::{Fused, Init, Parameters, Separate, vector};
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

    /// Every block size of the tangent (what the host's wide copies use: 4 on AVX2, 12 on
    /// AVX-512) gives the bits of the plain loops in the documented order, for both roundings:
    /// 11 outputs leave remainders after blocks of 3, 4, 8 and 12.
    #[test]
    fn every_tangent_block_size_gives_the_plain_loops_bits() {
        fn check<A: MulAdd>() {
            const I: usize = 7;
            const O: usize = 11;
            let value = |i: usize| ((i * 7919) % 1000) as f32 / 250.0 - 2.0;
            let mut layer = Dense::<I, O>::zeroed();
            let mut dir = Dense::<I, O>::zeroed();
            for o in 0..O {
                layer.bias[o] = value(o);
                dir.bias[o] = value(o + 50);
                for k in 0..I {
                    layer.weight[o][k] = value(o * I + k + 100);
                    dir.weight[o][k] = value(o * I + k + 900);
                }
            }
            let mut x = [[0.0f32; TILE]; I];
            let mut dx = [[0.0f32; TILE]; I];
            for k in 0..I {
                for t in 0..TILE {
                    x[k][t] = value(k * TILE + t + 2000);
                    dx[k][t] = value(k * TILE + t + 4000);
                }
            }
            let mut want = [[0.0f32; TILE]; O];
            for o in 0..O {
                for t in 0..TILE {
                    let mut acc = dir.bias[o];
                    for k in 0..I {
                        acc = A::mul_add(dir.weight[o][k], x[k][t], acc);
                    }
                    for k in 0..I {
                        acc = A::mul_add(layer.weight[o][k], dx[k][t], acc);
                    }
                    want[o][t] = acc;
                }
            }
            fn blocked<A: MulAdd, const R: usize>(
                layer: &Dense<7, 11>,
                dir: &Dense<7, 11>,
                x: &Tile<7>,
                dx: &Tile<7>,
            ) -> Tile<11> {
                let mut dy = [[f32::NAN; TILE]; 11];
                layer.tangent_tile_by::<A, R>(dir, x, dx, &mut dy);
                dy
            }
            let bits = |t: &Tile<O>| {
                t.as_flattened()
                    .iter()
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>()
            };
            let want = bits(&want);
            assert_eq!(bits(&blocked::<A, 1>(&layer, &dir, &x, &dx)), want, "R = 1");
            assert_eq!(bits(&blocked::<A, 3>(&layer, &dir, &x, &dx)), want, "R = 3");
            assert_eq!(bits(&blocked::<A, 4>(&layer, &dir, &x, &dx)), want, "R = 4");
            assert_eq!(bits(&blocked::<A, 8>(&layer, &dir, &x, &dx)), want, "R = 8");
            assert_eq!(
                bits(&blocked::<A, 12>(&layer, &dir, &x, &dx)),
                want,
                "R = 12"
            );
            let mut default = [[0.0f32; TILE]; O];
            layer.tangent_tile::<A>(&dir, &x, &dx, &mut default);
            assert_eq!(bits(&default), want, "default block");
        }
        check::<Separate>();
        check::<Fused>();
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
