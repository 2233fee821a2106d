//! Determinism (same input and seed give the same fits; serial and parallel give the same
//! fits) and degenerate inputs (never a panic; too few, non-finite, collinear or repeated points
//! give no fits).

mod fit_common;

use dorsal_core::perception::fit::{FitParams, FitReport, fit_primitives};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::ModelKind;
use fit_common::{Solid, block, capture, random_axis_away_from, random_center, random_rotation, uncropped};
use glam::Vec3;
use proptest::prelude::*;

/// The deterministic part of a report (everything but the wall time).
fn key(r: &FitReport) -> String {
    format!("{:?} {:?}", r.fits, r.best)
}

fn scene(kind: u8, rng: &mut SeededRng) -> Solid {
    let center = random_center(rng, 0.25, 0.2);
    match kind % 3 {
        0 => Solid::Ball { center, radius: rng.uniform_range(0.01, 0.045) as f32 },
        1 => Solid::Can {
            center,
            axis: random_axis_away_from(rng, center, 1.0),
            radius: rng.uniform_range(0.01, 0.04) as f32,
            length: rng.uniform_range(0.03, 0.15) as f32,
        },
        _ => Solid::Block(block(center, random_rotation(rng), [0.03, 0.06, 0.09])),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: fit_common::proptest_cases(24), ..ProptestConfig::default() })]

    #[test]
    fn same_seed_same_fits_serial_or_parallel(seed in any::<u64>(), kind in 0u8..3) {
        let mut rng = SeededRng::new(seed);
        let solid = scene(kind, &mut rng);
        let cap = capture(&[solid], 0, &uncropped(0.0005), &mut rng);
        let p = FitParams::default();
        let a = fit_primitives(&cap.points, &cap.normals, &p, seed, false);
        let b = fit_primitives(&cap.points, &cap.normals, &p, seed, false);
        let c = fit_primitives(&cap.points, &cap.normals, &p, seed, true);
        prop_assert_eq!(key(&a), key(&b));
        prop_assert_eq!(key(&a), key(&c));
        // Fits are reported in ModelKind::ALL order, at most one per kind.
        let kinds: Vec<ModelKind> = a.fits.iter().map(|f| f.primitive.kind()).collect();
        let mut sorted = kinds.clone();
        sorted.sort();
        sorted.dedup();
        prop_assert_eq!(kinds, sorted);
        prop_assert!(a.best.is_none_or(|i| i < a.fits.len()));
    }

    #[test]
    fn arbitrary_small_or_broken_inputs_never_panic(
        raw in prop::collection::vec(prop::array::uniform3(prop::num::f32::ANY), 0..12),
        raw_normals in prop::collection::vec(prop::array::uniform3(prop::num::f32::ANY), 0..12),
        seed in any::<u64>(),
        parallel in any::<bool>(),
    ) {
        let points: Vec<Vec3> = raw.iter().map(|a| Vec3::from_array(*a)).collect();
        let normals: Vec<Vec3> = raw_normals.iter().map(|a| Vec3::from_array(*a)).collect();
        let r = fit_primitives(&points, &normals, &FitParams::default(), seed, parallel);
        let finite = points.iter().filter(|p| p.is_finite()).count();
        if finite < 3 {
            prop_assert!(r.fits.is_empty() && r.best.is_none());
        }
        for f in &r.fits {
            prop_assert!(f.score.is_finite() && (0.0..=1.0).contains(&f.score));
            prop_assert!(f.inlier_fraction.is_finite() && f.rms_m.is_finite());
        }
    }

    #[test]
    fn collinear_or_repeated_points_give_no_model(
        seed in any::<u64>(),
        n in 3usize..400,
        dir in prop::array::uniform3(-1.0f32..1.0),
        repeated in any::<bool>(),
    ) {
        let d = Vec3::from_array(dir).try_normalize().unwrap_or(Vec3::X);
        let origin = Vec3::new(0.0, 0.0, 0.25);
        let step = if repeated { 0.0 } else { 0.001 };
        let points: Vec<Vec3> = (0..n).map(|i| origin + d * (i as f32 * step)).collect();
        let normals = vec![d.any_orthonormal_vector(); n];
        let r = fit_primitives(&points, &normals, &FitParams::default(), seed, false);
        prop_assert!(r.best.is_none(), "{:?}", r);
    }
}

#[test]
fn nan_points_are_ignored_and_wrong_length_normals_mean_unknown() {
    let mut rng = SeededRng::new(5);
    let cap = capture(&[Solid::Ball { center: Vec3::new(0.0, 0.0, 0.25), radius: 0.03 }], 0, &uncropped(0.0005), &mut rng);
    let p = FitParams::default();
    let clean = fit_primitives(&cap.points, &cap.normals, &p, 9, false);
    // NaN and infinite points mixed in: the same points are fitted (the finite ones keep their order).
    let mut noisy_pts = Vec::new();
    let mut noisy_nrm = Vec::new();
    for (i, (pt, n)) in cap.points.iter().zip(&cap.normals).enumerate() {
        noisy_pts.push(*pt);
        noisy_nrm.push(*n);
        if i % 7 == 0 {
            noisy_pts.push(if i % 2 == 0 { Vec3::NAN } else { Vec3::new(f32::INFINITY, 0.0, 1.0) });
            noisy_nrm.push(Vec3::Z);
        }
    }
    let noisy = fit_primitives(&noisy_pts, &noisy_nrm, &p, 9, false);
    assert_eq!(key(&clean), key(&noisy));
    // Normals of the wrong length are ignored: the sphere falls back to 4-point samples.
    let no_normals = fit_primitives(&cap.points, &cap.normals[..10], &p, 9, false);
    assert_eq!(no_normals.best_fit().map(|f| f.primitive.kind()), Some(ModelKind::Sphere));
    assert!(no_normals.fit_of(ModelKind::Cylinder).is_none(), "the cylinder needs normals");
    // All normals NaN: same.
    let nan_normals = vec![Vec3::NAN; cap.points.len()];
    let r = fit_primitives(&cap.points, &nan_normals, &p, 9, true);
    assert_eq!(r.best_fit().map(|f| f.primitive.kind()), Some(ModelKind::Sphere));
}

#[test]
fn a_flat_patch_is_a_cuboid_not_a_large_sphere_or_cylinder() {
    // A 20 x 30 mm flat patch: a 60 mm sphere or cylinder also passes within 1 mm of much of it.
    let mut pts = Vec::new();
    for a in 0..10 {
        for b in 0..15 {
            pts.push(Vec3::new(a as f32 * 0.002, b as f32 * 0.002, 0.25));
        }
    }
    let normals = vec![-Vec3::Z; pts.len()];
    let r = fit_primitives(&pts, &normals, &FitParams::default(), 3, false);
    assert_eq!(r.best_fit().map(|f| f.primitive.kind()), Some(ModelKind::Cuboid), "{r:?}");
}
