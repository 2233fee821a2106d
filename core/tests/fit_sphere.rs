//! Property tests: spheres of random size and pose, seen from the camera (the camera-facing
//! part only, as a depth sensor sees it), 0.5 mm depth noise, 1 mm quantisation, 2 mm voxels:
//! the sphere fit recovers them and wins the model choice.

mod fit_common;

use dorsal_core::perception::fit::{FitParams, fit_primitives};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{ModelKind, Primitive};
use fit_common::{Solid, capture, random_center, uncropped};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: fit_common::proptest_cases(48), ..ProptestConfig::default() })]

    #[test]
    fn spheres_are_recovered_and_chosen(
        seed in any::<u64>(),
        radius_mm in 8.0f32..55.0,
        distance_m in 0.15f32..0.32,
    ) {
        let mut rng = SeededRng::new(seed);
        let radius = radius_mm / 1000.0;
        // The centre far enough that the ball is in front of the camera's minimum range.
        let center = random_center(&mut rng, distance_m + radius, 0.25);
        let cap = capture(&[Solid::Ball { center, radius }], 0, &uncropped(0.0005), &mut rng);
        prop_assume!(cap.points.len() >= 30);
        let report = fit_primitives(&cap.points, &cap.normals, &FitParams::default(), seed, false);
        let best = report.best_fit().map(|f| f.primitive.kind());
        prop_assert_eq!(best, Some(ModelKind::Sphere), "{} points, fits {:?}", cap.points.len(), report.fits);
        let Some(Primitive::Sphere(s)) = report.fit_of(ModelKind::Sphere).map(|f| f.primitive) else {
            return Err(TestCaseError::fail("no sphere"));
        };
        let err_mm = (s.diameter_m() - 2.0 * radius) * 1000.0;
        prop_assert!(err_mm.abs() <= 1.0, "diameter error {} mm (radius {} mm)", err_mm, radius_mm);
        prop_assert!((s.center_m - center).length() <= 0.001, "centre off by {} m", (s.center_m - center).length());
    }
}
