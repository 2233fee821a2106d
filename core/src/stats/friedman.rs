//! Friedman's rank test for `k` related samples, as `scipy.stats.friedmanchisquare`.
//!
//! The data are `n` rows (subjects) by `k >= 3` columns (conditions, e.g. blocks). Each row is
//! ranked on its own (average ranks for ties); with `R_j` the rank sum of column `j`,
//!
//! `χ²_F = [12/(n k (k+1)) Σ_j R_j² - 3 n (k+1)] / C`, `C = 1 - Σ t(t² - 1) / (n k (k² - 1))`,
//!
//! where the sum in the tie correction `C` runs over every group of `t` tied values within a row
//! (Friedman 1937; the correction as in Hollander & Wolfe, *Nonparametric Statistical Methods*).
//! The p-value is the chi-square survival function with `k - 1` degrees of freedom.

use serde::{Deserialize, Serialize};

use super::distributions::chi2_sf;
use super::{StatsError, average_ranks};

/// Result of the Friedman test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Friedman {
    /// Number of rows (subjects).
    pub n: usize,
    /// Number of conditions (columns).
    pub k: usize,
    /// Tie-corrected `χ²_F`; `None` when every row is constant (`C = 0`, SciPy gives NaN).
    pub statistic: Option<f64>,
    /// `P(χ²_{k-1} >= statistic)`; `None` when the statistic is.
    pub p: Option<f64>,
}

/// Friedman test over `rows` (subjects), each with one finite value per condition; at least one
/// row and three conditions, all rows of equal length.
pub fn friedman(rows: &[Vec<f64>]) -> Result<Friedman, StatsError> {
    const WHAT: &str = "Friedman table";
    let n = rows.len();
    if n == 0 {
        return Err(StatsError::TooFew { what: "Friedman rows (subjects)", needed: 1, got: 0 });
    }
    let k = rows[0].len();
    if k < 3 {
        return Err(StatsError::TooFew { what: "Friedman conditions", needed: 3, got: k });
    }
    let mut rank_sums = vec![0.0; k];
    let mut ties = 0.0;
    for (r, row) in rows.iter().enumerate() {
        if row.len() != k {
            return Err(StatsError::LengthMismatch { what: WHAT, expected: k, got: row.len() });
        }
        if let Some(c) = row.iter().position(|v| !v.is_finite()) {
            return Err(StatsError::NonFinite { what: WHAT, index: r * k + c });
        }
        let (ranks, groups) = average_ranks(row);
        for (sum, rank) in rank_sums.iter_mut().zip(&ranks) {
            *sum += rank;
        }
        ties += groups.iter().map(|&t| (t * (t * t - 1)) as f64).sum::<f64>();
    }
    let (nf, kf) = (n as f64, k as f64);
    let correction = 1.0 - ties / (kf * (kf * kf - 1.0) * nf);
    let ssbn: f64 = rank_sums.iter().map(|r| r * r).sum();
    let raw = 12.0 / (kf * nf * (kf + 1.0)) * ssbn - 3.0 * nf * (kf + 1.0);
    if correction <= 0.0 {
        return Ok(Friedman { n, k, statistic: None, p: None });
    }
    let statistic = raw / correction;
    Ok(Friedman { n, k, statistic: Some(statistic), p: Some(chi2_sf(statistic, kf - 1.0)) })
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;

    #[test]
    fn perfectly_consistent_ranking() {
        // Every subject ranks the 3 conditions 1 < 2 < 3: statistic = n (k - 1) = 2n.
        let rows: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64, 10.0 + i as f64, 20.0 + i as f64]).collect();
        let f = friedman(&rows).unwrap();
        assert!((f.statistic.unwrap() - 12.0).abs() < 1e-12);
        assert!((f.p.unwrap() - (-6.0f64).exp()).abs() < 1e-14);
    }

    #[test]
    fn degenerate_and_bad_tables() {
        let constant = vec![vec![1.0, 1.0, 1.0]; 4];
        assert_eq!(friedman(&constant).unwrap().statistic, None);
        assert!(matches!(friedman(&[vec![1.0, 2.0]]), Err(StatsError::TooFew { .. })));
        assert!(matches!(
            friedman(&[vec![1.0, 2.0, 3.0], vec![1.0, 2.0]]),
            Err(StatsError::LengthMismatch { .. })
        ));
        assert!(matches!(
            friedman(&[vec![1.0, 2.0, 3.0], vec![1.0, f64::NAN, 2.0]]),
            Err(StatsError::NonFinite { index: 4, .. })
        ));
        assert!(matches!(friedman(&[]), Err(StatsError::TooFew { .. })));
    }
}
