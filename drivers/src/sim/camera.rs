//! The simulated Intel RealSense D435 depth stream at 424 x 240 (paper 2.1): ray casting of a
//! [`Scene`] into a [`DepthFrame`] with the camera's artefacts ([`super::noise`] describes them
//! and their sources).
//!
//! `render` is single-threaded (the app runs it beside perception on a 2-core machine);
//! `render_parallel` spreads rows over rayon and gives the identical frame. A frame depends
//! only on the scene, the pose, the parameters, the seed and the frame index.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use dorsal_core::camera::Intrinsics;
use dorsal_core::depth::DepthFrame;
use dorsal_core::geometry::Isometry3;
use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;

use super::noise::{Derived, artefact_row};
use super::raycast::{FramePlan, RayCastImage, cast_rows, cast_rows_parallel};
use super::scene::Scene;

/// What the camera reports for surfaces nearer than its minimum depth.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MinDepthBehaviour {
    /// No minimum: true depth at any range (artefact off).
    Off,
    /// No depth (0), the usual D435 behaviour.
    NoDepth,
    /// A wrong depth from a false stereo match (librealsense #8400, #14447); see
    /// [`super::noise`] for the model.
    Ghost,
}

/// Parameters of the simulated D435. Every artefact can be switched off (a probability of 0,
/// `false`, or [`MinDepthBehaviour::Off`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct D435SimParams {
    /// Depth-stream intrinsics. Default [`Intrinsics::D435_424X240`] (facts.md: one D435i at
    /// 424 x 240, librealsense #3474).
    pub intrinsics: Intrinsics,
    /// Stereo baseline, metres. Default 0.05003 (facts.md).
    pub baseline_m: f32,
    /// Metres per Z16 count. Default 0.001 (facts.md: the D435's default depth unit).
    pub depth_unit_m: f32,
    /// No depth beyond this range, metres. Default 10 m (Intel's D435 product brief: maximum
    /// range about 10 m).
    pub max_depth_m: f32,
    /// Sub-pixel disparity noise on or off. Default on.
    pub noise_enabled: bool,
    /// RMS sub-pixel disparity error `s`, pixels. Default 0.08 (facts.md, Intel's tuning guide).
    pub subpixel_rms_px: f32,
    /// Behaviour below the minimum depth. Default [`MinDepthBehaviour::NoDepth`].
    pub min_depth: MinDepthBehaviour,
    /// Disparity search range, pixels; sets the minimum depth `f B / max_disparity_px`.
    /// Default 126 (facts.md, realsense-ros #2367: about 84 mm at 424 x 240).
    pub max_disparity_px: f32,
    /// The no-depth band on the left image edge (`u < f B / Z`). Default on (facts.md).
    pub left_band_enabled: bool,
    /// No depth where the right imager's view is blocked by a nearer surface (the zero shadow
    /// left of foreground edges). Default on: it is the stereo geometry of the camera.
    pub occlusion_shadow_enabled: bool,
    /// A depth jump larger than this between 4-neighbours is a depth edge, metres. Default
    /// 0.02: above the step between neighbouring pixels of any surface seen more than ~6 deg
    /// off grazing in the working range (pixel footprint 0.95 mm at 0.2 m, 1.9 mm at 0.4 m;
    /// 1.9 mm / tan 6 deg = 18 mm). Own reasoning.
    pub edge_jump_m: f32,
    /// Probability that a depth-edge pixel is a flying pixel. Default 0.25: own choice giving a
    /// visible but sparse fringe, as in D435 captures at 0.2-0.4 m (facts.md names the artefact,
    /// not its rate).
    pub flying_pixel_probability: f32,
    /// Probability that a depth-edge pixel (not flying) has no depth. Default 0.25 (own choice,
    /// as above).
    pub zero_halo_probability: f32,
    /// Probability that any pixel has no depth. Default 0.002: own choice for the D435's sparse
    /// isolated holes on matte indoor objects.
    pub dropout_probability: f32,
    /// Probability that a pixel seeing through clear plastic has no depth. Default 0.3: own
    /// choice (facts.md: transparent parts read through or give no depth).
    pub transparent_no_depth_probability: f32,
}

impl Default for D435SimParams {
    fn default() -> Self {
        Self {
            intrinsics: Intrinsics::D435_424X240,
            baseline_m: 0.05003,
            depth_unit_m: DepthFrame::D435_DEPTH_UNIT_M,
            max_depth_m: 10.0,
            noise_enabled: true,
            subpixel_rms_px: 0.08,
            min_depth: MinDepthBehaviour::NoDepth,
            max_disparity_px: 126.0,
            left_band_enabled: true,
            occlusion_shadow_enabled: true,
            edge_jump_m: 0.02,
            flying_pixel_probability: 0.25,
            zero_halo_probability: 0.25,
            dropout_probability: 0.002,
            transparent_no_depth_probability: 0.3,
        }
    }
}

impl D435SimParams {
    /// Every artefact off (ideal depth, quantised to the depth unit).
    pub fn ideal() -> Self {
        Self {
            noise_enabled: false,
            min_depth: MinDepthBehaviour::Off,
            left_band_enabled: false,
            occlusion_shadow_enabled: false,
            flying_pixel_probability: 0.0,
            zero_halo_probability: 0.0,
            dropout_probability: 0.0,
            transparent_no_depth_probability: 0.0,
            ..Self::default()
        }
    }

    /// The minimum depth `f B / max_disparity_px`, metres.
    pub fn min_depth_m(&self) -> f32 {
        self.intrinsics.fx_px * self.baseline_m / self.max_disparity_px
    }

    /// Intel's depth RMS model at depth `z_m`: `Z^2 s / (f B)`, metres.
    pub fn depth_rms_m(&self, z_m: f32) -> f32 {
        z_m * z_m * self.subpixel_rms_px / (self.intrinsics.fx_px * self.baseline_m)
    }

    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), SimParamsError> {
        self.intrinsics.validate().map_err(SimParamsError)?;
        let positive = [
            ("baseline_m", self.baseline_m),
            ("depth_unit_m", self.depth_unit_m),
            ("max_depth_m", self.max_depth_m),
            ("max_disparity_px", self.max_disparity_px),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimParamsError(format!("D435SimParams.{name} = {v} must be a positive number")));
            }
        }
        let non_negative = [("subpixel_rms_px", self.subpixel_rms_px), ("edge_jump_m", self.edge_jump_m)];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimParamsError(format!("D435SimParams.{name} = {v} must be a number >= 0")));
            }
        }
        let probabilities = [
            ("flying_pixel_probability", self.flying_pixel_probability),
            ("zero_halo_probability", self.zero_halo_probability),
            ("dropout_probability", self.dropout_probability),
            ("transparent_no_depth_probability", self.transparent_no_depth_probability),
        ];
        for (name, v) in probabilities {
            if !(0.0..=1.0).contains(&v) {
                return Err(SimParamsError(format!("D435SimParams.{name} = {v} must be in [0, 1]")));
            }
        }
        Ok(())
    }
}

/// Invalid simulator parameters; the message names the field.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SimParamsError(pub String);

/// The simulated camera: parameters and the seed of its noise.
#[derive(Clone, Debug, PartialEq)]
pub struct D435Sim {
    params: D435SimParams,
    seed: u64,
}

impl D435Sim {
    /// A camera with checked parameters; frame `k` uses `SeededRng::new(seed).fork(k)`.
    pub fn new(params: D435SimParams, seed: u64) -> Result<Self, SimParamsError> {
        params.validate()?;
        Ok(Self { params, seed })
    }

    /// The parameters.
    pub fn params(&self) -> &D435SimParams {
        &self.params
    }

    /// The noise seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The ideal image (depth, labels, clear surfaces) of `scene` from `world_from_camera`,
    /// single-threaded. A non-finite pose sees nothing.
    pub fn ray_cast(&self, scene: &Scene, world_from_camera: &Isometry3) -> RayCastImage {
        let k = &self.params.intrinsics;
        cast_rows(k, &FramePlan::new(k, scene, world_from_camera))
    }

    /// [`Self::ray_cast`] with rows spread over rayon; the same image.
    pub fn ray_cast_parallel(&self, scene: &Scene, world_from_camera: &Isometry3) -> RayCastImage {
        let k = &self.params.intrinsics;
        cast_rows_parallel(k, &FramePlan::new(k, scene, world_from_camera))
    }

    fn frame_rng(&self, frame_index: u64) -> SeededRng {
        SeededRng::new(self.seed).fork(frame_index)
    }

    fn frame(&self, z16: Vec<u16>, timestamp: Timestamp, frame_index: u64) -> DepthFrame {
        DepthFrame {
            intrinsics: self.params.intrinsics,
            z16,
            depth_unit_m: self.params.depth_unit_m,
            timestamp,
            frame_index,
        }
    }

    /// The camera's depth frame for an ideal image (artefacts added), single-threaded.
    pub fn apply_artefacts(&self, ideal: &RayCastImage, timestamp: Timestamp, frame_index: u64) -> DepthFrame {
        let w = ideal.width_px as usize;
        let mut z16 = vec![0u16; ideal.z_m.len()];
        let derived = Derived::new(&self.params);
        let rng = self.frame_rng(frame_index);
        if w > 0 {
            for (v, out) in z16.chunks_mut(w).enumerate() {
                artefact_row(&self.params, derived, ideal, v, &mut rng.fork(v as u64), out);
            }
        }
        self.frame(z16, timestamp, frame_index)
    }

    /// [`Self::apply_artefacts`] with rows spread over rayon; the same frame.
    pub fn apply_artefacts_parallel(&self, ideal: &RayCastImage, timestamp: Timestamp, frame_index: u64) -> DepthFrame {
        let w = ideal.width_px as usize;
        let mut z16 = vec![0u16; ideal.z_m.len()];
        let derived = Derived::new(&self.params);
        let rng = self.frame_rng(frame_index);
        if w > 0 {
            z16.par_chunks_mut(w).enumerate().for_each(|(v, out)| {
                artefact_row(&self.params, derived, ideal, v, &mut rng.fork(v as u64), out);
            });
        }
        self.frame(z16, timestamp, frame_index)
    }

    /// Renders one depth frame of `scene` seen from `world_from_camera`, on the calling thread.
    pub fn render(
        &self,
        scene: &Scene,
        world_from_camera: &Isometry3,
        timestamp: Timestamp,
        frame_index: u64,
    ) -> DepthFrame {
        self.apply_artefacts(&self.ray_cast(scene, world_from_camera), timestamp, frame_index)
    }

    /// [`Self::render`] plus the ideal image with per-pixel part labels (for evaluation:
    /// which pixels belong to the target).
    pub fn render_with_labels(
        &self,
        scene: &Scene,
        world_from_camera: &Isometry3,
        timestamp: Timestamp,
        frame_index: u64,
    ) -> (DepthFrame, RayCastImage) {
        let ideal = self.ray_cast(scene, world_from_camera);
        (self.apply_artefacts(&ideal, timestamp, frame_index), ideal)
    }

    /// [`Self::render`] with rows spread over rayon; the identical frame.
    pub fn render_parallel(
        &self,
        scene: &Scene,
        world_from_camera: &Isometry3,
        timestamp: Timestamp,
        frame_index: u64,
    ) -> DepthFrame {
        self.apply_artefacts_parallel(&self.ray_cast_parallel(scene, world_from_camera), timestamp, frame_index)
    }
}
