//! Simulated D435 frame time (the camera runs at 90 fps, so a frame should take at most
//! 11 ms on one core). Renders from the end of each target's approach path at 0.25 m, wrist
//! neutral, single-threaded `render` (and `render_parallel` for the heaviest scene). Prints;
//! asserts nothing.
//!
//! The machine is shared, so besides criterion's wall-clock times the bench prints the CPU
//! time the rendering thread used per frame (from `/proc/thread-self/stat`), which does not
//! grow when other processes compete for the two cores.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use dorsal_core::frames::{CameraMount, WristRange};
use dorsal_core::geometry::Isometry3;
use dorsal_core::time::Timestamp;
use dorsal_drivers::sim::{ApproachParams, ApproachPath, D435Sim, D435SimParams, Scene, SceneId, build_scene};

/// Camera-to-target distance of the benchmark views, metres.
const BENCH_DISTANCE_M: f32 = 0.25;

/// CPU time used by the calling thread, seconds: utime + stime from `/proc/thread-self/stat`
/// (fields 14 and 15, in USER_HZ = 100 ticks per second). `None` where /proc is missing.
fn thread_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let (_, after_name) = stat.rsplit_once(')')?;
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// CPU seconds to spend per measurement: 200 ticks, so the tick rounding is below 1 %.
const CPU_MEASURE_SECS: f64 = 2.0;

/// Prints and returns the CPU time per rendered frame of one view, seconds.
fn print_cpu_time(name: &str, sim: &D435Sim, scene: &Scene, pose: &Isometry3) -> Option<f64> {
    let Some(start) = thread_cpu_secs() else {
        println!("{name}: no /proc/thread-self/stat, CPU time not measured");
        return None;
    };
    let wall = std::time::Instant::now();
    let mut frames = 0u32;
    let mut used = 0.0;
    while used < CPU_MEASURE_SECS {
        black_box(sim.render(scene, pose, Timestamp::ZERO, u64::from(frames)));
        frames += 1;
        if frames.is_multiple_of(16) {
            used = thread_cpu_secs().unwrap_or(start + CPU_MEASURE_SECS) - start;
        }
    }
    let wall_ms = wall.elapsed().as_secs_f64() * 1e3 / f64::from(frames);
    println!(
        "{name}: {:.2} ms CPU per frame ({frames} frames; {wall_ms:.2} ms wall per frame on the shared machine)",
        used * 1e3 / f64::from(frames)
    );
    Some(used / f64::from(frames))
}

fn view(id: SceneId, place: u8) -> (Scene, Isometry3) {
    let scene = build_scene(id).expect("library scene");
    let target = scene.target(place).expect("target place").clone();
    let (range, mount) = (WristRange::default(), CameraMount::default());
    let path = ApproachPath::new(&target, &ApproachParams::default(), range, mount).expect("approach");
    let pose = path.pose_at_distance(BENCH_DISTANCE_M, 0.0).world_from_camera(&range, &mount);
    (scene, pose)
}

fn bench_render(c: &mut Criterion) {
    let sim = D435Sim::new(D435SimParams::default(), 1).expect("default parameters");
    let mut views = vec![("phase1/03".to_string(), view(SceneId::Phase1(3), 1))];
    for letter in ['A', 'B', 'C', 'D'] {
        for place in 1..=4 {
            views.push((format!("phase2/{letter} target {place}"), view(SceneId::Phase2(letter), place)));
        }
    }
    let cpu: Vec<Option<f64>> =
        views.iter().map(|(name, (scene, pose))| print_cpu_time(&format!("render {name} at 0.25 m"), &sim, scene, pose)).collect();
    // The heaviest Phase II view by CPU time (the first view is phase1/03).
    let heaviest = (1..views.len()).max_by(|&a, &b| cpu[a].unwrap_or(0.0).total_cmp(&cpu[b].unwrap_or(0.0))).unwrap_or(1);
    println!("heaviest Phase II view: {}", views[heaviest].0);
    let mut group = c.benchmark_group("d435_sim");
    for (i, (name, (scene, pose))) in views.iter().enumerate() {
        if i != 0 && i != heaviest {
            continue;
        }
        group.bench_function(format!("render {name} at 0.25 m"), |b| {
            b.iter(|| black_box(sim.render(scene, pose, Timestamp::ZERO, 0)))
        });
        group.bench_function(format!("ray_cast {name} at 0.25 m"), |b| b.iter(|| black_box(sim.ray_cast(scene, pose))));
        if i == heaviest {
            group.bench_function(format!("render_parallel {name} at 0.25 m"), |b| {
                b.iter(|| black_box(sim.render_parallel(scene, pose, Timestamp::ZERO, 0)))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
