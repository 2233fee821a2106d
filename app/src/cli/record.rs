//! `dorsal record --source sim --scene phase1/03 --seconds 10 --out S.mcap [--place N] [--seed S]`:
//! records a session headless to MCAP (`docs/recording-format.md`). `--source sim` runs the
//! real-time runtime with the scripted user approaching and grasping; `--source bag:FILE` /
//! `db3:FILE` / `mcap:FILE` runs the depth frames of a recording through the perception stage.
//! Prints a progress line and a summary: messages per channel, dropped messages, MB per minute.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;

use dorsal_app::runtime::perception_thread::PerceptionParams;
use dorsal_app::runtime::trial::TrialParams;
use dorsal_app::session::record::{RecordSummary, SimRecordOptions, SimUser, record_depth_file, record_sim};
use dorsal_drivers::recording::{SessionInfo, WriterParams};
use dorsal_drivers::sim::SceneId;

/// Options of `dorsal record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// `sim` (the simulator and the scripted user, real time), or `bag:FILE`, `db3:FILE`,
    /// `mcap:FILE` (a recording's depth frames through the perception stage), or `realsense`
    /// (the live camera; needs the `realsense` feature).
    #[arg(long, default_value = "sim")]
    pub source: String,
    /// The scene (with `--source sim`): phase1/01 .. phase1/10 or phase2/A .. phase2/D.
    #[arg(long, default_value = "phase1/03")]
    pub scene: String,
    /// The target's place in the scene.
    #[arg(long, default_value_t = 1)]
    pub place: u8,
    /// Seed of every noise source.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// With `--source sim`: hold the hand still at grasping distance, camera on the target,
    /// instead of the scripted user (a long recording at full load).
    #[arg(long)]
    pub hold: bool,
    /// Seconds to record (`--source sim`), real time.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Largest number of frames to take from a file source (default: all).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Wrist angle perception is told for a file source, degrees (90 = camera frame = socket frame).
    #[arg(long, default_value_t = 90.0, allow_hyphen_values = true)]
    pub wrist_deg: f32,
    /// Trial parameters as JSON (`TrialParams`; missing fields take their defaults).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Rate of the Foxglove depth images (`/camera/depth/image`), Hz; 0 writes none (the raw
    /// depth stream always has every frame).
    #[arg(long, default_value_t = 10.0)]
    pub foxglove_image_hz: f64,
    /// Leave out the Foxglove point clouds (`/perception/cloud`), the largest channel after
    /// the depth stream (replay does not need them).
    #[arg(long)]
    pub no_clouds: bool,
    /// The output file.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

fn writer_params(image_hz: f64, clouds: bool) -> Result<WriterParams> {
    if !(image_hz.is_finite() && image_hz >= 0.0) {
        bail!("--foxglove-image-hz must be 0 or a positive rate, got {image_hz}");
    }
    let interval = (image_hz > 0.0).then(|| (1e9 / image_hz).round() as u64);
    Ok(WriterParams { foxglove_image_interval_ns: interval, foxglove_clouds: clouds, ..WriterParams::default() })
}

fn load_params(path: Option<&PathBuf>) -> Result<TrialParams> {
    match path {
        None => Ok(TrialParams::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading parameters {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| format!("{}: not a valid TrialParams file", p.display()))
        }
    }
}

/// Runs the command.
pub fn run(args: &RecordArgs) -> Result<()> {
    let params = load_params(args.params.as_ref())?;
    let summary = match args.source.as_str() {
        "sim" => record_sim_source(args, params)?,
        "realsense" => record_live(args, &params.perception)?,
        other => match other.split_once(':') {
            Some(("bag" | "db3" | "mcap", file)) => {
                let s = record_depth_file(
                    file.as_ref(),
                    &args.out,
                    &params.perception,
                    args.wrist_deg.to_radians(),
                    args.frames,
                    frame_progress,
                )?;
                eprintln!();
                s
            }
            _ => bail!("--source {other}: expected sim, realsense, bag:FILE, db3:FILE or mcap:FILE"),
        },
    };
    print_summary(&summary, args.json)?;
    if summary.lost() > 0 {
        bail!("{} messages were lost (see the summary)", summary.lost());
    }
    Ok(())
}

fn frame_progress(i: usize, n: usize) {
    eprint!("\rframe {i} / {n}   ");
    let _ = std::io::stderr().flush();
}

fn record_sim_source(args: &RecordArgs, params: TrialParams) -> Result<RecordSummary> {
    let scene: SceneId = args.scene.parse().map_err(|e| anyhow::anyhow!("--scene {}: {e}", args.scene))?;
    let info = SessionInfo {
        session: args.out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        description: format!("dorsal record --source sim --scene {scene} --place {}", args.place),
        ..SessionInfo::default()
    };
    let opts = SimRecordOptions {
        scene,
        place: args.place,
        seed: args.seed,
        seconds: args.seconds,
        out: args.out.clone(),
        params,
        user: if args.hold { SimUser::HoldAtTarget } else { SimUser::Scripted },
        writer: writer_params(args.foxglove_image_hz, !args.no_clouds)?,
        info,
    };
    let s = record_sim(&opts, |p| {
        eprint!(
            "\rrecording {:5.1} / {:.1} s: {} messages, {:.1} MB, queue {}/{}, dropped {}   ",
            p.elapsed_secs,
            p.total_secs,
            p.stats.written,
            p.stats.bytes as f64 / 1e6,
            p.stats.queue_depth,
            p.stats.queue_capacity,
            p.stats.dropped_full
        );
        let _ = std::io::stderr().flush();
    })?;
    eprintln!();
    Ok(s)
}

#[cfg(feature = "realsense")]
fn record_live(args: &RecordArgs, params: &PerceptionParams) -> Result<RecordSummary> {
    let s = dorsal_app::session::record::record_live_realsense(
        &args.out,
        params,
        args.seconds,
        args.wrist_deg.to_radians(),
        frame_progress,
    )?;
    eprintln!();
    Ok(s)
}

#[cfg(not(feature = "realsense"))]
fn record_live(_args: &RecordArgs, _params: &PerceptionParams) -> Result<RecordSummary> {
    bail!(
        "--source realsense needs the live camera: build with `--features realsense` and Intel's \
         librealsense2 installed (see the README)"
    )
}

fn print_summary(s: &RecordSummary, json: bool) -> Result<()> {
    if json {
        let v = serde_json::json!({
            "path": s.path.display().to_string(),
            "seconds": s.seconds,
            "messages": s.counts,
            "dropped_full": s.stats.dropped_full,
            "dropped_closed": s.stats.dropped_closed,
            "encode_errors": s.stats.encode_errors,
            "write_errors": s.stats.write_errors,
            "max_queue_depth": s.stats.max_queue_depth,
            "queue_capacity": s.stats.queue_capacity,
            "file_bytes": s.file_bytes,
            "mb_per_minute": s.mb_per_minute,
            "user": s.user_state,
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    outln!("recorded {} ({:.1} s)", s.path.display(), s.seconds);
    for (topic, n) in &s.counts {
        outln!("  {topic:<30} {n:>7}");
    }
    outln!(
        "dropped = {} (queue full {}, after stop {}, encode errors {}, write errors {}); largest queue {}/{}",
        s.lost(),
        s.stats.dropped_full,
        s.stats.dropped_closed,
        s.stats.encode_errors,
        s.stats.write_errors,
        s.stats.max_queue_depth,
        s.stats.queue_capacity
    );
    outln!("{:.2} MB, {:.1} MB/min", s.file_bytes as f64 / 1e6, s.mb_per_minute);
    if let Some(u) = &s.user_state {
        outln!("scripted user: {u}");
    }
    Ok(())
}
