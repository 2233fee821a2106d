//! Property tests: closed cylinders of random size and pose seen from the side (axis at least
//! 50 deg from the line of sight; end-on a can shows a disc, which is a plane), the
//! camera-facing part only, 0.5 mm noise, 1 mm quantisation, 2 mm voxels: the cylinder fit
//! recovers radius and axis and wins the model choice.

mod fit_common;

use dorsal_core::perception::fit::{FitParams, fit_primitives};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{ModelKind, Primitive};
use fit_common::{Solid, capture, random_axis_away_from, random_center, uncropped};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: fit_common::proptest_cases(48), ..ProptestConfig::default() })]

    #[test]
    fn cylinders_are_recovered_and_chosen(
        seed in any::<u64>(),
        radius_mm in 8.0f32..50.0,
        length_factor in 1.0f32..5.0,
        distance_m in 0.17f32..0.3,
    ) {
        let mut rng = SeededRng::new(seed);
        let radius = radius_mm / 1000.0;
        let length = (2.0 * radius * length_factor).clamp(0.025, 0.2);
        let center = random_center(&mut rng, distance_m + radius, 0.2);
        let axis = random_axis_away_from(&mut rng, center, 50f32.to_radians());
        let cap = capture(&[Solid::Can { center, axis, radius, length }], 0, &uncropped(0.0005), &mut rng);
        prop_assume!(cap.points.len() >= 40);
        let report = fit_primitives(&cap.points, &cap.normals, &FitParams::default(), seed, false);
        let best = report.best_fit().map(|f| f.primitive.kind());
        prop_assert_eq!(best, Some(ModelKind::Cylinder), "{} points, fits {:?}", cap.points.len(), report.fits);
        let Some(Primitive::Cylinder(c)) = report.fit_of(ModelKind::Cylinder).map(|f| f.primitive) else {
            return Err(TestCaseError::fail("no cylinder"));
        };
        let err_mm = (c.diameter_m() - 2.0 * radius) * 1000.0;
        prop_assert!(err_mm.abs() <= 1.5, "diameter error {} mm (radius {} mm)", err_mm, radius_mm);
        let tilt_deg = c.axis.get().dot(axis).abs().min(1.0).acos().to_degrees();
        prop_assert!(tilt_deg <= 3.0, "axis off by {} deg", tilt_deg);
        prop_assert!(c.axis_distance_m(center) <= 0.0015, "axis {} m from the centre", c.axis_distance_m(center));
        // The covered length cannot exceed the can (plus noise), and the visible side covers most of it.
        prop_assert!(c.length_m <= length + 0.003 && c.length_m >= 0.6 * length, "length {} of {}", c.length_m, length);
    }
}
