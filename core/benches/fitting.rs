//! Primitive fitting on simulated Table 1 targets (see `tests/fit_common`): the three RANSAC
//! fits and the model choice, serial (one core) and parallel (`rayon::join`). Prints the point
//! counts; criterion prints the times. `cargo bench -p dorsal-core --bench fitting`.

#[path = "../tests/fit_common/mod.rs"]
mod fit_common;

use criterion::{Criterion, criterion_group};
use dorsal_core::perception::fit::{FitParams, fit_primitives};
use dorsal_core::perception::fit_cuboid::fit_cuboid;
use dorsal_core::perception::fit_cylinder::fit_cylinder;
use dorsal_core::perception::fit_sphere::fit_sphere;
use dorsal_core::perception::ransac::PointSet;
use dorsal_core::rng::SeededRng;
use fit_common::{Capture, Sensor, Solid, block, capture};
use glam::{Quat, Vec3};

fn targets() -> Vec<(&'static str, Capture)> {
    let mut rng = SeededRng::new(77);
    let sensor = Sensor::default();
    let c = Vec3::new(0.0, 0.03, 0.22);
    let cases: Vec<(&'static str, Solid)> = vec![
        ("ball_33mm", Solid::Ball { center: c, radius: 0.0165 }),
        ("cap_34x27", Solid::Can { center: c, axis: Quat::from_rotation_x(-0.3) * Vec3::Y, radius: 0.017, length: 0.027 }),
        ("ball_85mm", Solid::Ball { center: c + Vec3::Z * 0.03, radius: 0.0425 }),
        ("can_53x132", Solid::Can { center: c, axis: Quat::from_rotation_z(0.4) * Vec3::Y, radius: 0.0265, length: 0.132 }),
        ("box_52x91x143", Solid::Block(block(c + Vec3::Z * 0.03, Quat::from_rotation_y(0.5) * Quat::from_rotation_x(-0.3), [0.091, 0.143, 0.052]))),
        ("can_75x230", Solid::Can { center: c + Vec3::Z * 0.03, axis: Vec3::X, radius: 0.0375, length: 0.23 }),
    ];
    cases.into_iter().map(|(name, s)| (name, capture(&[s], 0, &sensor, &mut rng))).collect()
}

fn bench_fitting(c: &mut Criterion) {
    let params = FitParams::default();
    let mut group = c.benchmark_group("fit_primitives");
    for (name, cap) in targets() {
        println!("{name}: {} points", cap.points.len());
        group.bench_function(format!("{name}_{}pts_serial", cap.points.len()), |b| {
            let mut seed = 0u64;
            b.iter(|| {
                seed = seed.wrapping_add(1);
                std::hint::black_box(fit_primitives(&cap.points, &cap.normals, &params, seed, false))
            })
        });
        group.bench_function(format!("{name}_{}pts_parallel", cap.points.len()), |b| {
            let mut seed = 0u64;
            b.iter(|| {
                seed = seed.wrapping_add(1);
                std::hint::black_box(fit_primitives(&cap.points, &cap.normals, &params, seed, true))
            })
        });
    }
    group.finish();
}

fn bench_per_kind(c: &mut Criterion) {
    let params = FitParams::default();
    let mut group = c.benchmark_group("per_kind");
    for (name, cap) in targets() {
        let data = PointSet::new(&cap.points, &cap.normals).expect("same length");
        group.bench_function(format!("{name}_sphere"), |b| {
            let mut rng = SeededRng::new(1);
            b.iter(|| std::hint::black_box(fit_sphere(&data, &params.sphere, &params.ransac, &mut rng)))
        });
        group.bench_function(format!("{name}_cylinder"), |b| {
            let mut rng = SeededRng::new(1);
            b.iter(|| std::hint::black_box(fit_cylinder(&data, &params.cylinder, &params.ransac, &mut rng)))
        });
        group.bench_function(format!("{name}_cuboid"), |b| {
            let mut rng = SeededRng::new(1);
            b.iter(|| std::hint::black_box(fit_cuboid(&data, &params.cuboid, &params.ransac, &mut rng)))
        });
        let mut rng = SeededRng::new(1);
        let s = fit_sphere(&data, &params.sphere, &params.ransac, &mut rng).map(|o| o.iterations);
        let cy = fit_cylinder(&data, &params.cylinder, &params.ransac, &mut rng).map(|o| o.iterations);
        println!("{name}: iterations sphere {s:?} cylinder {cy:?}");
    }
    group.finish();
}

/// On-CPU time of this thread, nanoseconds (`/proc/thread-self/schedstat`, first field), so that
/// a machine shared with other jobs does not inflate the figures; `None` off Linux.
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}

/// `FIT_CPU_BATCHES=n` (optionally `FIT_CPU_TARGET=name`, `FIT_CPU_PER_BATCH=fits`): instead of
/// criterion, runs `n` batches of 200 serial fits per target and
/// prints the median and 90th percentile of the per-fit on-CPU time of the calling thread (one
/// core), with the wall time for comparison. The kernel updates the figure at scheduler ticks
/// (4 ms), so a batch of 200 fits resolves 20 us.
fn cpu_time_report(batches: usize) {
    let params = FitParams::default();
    let per_batch: u64 = std::env::var("FIT_CPU_PER_BATCH").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let only = std::env::var("FIT_CPU_TARGET").ok();
    for (name, cap) in targets() {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let mut cpu_us = Vec::new();
        let mut wall_us = Vec::new();
        let mut fit_ms: Vec<f32> = Vec::new();
        let mut seed = 0u64;
        for _ in 0..batches {
            let (c0, w0) = (thread_cpu_ns(), std::time::Instant::now());
            for _ in 0..per_batch {
                seed += 1;
                let r = std::hint::black_box(fit_primitives(&cap.points, &cap.normals, &params, seed, false));
                fit_ms.push(r.fit_ms);
            }
            let wall = w0.elapsed().as_secs_f64() * 1e6 / per_batch as f64;
            if let (Some(a), Some(b)) = (c0, thread_cpu_ns()) {
                cpu_us.push((b - a) as f64 / 1e3 / per_batch as f64);
            }
            wall_us.push(wall);
        }
        let stats = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            if v.is_empty() { (f64::NAN, f64::NAN) } else { (v[v.len() / 2], v[(v.len() * 9).div_ceil(10) - 1]) }
        };
        let (cm, c9) = stats(&mut cpu_us);
        let (wm, w9) = stats(&mut wall_us);
        let mut single: Vec<f64> = fit_ms.iter().map(|&m| f64::from(m) * 1000.0).collect();
        let (sm, s9) = stats(&mut single);
        println!(
            "{name:>16} {:>5} points: serial fit on-CPU median {cm:7.1} us p90 {c9:7.1} us | wall per batch median {wm:7.1} us p90 {w9:7.1} us | single-fit wall median {sm:7.1} us p90 {s9:7.1} us",
            cap.points.len()
        );
    }
}

criterion_group!(benches, bench_fitting, bench_per_kind);

fn main() {
    if let Some(batches) = std::env::var("FIT_CPU_BATCHES").ok().and_then(|s| s.parse().ok()) {
        cpu_time_report(batches);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
