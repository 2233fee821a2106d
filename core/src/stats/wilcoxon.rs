//! Wilcoxon signed-rank test (two-sided), as `scipy.stats.wilcoxon(x, y)` with its defaults
//! `zero_method="wilcox"`, `correction=False`, `method="auto"` (SciPy 1.17).
//!
//! For paired differences `d_i = x_i - y_i`, zeros are dropped ("wilcox"), the `m` remaining
//! `|d_i|` get average ranks `r_i`, and `W+ = Σ_{d_i>0} r_i`, `W- = Σ_{d_i<0} r_i`. The reported
//! statistic is `min(W+, W-)`.
//!
//! The p-value follows SciPy's `method="auto"` rules, where `n` counts all pairs, zeros included:
//! - `n > 50`: normal approximation;
//! - `n <= 50`, no ties and no zeros: exact null distribution of `W+` (all `2^n` sign patterns are
//!   equally likely), `p = 2 min(P(W+ >= w), P(W+ <= w))`, capped at 1;
//! - `n <= 13` with ties or zeros: SciPy runs a permutation test, which for `2^n <= 9999` sign
//!   flips enumerates them all, so it is exact too: the same formula over the distribution of
//!   `W+` with the tied ranks (zeros flip to themselves and cancel out of the ratio);
//! - otherwise (ties or zeros, `13 < n <= 50`): normal approximation.
//!
//! Normal approximation (Wilcoxon 1945; tie correction as in Lehmann, *Nonparametrics*, 1975):
//! `z = (W+ - m(m+1)/4) / σ`, `σ² = [m(m+1)(2m+1) - Σ(t³ - t)/2] / 24` over tie groups of size
//! `t`, `p = 2 (1 - Φ(|z|))`; with the optional continuity correction `z -= sign(z)/(2σ)`.
//!
//! Both exact paths count sign patterns with a subset-sum recursion over doubled ranks (integers
//! even with ties), so there is no floating-point comparison of statistics.

use serde::{Deserialize, Serialize};

use super::distributions::normal_sf;
use super::{StatsError, average_ranks, check_finite};

/// Largest `n` the exact recursion accepts: counts of sign patterns are held in `u128`.
const MAX_EXACT_N: usize = 120;

/// How the p-value is computed; defaults are SciPy 1.17's `method="auto"` rules.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct WilcoxonParams {
    /// Largest number of pairs for an exact p-value (SciPy 1.17 `_wilcoxon_iv`: `n > 50` means
    /// "asymptotic"). At most 120.
    pub exact_max_n: usize,
    /// Largest number of pairs for which ties or zeros still give an exact (enumerated) p-value
    /// (SciPy 1.17 `_wilcoxon_nd`: `n <= 13`, because `2^13 = 8192` sign flips fit in the
    /// permutation test's default 9999 resamples). At most `exact_max_n`.
    pub tied_exact_max_n: usize,
    /// Continuity correction in the normal approximation (SciPy default `correction=False`).
    pub continuity_correction: bool,
}

impl Default for WilcoxonParams {
    fn default() -> Self {
        Self { exact_max_n: 50, tied_exact_max_n: 13, continuity_correction: false }
    }
}

/// Which null distribution gave the p-value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WilcoxonMethod {
    /// Exact distribution of `W+` without ties or zeros.
    Exact,
    /// Complete enumeration of sign flips with tied ranks or zeros (SciPy's permutation test).
    Permutation,
    /// Normal approximation with tie correction.
    Normal,
}

/// Result of the Wilcoxon signed-rank test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wilcoxon {
    /// Number of pairs, zeros included.
    pub n: usize,
    /// Number of non-zero differences (those ranked).
    pub n_nonzero: usize,
    /// Sum of the ranks of positive differences.
    pub w_plus: f64,
    /// Sum of the ranks of negative differences.
    pub w_minus: f64,
    /// `min(W+, W-)`, SciPy's two-sided statistic.
    pub statistic: f64,
    /// Standardised statistic of the normal approximation (only for [`WilcoxonMethod::Normal`]).
    pub z: Option<f64>,
    /// Two-sided p-value; `None` when no difference is non-zero (the test is undefined; SciPy
    /// returns 1 for `n <= 13` and NaN above).
    pub p: Option<f64>,
    /// Which null distribution was used.
    pub method: WilcoxonMethod,
}

/// Wilcoxon signed-rank test of paired samples `x` and `y` (differences `x - y`).
pub fn wilcoxon_paired(x: &[f64], y: &[f64], params: &WilcoxonParams) -> Result<Wilcoxon, StatsError> {
    if x.len() != y.len() {
        return Err(StatsError::LengthMismatch { what: "Wilcoxon pairs", expected: x.len(), got: y.len() });
    }
    check_finite("Wilcoxon x", x)?;
    check_finite("Wilcoxon y", y)?;
    let d: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
    wilcoxon_signed_rank(&d, params)
}

/// Wilcoxon signed-rank test of differences `d` (at least one, all finite).
pub fn wilcoxon_signed_rank(d: &[f64], params: &WilcoxonParams) -> Result<Wilcoxon, StatsError> {
    if params.exact_max_n > MAX_EXACT_N || params.tied_exact_max_n > params.exact_max_n {
        return Err(StatsError::BadParameter {
            what: "Wilcoxon: exact_max_n must be <= 120 and tied_exact_max_n <= exact_max_n",
        });
    }
    let n = d.len();
    if n == 0 {
        return Err(StatsError::TooFew { what: "Wilcoxon differences", needed: 1, got: 0 });
    }
    check_finite("Wilcoxon differences", d)?;
    let nonzero: Vec<f64> = d.iter().copied().filter(|v| *v != 0.0).collect();
    let m = nonzero.len();
    let magnitudes: Vec<f64> = nonzero.iter().map(|v| v.abs()).collect();
    let (ranks, groups) = average_ranks(&magnitudes);
    let w_plus: f64 = nonzero.iter().zip(&ranks).filter(|(v, _)| **v > 0.0).map(|(_, r)| r).sum();
    let w_minus: f64 = nonzero.iter().zip(&ranks).filter(|(v, _)| **v < 0.0).map(|(_, r)| r).sum();
    // `+ 0.0` turns a rank sum of -0.0 into 0.0, so that reports never print "-0".
    let statistic = w_plus.min(w_minus) + 0.0;
    let has_ties = groups.iter().any(|&t| t > 1);
    let has_zeros = m < n;
    let method = if n > params.exact_max_n {
        WilcoxonMethod::Normal
    } else if !has_ties && !has_zeros {
        WilcoxonMethod::Exact
    } else if n <= params.tied_exact_max_n {
        WilcoxonMethod::Permutation
    } else {
        WilcoxonMethod::Normal
    };
    let mut result = Wilcoxon { n, n_nonzero: m, w_plus, w_minus, statistic, z: None, p: None, method };
    if m == 0 {
        return Ok(result);
    }
    match method {
        WilcoxonMethod::Exact | WilcoxonMethod::Permutation => {
            // Doubled ranks are integers (average ranks are multiples of 1/2).
            let doubled: Vec<usize> = ranks.iter().map(|r| (2.0 * r).round() as usize).collect();
            let observed = (2.0 * w_plus).round() as usize;
            result.p = Some(exact_two_sided_p(&doubled, observed));
        }
        WilcoxonMethod::Normal => {
            let mf = m as f64;
            let mean = mf * (mf + 1.0) / 4.0;
            let ties: f64 = groups.iter().map(|&t| (t * t * t - t) as f64).sum();
            let sd = ((mf * (mf + 1.0) * (2.0 * mf + 1.0) - ties / 2.0) / 24.0).sqrt();
            let mut z = (w_plus - mean) / sd;
            if params.continuity_correction {
                z -= z.signum() * 0.5 / sd;
            }
            result.z = Some(-z.abs());
            result.p = Some((2.0 * normal_sf(z.abs())).min(1.0));
        }
    }
    Ok(result)
}

/// `min(1, 2 min(P(T >= t), P(T <= t)))` for `T = Σ s_i r_i` over independent fair signs
/// `s_i ∈ {0, 1}` and integer weights `r_i` (the doubled ranks).
fn exact_two_sided_p(weights: &[usize], observed: usize) -> f64 {
    let total: usize = weights.iter().sum();
    // counts[s] = number of subsets with weight sum s.
    let mut counts = vec![0u128; total + 1];
    counts[0] = 1;
    let mut reach = 0;
    for &w in weights {
        for s in (0..=reach).rev() {
            let c = counts[s];
            if c != 0 {
                counts[s + w] += c;
            }
        }
        reach += w;
    }
    let patterns = counts.iter().sum::<u128>() as f64;
    let at_most: u128 = counts[..=observed.min(total)].iter().sum();
    let at_least: u128 = counts[observed.min(total + 1)..].iter().sum();
    (2.0 * at_most.min(at_least) as f64 / patterns).min(1.0)
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;

    #[test]
    fn exact_small_sample_by_hand() {
        // n = 3, all positive: W+ = 6 is the single most extreme of 8 patterns: p = 2/8.
        let r = wilcoxon_signed_rank(&[1.0, 2.0, 3.0], &WilcoxonParams::default()).unwrap();
        assert_eq!(r.method, WilcoxonMethod::Exact);
        assert_eq!((r.w_plus, r.w_minus, r.statistic), (6.0, 0.0, 0.0));
        assert!((r.p.unwrap() - 0.25).abs() < 1e-15);
    }

    #[test]
    fn method_follows_scipy_auto_rules() {
        let p = WilcoxonParams::default();
        let tied: Vec<f64> = (0..13).map(|i| (i / 2) as f64 + 1.0).collect();
        assert_eq!(wilcoxon_signed_rank(&tied, &p).unwrap().method, WilcoxonMethod::Permutation);
        let tied14: Vec<f64> = (0..14).map(|i| (i / 2) as f64 + 1.0).collect();
        assert_eq!(wilcoxon_signed_rank(&tied14, &p).unwrap().method, WilcoxonMethod::Normal);
        let distinct: Vec<f64> = (0..50).map(|i| i as f64 + 1.0).collect();
        assert_eq!(wilcoxon_signed_rank(&distinct, &p).unwrap().method, WilcoxonMethod::Exact);
        let distinct51: Vec<f64> = (0..51).map(|i| i as f64 + 1.0).collect();
        let r = wilcoxon_signed_rank(&distinct51, &p).unwrap();
        assert_eq!(r.method, WilcoxonMethod::Normal);
        assert!(r.z.unwrap() < 0.0);
    }

    #[test]
    fn all_zero_differences_have_no_p() {
        let r = wilcoxon_paired(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0], &WilcoxonParams::default()).unwrap();
        assert_eq!((r.n, r.n_nonzero, r.statistic, r.p), (3, 0, 0.0, None));
    }

    #[test]
    fn bad_input() {
        let p = WilcoxonParams::default();
        assert!(matches!(wilcoxon_paired(&[1.0], &[1.0, 2.0], &p), Err(StatsError::LengthMismatch { .. })));
        assert!(matches!(wilcoxon_signed_rank(&[], &p), Err(StatsError::TooFew { .. })));
        assert!(matches!(wilcoxon_signed_rank(&[f64::NAN], &p), Err(StatsError::NonFinite { .. })));
        let bad = WilcoxonParams { exact_max_n: 500, ..p };
        assert!(matches!(wilcoxon_signed_rank(&[1.0], &bad), Err(StatsError::BadParameter { .. })));
    }
}
