//! Segmentation benchmarks: each stage of `dorsal_core::perception::segmentation` on synthetic
//! 424 x 240 D435 frames (ray-cast table scenes with 0.5 mm depth noise and 1 mm depth steps).
//!
//! The crop is timed on the cloud and on the same frame as a depth image (deprojected whole and
//! cropped, or cropped straight from its counts). Besides criterion's per-stage groups, the run
//! first prints the median and 99th percentile of the whole `segment` call over many noisy frames
//! of each scene (criterion reports means and medians only). Nothing here asserts a time.
//!
//! Run: `cargo bench -p dorsal-core --bench segmentation`.

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use dorsal_core::perception::crop::{crop_box, crop_depth_points};
use dorsal_core::perception::lccp::lccp;
use dorsal_core::perception::normals::estimate_normals;
use dorsal_core::perception::segmentation::{SegmentationParams, segment};
use dorsal_core::perception::supervoxel::{Supervoxels, plane_normals_of_points, supervoxels};
use dorsal_core::perception::voxel::{
    VoxelAdjacency, VoxelGrid, VoxelGridParams, coarse_grid, voxel_adjacency, voxel_grid,
};
use dorsal_core::{DepthFrame, Intrinsics, PointCloud, Timestamp, rng::SeededRng};
use glam::Vec3;

// reason: the scene module is shared with the library's tests, which use more of it.
#[allow(dead_code)]
#[path = "../src/perception/synthetic_scene.rs"]
mod synthetic_scene;

use synthetic_scene::{CameraPose, Noise, Scene, Solid, orbit, render};

/// Depth noise like a D435 below 300 mm: 0.5 mm Gaussian, 1 mm Z16 steps.
const NOISE: Noise = Noise { sigma_m: 0.0005, quantum_m: Some(0.001) };

fn scenes() -> Vec<(&'static str, Scene, CameraPose)> {
    vec![
        (
            "ball_on_table",
            Scene { table_z_m: Some(0.0), solids: vec![Solid::ball_on_table(0.0, 0.0, 0.0, 0.033)] },
            orbit(Vec3::new(0.0, 0.0, 0.0165), 0.22, 60f32.to_radians(), 0.3),
        ),
        (
            "cap_on_can",
            Scene {
                table_z_m: Some(0.0),
                solids: vec![
                    Solid::upright_cylinder(0.0, 0.0, 0.0, 0.053, 0.132),
                    Solid::upright_cylinder(0.0, 0.0, 0.132, 0.034, 0.027),
                ],
            },
            orbit(Vec3::new(0.0, 0.0, 0.135), 0.2, 35f32.to_radians(), 0.0),
        ),
        (
            "clutter_4_objects",
            Scene {
                table_z_m: Some(0.0),
                solids: vec![
                    Solid::box_on_table(-0.04, 0.03, 0.0, Vec3::new(0.055, 0.055, 0.095), 0.3),
                    Solid::ball_on_table(0.035, -0.03, 0.0, 0.065),
                    Solid::upright_cylinder(0.04, 0.05, 0.0, 0.053, 0.132),
                    Solid::box_on_table(-0.03, -0.045, 0.0, Vec3::new(0.036, 0.058, 0.017), -0.4),
                ],
            },
            orbit(Vec3::new(0.0, 0.0, 0.03), 0.26, 50f32.to_radians(), 0.2),
        ),
        (
            // The table fills the box at a grazing angle: the most voxels.
            "table_oblique",
            Scene { table_z_m: Some(0.0), solids: vec![] },
            orbit(Vec3::new(0.0, 0.0, 0.0), 0.24, 35f32.to_radians(), 0.0),
        ),
    ]
}

fn frames(scene: &Scene, pose: &CameraPose, count: u64) -> Vec<PointCloud> {
    (0..count)
        .map(|seed| render(scene, pose, &Intrinsics::D435_424X240, NOISE, &mut SeededRng::new(seed)).0)
        .collect()
}

/// The Z16 frame of a rendered cloud (1 mm counts; its points are on 1 mm depth steps already).
fn depth_frame_of(cloud: &PointCloud) -> DepthFrame {
    let counts = cloud
        .points_m
        .iter()
        .map(|p| match p.z.is_finite() {
            true => (p.z / DepthFrame::D435_DEPTH_UNIT_M).round().clamp(0.0, 65_535.0) as u16,
            false => 0,
        })
        .collect();
    DepthFrame::new(Intrinsics::D435_424X240, counts, DepthFrame::D435_DEPTH_UNIT_M, Timestamp::ZERO, 0)
        .expect("a 424 x 240 frame")
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// CPU time of this thread, seconds (utime + stime of `/proc/thread-self/stat`, 10 ms ticks);
/// `None` where it cannot be read. The machine is shared, so wall-clock times include time
/// spent waiting for the core; CPU time does not.
fn thread_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let after = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = after.split_whitespace().collect();
    // `after` starts at the state (field 3 of the file): utime is field 14, stime 15.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Mean CPU time of `f`, milliseconds, over at least `min_cpu_secs` of CPU time.
fn cpu_ms_per_call<T>(min_cpu_secs: f64, mut f: impl FnMut() -> T) -> Option<f64> {
    let start = thread_cpu_secs()?;
    let mut calls = 0u64;
    loop {
        for _ in 0..16 {
            black_box(f());
        }
        calls += 16;
        let used = thread_cpu_secs()? - start;
        if used >= min_cpu_secs {
            return Some(used * 1e3 / calls as f64);
        }
    }
}

/// Each stage's input for one frame, built as `segment` builds it: stages 3-6 run on the VCCS
/// cells (4 mm by default; the voxel grid itself when `vccs_voxel_m` is at most its leaf), and
/// the supervoxel planes are refitted to the voxels.
struct StageInputs {
    points_m: Vec<Vec3>,
    grid: VoxelGrid,
    cell_params: VoxelGridParams,
    cells: VoxelGrid,
    adjacency: VoxelAdjacency,
    normals: Vec<Vec3>,
    sv: Supervoxels,
    voxel_sv: Vec<u32>,
}

impl StageInputs {
    fn new(cloud: &PointCloud, params: &SegmentationParams) -> Self {
        let points_m = crop_box(cloud, &params.crop).points_m;
        let grid = voxel_grid(&points_m, &params.voxel);
        let cell_params = VoxelGridParams {
            leaf_m: params.vccs_voxel_m,
        };
        let (cells, cell_of) = if params.segments_on_cells() {
            coarse_grid(&grid, &cell_params)
        } else {
            (grid.clone(), (0..grid.len() as u32).collect())
        };
        let adjacency = voxel_adjacency(&cells);
        let normals = estimate_normals(&cells, &adjacency, &params.normals);
        let sv = supervoxels(&cells, &adjacency, &normals, &params.supervoxel);
        let voxel_sv = cell_of
            .iter()
            .map(|&c| sv.voxel_labels.get(c as usize).copied().unwrap_or(u32::MAX))
            .collect();
        Self {
            points_m,
            grid,
            cell_params,
            cells,
            adjacency,
            normals,
            sv,
            voxel_sv,
        }
    }

    fn refit_planes(&self) -> Vec<Vec3> {
        plane_normals_of_points(
            &self.sv,
            &self.grid.centroids_m,
            &self.voxel_sv,
            self.grid.leaf_m,
        )
    }
}

/// Per-stage mean CPU time, and the per-frame distribution of the whole call.
fn print_profiles() {
    let params = SegmentationParams::default();
    println!("segmentation on 424x240 frames, one thread, 2-core machine (shared; load varies)");
    for (name, scene, pose) in scenes() {
        let clouds = frames(&scene, &pose, 40);
        let cloud = &clouds[0];
        let st = StageInputs::new(cloud, &params);
        let seg = segment(cloud, &params);
        println!(
            "  {name}: {} points in crop, {} voxels, {} supervoxels, {} segments",
            seg.points_in_crop,
            seg.voxels_m.len(),
            seg.supervoxel_count,
            seg.segments.len()
        );
        let budget = 0.4;
        let stages: [(&str, Option<f64>); 9] = [
            ("crop", cpu_ms_per_call(budget, || crop_box(cloud, &params.crop))),
            ("voxel", cpu_ms_per_call(budget, || voxel_grid(&st.points_m, &params.voxel))),
            ("cells", cpu_ms_per_call(budget, || coarse_grid(&st.grid, &st.cell_params))),
            ("adjacency", cpu_ms_per_call(budget, || voxel_adjacency(&st.cells))),
            ("normals", cpu_ms_per_call(budget, || estimate_normals(&st.cells, &st.adjacency, &params.normals))),
            (
                "supervoxels",
                cpu_ms_per_call(budget, || supervoxels(&st.cells, &st.adjacency, &st.normals, &params.supervoxel)),
            ),
            ("plane refit", cpu_ms_per_call(budget, || st.refit_planes())),
            ("lccp", cpu_ms_per_call(budget, || lccp(&st.sv, &params.lccp))),
            ("segment()", cpu_ms_per_call(budget, || segment(cloud, &params))),
        ];
        let line: Vec<String> = stages
            .iter()
            .map(|(stage, ms)| match ms {
                Some(ms) => format!("{stage} {ms:.3}"),
                None => format!("{stage} n/a"),
            })
            .collect();
        println!("    mean CPU ms: {}", line.join(", "));
        // Per frame: best of 5 wall-clock runs (drops preemption by other processes), then the
        // distribution over the 40 noisy frames.
        let mut best: Vec<f64> = clouds
            .iter()
            .map(|c| {
                (0..5)
                    .map(|_| {
                        let t = Instant::now();
                        black_box(segment(black_box(c), &params));
                        t.elapsed().as_secs_f64() * 1e3
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        best.sort_by(f64::total_cmp);
        println!(
            "    segment() per frame, best of 5 wall-clock: median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            percentile(&best, 0.5),
            percentile(&best, 0.99),
            best[best.len() - 1]
        );
    }
}

/// With `SEGMENTATION_LOOP=<scene>`, runs `segment()` on that scene's frames 20 times and stops:
/// a fixed workload for instruction-count profilers (valgrind's callgrind), which, unlike
/// wall-clock time, other processes on the shared machine do not disturb.
fn profile_loop() -> bool {
    let Some(wanted) = std::env::var_os("SEGMENTATION_LOOP") else {
        return false;
    };
    let params = SegmentationParams::default();
    for (name, scene, pose) in scenes() {
        if wanted.to_str() == Some(name) {
            let clouds = frames(&scene, &pose, 4);
            for _ in 0..5 {
                for cloud in &clouds {
                    black_box(segment(black_box(cloud), &params));
                }
            }
        }
    }
    true
}

fn bench_stages(c: &mut Criterion) {
    if profile_loop() {
        return;
    }
    print_profiles();
    if std::env::var_os("SEGMENTATION_PROFILE_ONLY").is_some() {
        return;
    }
    let params = SegmentationParams::default();
    for (name, scene, pose) in scenes() {
        let cloud = frames(&scene, &pose, 1).remove(0);
        let st = StageInputs::new(&cloud, &params);
        let mut group = c.benchmark_group(name);
        group.bench_function("segment_total", |b| b.iter(|| segment(black_box(&cloud), &params)));
        group.bench_function("1_crop", |b| b.iter(|| crop_box(black_box(&cloud), &params.crop)));
        // From the camera's depth image: deprojecting it all then cropping the cloud, against
        // cropping straight from the counts (the pipeline's way for camera frames).
        let depth = depth_frame_of(&cloud);
        group.bench_function("1_crop_depth_via_cloud", |b| {
            b.iter(|| crop_box(&black_box(&depth).to_point_cloud(), &params.crop))
        });
        group.bench_function("1_crop_depth", |b| b.iter(|| crop_depth_points(black_box(&depth), &params.crop)));
        group.bench_function("2_voxel_grid", |b| b.iter(|| voxel_grid(black_box(&st.points_m), &params.voxel)));
        group.bench_function("2b_vccs_cells", |b| b.iter(|| coarse_grid(black_box(&st.grid), &st.cell_params)));
        group.bench_function("3_adjacency", |b| b.iter(|| voxel_adjacency(black_box(&st.cells))));
        group.bench_function("4_normals", |b| {
            b.iter(|| estimate_normals(black_box(&st.cells), &st.adjacency, &params.normals))
        });
        group.bench_function("5_supervoxels", |b| {
            b.iter(|| supervoxels(black_box(&st.cells), &st.adjacency, &st.normals, &params.supervoxel))
        });
        group.bench_function("5b_plane_refit", |b| b.iter(|| black_box(&st).refit_planes()));
        group.bench_function("6_lccp", |b| b.iter(|| lccp(black_box(&st.sv), &params.lccp)));
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(300)).measurement_time(std::time::Duration::from_secs(1));
    targets = bench_stages
}
criterion_main!(benches);
