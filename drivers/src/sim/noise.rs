//! The D435's depth artefacts, applied to an ideal [`RayCastImage`] row by row.
//!
//! Per pixel, in this order (each switchable in [`D435SimParams`]):
//! 1. Clear plastic in front of the surface: the stereo matcher sees through it, so the depth
//!    is that of the surface behind; with `transparent_no_depth_probability` there is no depth
//!    (facts.md: "transparent parts read through to the background or give no depth").
//! 2. Minimum depth: the matcher searches `max_disparity_px` = 126 px at 424 x 240, so nothing
//!    nearer than `f B / 126` (84 mm) is resolved (facts.md, realsense-ros #2367). Either no
//!    depth, or ([`MinDepthBehaviour::Ghost`]) a wrong "ghost" depth (librealsense #8400,
//!    #14447): we model the false match as the true disparity wrapped into the search window,
//!    `d mod 126`, which gives a depth farther than the truth.
//! 3. The left no-depth band and occlusion shadows. The depth image is the left imager's view;
//!    a point at column `u` with disparity `d = f B / Z` is seen by the right imager (50 mm to
//!    the right) at column `u - d`. When `u - d < 0` the right imager does not see it: the band
//!    on the left edge, `f B / Z` wide (53 px at 200 mm, facts.md). When a nearer surface
//!    further right lands at or left of `u - d` in the right image, the point is hidden from
//!    the right imager: the zero-depth shadow left of every foreground edge.
//! 4. Depth edges (a 4-neighbour more than `edge_jump_m` nearer or farther): a flying pixel
//!    with `flying_pixel_probability` (depth uniformly between this pixel's and the
//!    neighbour's), else a zero halo with `zero_halo_probability` (facts.md: "flying pixels and
//!    zero halos at depth edges").
//! 5. Depth noise from sub-pixel disparity error: `d' = f B / Z + N(0, s^2)`, `Z' = f B / d'`,
//!    `s = subpixel_rms_px` = 0.08. To first order the depth RMS is `Z^2 s / (f B)`, Intel's
//!    model (facts.md, Intel tuning guide: RMS_mm = Z_mm^2 * s / (f_px * B_mm)): 0.30 mm at
//!    200 mm for f = 211.4 px, B = 50.03 mm.
//! 6. Random dropouts with `dropout_probability`.
//! 7. Quantisation to Z16 counts of `depth_unit_m` (always: the frame stores integers; a fine
//!    unit such as 0.1 mm makes it negligible), and no depth beyond `max_depth_m`.
//!
//! Random numbers come from a [`SeededRng`] forked per row from the frame's generator, so a
//! frame is the same whether rows are processed serially or in parallel.

use dorsal_core::rng::SeededRng;

use super::camera::{D435SimParams, MinDepthBehaviour};
use super::raycast::RayCastImage;

/// Standard normal deviates by the Box-Muller transform, using both numbers of each pair and
/// `f32` maths (the per-pixel noise is the simulator's hottest path; `SeededRng::gaussian`
/// draws a full `f64` pair per number). One 64-bit draw gives the two 24-bit uniforms; the
/// largest deviate is `sqrt(-2 ln 2^-24)` = 5.8 sigma.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct NormalPairs {
    spare: Option<f32>,
}

/// 2^-24: the spacing of the 24-bit uniforms.
const UNIFORM24_STEP: f32 = 1.0 / 16_777_216.0;

impl NormalPairs {
    /// The next N(0, 1) deviate.
    pub(crate) fn next(&mut self, rng: &mut SeededRng) -> f32 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let bits = rng.next_u64();
        // u1 in (0, 1] so that the logarithm is finite; u2 in [0, 1).
        let u1 = (((bits >> 40) as u32 + 1) as f32) * UNIFORM24_STEP;
        let u2 = (((bits >> 8) & 0x00FF_FFFF) as u32 as f32) * UNIFORM24_STEP;
        let r = (-2.0 * u1.ln()).sqrt();
        let (sin, cos) = (std::f32::consts::TAU * u2).sin_cos();
        self.spare = Some(r * sin);
        r * cos
    }
}

/// Per-frame constants derived from the parameters.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Derived {
    /// `f * B`, pixel-metres: disparity (px) = `fb / Z` (m).
    pub fb: f32,
}

impl Derived {
    pub(crate) fn new(p: &D435SimParams) -> Self {
        Self { fb: p.intrinsics.fx_px * p.baseline_m }
    }
}

/// Row `v` of the depth frame (Z16 counts) from the ideal image.
pub(crate) fn artefact_row(
    p: &D435SimParams,
    derived: Derived,
    ideal: &RayCastImage,
    v: usize,
    rng: &mut SeededRng,
    out: &mut [u16],
) {
    let w = ideal.width_px as usize;
    let h = ideal.height_px as usize;
    let row = v * w;
    let z_row = &ideal.z_m[row..row + w];
    // Occlusion in the right imager: scan right to left keeping the smallest right-image column
    // u' - d(u') seen so far.
    let mut normals = NormalPairs::default();
    let mut occluded = vec![false; w];
    if p.occlusion_shadow_enabled {
        let mut min_right = f32::INFINITY;
        for u in (0..w).rev() {
            let z = z_row[u];
            let d = if z.is_finite() && z > 0.0 { derived.fb / z } else { 0.0 };
            let x_right = u as f32 - d;
            occluded[u] = min_right < x_right;
            min_right = min_right.min(x_right);
        }
    }
    for u in 0..w {
        out[u] = 0;
        let i = row + u;
        let mut z = z_row[u];
        if !(z.is_finite() && z > 0.0) {
            continue;
        }
        if ideal.clear_z_m[i].is_finite()
            && p.transparent_no_depth_probability > 0.0
            && rng.chance(f64::from(p.transparent_no_depth_probability))
        {
            continue;
        }
        let mut d = derived.fb / z;
        if d > p.max_disparity_px {
            match p.min_depth {
                MinDepthBehaviour::Off => {}
                MinDepthBehaviour::NoDepth => continue,
                MinDepthBehaviour::Ghost => {
                    d %= p.max_disparity_px;
                    if d <= 0.0 {
                        continue;
                    }
                    z = derived.fb / d;
                }
            }
        }
        if p.left_band_enabled && (u as f32) < d {
            continue;
        }
        if occluded[u] {
            continue;
        }
        if p.flying_pixel_probability > 0.0 || p.zero_halo_probability > 0.0 {
            // The 4-neighbour with the largest depth jump.
            let mut jump_to = z_row[u];
            let mut jump = 0.0f32;
            let mut consider = |zn: f32| {
                let dz = (zn - z_row[u]).abs();
                if dz > jump {
                    jump = dz;
                    jump_to = zn;
                }
            };
            if u > 0 {
                consider(z_row[u - 1]);
            }
            if u + 1 < w {
                consider(z_row[u + 1]);
            }
            if v > 0 {
                consider(ideal.z_m[i - w]);
            }
            if v + 1 < h {
                consider(ideal.z_m[i + w]);
            }
            if jump > p.edge_jump_m {
                if jump_to.is_finite() && rng.chance(f64::from(p.flying_pixel_probability)) {
                    z += (jump_to - z) * rng.uniform() as f32;
                    d = derived.fb / z;
                } else if rng.chance(f64::from(p.zero_halo_probability)) {
                    continue;
                }
            }
        }
        if p.noise_enabled {
            let noisy = d + p.subpixel_rms_px * normals.next(rng);
            if noisy <= 0.0 {
                continue;
            }
            z = derived.fb / noisy;
        }
        if p.dropout_probability > 0.0 && rng.chance(f64::from(p.dropout_probability)) {
            continue;
        }
        if z > p.max_depth_m {
            continue;
        }
        let counts = (z / p.depth_unit_m).round();
        if counts >= 1.0 && counts <= f32::from(u16::MAX) {
            out[u] = counts as u16;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_pairs_have_unit_variance_and_symmetric_tails() {
        let mut rng = SeededRng::new(5);
        let mut normals = NormalPairs::default();
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| f64::from(normals.next(&mut rng))).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.02, "mean {mean}, variance {var}");
        // About 4.55 % beyond 2 sigma, split evenly.
        let hi = xs.iter().filter(|&&x| x > 2.0).count() as f64 / n as f64;
        let lo = xs.iter().filter(|&&x| x < -2.0).count() as f64 / n as f64;
        assert!((hi - 0.02275).abs() < 0.002 && (lo - 0.02275).abs() < 0.002, "tails {lo} {hi}");
        assert!(xs.iter().all(|x| x.abs() < 5.8));
    }
}
