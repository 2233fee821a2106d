//! `dorsal replay S.mcap [--params P.json] [--json] [--all]`: re-runs the recorded frames
//! through the real pipeline, decision and filters ([`dorsal_app::session::replay`]) and prints
//! the per-frame decisions and a summary of the differences against the recording; with the
//! recorded parameters there are none.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use dorsal_app::session::flags::{Flag, FlagParams, find_flags};
use dorsal_app::session::replay::{FrameDecisions, ReplayParams, ReplayReport, replay};
use dorsal_drivers::recording::SessionReader;

/// Options of `dorsal replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The session recording (MCAP).
    pub file: PathBuf,
    /// Parameters as JSON merged over the recorded ones (a partial `PerceptionParams` object,
    /// e.g. `{"decision": {"size_offset_mm": 20}}`).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Print one JSON object: `frames`, `differences`, `differing_frames`, and per frame.
    #[arg(long)]
    pub json: bool,
    /// Open the recording in the GUI instead (the same as `dorsal view`).
    #[arg(long)]
    pub gui: bool,
}

fn describe(d: &FrameDecisions) -> String {
    match (&d.raw, &d.filtered) {
        (Some(r), Some(f)) => format!(
            "{:<8} {:<7} {:5.1} mm {:6.1} deg | filtered {:<7} {:5.1} mm {:6.1} deg",
            r.model.name(),
            r.grasp_type.name(),
            r.size_mm,
            r.wrist_rad.to_degrees(),
            f.grasp_type.name(),
            f.size_mm,
            f.wrist_rad.to_degrees()
        ),
        (Some(r), None) => format!("{:<8} {:<7} {:5.1} mm", r.model.name(), r.grasp_type.name(), r.size_mm),
        _ => match d.model {
            Some(m) => format!("{} (no decision)", m.name()),
            None => "no model".into(),
        },
    }
}

/// Loads `--params` as JSON.
pub fn load_override(path: Option<&PathBuf>) -> Result<ReplayParams> {
    match path {
        None => Ok(ReplayParams::Recorded),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading parameters {}", p.display()))?;
            let v: serde_json::Value =
                serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))?;
            Ok(ReplayParams::Override(v))
        }
    }
}

/// Runs the command.
pub fn run(args: &ReplayArgs) -> Result<()> {
    if args.gui {
        return super::view::open(&args.file);
    }
    let mode = load_override(args.params.as_ref())?;
    let reader = SessionReader::open(&args.file).with_context(|| format!("opening {}", args.file.display()))?;
    if let Some(r) = reader.recovery() {
        eprintln!("note: {} was cut off: {} (replaying what is complete)", args.file.display(), r.reason);
    }
    let report = replay(&reader, &mode)?;
    let flags = find_flags(&reader, &FlagParams::default())?;
    if args.json {
        outln!("{}", serde_json::to_string(&json(&report, &flags))?);
        return Ok(());
    }
    let start = report.comparisons.first().map(|c| c.timestamp);
    for c in &report.comparisons {
        let t = start.map_or(0.0, |s| c.timestamp.secs_since(s));
        if c.differs() {
            outln!("{:>6} {t:7.3} s DIFF [{}]", c.frame_index, c.differences.join(", "));
            outln!("         recorded: {}", describe(&c.recorded));
            outln!("         replayed: {}", describe(&c.replayed));
        } else {
            outln!("{:>6} {t:7.3} s same  {}", c.frame_index, describe(&c.replayed));
        }
    }
    outln!(
        "{} frames replayed, {} differ{}",
        report.frames,
        report.differences,
        if report.differing_frames.is_empty() {
            String::new()
        } else {
            format!(": frames {:?}", report.differing_frames)
        }
    );
    if !report.missing_frames.is_empty() {
        outln!("{} processed frames have no depth frame in the file: {:?}", report.missing_frames.len(), report.missing_frames);
    }
    if report.missing_updates > 0 {
        outln!("{} recorded parameter updates are missing from the file", report.missing_updates);
    }
    outln!("{} flags in the recording", flags.len());
    for f in &flags {
        let t = start.map_or(0.0, |s| f.timestamp.secs_since(s));
        let frame = f.frame_index.map_or(String::new(), |i| format!(" frame {i}"));
        outln!("  {t:7.3} s{frame}: {}: {}", f.kind.name(), f.detail);
    }
    Ok(())
}

/// The `--json` object.
pub fn json(r: &ReplayReport, flags: &[Flag]) -> serde_json::Value {
    serde_json::json!({
        "frames": r.frames,
        "differences": r.differences,
        "differing_frames": r.differing_frames,
        "missing_frames": r.missing_frames,
        "missing_updates": r.missing_updates,
        "flags": flags,
        "per_frame": r.comparisons,
    })
}
