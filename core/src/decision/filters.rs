//! Smoothing of the decision stream (paper 2.4): "a moving average filter with a window size of
//! 20 samples, for the control variables x1 and x2, and majority voting window of 10 samples
//! for the grasp type x3".
//!
//! - [`MovingAverage`]: the mean of the last `n` samples (grasp size).
//! - [`LineAverage`]: the mean of the last `n` wrist angles taken as *lines* (period pi): each
//!   angle `a` becomes the unit vector `(cos 2a, sin 2a)`, the vectors are summed, and the mean
//!   is half the angle of the sum (the circular mean of axial data, Mardia & Jupp 2000, 9.3).
//!   A direction is a line, so wrist angles `a` and `a + pi` are the same grasp: two samples
//!   at +88 deg and -88 deg (4 deg apart as lines) average to 90 deg, not to 0 as a plain mean
//!   would. The filter averages [`GraspDecision::wrist_required_rad`] (the angle before
//!   clamping) and brings the mean back into the range with
//!   [`super::direction::wrist_from_line`], keeping to the previous end of the range while the
//!   mean lies in the unreachable gap.
//! - [`MajorityVote`]: the most frequent of the last `n` values; on a tie the previous winner is
//!   kept (and, if it is not among the tied values, the tied value voted most recently wins).
//!
//! Every filter keeps its samples with their timestamps and shows them through `samples()`.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::GraspDecision;
use super::direction::wrist_from_line;
use crate::frames::WristRange;
use crate::hand::GraspType;
use crate::time::Timestamp;

/// Window sizes of the decision filters. A window of 0 is treated as 1 (no smoothing).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct FilterParams {
    /// Moving-average window of the wrist reference, samples. Default 20 (paper 2.4).
    pub wrist_window: usize,
    /// Moving-average window of the grasp size, samples. Default 20 (paper 2.4).
    pub size_window: usize,
    /// Majority-vote window of the grasp type, samples. Default 10 (paper 2.4).
    pub type_window: usize,
}

impl Default for FilterParams {
    fn default() -> Self {
        Self { wrist_window: 20, size_window: 20, type_window: 10 }
    }
}

/// The last `window` timestamped samples, oldest first: the buffer every filter here keeps
/// (and shows through `samples()`). A window of 0 acts as 1.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleWindow<T> {
    window: usize,
    buf: VecDeque<(Timestamp, T)>,
}

impl<T: Copy> SampleWindow<T> {
    /// An empty window holding at most `window` samples (at least 1).
    pub fn new(window: usize) -> Self {
        Self { window: window.max(1), buf: VecDeque::with_capacity(window.max(1)) }
    }

    /// Adds a sample, evicting the oldest ones beyond the window.
    pub fn push(&mut self, t: Timestamp, v: T) {
        self.buf.push_back((t, v));
        while self.buf.len() > self.window {
            self.buf.pop_front();
        }
    }

    /// The samples held, oldest first.
    pub fn samples(&self) -> impl ExactSizeIterator<Item = (Timestamp, T)> + '_ {
        self.buf.iter().copied()
    }

    /// The values held, oldest first.
    pub fn values(&self) -> impl ExactSizeIterator<Item = T> + '_ {
        self.buf.iter().map(|&(_, v)| v)
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// True when no sample is held.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// The window size.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Forgets all samples.
    pub fn clear(&mut self) {
        self.buf.clear();
    }
}

/// Mean of the last `window` finite samples.
#[derive(Clone, Debug, PartialEq)]
pub struct MovingAverage {
    buf: SampleWindow<f32>,
}

impl MovingAverage {
    /// An empty filter; a window of 0 acts as 1.
    pub fn new(window: usize) -> Self {
        Self { buf: SampleWindow::new(window) }
    }

    /// Adds a sample (a non-finite one is ignored) and returns the mean, `None` while empty.
    pub fn push(&mut self, t: Timestamp, v: f32) -> Option<f32> {
        if v.is_finite() {
            self.buf.push(t, v);
        }
        self.mean()
    }

    /// The mean of the samples held, `None` when empty.
    pub fn mean(&self) -> Option<f32> {
        if self.buf.is_empty() {
            return None;
        }
        let sum: f64 = self.buf.values().map(f64::from).sum();
        Some((sum / self.buf.len() as f64) as f32)
    }

    /// The samples held, oldest first, with their timestamps.
    pub fn samples(&self) -> impl ExactSizeIterator<Item = (Timestamp, f32)> + '_ {
        self.buf.samples()
    }

    /// The window size.
    pub fn window(&self) -> usize {
        self.buf.window()
    }

    /// Forgets all samples.
    pub fn clear(&mut self) {
        self.buf.clear();
    }
}

/// Mean of the last `window` angles taken as lines (period pi), radians; see the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct LineAverage {
    buf: SampleWindow<f32>,
}

/// Below this mean resultant length the samples point every way and have no mean line: with
/// `f32` sums of at most a few hundred unit vectors the rounding error is about 1e-6.
const MIN_RESULTANT: f64 = 1e-4;

impl LineAverage {
    /// An empty filter; a window of 0 acts as 1.
    pub fn new(window: usize) -> Self {
        Self { buf: SampleWindow::new(window) }
    }

    /// Adds an angle (a non-finite one is ignored) and returns the mean line angle in
    /// `[-pi/2, pi/2)`, `None` while empty or when the samples cancel out.
    pub fn push(&mut self, t: Timestamp, angle_rad: f32) -> Option<f32> {
        if angle_rad.is_finite() {
            self.buf.push(t, angle_rad);
        }
        self.mean()
    }

    fn resultant(&self) -> (f64, f64) {
        self.buf.values().fold((0.0, 0.0), |(c, s), a| {
            let a2 = 2.0 * f64::from(a);
            (c + a2.cos(), s + a2.sin())
        })
    }

    /// The mean line angle in `[-pi/2, pi/2)`, `None` when empty or when the samples cancel.
    pub fn mean(&self) -> Option<f32> {
        if self.buf.is_empty() {
            return None;
        }
        let (c, s) = self.resultant();
        let n = self.buf.len() as f64;
        if (c * c + s * s).sqrt() / n < MIN_RESULTANT {
            return None;
        }
        Some(super::direction::wrap_line((0.5 * s.atan2(c)) as f32))
    }

    /// Mean resultant length in `[0, 1]`: 1 when all samples are the same line, 0 when they
    /// cancel (a spread measure for display).
    pub fn concentration(&self) -> f32 {
        if self.buf.is_empty() {
            return 0.0;
        }
        let (c, s) = self.resultant();
        ((c * c + s * s).sqrt() / self.buf.len() as f64) as f32
    }

    /// The samples held, oldest first, with their timestamps.
    pub fn samples(&self) -> impl ExactSizeIterator<Item = (Timestamp, f32)> + '_ {
        self.buf.samples()
    }

    /// The window size.
    pub fn window(&self) -> usize {
        self.buf.window()
    }

    /// Forgets all samples.
    pub fn clear(&mut self) {
        self.buf.clear();
    }
}

/// The result of a majority vote.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Vote<T> {
    /// The winning value.
    pub winner: T,
    /// Votes for the winner.
    pub votes: usize,
    /// Votes for the winner minus votes for the strongest other value (0 on a kept tie).
    pub margin: usize,
    /// Samples in the window.
    pub total: usize,
}

/// Majority vote over the last `window` values, ties kept by the previous winner.
#[derive(Clone, Debug, PartialEq)]
pub struct MajorityVote<T> {
    buf: SampleWindow<T>,
    previous: Option<T>,
}

impl<T: Copy + PartialEq> MajorityVote<T> {
    /// An empty vote; a window of 0 acts as 1.
    pub fn new(window: usize) -> Self {
        Self { buf: SampleWindow::new(window), previous: None }
    }

    /// Adds a value and returns the vote.
    pub fn push(&mut self, t: Timestamp, v: T) -> Vote<T> {
        self.buf.push(t, v);
        // Distinct values with their counts and the index of their latest vote.
        let mut tally: Vec<(T, usize, usize)> = Vec::new();
        for (i, x) in self.buf.values().enumerate() {
            match tally.iter_mut().find(|(y, _, _)| *y == x) {
                Some(entry) => {
                    entry.1 += 1;
                    entry.2 = i;
                }
                None => tally.push((x, 1, i)),
            }
        }
        let best = tally.iter().map(|e| e.1).max().unwrap_or(0);
        let tied: Vec<&(T, usize, usize)> = tally.iter().filter(|e| e.1 == best).collect();
        let winner = match self.previous.filter(|p| tied.iter().any(|e| e.0 == *p)) {
            Some(p) => p,
            None => tied.iter().max_by_key(|e| e.2).map_or(v, |e| e.0),
        };
        let runner_up = tally.iter().filter(|e| e.0 != winner).map(|e| e.1).max().unwrap_or(0);
        self.previous = Some(winner);
        Vote { winner, votes: best, margin: best - runner_up, total: self.buf.len() }
    }

    /// The last winner, `None` before the first vote.
    pub fn winner(&self) -> Option<T> {
        self.previous
    }

    /// The values held, oldest first, with their timestamps.
    pub fn samples(&self) -> impl ExactSizeIterator<Item = (Timestamp, T)> + '_ {
        self.buf.samples()
    }

    /// The window size.
    pub fn window(&self) -> usize {
        self.buf.window()
    }

    /// Forgets all values and the previous winner.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.previous = None;
    }
}

/// The smoothed reference configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilteredDecision {
    /// The timestamp passed with the newest decision.
    pub timestamp: Timestamp,
    /// The majority grasp type.
    pub grasp_type: GraspType,
    /// The vote behind it.
    pub vote: Vote<GraspType>,
    /// The mean grasp size, clamped to the voted type's aperture, millimetres.
    pub size_mm: f32,
    /// The mean wrist reference inside the range, radians.
    pub wrist_rad: f32,
    /// True when the mean wrist line lay outside the range.
    pub wrist_clamped: bool,
    /// How well the wrist samples agree (mean resultant length, 0..1).
    pub wrist_concentration: f32,
}

/// The paper's three filters on a stream of [`GraspDecision`]s.
#[derive(Clone, Debug, PartialEq)]
pub struct DecisionFilter {
    range: WristRange,
    wrist: LineAverage,
    size: MovingAverage,
    grasp: MajorityVote<GraspType>,
    last: Option<FilteredDecision>,
}

impl DecisionFilter {
    /// Empty filters with the given windows; `range` brings the mean wrist back into range.
    pub fn new(params: FilterParams, range: WristRange) -> Self {
        Self {
            range,
            wrist: LineAverage::new(params.wrist_window),
            size: MovingAverage::new(params.size_window),
            grasp: MajorityVote::new(params.type_window),
            last: None,
        }
    }

    /// Adds a decision taken at `timestamp` and returns the smoothed reference.
    pub fn push(&mut self, timestamp: Timestamp, decision: &GraspDecision) -> FilteredDecision {
        let vote = self.grasp.push(timestamp, decision.grasp_type);
        let size = self.size.push(timestamp, decision.size_mm).unwrap_or(decision.size_mm);
        let previous_wrist = self.last.map(|l| l.wrist_rad);
        let (wrist_rad, wrist_clamped) = match self.wrist.push(timestamp, decision.wrist_required_rad) {
            Some(line) => {
                let (w, _, clamped) = wrist_from_line(line, &self.range, previous_wrist);
                (w, clamped)
            }
            // The samples cancel out: hold the previous reference (or take the newest sample).
            None => (previous_wrist.unwrap_or(decision.wrist_rad), false),
        };
        let max_mm = vote.winner.max_aperture_mm();
        let out = FilteredDecision {
            timestamp,
            grasp_type: vote.winner,
            vote,
            size_mm: if size.is_finite() { size.clamp(0.0, max_mm) } else { max_mm },
            wrist_rad,
            wrist_clamped,
            wrist_concentration: self.wrist.concentration(),
        };
        self.last = Some(out);
        out
    }

    /// The last output, `None` before the first decision.
    pub fn last(&self) -> Option<FilteredDecision> {
        self.last
    }

    /// The wrist filter (for display).
    pub fn wrist(&self) -> &LineAverage {
        &self.wrist
    }

    /// The size filter (for display).
    pub fn size(&self) -> &MovingAverage {
        &self.size
    }

    /// The grasp-type vote (for display).
    pub fn grasp(&self) -> &MajorityVote<GraspType> {
        &self.grasp
    }

    /// Forgets everything (a new target).
    pub fn reset(&mut self) {
        self.wrist.clear();
        self.size.clear();
        self.grasp.clear();
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::UnitVec3;
    use crate::shapes::ModelKind;

    fn t(i: u64) -> Timestamp {
        Timestamp::from_ns(i * 10_000_000)
    }

    fn deg(d: f32) -> f32 {
        d.to_radians()
    }

    fn decision(grasp_type: GraspType, size_mm: f32, wrist_required_deg: f32) -> GraspDecision {
        let range = WristRange::default();
        let (w, req, clamped) = wrist_from_line(deg(wrist_required_deg), &range, None);
        GraspDecision {
            model: ModelKind::Cylinder,
            grasp_type,
            grasp_dim_m: (size_mm - 30.0) * 0.001,
            length_m: None,
            approach: None,
            size_mm,
            size_clamped: false,
            wrist_rad: w,
            wrist_required_rad: req,
            wrist_flipped: false,
            wrist_clamped: clamped,
            direction_socket: UnitVec3::X,
            direction_source: super::super::DirectionSource::CylinderAxis,
            path: Vec::new(),
            fallbacks: Vec::new(),
        }
    }

    #[test]
    fn moving_average_keeps_its_window() {
        let mut f = MovingAverage::new(3);
        assert_eq!(f.mean(), None);
        for (i, v) in [1.0, 2.0, 3.0, 4.0, 5.0].into_iter().enumerate() {
            f.push(t(i as u64), v);
        }
        assert_eq!(f.samples().count(), 3);
        assert!((f.mean().unwrap() - 4.0).abs() < 1e-6);
        assert_eq!(f.samples().next(), Some((t(2), 3.0)));
        // NaN is ignored.
        assert!((f.push(t(9), f32::NAN).unwrap() - 4.0).abs() < 1e-6);
        // A zero window acts as one.
        let mut one = MovingAverage::new(0);
        one.push(t(0), 1.0);
        assert!((one.push(t(1), 7.0).unwrap() - 7.0).abs() < 1e-6);
    }

    #[test]
    fn default_windows_are_the_papers() {
        let f = DecisionFilter::new(FilterParams::default(), WristRange::default());
        assert_eq!(f.wrist().window(), 20);
        assert_eq!(f.size().window(), 20);
        assert_eq!(f.grasp().window(), 10);
    }

    #[test]
    fn line_average_does_not_average_a_flip_to_zero() {
        let mut f = LineAverage::new(20);
        for i in 0..20 {
            f.push(t(i), if i % 2 == 0 { deg(88.0) } else { deg(-88.0) });
        }
        let m = f.mean().unwrap();
        // -90 and +90 are the same line; the mean lies there, not at 0.
        assert!((m.abs() - deg(90.0)).abs() < 1e-4, "mean {} deg", m.to_degrees());
        assert!(f.concentration() > 0.99);
        // Perpendicular lines cancel out.
        let mut g = LineAverage::new(2);
        g.push(t(0), 0.0);
        assert_eq!(g.push(t(1), deg(90.0)), None);
    }

    #[test]
    fn majority_vote_with_ties_keeps_the_previous_winner() {
        let mut v = MajorityVote::new(4);
        assert_eq!(v.push(t(0), GraspType::Palmar).winner, GraspType::Palmar);
        let tie = v.push(t(1), GraspType::Lateral);
        assert_eq!(tie.winner, GraspType::Palmar);
        assert_eq!(tie.margin, 0);
        let lat = v.push(t(2), GraspType::Lateral);
        assert_eq!(lat.winner, GraspType::Lateral);
        assert_eq!((lat.votes, lat.margin, lat.total), (2, 1, 3));
        // 2 palmar, 2 lateral: tie, lateral (the previous winner) stays.
        let tie = v.push(t(3), GraspType::Palmar);
        assert_eq!(tie.winner, GraspType::Lateral);
        // Window full, the oldest palmar drops out: [L, L, P, P] is still a tie.
        let tie = v.push(t(4), GraspType::Palmar);
        assert_eq!(v.samples().count(), 4);
        assert_eq!(tie.winner, GraspType::Lateral);
        // [L, P, P, P]: palmar by two.
        let p = v.push(t(5), GraspType::Palmar);
        assert_eq!(p.winner, GraspType::Palmar);
        assert_eq!((p.votes, p.margin), (3, 2));
    }

    #[test]
    fn majority_tie_without_the_previous_winner_goes_to_the_latest() {
        let mut v = MajorityVote::new(2);
        v.push(t(0), 1u8);
        v.push(t(1), 1u8);
        // Window [1, 2]: tie, 1 is the previous winner.
        assert_eq!(v.push(t(2), 2u8).winner, 1);
        // Window [2, 3]: tie between 2 and 3, previous (1) absent: latest (3) wins.
        assert_eq!(v.push(t(3), 3u8).winner, 3);
    }

    #[test]
    fn ten_sample_vote_needs_a_majority_to_switch() {
        let mut f = DecisionFilter::new(FilterParams::default(), WristRange::default());
        for i in 0..10 {
            f.push(t(i), &decision(GraspType::Palmar, 80.0, 0.0));
        }
        // Five lateral decisions make a 5:5 tie: palmar stays.
        let mut out = None;
        for i in 10..15 {
            out = Some(f.push(t(i), &decision(GraspType::Lateral, 60.0, 90.0)));
        }
        assert_eq!(out.unwrap().grasp_type, GraspType::Palmar);
        assert_eq!(out.unwrap().vote.margin, 0);
        let sixth = f.push(t(15), &decision(GraspType::Lateral, 60.0, 90.0));
        assert_eq!(sixth.grasp_type, GraspType::Lateral);
        // The size is the 20-sample mean clamped to the lateral aperture.
        let expected: f32 = (10.0 * 80.0 + 6.0 * 60.0) / 16.0;
        assert!((sixth.size_mm - expected.min(70.0)).abs() < 1e-3);
    }

    #[test]
    fn filter_wrist_averages_across_the_gap() {
        let mut f = DecisionFilter::new(FilterParams::default(), WristRange::default());
        // Samples just either side of the middle of the unreachable gap (100 deg): as lines
        // they are 2 deg apart. A plain mean of the clamped references (+90, -70) would give
        // +10 deg, the wrong way round.
        let mut out = None;
        for i in 0..20 {
            let req = if i % 2 == 0 { 99.0 } else { 101.0 };
            out = Some(f.push(t(i), &decision(GraspType::Palmar, 80.0, req)));
        }
        let out = out.unwrap();
        assert!(out.wrist_clamped);
        assert!(
            (out.wrist_rad - deg(90.0)).abs() < 1e-4 || (out.wrist_rad + deg(70.0)).abs() < 1e-4,
            "{}",
            out.wrist_rad.to_degrees()
        );
        // Reachable samples average normally.
        let mut g = DecisionFilter::new(FilterParams::default(), WristRange::default());
        g.push(t(0), &decision(GraspType::Palmar, 80.0, 10.0));
        let o = g.push(t(1), &decision(GraspType::Palmar, 80.0, 30.0));
        assert!((o.wrist_rad - deg(20.0)).abs() < 1e-4);
    }

    #[test]
    fn filter_wrist_sticks_to_its_end_of_the_range_in_the_gap() {
        let mut f = DecisionFilter::new(
            FilterParams { wrist_window: 1, size_window: 1, type_window: 1 },
            WristRange::default(),
        );
        // Approach the gap from the pronation side, then wander past its middle.
        for (i, req) in [85.0f32, 92.0, 98.0, 102.0, 105.0].into_iter().enumerate() {
            let o = f.push(t(i as u64), &decision(GraspType::Palmar, 80.0, req));
            assert!((o.wrist_rad - deg(85f32.max(req.min(90.0)))).abs() < 1e-4, "req {req}");
        }
        // Once the line is reachable again on the supination side, it is followed.
        let o = f.push(t(9), &decision(GraspType::Palmar, 80.0, 112.0));
        assert!((o.wrist_rad - deg(-68.0)).abs() < 1e-4);
    }
}
