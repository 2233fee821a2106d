//! Distribution functions the tests need: the standard normal, the regularised incomplete gamma
//! (hence chi-square) and `ln Γ`. The studentized range is in [`crate::stats::tukey`].
//!
//! Methods (all standard numerical analysis, written for this crate):
//! - `erfc`: for `x < 2.5` the everywhere-positive series
//!   `erf(x) = 2/√π · e^{-x²} · Σ_n 2^n x^{2n+1} / (1·3·…·(2n+1))` (Abramowitz & Stegun 7.1.6);
//!   for `x ≥ 2.5` the continued fraction `erfc(x) = e^{-x²}/√π · 1/(x + (1/2)/(x + 1/(x +
//!   (3/2)/(x + …))))` (A&S 7.1.14) evaluated with the modified Lentz algorithm. Absolute error
//!   about 1e-16, relative error in the upper tail about 1e-15.
//! - `ln Γ`: Lanczos approximation, g = 7, 9 terms (relative error about 1e-15 for x > 0).
//! - `P(a, x)`, `Q(a, x)`: power series for `x < a + 1`, Legendre's continued fraction otherwise
//!   (A&S 6.5.29 and 6.5.31), so each is computed where it does not cancel.

use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// `1/√π`.
const FRAC_1_SQRT_PI: f64 = 0.564_189_583_547_756_3;
/// Where `erfc` switches from the series to the continued fraction: the series' cancellation
/// (`1 - erf`) costs relative precision as `erfc` becomes small, the continued fraction converges
/// slowly near 0; at 2.5 both need about 40 terms.
const ERFC_SERIES_LIMIT: f64 = 2.5;
/// Beyond this `erfc(x) < 1e-300` and is returned as 0 (`e^{-x²}` underflows at about 26.6).
const ERFC_ZERO_BEYOND: f64 = 27.0;
/// Relative size of the last term (or continued-fraction step) at which a series stops:
/// half of f64's epsilon.
const SERIES_TOLERANCE: f64 = 1.1e-16;
/// Iteration cap for series and continued fractions; none of them needs more than a few hundred
/// in the ranges used here, the cap only guarantees termination.
const MAX_ITERATIONS: usize = 10_000;
/// Smallest magnitude the Lentz algorithm lets a denominator take (avoids division by zero).
const LENTZ_TINY: f64 = 1e-300;

/// Lanczos coefficients for g = 7, n = 9 (Godfrey's set, as published with the method).
const LANCZOS_G: f64 = 7.0;
const LANCZOS: [f64; 9] = [
    0.999_999_999_999_809_9,
    676.520_368_121_885_1,
    -1_259.139_216_722_402_8,
    771.323_428_777_653_1,
    -176.615_029_162_140_6,
    12.507_343_278_686_905,
    -0.138_571_095_265_720_12,
    9.984_369_578_019_572e-6,
    1.505_632_735_149_311_6e-7,
];

/// Complementary error function `erfc(x) = 2/√π ∫_x^∞ e^{-t²} dt`; NaN in, NaN out.
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    if x < ERFC_SERIES_LIMIT {
        return 1.0 - erf_series(x);
    }
    if x > ERFC_ZERO_BEYOND {
        return 0.0;
    }
    // f = x + a1/(x + a2/(x + ...)), a_n = n/2, by the modified Lentz method.
    let mut f = x;
    let mut c = x;
    let mut d = 0.0;
    for n in 1..MAX_ITERATIONS {
        let a = n as f64 / 2.0;
        d = x + a * d;
        if d.abs() < LENTZ_TINY {
            d = LENTZ_TINY;
        }
        c = x + a / c;
        if c.abs() < LENTZ_TINY {
            c = LENTZ_TINY;
        }
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < SERIES_TOLERANCE {
            break;
        }
    }
    (-x * x).exp() * FRAC_1_SQRT_PI / f
}

/// Error function `erf(x) = 1 - erfc(x)`.
pub fn erf(x: f64) -> f64 {
    if x.abs() < ERFC_SERIES_LIMIT {
        if x < 0.0 { -erf_series(-x) } else { erf_series(x) }
    } else {
        1.0 - erfc(x)
    }
}

/// Terms of the `erf` series kept: at `x = 2.5` the terms fall below 1e-17 of the sum by
/// `n = 60`, so 80 is a safe bound (the loop stops earlier on the tolerance).
const ERF_SERIES_TERMS: usize = 80;

/// `1/(2n + 1)`, so the series multiplies instead of dividing (it runs in the studentized
/// range's inner loop).
const INV_ODD: [f64; ERF_SERIES_TERMS] = {
    let mut t = [0.0; ERF_SERIES_TERMS];
    let mut n = 0;
    while n < ERF_SERIES_TERMS {
        t[n] = 1.0 / (2 * n + 1) as f64;
        n += 1;
    }
    t
};

/// `erf(x)` for `0 <= x < 2.5` by the positive series (A&S 7.1.6).
fn erf_series(x: f64) -> f64 {
    let two_x2 = 2.0 * x * x;
    let mut term = x;
    let mut sum = x;
    for inv in &INV_ODD[1..] {
        term *= two_x2 * inv;
        sum += term;
        if term < SERIES_TOLERANCE * sum {
            break;
        }
    }
    2.0 * FRAC_1_SQRT_PI * (-x * x).exp() * sum
}

/// Standard normal density `φ(z) = e^{-z²/2}/√(2π)`.
pub fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * PI).sqrt()
}

/// Standard normal distribution function `Φ(z) = P(Z <= z)` (`scipy.special.ndtr`).
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z * FRAC_1_SQRT_2)
}

/// Standard normal survival function `1 - Φ(z)`, accurate in the upper tail.
pub fn normal_sf(z: f64) -> f64 {
    0.5 * erfc(z * FRAC_1_SQRT_2)
}

/// `ln Γ(x)` for `x > 0` (Lanczos); NaN for `x <= 0` or NaN.
pub fn ln_gamma(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return f64::NAN;
    }
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1-x) = π / sin(πx).
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = LANCZOS[0];
    let t = x + LANCZOS_G + 0.5;
    for (i, c) in LANCZOS.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised lower incomplete gamma `P(a, x) = γ(a, x)/Γ(a)`, `a > 0`, `x >= 0`; NaN outside.
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if a.is_nan() || a <= 0.0 || x.is_nan() || x < 0.0 {
        return f64::NAN;
    }
    if x == 0.0 {
        return 0.0;
    }
    if x < a + 1.0 { gamma_p_series(a, x) } else { 1.0 - gamma_q_fraction(a, x) }
}

/// Regularised upper incomplete gamma `Q(a, x) = 1 - P(a, x)`, `a > 0`, `x >= 0`; NaN outside.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if a.is_nan() || a <= 0.0 || x.is_nan() || x < 0.0 {
        return f64::NAN;
    }
    if x == 0.0 {
        return 1.0;
    }
    if x.is_infinite() {
        return 0.0;
    }
    if x < a + 1.0 { 1.0 - gamma_p_series(a, x) } else { gamma_q_fraction(a, x) }
}

/// `e^{-x} x^a / Γ(a)`, the common prefactor of both expansions.
fn gamma_prefactor(a: f64, x: f64) -> f64 {
    (a * x.ln() - x - ln_gamma(a)).exp()
}

/// `P(a, x) = e^{-x} x^a / Γ(a+1) · Σ_n x^n / ((a+1)…(a+n))` (A&S 6.5.29).
fn gamma_p_series(a: f64, x: f64) -> f64 {
    let mut term = 1.0 / a;
    let mut sum = term;
    let mut ap = a;
    for _ in 0..MAX_ITERATIONS {
        ap += 1.0;
        term *= x / ap;
        sum += term;
        if term.abs() < sum.abs() * SERIES_TOLERANCE {
            break;
        }
    }
    sum * gamma_prefactor(a, x)
}

/// `Q(a, x)` by Legendre's continued fraction (A&S 6.5.31), modified Lentz.
fn gamma_q_fraction(a: f64, x: f64) -> f64 {
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / LENTZ_TINY;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..MAX_ITERATIONS {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < LENTZ_TINY {
            d = LENTZ_TINY;
        }
        c = b + an / c;
        if c.abs() < LENTZ_TINY {
            c = LENTZ_TINY;
        }
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < SERIES_TOLERANCE {
            break;
        }
    }
    gamma_prefactor(a, x) * h
}

/// Chi-square survival function `P(X > x)` with `df > 0` degrees of freedom:
/// `Q(df/2, x/2)` (`scipy.stats.chi2.sf`). 1 for `x <= 0`, NaN for NaN or `df <= 0`.
pub fn chi2_sf(x: f64, df: f64) -> f64 {
    if x.is_nan() || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 1.0;
    }
    gamma_q(df / 2.0, x / 2.0)
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;

    #[test]
    fn erfc_known_values() {
        // A&S Table 7.1 and exact identities.
        assert!((erfc(0.0) - 1.0).abs() < 1e-16);
        assert!((erf(0.5) - 0.520_499_877_813_046_5).abs() < 1e-15);
        assert!((erf(1.0) - 0.842_700_792_949_714_9).abs() < 1e-15);
        assert!((erfc(3.0) / 2.209_049_699_858_544e-5 - 1.0).abs() < 1e-13);
        assert!((erfc(-1.0) - 1.842_700_792_949_715).abs() < 1e-15);
        assert!((erfc(2.5) - 4.069_520_174_449_59e-4).abs() < 1e-16);
        // Continuity across the series / continued-fraction switch: the difference over 2e-6
        // is the derivative 2/√π e^{-6.25} times 2e-6.
        let slope = 2.0 * FRAC_1_SQRT_PI * (-6.25f64).exp();
        assert!((erfc(2.499_999) - erfc(2.500_001) - 2e-6 * slope).abs() < 1e-15);
        assert_eq!(erfc(30.0), 0.0);
        assert!(erfc(f64::NAN).is_nan());
    }

    #[test]
    fn ln_gamma_matches_factorials() {
        let mut factorial = 1.0_f64;
        for n in 1..30 {
            assert!((ln_gamma(n as f64) - factorial.ln()).abs() < 1e-12 * factorial.ln().max(1.0), "n={n}");
            factorial *= n as f64;
        }
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-14);
        assert!(ln_gamma(0.0).is_nan());
    }

    #[test]
    fn chi2_sf_closed_forms() {
        // df = 2: sf = e^{-x/2}; df = 1: sf = erfc(sqrt(x/2)).
        for x in [0.1, 1.0, 5.0, 20.0, 80.0] {
            assert!((chi2_sf(x, 2.0) / (-x / 2.0).exp() - 1.0).abs() < 1e-13, "x={x}");
            assert!((chi2_sf(x, 1.0) / erfc((x / 2.0).sqrt()) - 1.0).abs() < 1e-12, "x={x}");
        }
        assert_eq!(chi2_sf(-1.0, 3.0), 1.0);
        assert!(chi2_sf(1.0, 0.0).is_nan());
        assert!((gamma_p(3.0, 2.0) + gamma_q(3.0, 2.0) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn normal_pdf_integrates_to_one() {
        // Trapezoid on [-9, 9], step 0.05 (spectrally accurate for the Gaussian).
        let h = 0.05;
        let total: f64 = (0..=360).map(|i| h * normal_pdf(-9.0 + i as f64 * h)).sum();
        assert!((total - 1.0).abs() < 1e-14, "{total}");
        assert!((normal_cdf(1.3) + normal_sf(1.3) - 1.0).abs() < 1e-16);
    }
}
