//! `dorsal render`: one simulated D435 frame as an organized 424x240 PCD (metres, camera frame).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use dorsal_core::time::Timestamp;
use dorsal_drivers::formats::{PcdEncoding, write_pcd};
use dorsal_drivers::sim::{D435Sim, D435SimParams};

use super::sim_view::SimView;

/// Options of `dorsal render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Scene: phase1/01 .. phase1/10, phase2/A .. phase2/D (see `dorsal scene list`).
    #[arg(long)]
    pub scene: String,
    /// Target place in the scene (1-4; Table 1's A2 is `--scene phase2/A --target 2`).
    #[arg(long)]
    pub target: Option<u8>,
    /// Distance from the camera to the target's centre, metres.
    #[arg(long, default_value_t = 0.25)]
    pub distance_m: f32,
    /// Wrist angle in degrees, pronation positive (90 = full pronation).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub wrist_deg: f32,
    /// Noise seed.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Output PCD file.
    #[arg(long)]
    pub out: PathBuf,
    /// PCD encoding: ascii, binary or binary_compressed.
    #[arg(long, default_value = "binary_compressed")]
    pub encoding: String,
}

/// Runs the command.
pub fn run(args: &RenderArgs) -> Result<()> {
    let encoding = match args.encoding.as_str() {
        "ascii" => PcdEncoding::Ascii,
        "binary" => PcdEncoding::Binary,
        "binary_compressed" => PcdEncoding::BinaryCompressed,
        other => anyhow::bail!("--encoding: \"{other}\" is not one of ascii, binary, binary_compressed"),
    };
    if !(args.distance_m.is_finite() && args.distance_m > 0.0) {
        anyhow::bail!("--distance-m: {} must be a positive number of metres", args.distance_m);
    }
    let view = SimView::new(&args.scene, args.target)?;
    let pose = view.pose(args.distance_m, args.wrist_deg.to_radians());
    let (world_from_camera, _) = view.camera(&pose);
    let sim = D435Sim::new(D435SimParams::default(), args.seed)?;
    let frame = sim.render(&view.scene, &world_from_camera, Timestamp::ZERO, 0);
    let cloud = frame.to_point_cloud();
    write_pcd(&args.out, &cloud, &[], encoding)?;
    let t = view.target();
    eprintln!(
        "rendered {} ({:02} {}, approach {}) at {:.3} m, wrist {:.1} deg: {} of {} pixels with depth -> {}",
        view.scene.name(),
        t.ground_truth.object_id,
        t.ground_truth.tag,
        t.approach,
        args.distance_m,
        args.wrist_deg,
        cloud.finite_count(),
        cloud.len(),
        args.out.display()
    );
    Ok(())
}
