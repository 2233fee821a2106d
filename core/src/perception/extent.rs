//! Robust extents of points along a direction, for the cylinder's length and the cuboid's
//! edges: the densest run of a histogram, cut at gaps and at stretches of low density.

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
    let (lo, hi) = values.iter().filter(|v| v.is_finite()).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    if max_gap.is_nan() || max_gap <= 0.0 || hi - lo <= 0.5 * max_gap {
        return Some((lo, hi));
    }
    let width = (0.5 * max_gap).max((hi - lo) / MAX_RUN_BINS as f32);
    let bins = (((hi - lo) / width) as usize + 1).min(MAX_RUN_BINS + 1);
    let bin_of = |v: f32| (((v - lo) / width) as usize).min(bins - 1);
    let mut counts = vec![0usize; bins];
    for &v in values.iter().filter(|v| v.is_finite()) {
        counts[bin_of(v)] += 1;
    }
    // The typical count: that of the bin holding the median value (counts sorted ascending,
    // weighted by their points).
    let mut sorted: Vec<usize> = counts.iter().copied().filter(|&c| c > 0).collect();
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
    let mut run: Vec<f32> =
        values.iter().copied().filter(|v| v.is_finite() && (best.0..=best.1).contains(&bin_of(*v))).collect();
    // The ends: the values EDGE_TRIM from each extreme, so that a stray or two in an end bin (up
    // to a bin width past the true end) do not set it. On a surface the end bin holds a whole row
    // of points, so this costs a fraction of the point spacing.
    let k = EDGE_TRIM.min(run.len().saturating_sub(1) / 2);
    let last = run.len().checked_sub(1)?;
    let (_, lo_v, _) = run.select_nth_unstable_by(k, f32::total_cmp);
    let run_lo = *lo_v;
    let (_, hi_v, _) = run.select_nth_unstable_by(last - k, f32::total_cmp);
    let run_hi = *hi_v;
    (run_lo.is_finite() && run_hi.is_finite()).then_some((run_lo, run_hi))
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
}
