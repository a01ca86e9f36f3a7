//! Norm heads: d̂(s, g) = ‖φ(s) − φ(g)‖_p, symmetric by construction.
//!
//! Gradients follow PyTorch's conventions at the kinks: the derivative of |x| at 0 is 0
//! (`torch.sign`), and that of the L2/Lp norm at a zero difference is 0.

use mad_nn::loss::sign;
use mad_nn::Scalar;

/// ‖a − b‖₁.
pub fn l1<T: Scalar>(a: &[T], b: &[T]) -> T {
    lane_sum(a, b, |d| d)
}

/// ‖a − b‖₂.
pub fn l2<T: Scalar>(a: &[T], b: &[T]) -> T {
    lane_sum(a, b, |d| d * d).sqrt()
}

/// ‖a − b‖_p.
pub fn lp<T: Scalar>(a: &[T], b: &[T], p: f64) -> T {
    assert_eq!(a.len(), b.len(), "distance: vectors differ in length");
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x - y).abs().powf(T::of(p)))
        .sum::<T>()
        .powf(T::of(1.0 / p))
}

/// Add `scale · ∂‖a − b‖₁/∂a` to `ga` and its negative to `gb`.
pub fn l1_backward<T: Scalar>(a: &[T], b: &[T], scale: T, ga: &mut [T], gb: &mut [T]) {
    each(a, b, ga, gb, |diff| scale * sign(diff));
}

/// Add `scale · ∂‖a − b‖₂/∂a` to `ga` and its negative to `gb` (`dist` = ‖a − b‖₂).
pub fn l2_backward<T: Scalar>(a: &[T], b: &[T], dist: T, scale: T, ga: &mut [T], gb: &mut [T]) {
    each(a, b, ga, gb, |diff| {
        if dist > T::zero() {
            scale * (diff / dist)
        } else {
            T::zero()
        }
    });
}

/// Add `scale · ∂‖a − b‖_p/∂a` to `ga` and its negative to `gb` (`dist` = ‖a − b‖_p).
pub fn lp_backward<T: Scalar>(
    a: &[T],
    b: &[T],
    dist: T,
    p: f64,
    scale: T,
    ga: &mut [T],
    gb: &mut [T],
) {
    each(a, b, ga, gb, |diff| {
        if dist > T::zero() {
            scale * (sign(diff) * (diff.abs() / dist).powf(T::of(p - 1.0)))
        } else {
            T::zero()
        }
    });
}

/// `ga += g(a − b)`, `gb −= g(a − b)`, elementwise.
fn each<T: Scalar>(a: &[T], b: &[T], ga: &mut [T], gb: &mut [T], g: impl Fn(T) -> T) {
    for (((&x, &y), ga), gb) in a.iter().zip(b).zip(ga.iter_mut()).zip(gb.iter_mut()) {
        let v = g(x - y);
        *ga = *ga + v;
        *gb = *gb - v;
    }
}

/// `Σ f(|a_i − b_i|)` accumulated in 8 independent lanes, which the compiler can keep in
/// one vector register (a single running sum cannot be vectorized without reordering).
fn lane_sum<T: Scalar>(a: &[T], b: &[T], f: impl Fn(T) -> T) -> T {
    assert_eq!(a.len(), b.len(), "distance: vectors differ in length");
    let mut acc = [T::zero(); 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] = acc[l] + f((x[l] - y[l]).abs());
        }
    }
    let mut total =
        ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (&x, &y) in ra.iter().zip(rb) {
        total = total + f((x - y).abs());
    }
    total
}
