//! A fully connected layer `y = W x + b`.

use super::{TILE, Tile};

/// Outputs (forward) or inputs (backward) that share one pass over the other dimension.
const BLOCK: usize = 4;

/// Weight-gradient rows that share one pass over a tile's inputs.
const GRAD_ROWS: usize = 2;

/// A dense layer from `I` inputs to `O` outputs. `weight[o][k]` multiplies input `k` for output
/// `o`; the layout is row-major (out × in), as in PyTorch's `nn.Linear`.
#[derive(Clone, Debug, PartialEq)]
pub struct Dense<const I: usize, const O: usize> {
    /// Weights, out × in.
    pub weight: [[f32; I]; O],
    /// Biases, one per output.
    pub bias: [f32; O],
}

impl<const I: usize, const O: usize> Dense<I, O> {
    /// All weights and biases zero.
    pub const fn zeroed() -> Self {
        Self {
            weight: [[0.0; I]; O],
            bias: [0.0; O],
        }
    }

    /// One sample: `y[o] = b[o] + Σ_k W[o][k]·x[k]`, summed in `k` order. Four outputs share
    /// each load of `x[k]` (four independent sums, each still in `k` order).
    pub fn forward(&self, x: &[f32; I], y: &mut [f32; O]) {
        let mut o = 0;
        while o + 4 <= O {
            let (r0, r1, r2, r3) = (
                &self.weight[o],
                &self.weight[o + 1],
                &self.weight[o + 2],
                &self.weight[o + 3],
            );
            let (mut a0, mut a1, mut a2, mut a3) = (
                self.bias[o],
                self.bias[o + 1],
                self.bias[o + 2],
                self.bias[o + 3],
            );
            for k in 0..I {
                let xk = x[k];
                a0 += r0[k] * xk;
                a1 += r1[k] * xk;
                a2 += r2[k] * xk;
                a3 += r3[k] * xk;
            }
            (y[o], y[o + 1], y[o + 2], y[o + 3]) = (a0, a1, a2, a3);
            o += 4;
        }
        while o < O {
            let row = &self.weight[o];
            let mut acc = self.bias[o];
            for k in 0..I {
                acc += row[k] * x[k];
            }
            y[o] = acc;
            o += 1;
        }
    }

    /// A tile of samples; each sample gets exactly the operations of [`Dense::forward`].
    /// Outputs go [`BLOCK`] at a time: each loaded input row feeds that many independent
    /// accumulators (enough to hide the adder's latency on a wide core).
    pub fn forward_tile(&self, x: &Tile<I>, y: &mut Tile<O>) {
        let mut o = 0;
        while o + BLOCK <= O {
            let mut acc = [[0.0f32; TILE]; BLOCK];
            for b in 0..BLOCK {
                acc[b] = [self.bias[o + b]; TILE];
            }
            for k in 0..I {
                let xk = &x[k];
                for b in 0..BLOCK {
                    let w = self.weight[o + b][k];
                    for t in 0..TILE {
                        acc[b][t] += w * xk[t];
                    }
                }
            }
            y[o..o + BLOCK].copy_from_slice(&acc);
            o += BLOCK;
        }
        while o < O {
            let row = &self.weight[o];
            let mut acc = [self.bias[o]; TILE];
            for k in 0..I {
                let w = row[k];
                for t in 0..TILE {
                    acc[t] += w * x[k][t];
                }
            }
            y[o] = acc;
            o += 1;
        }
    }

    /// Accumulates parameter gradients of the first `n` samples of a tile:
    /// `gW[o][k] += Σ_t dy[o][t]·x[k][t]`, `gb[o] += Σ_t dy[o][t]`, samples in order.
    pub fn backward_params(&self, x: &Tile<I>, dy: &Tile<O>, n: usize, grad: &mut Self) {
        let n = n.min(TILE);
        // Sample-major copy of the inputs, so the inner loop runs across weights of one row.
        let mut xs = [[0.0f32; I]; TILE];
        for k in 0..I {
            for t in 0..n {
                xs[t][k] = x[k][t];
            }
        }
        let mut o = 0;
        while o + GRAD_ROWS <= O {
            let mut rows = [[0.0f32; I]; GRAD_ROWS];
            rows.copy_from_slice(&grad.weight[o..o + GRAD_ROWS]);
            for t in 0..n {
                let xt = &xs[t];
                for b in 0..GRAD_ROWS {
                    let d = dy[o + b][t];
                    for k in 0..I {
                        rows[b][k] += d * xt[k];
                    }
                }
            }
            grad.weight[o..o + GRAD_ROWS].copy_from_slice(&rows);
            o += GRAD_ROWS;
        }
        while o < O {
            let row = &mut grad.weight[o];
            for t in 0..n {
                let d = dy[o][t];
                for k in 0..I {
                    row[k] += d * xs[t][k];
                }
            }
            o += 1;
        }
        for o in 0..O {
            let mut bias = grad.bias[o];
            for t in 0..n {
                bias += dy[o][t];
            }
            grad.bias[o] = bias;
        }
    }

    /// Gradient with respect to the inputs: `dx[k][t] = Σ_o W[o][k]·dy[o][t]`, in `o` order.
    /// Inputs go [`BLOCK`] at a time so each loaded `dy` row feeds that many accumulators.
    pub fn backward_input(&self, dy: &Tile<O>, dx: &mut Tile<I>) {
        let mut k = 0;
        while k + BLOCK <= I {
            let mut acc = [[0.0f32; TILE]; BLOCK];
            for o in 0..O {
                let d = &dy[o];
                let w = &self.weight[o];
                for b in 0..BLOCK {
                    let wb = w[k + b];
                    for t in 0..TILE {
                        acc[b][t] += wb * d[t];
                    }
                }
            }
            dx[k..k + BLOCK].copy_from_slice(&acc);
            k += BLOCK;
        }
        while k < I {
            let mut acc = [0.0f32; TILE];
            for o in 0..O {
                let w = self.weight[o][k];
                for t in 0..TILE {
                    acc[t] += w * dy[o][t];
                }
            }
            dx[k] = acc;
            k += 1;
        }
    }
}
