//! The statistics of the paper's analysis (section 2.7), computed the way SciPy computes them.
//!
//! The paper measures the time to accomplish the task (TAT) of every trial, takes per-subject
//! medians, checks normality with Shapiro-Wilk, runs a Friedman test over blocks, and follows it
//! with pairwise Wilcoxon signed-rank tests (Bonferroni) or Tukey's HSD; results are reported as
//! `M{IQR}`. Each test here reproduces the SciPy function a Python analysis would call
//! (SciPy 1.17.1, the version the fixtures in `core/tests/fixtures/stats/` were made with):
//!
//! | module | SciPy / NumPy |
//! |---|---|
//! | [`describe`] | `numpy.median`, `numpy.percentile(method="linear")` |
//! | [`shapiro`] | `scipy.stats.shapiro` (Royston 1995, AS R94) |
//! | [`friedman`] | `scipy.stats.friedmanchisquare` |
//! | [`wilcoxon`] | `scipy.stats.wilcoxon` (two-sided, `zero_method="wilcox"`, `method="auto"`) |
//! | [`tukey`] | `scipy.stats.tukey_hsd` and `scipy.stats.studentized_range` |
//! | [`distributions`] | `scipy.special.ndtr`, `scipy.stats.chi2.sf` |
//!
//! [`analysis`] turns a trial table ([`TrialRecord`]) into the paper's numbers.
//!
//! Undefined results (a test on constant data, no non-zero differences, too few subjects) are
//! `None`, never NaN, and never a panic. Malformed input (NaN, empty, ragged tables) is a
//! [`StatsError`].

pub mod analysis;
pub mod describe;
pub mod distributions;
pub mod friedman;
pub mod shapiro;
pub mod trial;
pub mod tukey;
pub mod wilcoxon;

pub use analysis::{Analysis, AnalysisParams, analyse};
pub use trial::{ObjectId, TrialRecord};

/// Why a statistic could not be computed from its input.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StatsError {
    /// `what` needs at least `needed` values (or groups), `got` were given.
    TooFew {
        /// What was too short, e.g. "Shapiro-Wilk sample".
        what: &'static str,
        /// Smallest accepted count.
        needed: usize,
        /// Count given.
        got: usize,
    },
    /// A value is NaN or infinite.
    NonFinite {
        /// Which input, e.g. "Friedman table".
        what: &'static str,
        /// Index of the value (row-major for tables).
        index: usize,
    },
    /// Two inputs that must have the same length do not.
    LengthMismatch {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A parameter is outside its domain (e.g. a quantile outside `[0, 1]`).
    BadParameter {
        /// Which parameter and why.
        what: &'static str,
    },
}

impl std::fmt::Display for StatsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooFew { what, needed, got } => write!(f, "{what}: needs at least {needed}, got {got}"),
            Self::NonFinite { what, index } => write!(f, "{what}: value {index} is not finite"),
            Self::LengthMismatch { what, expected, got } => {
                write!(f, "{what}: expected length {expected}, got {got}")
            }
            Self::BadParameter { what } => write!(f, "bad parameter: {what}"),
        }
    }
}

impl std::error::Error for StatsError {}

/// `Err(NonFinite)` naming the first NaN or infinite value.
pub(crate) fn check_finite(what: &'static str, values: &[f64]) -> Result<(), StatsError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(StatsError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Average ranks (1-based) of `values`, ties sharing the mean of their ranks, as
/// `scipy.stats.rankdata(method="average")`; also the sizes of the tie groups (every group,
/// including groups of one). Values must be finite.
pub(crate) fn average_ranks(values: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| values[i].partial_cmp(&values[j]).unwrap_or(std::cmp::Ordering::Equal).then(i.cmp(&j)));
    let mut ranks = vec![0.0; values.len()];
    let mut groups = Vec::new();
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        #[allow(clippy::float_cmp)] // reason: ties are exact equality, as in SciPy's rankdata.
        while end < order.len() && values[order[end]] == values[order[start]] {
            end += 1;
        }
        // Ranks start..end (0-based) share (start + 1 + end) / 2.
        let shared = (start + 1 + end) as f64 / 2.0;
        for &i in &order[start..end] {
            ranks[i] = shared;
        }
        groups.push(end - start);
        start = end;
    }
    (ranks, groups)
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;

    #[test]
    fn average_ranks_share_ties() {
        let (r, g) = average_ranks(&[3.0, 2.0, 1.0, 2.0, 2.0, 2.0, 1.0]);
        assert_eq!(r, vec![7.0, 4.5, 1.5, 4.5, 4.5, 4.5, 1.5]);
        assert_eq!(g, vec![2, 4, 1]);
    }

    #[test]
    fn check_finite_names_the_index() {
        assert_eq!(
            check_finite("x", &[1.0, f64::NAN]),
            Err(StatsError::NonFinite { what: "x", index: 1 })
        );
        assert!(check_finite("x", &[1.0, 2.0]).is_ok());
    }
}
