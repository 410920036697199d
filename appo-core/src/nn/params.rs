//! The parameter visitor: one Adam and one gradient-norm clip serve every network.

use super::{Dense, Mlp};
use crate::math;

/// Visitor of four matching tensors: parameters, gradient, first and second moment.
pub type Zip4<'f> = dyn FnMut(&mut [f32], &[f32], &mut [f32], &mut [f32]) + 'f;

/// Something made of `f32` parameter tensors, visited as flat slices in one fixed order.
pub trait Parameters: Sized {
    /// The same shape with every value zero (for gradients and optimiser moments).
    fn zeroed_like() -> Self;

    /// Visits every tensor, read-only.
    fn visit(&self, f: &mut dyn FnMut(&[f32]));

    /// Visits every tensor, mutably.
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f32]));

    /// Visits matching tensors of four values of the same shape in lockstep (parameters,
    /// gradient, first and second moment).
    fn zip4(a: &mut Self, b: &Self, c: &mut Self, d: &mut Self, f: &mut Zip4<'_>);

    /// Visits matching tensors of two values of the same shape in lockstep.
    fn zip2(a: &mut Self, b: &Self, f: &mut dyn FnMut(&mut [f32], &[f32]));

    /// Visits matching tensors of two values of the same shape in lockstep, read-only.
    fn zip_ref(a: &Self, b: &Self, f: &mut dyn FnMut(&[f32], &[f32]));

    /// Sets every value to zero.
    fn set_zero(&mut self) {
        self.visit_mut(&mut |s| s.fill(0.0));
    }

    /// Number of scalars.
    fn count(&self) -> usize {
        let mut n = 0;
        self.visit(&mut |s| n += s.len());
        n
    }
}

impl<const I: usize, const O: usize> Parameters for Dense<I, O> {
    fn zeroed_like() -> Self {
        Self::zeroed()
    }

    fn visit(&self, f: &mut dyn FnMut(&[f32])) {
        f(self.weight.as_flattened());
        f(&self.bias);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f32])) {
        f(self.weight.as_flattened_mut());
        f(&mut self.bias);
    }

    fn zip4(a: &mut Self, b: &Self, c: &mut Self, d: &mut Self, f: &mut Zip4<'_>) {
        f(
            a.weight.as_flattened_mut(),
            b.weight.as_flattened(),
            c.weight.as_flattened_mut(),
            d.weight.as_flattened_mut(),
        );
        f(&mut a.bias, &b.bias, &mut c.bias, &mut d.bias);
    }

    fn zip2(a: &mut Self, b: &Self, f: &mut dyn FnMut(&mut [f32], &[f32])) {
        f(a.weight.as_flattened_mut(), b.weight.as_flattened());
        f(&mut a.bias, &b.bias);
    }

    fn zip_ref(a: &Self, b: &Self, f: &mut dyn FnMut(&[f32], &[f32])) {
        f(a.weight.as_flattened(), b.weight.as_flattened());
        f(&a.bias, &b.bias);
    }
}

impl<const I: usize, const H: usize, const O: usize> Parameters for Mlp<I, H, O> {
    fn zeroed_like() -> Self {
        Self::zeroed()
    }

    fn visit(&self, f: &mut dyn FnMut(&[f32])) {
        self.l1.visit(f);
        self.l2.visit(f);
        self.l3.visit(f);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f32])) {
        self.l1.visit_mut(f);
        self.l2.visit_mut(f);
        self.l3.visit_mut(f);
    }

    fn zip4(a: &mut Self, b: &Self, c: &mut Self, d: &mut Self, f: &mut Zip4<'_>) {
        Dense::zip4(&mut a.l1, &b.l1, &mut c.l1, &mut d.l1, f);
        Dense::zip4(&mut a.l2, &b.l2, &mut c.l2, &mut d.l2, f);
        Dense::zip4(&mut a.l3, &b.l3, &mut c.l3, &mut d.l3, f);
    }

    fn zip2(a: &mut Self, b: &Self, f: &mut dyn FnMut(&mut [f32], &[f32])) {
        Dense::zip2(&mut a.l1, &b.l1, f);
        Dense::zip2(&mut a.l2, &b.l2, f);
        Dense::zip2(&mut a.l3, &b.l3, f);
    }

    fn zip_ref(a: &Self, b: &Self, f: &mut dyn FnMut(&[f32], &[f32])) {
        Dense::zip_ref(&a.l1, &b.l1, f);
        Dense::zip_ref(&a.l2, &b.l2, f);
        Dense::zip_ref(&a.l3, &b.l3, f);
    }
}

/// `N` trained scalars (Lagrange multipliers, say) as one parameter tensor, so they take their
/// steps with the same [`super::Adam`] as the networks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scalars<const N: usize>(pub [f32; N]);

impl<const N: usize> Parameters for Scalars<N> {
    fn zeroed_like() -> Self {
        Self([0.0; N])
    }

    fn visit(&self, f: &mut dyn FnMut(&[f32])) {
        f(&self.0);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f32])) {
        f(&mut self.0);
    }

    fn zip4(a: &mut Self, b: &Self, c: &mut Self, d: &mut Self, f: &mut Zip4<'_>) {
        f(&mut a.0, &b.0, &mut c.0, &mut d.0);
    }

    fn zip2(a: &mut Self, b: &Self, f: &mut dyn FnMut(&mut [f32], &[f32])) {
        f(&mut a.0, &b.0);
    }

    fn zip_ref(a: &Self, b: &Self, f: &mut dyn FnMut(&[f32], &[f32])) {
        f(&a.0, &b.0);
    }
}

/// Euclidean norm of all values, `√dot(grad, grad)`: the fixed summation order of
/// [`super::vector::dot`] (16 lanes by index, tensors in visit order, lanes last), which
/// vectorises on the host and is computed the same way, one value at a time, on a device.
pub fn grad_norm<P: Parameters>(grad: &P) -> f32 {
    grad_norm_with(&super::PORTABLE, grad)
}

/// [`grad_norm`] with the partial sums by `kernels` (the same bits).
pub fn grad_norm_with<K: super::Kernels, P: Parameters>(kernels: &K, grad: &P) -> f32 {
    math::sqrt(super::vector::dot_with(kernels, grad, grad))
}

/// Scales `grad` so its norm is at most `max_norm` (PyTorch's `clip_grad_norm_`: factor
/// `max_norm / (norm + 1e-6)` when that is below one). Returns the norm before clipping.
pub fn clip_grad_norm<P: Parameters>(grad: &mut P, max_norm: f32) -> f32 {
    let norm = grad_norm(grad);
    let factor = clip_factor(norm, max_norm);
    if factor < 1.0 {
        grad.visit_mut(&mut |s| s.iter_mut().for_each(|g| *g *= factor));
    }
    norm
}

/// What [`clip_grad_norm`] multiplies a gradient of norm `norm` by: `max_norm / (norm + 1e-6)`
/// when that is below one, else exactly 1 (which leaves every value as it is).
pub fn clip_factor(norm: f32, max_norm: f32) -> f32 {
    let factor = max_norm / (norm + 1e-6);
    if factor < 1.0 { factor } else { 1.0 }
}
