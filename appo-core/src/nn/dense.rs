//! A fully connected layer `y = W x + b`.
//!
//! Every kernel is written once, generic over how a multiply-accumulate rounds ([`MulAdd`]); the
//! tile kernels are `#[inline(always)]` so that a host can compile them inside functions built
//! for wider vector units (appo-host's run-time kernel selection) with the same operations in
//! the same order.

use super::{MulAdd, Separate, TILE, Tile};

/// Outputs (forward), inputs (input gradient) or weight rows (weight gradient) that share one
/// pass over the other dimension in the `*_by` kernels' default blocking: four rows of
/// independent accumulators. A host's copy compiled for a wider vector unit passes more (enough
/// to cover a fused multiply-add's latency on its registers); the blocking never changes the
/// order of any sum, so every block size gives the same bits.
pub const BLOCK: usize = 4;

/// Inputs of one weight-gradient block: one 512-bit vector of `f32`, and the side of the
/// blocks [`transpose`] moves (a tile's samples).
const CHUNK: usize = 16;
const _: () = assert!(CHUNK == TILE);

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
    /// [`Dense::forward_tile_by`] with the default block size, `BLOCK`.
    #[inline(always)]
    pub fn forward_tile<A: MulAdd>(&self, x: &Tile<I>, y: &mut Tile<O>) {
        self.forward_tile_by::<A, BLOCK>(x, y);
    }

    /// [`Dense::forward_tile`], outputs `R` at a time, each loaded input row feeding that many
    /// accumulators (what is left, `BLOCK` and then one at a time).
    #[inline(always)]
    pub fn forward_tile_by<A: MulAdd, const R: usize>(&self, x: &Tile<I>, y: &mut Tile<O>) {
        let mut o = 0;
        while o + R <= O {
            self.forward_rows::<A, R>(x, o, y);
            o += R;
        }
        while R > BLOCK && o + BLOCK <= O {
            self.forward_rows::<A, BLOCK>(x, o, y);
            o += BLOCK;
        }
        while o < O {
            self.forward_rows::<A, 1>(x, o, y);
            o += 1;
        }
    }

    /// Outputs `o..o + R` of [`Dense::forward_tile_by`].
    #[inline(always)]
    fn forward_rows<A: MulAdd, const R: usize>(&self, x: &Tile<I>, o: usize, y: &mut Tile<O>) {
        let mut acc = [[0.0f32; TILE]; R];
        for b in 0..R {
            acc[b] = [self.bias[o + b]; TILE];
        }
        for k in 0..I {
            let xk = &x[k];
            let w: [f32; R] = core::array::from_fn(|b| self.weight[o + b][k]);
            // Rows innermost: the samples are what vectorises (across rows would need gathers).
            for t in 0..TILE {
                for b in 0..R {
                    acc[b][t] = A::mul_add(w[b], xk[t], acc[b][t]);
                }
            }
        }
        y[o..o + R].copy_from_slice(&acc);
    }

    /// Accumulates parameter gradients of the first `n` samples of a tile:
    /// `gW[o][k] += Σ_t dy[o][t]·x[k][t]`, `gb[o] += Σ_t dy[o][t]`, samples in order.
    /// [`Dense::backward_params_by`] with the default block size, `BLOCK`.
    #[inline(always)]
    pub fn backward_params<A: MulAdd>(x: &Tile<I>, dy: &Tile<O>, n: usize, grad: &mut Self) {
        Self::backward_params_by::<A, BLOCK>(x, dy, n, grad);
    }

    /// [`Dense::backward_params`] in blocks of `R` weight rows × `CHUNK` inputs, each block's
    /// accumulators kept in registers over the samples. With `I` not a multiple of `CHUNK`
    /// the last block of a row overlaps the one before and stores only its new inputs.
    #[inline(always)]
    pub fn backward_params_by<A: MulAdd, const R: usize>(
        x: &Tile<I>,
        dy: &Tile<O>,
        n: usize,
        grad: &mut Self,
    ) {
        // Sample-major copy of the inputs, so a block's loads run across inputs of one sample.
        let mut xs = [[0.0f32; I]; TILE];
        transpose(x, &mut xs);
        Self::backward_params_sample_major_by::<A, R, CHUNK>(&xs, dy, n, grad);
    }

    /// [`Dense::backward_params_by`] from the inputs made sample-major (`xs[t][k] = x[k][t]`,
    /// [`transpose`]'s result, which a host may compute with its own shuffles), in blocks of `R`
    /// rows × `W` inputs (`W` a multiple of 16; layers narrower than `W` take blocks of 16).
    #[inline(always)]
    pub fn backward_params_sample_major_by<A: MulAdd, const R: usize, const W: usize>(
        xs: &[[f32; I]; TILE],
        dy: &Tile<O>,
        n: usize,
        grad: &mut Self,
    ) {
        let n = n.min(TILE);
        let mut o = 0;
        while o + R <= O {
            Self::grad_rows::<A, R, W>(xs, dy, n, o, grad);
            o += R;
        }
        while o < O {
            Self::grad_rows::<A, 1, W>(xs, dy, n, o, grad);
            o += 1;
        }
    }

    /// Weight-gradient rows `o..o + R` and their biases, of [`Dense::backward_params_by`].
    #[inline(always)]
    fn grad_rows<A: MulAdd, const R: usize, const W: usize>(
        xs: &[[f32; I]; TILE],
        dy: &Tile<O>,
        n: usize,
        o: usize,
        grad: &mut Self,
    ) {
        if I >= W {
            Self::weight_rows::<A, R, W>(xs, dy, n, o, grad);
        } else if I >= CHUNK {
            Self::weight_rows::<A, R, CHUNK>(xs, dy, n, o, grad);
        } else {
            for k in 0..I {
                Self::grad_block::<A, R, 1>(xs, dy, n, o, k, 0, grad);
            }
        }
        for b in 0..R {
            let mut bias = grad.bias[o + b];
            for &d in &dy[o + b][..n] {
                bias += d;
            }
            grad.bias[o + b] = bias;
        }
    }

    /// The weights of rows `o..o + R` in blocks of `W ≤ I` inputs, the last one overlapping the
    /// one before when `W` does not divide `I` (it stores only its new inputs).
    #[inline(always)]
    fn weight_rows<A: MulAdd, const R: usize, const W: usize>(
        xs: &[[f32; I]; TILE],
        dy: &Tile<O>,
        n: usize,
        o: usize,
        grad: &mut Self,
    ) {
        let mut k = 0;
        while k + W <= I {
            Self::grad_block::<A, R, W>(xs, dy, n, o, k, 0, grad);
            k += W;
        }
        if k < I {
            Self::grad_block::<A, R, W>(xs, dy, n, o, I - W, k - (I - W), grad);
        }
    }

    /// Weight gradients of rows `o..o + R`, inputs `k..k + W`, storing inputs from `k + keep`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn grad_block<A: MulAdd, const R: usize, const W: usize>(
        xs: &[[f32; I]; TILE],
        dy: &Tile<O>,
        n: usize,
        o: usize,
        k: usize,
        keep: usize,
        grad: &mut Self,
    ) {
        let mut acc = [[0.0f32; W]; R];
        for b in 0..R {
            acc[b].copy_from_slice(&grad.weight[o + b][k..k + W]);
        }
        for (t, xt) in xs.iter().enumerate().take(n) {
            let xt = &xt[k..k + W];
            let d: [f32; R] = core::array::from_fn(|b| dy[o + b][t]);
            // Rows innermost: the inputs are what vectorises (across rows would need gathers).
            for j in 0..W {
                for b in 0..R {
                    acc[b][j] = A::mul_add(d[b], xt[j], acc[b][j]);
                }
            }
        }
        for b in 0..R {
            grad.weight[o + b][k + keep..k + W].copy_from_slice(&acc[b][keep..]);
        }
    }

    /// Gradient with respect to the inputs: `dx[k][t] = Σ_o W[o][k]·dy[o][t]`, in `o` order.
    /// [`Dense::backward_input_by`] with the default block size, `BLOCK`.
    #[inline(always)]
    pub fn backward_input<A: MulAdd>(&self, dy: &Tile<O>, dx: &mut Tile<I>) {
        self.backward_input_by::<A, BLOCK>(dy, dx);
    }

    /// [`Dense::backward_input`], inputs `R` at a time so each loaded `dy` row feeds that many
    /// accumulators (what is left, `BLOCK` and then one at a time).
    #[inline(always)]
    pub fn backward_input_by<A: MulAdd, const R: usize>(&self, dy: &Tile<O>, dx: &mut Tile<I>) {
        let mut k = 0;
        while k + R <= I {
            self.input_rows::<A, R>(dy, k, dx);
            k += R;
        }
        while R > BLOCK && k + BLOCK <= I {
            self.input_rows::<A, BLOCK>(dy, k, dx);
            k += BLOCK;
        }
        while k < I {
            self.input_rows::<A, 1>(dy, k, dx);
            k += 1;
        }
    }

    /// Inputs `k..k + R` of [`Dense::backward_input_by`].
    #[inline(always)]
    fn input_rows<A: MulAdd, const R: usize>(&self, dy: &Tile<O>, k: usize, dx: &mut Tile<I>) {
        let mut acc = [[0.0f32; TILE]; R];
        for o in 0..O {
            let d = &dy[o];
            let w: [f32; R] = core::array::from_fn(|b| self.weight[o][k + b]);
            // Rows innermost, as in `forward_rows`.
            for t in 0..TILE {
                for b in 0..R {
                    acc[b][t] = A::mul_add(w[b], d[t], acc[b][t]);
                }
            }
        }
        dx[k..k + R].copy_from_slice(&acc);
    }
}

/// `xs[t][k] = x[k][t]`: a feature-major tile made sample-major, in blocks of 16 × 16 (a last
/// block that would run past `F` overlaps the one before; fewer than 16 features go one by one).
#[inline(always)]
pub fn transpose<const F: usize>(x: &Tile<F>, xs: &mut [[f32; F]; TILE]) {
    if F < CHUNK {
        for k in 0..F {
            for t in 0..TILE {
                xs[t][k] = x[k][t];
            }
        }
        return;
    }
    let mut k = 0;
    while k < F {
        let k0 = k.min(F - CHUNK);
        let mut block = [[0.0f32; TILE]; CHUNK];
        block.copy_from_slice(&x[k0..k0 + CHUNK]);
        transpose_block(&mut block);
        for t in 0..TILE {
            xs[t][k0..k0 + CHUNK].copy_from_slice(&block[t]);
        }
        k = k0 + CHUNK;
    }
}

/// `x[k][t] = xs[t][k]`: a tile's samples, given row by row, made a feature-major tile
/// ([`transpose`] undone, in the same blocks).
#[inline(always)]
pub fn tile_from_samples<const F: usize>(xs: &[&[f32; F]; TILE], x: &mut Tile<F>) {
    if F < CHUNK {
        for k in 0..F {
            for t in 0..TILE {
                x[k][t] = xs[t][k];
            }
        }
        return;
    }
    let mut k = 0;
    while k < F {
        let k0 = k.min(F - CHUNK);
        let mut block = [[0.0f32; CHUNK]; TILE];
        for (row, xt) in block.iter_mut().zip(xs) {
            row.copy_from_slice(&xt[k0..k0 + CHUNK]);
        }
        transpose_block(&mut block);
        x[k0..k0 + CHUNK].copy_from_slice(&block);
        k = k0 + CHUNK;
    }
}

/// Transposes a 16 × 16 block in place: at each scale `s` (8, 4, 2, 1) every `s × s`
/// off-diagonal sub-block trades places with its mirror, which leaves the transpose. Each step
/// is a fixed shuffle of two rows, which a vector unit does in registers.
#[inline(always)]
fn transpose_block(b: &mut [[f32; TILE]; CHUNK]) {
    for s in [8, 4, 2, 1] {
        for i in 0..CHUNK {
            if i & s == 0 {
                let (lo, hi) = (b[i], b[i + s]);
                for j in 0..TILE {
                    if j & s != 0 {
                        b[i][j] = hi[j - s];
                        b[i + s][j - s] = lo[j];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both transpositions against their element-wise definition, for fewer than 16 features
    /// (one by one), exactly 16 (one block) and 20 (a last block overlapping the first).
    #[test]
    fn transpositions_move_every_value_to_its_place() {
        fn check<const F: usize>() {
            let mut x = [[0.0f32; TILE]; F];
            for (k, row) in x.iter_mut().enumerate() {
                for (t, v) in row.iter_mut().enumerate() {
                    *v = (k * TILE + t) as f32;
                }
            }
            let mut xs = [[-1.0f32; F]; TILE];
            transpose(&x, &mut xs);
            for t in 0..TILE {
                for k in 0..F {
                    assert_eq!(xs[t][k], x[k][t], "transpose, F = {F}, t = {t}, k = {k}");
                }
            }
            let rows: [&[f32; F]; TILE] = core::array::from_fn(|t| &xs[t]);
            let mut back = [[-1.0f32; TILE]; F];
            tile_from_samples(&rows, &mut back);
            assert_eq!(back, x, "tile_from_samples, F = {F}");
        }
        check::<5>();
        check::<16>();
        check::<20>();
    }

    /// Every block size gives the bits of the plain loops in the documented order, for both
    /// roundings: widths that are not multiples of the block width (overlapping weight-gradient
    /// blocks), row counts that leave remainders, and a partial tile.
    #[test]
    fn every_block_size_gives_the_plain_loops_bits() {
        fn check<A: MulAdd, const I: usize>() {
            const O: usize = 11;
            let n = 13;
            let value = |i: usize| ((i * 7919) % 1000) as f32 / 250.0 - 2.0;
            let mut layer = Dense::<I, O>::zeroed();
            let mut start = Dense::<I, O>::zeroed();
            for o in 0..O {
                layer.bias[o] = value(o);
                start.bias[o] = value(o + 50);
                for k in 0..I {
                    layer.weight[o][k] = value(o * I + k + 100);
                    start.weight[o][k] = value(o * I + k + 900);
                }
            }
            let mut x = [[0.0f32; TILE]; I];
            for (k, row) in x.iter_mut().enumerate() {
                for (t, v) in row.iter_mut().enumerate() {
                    *v = value(k * TILE + t + 2000);
                }
            }
            let mut dy = [[0.0f32; TILE]; O];
            for (o, row) in dy.iter_mut().enumerate() {
                for (t, v) in row.iter_mut().enumerate().take(n) {
                    *v = value(o * TILE + t + 3000);
                }
            }
            // The plain loops.
            let mut y_want = [[0.0f32; TILE]; O];
            let mut g_want = start.clone();
            let mut dx_want = [[0.0f32; TILE]; I];
            for t in 0..TILE {
                for o in 0..O {
                    let mut acc = layer.bias[o];
                    for k in 0..I {
                        acc = A::mul_add(layer.weight[o][k], x[k][t], acc);
                    }
                    y_want[o][t] = acc;
                }
                for k in 0..I {
                    let mut acc = 0.0;
                    for o in 0..O {
                        acc = A::mul_add(layer.weight[o][k], dy[o][t], acc);
                    }
                    dx_want[k][t] = acc;
                }
            }
            for o in 0..O {
                for k in 0..I {
                    for t in 0..n {
                        g_want.weight[o][k] = A::mul_add(dy[o][t], x[k][t], g_want.weight[o][k]);
                    }
                }
                for t in 0..n {
                    g_want.bias[o] += dy[o][t];
                }
            }
            fn blocked<A: MulAdd, const I: usize, const R: usize, const W: usize>(
                layer: &Dense<I, O>,
                start: &Dense<I, O>,
                x: &Tile<I>,
                dy: &Tile<O>,
                n: usize,
            ) -> (Tile<O>, Dense<I, O>, Tile<I>) {
                let mut y = [[0.0f32; TILE]; O];
                layer.forward_tile_by::<A, R>(x, &mut y);
                let mut g = start.clone();
                let mut xs = [[0.0f32; I]; TILE];
                transpose(x, &mut xs);
                Dense::backward_params_sample_major_by::<A, R, W>(&xs, dy, n, &mut g);
                let mut dx = [[0.0f32; TILE]; I];
                layer.backward_input_by::<A, R>(dy, &mut dx);
                (y, g, dx)
            }
            let bits = |(y, g, dx): (Tile<O>, Dense<I, O>, Tile<I>)| {
                let mut out: alloc::vec::Vec<u32> =
                    y.as_flattened().iter().map(|v| v.to_bits()).collect();
                out.extend(g.weight.as_flattened().iter().map(|v| v.to_bits()));
                out.extend(g.bias.iter().map(|v| v.to_bits()));
                out.extend(dx.as_flattened().iter().map(|v| v.to_bits()));
                out
            };
            let want = bits((y_want, g_want, dx_want));
            let got = [
                bits(blocked::<A, I, 1, 16>(&layer, &start, &x, &dy, n)),
                bits(blocked::<A, I, 3, 16>(&layer, &start, &x, &dy, n)),
                bits(blocked::<A, I, 4, 16>(&layer, &start, &x, &dy, n)),
                bits(blocked::<A, I, 8, 16>(&layer, &start, &x, &dy, n)),
                bits(blocked::<A, I, 8, 32>(&layer, &start, &x, &dy, n)),
                bits(blocked::<A, I, 12, 32>(&layer, &start, &x, &dy, n)),
            ];
            for (case, got) in got.iter().enumerate() {
                assert_eq!(got, &want, "I = {I}, blocking {case}");
            }
        }
        // 20 inputs: blocks of 16 overlap (blocks of 32 fall back to 16); 40: blocks of 32 and
        // of 16 overlap.
        check::<Separate, 20>();
        check::<Separate, 40>();
        check::<crate::nn::Fused, 20>();
        check::<crate::nn::Fused, 40>();
    }
}
