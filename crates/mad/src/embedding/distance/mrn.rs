//! The Metric Residual Network head (Liu, Feng, Stone & Liu, 2022, "Metric Residual
//! Networks for Sample Efficient Goal-Conditioned Reinforcement Learning", eq. 5): a
//! symmetric metric plus an asymmetric residual,
//!
//! `d̂(s, g) = ‖u(s) − u(g)‖₂ + max_j relu(v(s)_j − v(g)_j)`,
//!
//! a quasimetric (each term satisfies the triangle inequality; the second is not
//! symmetric). The code φ(s) is split into `u` (its first `dim − asymmetric_dim`
//! coordinates) and `v` (its last `asymmetric_dim`).
//!
//! Departure (also in `docs/deviations.md`): MRN (and `torchqmet.MRN`) maps the code
//! through two projection MLPs of its own (hidden 176, outputs of 16) before the two terms;
//! distance heads here hold no parameters, so φ's last layer is the projection and the
//! split sizes are settings (default: 16 asymmetric coordinates, MRN's projection width).
//! At ties of the max, the first coordinate takes the gradient; at a zero symmetric
//! difference the L2 gradient is 0 (PyTorch's convention).

use mad_nn::Scalar;

/// The published default width of the asymmetric part (`torchqmet.MRN(proj_output_dim=16)`).
pub const DEFAULT_ASYMMETRIC: usize = 16;

fn split<T>(v: &[T], asym: usize) -> (&[T], &[T]) {
    v.split_at(v.len() - asym)
}

/// ‖a − b‖₂, MRN's symmetric part.
fn euclidean<T: Scalar>(a: &[T], b: &[T]) -> T {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x - y) * (x - y))
        .sum::<T>()
        .sqrt()
}

/// d̂ from `from` to `to`; the last `asym` coordinates are the asymmetric part.
pub fn mrn<T: Scalar>(from: &[T], to: &[T], asym: usize) -> T {
    assert_eq!(from.len(), to.len(), "distance: vectors differ in length");
    let (us, vs) = split(from, asym);
    let (ug, vg) = split(to, asym);
    let sym = euclidean(us, ug);
    let asym = vs
        .iter()
        .zip(vg)
        .map(|(&a, &b)| (a - b).max(T::zero()))
        .fold(T::zero(), T::max);
    sym + asym
}

/// Add `scale · ∂d̂/∂from` to `g_from` and `scale · ∂d̂/∂to` to `g_to`.
pub fn mrn_backward<T: Scalar>(
    from: &[T],
    to: &[T],
    asym: usize,
    scale: T,
    g_from: &mut [T],
    g_to: &mut [T],
) {
    let n_sym = from.len() - asym;
    let (us, vs) = split(from, asym);
    let (ug, vg) = split(to, asym);
    let sym = euclidean(us, ug);
    if sym > T::zero() {
        for j in 0..n_sym {
            let g = scale * (us[j] - ug[j]) / sym;
            g_from[j] = g_from[j] + g;
            g_to[j] = g_to[j] - g;
        }
    }
    let mut best: Option<(usize, T)> = None;
    for j in 0..asym {
        let d = vs[j] - vg[j];
        if d > T::zero() && best.is_none_or(|(_, b)| d > b) {
            best = Some((j, d));
        }
    }
    if let Some((j, _)) = best {
        g_from[n_sym + j] = g_from[n_sym + j] + scale;
        g_to[n_sym + j] = g_to[n_sym + j] - scale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mrn_adds_an_asymmetric_residual_to_a_metric() {
        let a = [0.0f64, 0.0, 2.0, 0.0];
        let b = [3.0f64, 4.0, 0.0, 1.0];
        assert_eq!(mrn(&a, &b, 2), 5.0 + 2.0);
        assert_eq!(mrn(&b, &a, 2), 5.0 + 1.0);
        assert_eq!(mrn(&a, &a, 2), 0.0);
    }
}
