//! Order statistics of a sample: the median and the `q`-quantile (numpy's default
//! `linear` method). The replay check's 99th percentile (`data::consistency`) and the
//! experiment layer's summaries (`mad-experiment`) share them.

/// The median of `values` (not empty; the mean of the middle two of an even count).
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The `q`-quantile of `values` (not empty; `q` in [0, 1]), interpolating linearly
/// between the two nearest order statistics (numpy's default `linear` method): `q` = 0.5
/// is the [`median`].
pub fn quantile(values: &[f64], q: f64) -> f64 {
    assert!(!values.is_empty(), "quantile of no values");
    assert!((0.0..=1.0).contains(&q), "quantile {q} outside [0, 1]");
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let h = q * (v.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    v[lo] + (h - lo as f64) * (v[hi] - v[lo])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy() {
        // numpy.quantile([3, 1, 4, 1, 5, 9, 2, 6], 0.99) == 8.79
        let v = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0];
        assert!((quantile(&v, 0.99) - 8.79).abs() < 1e-12);
        assert_eq!(quantile(&v, 0.5), median(&v));
        assert_eq!(median(&v), 3.5);
        assert_eq!(median(&[2.0, 7.0, 1.0]), 2.0);
        assert_eq!((quantile(&v, 0.0), quantile(&v, 1.0)), (1.0, 9.0));
    }
}
