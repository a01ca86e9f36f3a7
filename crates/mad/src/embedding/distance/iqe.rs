//! The Interval Quasimetric Embedding (Wang & Isola, ICLR 2022 workshop / NeurIPS 2022
//! "Improved Representation of Asymmetrical Distances with Interval Quasimetric
//! Embeddings", Sec. 4): a quasimetric d̂(s, g) ≠ d̂(g, s) in general.
//!
//! The code is cut into `k` components of `c` coordinates. Component `i` of `from = x` and
//! `to = y` spans the intervals `[x_ij, max(x_ij, y_ij)]`, `j = 1..c`; its distance is the
//! length of their union, `d_i = |∪_j [x_ij, max(x_ij, y_ij)]|` — zero when `y ≤ x`
//! coordinate-wise, so moving "down" is free and moving "up" costs. The components are
//! combined by IQE's max-mean reduction `d̂ = α max_i d_i + (1 − α) mean_i d_i`.
//!
//! Departures (also in `docs/deviations.md`): the reference (`torchqmet.IQE` with
//! `reduction="maxmean"`) learns α = sigmoid(ρ) with ρ initialised to −1, so α starts at
//! sigmoid(−1) ≈ 0.269 and moves; here α is a fixed setting (default 0.5, our choice, not
//! the reference's start), since distance heads hold no parameters. Gradients: the union's length moves with each merged
//! segment's lowest start (−1) and highest end (+1); at ties (measure zero) the earlier
//! coordinate takes the gradient, as a sort that keeps order would.

use mad_nn::Scalar;

/// The largest component IQE handles (the union is merged on the stack).
pub const MAX_COMPONENT: usize = 64;

/// The published default component size (`torchqmet.IQE(dim_per_component=16)`).
pub const DEFAULT_COMPONENT: usize = 16;

/// Visit the merged segments of component `(x, y)`: `f(start_index, end_index)` for each,
/// where the segment is `[x[start], y[end]]`.
fn segments<T: Scalar>(x: &[T], y: &[T], mut f: impl FnMut(usize, usize)) {
    let c = x.len();
    assert!(
        c <= MAX_COMPONENT,
        "iqe: component of {c} > {MAX_COMPONENT}"
    );
    // Non-empty intervals, ordered by start (insertion sort: c is small).
    let mut order = [0usize; MAX_COMPONENT];
    let mut n = 0;
    for j in 0..c {
        if y[j] > x[j] {
            let mut p = n;
            while p > 0 && x[order[p - 1]] > x[j] {
                order[p] = order[p - 1];
                p -= 1;
            }
            order[p] = j;
            n += 1;
        }
    }
    if n == 0 {
        return;
    }
    let (mut start, mut end) = (order[0], order[0]);
    for &j in &order[1..n] {
        if x[j] <= y[end] {
            if y[j] > y[end] {
                end = j;
            }
        } else {
            f(start, end);
            (start, end) = (j, j);
        }
    }
    f(start, end);
}

/// The length of component `(x, y)`'s union of intervals.
fn component<T: Scalar>(x: &[T], y: &[T]) -> T {
    let mut total = T::zero();
    segments(x, y, |s, e| total = total + (y[e] - x[s]));
    total
}

/// d̂ from `from` to `to` with components of `c` coordinates and max weight `alpha`.
pub fn iqe<T: Scalar>(from: &[T], to: &[T], c: usize, alpha: f64) -> T {
    assert_eq!(from.len(), to.len(), "distance: vectors differ in length");
    let k = from.len() / c;
    let (mut max, mut sum) = (T::zero(), T::zero());
    for (x, y) in from.chunks_exact(c).zip(to.chunks_exact(c)) {
        let d = component(x, y);
        max = max.max(d);
        sum = sum + d;
    }
    T::of(alpha) * max + T::of(1.0 - alpha) * sum / T::of(k as f64)
}

/// Add `scale · ∂d̂/∂from` to `g_from` and `scale · ∂d̂/∂to` to `g_to`.
pub fn iqe_backward<T: Scalar>(
    from: &[T],
    to: &[T],
    c: usize,
    alpha: f64,
    scale: T,
    g_from: &mut [T],
    g_to: &mut [T],
) {
    let k = from.len() / c;
    // The component holding the max (the first, at ties) takes α's share.
    let mut argmax = 0;
    let mut max = T::neg_infinity();
    for (i, (x, y)) in from.chunks_exact(c).zip(to.chunks_exact(c)).enumerate() {
        let d = component(x, y);
        if d > max {
            (max, argmax) = (d, i);
        }
    }
    let mean_w = T::of((1.0 - alpha) / k as f64);
    for i in 0..k {
        let w = scale * (mean_w + if i == argmax { T::of(alpha) } else { T::zero() });
        let r = i * c..(i + 1) * c;
        let (x, y) = (&from[r.clone()], &to[r.clone()]);
        let (gx, gy) = (&mut g_from[r.clone()], &mut g_to[r]);
        segments(x, y, |s, e| {
            gx[s] = gx[s] - w;
            gy[e] = gy[e] + w;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_component_is_the_length_of_its_union_of_intervals() {
        // [0, 2] ∪ [1, 3] ∪ [5, 6], and an empty one (y < x).
        let x = [0.0, 1.0, 5.0, 4.0];
        let y = [2.0, 3.0, 6.0, 1.0];
        assert_eq!(component(&x, &y), 4.0);
        // Reversed, the intervals are [y_j, max(y_j, x_j)]: only [1, 4] is non-empty.
        assert_eq!(component(&y, &x), 3.0);
        // Nested intervals count once.
        assert_eq!(component(&[0.0, 1.0], &[5.0, 2.0]), 5.0);
    }

    #[test]
    fn iqe_is_a_quasimetric() {
        let a = [0.0f64, 1.0, -1.0, 2.0];
        let b = [1.0f64, 0.5, 0.0, 1.0];
        let ab = iqe(&a, &b, 2, 0.5);
        let ba = iqe(&b, &a, 2, 0.5);
        assert!(ab != ba, "{ab} {ba}");
        assert_eq!(iqe(&a, &a, 2, 0.5), 0.0);
        // Triangle inequality on random points.
        let pts: Vec<[f64; 4]> = (0..6)
            .map(|i| {
                let t = i as f64;
                [t.sin(), (2.0 * t).cos(), (0.5 * t).sin(), t.cos() * 0.3]
            })
            .collect();
        for p in &pts {
            for q in &pts {
                for r in &pts {
                    assert!(iqe(p, r, 2, 0.5) <= iqe(p, q, 2, 0.5) + iqe(q, r, 2, 0.5) + 1e-12);
                }
            }
        }
    }
}
