//! Seeded weight initialisation, as OmniSafe offers it.

use super::{Dense, Mlp};
use crate::{math, rng::Rng};

/// How weights are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// PyTorch's `kaiming_uniform_(a = √5)` (OmniSafe's default): `U(−1/√fan_in, 1/√fan_in)`
    /// for weights and biases.
    KaimingUniform,
    /// Orthogonal rows or columns (modified Gram–Schmidt on a Gaussian matrix, i.e. QR with a
    /// positive diagonal) times `gain`, biases zero (as CleanRL; OmniSafe uses gain √2 and keeps
    /// PyTorch's default bias).
    Orthogonal {
        /// Scale of the orthonormal matrix.
        gain: f32,
    },
}

impl<const I: usize, const O: usize> Dense<I, O> {
    /// A freshly initialised layer; the output layer of a policy is often given a small gain.
    pub fn init(init: Init, rng: &mut Rng) -> Self {
        let mut layer = Self::zeroed();
        match init {
            Init::KaimingUniform => {
                let bound = 1.0 / math::sqrt(I as f32);
                for row in layer.weight.iter_mut() {
                    for w in row.iter_mut() {
                        *w = (2.0 * rng.uniform() - 1.0) * bound;
                    }
                }
                for b in layer.bias.iter_mut() {
                    *b = (2.0 * rng.uniform() - 1.0) * bound;
                }
            }
            Init::Orthogonal { gain } => orthogonal(&mut layer.weight, gain, rng),
        }
        layer
    }
}

/// Fills `w` (O × I) with a scaled matrix whose shorter side is orthonormal.
fn orthogonal<const I: usize, const O: usize>(w: &mut [[f32; I]; O], gain: f32, rng: &mut Rng) {
    // Orthonormalise the rows when there are no more rows than columns, else the columns.
    let rows_orthonormal = O <= I;
    let (count, len) = if rows_orthonormal { (O, I) } else { (I, O) };
    let get =
        |w: &[[f32; I]; O], v: usize, e: usize| if rows_orthonormal { w[v][e] } else { w[e][v] };
    for row in w.iter_mut() {
        for x in row.iter_mut() {
            *x = rng.normal();
        }
    }
    for v in 0..count {
        for u in 0..v {
            let mut dot = 0.0;
            for e in 0..len {
                dot += get(w, v, e) * get(w, u, e);
            }
            for e in 0..len {
                let value = get(w, v, e) - dot * get(w, u, e);
                if rows_orthonormal {
                    w[v][e] = value
                } else {
                    w[e][v] = value
                }
            }
        }
        let mut norm_sq = 0.0;
        for e in 0..len {
            norm_sq += get(w, v, e) * get(w, v, e);
        }
        let inv = 1.0 / math::sqrt(math::max(norm_sq, 1e-30));
        for e in 0..len {
            let value = get(w, v, e) * inv;
            if rows_orthonormal {
                w[v][e] = value
            } else {
                w[e][v] = value
            }
        }
    }
    for row in w.iter_mut() {
        for x in row.iter_mut() {
            *x *= gain;
        }
    }
}

impl<const I: usize, const H: usize, const O: usize> Mlp<I, H, O> {
    /// A freshly initialised network; `output_gain` scales the last layer (0.01 for a policy's
    /// mean makes the initial actions near zero, 1.0 for critics).
    pub fn init(init: Init, output_gain: f32, rng: &mut Rng) -> Self {
        let l1 = Dense::init(init, rng);
        let l2 = Dense::init(init, rng);
        let mut l3: Dense<H, O> = Dense::init(init, rng);
        for row in l3.weight.iter_mut() {
            row.iter_mut().for_each(|w| *w *= output_gain);
        }
        l3.bias.iter_mut().for_each(|b| *b *= output_gain);
        Self { l1, l2, l3 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_rows_are_orthonormal() {
        let mut rng = Rng::new(5);
        let layer: Dense<8, 4> = Dense::init(Init::Orthogonal { gain: 1.0 }, &mut rng);
        for a in 0..4 {
            for b in 0..4 {
                let dot: f32 = (0..8)
                    .map(|k| layer.weight[a][k] * layer.weight[b][k])
                    .sum();
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-5, "{a},{b}: {dot}");
            }
        }
        let tall: Dense<3, 6> = Dense::init(Init::Orthogonal { gain: 2.0 }, &mut rng);
        for a in 0..3 {
            let dot: f32 = (0..6).map(|o| tall.weight[o][a] * tall.weight[o][a]).sum();
            assert!((dot - 4.0).abs() < 1e-4);
        }
    }
}
