//! The real PCL captures and the synthetic cylinder in `data/` read with the expected counts,
//! organization, fields and extents (figures from `data/pcl/README.md` and
//! `data/synthetic/README.md`).

#![allow(clippy::unwrap_used, reason = "test helpers: a panic is a failed test, as clippy.toml allows in #[test]s")]

use std::path::Path;

use dorsal_core::{CloudLayout, PointCloud};
use dorsal_drivers::formats::{CloudFile, ScalarType, read_cloud, read_pcd};
use glam::Vec3;

const MILK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pcl/milk.pcd");
const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pcl/milk_cartoon_all_small_clorox.pcd");
const MUG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pcl/table_scene_mug_stereo_textured.pcd");
const CYLINDER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/synthetic/cyl53x132_z250.pcd");

/// Min and max corner of the finite points.
fn bounds(cloud: &PointCloud) -> (Vec3, Vec3) {
    cloud
        .finite_points()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| (lo.min(p), hi.max(p)))
}

/// Asserts `value` is within `tol` of `expected`, per axis.
fn assert_near(value: Vec3, expected: Vec3, tol: f32, what: &str) {
    assert!((value - expected).abs().max_element() <= tol, "{what}: {value} vs {expected} (tol {tol})");
}

/// Fraction of finite points inside a box.
fn fraction_in(cloud: &PointCloud, lo: Vec3, hi: Vec3) -> f64 {
    let inside = cloud.finite_points().filter(|p| p.cmpge(lo).all() && p.cmple(hi).all()).count();
    inside as f64 / cloud.finite_count() as f64
}

fn read(path: &str) -> CloudFile {
    read_cloud(Path::new(path)).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn milk_carton_segment() {
    let f = read(MILK);
    assert_eq!(f.cloud.layout, CloudLayout::Unorganized);
    assert_eq!(f.cloud.len(), 13_704);
    assert_eq!(f.cloud.finite_count(), 13_704);
    assert!(f.fields.is_empty());
    // README: x [-0.14, 0.014], y [-0.264, -0.012], z [0.714, 0.891].
    let (lo, hi) = bounds(&f.cloud);
    assert_near(lo, Vec3::new(-0.14, -0.264, 0.714), 0.002, "milk.pcd min");
    assert_near(hi, Vec3::new(0.014, -0.012, 0.891), 0.002, "milk.pcd max");
}

#[test]
fn milk_scene_is_organized_with_rgba() {
    let f = read(SCENE);
    assert_eq!(f.cloud.layout, CloudLayout::Organized { width: 640, height: 480 });
    assert_eq!(f.cloud.len(), 307_200);
    assert_eq!(f.cloud.finite_count(), 241_407);
    let rgba = f.field("rgba").expect("rgba field");
    assert_eq!(rgba.scalar, ScalarType::U32);
    assert_eq!(rgba.count, 1);
    assert_eq!(rgba.bits.len(), 307_200);
    // A colour image: many distinct colours on the finite pixels.
    let mut colours: Vec<u64> =
        (0..f.cloud.len()).filter(|&i| f.cloud.points_m[i].is_finite()).map(|i| rgba.bits[i]).collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(colours.len() > 1000, "{} colours", colours.len());
    // README: floor from z 0.52 to 1.8 m, nothing nearer than 0.50 m.
    let (lo, hi) = bounds(&f.cloud);
    assert!(lo.z >= 0.50 && lo.z < 0.53, "nearest z {}", lo.z);
    assert!(hi.z > 1.8 && hi.z < 2.5, "farthest z {}", hi.z);
    // README: the milk carton at x [-0.13, 0.00], y [-0.24, -0.02], z [0.72, 0.86], and it lies in
    // the crop box `-0.14,-0.26,0.68,0.02,-0.01,0.93`.
    let in_carton = fraction_in(&f.cloud, Vec3::new(-0.13, -0.24, 0.72), Vec3::new(0.0, -0.02, 0.86));
    assert!(in_carton > 0.02 && in_carton < 0.2, "carton fraction {in_carton}");
    // Organized means row-major pixels: the top third looks farther than the bottom third (the
    // floor recedes towards the top of the image).
    let mean_z = |rows: std::ops::Range<usize>| {
        let pts: Vec<f32> = f.cloud.points_m[rows.start * 640..rows.end * 640]
            .iter()
            .filter(|p| p.is_finite())
            .map(|p| p.z)
            .collect();
        pts.iter().sum::<f32>() / pts.len() as f32
    };
    let (top, bottom) = (mean_z(0..160), mean_z(320..480));
    assert!(top > bottom + 0.3, "top {top} vs bottom {bottom}");
}

#[test]
fn mug_scene_is_organized_with_rgba() {
    let f = read(MUG);
    assert_eq!(f.cloud.layout, CloudLayout::Organized { width: 640, height: 480 });
    assert_eq!(f.cloud.len(), 307_200);
    assert_eq!(f.cloud.finite_count(), 209_280);
    assert!(f.field("rgba").is_some());
    // README: table from z 0.72 (image bottom) to 1.0 m, a wall behind at about 2 m; the mug at
    // x [0.00, 0.15], y [0.01, 0.14], z [0.70, 0.80].
    let (lo, hi) = bounds(&f.cloud);
    assert!(lo.z > 0.68 && lo.z < 0.72, "nearest z {}", lo.z);
    assert!(hi.z > 1.9, "farthest z {}", hi.z);
    let in_mug = fraction_in(&f.cloud, Vec3::new(0.0, 0.01, 0.70), Vec3::new(0.15, 0.14, 0.80));
    assert!(in_mug > 0.01, "mug fraction {in_mug}");
}

#[test]
fn synthetic_cylinder_binary() {
    let f = read_pcd(Path::new(CYLINDER)).unwrap();
    assert_eq!(f.cloud.layout, CloudLayout::Organized { width: 640, height: 480 });
    assert_eq!(f.cloud.finite_count(), 34_020);
    // README: 53 mm diameter, 132 mm tall, axis at x = 0, z = 0.250, seen from the camera side.
    let (lo, hi) = bounds(&f.cloud);
    assert_near(Vec3::new(lo.x, lo.y, 0.0), Vec3::new(-0.0265, -0.066, 0.0), 0.002, "cylinder min");
    assert_near(Vec3::new(hi.x, hi.y, 0.0), Vec3::new(0.0265, 0.066, 0.0), 0.002, "cylinder max");
    assert!(lo.z > 0.25 - 0.0265 - 0.003 && hi.z <= 0.25 + 0.003, "z {lo} {hi}");
    // Every point on the surface: distance to the axis is the radius (noise 0.5 mm).
    for p in f.cloud.finite_points() {
        let r = (p.x * p.x + (p.z - 0.25) * (p.z - 0.25)).sqrt();
        assert!((r - 0.0265).abs() < 0.004, "radius {r} at {p}");
    }
}

#[test]
fn extension_dispatch_is_case_insensitive() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("formats_real_ext");
    std::fs::create_dir_all(&dir).unwrap();
    let upper = dir.join("MILK.PCD");
    std::fs::copy(MILK, &upper).unwrap();
    assert_eq!(read_cloud(&upper).unwrap().cloud.len(), 13_704);
    let other = dir.join("milk.xyz");
    std::fs::copy(MILK, &other).unwrap();
    let e = read_cloud(&other).unwrap_err().to_string();
    assert!(e.contains("milk.xyz") && e.contains("unknown point-cloud file extension \"xyz\""), "{e}");
    let none = dir.join("milk");
    let e = read_cloud(&none).unwrap_err().to_string();
    assert!(e.contains("extension \"\""), "{e}");
}
