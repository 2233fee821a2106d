//! Reading and writing point-cloud files: the real 2.5 MB `binary_compressed` capture (640 x 480,
//! x y z rgba) and the 3.7 MB `binary` synthetic cylinder. Measures and prints; asserts nothing.
//!
//! Besides criterion's wall-clock figures, each case prints the CPU time of its own thread per
//! iteration (Linux `/proc/thread-self/schedstat`), which stays meaningful when other jobs share
//! the cores.
//!
//! Run with `cargo bench -p dorsal-drivers --bench formats`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use dorsal_drivers::formats::{PcdEncoding, PlyEncoding, encode_pcd, encode_ply, lzf, parse_pcd, read_pcd};

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pcl/milk_cartoon_all_small_clorox.pcd");
const CYLINDER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/synthetic/cyl53x132_z250.pcd");
/// Rounds and iterations per round for the CPU-time figure; the fastest round is printed (the
/// least disturbed by other jobs on the machine).
const CPU_ROUNDS: u32 = 5;
const CPU_ITERATIONS: u32 = 10;

/// Nanoseconds this thread has run on a CPU, if the kernel tells.
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}

/// Runs `f` in rounds of a fixed number of iterations and prints the smallest CPU time per
/// iteration.
fn print_cpu_time<T>(name: &str, mut f: impl FnMut() -> T) {
    black_box(f());
    let mut best_ms = f64::INFINITY;
    for _ in 0..CPU_ROUNDS {
        let Some(start) = thread_cpu_ns() else { return };
        for _ in 0..CPU_ITERATIONS {
            black_box(f());
        }
        let Some(end) = thread_cpu_ns() else { return };
        best_ms = best_ms.min((end - start) as f64 / 1e6 / f64::from(CPU_ITERATIONS));
    }
    println!("cpu time {name}: {best_ms:.2} ms per iteration (best of {CPU_ROUNDS} rounds)");
}

fn formats(c: &mut Criterion) {
    let Ok(scene_bytes) = std::fs::read(SCENE) else { return };
    let Ok(cylinder_bytes) = std::fs::read(CYLINDER) else { return };
    let Ok(scene) = parse_pcd(&scene_bytes, SCENE) else { return };
    let Ok(packed) = encode_pcd(&scene.cloud, &scene.fields, PcdEncoding::BinaryCompressed) else { return };
    let Ok(ascii) = encode_pcd(&scene.cloud, &scene.fields, PcdEncoding::Ascii) else { return };
    let header_end = packed.windows(23).position(|w| w == b"DATA binary_compressed\n").map_or(0, |p| p + 23);
    let stream = &packed[header_end + 8..];
    let plain_len = scene.cloud.len() * 16;
    println!(
        "scene binary_compressed: PCL's file {} bytes, re-encoded here {} bytes ({plain_len} bytes of point data)",
        scene_bytes.len(),
        packed.len(),
    );

    let mut case = |name: &str, f: &mut dyn FnMut()| {
        print_cpu_time(name, &mut *f);
        c.bench_function(name, |b| b.iter(&mut *f));
    };
    case("read_pcd scene binary_compressed (file)", &mut || {
        black_box(read_pcd(black_box(Path::new(SCENE))).is_ok());
    });
    case("parse_pcd scene binary_compressed (memory)", &mut || {
        black_box(parse_pcd(black_box(&scene_bytes), "scene.pcd").is_ok());
    });
    case("lzf decompress scene (4.9 MB)", &mut || {
        black_box(lzf::decompress(black_box(stream), plain_len).is_ok());
    });
    case("parse_pcd cylinder binary (memory)", &mut || {
        black_box(parse_pcd(black_box(&cylinder_bytes), "cyl.pcd").is_ok());
    });
    case("parse_pcd scene ascii (memory)", &mut || {
        black_box(parse_pcd(black_box(&ascii), "scene.pcd").is_ok());
    });
    case("encode_pcd scene binary_compressed", &mut || {
        black_box(encode_pcd(black_box(&scene.cloud), &scene.fields, PcdEncoding::BinaryCompressed).is_ok());
    });
    case("encode_pcd scene binary", &mut || {
        black_box(encode_pcd(black_box(&scene.cloud), &scene.fields, PcdEncoding::Binary).is_ok());
    });
    case("encode_pcd scene ascii", &mut || {
        black_box(encode_pcd(black_box(&scene.cloud), &scene.fields, PcdEncoding::Ascii).is_ok());
    });
    case("encode_ply scene binary_little_endian", &mut || {
        black_box(encode_ply(black_box(&scene.cloud), &scene.fields, PlyEncoding::BinaryLittleEndian).is_ok());
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = formats
}
criterion_main!(benches);
