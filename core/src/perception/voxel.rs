//! Exact voxel grid down-sampling (paper 2.3: 2 mm voxels) and the voxel neighbourhoods the
//! later stages use (26-adjacency for supervoxels, cubic windows for normals).
//!
//! ## Grid
//! Voxel `(i, j, k)` with integer key `i = floor(x / leaf)` (likewise `j` from y, `k` from z)
//! holds the points of `[i*leaf, (i+1)*leaf) x ...`. The grid emits exactly one point per occupied
//! voxel, at the centroid of its points. (PCL's `ApproximateVoxelGrid`, which the paper names,
//! hashes voxels into a small table and emits a voxel again when a collision evicts it, so it
//! can output the same voxel twice; this grid never does.)
//!
//! Voxels are sorted by key in `(k, j, i)` order (z slowest, x fastest), so the voxels of one
//! grid row `(j, k)` are contiguous and sorted by `i`. The sort is an LSD radix sort on a dense
//! linear key over the occupied key range (two 10-bit passes for the default crop box): O(n),
//! no hashing, deterministic.
//!
//! ## Neighbourhoods
//! Because of that order, the voxels whose keys lie within Chebyshev distance `r` of a voxel are,
//! in each of the `(2r+1)^2` neighbouring rows, one contiguous run. [`for_each_window`] walks all
//! voxels in order and keeps one monotone pointer per neighbouring row, so finding every voxel's
//! windows costs O(1) amortised per row instead of a search per neighbour cell.

use glam::{Vec3, Vec3A};
use serde::{Deserialize, Serialize};

/// Parameters of the voxel grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VoxelGridParams {
    /// Voxel edge, metres.
    pub leaf_m: f32,
}

impl Default for VoxelGridParams {
    /// 2 mm voxels (paper 2.3, robin's voxel resolution).
    fn default() -> Self {
        Self { leaf_m: 0.002 }
    }
}

/// An occupied voxel's integer key `[i, j, k]` (`floor(p / leaf)` per axis).
pub type VoxelKey = [i32; 3];

/// One point per occupied voxel, sorted by key in `(k, j, i)` order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VoxelGrid {
    /// Voxel edge, metres.
    pub leaf_m: f32,
    /// Integer keys, strictly increasing in `(k, j, i)` order (no duplicates).
    pub keys: Vec<VoxelKey>,
    /// Centroid of each voxel's points, metres.
    pub centroids_m: Vec<Vec3>,
    /// Number of input points in each voxel (at least 1).
    pub point_counts: Vec<u32>,
}

impl VoxelGrid {
    /// An empty grid of voxel edge `leaf_m` with room for `voxels` voxels (the builders push
    /// at most that many, so they never reallocate).
    fn with_capacity(leaf_m: f32, voxels: usize) -> Self {
        Self {
            leaf_m,
            keys: Vec::with_capacity(voxels),
            centroids_m: Vec::with_capacity(voxels),
            point_counts: Vec::with_capacity(voxels),
        }
    }

    /// Number of occupied voxels.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// True when no voxel is occupied.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }
}

/// Largest radix digit, bits (2048 buckets keep the histogram in L1).
const RADIX_MAX_DIGIT_BITS: u32 = 11;

/// Down-samples the finite points of `points_m` to one centroid per occupied voxel. A non-finite
/// or non-positive leaf, or more than `u32::MAX` points, gives an empty grid.
pub fn voxel_grid(points_m: &[Vec3], params: &VoxelGridParams) -> VoxelGrid {
    build_grid::<false>(points_m, params).0
}

/// [`voxel_grid`] and, for each input point, the index of its voxel in the grid (`u32::MAX` for
/// a non-finite point, and for every point when the grid is empty). Used to bin a fine grid's
/// centroids into a coarse grid and carry the coarse grid's results back to the fine voxels.
pub fn voxel_grid_indexed(points_m: &[Vec3], params: &VoxelGridParams) -> (VoxelGrid, Vec<u32>) {
    build_grid::<true>(points_m, params)
}

/// Most cells of [`coarse_grid`]'s per-slab table (256 KiB): a wider x-y key range takes the
/// general path.
const COARSE_SLAB_MAX_CELLS: u64 = 1 << 16;

/// How close `leaf / fine leaf` must be to a whole number for [`coarse_grid`] to nest the grids
/// (relative): 2 mm and 4 mm are exact in binary to this.
const NESTED_RATIO_TOLERANCE: f32 = 1e-4;

/// The grid of `fine`'s voxels at the coarser `params.leaf_m`, and the coarse cell of each fine
/// voxel; each cell's centroid is the mean of its fine voxels' centroids (unweighted), its count
/// their number.
///
/// When `params.leaf_m` is a whole multiple `f` of the fine leaf, the grids nest: a fine voxel
/// `(i, j, k)` belongs to the coarse cell `(i div f, j div f, k div f)` that contains it. (Binning
/// the fine centroids, [`voxel_grid_indexed`], gives the same cells except where a centroid lies on
/// a cell face: with depth quantised to 1 mm, a whole slab of centroids lies exactly on a 4 mm face,
/// and rounding then splits it between two cells.) Along the fine `(k, j, i)` order the coarse `K`
/// never decreases, so the cells come slab by slab: a slab's fine voxels are binned through a dense
/// `(J, I)` table of the key range (a few KiB, kept in cache and cleared cell by cell), and only the
/// slab's occupied cells are sorted: no sort of all voxels. Other leaves (or a very wide x-y range)
/// bin the fine centroids with [`voxel_grid_indexed`].
pub fn coarse_grid(fine: &VoxelGrid, params: &VoxelGridParams) -> (VoxelGrid, Vec<u32>) {
    coarse_by_slabs(fine, params).unwrap_or_else(|| voxel_grid_indexed(&fine.centroids_m, params))
}

fn coarse_by_slabs(fine: &VoxelGrid, params: &VoxelGridParams) -> Option<(VoxelGrid, Vec<u32>)> {
    let leaf = params.leaf_m;
    let n = fine.len();
    let ratio = leaf / fine.leaf_m;
    let factor = ratio.round();
    if !(ratio.is_finite() && factor >= 1.0 && (ratio - factor).abs() <= NESTED_RATIO_TOLERANCE * ratio)
        || n == 0
        || u32::try_from(n).ok()? == u32::MAX
        || fine.centroids_m.len() != n
    {
        return None;
    }
    let factor = factor as i32;
    // The parent key is the floor division by the factor. For a power of two (the default 2)
    // that is an arithmetic shift, which also floors negative keys; an integer division costs
    // tens of cycles, and took a fifth of this function's time (`perf record`). Criterion
    // `2b_vccs_cells`, best of three alternated runs on the 2-core machine, with the key kept
    // below too: ball_on_table 119 -> 94 us, cap_on_can 41 -> 36 us, clutter_4_objects 136 ->
    // 115 us, table_oblique 147 -> 120 us.
    let shift = (factor.count_ones() == 1).then(|| factor.trailing_zeros());
    let parent = |c: i32| match shift {
        Some(sh) => c >> sh,
        None => c.div_euclid(factor),
    };
    let mut keys: Vec<VoxelKey> = Vec::with_capacity(n);
    let mut lo = [i32::MAX; 2];
    let mut hi = [i32::MIN; 2];
    for k in &fine.keys {
        let k = k.map(parent);
        for a in 0..2 {
            lo[a] = lo[a].min(k[a]);
            hi[a] = hi[a].max(k[a]);
        }
        keys.push(k);
    }
    let dx = (i64::from(hi[0]) - i64::from(lo[0]) + 1) as u64;
    let dy = (i64::from(hi[1]) - i64::from(lo[1]) + 1) as u64;
    if dx.checked_mul(dy)? > COARSE_SLAB_MAX_CELLS {
        // A wide x-y range: the fine voxels sorted by their parent keys, each a run of one.
        let runs: Vec<(Vec3, u32)> = fine.centroids_m.iter().map(|&c| (c, 1)).collect();
        return Some(runs_by_sort::<true>(&keys, &runs, leaf));
    }
    let cell_of = |k: &VoxelKey| {
        let (i, j) = ((i64::from(k[0]) - i64::from(lo[0])) as u64, (i64::from(k[1]) - i64::from(lo[1])) as u64);
        (j * dx + i) as usize
    };
    // Per (J, I) cell of the current slab: 0, or the open cell's slot + 1.
    let mut table = vec![0u32; (dx * dy) as usize];
    // At most one cell per fine voxel.
    let mut grid = VoxelGrid::with_capacity(leaf, n);
    let mut map = vec![0u32; n];
    // The current slab's open cells: table cell, sum, count, key. (The key is kept rather than
    // made from the table cell again, which takes an integer division and remainder per cell.)
    // Until the slab's cells are ranked, `map` holds each fine voxel's slot in `open`.
    let mut open: Vec<(u32, Vec3, u32, VoxelKey)> = Vec::with_capacity(n);
    let mut order: Vec<u64> = Vec::new();
    let mut rank_of_slot: Vec<u32> = Vec::new();
    let mut start = 0;
    while start < n {
        let slab = keys[start][2];
        let mut end = start;
        open.clear();
        // Runs of consecutive voxels with the same parent are summed first: one table look-up each.
        while end < n && keys[end][2] == slab {
            let k = keys[end];
            let mut run_sum = fine.centroids_m[end];
            let mut run_len = 1u32;
            let mut next = end + 1;
            while next < n && keys[next] == k {
                run_sum += fine.centroids_m[next];
                run_len += 1;
                next += 1;
            }
            let cell = cell_of(&k);
            let slot = match table[cell] {
                0 => {
                    open.push((cell as u32, run_sum, run_len, k));
                    table[cell] = open.len() as u32;
                    open.len() - 1
                }
                t => {
                    let o = &mut open[t as usize - 1];
                    o.1 += run_sum;
                    o.2 += run_len;
                    t as usize - 1
                }
            };
            map[end..next].fill(slot as u32);
            end = next;
        }
        order.clear();
        order.extend(open.iter().enumerate().map(|(slot, o)| (u64::from(o.0) << 32) | slot as u64));
        order.sort_unstable();
        rank_of_slot.clear();
        rank_of_slot.resize(open.len(), 0);
        let base = grid.keys.len() as u32;
        for (rank, &x) in order.iter().enumerate() {
            let slot = (x & u64::from(u32::MAX)) as usize;
            let (cell, sum, count, key) = open[slot];
            table[cell as usize] = 0;
            grid.keys.push(key);
            grid.centroids_m.push(sum / count as f32);
            grid.point_counts.push(count);
            rank_of_slot[slot] = base + rank as u32;
        }
        for v in &mut map[start..end] {
            *v = rank_of_slot[*v as usize];
        }
        start = end;
    }
    Some((grid, map))
}

/// Slots of the run buffer of [`PointRunBuilder`] (4 KiB of floors, 8 KiB of sums: in L1).
const RUN_BUFFER: usize = 256;

/// The run buffer's slot of a slot number already below [`RUN_BUFFER`] (the chunks cannot fill
/// the buffer): the mask, a no-op, lets the compiler drop the per-point bounds checks of the
/// buffer writes.
const RUN_SLOT_MASK: usize = RUN_BUFFER - 1;
const _: () = assert!(RUN_BUFFER.is_power_of_two());

/// The grid, and the point-to-voxel map when `WANT_MAP` (else an empty map). A constant, so
/// that the per-point loops of the grid without a map carry no test of it.
fn build_grid<const WANT_MAP: bool>(points_m: &[Vec3], params: &VoxelGridParams) -> (VoxelGrid, Vec<u32>) {
    let mut builder = PointRunBuilder::<WANT_MAP>::new(params, points_m.len());
    builder.feed(points_m);
    builder.finish_with_map()
}

/// Runs of consecutive points in the same voxel (neighbouring pixels of an organized cloud often
/// are), summed before the sort so that it sees fewer items.
#[derive(Debug, Default, PartialEq)]
struct PointRuns {
    /// Each run's voxel key.
    keys: Vec<VoxelKey>,
    /// Each run's sum of points and their number.
    sums: Vec<(Vec3, u32)>,
    /// With the map (`WANT_MAP`): the run of each input point (`u32::MAX` when not finite); else empty.
    run_of_point: Vec<u32>,
}

/// The voxel grid of points handed over in pieces, in order ([`Self::feed`]): the same grid as
/// [`voxel_grid`] of all of them at once. The crop feeds it the points it keeps as it goes
/// ([`super::crop::FrameInput::crop_into`]), so the cropped points are never written out
/// and read back.
///
/// The points are summed into runs of consecutive points in one voxel as they come; [`Self::finish`]
/// sorts the runs into the grid. Runs are short (about two points on the paper's crop box), so
/// whether a point starts a new one is close to a coin toss, and a branch on it is mispredicted
/// about every other point. Neither implementation has one: each point writes its key and the
/// run's running sum into the current slot of a small buffer, and the slot advances by one when
/// the point starts a run; a slot's last write is its run's whole sum, added in point order (the
/// same sums as one add per point). The buffer is flushed between chunks of points that cannot
/// fill it (see [`Self::feed`]).
///
/// A point continues the run when its floor (glam's SIMD floor) equals the run's, one SIMD
/// compare; the buffer holds the floors, and the integer keys are made once per run, at the
/// flush. (Two floors beyond the `i32` range that saturate to one key make two runs, which the
/// sort then merges.) Criterion `2_voxel_grid` medians on the 2-core machine, from a loop that
/// branched on a new run and made the key per point (after: two runs): ball_on_table
/// 349 -> 322-339 us, cap_on_can 107 -> 91-106 us, clutter_4_objects 302 -> 279-308 us,
/// table_oblique 656 -> 461-480 us.
pub(crate) struct PointRunBuilder<const WANT_MAP: bool> {
    /// `1 / leaf` per axis (unused when the leaf is unusable).
    inv3: Vec3A,
    leaf_m: f32,
    /// False when the grid is empty whatever is fed: an unusable leaf, or too many points.
    usable: bool,
    /// Points fed so far.
    fed: usize,
    out: PointRuns,
    /// Whether a finite point has come (the open run exists).
    started: bool,
    run_floor: Vec3A,
    run_sum: Vec3A,
    run_len: u32,
    slot_floors: [Vec3A; RUN_BUFFER],
    slot_sums: [(Vec3A, u32); RUN_BUFFER],
    slot: usize,
    /// Runs flushed before the buffer's first slot.
    flushed: u32,
}

impl<const WANT_MAP: bool> PointRunBuilder<WANT_MAP> {
    /// A builder for the grid of `params`, with room for `points` points (it grows past them).
    pub(crate) fn new(params: &VoxelGridParams, points: usize) -> Self {
        let leaf = params.leaf_m;
        let usable = leaf.is_finite() && leaf > 0.0;
        Self {
            inv3: Vec3A::splat(1.0 / leaf),
            leaf_m: leaf,
            usable,
            fed: 0,
            out: PointRuns {
                keys: Vec::with_capacity(if usable { points } else { 0 }),
                sums: Vec::with_capacity(if usable { points } else { 0 }),
                run_of_point: Vec::with_capacity(if WANT_MAP && usable { points } else { 0 }),
            },
            started: false,
            run_floor: Vec3A::ZERO,
            run_sum: Vec3A::ZERO,
            run_len: 0,
            slot_floors: [Vec3A::ZERO; RUN_BUFFER],
            slot_sums: [(Vec3A::ZERO, 0); RUN_BUFFER],
            slot: 0,
            flushed: 0,
        }
    }

    /// Adds the next points, in order; non-finite points are passed over.
    pub(crate) fn feed(&mut self, points_m: &[Vec3]) {
        self.fed = self.fed.saturating_add(points_m.len());
        if !self.usable || u32::try_from(self.fed).is_err() {
            self.usable = false;
            return;
        }
        let mut rest = points_m;
        if !self.started {
            let Some(first) = rest.iter().position(|p| Vec3A::from(*p).is_finite()) else {
                if WANT_MAP {
                    self.out.run_of_point.extend(std::iter::repeat_n(u32::MAX, rest.len()));
                }
                return;
            };
            if WANT_MAP {
                self.out.run_of_point.extend(std::iter::repeat_n(u32::MAX, first));
                self.out.run_of_point.push(0);
            }
            let q = Vec3A::from(rest[first]);
            self.run_floor = (q * self.inv3).floor();
            self.run_sum = q;
            self.run_len = 1;
            self.slot_floors[0] = self.run_floor;
            self.started = true;
            rest = &rest[first + 1..];
        }
        let inv3 = self.inv3;
        let (mut run_floor, mut run_sum, mut run_len, mut slot) = (self.run_floor, self.run_sum, self.run_len, self.slot);
        // Chunks of points that cannot fill the buffer (each point takes at most one slot), so the
        // per-point loop holds no call, and the run's sum stays in a register instead of going
        // through the stack around a flush. The buffer is flushed between chunks once half full.
        // `dorsal bench --frames 4 --repeat 10` voxel stage median, alternated runs on the 2-core
        // machine (loaded): 0.444-0.492 -> 0.392-0.436 ms (3.5 M more instructions over 52 frames).
        let mut pos = 0;
        while pos < rest.len() {
            let room = RUN_BUFFER - 1 - slot;
            let chunk = &rest[pos..rest.len().min(pos + room)];
            pos += chunk.len();
            for p in chunk {
                let q = Vec3A::from(*p);
                if !q.is_finite() {
                    if WANT_MAP {
                        self.out.run_of_point.push(u32::MAX);
                    }
                    continue;
                }
                let f = (q * inv3).floor();
                let same = f.cmpeq(run_floor).all();
                self.slot_sums[slot & RUN_SLOT_MASK] = (run_sum, run_len);
                slot += usize::from(!same);
                run_floor = f;
                run_sum = Vec3A::select(glam::BVec3A::splat(same), run_sum + q, q);
                run_len = u32::from(same) * run_len + 1;
                self.slot_floors[slot & RUN_SLOT_MASK] = f;
                if WANT_MAP {
                    self.out.run_of_point.push(self.flushed + slot as u32);
                }
            }
            if slot >= RUN_BUFFER / 2 {
                // Flush the finished runs; the open one moves to slot 0.
                self.flush(slot);
                self.flushed += slot as u32;
                self.slot_floors[0] = self.slot_floors[slot];
                slot = 0;
            }
        }
        (self.run_floor, self.run_sum, self.run_len, self.slot) = (run_floor, run_sum, run_len, slot);
    }

    /// Moves the runs of the buffer's first `count` slots to the output.
    fn flush(&mut self, count: usize) {
        self.out.keys.extend(self.slot_floors[..count].iter().map(|&f| key_of_floor(f)));
        self.out.sums.extend(self.slot_sums[..count].iter().map(|&(s, n)| (Vec3::from(s), n)));
    }

    /// The runs of all the points fed (the open run closed).
    fn into_runs(mut self) -> PointRuns {
        if self.started {
            self.slot_sums[self.slot] = (self.run_sum, self.run_len);
            self.flush(self.slot + 1);
        }
        self.out
    }

    /// The grid of all the points fed, and with `WANT_MAP` the voxel of each point (`u32::MAX`
    /// for a non-finite point, and for every point when the grid is empty).
    fn finish_with_map(self) -> (VoxelGrid, Vec<u32>) {
        let (leaf, fed, usable) = (self.leaf_m, self.fed, self.usable);
        let empty = || {
            let map = if WANT_MAP { vec![u32::MAX; fed] } else { Vec::new() };
            (VoxelGrid { leaf_m: leaf, ..VoxelGrid::default() }, map)
        };
        if !usable {
            return empty();
        }
        let runs = self.into_runs();
        if runs.keys.is_empty() {
            return empty();
        }
        let (grid, voxel_of_run) = runs_by_sort::<WANT_MAP>(&runs.keys, &runs.sums, leaf);
        let map = runs
            .run_of_point
            .iter()
            .map(|&r| if r == u32::MAX { u32::MAX } else { voxel_of_run[r as usize] })
            .collect();
        (grid, map)
    }
}

impl PointRunBuilder<false> {
    /// The grid of all the points fed: [`voxel_grid`] of them.
    pub(crate) fn finish(self) -> VoxelGrid {
        self.finish_with_map().0
    }
}

/// The grid of the runs (keys and sums) by sorting them ([`sort_by_key3`]), and with `WANT_MAP`
/// the voxel of each run.
fn runs_by_sort<const WANT_MAP: bool>(keys: &[VoxelKey], sums: &[(Vec3, u32)], leaf: f32) -> (VoxelGrid, Vec<u32>) {
    let order = match key_order(keys) {
        KeyOrder::Linear(packed) => return merge_sorted_runs::<WANT_MAP>(&packed, keys, sums, leaf),
        KeyOrder::Indices(order) => order,
    };
    let mut grid = VoxelGrid::with_capacity(leaf, keys.len());
    let mut voxel_of_run: Vec<u32> = vec![0; if WANT_MAP { keys.len() } else { 0 }];
    let mut run_key: Option<VoxelKey> = None;
    let mut sum = Vec3::ZERO;
    let mut count = 0u32;
    for &t in &order {
        let k = keys[t as usize];
        if run_key != Some(k) {
            if let Some(rk) = run_key {
                grid.keys.push(rk);
                grid.centroids_m.push(sum / count as f32);
                grid.point_counts.push(count);
            }
            run_key = Some(k);
            sum = Vec3::ZERO;
            count = 0;
        }
        if let Some(slot) = voxel_of_run.get_mut(t as usize) {
            *slot = grid.keys.len() as u32;
        }
        let (s, c) = sums[t as usize];
        sum += s;
        count += c;
    }
    if let Some(rk) = run_key {
        grid.keys.push(rk);
        grid.centroids_m.push(sum / count as f32);
        grid.point_counts.push(count);
    }
    (grid, voxel_of_run)
}

/// [`runs_by_sort`] on the radix-sorted runs `packed` (`linear key << 32 | run`): a run joins the
/// voxel before it when its linear key is the same. Most voxels hold one or two runs, so that
/// test is close to a coin toss, and the loop has no branch on it: each run writes its key and
/// the voxel's running sum into the current slot of a small buffer, which advances by one at a
/// new key, and the buffer is flushed once half full. The sums are added in the same order as
/// one add per run from zero, so the grid is the same as the branching loop's. `dorsal bench
/// --repeat 3` voxel stage median, branching -> branch-free, alternated runs on the 2-core
/// machine: 0.274-0.294 -> 0.266-0.271 ms.
fn merge_sorted_runs<const WANT_MAP: bool>(
    packed: &[u64],
    keys: &[VoxelKey],
    sums: &[(Vec3, u32)],
    leaf: f32,
) -> (VoxelGrid, Vec<u32>) {
    let mut grid = VoxelGrid::with_capacity(leaf, keys.len());
    let mut voxel_of_run: Vec<u32> = vec![0; if WANT_MAP { keys.len() } else { 0 }];
    let Some((&first, rest)) = packed.split_first() else {
        return (grid, voxel_of_run);
    };
    let run = |x: u64| (x & u64::from(u32::MAX)) as usize;
    let mut voxel_lin = first >> 32;
    let (s0, c0) = sums[run(first)];
    let mut sum = Vec3A::ZERO + Vec3A::from(s0);
    let mut count = c0;
    let mut slot_keys = [[0i32; 3]; RUN_BUFFER];
    let mut slot_sums = [(Vec3A::ZERO, 0u32); RUN_BUFFER];
    let mut slot = 0usize;
    slot_keys[0] = keys[run(first)];
    let mut flushed = 0u32;
    if let Some(v) = voxel_of_run.get_mut(run(first)) {
        *v = 0;
    }
    let flush = |grid: &mut VoxelGrid, keys: &[VoxelKey], sums: &[(Vec3A, u32)]| {
        grid.keys.extend_from_slice(keys);
        grid.centroids_m
            .extend(sums.iter().map(|&(s, n)| Vec3::from(s / n as f32)));
        grid.point_counts.extend(sums.iter().map(|&(_, n)| n));
    };
    // In chunks that cannot fill the buffer, as in `PointRunBuilder::feed` (no call in the
    // per-run loop).
    let mut pos = 0;
    while pos < rest.len() {
        let room = RUN_BUFFER - 1 - slot;
        let chunk = &rest[pos..rest.len().min(pos + room)];
        pos += chunk.len();
        for &x in chunk {
            let t = run(x);
            let same = x >> 32 == voxel_lin;
            slot_sums[slot & RUN_SLOT_MASK] = (sum, count);
            slot += usize::from(!same);
            voxel_lin = x >> 32;
            let (s, c) = sums[t];
            let s = Vec3A::from(s);
            sum = Vec3A::select(glam::BVec3A::splat(same), sum + s, Vec3A::ZERO + s);
            count = u32::from(same) * count + c;
            slot_keys[slot & RUN_SLOT_MASK] = keys[t];
            if WANT_MAP {
                voxel_of_run[t] = flushed + slot as u32;
            }
        }
        if slot >= RUN_BUFFER / 2 {
            flush(&mut grid, &slot_keys[..slot], &slot_sums[..slot]);
            flushed += slot as u32;
            slot_keys[0] = slot_keys[slot];
            slot = 0;
        }
    }
    slot_sums[slot] = (sum, count);
    flush(&mut grid, &slot_keys[..=slot], &slot_sums[..=slot]);
    (grid, voxel_of_run)
}

/// The key of `f = t.floor()`: `floor(t)` per axis as `i32` (saturating; `t` finite). The floor is
/// glam's SIMD floor, without a libm call (exact for every finite value: it truncates below 2^23
/// and corrects down, and passes larger values, which are integers already); then saturating
/// casts. The same keys as a scalar `t as i32` corrected by one below a negative fraction, in
/// about half the instructions.
///
/// Whole numbers below `2^22` in magnitude (every coordinate within 8 km of the camera at 2 mm
/// voxels) skip the casts, whose range and NaN tests took most of the run buffer's flush
/// (`perf annotate`): `f + 1.5 * 2^23` is then exact and lies in `[2^23, 2^24)`, where the
/// float's low bits are `f + 2^22` (one SIMD add for the three lanes, and an integer subtraction
/// per lane). Larger values take the saturating casts. `dorsal bench --frames 4 --repeat 10`, 3
/// alternated pairs on the 2-core machine: crop stage (which sums the runs and flushes them)
/// 0.299-0.301 -> 0.262-0.264 ms.
#[inline]
fn key_of_floor(f: Vec3A) -> VoxelKey {
    /// `1.5 * 2^23`.
    const MAGIC: f32 = 12_582_912.0;
    /// The bits of `MAGIC`, whose mantissa holds `2^22`.
    const MAGIC_BITS: i32 = 0x4B40_0000;
    /// `2^22`: below it in magnitude, `f + MAGIC` is exact.
    const EXACT_BELOW: f32 = 4_194_304.0;
    if f.abs().cmplt(Vec3A::splat(EXACT_BELOW)).all() {
        let m = f + Vec3A::splat(MAGIC);
        // Reinterpreting as `i32` is exact: the bits lie in `[0x4B00_0000, 0x4B80_0000)`.
        let key = |v: f32| v.to_bits() as i32 - MAGIC_BITS;
        [key(m.x), key(m.y), key(m.z)]
    } else {
        [f.x as i32, f.y as i32, f.z as i32]
    }
}

/// The order of keys in `(k, j, i)` order, equal keys in index order.
#[derive(Debug)]
enum KeyOrder {
    /// Radix-sorted `linear key << 32 | index` (the linear key over the keys' bounding range).
    Linear(Vec<u64>),
    /// Sorted indices (a bounding range of more than 2^32 cells, or no keys).
    Indices(Vec<u32>),
}

/// The indices `0..keys.len()` sorted by key in `(k, j, i)` order, equal keys in index order
/// (so runs of equal keys are contiguous). A radix sort on a dense linear key over the keys'
/// bounding range when it has at most 2^32 cells, else a comparison sort.
pub(crate) fn sort_by_key3(keys: &[VoxelKey]) -> Vec<u32> {
    match key_order(keys) {
        KeyOrder::Linear(packed) => packed.iter().map(|&x| x as u32).collect(),
        KeyOrder::Indices(order) => order,
    }
}

/// See [`sort_by_key3`].
fn key_order(keys: &[VoxelKey]) -> KeyOrder {
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for k in keys {
        for a in 0..3 {
            lo[a] = lo[a].min(k[a]);
            hi[a] = hi[a].max(k[a]);
        }
    }
    if keys.is_empty() || u32::try_from(keys.len()).is_err() {
        return KeyOrder::Indices(Vec::new());
    }
    let dims: [u64; 3] = std::array::from_fn(|a| (i64::from(hi[a]) - i64::from(lo[a]) + 1) as u64);
    let cells = dims[0].checked_mul(dims[1]).and_then(|xy| xy.checked_mul(dims[2]));
    match cells {
        Some(c) if c <= 1u64 << 32 => {
            let bits = 64 - (c - 1).leading_zeros();
            let off = |k: &VoxelKey, a: usize| (i64::from(k[a]) - i64::from(lo[a])) as u64;
            let mut packed: Vec<u64> = keys
                .iter()
                .enumerate()
                .map(|(t, k)| {
                    let lin = (off(k, 2) * dims[1] + off(k, 1)) * dims[0] + off(k, 0);
                    (lin << 32) | t as u64
                })
                .collect();
            radix_sort_high(&mut packed, bits);
            KeyOrder::Linear(packed)
        }
        _ => {
            let mut idx: Vec<u32> = (0..keys.len() as u32).collect();
            idx.sort_unstable_by_key(|&t| {
                let k = keys[t as usize];
                (k[2], k[1], k[0], t)
            });
            KeyOrder::Indices(idx)
        }
    }
}

// (A counting sort over the grid rows `(j, k)` with a sort of each row, used before, took one
// pass over the keys instead of two and 3 % fewer instructions, but was slower: `dorsal bench
// --repeat 3` voxel stage median 0.305-0.334 -> 0.274-0.287 ms with the radix sort, alternated
// runs on the 2-core machine; criterion `2_voxel_grid` table_oblique 503-539 -> 419-467 us.)

/// Copies of [`radix_sort_high`]'s histograms (see there).
const HISTOGRAM_COPIES: usize = 4;

/// Stable LSD radix sort of `v` by bits `32 .. 32 + key_bits` (the payload in the low 32 bits
/// keeps its order among equal keys).
fn radix_sort_high(v: &mut Vec<u64>, key_bits: u32) {
    if key_bits == 0 || v.len() < 2 {
        return;
    }
    let passes = key_bits.div_ceil(RADIX_MAX_DIGIT_BITS);
    let digit_bits = key_bits.div_ceil(passes);
    // Histograms of a fixed size, the smallest that holds the digit (so that a masked digit
    // indexes them without a bounds check, and only that many counters are cleared).
    match digit_bits {
        0..=8 => radix_passes::<256>(v, passes as usize, digit_bits),
        9..=10 => radix_passes::<1024>(v, passes as usize, digit_bits),
        _ => radix_passes::<{ 1 << RADIX_MAX_DIGIT_BITS }>(v, passes as usize, digit_bits),
    }
}

/// [`radix_sort_high`]'s passes with `B >= 2^digit_bits` buckets per digit (`v.len()` fits in
/// `u32`: the callers' keys are indexed by `u32`).
///
/// All digits' histograms are counted in one pass, in [`HISTOGRAM_COPIES`] copies taken in turn:
/// neighbouring keys often share their high digit, and one counter incremented item after item
/// is a chain of loads and stores through memory. (The counting loop indexed one flat table
/// of `usize` through a slice per item, with bounds checks: about 27 instructions per item for
/// two digits. With fixed-size `u32` tables, [`key_order`]'s instructions fell 74.2 -> 48.4 M and
/// perceive's 923.0 -> 897.2 M; callgrind, `dorsal bench --frames 2`, 52 frames.)
fn radix_passes<const B: usize>(v: &mut Vec<u64>, passes: usize, digit_bits: u32) {
    let mask = (1u64 << digit_bits) - 1;
    let digit = |x: u64, pass: usize| ((x >> (32 + pass as u32 * digit_bits)) & mask) as usize % B;
    let mut copies = vec![[[0u32; B]; HISTOGRAM_COPIES]; passes];
    let mut chunks = v.chunks_exact(HISTOGRAM_COPIES);
    for chunk in chunks.by_ref() {
        for (pass, tables) in copies.iter_mut().enumerate() {
            for (table, &x) in tables.iter_mut().zip(chunk) {
                table[digit(x, pass)] += 1;
            }
        }
    }
    for (pass, tables) in copies.iter_mut().enumerate() {
        for &x in chunks.remainder() {
            tables[0][digit(x, pass)] += 1;
        }
    }
    let mut scratch = vec![0u64; v.len()];
    for (pass, tables) in copies.iter().enumerate() {
        // Exclusive prefix sums of the copies' totals: each digit's first slot.
        let mut next = [0u32; B];
        let mut total = 0u32;
        for (d, slot) in next.iter_mut().enumerate() {
            *slot = total;
            total += tables.iter().map(|t| t[d]).sum::<u32>();
        }
        for &x in v.iter() {
            let d = digit(x, pass);
            scratch[next[d] as usize] = x;
            next[d] += 1;
        }
        std::mem::swap(v, &mut scratch);
    }
}

/// The grid rows `(j, k)` of a [`VoxelGrid`]: `keys[r]` packs `(k, j)` so that packed order is
/// `(k, j)` order; the voxels of row `r` are `starts[r] .. starts[r + 1]`; `xs[v]` is voxel
/// `v`'s `i` key (contiguous, for the window walk).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct GridRows {
    keys: Vec<u64>,
    starts: Vec<u32>,
    xs: Vec<i32>,
}

/// Packs `(k, j)` into a `u64` that sorts like the pair; `None` outside the i32 range.
fn pack_row(k: i64, j: i64) -> Option<u64> {
    let off = -i64::from(i32::MIN);
    let (k, j) = (k + off, j + off);
    let range = 0..=(u32::MAX as i64);
    (range.contains(&k) && range.contains(&j)).then_some(((k as u64) << 32) | j as u64)
}

impl GridRows {
    /// The rows of `grid`.
    pub(crate) fn of(grid: &VoxelGrid) -> Self {
        let mut rows = GridRows { xs: Vec::with_capacity(grid.len()), ..GridRows::default() };
        let mut last = None;
        for (v, key) in grid.keys.iter().enumerate() {
            let packed = pack_row(i64::from(key[2]), i64::from(key[1])).unwrap_or(0);
            if last != Some(packed) {
                rows.keys.push(packed);
                rows.starts.push(v as u32);
                last = Some(packed);
            }
            rows.xs.push(key[0]);
        }
        rows.starts.push(grid.len() as u32);
        rows
    }
}

/// The part of one neighbouring grid row inside a voxel's cube: voxels `lo .. hi` (possibly
/// empty).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Window {
    /// First voxel in the window.
    pub(crate) lo: u32,
    /// One past the last voxel in the window.
    pub(crate) hi: u32,
}

/// The shape of a voxel neighbourhood: for each neighbouring row offset `(dk, dj)`, the
/// half-width `h` of the x-range `[i - h, i + h]` it contributes, in `(dk, dj)` order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Stencil {
    rows: Vec<(i64, i64, i32)>,
}

impl Stencil {
    /// The cube of Chebyshev radius `r` (all `(2r+1)^2` rows, half-width `r`).
    pub(crate) fn cube(r: u32) -> Self {
        let r = i64::from(r.min(MAX_STENCIL_RADIUS));
        Self { rows: (-r..=r).flat_map(|dk| (-r..=r).map(move |dj| (dk, dj, r as i32))).collect() }
    }

}

/// Largest stencil radius, voxels (a 33 x 33 row neighbourhood is far beyond any use here).
const MAX_STENCIL_RADIUS: u32 = 16;

/// Calls `f(v, windows)` for every voxel `v` in order: the voxels in `v`'s neighbourhood of
/// shape `stencil` (including `v`) are exactly the union of the windows `lo .. hi`, one per
/// stencil row that is occupied (some windows may be empty), in stencil row order, which is
/// increasing index order.
pub(crate) fn for_each_window(rows: &GridRows, stencil: &Stencil, mut f: impl FnMut(usize, &[Window])) {
    let offsets = &stencil.rows;
    let mut row_ptr = vec![0usize; offsets.len()];
    // Per occupied neighbouring row: its keys, its first voxel, the window (relative), half-width.
    let mut slices: Vec<(&[i32], u32, i32)> = Vec::with_capacity(offsets.len());
    let mut active: Vec<Window> = Vec::with_capacity(offsets.len());
    let n_rows = rows.keys.len();
    let xs = &rows.xs[..];
    for ri in 0..n_rows {
        let (start, stop) = (rows.starts[ri], rows.starts[ri + 1]);
        let key = rows.keys[ri];
        let (k0, j0) = ((key >> 32) as i64 + i64::from(i32::MIN), (key & 0xFFFF_FFFF) as i64 + i64::from(i32::MIN));
        active.clear();
        slices.clear();
        for (o, &(dk, dj, h)) in offsets.iter().enumerate() {
            let Some(target) = pack_row(k0 + dk, j0 + dj) else {
                continue;
            };
            let p = &mut row_ptr[o];
            while *p < n_rows && rows.keys[*p] < target {
                *p += 1;
            }
            if *p < n_rows && rows.keys[*p] == target {
                let (s, e) = (rows.starts[*p], rows.starts[*p + 1]);
                slices.push((&xs[s as usize..e as usize], s, h));
                active.push(Window { lo: s, hi: s });
            }
        }
        let Some(own) = xs.get(start as usize..stop as usize) else {
            continue;
        };
        for (v, &x) in (start..stop).zip(own) {
            for (w, &(row, base, h)) in active.iter_mut().zip(&slices) {
                let (x_lo, x_hi) = (x.saturating_sub(h), x.saturating_add(h));
                let mut a = (w.lo - base) as usize;
                while a < row.len() && row[a] < x_lo {
                    a += 1;
                }
                let mut b = ((w.hi - base) as usize).max(a);
                while b < row.len() && row[b] <= x_hi {
                    b += 1;
                }
                w.lo = base + a as u32;
                w.hi = base + b as u32;
            }
            f(v as usize, &active);
        }
    }
}

/// The 26-adjacency of the occupied voxels (keys within Chebyshev distance 1), compressed
/// sparse rows: the neighbours of voxel `v` are `neighbours[offsets[v] .. offsets[v + 1]]`, in
/// increasing index order, without `v` itself.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct VoxelAdjacency {
    /// Row offsets, `len() == voxel count + 1`.
    pub offsets: Vec<u32>,
    /// Neighbour indices.
    pub neighbours: Vec<u32>,
}

impl VoxelAdjacency {
    /// The neighbours of voxel `v` (empty when out of range).
    pub fn of(&self, v: usize) -> &[u32] {
        match (self.offsets.get(v), self.offsets.get(v + 1)) {
            (Some(&a), Some(&b)) => &self.neighbours[a as usize..b as usize],
            _ => &[],
        }
    }
}

/// Builds the 26-adjacency of `grid`.
///
/// The voxels are sorted by `(k, j, i)`, so they come in z-slices. The three slices `k - 1`,
/// `k`, `k + 1` around the current one are held as dense `x * y` tables of voxel indices (a
/// ring of three tables over the occupied x-y range plus one padding cell on each side, reused
/// from slice to slice and cleared voxel by voxel), and each voxel reads its 26 neighbour cells
/// directly, in `(dk, dj, di)` order, which is increasing index order. Where one slice table would
/// be much larger than the grid (a sparse cloud spread over a wide x-y range) the rows are merged
/// instead ([`row_adjacency`]); both give the same lists. Callgrind on `dorsal bench --frames 2`
/// (52 frames): 3.42 M -> 1.6 M instructions per frame.
pub fn voxel_adjacency(grid: &VoxelGrid) -> VoxelAdjacency {
    dense_adjacency(grid).unwrap_or_else(|| row_adjacency(grid))
}

/// Most cells of one slice table of [`dense_adjacency`] per voxel of the grid (plus
/// [`DENSE_SLICE_MIN_CELLS`]): beyond that, clearing and touching the tables costs more than the
/// row merge. A camera's surface gives several voxels per x-y cell of its bounding range (the
/// paper's crop box: 77 x 77 cells for about 12 000 voxels).
const DENSE_SLICE_CELLS_PER_VOXEL: usize = 8;

/// Cells of one slice table always allowed (64 Ki cells = 256 KiB per table).
const DENSE_SLICE_MIN_CELLS: usize = 1 << 16;

/// No voxel in a slice-table cell.
const EMPTY_CELL: u32 = u32::MAX;

/// The 26-adjacency by dense slice tables (see [`voxel_adjacency`]); `None` when a table would
/// be too large or the grid has `u32::MAX` voxels or more.
fn dense_adjacency(grid: &VoxelGrid) -> Option<VoxelAdjacency> {
    let n = grid.len();
    u32::try_from(n).ok().filter(|&m| m < EMPTY_CELL)?;
    let mut lo = [i64::MAX; 2];
    let mut hi = [i64::MIN; 2];
    for k in &grid.keys {
        for a in 0..2 {
            lo[a] = lo[a].min(i64::from(k[a]));
            hi[a] = hi[a].max(i64::from(k[a]));
        }
    }
    if n == 0 {
        return Some(VoxelAdjacency { offsets: vec![0], neighbours: Vec::new() });
    }
    // One padding cell on each side: every neighbour cell of a voxel is inside the table.
    let dx = usize::try_from(hi[0] - lo[0] + 3).ok()?;
    let dy = usize::try_from(hi[1] - lo[1] + 3).ok()?;
    let cells = dx.checked_mul(dy)?;
    if cells > DENSE_SLICE_CELLS_PER_VOXEL.saturating_mul(n).saturating_add(DENSE_SLICE_MIN_CELLS) {
        return None;
    }
    // The table cell of each voxel's (i, j), relative to the lower corner of its 3 x 3 block.
    let corner_of = |k: &VoxelKey| (i64::from(k[1]) - lo[1]) as usize * dx + (i64::from(k[0]) - lo[0]) as usize;
    let block = [0, 1, 2, dx, dx + 1, dx + 2, 2 * dx, 2 * dx + 1, 2 * dx + 2];
    let centre = &block[4];
    let mut tables = vec![EMPTY_CELL; 3 * cells];
    // The slice held by each table and its voxels.
    let mut held: [Option<(i32, usize, usize)>; 3] = [None; 3];
    // The z-slices: voxels `slices[s].1 .. slices[s].2` have `k = slices[s].0`.
    let mut slices: Vec<(i32, usize, usize)> = Vec::new();
    for (v, key) in grid.keys.iter().enumerate() {
        match slices.last_mut() {
            Some(last) if last.0 == key[2] => last.2 = v + 1,
            _ => slices.push((key[2], v, v + 1)),
        }
    }
    let mut offsets: Vec<u32> = Vec::with_capacity(n + 1);
    offsets.push(0);
    // At most 26 neighbours each: no regrowth (untouched capacity costs nothing).
    let mut neighbours: Vec<u32> = Vec::with_capacity(n * 26);
    for (s, &(k, start, stop)) in slices.iter().enumerate() {
        // Hold slices k - 1, k, k + 1 (those that are occupied), each in table k mod 3.
        let around = [s.checked_sub(1).and_then(|p| slices.get(p)), Some(&slices[s]), slices.get(s + 1)];
        for (dk, slice) in (-1i64..=1).zip(around) {
            let Some(&(kk, a, b)) = slice else { continue };
            if i64::from(kk) != i64::from(k) + dk {
                continue;
            }
            let t = kk.rem_euclid(3) as usize;
            if held[t].is_some_and(|h| h.0 == kk) {
                continue;
            }
            let table = &mut tables[t * cells..(t + 1) * cells];
            if let Some((_, ha, hb)) = held[t] {
                for key in &grid.keys[ha..hb] {
                    table[corner_of(key) + centre] = EMPTY_CELL;
                }
            }
            for (v, key) in grid.keys[a..b].iter().enumerate() {
                table[corner_of(key) + centre] = (a + v) as u32;
            }
            held[t] = Some((kk, a, b));
        }
        // The tables of slices k - 1, k, k + 1 that are held (absent slices have no voxels).
        let views: [Option<&[u32]>; 3] = std::array::from_fn(|d| {
            let kk = i64::from(k) + d as i64 - 1;
            let t = kk.rem_euclid(3) as usize;
            held[t]
                .is_some_and(|h| i64::from(h.0) == kk)
                .then(|| &tables[t * cells..(t + 1) * cells])
        });
        let mut found = [0u32; 27];
        for (v, key) in (start..stop).zip(&grid.keys[start..stop]) {
            let corner = corner_of(key);
            let mut count = 0usize;
            for (d, view) in views.iter().enumerate() {
                let Some(table) = view else { continue };
                let Some(cube) = table.get(corner..corner + block[8] + 1) else { continue };
                for (b, &o) in block.iter().enumerate() {
                    let u = cube[o];
                    // Branch-free: write every cell, advance past occupied ones (not v itself).
                    found[count] = u;
                    count += usize::from(u != EMPTY_CELL && !(d == 1 && b == 4));
                }
            }
            neighbours.extend_from_slice(&found[..count]);
            offsets.push(neighbours.len() as u32);
            debug_assert!(offsets.len() == v + 2);
        }
    }
    Some(VoxelAdjacency { offsets, neighbours })
}

/// [`voxel_adjacency`] by merging sorted grid rows: one monotone pointer per neighbouring row.
fn row_adjacency(grid: &VoxelGrid) -> VoxelAdjacency {
    let rows = GridRows::of(grid);
    let n = grid.len();
    let mut offsets = Vec::with_capacity(n + 1);
    // At most 26 neighbours each: no regrowth (untouched capacity costs nothing).
    let mut neighbours: Vec<u32> = Vec::with_capacity(n * 26);
    offsets.push(0);
    let offsets_rows = &Stencil::cube(1).rows;
    let mut row_ptr = vec![0usize; offsets_rows.len()];
    // Per occupied neighbouring row: its keys, its first voxel, the sweep position.
    let mut nbs: Vec<(&[i32], u32, usize)> = Vec::with_capacity(offsets_rows.len());
    let n_rows = rows.keys.len();
    let xs = &rows.xs[..];
    for ri in 0..n_rows {
        let (start, stop) = (rows.starts[ri], rows.starts[ri + 1]);
        let key = rows.keys[ri];
        let (k0, j0) = ((key >> 32) as i64 + i64::from(i32::MIN), (key & 0xFFFF_FFFF) as i64 + i64::from(i32::MIN));
        nbs.clear();
        for (o, &(dk, dj, _)) in offsets_rows.iter().enumerate() {
            let Some(target) = pack_row(k0 + dk, j0 + dj) else {
                continue;
            };
            let p = &mut row_ptr[o];
            while *p < n_rows && rows.keys[*p] < target {
                *p += 1;
            }
            if *p < n_rows && rows.keys[*p] == target {
                let (s, e) = (rows.starts[*p], rows.starts[*p + 1]);
                nbs.push((&xs[s as usize..e as usize], s, 0));
            }
        }
        let Some(own) = xs.get(start as usize..stop as usize) else {
            continue;
        };
        for (v, &x) in (start..stop).zip(own) {
            let (x_lo, x_hi) = (x.saturating_sub(1), x.saturating_add(1));
            for (row, base, pos) in nbs.iter_mut() {
                let mut a = *pos;
                while a < row.len() && row[a] < x_lo {
                    a += 1;
                }
                *pos = a;
                while a < row.len() && row[a] <= x_hi {
                    let u = *base + a as u32;
                    if u != v {
                        neighbours.push(u);
                    }
                    a += 1;
                }
            }
            offsets.push(neighbours.len() as u32);
        }
    }
    VoxelAdjacency { offsets, neighbours }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SeededRng;

    fn random_points(rng: &mut SeededRng, n: usize, half_m: f64) -> Vec<Vec3> {
        (0..n)
            .map(|_| {
                Vec3::new(
                    rng.uniform_range(-half_m, half_m) as f32,
                    rng.uniform_range(-half_m, half_m) as f32,
                    rng.uniform_range(0.1, 0.1 + 2.0 * half_m) as f32,
                )
            })
            .collect()
    }

    fn key(p: Vec3, leaf: f32) -> VoxelKey {
        let inv = 1.0 / leaf;
        [(p.x * inv).floor() as i32, (p.y * inv).floor() as i32, (p.z * inv).floor() as i32]
    }

    #[test]
    fn grid_is_exact_one_voxel_per_distinct_key_with_correct_centroids() {
        let mut rng = SeededRng::new(3);
        let points = random_points(&mut rng, 20_000, 0.02);
        let params = VoxelGridParams::default();
        let grid = voxel_grid(&points, &params);
        // Reference: a BTreeMap keyed on (k, j, i).
        let mut reference = std::collections::BTreeMap::<(i32, i32, i32), (glam::DVec3, u32)>::new();
        for p in &points {
            let k = key(*p, params.leaf_m);
            let e = reference.entry((k[2], k[1], k[0])).or_insert((glam::DVec3::ZERO, 0));
            e.0 += p.as_dvec3();
            e.1 += 1;
        }
        assert_eq!(grid.len(), reference.len());
        assert!(grid.keys.windows(2).all(|w| (w[0][2], w[0][1], w[0][0]) < (w[1][2], w[1][1], w[1][0])));
        for (v, ((kk, kj, ki), (sum, n))) in reference.iter().enumerate() {
            assert_eq!(grid.keys[v], [*ki, *kj, *kk]);
            assert_eq!(grid.point_counts[v], *n);
            let c = (*sum / f64::from(*n)).as_vec3();
            assert!((grid.centroids_m[v] - c).length() < 1e-6, "voxel {v}");
            // The centroid lies in its own voxel.
            let lo = Vec3::new(*ki as f32, *kj as f32, *kk as f32) * params.leaf_m;
            assert!(grid.centroids_m[v].cmpge(lo - 1e-6).all());
            assert!(grid.centroids_m[v].cmple(lo + params.leaf_m + 1e-6).all());
        }
        assert_eq!(grid.point_counts.iter().sum::<u32>() as usize, points.len());
    }

    #[test]
    fn coarse_grid_nests_the_fine_voxels_in_their_parent_cells() {
        let mut rng = SeededRng::new(11);
        // A dense blob, a sparse spread (wider than the slab table at 2 mm x 2), and a noisy
        // slanted surface whose depths are quantised to 1 mm like a D435's (whole slabs of
        // centroids on 4 mm faces).
        let mut clouds = vec![random_points(&mut rng, 20_000, 0.02), random_points(&mut rng, 3_000, 0.6)];
        clouds.push(
            (0..8_000)
                .map(|i| {
                    let (u, v) = ((i % 100) as f32 * 1e-3, (i / 100) as f32 * 1e-3);
                    let z = 0.2 + 0.3 * u + (5e-4 * rng.gaussian()) as f32;
                    Vec3::new(u - 0.05, v - 0.04, (z * 1e3).round() * 1e-3)
                })
                .collect(),
        );
        for (c, points) in clouds.iter().enumerate() {
            let fine = voxel_grid(points, &VoxelGridParams::default());
            for factor in [2, 3, 4] {
                let params = VoxelGridParams { leaf_m: fine.leaf_m * factor as f32 };
                let (coarse, map) = coarse_grid(&fine, &params);
                let mut reference = std::collections::BTreeMap::<(i32, i32, i32), (glam::DVec3, u32)>::new();
                for (k, p) in fine.keys.iter().zip(&fine.centroids_m) {
                    let q = k.map(|x| x.div_euclid(factor));
                    let e = reference.entry((q[2], q[1], q[0])).or_insert((glam::DVec3::ZERO, 0));
                    e.0 += p.as_dvec3();
                    e.1 += 1;
                }
                assert_eq!(coarse.len(), reference.len(), "cloud {c} factor {factor}");
                for (v, ((kk, kj, ki), (sum, count))) in reference.iter().enumerate() {
                    assert_eq!(coarse.keys[v], [*ki, *kj, *kk]);
                    assert_eq!(coarse.point_counts[v], *count);
                    assert!((coarse.centroids_m[v] - (*sum / f64::from(*count)).as_vec3()).length() < 1e-6);
                }
                for (f, &cell) in map.iter().enumerate() {
                    assert_eq!(coarse.keys[cell as usize], fine.keys[f].map(|x| x.div_euclid(factor)));
                }
            }
            // A leaf that is not a whole multiple bins the centroids instead.
            let odd = VoxelGridParams { leaf_m: 0.005 };
            assert_eq!(coarse_grid(&fine, &odd), voxel_grid_indexed(&fine.centroids_m, &odd));
        }
        let empty = coarse_grid(&VoxelGrid::default(), &VoxelGridParams { leaf_m: 0.004 });
        assert!(empty.0.is_empty() && empty.1.is_empty());
    }

    /// Consecutive points in the same voxel, as an organized cloud's neighbouring pixels are:
    /// runs of 1 to 7 points, thousands of them (many buffer flushes, runs across them), with
    /// non-finite points before, inside and between runs.
    fn runs_with_gaps(rng: &mut SeededRng, leaf: f32) -> Vec<Vec3> {
        let mut points = vec![Vec3::NAN, Vec3::INFINITY];
        for r in 0..3_000 {
            let cell = Vec3::new(
                (r % 37) as f32,
                ((r / 37) % 11) as f32,
                (100 + r / 407) as f32,
            ) * leaf;
            for k in 0..1 + (rng.next_u64() % 7) as usize {
                let inside = Vec3::new(0.05 + 0.9 * rng.uniform() as f32, 0.5, 0.5) * leaf;
                points.push(cell + inside);
                if (r + k) % 97 == 0 {
                    points.push(Vec3::new(f32::NAN, 0.0, 0.2));
                }
            }
        }
        points
    }

    #[test]
    fn runs_of_points_across_buffer_flushes_give_the_exact_grid_and_map() {
        let mut rng = SeededRng::new(21);
        let leaf = 0.002f32;
        let points = runs_with_gaps(&mut rng, leaf);
        let params = VoxelGridParams { leaf_m: leaf };
        let (grid, map) = voxel_grid_indexed(&points, &params);
        assert_eq!(grid, voxel_grid(&points, &params));
        let mut reference =
            std::collections::BTreeMap::<(i32, i32, i32), (glam::DVec3, u32)>::new();
        for p in points.iter().filter(|p| p.is_finite()) {
            let k = key(*p, leaf);
            let e = reference
                .entry((k[2], k[1], k[0]))
                .or_insert((glam::DVec3::ZERO, 0));
            e.0 += p.as_dvec3();
            e.1 += 1;
        }
        assert_eq!(grid.len(), reference.len());
        for (v, ((kk, kj, ki), (sum, n))) in reference.iter().enumerate() {
            assert_eq!(grid.keys[v], [*ki, *kj, *kk]);
            assert_eq!(grid.point_counts[v], *n);
            assert!(
                (grid.centroids_m[v] - (*sum / f64::from(*n)).as_vec3()).length() < 1e-6,
                "voxel {v}"
            );
        }
        for (p, &v) in points.iter().zip(&map) {
            if p.is_finite() {
                assert_eq!(grid.keys[v as usize], key(*p, leaf));
            } else {
                assert_eq!(v, u32::MAX);
            }
        }
        // All points in one voxel: one run through every flush.
        let same = vec![Vec3::new(0.0101, 0.0203, 0.2005); 1_000];
        let g = voxel_grid(&same, &params);
        assert_eq!((g.len(), g.point_counts[0]), (1, 1_000));
        assert!((g.centroids_m[0] - same[0]).length() < 1e-6);
    }

    #[test]
    fn points_fed_in_pieces_give_the_grid_and_map_of_all_at_once() {
        // The crop hands its points over a buffer at a time; any split must give the same grid,
        // bit for bit, and the same point-to-voxel map. Pieces of 0 to 600 points, so runs and
        // buffer flushes cross piece boundaries, and leading pieces with no finite point.
        let mut rng = SeededRng::new(22);
        let leaf = 0.002f32;
        let params = VoxelGridParams { leaf_m: leaf };
        let mut points = vec![Vec3::NAN; 300];
        points.extend(runs_with_gaps(&mut rng, leaf));
        let whole = voxel_grid_indexed(&points, &params);
        assert!(whole.0.len() > 2_000);
        for split in 0..6 {
            let mut fine = PointRunBuilder::<false>::new(&params, 16);
            let mut mapped = PointRunBuilder::<true>::new(&params, 16);
            let mut rest = points.as_slice();
            while !rest.is_empty() {
                let n = match split {
                    0 => 1,
                    1 => 255,
                    _ => rng.below(601),
                }
                .min(rest.len());
                fine.feed(&rest[..n]);
                mapped.feed(&rest[..n]);
                rest = &rest[n..];
            }
            assert_eq!(fine.finish(), whole.0, "split {split}");
            assert_eq!(mapped.finish_with_map(), whole, "split {split}");
        }
        // Nothing finite, nothing at all, or an unusable leaf: an empty grid, the map all `MAX`.
        let mut none = PointRunBuilder::<true>::new(&params, 4);
        none.feed(&[Vec3::NAN; 5]);
        none.feed(&[]);
        let (grid, map) = none.finish_with_map();
        assert!(grid.is_empty() && map == vec![u32::MAX; 5]);
        assert!(PointRunBuilder::<false>::new(&params, 0).finish().is_empty());
        let mut bad_leaf = PointRunBuilder::<true>::new(&VoxelGridParams { leaf_m: f32::NAN }, 4);
        bad_leaf.feed(&points[300..400]);
        let (grid, map) = bad_leaf.finish_with_map();
        assert!(grid.is_empty() && grid.leaf_m.is_nan() && map == vec![u32::MAX; 100]);
    }

    #[test]
    fn indexed_grid_maps_every_point_to_the_voxel_holding_it() {
        let mut rng = SeededRng::new(4);
        let mut points = random_points(&mut rng, 5_000, 0.02);
        points[17] = Vec3::NAN;
        let params = VoxelGridParams { leaf_m: 0.004 };
        let (grid, map) = voxel_grid_indexed(&points, &params);
        assert_eq!(grid, voxel_grid(&points, &params));
        assert_eq!(map.len(), points.len());
        assert_eq!(map[17], u32::MAX);
        let mut counts = vec![0u32; grid.len()];
        for (p, &v) in points.iter().zip(&map) {
            if p.is_finite() {
                assert_eq!(grid.keys[v as usize], key(*p, params.leaf_m));
                counts[v as usize] += 1;
            }
        }
        assert_eq!(counts, grid.point_counts);
        let (empty, map) = voxel_grid_indexed(&points, &VoxelGridParams { leaf_m: 0.0 });
        assert!(empty.is_empty() && map.iter().all(|&v| v == u32::MAX));
    }

    #[test]
    fn key_sort_matches_a_reference_sort_with_ties_in_index_order() {
        let mut rng = SeededRng::new(31);
        // Duplicated keys (ties keep index order), negative keys, long rows (> 32 keys) and
        // short ones, in random order.
        let mut keys: Vec<VoxelKey> = (0..3_000)
            .map(|_| [rng.below(200) as i32 - 100, rng.below(5) as i32 - 2, rng.below(4) as i32 - 1])
            .collect();
        keys.extend((0..500).map(|i| [i % 7, 40, 3]));
        let got = sort_by_key3(&keys);
        let mut expected: Vec<u32> = (0..keys.len() as u32).collect();
        expected.sort_by_key(|&t| {
            let k = keys[t as usize];
            (k[2], k[1], k[0], t)
        });
        assert_eq!(got, expected);
        // Sparse over a wide range (10^6 rows for 400 keys): same order.
        let sparse: Vec<VoxelKey> = (0..400)
            .map(|_| [rng.below(3) as i32, rng.below(1000) as i32, rng.below(1000) as i32 - 500])
            .collect();
        let mut expected: Vec<u32> = (0..sparse.len() as u32).collect();
        expected.sort_by_key(|&t| {
            let k = sparse[t as usize];
            (k[2], k[1], k[0], t)
        });
        assert_eq!(sort_by_key3(&sparse), expected);
    }

    #[test]
    fn radix_sort_is_stable_for_every_key_width_and_length() {
        // Every key width from 1 to 32 bits (1-3 passes, each table size), lengths that do and
        // do not fill whole histogram copies, keys that fill the top digit and many ties.
        let mut rng = SeededRng::new(77);
        for key_bits in 1..=32u32 {
            for len in [2usize, 3, 5, 257, 1_003] {
                let top = if key_bits == 32 { u64::from(u32::MAX) } else { (1u64 << key_bits) - 1 };
                let v: Vec<u64> = (0..len)
                    .map(|t| {
                        let key = match t % 3 {
                            0 => top,
                            1 => rng.below(4) as u64 & top,
                            _ => rng.next_u64() & top,
                        };
                        (key << 32) | t as u64
                    })
                    .collect();
                let mut expected = v.clone();
                expected.sort_by_key(|&x| (x >> 32, x & u64::from(u32::MAX)));
                let mut got = v;
                radix_sort_high(&mut got, key_bits);
                assert_eq!(got, expected, "{key_bits} bits, {len} items");
            }
        }
    }

    #[test]
    fn huge_extent_uses_the_fallback_sort_and_stays_exact() {
        // 2^40 cells: too many for the 32-bit radix key.
        let points = vec![
            Vec3::new(1000.0, -1000.0, 500.0),
            Vec3::new(-1000.0, 1000.0, 0.1),
            Vec3::new(1000.0, -1000.0, 500.0),
            Vec3::new(0.0, 0.0, 0.0),
        ];
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        assert_eq!(grid.len(), 3);
        assert_eq!(grid.point_counts.iter().sum::<u32>(), 4);
        assert!(grid.keys.windows(2).all(|w| (w[0][2], w[0][1], w[0][0]) < (w[1][2], w[1][1], w[1][0])));
    }

    #[test]
    fn keys_are_the_saturated_floor_of_every_finite_value() {
        let values = [
            0.0f32, -0.0, 0.5, -0.5, 1.0, -1.0, 0.999_999_9, -0.999_999_9, 1e-30, -1e-30, 123.456, -123.456,
            8_388_607.5, -8_388_607.5, 8_388_608.0, -8_388_609.0, 3e9, -3e9, f32::MAX, f32::MIN, 2_147_483_520.0,
            -2_147_483_648.0,
            // Around the end of the exact range of `key_of_floor`'s fast path (2^22).
            4_194_303.0, 4_194_303.5, -4_194_303.0, -4_194_303.5, 4_194_304.0, -4_194_304.0, 4_194_305.0, -4_194_305.0,
            2_097_151.5, -2_097_152.5, 123_456.75, -123_456.75,
        ];
        let floor_sat = |t: f32| (t.floor() as i64).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        for &x in &values {
            let k = key_of_floor(Vec3A::new(x, -x, x * 0.5).floor());
            assert_eq!(k, [floor_sat(x), floor_sat(-x), floor_sat(x * 0.5)], "{x}");
        }
        // Random values on either side of the fast path's range, at every scale.
        let mut rng = SeededRng::new(23);
        for _ in 0..100_000 {
            let v = Vec3A::from_array(std::array::from_fn(|_| {
                let scale = 2f64.powi(rng.below(26) as i32 - 2);
                rng.uniform_range(-scale, scale) as f32
            }));
            assert_eq!(key_of_floor(v.floor()), v.to_array().map(floor_sat), "{v}");
        }
    }

    #[test]
    fn degenerate_inputs_give_empty_grids() {
        let p = vec![Vec3::new(0.0, 0.0, 0.2)];
        assert!(voxel_grid(&[], &VoxelGridParams::default()).is_empty());
        assert!(voxel_grid(&[Vec3::NAN], &VoxelGridParams::default()).is_empty());
        assert!(voxel_grid(&p, &VoxelGridParams { leaf_m: 0.0 }).is_empty());
        assert!(voxel_grid(&p, &VoxelGridParams { leaf_m: f32::NAN }).is_empty());
        assert_eq!(voxel_grid(&p, &VoxelGridParams::default()).len(), 1);
    }

    #[test]
    fn adjacency_matches_brute_force_26_neighbourhood() {
        let mut rng = SeededRng::new(9);
        let points = random_points(&mut rng, 3_000, 0.01);
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        let adj = voxel_adjacency(&grid);
        assert_eq!(adj.offsets.len(), grid.len() + 1);
        for v in 0..grid.len() {
            let expected: Vec<u32> = (0..grid.len() as u32)
                .filter(|&w| {
                    w as usize != v
                        && (0..3).all(|a| (grid.keys[v][a] - grid.keys[w as usize][a]).abs() <= 1)
                })
                .collect();
            assert_eq!(adj.of(v), expected.as_slice(), "voxel {v}");
        }
        assert!(adj.of(grid.len()).is_empty());
    }

    #[test]
    fn dense_and_row_adjacency_agree_including_negative_keys_and_gaps() {
        let mut rng = SeededRng::new(21);
        // Around the origin (negative keys), with empty z-slices between occupied ones.
        let mut points: Vec<Vec3> = (0..4_000)
            .map(|_| {
                let z = [-0.011, -0.009, -0.001, 0.0, 0.001, 0.003, 0.0052][rng.below(7)] as f32;
                Vec3::new(rng.uniform_range(-0.01, 0.01) as f32, rng.uniform_range(-0.01, 0.01) as f32, z)
            })
            .collect();
        points.extend(random_points(&mut rng, 2_000, 0.012));
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        let dense = dense_adjacency(&grid).expect("compact grid");
        assert_eq!(dense, row_adjacency(&grid));
        assert_eq!(dense.offsets.len(), grid.len() + 1);
        let empty = VoxelGrid::default();
        assert_eq!(voxel_adjacency(&empty), row_adjacency(&empty));
    }

    #[test]
    fn sparse_wide_grid_falls_back_to_the_row_merge_and_stays_exact() {
        // Two small clusters 40 m apart: one slice table would have ~4e8 cells.
        let mut points = Vec::new();
        for c in [Vec3::new(-20.0, -20.0, 1.0), Vec3::new(20.0, 20.0, 1.0)] {
            for i in 0..4 {
                for j in 0..4 {
                    points.push(c + Vec3::new(i as f32 * 0.002, j as f32 * 0.002, (i % 2) as f32 * 0.002));
                }
            }
        }
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        assert!(dense_adjacency(&grid).is_none());
        let adj = voxel_adjacency(&grid);
        for v in 0..grid.len() {
            let expected: Vec<u32> = (0..grid.len() as u32)
                .filter(|&w| {
                    w as usize != v && (0..3).all(|a| (grid.keys[v][a] - grid.keys[w as usize][a]).abs() <= 1)
                })
                .collect();
            assert_eq!(adj.of(v), expected.as_slice(), "voxel {v}");
        }
    }

    #[test]
    fn windows_match_brute_force_for_radius_two() {
        let mut rng = SeededRng::new(11);
        let points = random_points(&mut rng, 1_500, 0.012);
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        let rows = GridRows::of(&grid);
        let mut seen = 0;
        for_each_window(&rows, &Stencil::cube(2), |v, windows| {
            let got: Vec<u32> = windows.iter().flat_map(|w| w.lo..w.hi).collect();
            let expected: Vec<u32> = (0..grid.len() as u32)
                .filter(|&w| (0..3).all(|a| (grid.keys[v][a] - grid.keys[w as usize][a]).abs() <= 2))
                .collect();
            assert_eq!(got, expected, "voxel {v}");
            seen += 1;
        });
        assert_eq!(seen, grid.len());
        assert_eq!(Stencil::cube(1).rows.len(), 9);
    }
}
