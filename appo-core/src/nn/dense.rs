//! A fully connected layer `y = W x + b`.

use super::{TILE, Tile};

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

    /// One sample: `y[o] = b[o] + Σ_k W[o][k]·x[k]`, summed in `k` order.
    pub fn forward(&self, x: &[f32; I], y: &mut [f32; O]) {
        for o in 0..O {
            let row = &self.weight[o];
            let mut acc = self.bias[o];
            for k in 0..I {
                acc += row[k] * x[k];
            }
            y[o] = acc;
        }
    }

    /// A tile of samples; each sample gets exactly the operations of [`Dense::forward`].
    pub fn forward_tile(&self, x: &Tile<I>, y: &mut Tile<O>) {
        for o in 0..O {
            let row = &self.weight[o];
            let mut acc = [self.bias[o]; TILE];
            for k in 0..I {
                let w = row[k];
                let xk = &x[k];
                for t in 0..TILE {
                    acc[t] += w * xk[t];
                }
            }
            y[o] = acc;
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
        for o in 0..O {
            let row = &mut grad.weight[o];
            let mut bias = grad.bias[o];
            for t in 0..n {
                let d = dy[o][t];
                let xt = &xs[t];
                for k in 0..I {
                    row[k] += d * xt[k];
                }
                bias += d;
            }
            grad.bias[o] = bias;
        }
    }

    /// Gradient with respect to the inputs: `dx[k][t] = Σ_o W[o][k]·dy[o][t]`, in `o` order.
    pub fn backward_input(&self, dy: &Tile<O>, dx: &mut Tile<I>) {
        *dx = [[0.0; TILE]; I];
        for o in 0..O {
            let row = &self.weight[o];
            let d = &dy[o];
            for k in 0..I {
                let w = row[k];
                let dxk = &mut dx[k];
                for t in 0..TILE {
                    dxk[t] += w * d[t];
                }
            }
        }
    }
}
