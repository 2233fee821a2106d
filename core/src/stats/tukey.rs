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
//! Numerics (written for this crate): the inner integral by a composite Gauss-Legendre rule on
//! `z ∈ [-Z, Z]` (Φ and φ at the nodes computed once per call); the outer one in `t = ln s`,
//! where the integrand `e^{νt - νe^{2t}/2}` is a smooth bump, over the interval where the log
//! density is within `TAIL` of its peak, by adaptive Gauss-Legendre bisection. The density's
//! normalising constant is integrated with the same rule, so `P(Q <= q)` is a ratio of two
//! integrals sharing their quadrature error. Like SciPy, `ν >= 100000` uses `P_∞(q)` directly.
//! Measured against SciPy 1.17.1 (`core/tests/stats_scipy.rs`): max |Δp| about 1e-10.

use serde::{Deserialize, Serialize};

use super::distributions::{GaussLegendre, normal_cdf, normal_pdf};
use super::{StatsError, check_finite};

/// Quadrature settings of the studentized range distribution.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudentizedRangeParams {
    /// Half-width `Z` of the inner interval; `φ(8.5) ≈ 5e-17`, so the integrand is negligible
    /// beyond (own reasoning).
    pub inner_half_width: f64,
    /// Panels of the inner composite rule. 64 panels of width 0.27 resolve the narrowest inner
    /// integrand met here (`k = 50`, peak width about 0.3) to 1e-13 (measured against 4x as many).
    pub inner_panels: usize,
    /// Gauss-Legendre points per panel (both integrals).
    pub points_per_panel: usize,
    /// Log-density drop from the peak at which the outer interval ends (`e^-45 ≈ 3e-20`).
    pub outer_tail: f64,
    /// Absolute tolerance on the outer integral (relative to its normalisation).
    pub outer_tolerance: f64,
    /// Bisection depth limit of the outer adaptive rule.
    pub outer_max_depth: usize,
    /// Degrees of freedom from which the `ν = ∞` form is used (SciPy 1.17: `df >= 100000`).
    pub asymptotic_df: f64,
}

impl Default for StudentizedRangeParams {
    fn default() -> Self {
        Self {
            inner_half_width: 8.5,
            inner_panels: 64,
            points_per_panel: 10,
            outer_tail: 45.0,
            outer_tolerance: 1e-12,
            outer_max_depth: 30,
            asymptotic_df: 100_000.0,
        }
    }
}

/// The inner rule for one `(k, params)`: nodes `z_i`, `k w_i φ(z_i)` and `Φ(z_i)`.
struct RangeOfNormals {
    k: i32,
    nodes: Vec<f64>,
    weighted_pdf: Vec<f64>,
    cdf: Vec<f64>,
}

impl RangeOfNormals {
    fn new(k: usize, params: &StudentizedRangeParams, rule: &GaussLegendre) -> Self {
        let panels = params.inner_panels.max(1);
        let width = 2.0 * params.inner_half_width / panels as f64;
        let mut nodes = Vec::with_capacity(panels * rule.nodes.len());
        let mut weighted_pdf = Vec::with_capacity(nodes.capacity());
        for p in 0..panels {
            let mid = -params.inner_half_width + (p as f64 + 0.5) * width;
            for (x, w) in rule.nodes.iter().zip(&rule.weights) {
                let z = mid + 0.5 * width * x;
                nodes.push(z);
                weighted_pdf.push(k as f64 * 0.5 * width * w * normal_pdf(z));
            }
        }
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
    if q.is_nan() || k < 2 || !(df > 0.0) {
        return f64::NAN;
    }
    if q <= 0.0 {
        return 0.0;
    }
    if q.is_infinite() {
        return 1.0;
    }
    let rule = GaussLegendre::new(params.points_per_panel.max(1));
    let inner = RangeOfNormals::new(k, params, &rule);
    if df >= params.asymptotic_df {
        return inner.cdf_of_range(q);
    }
    // Log density of t = ln s relative to its peak at t = 0: r(t) = ν t - ν (e^{2t} - 1)/2 <= 0.
    let log_density = |t: f64| df * t - 0.5 * df * ((2.0 * t).exp() - 1.0);
    let tail = params.outer_tail;
    // r(t) >= ν t for t < 0 and r(t) <= -ν t² for t > 0 bracket the two roots of r = -tail.
    let lo = bisect_root(|t| log_density(t) + tail, -tail / df - 1.0, 0.0);
    let hi = bisect_root(|t| log_density(t) + tail, 0.0, (tail / df).sqrt() + 1.0);
    let integrand = |t: f64| {
        let g = log_density(t).exp();
        (g * inner.cdf_of_range(q * t.exp()), g)
    };
    let (numerator, denominator) = adaptive(&rule, &integrand, lo, hi, params);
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

/// Adaptive Gauss-Legendre on `[a, b]` of a pair of integrands, bisecting where one rule on the
/// panel and the rule on its halves disagree by more than the panel's share of the tolerance.
fn adaptive(
    rule: &GaussLegendre,
    f: &impl Fn(f64) -> (f64, f64),
    a: f64,
    b: f64,
    params: &StudentizedRangeParams,
) -> (f64, f64) {
    let panel = |lo: f64, hi: f64| {
        let half = 0.5 * (hi - lo);
        let mid = 0.5 * (hi + lo);
        rule.nodes.iter().zip(&rule.weights).fold((0.0, 0.0), |(s0, s1), (x, w)| {
            let (v0, v1) = f(mid + half * x);
            (s0 + half * w * v0, s1 + half * w * v1)
        })
    };
    // Normalisation scale for the tolerance: the density integral over the whole range.
    let whole = panel(a, b);
    let scale = whole.1.abs().max(f64::MIN_POSITIVE);
    let tolerance = params.outer_tolerance * scale;
    let mut total = (0.0, 0.0);
    // Explicit stack (lo, hi, estimate, depth): no recursion.
    let mut stack = vec![(a, b, whole, 0usize)];
    while let Some((lo, hi, estimate, depth)) = stack.pop() {
        let mid = 0.5 * (lo + hi);
        let left = panel(lo, mid);
        let right = panel(mid, hi);
        let refined = (left.0 + right.0, left.1 + right.1);
        let error = (refined.0 - estimate.0).abs().max((refined.1 - estimate.1).abs());
        let share = tolerance * (hi - lo) / (b - a);
        if error <= share || depth >= params.outer_max_depth {
            total.0 += refined.0;
            total.1 += refined.1;
        } else {
            stack.push((mid, hi, right, depth + 1));
            stack.push((lo, mid, left, depth + 1));
        }
    }
    total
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
mod tests {
    use super::*;

    #[test]
    fn k2_range_is_twice_half_normal() {
        // Range of 2 standard normals = |X1 - X2| ~ √2 |N(0,1)|: P(R <= w) = 2Φ(w/√2) - 1.
        let params = StudentizedRangeParams::default();
        let rule = GaussLegendre::new(params.points_per_panel);
        let inner = RangeOfNormals::new(2, &params, &rule);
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
        let fine = StudentizedRangeParams { inner_panels: 256, points_per_panel: 16, outer_tolerance: 1e-14, ..coarse };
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
