//! Shapiro-Wilk test of normality, `W` and its p-value, as `scipy.stats.shapiro` computes them.
//!
//! Algorithm AS R94 (P. Royston, "Remark AS R94: A remark on algorithm AS 181: the W-test for
//! normality", Applied Statistics 44(4), 547-551, 1995), which SciPy runs in double precision:
//!
//! 1. Expected normal order statistics `m_i = Φ⁻¹((i - 3/8)/(n + 1/4))`, `i = 1..n/2`, with
//!    `Φ⁻¹` from algorithm AS 111 (Beasley & Springer 1977; 7-digit accuracy: SciPy uses it, so
//!    matching SciPy's `W` to 1e-9 needs it too).
//! 2. Coefficients: with `u = 1/√n` and `M = Σ m_i²` over all `n`, the two outermost are
//!    `a_n = |m_n|/√M + 0.221157u - 0.147981u² - 2.071190u³ + 4.434685u⁴ - 2.706056u⁵` and
//!    (for `n > 5`) `a_{n-1} = |m_{n-1}|/√M + 0.042981u - 0.293762u² - 1.752461u³ + 5.682633u⁴ -
//!    3.582633u⁵`; the others are `|m_i|/√φ` with `φ = (M - 2m_n² - 2m_{n-1}²)/(1 - 2a_n² -
//!    2a_{n-1}²)` (only the outermost terms for `n <= 5`); `n = 3` uses `a = 1/√2`.
//! 3. `W` = squared correlation between the sorted sample and the antisymmetric coefficient
//!    vector, computed as `1 - W` first to keep precision near 1 (as AS R94 does). Like SciPy,
//!    the sample is first shifted by the value at index `n/2` of the input (gh-15777).
//! 4. p-value: `n = 3` exact, `p = 1 - (6/π) acos(√W)` (with `W >= 3/4`); `4 <= n <= 11`:
//!    `y = -ln(γ - ln(1 - W))`, `γ = -2.273 + 0.459n`, `μ = 0.5440 - 0.39978n + 0.025054n² -
//!    0.0006714n³`, `σ = exp(1.3822 - 0.77857n + 0.062767n² - 0.0020322n³)`; `n >= 12`:
//!    `y = ln(1 - W)`, `μ = -1.5861 - 0.31082L - 0.083751L² + 0.0038915L³`,
//!    `σ = exp(-0.4803 - 0.082676L + 0.0030302L²)` with `L = ln n`; `p = 1 - Φ((y - μ)/σ)`.
//!
//! The approximation is documented for `3 <= n <= 5000`; larger samples still get a value, as in
//! SciPy (which warns).

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::distributions::normal_sf;
use super::{StatsError, check_finite};

/// Royston's polynomial for `a_n` in `u = 1/√n` (AS R94, C1).
const C1: [f64; 6] = [0.0, 0.221_157, -0.147_981, -2.071_19, 4.434_685, -2.706_056];
/// Royston's polynomial for `a_{n-1}` (AS R94, C2).
const C2: [f64; 6] = [0.0, 0.042_981, -0.293_762, -1.752_461, 5.682_633, -3.582_633];
/// Mean of the transformed W for `n <= 11`, polynomial in `n` (AS R94, C3).
const C3: [f64; 4] = [0.544, -0.399_78, 0.025_054, -6.714e-4];
/// Log standard deviation for `n <= 11` (AS R94, C4).
const C4: [f64; 4] = [1.3822, -0.778_57, 0.062_767, -0.002_032_2];
/// Mean for `n >= 12`, polynomial in `ln n` (AS R94, C5).
const C5: [f64; 4] = [-1.5861, -0.310_82, -0.083_751, 0.003_891_5];
/// Log standard deviation for `n >= 12` (AS R94, C6).
const C6: [f64; 3] = [-0.4803, -0.082_676, 0.003_030_2];
/// `γ = G0 + G1 n`, the bound of `ln(1 - W)` for `n <= 11` (AS R94, G).
const G: [f64; 2] = [-2.273, 0.459];
/// Largest `n` using the small-sample transform (AS R94).
const SMALL_SAMPLE_MAX_N: usize = 11;
/// Ranges below this are "zero range" (AS R94 `SMALL`, ifault 6).
const ZERO_RANGE: f64 = 1e-19;
/// The p-value AS R94 returns when `ln(1 - W) >= γ` for `n <= 11` (its `SMALL`).
const P_BEYOND_GAMMA: f64 = 1e-19;
/// Plotting position offset `3/8` and `n + 1/4` in the expected order statistics (AS R94).
const BLOM_OFFSET: f64 = 0.375;
const BLOM_N_OFFSET: f64 = 0.25;
/// Smallest W possible for `n = 3`.
const MIN_W_N3: f64 = 0.75;

/// AS 111 (Beasley & Springer 1977) coefficients for `Φ⁻¹`: central region `|p - 1/2| <= 0.42`.
const PPND_SPLIT: f64 = 0.42;
const PPND_A: [f64; 4] = [2.506_628_238_84, -18.615_000_625_29, 41.391_197_735_34, -25.441_060_496_37];
const PPND_B: [f64; 4] = [-8.473_510_930_90, 23.083_367_437_43, -21.062_241_018_26, 3.130_829_098_33];
/// AS 111 tail region, in `r = √(-ln min(p, 1-p))`.
const PPND_C: [f64; 4] = [-2.787_189_311_38, -2.297_964_791_34, 4.850_141_271_35, 2.321_212_768_58];
const PPND_D: [f64; 2] = [3.543_889_247_62, 1.637_067_818_97];

/// Result of the Shapiro-Wilk test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapiroWilk {
    /// Sample size.
    pub n: usize,
    /// `W` in `(0, 1]`; `None` when all values are equal (the test is undefined; SciPy warns
    /// and returns 1).
    pub w: Option<f64>,
    /// p-value; `None` when `w` is.
    pub p: Option<f64>,
}

/// `c[0] + c[1] x + c[2] x² + …`.
fn poly(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci)
}

/// `Φ⁻¹(p)` by AS 111 (about 7 significant digits), `0 < p < 1`.
fn ppnd_as111(p: f64) -> f64 {
    let q = p - 0.5;
    if q.abs() <= PPND_SPLIT {
        let r = q * q;
        let num = q * (((PPND_A[3] * r + PPND_A[2]) * r + PPND_A[1]) * r + PPND_A[0]);
        let den = (((PPND_B[3] * r + PPND_B[2]) * r + PPND_B[1]) * r + PPND_B[0]) * r + 1.0;
        return num / den;
    }
    let tail = if q > 0.0 { 1.0 - p } else { p };
    if tail <= 0.0 {
        return 0.0;
    }
    let r = (-tail.ln()).sqrt();
    let value = (((PPND_C[3] * r + PPND_C[2]) * r + PPND_C[1]) * r + PPND_C[0]) / ((PPND_D[1] * r + PPND_D[0]) * r + 1.0);
    if q < 0.0 { -value } else { value }
}

/// The `n/2` AS R94 coefficients `a_1 >= a_2 >= …` (positive, outermost first), `n >= 3`.
fn coefficients(n: usize) -> Vec<f64> {
    let half = n / 2;
    if n == 3 {
        return vec![std::f64::consts::FRAC_1_SQRT_2];
    }
    let nf = n as f64;
    let m: Vec<f64> = (0..half).map(|i| ppnd_as111((i as f64 + 1.0 - BLOM_OFFSET) / (nf + BLOM_N_OFFSET))).collect();
    let summ2 = 2.0 * m.iter().map(|v| v * v).sum::<f64>();
    let ssumm2 = summ2.sqrt();
    let rsn = 1.0 / nf.sqrt();
    let a1 = poly(&C1, rsn) - m[0] / ssumm2;
    let mut a: Vec<f64> = vec![0.0; half];
    let (fac, first_scaled) = if n > 5 {
        let a2 = -m[1] / ssumm2 + poly(&C2, rsn);
        a[1] = a2;
        (((summ2 - 2.0 * m[0] * m[0] - 2.0 * m[1] * m[1]) / (1.0 - 2.0 * a1 * a1 - 2.0 * a2 * a2)).sqrt(), 2)
    } else {
        (((summ2 - 2.0 * m[0] * m[0]) / (1.0 - 2.0 * a1 * a1)).sqrt(), 1)
    };
    a[0] = a1;
    for i in first_scaled..half {
        a[i] = -m[i] / fac;
    }
    a
}

/// Shapiro-Wilk `W` and p-value of a sample of at least 3 finite values.
pub fn shapiro_wilk(values: &[f64]) -> Result<ShapiroWilk, StatsError> {
    const WHAT: &str = "Shapiro-Wilk sample";
    let n = values.len();
    if n < 3 {
        return Err(StatsError::TooFew { what: WHAT, needed: 3, got: n });
    }
    check_finite(WHAT, values)?;
    let shift = values[n / 2];
    let mut x: Vec<f64> = values.iter().map(|v| v - shift).collect();
    x.sort_by(f64::total_cmp);
    let range = x[n - 1] - x[0];
    if range < ZERO_RANGE {
        return Ok(ShapiroWilk { n, w: None, p: None });
    }
    let a = coefficients(n);
    // The antisymmetric coefficient of sorted position i: -a_i in the lower half, +a in the upper.
    let coefficient = |i: usize| {
        let j = n - 1 - i;
        match i.cmp(&j) {
            std::cmp::Ordering::Less => -a[i],
            std::cmp::Ordering::Greater => a[j],
            std::cmp::Ordering::Equal => 0.0,
        }
    };
    let nf = n as f64;
    let mean_a = (0..n).map(coefficient).sum::<f64>() / nf;
    let mean_x = x.iter().map(|v| v / range).sum::<f64>() / nf;
    let (mut ssa, mut ssx, mut sax) = (0.0, 0.0, 0.0);
    for (i, xi) in x.iter().enumerate() {
        let da = coefficient(i) - mean_a;
        let dx = xi / range - mean_x;
        ssa += da * da;
        ssx += dx * dx;
        sax += da * dx;
    }
    let root = (ssa * ssx).sqrt();
    // 1 - W, kept >= 0 against rounding (Cauchy-Schwarz makes it >= 0 exactly).
    let one_minus_w = ((root - sax) * (root + sax) / (ssa * ssx)).max(0.0);
    let w = 1.0 - one_minus_w;
    if n == 3 {
        if w < MIN_W_N3 {
            return Ok(ShapiroWilk { n, w: Some(MIN_W_N3), p: Some(0.0) });
        }
        let p = 1.0 - (6.0 / PI) * w.sqrt().acos();
        return Ok(ShapiroWilk { n, w: Some(w), p: Some(p) });
    }
    let mut y = one_minus_w.ln();
    let (mean, sd) = if n <= SMALL_SAMPLE_MAX_N {
        let gamma = poly(&G, nf);
        if y >= gamma {
            return Ok(ShapiroWilk { n, w: Some(w), p: Some(P_BEYOND_GAMMA) });
        }
        y = -(gamma - y).ln();
        (poly(&C3, nf), poly(&C4, nf).exp())
    } else {
        let ln_n = nf.ln();
        (poly(&C5, ln_n), poly(&C6, ln_n).exp())
    };
    Ok(ShapiroWilk { n, w: Some(w), p: Some(normal_sf((y - mean) / sd)) })
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;

    #[test]
    fn ppnd_is_close_to_the_normal_quantile() {
        use crate::stats::distributions::normal_cdf;
        for p in [0.001, 0.02, 0.1, 0.3, 0.5, 0.77, 0.95, 0.999] {
            assert!((normal_cdf(ppnd_as111(p)) - p).abs() < 1e-7 * p.max(1e-2), "p={p}");
        }
    }

    #[test]
    fn coefficients_are_normalised() {
        for n in [3, 4, 5, 6, 11, 12, 50, 500] {
            let a = coefficients(n);
            let norm: f64 = 2.0 * a.iter().map(|v| v * v).sum::<f64>();
            assert!((norm - 1.0).abs() < 1e-6, "n={n}: {norm}");
            assert!(a.windows(2).all(|p| p[0] >= p[1]), "n={n}: {a:?}");
        }
    }

    #[test]
    fn degenerate_and_bad_samples() {
        assert_eq!(shapiro_wilk(&[2.0, 2.0, 2.0, 2.0]).unwrap(), ShapiroWilk { n: 4, w: None, p: None });
        assert!(matches!(shapiro_wilk(&[1.0, 2.0]), Err(StatsError::TooFew { .. })));
        assert!(matches!(shapiro_wilk(&[1.0, 2.0, f64::INFINITY]), Err(StatsError::NonFinite { .. })));
    }

    #[test]
    fn normal_looking_sample_is_not_rejected_and_skewed_one_is() {
        let normalish = [-1.28, -0.84, -0.52, -0.25, 0.0, 0.25, 0.52, 0.84, 1.28, 0.1, -0.1, 0.6];
        let r = shapiro_wilk(&normalish).unwrap();
        assert!(r.w.unwrap() > 0.95 && r.p.unwrap() > 0.5, "{r:?}");
        let skewed = [1.0, 1.1, 1.2, 1.1, 1.0, 1.3, 1.2, 9.0, 1.1, 1.0, 1.2, 15.0];
        let r = shapiro_wilk(&skewed).unwrap();
        assert!(r.p.unwrap() < 0.001, "{r:?}");
    }
}
