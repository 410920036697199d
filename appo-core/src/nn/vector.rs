//! Vector-space operations on parameter sets, through the parameter visitor.
//!
//! The trust-region methods treat a whole network (a [`Parameters`] value: the policy's weights,
//! a gradient, a search direction) as one vector. These are the operations conjugate gradient and
//! the step arithmetic need. Element-wise operations have no order to fix; the one reduction,
//! [`dot`], sums in one fixed order that vectorises on the host and is computed the same way,
//! one value at a time, on a device. The Euclidean norm is [`super::grad_norm`], `√dot(x, x)`.

use super::{Kernels, PORTABLE, Parameters};

/// Lanes of the fixed-order sum in [`dot`].
pub const LANES: usize = 16;

/// `Σ_i a_i·b_i`. The products of each tensor go into 16 partial sums by index modulo 16 (in
/// index order), the partial sums of all tensors are added lane by lane in visit order, and the
/// 16 lanes last, in lane order.
pub fn dot<P: Parameters>(a: &P, b: &P) -> f32 {
    dot_with(&PORTABLE, a, b)
}

/// [`dot`] with each tensor's partial sums by `kernels` ([`Kernels::dot_lanes`]; the same bits
/// on every implementation).
pub fn dot_with<K: Kernels, P: Parameters>(kernels: &K, a: &P, b: &P) -> f32 {
    let mut lanes = [0.0f32; LANES];
    P::zip_ref(a, b, &mut |x, y| kernels.dot_lanes(&mut lanes, x, y));
    let mut sum = 0.0f32;
    for lane in lanes {
        sum += lane;
    }
    sum
}

/// `lanes[i mod 16] += x_i·y_i` for `i` in order (product rounded, then the sum): one tensor of
/// [`dot`].
#[inline(always)]
pub fn dot_lanes(lanes: &mut [f32; LANES], x: &[f32], y: &[f32]) {
    // A local copy, so the sums stay in registers (through `lanes` LLVM stored them every step).
    let mut acc = *lanes;
    let mut xs = x.chunks_exact(LANES);
    let mut ys = y.chunks_exact(LANES);
    for (xc, yc) in (&mut xs).zip(&mut ys) {
        for ((lane, &xi), &yi) in acc.iter_mut().zip(xc).zip(yc) {
            *lane += xi * yi;
        }
    }
    for ((lane, &xi), &yi) in acc.iter_mut().zip(xs.remainder()).zip(ys.remainder()) {
        *lane += xi * yi;
    }
    *lanes = acc;
}

/// `y ← y + alpha·x`.
pub fn axpy<P: Parameters>(y: &mut P, alpha: f32, x: &P) {
    axpy_with(&PORTABLE, y, alpha, x);
}

/// [`axpy`], tensor by tensor by `kernels` ([`Kernels::axpy`]; element-wise, the same bits on
/// every implementation).
pub fn axpy_with<K: Kernels, P: Parameters>(kernels: &K, y: &mut P, alpha: f32, x: &P) {
    P::zip2(y, x, &mut |ys, xs| kernels.axpy(ys, alpha, xs));
}

/// `y_i ← y_i + alpha·x_i` on matching tensors (product rounded, then the sum).
#[inline(always)]
pub fn axpy_slice(y: &mut [f32], alpha: f32, x: &[f32]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `x ← alpha·x`.
pub fn scale<P: Parameters>(x: &mut P, alpha: f32) {
    x.visit_mut(&mut |s| s.iter_mut().for_each(|v| *v *= alpha));
}

/// `dst ← src`, value by value (no temporary: the networks can be large for a stack).
pub fn copy<P: Parameters>(dst: &mut P, src: &P) {
    P::zip2(dst, src, &mut |d, s| d.copy_from_slice(s));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Init, Mlp, grad_norm};
    use crate::rng::Rng;

    type Net = Mlp<5, 7, 3>;

    fn random(seed: u64) -> Net {
        Net::init(Init::KaimingUniform, 1.0, &mut Rng::new(seed))
    }

    fn flat(x: &Net) -> [f32; Net::PARAMS] {
        let mut out = [0.0; Net::PARAMS];
        let mut pos = 0;
        x.visit(&mut |s| {
            out[pos..pos + s.len()].copy_from_slice(s);
            pos += s.len();
        });
        out
    }

    #[test]
    fn dot_and_norm_match_f64_sums() {
        let (a, b) = (random(1), random(2));
        let (fa, fb) = (flat(&a), flat(&b));
        let want: f64 = fa.iter().zip(&fb).map(|(&x, &y)| x as f64 * y as f64).sum();
        assert!((dot(&a, &b) as f64 - want).abs() < 1e-5 * (1.0 + want.abs()));
        let sq: f64 = fa.iter().map(|&x| x as f64 * x as f64).sum();
        assert!((grad_norm(&a) as f64 - sq.sqrt()).abs() < 1e-5 * sq.sqrt());
        // The norm is the dot product's fixed order, to the bit.
        assert_eq!(
            grad_norm(&a).to_bits(),
            crate::math::sqrt(dot(&a, &a)).to_bits()
        );
    }

    #[test]
    fn axpy_scale_copy_act_on_every_value() {
        let (a, b) = (random(3), random(4));
        let mut y = a.clone();
        axpy(&mut y, -0.5, &b);
        scale(&mut y, 2.0);
        let (fa, fb, fy) = (flat(&a), flat(&b), flat(&y));
        for i in 0..Net::PARAMS {
            assert_eq!(fy[i], (fa[i] + -0.5 * fb[i]) * 2.0, "value {i}");
        }
        let mut z = Net::zeroed();
        copy(&mut z, &b);
        assert_eq!(z, b);
    }
}
