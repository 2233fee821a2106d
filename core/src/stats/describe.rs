//! Median, quartiles and interquartile range, the paper's `M{IQR}` (section 2.7).
//!
//! Quantiles use NumPy's default definition (`numpy.percentile(method="linear")`, Hyndman & Fan
//! 1996 definition 7): for `n` sorted values `x_0 <= … <= x_{n-1}` and `q` in `[0, 1]`, the
//! virtual index is `h = q (n - 1)`, and the quantile is `x_⌊h⌋ + (h - ⌊h⌋)(x_⌊h⌋+1 - x_⌊h⌋)`,
//! evaluated from the nearer end as NumPy's `_lerp` does. The median is `numpy.median`: the
//! middle value, or the mean of the two middle values.

use serde::{Deserialize, Serialize};

use super::{StatsError, check_finite};

/// Median, quartiles and IQR of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Median (`numpy.median`).
    pub median: f64,
    /// First quartile (25th percentile, linear).
    pub q1: f64,
    /// Third quartile (75th percentile, linear).
    pub q3: f64,
    /// Interquartile range `q3 - q1`.
    pub iqr: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

/// The values sorted ascending, after checking they are finite and not empty.
fn sorted(what: &'static str, values: &[f64]) -> Result<Vec<f64>, StatsError> {
    if values.is_empty() {
        return Err(StatsError::TooFew { what, needed: 1, got: 0 });
    }
    check_finite(what, values)?;
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    Ok(v)
}

/// Linear interpolation `a + t (b - a)`, from `b` when `t >= 0.5` (NumPy's `_lerp`).
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    let diff = b - a;
    if t >= 0.5 { b - diff * (1.0 - t) } else { a + diff * t }
}

/// Quantile `q` in `[0, 1]` of values already sorted ascending (non-empty).
fn quantile_sorted(v: &[f64], q: f64) -> f64 {
    let h = q * (v.len() - 1) as f64;
    let lower = h.floor();
    let i = lower as usize;
    let j = (i + 1).min(v.len() - 1);
    lerp(v[i], v[j], h - lower)
}

/// Median of values already sorted ascending (non-empty).
fn median_sorted(v: &[f64]) -> f64 {
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { (v[n / 2 - 1] + v[n / 2]) / 2.0 }
}

/// `numpy.percentile(values, 100 q)` with the default linear method; `q` in `[0, 1]`.
pub fn quantile(values: &[f64], q: f64) -> Result<f64, StatsError> {
    if !(0.0..=1.0).contains(&q) {
        return Err(StatsError::BadParameter { what: "quantile q must lie in [0, 1]" });
    }
    Ok(quantile_sorted(&sorted("quantile sample", values)?, q))
}

/// `numpy.median(values)`.
pub fn median(values: &[f64]) -> Result<f64, StatsError> {
    Ok(median_sorted(&sorted("median sample", values)?))
}

/// Median, quartiles (linear) and IQR of a non-empty finite sample.
pub fn describe(values: &[f64]) -> Result<Summary, StatsError> {
    let v = sorted("summary sample", values)?;
    let q1 = quantile_sorted(&v, 0.25);
    let q3 = quantile_sorted(&v, 0.75);
    Ok(Summary {
        n: v.len(),
        median: median_sorted(&v),
        q1,
        q3,
        iqr: q3 - q1,
        min: v[0],
        max: v[v.len() - 1],
    })
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;

    #[test]
    fn numpy_linear_quartiles() {
        // numpy.percentile([1, 2, 3, 4], [25, 75]) = [1.75, 3.25]
        let s = describe(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((s.q1, s.median, s.q3, s.iqr), (1.75, 2.5, 3.25, 1.5));
        let s = describe(&[7.0]).unwrap();
        assert_eq!((s.median, s.iqr), (7.0, 0.0));
        // h = 0.25 * 4 = 1 exactly -> x_1.
        assert_eq!(quantile(&[5.0, 1.0, 2.0, 3.0, 4.0], 0.25).unwrap(), 2.0);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(matches!(median(&[]), Err(StatsError::TooFew { .. })));
        assert!(matches!(median(&[1.0, f64::NAN]), Err(StatsError::NonFinite { index: 1, .. })));
        assert!(matches!(quantile(&[1.0], 1.5), Err(StatsError::BadParameter { .. })));
    }
}
