//! Robustness: the target segment as an imperfect segmentation leaves it, with up to 25 % of
//! its points from a flat patch touching the object (a table) and up to 8 % scattered around
//! (neighbours, flying pixels). The right model kind must still win and the size stay close.

mod fit_common;

use dorsal_core::perception::fit::{FitParams, fit_primitives};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{ModelKind, Primitive};
use fit_common::{Solid, block, capture, random_axis_away_from, random_center, random_rotation, uncropped};
use glam::Vec3;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: fit_common::proptest_cases(60), ..ProptestConfig::default() })]

    #[test]
    fn contaminated_segments_keep_the_right_model(
        seed in any::<u64>(),
        kind in 0usize..3,
        table_fraction in 0.0f32..0.25,
        scatter_fraction in 0.0f32..0.08,
    ) {
        let mut rng = SeededRng::new(seed);
        let center = random_center(&mut rng, 0.25, 0.2);
        let solid = match kind {
            0 => Solid::Ball { center, radius: rng.uniform_range(0.012, 0.045) as f32 },
            1 => Solid::Can {
                center,
                axis: random_axis_away_from(&mut rng, center, 1.0),
                radius: rng.uniform_range(0.012, 0.04) as f32,
                length: rng.uniform_range(0.04, 0.15) as f32,
            },
            _ => Solid::Block(block(center, random_rotation(&mut rng), [
                rng.uniform_range(0.02, 0.1) as f32,
                rng.uniform_range(0.03, 0.12) as f32,
                rng.uniform_range(0.04, 0.15) as f32,
            ])),
        };
        let mut cap = capture(&[solid], 0, &uncropped(0.0005), &mut rng);
        let n = cap.points.len();
        prop_assume!(n >= 60);
        // A table patch below the object (camera looking down at it), and scattered points.
        let (bc, br) = solid.bounds();
        let up = Vec3::new(0.0, -1.0, -0.3).normalize();
        let u = up.any_orthonormal_vector();
        let v = up.cross(u);
        for _ in 0..(table_fraction * n as f32) as usize {
            let q = bc - up * (br * 0.9) + u * rng.uniform_range(-0.06, 0.06) as f32
                + v * rng.uniform_range(-0.06, 0.0) as f32 + up * (rng.gaussian() as f32 * 0.0005);
            cap.points.push(q);
            cap.normals.push(up);
        }
        for _ in 0..(scatter_fraction * n as f32) as usize {
            let q = bc + Vec3::new(
                rng.uniform_range(-0.08, 0.08) as f32,
                rng.uniform_range(-0.08, 0.08) as f32,
                rng.uniform_range(-0.05, 0.05) as f32,
            );
            cap.points.push(q);
            cap.normals.push(random_rotation(&mut rng) * Vec3::X);
        }
        let r = fit_primitives(&cap.points, &cap.normals, &FitParams::default(), seed, false);
        let want = [ModelKind::Sphere, ModelKind::Cylinder, ModelKind::Cuboid][kind];
        prop_assert_eq!(r.best_fit().map(|f| f.primitive.kind()), Some(want), "fits {:?}", r.fits);
        let size_err_mm = match (solid, r.best_fit().map(|f| f.primitive)) {
            (Solid::Ball { radius, .. }, Some(Primitive::Sphere(s))) => (s.radius_m - radius) * 2000.0,
            (Solid::Can { radius, .. }, Some(Primitive::Cylinder(c))) => (c.radius_m - radius) * 2000.0,
            _ => 0.0,
        };
        prop_assert!(size_err_mm.abs() <= 1.5, "diameter error {} mm", size_err_mm);
    }
}
