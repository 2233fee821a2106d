//! `dorsal fit FILE [--frame N]`: the perception pipeline on one frame from a point-cloud file
//! (PCD, PLY) or from any recording (a Dorsal MCAP session, a RealSense `.bag` or `.db3`).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use dorsal_core::depth::DepthFrame;
use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::perception::pipeline::{PipelineParams, StageTimings, perceive};
use dorsal_core::perception::segmentation::SegmentationParams;
use dorsal_core::point_cloud::PointCloud;

use super::args::{parse_box_m, parse_vec2_m};
use super::report::{result_json, result_text};
use super::summary::median;

/// Options of `dorsal fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// A PCD or PLY file (metres, camera frame: x right, y down, z forward), or a recording:
    /// Dorsal MCAP session, RealSense `.bag` (ROS1) or `.db3` (ROS2).
    pub file: PathBuf,
    /// The depth frame of a recording, 0-based in file order.
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Crop box as two corners `x0,y0,z0,x1,y1,z1` in metres (default: the paper's box,
    /// 150 x 150 x 250 mm from 115 mm in front of the camera).
    #[arg(long, allow_hyphen_values = true)]
    pub crop: Option<String>,
    /// Aim point `x,y` on the camera X'Y' plane in metres (default: the camera axis, 0,0).
    #[arg(long, allow_hyphen_values = true)]
    pub aim: Option<String>,
    /// Wrist angle in degrees, pronation positive (90 = full pronation, camera frame = socket frame).
    #[arg(long, default_value_t = 90.0, allow_hyphen_values = true)]
    pub wrist_deg: f32,
    /// RANSAC seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run the pipeline this many times and report median stage timings.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Write the target segment's points to this PCD file.
    #[arg(long)]
    pub save_target: Option<PathBuf>,
    /// Parameters as JSON (a `PipelineParams` object; missing fields take their defaults).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

/// Loads pipeline parameters from a JSON file (or the defaults).
pub fn load_params(path: Option<&PathBuf>) -> Result<PipelineParams> {
    match path {
        None => Ok(PipelineParams::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading parameters {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| format!("{}: not a valid parameter file", p.display()))
        }
    }
}

/// Applies `--crop` and `--aim` to the parameters.
pub fn apply_crop_and_aim(params: &mut PipelineParams, crop: Option<&str>, aim: Option<&str>) -> Result<()> {
    if let Some(text) = crop {
        let (min_m, max_m) = parse_box_m("--crop", text).map_err(anyhow::Error::msg)?;
        params.segmentation = SegmentationParams {
            crop: dorsal_core::perception::crop::CropBoxParams { min_m, max_m },
            ..params.segmentation
        };
    }
    if let Some(text) = aim {
        params.target.aim_m = parse_vec2_m("--aim", text).map_err(anyhow::Error::msg)?;
    }
    Ok(())
}

/// The frame `dorsal fit` runs on.
enum FitInput {
    /// A recording's depth frame.
    Depth(DepthFrame),
    /// A point-cloud file's cloud.
    Cloud(PointCloud),
}

/// Runs the command.
pub fn run(args: &FitArgs) -> Result<()> {
    if args.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let mut params = load_params(args.params.as_ref())?;
    params.seed = args.seed;
    apply_crop_and_aim(&mut params, args.crop.as_deref(), args.aim.as_deref())?;
    // A recording's depth frame goes to the pipeline as it is (cropped without making the cloud).
    let input = if dorsal_app::session::source::is_recording(&args.file) {
        let source = dorsal_app::session::DepthSource::open(&args.file)?;
        FitInput::Depth(source.frame(args.frame)?)
    } else {
        FitInput::Cloud(dorsal_drivers::formats::read_cloud(&args.file)?.cloud)
    };
    let range = WristRange::default();
    let socket_from_camera = socket_from_camera(args.wrist_deg.to_radians(), &range, &CameraMount::default());

    let mut runs = Vec::with_capacity(args.repeat);
    for _ in 0..args.repeat {
        runs.push(match &input {
            FitInput::Depth(frame) => perceive(frame, &socket_from_camera, &params),
            FitInput::Cloud(cloud) => perceive(cloud, &socket_from_camera, &params),
        });
    }
    let pick = |f: fn(&StageTimings) -> f32| median(runs.iter().map(|r| f64::from(f(&r.timings))).collect());
    let timings = StageTimings {
        crop_ms: pick(|t| t.crop_ms) as f32,
        voxel_ms: pick(|t| t.voxel_ms) as f32,
        segment_ms: pick(|t| t.segment_ms) as f32,
        target_ms: pick(|t| t.target_ms) as f32,
        fit_ms: pick(|t| t.fit_ms) as f32,
        total_ms: pick(|t| t.total_ms) as f32,
    };
    let Some(result) = runs.pop() else { bail!("no run") };
    if let Some(path) = &args.save_target {
        let target = PointCloud::unorganized(result.target_points_m());
        dorsal_drivers::formats::write_pcd(path, &target, &[], dorsal_drivers::formats::PcdEncoding::Binary)?;
    }
    let name = if dorsal_app::session::source::is_recording(&args.file) {
        format!("{} frame {}", args.file.display(), args.frame)
    } else {
        args.file.display().to_string()
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&result_json(&name, &result, &timings))?);
    } else {
        out!("{}", result_text(&name, &result, &timings));
        if args.repeat > 1 {
            outln!("(timings are medians over {} runs)", args.repeat);
        }
        if let Some(path) = &args.save_target {
            outln!("target points written to {}", path.display());
        }
    }
    Ok(())
}
