//! Order statistics for reports (median, percentiles), on plain `f64` samples.

/// The `q`-quantile (0..=1) with linear interpolation between order statistics (numpy's
/// default); NaN for no samples. NaN samples are dropped.
pub fn quantile(mut xs: Vec<f64>, q: f64) -> f64 {
    xs.retain(|x| !x.is_nan());
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (xs.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let frac = pos - lo as f64;
    xs[lo] + (xs[hi] - xs[lo]) * frac
}

/// The median.
pub fn median(xs: Vec<f64>) -> f64 {
    quantile(xs, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_like_numpy() {
        assert!((median(vec![3.0, 1.0, 2.0]) - 2.0).abs() < 1e-12);
        assert!((median(vec![4.0, 1.0, 2.0, 3.0]) - 2.5).abs() < 1e-12);
        assert!((quantile(vec![1.0, 2.0, 3.0, 4.0, 5.0], 0.9) - 4.6).abs() < 1e-12);
        assert!(median(vec![]).is_nan());
        assert!((median(vec![f64::NAN, 1.0]) - 1.0).abs() < 1e-12);
    }
}
