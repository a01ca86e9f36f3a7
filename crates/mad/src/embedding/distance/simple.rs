//! The authors' own quasimetric head, d_simple (Steccanella, Evans, Şimşek & Jonsson 2025,
//! "Learning the Minimum Action Distance", arXiv 2506.09276; `MadDistEncoder.dist` with
//! `dist_type = "Simple"` in `Models/DistModels.py` of `lorenzosteccanella/MinimumActionDistance`):
//!
//! `d̂(x → y) = α max_j relu(x_j − y_j) + (1 − α) mean_j relu(x_j − y_j)`
//!
//! with α = 0.9 in their code (hard-coded; a setting here). Moving from `x` to `y` costs
//! where the target's coordinates are *lower* than the source's; the max and the mean of
//! relu differences each satisfy the triangle inequality, so d̂ is a quasimetric (zero from
//! a code to itself, d̂(x → y) ≠ d̂(y → x) in general). It holds no parameters.
//!
//! Gradients: α to the coordinate holding the max (the first, at ties, when it is
//! positive) and (1 − α)/k to every coordinate with x_j > y_j, positive into `from`,
//! negative into `to`; a coordinate with x_j = y_j gets none (PyTorch's relu′(0) = 0).

use mad_nn::Scalar;

/// Their weight of the max (`alpha = 0.9` in `MadDistEncoder.dist`).
pub const DEFAULT_ALPHA: f64 = 0.9;

/// d̂ from `from` to `to` with max weight `alpha`.
pub fn simple<T: Scalar>(from: &[T], to: &[T], alpha: f64) -> T {
    assert_eq!(from.len(), to.len(), "distance: vectors differ in length");
    let (mut max, mut sum) = (T::zero(), T::zero());
    for (&x, &y) in from.iter().zip(to) {
        let u = (x - y).max(T::zero());
        max = max.max(u);
        sum = sum + u;
    }
    T::of(alpha) * max + T::of(1.0 - alpha) * sum / T::of(from.len() as f64)
}

/// Add `scale · ∂d̂/∂from` to `g_from` and `scale · ∂d̂/∂to` to `g_to`.
pub fn simple_backward<T: Scalar>(
    from: &[T],
    to: &[T],
    alpha: f64,
    scale: T,
    g_from: &mut [T],
    g_to: &mut [T],
) {
    let mean_w = scale * T::of((1.0 - alpha) / from.len() as f64);
    let mut best: Option<(usize, T)> = None;
    for (j, (&x, &y)) in from.iter().zip(to).enumerate() {
        let u = x - y;
        if u > T::zero() {
            g_from[j] = g_from[j] + mean_w;
            g_to[j] = g_to[j] - mean_w;
            if best.is_none_or(|(_, b)| u > b) {
                best = Some((j, u));
            }
        }
    }
    if let Some((j, _)) = best {
        let w = scale * T::of(alpha);
        g_from[j] = g_from[j] + w;
        g_to[j] = g_to[j] - w;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simple_is_the_max_and_mean_of_the_drops() {
        // Drops from `a` to `b`: relu(a − b) = (0, 2, 0, 1): max 2, mean 0.75.
        let a = [0.0f64, 3.0, -1.0, 2.0];
        let b = [1.0f64, 1.0, 0.0, 1.0];
        assert!((simple(&a, &b, 0.9) - (0.9 * 2.0 + 0.1 * 0.75)).abs() < 1e-15);
        // The other way: relu(b − a) = (1, 0, 1, 0): max 1, mean 0.5.
        assert!((simple(&b, &a, 0.9) - (0.9 + 0.1 * 0.5)).abs() < 1e-15);
        assert_eq!(simple(&a, &a, 0.9), 0.0);
        // α = 0 is the mean alone, α = 1 the max alone.
        assert_eq!(simple(&a, &b, 0.0), 0.75);
        assert_eq!(simple(&a, &b, 1.0), 2.0);
    }

    #[test]
    fn simple_obeys_the_triangle_inequality() {
        let pts: Vec<[f64; 5]> = (0..7)
            .map(|i| {
                let t = i as f64;
                [
                    t.sin(),
                    (1.7 * t).cos(),
                    (0.3 * t).sin(),
                    t.cos() * 0.4,
                    (2.9 * t).sin(),
                ]
            })
            .collect();
        for p in &pts {
            for q in &pts {
                for r in &pts {
                    let direct = simple(p, r, 0.9);
                    assert!(direct <= simple(p, q, 0.9) + simple(q, r, 0.9) + 1e-12);
                }
            }
        }
    }
}
