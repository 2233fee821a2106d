//! Supervoxels: Voxel Cloud Connectivity Segmentation (VCCS; Papon, Abramov, Schoeler,
//! Woergoetter, CVPR 2013), the over-segmentation LCCP works on (paper 2.3).
//!
//! The voxel resolution `R_voxel` is the leaf of the grid passed in (PCL's supervoxel class
//! voxelises the cloud itself, hence its separate parameter; here the caller does it: the
//! segmentation may pass a grid coarser than the fits' 2 mm voxels, see
//! [`super::segmentation`], and then refits the supervoxel planes to the 2 mm voxels with
//! [`plane_normals_of_points`]).
//!
//! ## Seeding (VCCS section 3.2)
//! The voxels are binned into seed cells of `s = round(R_seed / R_voxel)` voxels per edge
//! (cell key `floor(voxel key / s)`). Each occupied cell gives one seed: the voxel whose centroid
//! is nearest the cell's centre (ties to the lower index); seeds are in cell order. A seed with
//! fewer than `min_seed_neighbours` 26-neighbours is
//! dropped (VCCS drops seeds in sparse regions; PCL requires 5 % of the voxels a full ball of
//! radius `R_seed / 2` would hold, under 2 voxels at the defaults).
//!
//! ## Flow-constrained clustering (VCCS section 3.3)
//! Starting from the seeds, every supervoxel grows one breadth-first layer at a time over the
//! 26-adjacency graph of the voxels, so a supervoxel only ever holds voxels connected to its
//! seed. A voxel `w` reached from supervoxel `c` is claimed when its distance
//!
//! `D^2 = w_s * |x_w - x_c|^2 / (3 R_seed^2) + w_n * D_n^2`,  `D_n = 1 - |n_w . n_c|`
//!
//! (VCCS eq. 2 without the colour term: the clouds carry no colour, and robin sets the colour
//! importance to 0) is smaller than the distance of its current owner (taken when that owner
//! claimed it); a voxel without a normal has `D_n = 1`. Supervoxels are processed in seed order
//! within a layer. After every layer each centre is updated to the centroid of its voxels and
//! the normalised mean of their normals (PCL's `SupervoxelHelper::updateCentroid`). The number of
//! layers is `floor(1.8 R_seed / R_voxel) - 1` (PCL's `expandSupervoxels(max_depth)` loop), so a
//! supervoxel reaches about 1.8 seed radii from its seed.
//!
//! Within a layer a supervoxel's centre is fixed, so its distance to a voxel is too, and a
//! voxel's owner distance only falls during a pass; so once supervoxel `c` has evaluated voxel
//! `w` in a layer, evaluating it again from another of `c`'s frontier voxels in that layer cannot
//! claim it. (A per-voxel stamp `(layer, c)` that skipped those repeats saved 4 % of the
//! instructions but cost time, a load, a store and a hard-to-predict branch per neighbour:
//! criterion `5_supervoxels` on 4 mm cells, best of three alternated runs on the 2-core machine,
//! with -> without it: ball_on_table 424 -> 388 us, cap_on_can 163 -> 112 us, clutter_4_objects
//! 523 -> 465 us, table_oblique 557 -> 517 us. The repeats are evaluated again; the result is
//! the same.)
//!
//! `refine_iterations` more passes re-seed each supervoxel at its voxel nearest its centroid,
//! release all voxels and grow again from the current centres (PCL's `refineSupervoxels`).
//! Voxels that no supervoxel reaches stay unlabelled (`u32::MAX`).
//!
//! ## Output normals
//! The reported normal of a supervoxel, which LCCP compares, is the smallest principal axis of
//! its voxel centroids (its plane), oriented like the mean voxel normal (or towards the camera
//! origin when no voxel has a normal). Voxel normals reach 2 voxels (10 mm across), so near a
//! crease they blend both faces; the mean of them tilts a face's supervoxel next to the crease
//! by 20 deg or more, which makes LCCP's convexity and sanity tests fail on the crease of a box.
//! The plane of the supervoxel's own voxels does not blur across the crease. Patches too small or
//! too thin for a plane (fewer than 6 voxels, or a one-voxel strip) keep the mean normal.
//!
//! ## Adjacency
//! Two supervoxels are adjacent when any of their voxels are 26-neighbours.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::collect_reserved;
use super::normals::{PlaneFit, in_lockstep, plane_fits};
use super::voxel::{VoxelAdjacency, VoxelGrid, VoxelKey, sort_by_key3};

/// Parameters of VCCS.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SupervoxelParams {
    /// Seed spacing `R_seed`, metres.
    pub seed_resolution_m: f32,
    /// Weight `w_s` of the spatial distance.
    pub spatial_importance: f32,
    /// Weight `w_n` of the normal distance.
    pub normal_importance: f32,
    /// Fewest 26-neighbours a seed voxel needs to be kept.
    pub min_seed_neighbours: u32,
    /// Re-seed and re-grow passes after the first clustering.
    pub refine_iterations: u32,
}

impl Default for SupervoxelParams {
    /// robin's VCCS settings (facts.md "Perception pipeline"): seed resolution 4 x the 2 mm voxel
    /// = 8 mm, spatial importance 1, normal importance 4 (colour importance 0, hence no colour
    /// term). `min_seed_neighbours = 2` matches PCL's seed filter (at least 2 voxels near the
    /// seed) on the 26-neighbourhood and drops isolated voxels and bare strands' ends.
    /// `refine_iterations = 0`: PCL's `extract()` does not refine; per-layer centre updates
    /// already move the centres.
    fn default() -> Self {
        Self {
            seed_resolution_m: 0.008,
            spatial_importance: 1.0,
            normal_importance: 4.0,
            min_seed_neighbours: 2,
            refine_iterations: 0,
        }
    }
}

/// PCL's reach of the flow-constrained expansion: `max_depth = floor(1.8 R_seed / R_voxel)`
/// (`SupervoxelClustering::extract`), expanding `max_depth - 1` layers.
const EXPANSION_REACH_SEED_RADII: f32 = 1.8;

/// Fewest voxels for a supervoxel's plane normal: a 2 x 3 patch.
const PLANE_MIN_VOXELS: usize = 6;

/// Smallest RMS spread along the second principal axis, in voxel edges, for a supervoxel's plane
/// normal: half a voxel edge, i.e. the patch is at least about two voxel rows wide (a one-voxel
/// strip has no defined plane).
const PLANE_MIN_SECOND_SPREAD_VOXELS: f32 = 0.5;

/// Supervoxels of a voxel grid.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Supervoxels {
    /// Voxel edge the supervoxels were built on, metres.
    pub voxel_resolution_m: f32,
    /// Seed spacing, metres.
    pub seed_resolution_m: f32,
    /// Supervoxel of each voxel, `u32::MAX` for unlabelled voxels.
    pub voxel_labels: Vec<u32>,
    /// Centroid of each supervoxel's voxels, metres.
    pub centroids_m: Vec<Vec3>,
    /// Unit normal of each supervoxel (see the module docs), NaN when it has none.
    pub normals: Vec<Vec3>,
    /// Member voxels of supervoxel `s`: `members[member_offsets[s] .. member_offsets[s + 1]]`,
    /// increasing.
    pub member_offsets: Vec<u32>,
    /// See `member_offsets`.
    pub members: Vec<u32>,
    /// Neighbours of supervoxel `s`: `adjacent[adjacent_offsets[s] .. adjacent_offsets[s + 1]]`,
    /// increasing, without `s`.
    pub adjacent_offsets: Vec<u32>,
    /// See `adjacent_offsets`.
    pub adjacent: Vec<u32>,
}

impl Supervoxels {
    /// Number of supervoxels.
    pub fn len(&self) -> usize {
        self.centroids_m.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.centroids_m.is_empty()
    }

    /// The voxels of supervoxel `s`.
    pub fn members_of(&self, s: usize) -> &[u32] {
        csr_row(&self.member_offsets, &self.members, s)
    }

    /// The supervoxels adjacent to `s`.
    pub fn neighbours_of(&self, s: usize) -> &[u32] {
        csr_row(&self.adjacent_offsets, &self.adjacent, s)
    }
}

fn csr_row<'a>(offsets: &[u32], items: &'a [u32], s: usize) -> &'a [u32] {
    match (offsets.get(s), offsets.get(s + 1)) {
        (Some(&a), Some(&b)) => &items[a as usize..b as usize],
        _ => &[],
    }
}

/// Length of a summed unit-normal vector below which the mean normal is undefined (the normals
/// cancel, or none exists).
const MEAN_NORMAL_MIN_LENGTH: f64 = 1e-9;

/// A growing supervoxel's centre (`normal` is unit, or zero when undefined).
#[derive(Clone, Copy, Debug)]
struct Centre {
    xyz_m: Vec3,
    normal: Vec3,
}

/// Runs VCCS on `grid` with its `adjacency` and voxel `normals` (same length as the grid).
/// Mismatched lengths, an invalid seed resolution or an empty grid give no supervoxels.
pub fn supervoxels(
    grid: &VoxelGrid,
    adjacency: &VoxelAdjacency,
    normals: &[Vec3],
    params: &SupervoxelParams,
) -> Supervoxels {
    with_member_planes(supervoxels_with_mean_normals(grid, adjacency, normals, params), grid)
}

/// [`supervoxels`] whose normals are the normalised means of their voxels' normals (NaN when no
/// voxel has one), not yet their planes: for a caller that fits the planes to finer points
/// ([`plane_normals_of_points`]), where the planes of the grid's own voxels would be replaced.
pub fn supervoxels_with_mean_normals(
    grid: &VoxelGrid,
    adjacency: &VoxelAdjacency,
    normals: &[Vec3],
    params: &SupervoxelParams,
) -> Supervoxels {
    let n = grid.len();
    let leaf = grid.leaf_m;
    let seed_m = params.seed_resolution_m;
    let empty = Supervoxels {
        voxel_resolution_m: leaf,
        seed_resolution_m: seed_m,
        voxel_labels: vec![u32::MAX; n],
        member_offsets: vec![0],
        adjacent_offsets: vec![0],
        ..Supervoxels::default()
    };
    if n == 0
        || normals.len() != n
        || adjacency.offsets.len() != n + 1
        || !(seed_m.is_finite() && seed_m > 0.0 && leaf.is_finite() && leaf > 0.0)
    {
        return empty;
    }
    let seeds = select_seeds(grid, adjacency, params);
    if seeds.is_empty() {
        return empty;
    }
    // Position and normal of each voxel side by side; a missing normal is stored as the zero
    // vector, which gives |n . n_c| = 0, i.e. D_n = 1, and adds nothing to the normal sums.
    let data: Vec<(Vec3, Vec3)> = grid
        .centroids_m
        .iter()
        .zip(normals)
        .map(|(&p, &nrm)| (p, if glam::Vec3A::from(nrm).is_finite() { nrm } else { Vec3::ZERO }))
        .collect();
    let mut centres: Vec<Centre> = seeds
        .iter()
        .map(|&v| {
            let (xyz_m, normal) = data[v as usize];
            Centre { xyz_m, normal }
        })
        .collect();
    let seed_voxels = seed_m / leaf;
    let layers = ((EXPANSION_REACH_SEED_RADII * seed_voxels).floor() as u32).saturating_sub(1).max(1);
    let spatial_scale = params.spatial_importance / (3.0 * seed_m * seed_m);
    let wn = params.normal_importance;

    // Owner and its distance per voxel (u32::MAX = none).
    let mut owner: Vec<(u32, f32)> = vec![(u32::MAX, f32::INFINITY); n];
    let mut frontier: Vec<(u32, u32)> = Vec::with_capacity(n);
    let mut next: Vec<(u32, u32)> = Vec::with_capacity(n);
    // Running sums of each supervoxel's voxels (position, normal, count), kept up to date as
    // voxels change hands, so the per-layer centre update costs O(supervoxels).
    let mut sums = vec![Sums::default(); centres.len()];
    let mut current_seeds = seeds;
    for pass in 0..=params.refine_iterations {
        if pass > 0 {
            let owners: Vec<u32> = owner.iter().map(|o| o.0).collect();
            current_seeds = nearest_voxels_to_centres(grid, &owners, &centres);
            owner.iter_mut().for_each(|o| *o = (u32::MAX, f32::INFINITY));
            sums.iter_mut().for_each(|x| *x = Sums::default());
        }
        frontier.clear();
        for (s, &v) in current_seeds.iter().enumerate() {
            if let Some(o) = owner.get_mut(v as usize)
                && o.0 == u32::MAX
            {
                *o = (s as u32, 0.0);
                let (p, nrm) = data[v as usize];
                sums[s].add(p, nrm);
                frontier.push((s as u32, v));
            }
        }
        let weights = Weights { spatial_scale, normal: wn };
        for _ in 0..layers {
            next.clear();
            grow_layer(&frontier, &mut next, &mut owner, &mut sums, &centres, &data, adjacency, weights);
            std::mem::swap(&mut frontier, &mut next);
            for (c, x) in centres.iter_mut().zip(&sums) {
                x.update(c);
            }
            if frontier.is_empty() {
                break;
            }
        }
    }
    let owners: Vec<u32> = owner.iter().map(|o| o.0).collect();
    finish(grid, adjacency, &owners, &centres, leaf, seed_m)
}

/// The weights of VCCS's distance (module docs): `w_s / (3 R_seed^2)` and `w_n`.
#[derive(Clone, Copy, Debug)]
struct Weights {
    spatial_scale: f32,
    normal: f32,
}

/// One layer of the flow-constrained growth (module docs): every supervoxel of `frontier` (in
/// order) evaluates the neighbours of its frontier voxels and claims those it is nearer than
/// their owners; the claimed voxels go to `next`. A function of its own, so that the loop's
/// constants stay in registers (inlined in the caller, they went through the stack).
#[inline(never)]
fn grow_layer(
    frontier: &[(u32, u32)],
    next: &mut Vec<(u32, u32)>,
    owner: &mut [(u32, f32)],
    sums: &mut [Sums],
    centres: &[Centre],
    data: &[(Vec3, Vec3)],
    adjacency: &VoxelAdjacency,
    weights: Weights,
) {
    let Weights { spatial_scale, normal: wn } = weights;
    for &(s, v) in frontier {
        if owner[v as usize].0 != s {
            continue; // Taken over by a nearer supervoxel since it was reached.
        }
        let c = centres[s as usize];
        for &w in adjacency.of(v as usize) {
            let w = w as usize;
            let (old, old_d) = owner[w];
            if old == s {
                continue;
            }
            let (p, nrm) = data[w];
            let dn = 1.0 - nrm.dot(c.normal).abs();
            let d = spatial_scale * (p - c.xyz_m).length_squared() + wn * dn * dn;
            if d < old_d {
                if old != u32::MAX {
                    sums[old as usize].remove(p, nrm);
                }
                sums[s as usize].add(p, nrm);
                owner[w] = (s, d);
                next.push((s, w as u32));
            }
        }
    }
}

/// Most cells of the dense seed-cell table, relative to the voxel count (plus a constant): past
/// this the cells are sorted instead (sparse, spread-out clouds).
const DENSE_CELLS_PER_VOXEL: u64 = 8;

/// One seed voxel per occupied seed cell (nearest the cell centre; ties to the lower index), in
/// cell order `(k, j, i)`, without the seeds with too few neighbours.
#[inline(never)]
fn select_seeds(grid: &VoxelGrid, adjacency: &VoxelAdjacency, params: &SupervoxelParams) -> Vec<u32> {
    let cell_voxels = ((params.seed_resolution_m / grid.leaf_m).round() as i32).max(1);
    let cell_of = |k: &VoxelKey| -> VoxelKey {
        if cell_voxels.count_ones() == 1 {
            let shift = cell_voxels.trailing_zeros();
            k.map(|c| c >> shift) // Arithmetic shift: floor division for negative keys too.
        } else {
            k.map(|c| c.div_euclid(cell_voxels))
        }
    };
    let cells: Vec<VoxelKey> = grid.keys.iter().map(cell_of).collect();
    let cell_m = cell_voxels as f32 * grid.leaf_m;
    let centre_of = |cell: VoxelKey| Vec3::new(cell[0] as f32 + 0.5, cell[1] as f32 + 0.5, cell[2] as f32 + 0.5) * cell_m;
    // Candidate = (squared distance bits, voxel): non-negative f32 bits order like the values.
    let candidate = |v: usize| -> u64 {
        let d = (grid.centroids_m[v] - centre_of(cells[v])).length_squared();
        (u64::from(d.to_bits()) << 32) | v as u64
    };
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for c in &cells {
        for a in 0..3 {
            lo[a] = lo[a].min(c[a]);
            hi[a] = hi[a].max(c[a]);
        }
    }
    let dims: [u64; 3] = std::array::from_fn(|a| (i64::from(hi[a]) - i64::from(lo[a]) + 1).max(0) as u64);
    let total = dims[0].checked_mul(dims[1]).and_then(|d| d.checked_mul(dims[2]));
    // One candidate per occupied cell, so at most one per voxel (reserved: no reallocation).
    let mut best: Vec<u64> = Vec::with_capacity(grid.len());
    match total {
        Some(t) if t <= DENSE_CELLS_PER_VOXEL * grid.len() as u64 + 4096 => {
            let mut table = vec![u64::MAX; t as usize];
            for (v, c) in cells.iter().enumerate() {
                let off = |a: usize| (i64::from(c[a]) - i64::from(lo[a])) as u64;
                let lin = ((off(2) * dims[1] + off(1)) * dims[0] + off(0)) as usize;
                table[lin] = table[lin].min(candidate(v));
            }
            best.extend(table.into_iter().filter(|&x| x != u64::MAX));
        }
        _ => {
            let order = sort_by_key3(&cells);
            let mut i = 0;
            while i < order.len() {
                let cell = cells[order[i] as usize];
                let mut b = u64::MAX;
                while i < order.len() && cells[order[i] as usize] == cell {
                    b = b.min(candidate(order[i] as usize));
                    i += 1;
                }
                best.push(b);
            }
        }
    }
    collect_reserved(
        best.into_iter()
            .map(|b| b as u32)
            .filter(|&v| adjacency.of(v as usize).len() >= params.min_seed_neighbours as usize),
    )
}

/// Sums over a supervoxel's voxels: positions, normals (finite ones) and count.
#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    xyz_m: glam::DVec3,
    normal: glam::DVec3,
    count: u32,
}

impl Sums {
    /// Adds a voxel (`n` finite; zero for a voxel without a normal).
    fn add(&mut self, p: Vec3, n: Vec3) {
        self.xyz_m += p.as_dvec3();
        self.normal += n.as_dvec3();
        self.count += 1;
    }

    /// Removes a voxel added before.
    fn remove(&mut self, p: Vec3, n: Vec3) {
        self.xyz_m -= p.as_dvec3();
        self.normal -= n.as_dvec3();
        self.count = self.count.saturating_sub(1);
    }

    /// Moves `c` to the centroid and normalised mean normal (zero when the voxels' normals
    /// cancel or are missing); a supervoxel without voxels keeps its centre.
    fn update(&self, c: &mut Centre) {
        if self.count > 0 {
            c.xyz_m = (self.xyz_m / f64::from(self.count)).as_vec3();
            let len = self.normal.length();
            c.normal = if len > MEAN_NORMAL_MIN_LENGTH { (self.normal / len).as_vec3() } else { Vec3::ZERO };
        }
    }
}

/// For each supervoxel, its voxel nearest its centre (`u32::MAX` when it has none).
fn nearest_voxels_to_centres(grid: &VoxelGrid, owner: &[u32], centres: &[Centre]) -> Vec<u32> {
    let mut best = vec![(f32::INFINITY, u32::MAX); centres.len()];
    for (v, &o) in owner.iter().enumerate() {
        if o == u32::MAX {
            continue;
        }
        let d = (grid.centroids_m[v] - centres[o as usize].xyz_m).length_squared();
        if d < best[o as usize].0 {
            best[o as usize] = (d, v as u32);
        }
    }
    best.into_iter().map(|(_, v)| v).collect()
}

/// Drops empty supervoxels and builds the outputs.
#[inline(never)]
fn finish(
    grid: &VoxelGrid,
    adjacency: &VoxelAdjacency,
    owner: &[u32],
    centres: &[Centre],
    leaf: f32,
    seed_m: f32,
) -> Supervoxels {
    let n = grid.len();
    let mut sizes = vec![0u32; centres.len()];
    for &o in owner {
        if o != u32::MAX {
            sizes[o as usize] += 1;
        }
    }
    let mut remap = vec![u32::MAX; centres.len()];
    let mut out = Supervoxels {
        voxel_resolution_m: leaf,
        seed_resolution_m: seed_m,
        centroids_m: Vec::with_capacity(centres.len()),
        normals: Vec::with_capacity(centres.len()),
        ..Supervoxels::default()
    };
    for (s, &size) in sizes.iter().enumerate() {
        if size > 0 {
            remap[s] = out.centroids_m.len() as u32;
            out.centroids_m.push(centres[s].xyz_m);
            let nrm = centres[s].normal;
            out.normals.push(if nrm.length_squared() > 0.0 { nrm } else { Vec3::NAN });
        }
    }
    let m = out.centroids_m.len();
    out.voxel_labels = owner.iter().map(|&o| if o == u32::MAX { u32::MAX } else { remap[o as usize] }).collect();
    // Members by counting sort (voxel order kept within each supervoxel).
    out.member_offsets = vec![0u32; m + 1];
    for &l in &out.voxel_labels {
        if l != u32::MAX {
            out.member_offsets[l as usize + 1] += 1;
        }
    }
    for s in 0..m {
        out.member_offsets[s + 1] += out.member_offsets[s];
    }
    let mut fill: Vec<u32> = out.member_offsets[..m].to_vec();
    out.members = vec![0u32; out.member_offsets[m] as usize];
    for (v, &l) in out.voxel_labels.iter().enumerate() {
        if l != u32::MAX {
            out.members[fill[l as usize] as usize] = v as u32;
            fill[l as usize] += 1;
        }
    }
    // Adjacency: walk each supervoxel's voxels; `mark[t] == s` means t is already listed for s.
    // Unlabelled voxels go to the extra slot `m`, which, like `s`'s own slot, is marked before
    // the walk, so one test leaves out both. The walk has no branch on it: every neighbour's
    // label is written to `found`, and the count advances only for a new one (the outcome
    // changes from neighbour to neighbour, and a mispredicted branch costs more). Criterion
    // `5_supervoxels` medians on the 2-core machine: ball_on_table 504 -> 476 us, cap_on_can
    // 196 -> 164 us, clutter_4_objects 612 -> 518 us, table_oblique 670 -> 612 us. (The same
    // treatment of the expansion's claims was slower: 504 -> 557 us.)
    let mut mark = vec![u32::MAX; m + 1];
    let mut found = vec![0u32; m + 1];
    out.adjacent_offsets = Vec::with_capacity(m + 1);
    out.adjacent_offsets.push(0);
    for s in 0..m {
        let me = s as u32;
        mark[s] = me;
        mark[m] = me;
        let mut count = 0usize;
        for &v in csr_row(&out.member_offsets, &out.members, s) {
            for &w in adjacency.of(v as usize) {
                let t = out.voxel_labels[w as usize];
                let slot = (t as usize).min(m);
                found[count] = t;
                count += usize::from(mark[slot] != me);
                mark[slot] = me;
            }
        }
        let new = &mut found[..count];
        new.sort_unstable();
        out.adjacent.extend_from_slice(new);
        out.adjacent_offsets.push(out.adjacent.len() as u32);
    }
    debug_assert_eq!(out.voxel_labels.len(), n);
    out
}

/// `sv` with the plane normals of its members in `grid` (see the module docs), where they make
/// a plane; the mean normals elsewhere.
fn with_member_planes(mut sv: Supervoxels, grid: &VoxelGrid) -> Supervoxels {
    for s in 0..sv.len() {
        if let Some(nrm) = member_plane_normal(grid, csr_row(&sv.member_offsets, &sv.members, s), sv.centroids_m[s]) {
            let reference = if sv.normals[s].is_finite() { sv.normals[s] } else { -sv.centroids_m[s] };
            sv.normals[s] = if nrm.dot(reference) < 0.0 { -nrm } else { nrm };
        }
    }
    sv
}

/// The smallest principal axis of the member voxels' centroids (see [`plane_normal`]).
fn member_plane_normal(grid: &VoxelGrid, members: &[u32], centroid_m: Vec3) -> Option<Vec3> {
    let mut acc = PlaneSums::default();
    for &v in members {
        acc.add(grid.centroids_m[v as usize] - centroid_m);
    }
    acc.plane_normal(grid.leaf_m)
}

/// Second moments of points about their mean, for a patch's plane.
#[derive(Clone, Copy, Debug, Default)]
struct PlaneSums {
    /// `[xx, xy, xz, yy, yz, zz]` sums.
    second: [f64; 6],
    count: usize,
}

impl PlaneSums {
    fn add(&mut self, d: Vec3) {
        let p = d.as_dvec3();
        self.second[0] += p.x * p.x;
        self.second[1] += p.x * p.y;
        self.second[2] += p.x * p.z;
        self.second[3] += p.y * p.y;
        self.second[4] += p.y * p.z;
        self.second[5] += p.z * p.z;
        self.count += 1;
    }

    /// The smallest principal axis of the points, when there are at least [`PLANE_MIN_VOXELS`]
    /// and their second principal spread is at least [`PLANE_MIN_SECOND_SPREAD_VOXELS`] edges of
    /// `leaf_m` (a patch, not a strip). The origin must be the points' mean (the covariance is
    /// the second moments about it).
    fn plane_normal(&self, leaf_m: f32) -> Option<Vec3> {
        self.plane(leaf_m).map(|(normal, _)| normal)
    }

    /// [`Self::plane_normal`] and the RMS distance of the points to that plane, metres.
    fn plane(&self, leaf_m: f32) -> Option<(Vec3, f32)> {
        let [fit] = plane_fits(&[self.covariance()?]);
        plane_of_fit(fit?, leaf_m)
    }

    /// The points' covariance (second moments about their mean over their number) when there
    /// are at least [`PLANE_MIN_VOXELS`].
    fn covariance(&self) -> Option<[f64; 6]> {
        let inv = 1.0 / self.count as f64;
        (self.count >= PLANE_MIN_VOXELS).then(|| self.second.map(|x| x * inv))
    }
}

/// The plane normal and RMS residual of a patch's principal axes (see [`PlaneSums::plane`]):
/// `None` for a strip, whose second principal spread is under [`PLANE_MIN_SECOND_SPREAD_VOXELS`]
/// edges of `leaf_m`.
fn plane_of_fit(fit: PlaneFit, leaf_m: f32) -> Option<(Vec3, f32)> {
    let min_spread = f64::from(PLANE_MIN_SECOND_SPREAD_VOXELS * leaf_m);
    (fit.values[1] >= min_spread * min_spread).then(|| (fit.normal.as_vec3(), fit.values[0].max(0.0).sqrt() as f32))
}

/// Supervoxel normals from finer points than the grid the supervoxels were built on: point `p`
/// belongs to supervoxel `labels[p]` (`u32::MAX` = none), and each supervoxel's normal becomes
/// the plane of its points under the rules of the module docs ("Output normals") with
/// `leaf_m` the points' voxel edge, oriented like its current normal (or towards the camera
/// origin when it has none); a supervoxel whose points make no plane keeps its current normal.
/// Mismatched lengths return the current normals.
pub fn plane_normals_of_points(sv: &Supervoxels, points_m: &[Vec3], labels: &[u32], leaf_m: f32) -> Vec<Vec3> {
    plane_normals_and_residual_of_points(sv, points_m, labels, leaf_m).0
}

/// [`plane_normals_of_points`], and the median over the supervoxels with a plane of the RMS
/// distance of their points to it, metres (`None` when no supervoxel has a plane). On smooth
/// surfaces that RMS is the noise of the points (voxel centroids) about the surface, plus the
/// surface's bend across one supervoxel; the median over a frame's supervoxels is a measure of
/// its depth noise that the segmentation uses ([`super::segmentation::FallbackParams::noisy_plane_residual_m`]).
pub fn plane_normals_and_residual_of_points(
    sv: &Supervoxels,
    points_m: &[Vec3],
    labels: &[u32],
    leaf_m: f32,
) -> (Vec<Vec3>, Option<f32>) {
    if points_m.len() != labels.len() {
        return (sv.normals.clone(), None);
    }
    // The points' mean per supervoxel, then their second moments about it.
    let mut means = vec![(glam::DVec3::ZERO, 0u32); sv.len()];
    for (p, &l) in points_m.iter().zip(labels) {
        if let Some(m) = means.get_mut(l as usize) {
            m.0 += p.as_dvec3();
            m.1 += 1;
        }
    }
    let means: Vec<Vec3> = means.iter().map(|&(s, n)| (s / f64::from(n.max(1))).as_vec3()).collect();
    let mut sums = vec![PlaneSums::default(); sv.len()];
    for (p, &l) in points_m.iter().zip(labels) {
        if let (Some(acc), Some(&c)) = (sums.get_mut(l as usize), means.get(l as usize)) {
            acc.add(*p - c);
        }
    }
    // The planes in lockstep groups ([`plane_fits`]: no trigonometry, Newton chains overlapped).
    let covariances: Vec<(usize, [f64; 6])> =
        sums.iter().enumerate().filter_map(|(s, acc)| acc.covariance().map(|c| (s, c))).collect();
    let mut planes: Vec<Option<(Vec3, f32)>> = vec![None; sums.len()];
    in_lockstep(&covariances, plane_fits, plane_fits, |s, fit| planes[s] = fit.and_then(|f| plane_of_fit(f, leaf_m)));
    let mut residuals_m: Vec<f32> = Vec::with_capacity(sums.len());
    let normals = planes
        .iter()
        .zip(sv.normals.iter().zip(&sv.centroids_m))
        .map(|(&plane, (&current, &c))| match plane {
            Some((nrm, residual_m)) => {
                residuals_m.push(residual_m);
                let reference = if current.is_finite() { current } else { -c };
                if nrm.dot(reference) < 0.0 { -nrm } else { nrm }
            }
            None => current,
        })
        .collect();
    let middle = residuals_m.len() / 2;
    let median = (!residuals_m.is_empty()).then(|| *residuals_m.select_nth_unstable_by(middle, f32::total_cmp).1);
    (normals, median)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::normals::{NormalParams, estimate_normals};
    use crate::perception::voxel::{VoxelGridParams, voxel_adjacency, voxel_grid};
    use crate::rng::SeededRng;

    /// The 2 mm grid of a plane tilted by 0.2 in y, sampled every 0.7 mm over a square of half
    /// side `half_m` with Gaussian depth noise of `sigma_m`.
    fn plane_grid(half_m: f32, sigma_m: f64, rng: &mut SeededRng) -> VoxelGrid {
        let mut points = Vec::new();
        let step = 0.0007;
        let steps = (2.0 * half_m / step) as i32;
        for i in 0..=steps {
            for j in 0..=steps {
                let x = -half_m + i as f32 * step;
                let y = -half_m + j as f32 * step;
                points.push(Vec3::new(x, y, 0.25 + 0.2 * y + (rng.gaussian() * sigma_m) as f32));
            }
        }
        voxel_grid(&points, &VoxelGridParams::default())
    }

    #[test]
    fn the_median_plane_residual_follows_the_noise_of_the_points() {
        // A tilted plane sampled every 0.7 mm with Gaussian depth noise: the voxel centroids
        // average a few samples, so their RMS distance to the plane is a fraction of the noise,
        // and grows with it.
        let residual_mm = |sigma_m: f64| {
            let grid = plane_grid(0.03, sigma_m, &mut SeededRng::new(9));
            let sv = run(&grid, &SupervoxelParams::default());
            let labels = sv.voxel_labels.clone();
            let (_, residual_m) = plane_normals_and_residual_of_points(&sv, &grid.centroids_m, &labels, grid.leaf_m);
            residual_m.expect("plane supervoxels") * 1e3
        };
        let (low, high) = (residual_mm(0.0003), residual_mm(0.002));
        println!("median plane residual: {low} mm at 0.3 mm of noise, {high} mm at 2 mm");
        assert!(low > 0.0 && low < 0.3, "0.3 mm of noise: {low} mm");
        assert!(high > 3.0 * low && high < 2.0, "2 mm of noise: {high} mm (0.3 mm: {low} mm)");
        // Mismatched labels: no residual.
        let sv = Supervoxels::default();
        assert_eq!(plane_normals_and_residual_of_points(&sv, &[Vec3::ZERO], &[], 0.002).1, None);
    }

    fn run(grid: &VoxelGrid, params: &SupervoxelParams) -> Supervoxels {
        let adj = voxel_adjacency(grid);
        let normals = estimate_normals(grid, &adj, &NormalParams::default());
        supervoxels(grid, &adj, &normals, params)
    }

    #[test]
    fn plane_supervoxels_are_about_seed_sized_connected_and_adjacent() {
        let mut rng = SeededRng::new(4);
        let grid = plane_grid(0.05, 0.0003, &mut rng);
        let params = SupervoxelParams::default();
        let sv = run(&grid, &params);
        assert_eq!(sv.voxel_labels.len(), grid.len());
        let labelled = sv.voxel_labels.iter().filter(|&&l| l != u32::MAX).count();
        assert_eq!(labelled, grid.len(), "every voxel of a plane is reached");
        // At most one supervoxel per occupied seed cell, and at least the plane's area over the
        // seed cell's cross-section (a tilted plane crosses more cells than its area suggests).
        let cells: std::collections::BTreeSet<[i32; 3]> =
            grid.keys.iter().map(|k| k.map(|c| c.div_euclid(4))).collect();
        let area_m2 = 0.1 * 0.1 * (1.0f32 + 0.04).sqrt();
        let minimum = area_m2 / (params.seed_resolution_m * params.seed_resolution_m);
        let count = sv.len() as f32;
        assert!(count >= 0.9 * minimum && count <= cells.len() as f32, "{count} supervoxels, {minimum} .. {}", cells.len());
        // Sizes near the seed resolution: median extent of a supervoxel's voxels.
        let mut extents: Vec<f32> = (0..sv.len())
            .map(|s| {
                let m = sv.members_of(s);
                let c = sv.centroids_m[s];
                let rms = (m.iter().map(|&v| (grid.centroids_m[v as usize] - c).length_squared()).sum::<f32>()
                    / m.len() as f32)
                    .sqrt();
                // RMS radius of a uniform square of side a is a / sqrt(6).
                rms * 6f32.sqrt()
            })
            .collect();
        extents.sort_by(f32::total_cmp);
        let median = extents[extents.len() / 2];
        assert!(median > 0.6 * params.seed_resolution_m && median < 1.6 * params.seed_resolution_m, "median side {median}");
        // Each supervoxel is connected in the voxel adjacency (flow constraint).
        let adj = voxel_adjacency(&grid);
        for s in 0..sv.len() {
            let members = sv.members_of(s);
            let mut seen = vec![false; grid.len()];
            let mut stack = vec![members[0]];
            seen[members[0] as usize] = true;
            let mut reached = 0;
            while let Some(v) = stack.pop() {
                reached += 1;
                for &w in adj.of(v as usize) {
                    if sv.voxel_labels[w as usize] == s as u32 && !seen[w as usize] {
                        seen[w as usize] = true;
                        stack.push(w);
                    }
                }
            }
            assert_eq!(reached, members.len(), "supervoxel {s} is connected");
        }
        // Adjacency is symmetric, and interior supervoxels have several neighbours.
        for s in 0..sv.len() {
            for &t in sv.neighbours_of(s) {
                assert!(sv.neighbours_of(t as usize).contains(&(s as u32)));
            }
        }
        let mean_degree = sv.adjacent.len() as f32 / sv.len() as f32;
        assert!(mean_degree > 4.0 && mean_degree < 10.0, "mean degree {mean_degree}");
    }

    #[test]
    fn refinement_keeps_a_valid_partition_and_is_deterministic() {
        let mut rng = SeededRng::new(8);
        let grid = plane_grid(0.03, 0.0003, &mut rng);
        let params = SupervoxelParams { refine_iterations: 2, ..SupervoxelParams::default() };
        let a = run(&grid, &params);
        let b = run(&grid, &params);
        assert_eq!(a, b);
        assert_eq!(a.members.len(), grid.len());
        assert_eq!(*a.member_offsets.last().unwrap() as usize, grid.len());
        for s in 0..a.len() {
            assert!(!a.members_of(s).is_empty());
            assert!(a.members_of(s).iter().all(|&v| a.voxel_labels[v as usize] == s as u32));
        }
    }

    #[test]
    fn two_separate_patches_are_not_adjacent() {
        let mut rng = SeededRng::new(6);
        let mut points = Vec::new();
        for _ in 0..20_000 {
            let x = rng.uniform_range(-0.02, 0.02) as f32;
            let y = rng.uniform_range(-0.02, 0.02) as f32;
            points.push(Vec3::new(x, y, 0.2));
            points.push(Vec3::new(x + 0.05, y, 0.2));
        }
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        let sv = run(&grid, &SupervoxelParams::default());
        for s in 0..sv.len() {
            let left = sv.centroids_m[s].x < 0.025;
            for &t in sv.neighbours_of(s) {
                assert_eq!(sv.centroids_m[t as usize].x < 0.025, left);
            }
        }
    }

    #[test]
    fn degenerate_inputs_give_no_supervoxels() {
        let grid = voxel_grid(&[Vec3::new(0.0, 0.0, 0.2)], &VoxelGridParams::default());
        let adj = voxel_adjacency(&grid);
        let params = SupervoxelParams::default();
        // A lone voxel has no neighbours: its seed is dropped.
        let sv = supervoxels(&grid, &adj, &[Vec3::Z], &params);
        assert!(sv.is_empty());
        assert_eq!(sv.voxel_labels, vec![u32::MAX]);
        assert!(supervoxels(&grid, &adj, &[], &params).is_empty());
        let bad = SupervoxelParams { seed_resolution_m: 0.0, ..params };
        assert!(supervoxels(&grid, &adj, &[Vec3::Z], &bad).is_empty());
        let empty = VoxelGrid::default();
        assert!(supervoxels(&empty, &voxel_adjacency(&empty), &[], &params).is_empty());
    }
}
