//! Property tests: boxes of random size (15-150 mm edges) and pose seen by the camera (the
//! visible faces only), 0.5 mm noise, 1 mm quantisation, 2 mm voxels: the cuboid wins the model
//! choice, and the face the ray through the box centre enters comes out with the right width and
//! length.

mod fit_common;

use dorsal_core::Intrinsics;
use dorsal_core::geometry::Isometry3;
use dorsal_core::perception::aimed_face::{AimedFaceParams, aimed_face};
use dorsal_core::perception::fit::{FitParams, fit_primitives};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{ModelKind, Primitive};
use fit_common::{Solid, block, capture, random_center, random_rotation, uncropped};
use glam::{Quat, Vec3};
use proptest::prelude::*;

/// Distance between neighbouring samples along `axis` (unit) on a surface at `p_m` (camera
/// frame) seen through `intrinsics`: one pixel's footprint at that depth over the sine of the
/// angle between `axis` and the line of sight.
fn sample_spacing_m(intrinsics: &Intrinsics, p_m: Vec3, axis: Vec3) -> f32 {
    let footprint_m = p_m.z / intrinsics.fx_px;
    footprint_m / axis.cross(p_m.normalize()).length().max(1e-3)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: fit_common::proptest_cases(48), ..ProptestConfig::default() })]

    #[test]
    fn boxes_are_chosen_and_the_aimed_face_measured(
        seed in any::<u64>(),
        dims_mm in prop::array::uniform3(15.0f32..150.0),
        distance_m in 0.2f32..0.33,
    ) {
        let mut rng = SeededRng::new(seed);
        let dims = dims_mm.map(|d| d / 1000.0);
        let half_diag = 0.5 * Vec3::from_array(dims).length();
        let center = random_center(&mut rng, distance_m + half_diag, 0.2);
        let truth = block(center, random_rotation(&mut rng), dims);
        let sensor = uncropped(0.0005);
        let cap = capture(&[Solid::Block(truth)], 0, &sensor, &mut rng);
        prop_assume!(cap.points.len() >= 60);
        let report = fit_primitives(&cap.points, &cap.normals, &FitParams::default(), seed, false);
        let best = report.best_fit().map(|f| f.primitive.kind());
        prop_assert_eq!(best, Some(ModelKind::Cuboid), "{} points, fits {:?}", cap.points.len(), report.fits);
        let Some(Primitive::Cuboid(fitted)) = report.fit_of(ModelKind::Cuboid).map(|f| f.primitive) else {
            return Err(TestCaseError::fail("no cuboid"));
        };

        // The aiming ray from the camera through the box centre (socket frame = the camera
        // turned so that its z axis points at the centre).
        let camera_from_socket = Isometry3::from_rotation(Quat::from_rotation_arc(Vec3::Z, center.normalize()));
        let socket_from_camera = camera_from_socket.inverse();
        let params = AimedFaceParams::default();
        let want = aimed_face(&truth, &socket_from_camera, &params).expect("valid box");
        // Only where the answer is unambiguous: the hit well inside the face, the face not seen
        // at a grazing angle.
        let off = want.hit_m - want.center_m;
        let inside = (0..3).filter(|&k| k != want.normal_axis).all(|k| {
            off.dot(truth.axes[k].get()).abs() <= 0.5 * truth.dims_m[k] - 0.006
        });
        let frontal = want.normal.get().dot(-center.normalize()) >= 70f32.to_radians().cos();
        prop_assume!(inside && frontal);
        let got = aimed_face(&fitted, &socket_from_camera, &params).expect("valid fit");
        let (dw, dl) = ((got.width_m - want.width_m) * 1000.0, (got.length_m - want.length_m) * 1000.0);
        // 2 mm on the width and 3 mm on the length where the samples across the face's far edge
        // lie no further apart than the voxels; where they are sparser, the edge may lie up to
        // the excess further out than the last sample (a 149 mm edge 30 deg off the line of sight
        // is sampled every 4.4 mm at its far end, 0.46 m away).
        let excess_mm = |axis: Vec3, extent_m: f32| {
            let far = [1.0f32, -1.0]
                .map(|s| want.center_m + axis * (0.5 * s * extent_m))
                .into_iter()
                .fold(Vec3::ZERO, |a, b| if b.length() > a.length() { b } else { a });
            (sample_spacing_m(&sensor.intrinsics, far, axis) - sensor.voxel_m).max(0.0) * 1000.0
        };
        let (tw, tl) = (
            2.0 + excess_mm(want.width_axis.get(), want.width_m),
            3.0 + excess_mm(want.length_axis.get(), want.length_m),
        );
        prop_assert!(dw.abs() <= tw && dl.abs() <= tl,
            "face {:?} mm, want {:?} mm within {:?} mm (box {:?} mm)", [got.width_m * 1e3, got.length_m * 1e3],
            [want.width_m * 1e3, want.length_m * 1e3], [tw, tl], dims_mm);
    }
}
