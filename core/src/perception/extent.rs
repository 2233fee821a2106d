//! Robust extents of points along a direction, for the cylinder's length and the cuboid's
//! edges: the densest run of a histogram, cut at gaps and at stretches of low density.

use super::collect_reserved;

/// Most histogram bins [`dense_run`] uses; beyond, the bins are widened.
const MAX_RUN_BINS: usize = 4096;

/// Values left out at each end of a run (module docs of [`dense_run`]): the robustness test's
/// scattered outliers put one or two points in a face's plane within a bin of its edge.
const EDGE_TRIM: usize = 2;

/// The interval `(lo, hi)` of the most populated run of `values` where the values are dense.
///
/// A histogram of bins `max_gap / 2` wide is made; a bin counts as *dense* when it holds at
/// least `min_density_fraction` of the typical bin count (the count of the bin holding the
/// median value, so that many sparse bins of strays do not lower it). A run continues over at
/// most one bin that is not dense, so a gap of more than `max_gap` always splits it. The run's
/// ends are its third-smallest and third-largest values (two strays in an end bin do not count).
/// With `min_density_fraction = 0` every non-empty bin is dense. `None` for no finite values.
pub fn dense_run(values: &[f32], max_gap: f32, min_density_fraction: f32) -> Option<(f32, f32)> {
    let (lo, hi) = finite_range(values);
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    if max_gap.is_nan() || max_gap <= 0.0 || hi - lo <= 0.5 * max_gap {
        return Some((lo, hi));
    }
    let width = (0.5 * max_gap).max((hi - lo) / MAX_RUN_BINS as f32);
    let bins = (((hi - lo) / width) as usize + 1).min(MAX_RUN_BINS + 1);
    let bin_of = |v: f32| (((v - lo) / width) as usize).min(bins - 1);
    // The bin of every value (`usize::MAX` when not finite), made once for the counts and the run.
    let value_bins: Vec<usize> = values.iter().map(|&v| if v.is_finite() { bin_of(v) } else { usize::MAX }).collect();
    let mut counts = vec![0usize; bins];
    for &b in value_bins.iter().filter(|&&b| b != usize::MAX) {
        counts[b] += 1;
    }
    // The typical count: that of the bin holding the median value (counts sorted ascending,
    // weighted by their points).
    let mut sorted: Vec<usize> = collect_reserved(counts.iter().copied().filter(|&c| c > 0));
    sorted.sort_unstable();
    let total: usize = sorted.iter().sum();
    let mut seen = 0usize;
    let typical = sorted
        .iter()
        .find(|&&c| {
            seen += c;
            2 * seen >= total
        })
        .copied()
        .unwrap_or(0);
    let needed = ((min_density_fraction.max(0.0) * typical as f32).ceil() as usize).max(1);
    // Runs of dense bins separated by at most one bin that is not.
    let (mut best, mut best_count) = ((0usize, 0usize), 0usize);
    let mut start: Option<usize> = None;
    let mut run_count = 0usize;
    let mut last_dense = 0usize;
    for (b, &c) in counts.iter().enumerate() {
        if c < needed {
            continue;
        }
        match start {
            Some(_) if b - last_dense <= 2 => run_count += c,
            _ => {
                start = Some(b);
                run_count = c;
            }
        }
        last_dense = b;
        if run_count > best_count {
            best_count = run_count;
            best = (start.unwrap_or(b), b);
        }
    }
    // The ends: the values EDGE_TRIM from each extreme, so that a stray or two in an end bin (up
    // to a bin width past the true end) do not set it. On a surface the end bin holds a whole row
    // of points, so this costs a fraction of the point spacing. They are the k-th smallest and
    // largest of the run's values in `f32::total_cmp` order, kept in one pass as the k + 1
    // smallest and largest so far (callgrind: a third of the instructions of two selections).
    let len: usize = counts[best.0..=best.1].iter().sum();
    let k = EDGE_TRIM.min(len.checked_sub(1)? / 2);
    let mut smallest = [f32::INFINITY; EDGE_TRIM + 1];
    let mut largest = [f32::NEG_INFINITY; EDGE_TRIM + 1];
    for (&v, &b) in values.iter().zip(&value_bins) {
        if (best.0..=best.1).contains(&b) {
            keep_extreme(&mut smallest, v, std::cmp::Ordering::Less);
            keep_extreme(&mut largest, v, std::cmp::Ordering::Greater);
        }
    }
    let (run_lo, run_hi) = (smallest[k], largest[k]);
    (run_lo.is_finite() && run_hi.is_finite()).then_some((run_lo, run_hi))
}

/// Inserts `v` into `kept`, the values that come first in `f32::total_cmp` order when `first` is
/// `Less` (the smallest, ascending) or last when `Greater` (the largest, descending), keeping
/// its length: the last one drops out.
fn keep_extreme(kept: &mut [f32], v: f32, first: std::cmp::Ordering) {
    let Some(&last) = kept.last() else { return };
    if v.total_cmp(&last) != first {
        return;
    }
    let mut i = kept.len() - 1;
    while i > 0 && v.total_cmp(&kept[i - 1]) == first {
        kept[i] = kept[i - 1];
        i -= 1;
    }
    kept[i] = v;
}

/// Lanes of [`finite_range`]'s running minima and maxima.
const RANGE_LANES: usize = 8;

/// The smallest and largest finite value (`(inf, -inf)` when there is none). The minima and
/// maxima run in independent lanes with plain comparisons: a single running `f32::min`, with
/// its NaN handling, was a chain through memory that took 40 % of [`dense_run`]'s time.
fn finite_range(values: &[f32]) -> (f32, f32) {
    let mut lo = [f32::INFINITY; RANGE_LANES];
    let mut hi = [f32::NEG_INFINITY; RANGE_LANES];
    let mut chunks = values.chunks_exact(RANGE_LANES);
    let mut take = |lanes: &[f32]| {
        for ((l, h), &v) in lo.iter_mut().zip(hi.iter_mut()).zip(lanes) {
            let finite = v.is_finite();
            *l = if finite && v < *l { v } else { *l };
            *h = if finite && v > *h { v } else { *h };
        }
    };
    for chunk in &mut chunks {
        take(chunk);
    }
    take(chunks.remainder());
    let lo = lo.into_iter().fold(f32::INFINITY, |a, b| if b < a { b } else { a });
    let hi = hi.into_iter().fold(f32::NEG_INFINITY, |a, b| if b > a { b } else { a });
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_strays_are_cut_at_gaps() {
        let mut v: Vec<f32> = (0..100).map(|i| i as f32 * 0.001).collect();
        v.extend([0.5, 0.51, -0.3]);
        assert_eq!(dense_run(&v, 0.008, 0.0), Some((2.0 * 0.001, 97.0 * 0.001)));
        // Small gaps do not split.
        let gappy: Vec<f32> = (0..50).map(|i| i as f32 * 0.003).collect();
        assert_eq!(dense_run(&gappy, 0.008, 0.0), Some((2.0 * 0.003, 47.0 * 0.003)));
        // Two strays within the end bin do not move the end.
        let mut strays: Vec<f32> = (0..100).map(|i| (i % 10) as f32 * 0.001).collect();
        strays.extend([0.0125, 0.013]);
        let (_, hi) = dense_run(&strays, 0.008, 0.0).unwrap();
        assert!((hi - 0.009).abs() < 1e-6, "hi {hi}");
        assert_eq!(dense_run(&[f32::NAN], 0.008, 0.25), None);
        assert_eq!(dense_run(&[0.2], 0.008, 0.25), Some((0.2, 0.2)));
    }

    #[test]
    fn finite_range_skips_nan_and_infinities_in_every_lane() {
        let mut rng = crate::rng::SeededRng::new(3);
        for len in [0usize, 1, 7, 8, 9, 31, 200] {
            let v: Vec<f32> = (0..len)
                .map(|i| match i % 11 {
                    3 => f32::NAN,
                    5 => f32::INFINITY,
                    7 => f32::NEG_INFINITY,
                    _ => rng.uniform_range(-1.0, 1.0) as f32,
                })
                .collect();
            let finite: Vec<f32> = v.iter().copied().filter(|x| x.is_finite()).collect();
            let expected = finite.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
            assert_eq!(finite_range(&v), expected, "{len} values");
        }
    }

    #[test]
    fn a_thin_tail_is_cut_at_low_density() {
        // A dense block of 20 values per millimetre over 50 mm, then a continuous tail of one
        // value per millimetre over 20 mm (no gap at all).
        let mut v = Vec::new();
        for i in 0..1000 {
            v.push(i as f32 * 0.00005);
        }
        for i in 0..20 {
            v.push(0.05 + i as f32 * 0.001);
        }
        let (lo, hi) = dense_run(&v, 0.008, 0.25).unwrap();
        assert!(lo.abs() < 1.5e-4 && (hi - 0.05).abs() < 0.0011, "({lo}, {hi})");
        // Without the density test the tail is kept (but for its last two values).
        let (_, hi) = dense_run(&v, 0.008, 0.0).unwrap();
        assert!((hi - 0.067).abs() < 1e-6, "hi {hi}");
    }

    #[test]
    fn the_kept_extremes_are_those_of_a_sort() {
        let mut rng = crate::rng::SeededRng::new(5);
        for len in 0..12usize {
            let v: Vec<f32> = (0..len).map(|_| rng.uniform_range(-1.0, 1.0) as f32).collect();
            let mut sorted = v.clone();
            sorted.sort_by(f32::total_cmp);
            let mut smallest = [f32::INFINITY; EDGE_TRIM + 1];
            let mut largest = [f32::NEG_INFINITY; EDGE_TRIM + 1];
            for &x in &v {
                keep_extreme(&mut smallest, x, std::cmp::Ordering::Less);
                keep_extreme(&mut largest, x, std::cmp::Ordering::Greater);
            }
            for k in 0..(EDGE_TRIM + 1).min(len) {
                assert_eq!(smallest[k].to_bits(), sorted[k].to_bits(), "{len} values, {k}-th smallest");
                assert_eq!(largest[k].to_bits(), sorted[len - 1 - k].to_bits(), "{len} values, {k}-th largest");
            }
        }
        // Runs of one to five values: the ends move in from the extremes as the run grows.
        // (A gap of 1.5 mm: the 1 mm steps take the histogram path, in one run.)
        let ends = |n: usize| dense_run(&(0..n).map(|i| i as f32 * 0.001).collect::<Vec<_>>(), 0.0015, 0.0);
        assert_eq!(ends(1), Some((0.0, 0.0)));
        assert_eq!(ends(2), Some((0.0, 0.001)));
        assert_eq!(ends(3), Some((0.001, 0.001)));
        assert_eq!(ends(5), Some((0.002, 0.002)));
    }
}
