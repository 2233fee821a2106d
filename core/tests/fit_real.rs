//! The fits on real captures from the PCL test data (`data/pcl`, BSD; see its README) and the
//! ray-cast synthetic cylinder (`data/synthetic`): a mug of about 80 mm must come out as a
//! cylinder of 70-90 mm diameter, the milk carton as a cuboid. The captures are 0.7-0.9 m away
//! with 2-4 mm of noise, much noisier than the D435 at the paper's 115-365 mm, so this checks
//! that nothing is tuned to clean simulated data.
//!
//! The segment is made here crudely (crop box from the data README, support plane removed);
//! the real segmentation is another stage.

mod fit_common;

use dorsal_core::perception::fit::{FitParams, FitReport, fit_primitives};
use dorsal_core::perception::fit_plane::{PlaneEstimator, PlaneSample, fit_plane};
use dorsal_core::perception::ransac::{PointSet, RansacParams};
use dorsal_core::geometry::UnitVec3;
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{ModelKind, Primitive};
use fit_common::{normals, repo_cloud, voxelize};
use glam::Vec3;

/// Normal neighbourhood for these noisy captures, metres (2.5 voxels; the D435 at 0.2 m needs
/// less).
const REAL_NORMAL_RADIUS_M: f32 = 0.008;

fn crop(points: &[Vec3], lo: Vec3, hi: Vec3) -> Vec<Vec3> {
    points.iter().copied().filter(|p| p.is_finite() && p.cmpge(lo).all() && p.cmple(hi).all()).collect()
}

/// The table / floor normal in both PCL scenes, camera frame: the sensor looks down at about
/// 33 deg (measured on the mug scene's table: (0.017, -0.837, -0.547)).
const SUPPORT_UP: Vec3 = Vec3::new(0.0, -0.837, -0.547);

/// Removes the support plane (the table or floor: the largest plane within 30 deg of
/// [`SUPPORT_UP`]) and everything behind it, seen from the camera. `band_m` is the
/// half-thickness removed around the plane.
fn remove_support(points: Vec<Vec3>, band_m: f32) -> Vec<Vec3> {
    let nan = vec![Vec3::NAN; points.len()];
    let data = PointSet::new(&points, &nan).expect("same length");
    let pool: Vec<usize> = (0..points.len()).collect();
    let ransac = RansacParams { distance_threshold_m: band_m, ..RansacParams::default() };
    // Normal near SUPPORT_UP = perpendicular (within 30 deg) to two directions across it.
    let across = Vec3::X;
    let forward = SUPPORT_UP.cross(across).normalize();
    let e = PlaneEstimator::new(
        PlaneSample::ThreePoints,
        [UnitVec3::new(across), UnitVec3::new(forward)],
        30f32.to_radians(),
        None,
    );
    let out = fit_plane(&data, &pool, &e, &ransac, &mut SeededRng::new(1)).expect("a support plane");
    let plane = out.model;
    println!("support plane normal {:?} inliers {} of {}", plane.normal.get(), out.inliers, points.len());
    // Orient the normal towards the camera at the origin.
    let sign = if plane.signed_distance_m(Vec3::ZERO) > 0.0 { 1.0 } else { -1.0 };
    points.into_iter().filter(|p| sign * plane.signed_distance_m(*p) > band_m).collect()
}

fn fit(points: &[Vec3]) -> (FitReport, usize) {
    let vox = voxelize(points, 0.002);
    let nrm = normals(&vox, REAL_NORMAL_RADIUS_M);
    (fit_primitives(&vox, &nrm, &FitParams::default(), 7, false), vox.len())
}

fn describe(r: &FitReport) -> String {
    r.fits
        .iter()
        .map(|f| {
            let size = match f.primitive {
                Primitive::Sphere(s) => format!("d {:.1} mm", s.diameter_m() * 1e3),
                Primitive::Cylinder(c) => format!("d {:.1} mm, l {:.1} mm", c.diameter_m() * 1e3, c.length_m * 1e3),
                Primitive::Cuboid(b) => format!("{:.1?} mm", b.dims_m.map(|d| d * 1e3)),
            };
            format!("{} {size} score {:.3} rms {:.2} mm", f.primitive.kind(), f.score, f.rms_m * 1e3)
        })
        .collect::<Vec<_>>()
        .join("; ")
}

#[test]
fn the_mug_is_a_cylinder_of_about_80_mm() {
    let pts = repo_cloud("pcl/table_scene_mug_stereo_textured.pcd");
    let box_pts = crop(&pts, Vec3::new(-0.01, -0.01, 0.69), Vec3::new(0.17, 0.15, 0.94));
    let mug = remove_support(box_pts, 0.006);
    let (r, n) = fit(&mug);
    println!("mug: {n} voxels: {}", describe(&r));
    let best = r.best_fit().expect("a model");
    let Primitive::Cylinder(c) = best.primitive else { panic!("mug fitted as {}: {}", best.primitive.kind(), describe(&r)) };
    let d_mm = c.diameter_m() * 1000.0;
    assert!((70.0..=90.0).contains(&d_mm), "mug diameter {d_mm} mm");
}

#[test]
fn the_milk_carton_is_a_cuboid() {
    let pts = repo_cloud("pcl/milk.pcd");
    let (r, n) = fit(&pts);
    println!("milk.pcd: {n} voxels: {}", describe(&r));
    assert_eq!(r.best_fit().map(|f| f.primitive.kind()), Some(ModelKind::Cuboid), "{}", describe(&r));

    let scene = repo_cloud("pcl/milk_cartoon_all_small_clorox.pcd");
    // The README's crop box holds the carton and a sliver of floor at its foot (y > -0.02),
    // left in as a segmentation would leave it.
    let carton = crop(&scene, Vec3::new(-0.14, -0.26, 0.68), Vec3::new(0.02, -0.01, 0.93));
    let (r, n) = fit(&carton);
    println!("milk scene: {n} voxels: {}", describe(&r));
    assert_eq!(r.best_fit().map(|f| f.primitive.kind()), Some(ModelKind::Cuboid), "{}", describe(&r));
}

#[test]
fn the_synthetic_can_is_a_53_mm_cylinder() {
    let pts = repo_cloud("synthetic/cyl53x132_z250.pcd");
    let finite: Vec<Vec3> = pts.into_iter().filter(|p| p.is_finite()).collect();
    let (r, n) = fit(&finite);
    println!("synthetic can: {n} voxels: {}", describe(&r));
    let best = r.best_fit().expect("a model");
    let Primitive::Cylinder(c) = best.primitive else { panic!("fitted as {}", describe(&r)) };
    assert!((c.diameter_m() * 1000.0 - 53.0).abs() < 1.0, "{}", describe(&r));
    assert!((c.length_m * 1000.0 - 132.0).abs() < 4.0, "{}", describe(&r));
}
