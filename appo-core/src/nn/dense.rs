//! A fully connected layer `y = W x + b`.
//!
//! Every kernel is written once, generic over how a multiply-accumulate rounds ([`MulAdd`]); the
//! tile kernels are `#[inline(always)]` so that a host can compile them inside functions built
//! for wider vector units (appo-host's run-time kernel selection) with the same operations in
//! the same order.

use super::{MulAdd, Separate, TILE, Tile};

/// Outputs (forward) or inputs (backward) that share one pass over the other dimension: eight
/// independent accumulators per loaded row, enough to cover a fused multiply-add's latency
/// (4 cycles) on two vector units.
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

    /// One sample with [`Separate`] rounding (the deployed policy's): see [`Dense::forward_with`].
    pub fn forward(&self, x: &[f32; I], y: &mut [f32; O]) {
        self.forward_with::<Separate>(x, y);
    }

    /// One sample: `y[o] = b[o] + Σ_k W[o][k]·x[k]`, summed in `k` order. Four outputs share
    /// each load of `x[k]` (four independent sums, each still in `k` order).
    #[inline]
    pub fn forward_with<A: MulAdd>(&self, x: &[f32; I], y: &mut [f32; O]) {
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
                a0 = A::mul_add(r0[k], xk, a0);
                a1 = A::mul_add(r1[k], xk, a1);
                a2 = A::mul_add(r2[k], xk, a2);
                a3 = A::mul_add(r3[k], xk, a3);
            }
            (y[o], y[o + 1], y[o + 2], y[o + 3]) = (a0, a1, a2, a3);
            o += 4;
        }
        while o < O {
            let row = &self.weight[o];
            let mut acc = self.bias[o];
            for k in 0..I {
                acc = A::mul_add(row[k], x[k], acc);
            }
            y[o] = acc;
            o += 1;
        }
    }

    /// A tile of samples; each sample gets exactly the operations of [`Dense::forward_with`].
    /// Outputs go [`BLOCK`] at a time, each loaded input row feeding that many accumulators.
    #[inline(always)]
    pub fn forward_tile<A: MulAdd>(&self, x: &Tile<I>, y: &mut Tile<O>) {
        let mut o = 0;
        while o + BLOCK <= O {
            self.forward_rows::<A, BLOCK>(x, o, y);
            o += BLOCK;
        }
        while o < O {
            self.forward_rows::<A, 1>(x, o, y);
            o += 1;
        }
    }

    /// Outputs `o..o + R` of [`Dense::forward_tile`].
    #[inline(always)]
    fn forward_rows<A: MulAdd, const R: usize>(&self, x: &Tile<I>, o: usize, y: &mut Tile<O>) {
        let mut acc = [[0.0f32; TILE]; R];
        for b in 0..R {
            acc[b] = [self.bias[o + b]; TILE];
        }
        for k in 0..I {
            let xk = &x[k];
            for b in 0..R {
                let w = self.weight[o + b][k];
                for t in 0..TILE {
                    acc[b][t] = A::mul_add(w, xk[t], acc[b][t]);
                }
            }
        }
        y[o..o + R].copy_from_slice(&acc);
    }

    /// Accumulates parameter gradients of the first `n` samples of a tile:
    /// `gW[o][k] += Σ_t dy[o][t]·x[k][t]`, `gb[o] += Σ_t dy[o][t]`, samples in order.
    #[inline(always)]
    pub fn backward_params<A: MulAdd>(x: &Tile<I>, dy: &Tile<O>, n: usize, grad: &mut Self) {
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
            Self::grad_rows::<A, GRAD_ROWS>(&xs, dy, n, o, grad);
            o += GRAD_ROWS;
        }
        while o < O {
            Self::grad_rows::<A, 1>(&xs, dy, n, o, grad);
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

    /// Weight-gradient rows `o..o + R` of [`Dense::backward_params`].
    #[inline(always)]
    fn grad_rows<A: MulAdd, const R: usize>(
        xs: &[[f32; I]; TILE],
        dy: &Tile<O>,
        n: usize,
        o: usize,
        grad: &mut Self,
    ) {
        let mut rows = [[0.0f32; I]; R];
        rows.copy_from_slice(&grad.weight[o..o + R]);
        for (t, xt) in xs.iter().enumerate().take(n) {
            for b in 0..R {
                let d = dy[o + b][t];
                for k in 0..I {
                    rows[b][k] = A::mul_add(d, xt[k], rows[b][k]);
                }
            }
        }
        grad.weight[o..o + R].copy_from_slice(&rows);
    }

    /// Gradient with respect to the inputs: `dx[k][t] = Σ_o W[o][k]·dy[o][t]`, in `o` order.
    /// Inputs go [`BLOCK`] at a time so each loaded `dy` row feeds that many accumulators.
    #[inline(always)]
    pub fn backward_input<A: MulAdd>(&self, dy: &Tile<O>, dx: &mut Tile<I>) {
        let mut k = 0;
        while k + BLOCK <= I {
            self.input_rows::<A, BLOCK>(dy, k, dx);
            k += BLOCK;
        }
        while k < I {
            self.input_rows::<A, 1>(dy, k, dx);
            k += 1;
        }
    }

    /// Inputs `k..k + R` of [`Dense::backward_input`].
    #[inline(always)]
    fn input_rows<A: MulAdd, const R: usize>(&self, dy: &Tile<O>, k: usize, dx: &mut Tile<I>) {
        let mut acc = [[0.0f32; TILE]; R];
        for o in 0..O {
            let d = &dy[o];
            let w = &self.weight[o];
            for b in 0..R {
                let wb = w[k + b];
                for t in 0..TILE {
                    acc[b][t] = A::mul_add(wb, d[t], acc[b][t]);
                }
            }
        }
        dx[k..k + R].copy_from_slice(&acc);
    }
}
