//! RANSAC for the primitive fits (paper 2.3: "the Random Sample Consensus (RANSAC) (Fischler and
//! Bolles, 1981) algorithm is used to [...] fit each of the three pre-defined geometric primitive
//! models").
//!
//! Three parts are kept apart, as in kornia-rs's RANSAC:
//! - an [`Estimator`] turns a minimal sample into candidate models, measures the distance of a
//!   point to a model, and refines a model on its inliers;
//! - a [`Sampler`] draws minimal samples with the injected [`SeededRng`] ([`UniformSampler`]);
//! - a [`Scoring`] turns distances into a cost: [`Msac`] (truncated quadratic, Torr & Zisserman
//!   2000, eq. 7) or [`InlierCount`] (plain RANSAC). Scores use distances only, never normal
//!   angles.
//!
//! The loop ([`run_ransac`]):
//! 1. A fixed random *preview* subset of at most [`RansacParams::preview_points`] points is drawn
//!    once. Every hypothesis is scored on it first, with the bail-out test of Capel (2005): the
//!    sum stops with the block of points in which it exceeds the worst of the kept finalists.
//!    This is the "score on a random subset first" idea of preemptive RANSAC (Nister 2005) with
//!    a fixed subset size.
//! 2. The number of iterations adapts to the best preview inlier ratio `w`:
//!    `N = log(1 - p) / log(1 - w^s)` (Hartley & Zisserman 2004, eq. 4.18), `p` =
//!    [`RansacParams::confidence`], `s` = sample size, clamped to
//!    `[min_iterations, max_iterations]`. The count is of the draws that gave a model: a sample
//!    the estimator rejects as degenerate (its pre-tests: parallel normals, a radius out of range)
//!    is drawn again, as in OpenCV's RANSAC, and only the cap `max_iterations` counts every draw.
//!    A rejected sample is not an all-inlier sample the formula could count on: where most draws
//!    are rejected (a small cap seen from 0.16 m, whose top disc's normals lie along the axis),
//!    counting them stopped the cylinder search after 15 draws with a model of 52 % inliers; the
//!    right one explains 99 %.
//!    A hypothesis is also dropped from the preview once its inlier count falls more than three
//!    standard deviations (binomial) below the best inlier rate so far, checked every 16 points
//!    (the statistical bail-out of Capel 2005).
//! 3. The best [`RansacParams::finalists`] hypotheses of the preview are scored on a larger
//!    random verification subset ([`RansacParams::verify_points`]); the best is refined on its
//!    inliers ([`Estimator::refine`], LO-RANSAC, Chum, Matas & Kittler 2003) for up to
//!    [`RansacParams::local_optimisation_rounds`] rounds with a shrinking inlier threshold (until
//!    the cost stops falling), keeping a refinement only when it lowers the cost there; the
//!    final model is scored once on all points. The residuals on the verification subset are
//!    kept from each scoring for the next round's inlier selection (one pass per round, not two).
//!
//! The hot loop does not allocate: the preview, the finalists and the sample live in buffers
//! made before it. The verification subset's points (the preview is its start) are copied once
//! into blocks of [`LANES`] points, one array per axis, and every hypothesis and finalist gets its
//! residuals there a block at a time ([`Estimator::block_residuals_m`], the same values as one
//! [`Estimator::residual_m`] per point), which the estimators' arithmetic does in SIMD registers;
//! the costs are still summed point by point, in order. `dorsal bench --frames 4 --repeat 10`, 3
//! alternated pairs on the 2-core machine: fit stage median 0.719-0.725 -> 0.681-0.685 ms;
//! `perceive` 881.1 -> 867.0 M instructions (callgrind, `dorsal bench --frames 2`, 52 frames),
//! the same models. The preview's costs are made a block at a time too (MSAC's division four to a
//! register), and its two bail-out tests are applied at the end of each block instead of after
//! each point: costs are never negative, so the sum passes the bar within a block exactly when
//! it has passed it at the block's end, and the statistical checks fall on block ends; the same
//! hypotheses bail out. Fit stage 0.628-0.638 -> 0.607-0.612 ms (`--frames 4 --repeat 10`, 3
//! pairs; session 17, loops aligned). (Costs a block at a time with the tests still after each
//! point, preview and verification subset, had been slower: fit 0.687-0.698 ms, session 16.)

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::collect_reserved;
use crate::rng::SeededRng;

/// Largest minimal sample any estimator may ask for.
pub const MAX_SAMPLE_SIZE: usize = 4;

/// Most candidate models one minimal sample may give.
pub const MAX_CANDIDATES: usize = 4;

/// Most finalists kept from the preview.
pub const MAX_FINALISTS: usize = 8;

/// Draws before a sampler gives up finding distinct indices (only reachable with a pool of
/// repeated indices; a pool of distinct indices at least as long as the sample always succeeds
/// long before this).
const MAX_DISTINCT_DRAWS: usize = 64;

/// Points and their unit normals, same length. Points are finite (the caller filters them);
/// a normal may be NaN when unknown.
#[derive(Clone, Copy, Debug)]
pub struct PointSet<'a> {
    points_m: &'a [Vec3],
    normals: &'a [Vec3],
}

impl<'a> PointSet<'a> {
    /// A set; `None` when the slices differ in length.
    pub fn new(points_m: &'a [Vec3], normals: &'a [Vec3]) -> Option<Self> {
        (points_m.len() == normals.len()).then_some(Self { points_m, normals })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points_m.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.points_m.is_empty()
    }

    /// Point `i`, metres (NaN when out of range, which no sampler produces).
    #[inline]
    pub fn point(&self, i: usize) -> Vec3 {
        self.points_m.get(i).copied().unwrap_or(Vec3::NAN)
    }

    /// Unit normal `i`; `None` when unknown (NaN) or out of range.
    #[inline]
    pub fn normal(&self, i: usize) -> Option<Vec3> {
        self.normals.get(i).copied().filter(|n| n.is_finite())
    }

    /// All points.
    pub fn points_m(&self) -> &'a [Vec3] {
        self.points_m
    }
}

/// Points per [`Block`].
pub const LANES: usize = 8;

/// [`LANES`] points, one coordinate array per axis (metres): what
/// [`Estimator::block_residuals_m`] works on.
#[derive(Clone, Copy, Debug, Default)]
pub struct Block {
    /// The points' x coordinates.
    pub x: [f32; LANES],
    /// The points' y coordinates.
    pub y: [f32; LANES],
    /// The points' z coordinates.
    pub z: [f32; LANES],
}

/// A subset of a [`PointSet`] (its indices in order) copied into [`Block`]s: the preview and the
/// verification subset of [`run_ransac`], which every hypothesis or finalist is scored on. The
/// last block is padded with copies of the subset's first point, whose residuals are never read.
#[derive(Clone, Debug)]
struct SubsetBlocks<'a> {
    /// The subset: indices into the point set.
    indices: &'a [usize],
    blocks: Vec<Block>,
}

impl<'a> SubsetBlocks<'a> {
    fn new(data: &PointSet<'_>, indices: &'a [usize]) -> Self {
        let pad = indices.first().map_or(Vec3::ZERO, |&i| data.point(i));
        let blocks = indices
            .chunks(LANES)
            .map(|chunk| {
                let p = |k: usize| chunk.get(k).map_or(pad, |&i| data.point(i));
                Block {
                    x: std::array::from_fn(|k| p(k).x),
                    y: std::array::from_fn(|k| p(k).y),
                    z: std::array::from_fn(|k| p(k).z),
                }
            })
            .collect();
        Self { indices, blocks }
    }

    /// The residuals of `model` at the subset's points, in order, into `out` (cleared first).
    fn residuals_m_into<E: Estimator>(&self, estimator: &E, model: &E::Model, out: &mut Vec<f32>) {
        out.clear();
        for b in &self.blocks {
            out.extend_from_slice(&estimator.block_residuals_m(model, b));
        }
        out.truncate(self.indices.len());
    }
}

/// Up to [`MAX_CANDIDATES`] models from one minimal sample (the estimators here give at most
/// one; the type leaves room for multi-solution minimal problems).
#[derive(Clone, Copy, Debug)]
pub struct Candidates<M: Copy> {
    models: [Option<M>; MAX_CANDIDATES],
}

impl<M: Copy> Candidates<M> {
    /// No model (a degenerate sample).
    pub fn none() -> Self {
        Self { models: [None; MAX_CANDIDATES] }
    }

    /// One model.
    pub fn one(model: M) -> Self {
        let mut c = Self::none();
        c.models[0] = Some(model);
        c
    }

    /// The models.
    pub fn iter(&self) -> impl Iterator<Item = &M> {
        self.models.iter().flatten()
    }
}

/// Minimal-sample solver, point-to-model distance and refinement for one model kind.
pub trait Estimator {
    /// The model.
    type Model: Copy;

    /// Points per minimal sample (`1..=MAX_SAMPLE_SIZE`).
    fn sample_size(&self) -> usize;

    /// Candidate models through the sampled points (indices into `data`); none when the sample
    /// is degenerate or violates the estimator's limits.
    fn estimate(&self, data: &PointSet<'_>, sample: &[usize]) -> Candidates<Self::Model>;

    /// Unsigned distance from `p` to the model's surface, metres.
    fn residual_m(&self, model: &Self::Model, p: Vec3) -> f32;

    /// [`Self::residual_m`] of a block of [`LANES`] points, one coordinate array per axis: the
    /// same value for each point, bit for bit. The scoring loops take the residuals of the
    /// preview and verification subsets a block at a time ([`SubsetBlocks`]), so an estimator
    /// whose distance is the same arithmetic in every lane can have it done in SIMD registers;
    /// this default is one [`Self::residual_m`] per point.
    #[inline]
    fn block_residuals_m(&self, model: &Self::Model, block: &Block) -> [f32; LANES] {
        std::array::from_fn(|k| self.residual_m(model, Vec3::new(block.x[k], block.y[k], block.z[k])))
    }

    /// A better model from the inliers of `model` (least squares); `None` when the fit fails or
    /// leaves the estimator's limits.
    fn refine(&self, data: &PointSet<'_>, inliers: &[usize], model: &Self::Model) -> Option<Self::Model>;
}

/// Draws minimal samples.
pub trait Sampler {
    /// `k` distinct point indices; `None` when the pool cannot provide them.
    fn draw<const K: usize>(&mut self, rng: &mut SeededRng) -> Option<[usize; K]>;

    /// Draws `len` distinct indices (`len <= MAX_SAMPLE_SIZE`) into the first `len` slots.
    fn draw_n(&mut self, rng: &mut SeededRng, len: usize) -> Option<[usize; MAX_SAMPLE_SIZE]>;
}

/// Uniform sampling without replacement from a pool of point indices.
#[derive(Clone, Copy, Debug)]
pub struct UniformSampler<'a> {
    pool: &'a [usize],
}

impl<'a> UniformSampler<'a> {
    /// Samples from `pool` (distinct indices into the point set).
    pub fn new(pool: &'a [usize]) -> Self {
        Self { pool }
    }
}

impl Sampler for UniformSampler<'_> {
    fn draw<const K: usize>(&mut self, rng: &mut SeededRng) -> Option<[usize; K]> {
        if K > MAX_SAMPLE_SIZE {
            return None;
        }
        let drawn = self.draw_n(rng, K)?;
        Some(std::array::from_fn(|k| drawn[k]))
    }

    fn draw_n(&mut self, rng: &mut SeededRng, len: usize) -> Option<[usize; MAX_SAMPLE_SIZE]> {
        if len > MAX_SAMPLE_SIZE || self.pool.len() < len {
            return None;
        }
        let mut out = [usize::MAX; MAX_SAMPLE_SIZE];
        let mut filled = 0;
        let mut draws = 0;
        while filled < len {
            if draws >= MAX_DISTINCT_DRAWS {
                return None;
            }
            draws += 1;
            let candidate = self.pool[rng.below(self.pool.len())];
            if !out[..filled].contains(&candidate) {
                out[filled] = candidate;
                filled += 1;
            }
        }
        Some(out)
    }
}

/// Turns a point's distance into a cost (lower is better).
pub trait Scoring {
    /// Inlier threshold, metres.
    fn threshold_m(&self) -> f32;

    /// Cost of one point at distance `residual_m`, in `[0, 1]`.
    fn cost(&self, residual_m: f32) -> f32;

    /// True when a point at `residual_m` is an inlier.
    #[inline]
    fn is_inlier(&self, residual_m: f32) -> bool {
        residual_m < self.threshold_m()
    }
}

/// Plain RANSAC: cost 0 for an inlier, 1 for an outlier.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InlierCount {
    /// Inlier threshold, metres.
    pub threshold_m: f32,
}

impl Scoring for InlierCount {
    fn threshold_m(&self) -> f32 {
        self.threshold_m
    }

    #[inline]
    fn cost(&self, residual_m: f32) -> f32 {
        if residual_m < self.threshold_m { 0.0 } else { 1.0 }
    }
}

/// MSAC: `min(r^2 / t^2, 1)` (Torr & Zisserman 2000), which also ranks models with the same
/// inlier count by how close their inliers are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Msac {
    /// Inlier threshold `t`, metres.
    pub threshold_m: f32,
}

impl Scoring for Msac {
    fn threshold_m(&self) -> f32 {
        self.threshold_m
    }

    #[inline]
    fn cost(&self, residual_m: f32) -> f32 {
        let q = residual_m / self.threshold_m;
        // NaN residuals (a degenerate model) cost as much as an outlier.
        if q < 1.0 { q * q } else { 1.0 }
    }
}

/// Which [`Scoring`] the fits use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScoringKind {
    /// [`Msac`].
    Msac,
    /// [`InlierCount`].
    InlierCount,
}

/// RANSAC settings shared by the three model fits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RansacParams {
    /// Most minimal samples drawn per model. Default 1000 (robin's `setMaxIterations(1000)`,
    /// facts.md "Primitive fitting").
    pub max_iterations: usize,
    /// Fewest samples drawn even when the adaptive count says fewer suffice. Default 15: a few
    /// more hypotheses than the adaptive count of a clean target (3-5 for 1- and 2-point samples
    /// at 80-90 % inliers) for the local optimisation to start from a good one; the Table 1
    /// simulation (`tests/fit_table1.rs`) gives the same results with 15 and with 40.
    pub min_iterations: usize,
    /// Inlier distance, metres. Default 1 mm (robin's `setDistanceThreshold(0.001)`); measured
    /// as adequate for 0.3-0.7 mm noise plus 1 mm quantisation after 2 mm voxel averaging (the
    /// residual RMS of correct models is 0.26-0.42 mm there; see `tests/fit_table1.rs`).
    pub distance_threshold_m: f32,
    /// Probability that at least one all-inlier sample was drawn, for the adaptive iteration
    /// count (Hartley & Zisserman 2004, eq. 4.18). Default 0.99, the usual choice there.
    pub confidence: f64,
    /// Size of the random preview subset every hypothesis is scored on first. Default 128: the
    /// preview inlier ratio then has a standard error below 4.5 % (binomial, n = 128), enough to
    /// rank hypotheses; full scoring is kept for the finalists.
    pub preview_points: usize,
    /// Size of the random verification subset (a superset of the preview) on which the finalists
    /// are compared and the local optimisation runs; the final model is then scored on all
    /// points. Default 512: inlier fractions within 2.2 % (binomial standard error) and twice the
    /// refinement's 192 points at 75 % inliers, at an eighth of the cost of full passes on a
    /// 4000-point target.
    pub verify_points: usize,
    /// Hypotheses kept from the preview for verification (at most [`MAX_FINALISTS`]). Default 3:
    /// guards against a preview that favours a slightly worse hypothesis.
    pub finalists: usize,
    /// Most rounds of refinement on the inliers of the best model (LO-RANSAC): the inlier
    /// threshold shrinks over the first three (next field), then the rounds go on while the cost
    /// still falls by 2 %. Default 8: a good hypothesis stops after 3-4; the worst starts met in
    /// the property tests (40 % inliers) needed 6.
    pub local_optimisation_rounds: usize,
    /// Models explaining less than this fraction of the verification points get only the three
    /// shrinking rounds. Default 0.2, as `SelectParams::min_inlier_fraction`: such a model is
    /// not chosen anyway, and a wrong model kind (a sphere on a box) otherwise creeps through
    /// all the rounds, which made up a third of the fitting time.
    pub local_optimisation_min_inlier_fraction: f32,
    /// The first refinement round takes inliers within this many thresholds, shrinking linearly
    /// to one threshold by the third round (the iterative LO of Chum, Matas & Kittler 2003).
    /// Default 3: a hypothesis 1-2 mm off (a cylinder 2.5 mm too thin, axis shifted) keeps only
    /// 80 % of the surface within one threshold and a refinement on those stays there; within
    /// three thresholds it takes the whole surface (found by the cylinder property test).
    pub local_optimisation_threshold_factor: f32,
    /// Most inliers handed to a refinement (an even stride through them). Default 192: a least
    /// squares fit on 192 points of a half view with 0.3-0.4 mm residuals has a radius standard
    /// error near 0.1 mm, far below the 2 mm target, and it bounds the refinement time (with 1024
    /// the refinement dominated the run time).
    pub refine_max_points: usize,
    /// Cost function. Default MSAC (it also ranks equal inlier counts by closeness).
    pub scoring: ScoringKind,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            max_iterations: 1000,
            min_iterations: 15,
            distance_threshold_m: 0.001,
            confidence: 0.99,
            preview_points: 128,
            verify_points: 512,
            finalists: 3,
            local_optimisation_rounds: 8,
            local_optimisation_threshold_factor: 3.0,
            local_optimisation_min_inlier_fraction: 0.2,
            refine_max_points: 192,
            scoring: ScoringKind::Msac,
        }
    }
}

/// The result of one RANSAC run.
#[derive(Clone, Debug, PartialEq)]
pub struct RansacOutcome<M> {
    /// The best (refined) model.
    pub model: M,
    /// Inliers of `model` among the evaluated points.
    pub inliers: usize,
    /// Their indices (into the point set), in `eval` order.
    pub inlier_indices: Vec<usize>,
    /// Mean cost of `model` over the evaluated points, in `[0, 1]`.
    pub mean_cost: f32,
    /// Minimal samples drawn.
    pub iterations: usize,
}

/// Iterations needed to draw one all-inlier sample of size `sample_size` with probability
/// `confidence` when a fraction `inlier_ratio` of the points are inliers (Hartley & Zisserman
/// 2004, eq. 4.18), capped at `cap`.
pub fn adaptive_iterations(inlier_ratio: f64, sample_size: usize, confidence: f64, cap: usize) -> usize {
    let w = inlier_ratio.clamp(0.0, 1.0);
    let p = confidence.clamp(0.0, 1.0 - 1e-12);
    let good_sample = w.powi(sample_size.min(32) as i32);
    if good_sample >= 1.0 - 1e-12 {
        return 1.min(cap);
    }
    if good_sample <= 0.0 {
        return cap;
    }
    let n = (1.0 - p).ln() / (1.0 - good_sample).ln();
    if n.is_finite() && n >= 0.0 { (n.ceil() as usize).clamp(1, cap.max(1)) } else { cap }
}

#[derive(Clone, Copy, Debug)]
struct Finalist<M> {
    cost: f32,
    inliers: usize,
    model: M,
}

/// Best hypotheses so far, sorted by ascending cost (ties keep the earlier one first).
#[derive(Debug)]
struct Finalists<M: Copy> {
    items: [Option<Finalist<M>>; MAX_FINALISTS],
    capacity: usize,
}

impl<M: Copy> Finalists<M> {
    fn new(capacity: usize) -> Self {
        Self { items: [None; MAX_FINALISTS], capacity: capacity.clamp(1, MAX_FINALISTS) }
    }

    fn len(&self) -> usize {
        self.items.iter().take(self.capacity).filter(|f| f.is_some()).count()
    }

    /// The cost a new hypothesis must beat to enter.
    fn bar(&self) -> f32 {
        if self.len() < self.capacity {
            f32::INFINITY
        } else {
            self.items[self.capacity - 1].map_or(f32::INFINITY, |f| f.cost)
        }
    }

    fn best_inliers(&self) -> usize {
        self.items.iter().flatten().map(|f| f.inliers).max().unwrap_or(0)
    }

    fn insert(&mut self, candidate: Finalist<M>) {
        if candidate.cost >= self.bar() {
            return;
        }
        let mut pos = self.capacity - 1;
        self.items[pos] = Some(candidate);
        while pos > 0 {
            let prev = self.items[pos - 1];
            match prev {
                Some(p) if p.cost <= candidate.cost => break,
                _ => {
                    self.items.swap(pos - 1, pos);
                    pos -= 1;
                }
            }
        }
    }
}

/// Mean cost of `model` over `eval` and its inlier count; the inliers' indices are written to
/// the front of `inliers_out` (a reused buffer, private to the loop, at least `eval.len()` long).
fn score_all<E: Estimator, C: Scoring>(
    estimator: &E,
    scoring: &C,
    data: &PointSet<'_>,
    eval: &[usize],
    model: &E::Model,
    inliers_out: &mut [usize],
) -> (f32, usize) {
    score_residuals(scoring, eval, eval.iter().map(|&i| estimator.residual_m(model, data.point(i))), inliers_out)
}

/// [`score_all`] on the subset `verify`, keeping each point's residual in `residuals_out` (in
/// subset order) for the local optimisation's next inlier selection, which then needs no second
/// pass.
fn score_all_keeping_residuals<E: Estimator, C: Scoring>(
    estimator: &E,
    scoring: &C,
    verify: &SubsetBlocks<'_>,
    model: &E::Model,
    inliers_out: &mut [usize],
    residuals_out: &mut Vec<f32>,
) -> (f32, usize) {
    verify.residuals_m_into(estimator, model, residuals_out);
    score_residuals(scoring, verify.indices, residuals_out.iter().copied(), inliers_out)
}

/// Mean cost and inlier count of the points `eval` at `residuals_m` (one each, in order); the
/// inliers' indices go to the front of `inliers_out`.
fn score_residuals<C: Scoring>(
    scoring: &C,
    eval: &[usize],
    residuals_m: impl Iterator<Item = f32>,
    inliers_out: &mut [usize],
) -> (f32, usize) {
    let mut cost = 0.0f64;
    let mut count = 0usize;
    for ((&i, r), slot) in eval.iter().zip(residuals_m).zip(0..inliers_out.len()) {
        cost += f64::from(scoring.cost(r));
        // Branch-free collection: write every index, advance only on inliers.
        inliers_out[count.min(slot)] = i;
        count += usize::from(scoring.is_inlier(r));
    }
    let mean = if eval.is_empty() { 1.0 } else { (cost / eval.len() as f64) as f32 };
    (mean, count)
}

/// Rounds over which the local optimisation's inlier threshold shrinks to the threshold.
const LO_SHRINK_ROUNDS: usize = 3;

/// Relative cost decrease below which the local optimisation stops (once at the threshold):
/// the slow starts of the property tests gained 9-13 % per round; a converged model gains
/// under 1 %, a wrong model kind (a cylinder on a ball) creeps by 1-2 %.
const LO_MIN_RELATIVE_GAIN: f32 = 0.02;

/// Points between two checks of the statistical bail-out.
const BAIL_OUT_CHECK_EVERY: usize = 16;
const _: () = assert!(BAIL_OUT_CHECK_EVERY.is_multiple_of(LANES));

/// Standard deviations below the best inlier rate at which a hypothesis is dropped (Capel 2005's
/// bail-out with a normal approximation of the binomial): a hypothesis as good as the best falls
/// below by chance with probability about 0.1 % per check.
const BAIL_OUT_SIGMAS: f64 = 3.0;

/// The indices in `eval` whose distance to `model` is below `threshold_m`.
pub fn inliers_of<E: Estimator>(
    estimator: &E,
    model: &E::Model,
    data: &PointSet<'_>,
    eval: &[usize],
    threshold_m: f32,
) -> Vec<usize> {
    eval.iter().copied().filter(|&i| estimator.residual_m(model, data.point(i)) < threshold_m).collect()
}

/// Runs RANSAC over the points `eval` (indices into `data`), drawing samples with `sampler`.
/// `None` when no sample gives a model (too few points, degenerate configurations).
pub fn run_ransac<E: Estimator, S: Sampler, C: Scoring>(
    estimator: &E,
    sampler: &mut S,
    scoring: &C,
    data: &PointSet<'_>,
    eval: &[usize],
    params: &RansacParams,
    rng: &mut SeededRng,
) -> Option<RansacOutcome<E::Model>> {
    let sample_size = estimator.sample_size();
    if sample_size == 0 || sample_size > MAX_SAMPLE_SIZE || eval.len() < sample_size {
        return None;
    }
    if !(scoring.threshold_m().is_finite() && scoring.threshold_m() > 0.0) {
        return None;
    }

    // One partial Fisher-Yates shuffle of a copy of `eval`: its first `preview_len` points are
    // the preview, its first `verify_len` the verification subset.
    let verify_len = params.verify_points.max(params.preview_points).clamp(1, eval.len());
    let preview_len = params.preview_points.clamp(1, verify_len);
    let mut shuffled = eval.to_vec();
    for k in 0..verify_len {
        let j = k + rng.below(shuffled.len() - k);
        shuffled.swap(k, j);
    }
    let verify = &shuffled[..verify_len];
    // Their points, a block at a time (the preview is the verification subset's start).
    let verify_blocks = SubsetBlocks::new(data, verify);

    let mut finalists = Finalists::new(params.finalists);
    let max_iterations = params.max_iterations.max(1);
    let mut needed = max_iterations;
    let mut iterations = 0usize;
    // Draws that gave a model: the adaptive count is of these (a degenerate sample is drawn again,
    // as in OpenCV's RANSAC), the cap of all draws.
    let mut hypotheses = 0usize;
    while iterations < max_iterations && hypotheses < needed {
        iterations += 1;
        let Some(drawn) = sampler.draw_n(rng, sample_size) else { continue };
        let candidates = estimator.estimate(data, &drawn[..sample_size]);
        if candidates.iter().next().is_none() {
            continue;
        }
        hypotheses += 1;
        let best_rate = finalists.best_inliers() as f64 / preview_len as f64;
        for model in candidates.iter() {
            let bar = finalists.bar() * preview_len as f32;
            let mut cost = 0.0f32;
            let mut inliers = 0usize;
            let mut bailed = false;
            // The preview's residuals and costs a block at a time (lane by lane, in SIMD
            // registers), the sum point by point, in order, and the tests at the block's end:
            // costs are never negative, so the sum reaches the bar within a block exactly when
            // it has reached it at the block's end, and the statistical checks fall on block ends
            // (`BAIL_OUT_CHECK_EVERY` is a multiple of `LANES`). The same hypotheses bail out.
            'preview: for (b, block) in verify_blocks.blocks.iter().enumerate() {
                let start = b * LANES;
                if start >= preview_len {
                    break;
                }
                let residuals = estimator.block_residuals_m(model, block);
                let costs = residuals.map(|r| scoring.cost(r));
                let len = (preview_len - start).min(LANES);
                for (&c, &r) in costs.iter().zip(&residuals).take(len) {
                    cost += c;
                    inliers += usize::from(scoring.is_inlier(r));
                }
                if cost >= bar {
                    bailed = true;
                    break 'preview;
                }
                let seen = start + len;
                if seen.is_multiple_of(BAIL_OUT_CHECK_EVERY) && best_rate > 0.0 {
                    let expected = seen as f64 * best_rate;
                    let spread = (expected * (1.0 - best_rate)).sqrt();
                    if (inliers as f64) < expected - BAIL_OUT_SIGMAS * spread {
                        bailed = true;
                        break 'preview;
                    }
                }
            }
            if bailed {
                continue;
            }
            finalists.insert(Finalist { cost: cost / preview_len as f32, inliers, model: *model });
            let w = finalists.best_inliers() as f64 / preview_len as f64;
            needed = adaptive_iterations(w, sample_size, params.confidence, max_iterations)
                .max(params.min_iterations);
        }
    }

    // Finalists scored on the verification subset (`scratch` receives inlier indices).
    // The residuals on the verification subset of the best model so far (`residuals`), and of the
    // one being scored (`trial`).
    let mut scratch = vec![0usize; eval.len()];
    let mut residuals: Vec<f32> = Vec::with_capacity(verify.len());
    let mut trial: Vec<f32> = Vec::with_capacity(verify.len());
    let mut best: Option<(f32, usize, E::Model)> = None;
    for f in finalists.items.iter().flatten() {
        let (cost, count) =
            score_all_keeping_residuals(estimator, scoring, &verify_blocks, &f.model, &mut scratch, &mut trial);
        if best.is_none_or(|(c, _, _)| cost < c) {
            best = Some((cost, count, f.model));
            std::mem::swap(&mut residuals, &mut trial);
        }
    }
    let (mut cost, mut count, mut model) = best?;

    // Local optimisation on the inliers in the verification subset: the inlier threshold shrinks
    // from `local_optimisation_threshold_factor` thresholds to one over the first three rounds,
    // then stays at one; rounds continue while the cost falls by more than
    // `LO_MIN_RELATIVE_GAIN` (an even stride through the inliers when there are many).
    let cap = params.refine_max_points.max(sample_size);
    let widest = params.local_optimisation_threshold_factor.max(1.0);
    let mut refine_set: Vec<usize> = Vec::with_capacity(verify.len());
    for round in 0..params.local_optimisation_rounds {
        let shrink = (round as f32 / (LO_SHRINK_ROUNDS - 1) as f32).min(1.0);
        let factor = widest - (widest - 1.0) * shrink;
        let wide = factor * scoring.threshold_m();
        refine_set.clear();
        refine_set.extend(verify.iter().zip(&residuals).filter(|&(_, &r)| r < wide).map(|(&i, _)| i));
        let len = refine_set.len();
        if len > cap {
            for k in 0..cap {
                refine_set[k] = refine_set[k * len / cap];
            }
            refine_set.truncate(cap);
        }
        let Some(refined) = estimator.refine(data, &refine_set, &model) else { continue };
        let (refined_cost, refined_count) =
            score_all_keeping_residuals(estimator, scoring, &verify_blocks, &refined, &mut scratch, &mut trial);
        let gain = (cost - refined_cost) / cost.max(f32::MIN_POSITIVE);
        if refined_cost < cost {
            cost = refined_cost;
            count = refined_count;
            model = refined;
            std::mem::swap(&mut residuals, &mut trial);
        }
        let fraction = count as f32 / verify.len() as f32;
        if shrink >= 1.0 && (gain < LO_MIN_RELATIVE_GAIN || fraction < params.local_optimisation_min_inlier_fraction) {
            break;
        }
    }

    // The final model on all evaluated points.
    let (mean_cost, inliers) = score_all(estimator, scoring, data, eval, &model, &mut scratch);
    scratch.truncate(inliers);
    Some(RansacOutcome { model, inliers, inlier_indices: scratch, mean_cost, iterations })
}

/// The points of `inliers` for a least-squares refinement: those whose known normal is within
/// `tolerance_rad` of the model's surface normal there (`surface_normal(p)`, sign ignored), plus
/// those without a normal. Points of another surface that happen to lie within the inlier
/// distance (a cylinder's flat end next to its rim, a table beside a ball, the next face along a
/// box edge) pull least squares towards them; their normals tell them apart. All the inliers
/// when fewer than half pass (normals too noisy to judge).
pub fn normal_consistent_points(
    data: &PointSet<'_>,
    inliers: &[usize],
    tolerance_rad: f32,
    surface_normal: impl Fn(Vec3) -> Option<Vec3>,
) -> Vec<Vec3> {
    let min_cos = tolerance_rad.cos();
    let kept: Vec<Vec3> = collect_reserved(
        inliers
            .iter()
            .filter(|&&i| {
                let p = data.point(i);
                match (data.normal(i), surface_normal(p)) {
                    (Some(n), Some(s)) => n.dot(s).abs() >= min_cos,
                    _ => true,
                }
            })
            .map(|&i| data.point(i)),
    );
    if 2 * kept.len() >= inliers.len() { kept } else { inliers.iter().map(|&i| data.point(i)).collect() }
}

/// Runs [`run_ransac`] with the scoring chosen in `params`, a [`UniformSampler`] over
/// `sample_pool`, and evaluation over `eval`.
pub fn run_with_params<E: Estimator>(
    estimator: &E,
    data: &PointSet<'_>,
    sample_pool: &[usize],
    eval: &[usize],
    params: &RansacParams,
    rng: &mut SeededRng,
) -> Option<RansacOutcome<E::Model>> {
    let mut sampler = UniformSampler::new(sample_pool);
    match params.scoring {
        ScoringKind::Msac => {
            let scoring = Msac { threshold_m: params.distance_threshold_m };
            run_ransac(estimator, &mut sampler, &scoring, data, eval, params, rng)
        }
        ScoringKind::InlierCount => {
            let scoring = InlierCount { threshold_m: params.distance_threshold_m };
            run_ransac(estimator, &mut sampler, &scoring, data, eval, params, rng)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1-D "model": points on the line x = c (residual |p.x - c|), from one point.
    struct XLine;

    impl Estimator for XLine {
        type Model = f32;
        fn sample_size(&self) -> usize {
            1
        }
        fn estimate(&self, data: &PointSet<'_>, sample: &[usize]) -> Candidates<f32> {
            Candidates::one(data.point(sample[0]).x)
        }
        fn residual_m(&self, model: &f32, p: Vec3) -> f32 {
            (p.x - model).abs()
        }
        fn refine(&self, data: &PointSet<'_>, inliers: &[usize], _model: &f32) -> Option<f32> {
            let n = inliers.len() as f32;
            (n > 0.0).then(|| inliers.iter().map(|&i| data.point(i).x).sum::<f32>() / n)
        }
    }

    #[test]
    fn adaptive_count_matches_the_formula() {
        // w = 0.5, s = 3, p = 0.99: log(0.01) / log(1 - 0.125) = 34.5 -> 35.
        assert_eq!(adaptive_iterations(0.5, 3, 0.99, 1000), 35);
        assert_eq!(adaptive_iterations(0.0, 3, 0.99, 1000), 1000);
        assert_eq!(adaptive_iterations(1.0, 3, 0.99, 1000), 1);
        assert_eq!(adaptive_iterations(0.01, 4, 0.99, 500), 500);
    }

    #[test]
    fn msac_and_inlier_count_costs() {
        let m = Msac { threshold_m: 0.002 };
        assert!((m.cost(0.001) - 0.25).abs() < 1e-6);
        assert!((m.cost(0.01) - 1.0).abs() < 1e-6);
        assert!((m.cost(f32::NAN) - 1.0).abs() < 1e-6);
        let c = InlierCount { threshold_m: 0.002 };
        assert!(c.cost(0.001) < 0.5 && c.cost(0.003) > 0.5);
        assert!(c.is_inlier(0.0019) && !c.is_inlier(0.002));
    }

    #[test]
    fn costs_are_never_negative() {
        // The preview's block-end bail-out rests on this: a running sum of costs only grows.
        let residuals = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0, -1e-9, 0.0, 1e-9, 5e-4, 1e-3, 2e-3, 1.0];
        for t in [1e-4f32, 1e-3, 1.0] {
            for &r in &residuals {
                for c in [Msac { threshold_m: t }.cost(r), InlierCount { threshold_m: t }.cost(r)] {
                    assert!(c >= 0.0, "cost {c} at residual {r}, threshold {t}");
                }
            }
        }
    }

    #[test]
    fn sampler_draws_distinct_indices_from_the_pool() {
        let pool = [3usize, 7, 9, 11];
        let mut s = UniformSampler::new(&pool);
        let mut rng = SeededRng::new(5);
        for _ in 0..200 {
            let d: [usize; 3] = s.draw(&mut rng).unwrap();
            assert!(d.iter().all(|i| pool.contains(i)));
            assert!(d[0] != d[1] && d[1] != d[2] && d[0] != d[2]);
        }
        assert!(s.draw::<4>(&mut rng).is_some());
        let short = [1usize];
        assert!(UniformSampler::new(&short).draw::<2>(&mut rng).is_none());
        // A pool of repeats cannot give distinct indices: the sampler gives up, no hang.
        let repeats = [2usize; 10];
        assert!(UniformSampler::new(&repeats).draw::<2>(&mut rng).is_none());
    }

    #[test]
    fn finds_the_majority_line_and_refines_it() {
        // 70 points near x = 1.0 (+-0.0004), 30 spread outliers.
        let mut rng = SeededRng::new(11);
        let mut pts = Vec::new();
        for _ in 0..70 {
            pts.push(Vec3::new(1.0 + rng.uniform_range(-0.0004, 0.0004) as f32, 0.0, 0.0));
        }
        for _ in 0..30 {
            pts.push(Vec3::new(rng.uniform_range(-1.0, 3.0) as f32, 0.0, 0.0));
        }
        let normals = vec![Vec3::NAN; pts.len()];
        let data = PointSet::new(&pts, &normals).unwrap();
        let all: Vec<usize> = (0..pts.len()).collect();
        let params = RansacParams::default();
        let out = run_with_params(&XLine, &data, &all, &all, &params, &mut SeededRng::new(1)).unwrap();
        assert!((out.model - 1.0).abs() < 2e-4, "model {}", out.model);
        assert!(out.inliers >= 70 && out.inliers <= 72, "inliers {}", out.inliers);
        // The adaptive count stops long before the cap (w ~ 0.7, s = 1 -> 4, raised to the minimum).
        assert_eq!(out.iterations, params.min_iterations);
        let again = run_with_params(&XLine, &data, &all, &all, &params, &mut SeededRng::new(1)).unwrap();
        assert_eq!(out, again);
        assert_eq!(out.inlier_indices.len(), out.inliers);
        assert!(out.inlier_indices.iter().all(|&i| (pts[i].x - out.model).abs() < params.distance_threshold_m));
    }

    /// [`XLine`] whose samples are degenerate unless the point's y is 0: a stand-in for the
    /// pre-tests of the primitive estimators (parallel normals, a radius out of range).
    struct PickyXLine;

    impl Estimator for PickyXLine {
        type Model = f32;
        fn sample_size(&self) -> usize {
            1
        }
        fn estimate(&self, data: &PointSet<'_>, sample: &[usize]) -> Candidates<f32> {
            let p = data.point(sample[0]);
            if p.y == 0.0 { Candidates::one(p.x) } else { Candidates::none() }
        }
        fn residual_m(&self, model: &f32, p: Vec3) -> f32 {
            XLine.residual_m(model, p)
        }
        fn refine(&self, data: &PointSet<'_>, inliers: &[usize], model: &f32) -> Option<f32> {
            XLine.refine(data, inliers, model)
        }
    }

    #[test]
    fn degenerate_samples_are_drawn_again_and_do_not_count_towards_the_adaptive_count() {
        // 60 points on x = 1 and 40 on x = 2, all inliers of their line; only 3 points of the
        // x = 1 line and 10 of the x = 2 line give a model. Counting every draw, the first model
        // (from x = 2, most likely) would stop the search after `min_iterations` draws, before a
        // sample of x = 1 (3 % of the draws) came up; counting models, the search goes on until
        // `min_iterations` models have been scored and finds the larger line.
        let mut pts = Vec::new();
        for k in 0..60 {
            pts.push(Vec3::new(1.0, if k < 3 { 0.0 } else { 1.0 }, 0.0));
        }
        for k in 0..40 {
            pts.push(Vec3::new(2.0, if k < 10 { 0.0 } else { 1.0 }, 0.0));
        }
        let normals = vec![Vec3::NAN; pts.len()];
        let data = PointSet::new(&pts, &normals).unwrap();
        let all: Vec<usize> = (0..pts.len()).collect();
        let params = RansacParams::default();
        for seed in 0..20 {
            let out = run_with_params(&PickyXLine, &data, &all, &all, &params, &mut SeededRng::new(seed)).unwrap();
            assert!((out.model - 1.0).abs() < 1e-6, "seed {seed}: {out:?}");
            // Draws count the degenerate ones too: far more than the models scored.
            assert!(out.iterations > 3 * params.min_iterations, "seed {seed}: {} draws", out.iterations);
        }
    }

    #[test]
    fn too_few_points_or_bad_threshold_give_none() {
        let pts = [Vec3::ZERO];
        let normals = [Vec3::NAN];
        let data = PointSet::new(&pts, &normals).unwrap();
        let none: [usize; 0] = [];
        let params = RansacParams::default();
        assert!(run_with_params(&XLine, &data, &none, &none, &params, &mut SeededRng::new(1)).is_none());
        let bad = RansacParams { distance_threshold_m: f32::NAN, ..RansacParams::default() };
        assert!(run_with_params(&XLine, &data, &[0], &[0], &bad, &mut SeededRng::new(1)).is_none());
        assert!(PointSet::new(&pts, &[]).is_none());
    }

    #[test]
    fn finalists_stay_sorted_and_bounded() {
        let mut f = Finalists::<u8>::new(3);
        for (cost, tag) in [(0.5f32, 1u8), (0.2, 2), (0.9, 3), (0.1, 4), (0.3, 5)] {
            f.insert(Finalist { cost, inliers: tag as usize, model: tag });
        }
        let tags: Vec<u8> = f.items.iter().flatten().map(|x| x.model).collect();
        assert_eq!(tags, vec![4, 2, 5]);
        assert!((f.bar() - 0.3).abs() < 1e-6);
    }
}
