//! Tukey's honestly significant difference test (`scipy.stats.tukey_hsd`, equal variances) and
//! the studentized range distribution it needs (`scipy.stats.studentized_range`).
//!
//! ## Tukey HSD (Tukey 1949; Tukey-Kramer for unequal group sizes)
//! With `k` groups of sizes `n_i`, means `x̄_i`, `N = Σ n_i` and the pooled within-group variance
//! `MSE = Σ (n_i - 1) s_i² / (N - k)`, each pair gets
//! `q_ij = |x̄_i - x̄_j| / √(MSE/2 · (1/n_i + 1/n_j))` and `p_ij = P(Q_{k, N-k} >= q_ij)`.
//!
//! ## Studentized range distribution (Lund & Lund 1983; Copenhaver & Holland 1988)
//! `Q = R/S`, the range of `k` standard normals over an independent `S = √(χ²_ν/ν)`:
//!
//! `P(Q <= q) = ∫_0^∞ f_ν(s) P_∞(q s) ds`, with `P_∞(w) = k ∫ φ(z) [Φ(z) - Φ(z - w)]^{k-1} dz`
//! and `f_ν(s) ∝ s^{ν-1} e^{-ν s²/2}`.
//!
//! Numerics (written for this crate): the inner integral by the trapezoidal rule on a uniform
//! grid over `z ∈ [-Z, Z]` (Φ and φ at the nodes computed once per call); the outer one in
//! `t = ln s`, where the density `e^{νt - νe^{2t}/2}` is a smooth bump, by the trapezoidal rule
//! over the interval where the log density is within `outer_tail` of its peak, with a step
//! scaled to the bump's width `1/√(2ν)`. The density's normalising constant is summed on the
//! same grid, so `P(Q <= q)` is a ratio of two sums sharing their quadrature error. Like SciPy,
//! `ν >= 100000` uses `P_∞(q)` directly. Measured against SciPy 1.17.1
//! (`core/tests/stats_scipy.rs`, 150 grid points and 175 Tukey pairs): max |Δp| below 1e-12.

use serde::{Deserialize, Serialize};

use super::distributions::{normal_cdf, normal_pdf};
use super::{StatsError, check_finite};

/// Quadrature settings of the studentized range distribution.
///
/// Both integrals use the trapezoidal rule on a uniform grid: for smooth integrands decaying
/// fast at both ends of the interval (here Gaussian in `z`, `e^{νt}` and `e^{-νe^{2t}/2}` in `t`)
/// it converges geometrically in `1/step` (Trefethen & Weideman, SIAM Review 56, 2014), and with
/// a uniform `z` grid `Φ(z_i)` and `φ(z_i)` are computed once per call.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StudentizedRangeParams {
    /// Half-width `Z` of the inner interval; `φ(8.5) ≈ 5e-17`, so the integrand is negligible
    /// beyond (own reasoning).
    pub inner_half_width: f64,
    /// Inner grid step in `z`. The narrowest inner integrand has width about `1/√k`; 0.05
    /// agrees with 0.0125 to 1e-13 for `k <= 50` (`quadrature_is_converged`).
    pub inner_step: f64,
    /// Outer grid steps per standard deviation `1/√(2ν)` of the log-density bump in `t = ln s`.
    pub outer_steps_per_sd: f64,
    /// Largest outer step in `t` (small `ν`, where the bump is wide but its upper side falls
    /// doubly exponentially).
    pub outer_max_step: f64,
    /// Log-density drop from the peak at which the outer interval ends (`e^-45 ≈ 3e-20`).
    pub outer_tail: f64,
    /// Degrees of freedom from which the `ν = ∞` form is used (SciPy 1.17: `df >= 100000`).
    pub asymptotic_df: f64,
}

impl Default for StudentizedRangeParams {
    fn default() -> Self {
        Self {
            inner_half_width: 8.5,
            inner_step: 0.1,
            outer_steps_per_sd: 3.0,
            outer_max_step: 0.1,
            outer_tail: 45.0,
            asymptotic_df: 100_000.0,
        }
    }
}

/// The inner rule for one `(k, params)`: nodes `z_i`, `k h φ(z_i)` and `Φ(z_i)`.
struct RangeOfNormals {
    k: i32,
    nodes: Vec<f64>,
    weighted_pdf: Vec<f64>,
    cdf: Vec<f64>,
}

impl RangeOfNormals {
    fn new(k: usize, params: &StudentizedRangeParams) -> Self {
        let half = params.inner_half_width.abs();
        let steps = ((2.0 * half / params.inner_step).ceil() as usize).max(2);
        let h = 2.0 * half / steps as f64;
        let nodes: Vec<f64> = (0..=steps).map(|i| -half + i as f64 * h).collect();
        let weighted_pdf = nodes
            .iter()
            .enumerate()
            .map(|(i, &z)| {
                let end = if i == 0 || i == steps { 0.5 } else { 1.0 };
                k as f64 * end * h * normal_pdf(z)
            })
            .collect();
        let cdf = nodes.iter().map(|&z| normal_cdf(z)).collect();
        Self { k: k as i32, nodes, weighted_pdf, cdf }
    }

    /// `P_∞(w)`: probability that the range of `k` standard normals is at most `w`.
    fn cdf_of_range(&self, w: f64) -> f64 {
        if w <= 0.0 {
            return 0.0;
        }
        let mut sum = 0.0;
        for ((z, c), phi) in self.nodes.iter().zip(&self.cdf).zip(&self.weighted_pdf) {
            let inside = c - normal_cdf(z - w);
            if inside > 0.0 {
                sum += phi * inside.powi(self.k - 1);
            }
        }
        sum.clamp(0.0, 1.0)
    }
}

/// `P(Q <= q)` for the studentized range with `k >= 2` groups and `df > 0` degrees of freedom;
/// NaN for invalid parameters or NaN `q`.
pub fn studentized_range_cdf(q: f64, k: usize, df: f64, params: &StudentizedRangeParams) -> f64 {
    if q.is_nan() || k < 2 || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if q <= 0.0 {
        return 0.0;
    }
    if q.is_infinite() {
        return 1.0;
    }
    let inner = RangeOfNormals::new(k, params);
    if df >= params.asymptotic_df {
        return inner.cdf_of_range(q);
    }
    // Log density of t = ln s relative to its peak at t = 0: r(t) = ν t - ν (e^{2t} - 1)/2 <= 0.
    let log_density = |t: f64| df * t - 0.5 * df * ((2.0 * t).exp() - 1.0);
    let tail = params.outer_tail;
    // r(t) >= ν t for t < 0 and r(t) <= -ν t² for t > 0 bracket the two roots of r = -tail.
    let lo = bisect_root(|t| log_density(t) + tail, -tail / df - 1.0, 0.0);
    let hi = bisect_root(|t| log_density(t) + tail, 0.0, (tail / df).sqrt() + 1.0);
    let sd = 1.0 / (2.0 * df).sqrt();
    let step = (sd / params.outer_steps_per_sd).min(params.outer_max_step);
    let steps = (((hi - lo) / step).ceil() as usize).max(2);
    let h = (hi - lo) / steps as f64;
    let (mut numerator, mut denominator) = (0.0, 0.0);
    for i in 0..=steps {
        let t = lo + i as f64 * h;
        let end = if i == 0 || i == steps { 0.5 } else { 1.0 };
        let g = end * log_density(t).exp();
        numerator += g * inner.cdf_of_range(q * t.exp());
        denominator += g;
    }
    if denominator > 0.0 { (numerator / denominator).clamp(0.0, 1.0) } else { f64::NAN }
}

/// `P(Q >= q) = 1 - P(Q <= q)` (SciPy's `studentized_range.sf` is this difference too).
pub fn studentized_range_sf(q: f64, k: usize, df: f64, params: &StudentizedRangeParams) -> f64 {
    1.0 - studentized_range_cdf(q, k, df, params)
}

/// Root of increasing-or-decreasing `f` in `[a, b]` with a sign change, by 200 bisections
/// (the bracket shrinks below f64 resolution long before).
fn bisect_root(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa_negative = f(a) < 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (a + b);
        if (f(mid) < 0.0) == fa_negative {
            a = mid;
        } else {
            b = mid;
        }
    }
    0.5 * (a + b)
}

/// One pair of groups in Tukey's HSD.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TukeyPair {
    /// Index of the first group (`a < b`).
    pub a: usize,
    /// Index of the second group.
    pub b: usize,
    /// `x̄_a - x̄_b`.
    pub mean_difference: f64,
    /// Studentized range statistic `q_ab`; `None` when `MSE = 0`.
    pub statistic: Option<f64>,
    /// `P(Q >= q_ab)`; `None` when the statistic is.
    pub p: Option<f64>,
}

/// Result of Tukey's HSD over all pairs of groups.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TukeyHsd {
    /// Number of groups `k`.
    pub k: usize,
    /// Degrees of freedom `N - k`.
    pub df: f64,
    /// Pooled within-group variance.
    pub mse: f64,
    /// Every pair `a < b`, in lexicographic order.
    pub pairs: Vec<TukeyPair>,
}

/// Tukey's HSD over at least two groups of at least two finite values each.
pub fn tukey_hsd(groups: &[Vec<f64>], params: &StudentizedRangeParams) -> Result<TukeyHsd, StatsError> {
    let k = groups.len();
    if k < 2 {
        return Err(StatsError::TooFew { what: "Tukey HSD groups", needed: 2, got: k });
    }
    for g in groups {
        if g.len() < 2 {
            return Err(StatsError::TooFew { what: "Tukey HSD group size", needed: 2, got: g.len() });
        }
        check_finite("Tukey HSD group", g)?;
    }
    let sizes: Vec<f64> = groups.iter().map(|g| g.len() as f64).collect();
    let means: Vec<f64> = groups.iter().zip(&sizes).map(|(g, n)| g.iter().sum::<f64>() / n).collect();
    let within: f64 = groups
        .iter()
        .zip(&means)
        .map(|(g, m)| g.iter().map(|v| (v - m) * (v - m)).sum::<f64>())
        .sum();
    let total_n: f64 = sizes.iter().sum();
    let df = total_n - k as f64;
    let mse = within / df;
    let mut pairs = Vec::with_capacity(k * (k - 1) / 2);
    for a in 0..k {
        for b in a + 1..k {
            let mean_difference = means[a] - means[b];
            let standard_error = (mse / 2.0 * (1.0 / sizes[a] + 1.0 / sizes[b])).sqrt();
            let statistic = (standard_error > 0.0).then(|| mean_difference.abs() / standard_error);
            let p = statistic.map(|q| studentized_range_sf(q, k, df, params)).filter(|p| p.is_finite());
            pairs.push(TukeyPair { a, b, mean_difference, statistic, p });
        }
    }
    Ok(TukeyHsd { k, df, mse, pairs })
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;

    #[test]
    fn k2_range_is_twice_half_normal() {
        // Range of 2 standard normals = |X1 - X2| ~ √2 |N(0,1)|: P(R <= w) = 2Φ(w/√2) - 1.
        let params = StudentizedRangeParams::default();
        let inner = RangeOfNormals::new(2, &params);
        for w in [0.1, 1.0, 2.5, 6.0] {
            let expected = 2.0 * normal_cdf(w / 2f64.sqrt()) - 1.0;
            assert!((inner.cdf_of_range(w) - expected).abs() < 1e-13, "w={w}");
        }
    }

    #[test]
    fn k2_studentized_range_is_a_t_distribution() {
        // Q_{2,ν} = √2 |T_ν|; for ν = 2, P(|T| <= t) = t / √(2 + t²).
        let params = StudentizedRangeParams::default();
        for q in [0.5, 2.0, 5.0] {
            let t = q / 2f64.sqrt();
            let expected = t / (2.0 + t * t).sqrt();
            let got = studentized_range_cdf(q, 2, 2.0, &params);
            assert!((got - expected).abs() < 1e-10, "q={q}: {got} vs {expected}");
        }
    }

    #[test]
    fn quadrature_is_converged() {
        let coarse = StudentizedRangeParams::default();
        let fine = StudentizedRangeParams {
            inner_step: coarse.inner_step / 4.0,
            outer_steps_per_sd: coarse.outer_steps_per_sd * 4.0,
            outer_max_step: coarse.outer_max_step / 4.0,
            outer_tail: 60.0,
            inner_half_width: 9.5,
            ..coarse
        };
        for (q, k, df) in [(3.5, 10, 90.0), (1.0, 16, 30.0), (6.0, 50, 5.0), (0.3, 3, 1.0), (4.0, 5, 2e5)] {
            let a = studentized_range_cdf(q, k, df, &coarse);
            let b = studentized_range_cdf(q, k, df, &fine);
            assert!((a - b).abs() < 1e-11, "q={q} k={k} df={df}: {a} vs {b}");
        }
    }

    #[test]
    fn degenerate_and_bad_groups() {
        let params = StudentizedRangeParams::default();
        let flat = tukey_hsd(&[vec![1.0, 1.0], vec![2.0, 2.0]], &params).unwrap();
        assert_eq!((flat.pairs[0].statistic, flat.pairs[0].p), (None, None));
        assert!(matches!(tukey_hsd(&[vec![1.0, 2.0]], &params), Err(StatsError::TooFew { .. })));
        assert!(matches!(tukey_hsd(&[vec![1.0, 2.0], vec![3.0]], &params), Err(StatsError::TooFew { .. })));
        assert!(studentized_range_cdf(f64::NAN, 3, 10.0, &params).is_nan());
        assert_eq!(studentized_range_cdf(-1.0, 3, 10.0, &params), 0.0);
    }
}
