//! Primitive fitting of the target segment (paper 2.3, step 3): RANSAC sphere, cylinder and
//! cuboid, "simultaneously (i.e., parallel processing with multiple threading)", and the choice
//! of the best one ([`model_select`](super::model_select)).
//!
//! Input: the target's points (voxel centroids, metres, camera frame) and their unit normals
//! (NaN when unknown). Non-finite points are dropped; normals that are not finite or not
//! normalisable count as unknown; a normals slice of the wrong length counts as all unknown.
//!
//! Determinism: kind `k` (its index in [`ModelKind::ALL`]) draws from
//! `SeededRng::new(seed).fork(k)`, so the three fits are independent of each other and of the
//! thread that runs them: `parallel = true` (`rayon::join`) and `false` give identical fits.

use std::time::Instant;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::fit_cuboid::{CuboidParams, fit_cuboid};
use super::fit_cylinder::{CylinderParams, finite_cylinder, fit_cylinder};
use super::fit_sphere::{SphereParams, fit_sphere};
use super::model_select::{ModelFit, SelectParams, choose_best, evaluate};
use super::ransac::{PointSet, RansacParams};
use crate::rng::SeededRng;
use crate::shapes::{ModelKind, Primitive};

/// All fitting settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FitParams {
    /// Shared RANSAC settings (also the inlier distance of the model choice).
    pub ransac: RansacParams,
    /// Sphere model.
    pub sphere: SphereParams,
    /// Cylinder model.
    pub cylinder: CylinderParams,
    /// Cuboid model.
    pub cuboid: CuboidParams,
    /// Model choice.
    pub select: SelectParams,
}

/// The fits of one target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// At most one fit per kind, in [`ModelKind::ALL`] order; a kind whose fit failed is absent.
    pub fits: Vec<ModelFit>,
    /// Index into `fits` of the chosen model; `None` when no model is plausible.
    pub best: Option<usize>,
    /// Wall time of the fitting, milliseconds (not part of the deterministic result).
    pub fit_ms: f32,
}

impl FitReport {
    /// The chosen fit.
    pub fn best_fit(&self) -> Option<&ModelFit> {
        self.best.and_then(|i| self.fits.get(i))
    }

    /// The fit of `kind`, if any.
    pub fn fit_of(&self, kind: ModelKind) -> Option<&ModelFit> {
        self.fits.iter().find(|f| f.primitive.kind() == kind)
    }
}

/// Finite points with their normals (NaN when unknown).
#[derive(Debug)]
struct Prepared {
    points: Vec<Vec3>,
    normals: Vec<Vec3>,
}

impl Prepared {
    fn new(points_m: &[Vec3], normals: &[Vec3]) -> Self {
        let normals_usable = normals.len() == points_m.len();
        let mut points = Vec::with_capacity(points_m.len());
        let mut out_normals = Vec::with_capacity(points_m.len());
        for (i, p) in points_m.iter().enumerate() {
            if !p.is_finite() {
                continue;
            }
            points.push(*p);
            let n = if normals_usable { normals[i].try_normalize() } else { None };
            out_normals.push(n.unwrap_or(Vec3::NAN));
        }
        Self { points, normals: out_normals }
    }
}

/// The RNG of kind `kind` for `seed` (module docs).
pub fn rng_for(seed: u64, kind: ModelKind) -> SeededRng {
    let index = ModelKind::ALL.iter().position(|k| *k == kind).unwrap_or(0);
    SeededRng::new(seed).fork(index as u64)
}

fn fit_kind(kind: ModelKind, data: &PointSet<'_>, params: &FitParams, seed: u64) -> Option<ModelFit> {
    let mut rng = rng_for(seed, kind);
    let threshold = params.ransac.distance_threshold_m;
    let mut cuboid_faces = 0;
    let primitive = match kind {
        ModelKind::Sphere => Primitive::Sphere(fit_sphere(data, &params.sphere, &params.ransac, &mut rng)?.model),
        ModelKind::Cylinder => {
            let outcome = fit_cylinder(data, &params.cylinder, &params.ransac, &mut rng)?;
            Primitive::Cylinder(finite_cylinder(
                &outcome.model,
                &outcome.inlier_indices,
                data,
                threshold,
                &params.cylinder,
            )?)
        }
        ModelKind::Cuboid => {
            let fit = fit_cuboid(data, &params.cuboid, &params.ransac, &mut rng)?;
            cuboid_faces = fit.faces.len() as u32;
            Primitive::Cuboid(fit.cuboid)
        }
    };
    Some(ModelFit { cuboid_faces, ..evaluate(primitive, data, threshold, &params.select) })
}

/// Fits the three primitives to the target and chooses the best (module docs). Degenerate
/// input (too few points, all NaN, collinear points) gives no fits and no best model.
pub fn fit_primitives(points_m: &[Vec3], normals: &[Vec3], params: &FitParams, seed: u64, parallel: bool) -> FitReport {
    let start = Instant::now();
    let prepared = Prepared::new(points_m, normals);
    let results: [Option<ModelFit>; 3] = match PointSet::new(&prepared.points, &prepared.normals) {
        None => [None, None, None],
        Some(data) => {
            let run = |kind: ModelKind| fit_kind(kind, &data, params, seed);
            let [k0, k1, k2] = ModelKind::ALL;
            if parallel {
                let (a, (b, c)) = rayon::join(|| run(k0), || rayon::join(|| run(k1), || run(k2)));
                [a, b, c]
            } else {
                [run(k0), run(k1), run(k2)]
            }
        }
    };
    let fits: Vec<ModelFit> = results.into_iter().flatten().collect();
    let best = choose_best(&fits, &params.select);
    FitReport { fits, best, fit_ms: start.elapsed().as_secs_f32() * 1000.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every estimator's block residuals against its point residual: equal bit for bit, for
    /// points near and far from random models, so that scoring a block at a time changes no
    /// score.
    #[test]
    fn block_residuals_are_the_point_residuals_bit_for_bit() {
        use super::super::fit_cylinder::{CylinderEstimator, CylinderModel};
        use super::super::fit_plane::PlaneEstimator;
        use super::super::fit_sphere::{SphereEstimator, SphereSample};
        use super::super::ransac::{Block, Estimator};
        use crate::geometry::UnitVec3;
        use crate::shapes::{Plane, Sphere};

        fn check<E: Estimator>(e: &E, model: &E::Model, rng: &mut SeededRng) {
            let mut coordinate = || {
                let scale = [1e-4, 0.01, 0.3, 5.0][rng.below(4)];
                rng.uniform_range(-scale, scale) as f32
            };
            let block = Block {
                x: std::array::from_fn(|_| coordinate()),
                y: std::array::from_fn(|_| coordinate()),
                z: std::array::from_fn(|_| coordinate()),
            };
            let lanes = e.block_residuals_m(model, &block);
            for (k, lane) in lanes.iter().enumerate() {
                let one = e.residual_m(model, Vec3::new(block.x[k], block.y[k], block.z[k]));
                assert_eq!(lane.to_bits(), one.to_bits(), "lane {k}: {lane} against {one}");
            }
        }
        let mut rng = SeededRng::new(31);
        let unit = |rng: &mut SeededRng| loop {
            let v = Vec3::new(rng.uniform_range(-1.0, 1.0) as f32, rng.uniform_range(-1.0, 1.0) as f32, 0.3);
            if let Some(u) = UnitVec3::new(v) {
                return u;
            }
        };
        let sphere_estimator = SphereEstimator::new(SphereParams::default(), SphereSample::FourPoints);
        let cylinder_estimator = CylinderEstimator::new(CylinderParams::default());
        for _ in 0..500 {
            let at = Vec3::new(rng.uniform_range(-0.1, 0.1) as f32, rng.uniform_range(-0.1, 0.1) as f32, 0.25);
            let radius_m = rng.uniform_range(0.005, 0.06) as f32;
            check(&PlaneEstimator::free(), &Plane::through(at, unit(&mut rng)), &mut rng);
            check(&sphere_estimator, &Sphere { center_m: at, radius_m }, &mut rng);
            let cylinder = CylinderModel { axis_point_m: at, axis: unit(&mut rng), radius_m };
            check(&cylinder_estimator, &cylinder, &mut rng);
        }
    }

    #[test]
    fn degenerate_inputs_give_empty_reports() {
        let p = FitParams::default();
        let empty = fit_primitives(&[], &[], &p, 1, false);
        assert!(empty.fits.is_empty() && empty.best.is_none());
        let nan = vec![Vec3::NAN; 100];
        let r = fit_primitives(&nan, &nan, &p, 1, true);
        assert!(r.fits.is_empty() && r.best.is_none());
        let three = [Vec3::new(0.0, 0.0, 0.2), Vec3::new(0.01, 0.0, 0.2), Vec3::new(0.0, 0.01, 0.2)];
        let r = fit_primitives(&three, &[], &p, 1, false);
        assert!(r.fits.iter().all(|f| f.primitive.kind() != ModelKind::Sphere));
        assert!(r.best.is_none(), "{r:?}");
        let line: Vec<Vec3> = (0..300).map(|i| Vec3::new(i as f32 * 0.001, 0.0, 0.25)).collect();
        let r = fit_primitives(&line, &vec![Vec3::Y; line.len()], &p, 1, false);
        assert!(r.fits.is_empty() && r.best.is_none(), "{r:?}");
        let inf = vec![Vec3::INFINITY; 10];
        assert!(fit_primitives(&inf, &[], &p, 1, false).fits.is_empty());
    }

    #[test]
    fn defaults_follow_the_paper_and_robin() {
        let p = FitParams::default();
        assert!((p.sphere.max_radius_m - p.cylinder.max_radius_m).abs() < 1e-9);
        assert!((p.ransac.distance_threshold_m - 0.001).abs() < 1e-9);
        assert_eq!(p.ransac.max_iterations, 1000);
        assert!(p.cuboid.coverage_stop_fraction >= 0.7);
        assert!((p.cuboid.thin_depth_m - 0.005).abs() < 1e-9);
    }
}
