//! Export from a session: one depth frame as a point cloud (PCD or PLY, camera frame, metres;
//! [`dorsal_drivers::formats`]), and a time range of decisions, hand states and EMG as CSV
//! files whose headers carry the units.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};

use dorsal_core::decision::{FilteredDecision, GraspDecision};
use dorsal_core::depth::DepthFrame;
use dorsal_core::time::Timestamp;
use dorsal_drivers::formats::{PcdEncoding, PlyEncoding, write_pcd, write_ply};
use dorsal_drivers::recording::{Channel, DecisionRecord, SessionReader};

/// Writes a depth frame's point cloud to `path`: PLY for `.ply`, otherwise PCD (binary).
pub fn export_frame(frame: &DepthFrame, path: &Path) -> Result<()> {
    let cloud = frame.to_point_cloud();
    let ply = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("ply"));
    if ply {
        write_ply(path, &cloud, &[], PlyEncoding::BinaryLittleEndian)?;
    } else {
        write_pcd(path, &cloud, &[], PcdEncoding::Binary)?;
    }
    Ok(())
}

/// Header of the decisions CSV.
pub const DECISIONS_HEADER: &str = "t_s,frame_t_ns,model,grasp_type,size_mm,wrist_rad,grasp_dim_m,\
filtered_grasp_type,filtered_size_mm,filtered_wrist_rad,vote_winner_votes,vote_total";
/// Header of the hand-state CSV.
pub const HAND_HEADER: &str =
    "t_s,t_ns,wrist_rad,aperture_mm,grasp_type,thumb_in_transition,grip_force_n,main_drive_raw";
/// Header of the EMG CSV.
pub const EMG_HEADER: &str =
    "t_s,t_ns,flexor_counts,extensor_counts,flexor_normalised,extensor_normalised";

/// What [`export_csv`] wrote: rows per file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CsvCounts {
    /// Decision rows.
    pub decisions: usize,
    /// Hand-state rows.
    pub hand: usize,
    /// EMG rows.
    pub emg: usize,
}

fn secs(t: Timestamp, origin: Timestamp) -> f64 {
    t.secs_since(origin)
}

/// Writes `<stem>_decisions.csv`, `<stem>_hand.csv` and `<stem>_emg.csv` into `dir` with the
/// messages in `[from, to]` (log time). `t_s` counts seconds from the recording's start.
pub fn export_csv(reader: &SessionReader, from: Timestamp, to: Timestamp, dir: &Path, stem: &str) -> Result<CsvCounts> {
    if to < from {
        bail!("export range: the end ({} ns) is before the start ({} ns)", to.as_ns(), from.as_ns());
    }
    let origin = reader.time_range().map_or(Timestamp::ZERO, |(a, _)| a);
    let within = |t: Timestamp| t >= from && t <= to;
    let raw: Vec<DecisionRecord<GraspDecision>> = reader.json(Channel::DecisionRaw)?;
    let filtered: Vec<DecisionRecord<FilteredDecision>> = reader.json(Channel::DecisionFiltered)?;
    let mut counts = CsvCounts::default();
    let mut out = String::from(DECISIONS_HEADER);
    out.push('\n');
    for r in raw.iter().filter(|r| within(r.timestamp)) {
        let d = &r.decision;
        let f = filtered.iter().find(|f| f.timestamp == r.timestamp).map(|f| &f.decision);
        let _ = write!(
            out,
            "{:.6},{},{},{},{},{},{}",
            secs(r.timestamp, origin),
            r.timestamp.as_ns(),
            d.model.name(),
            d.grasp_type.name(),
            d.size_mm,
            d.wrist_rad,
            d.grasp_dim_m
        );
        match f {
            Some(f) => {
                let _ = writeln!(
                    out,
                    ",{},{},{},{},{}",
                    f.grasp_type.name(),
                    f.size_mm,
                    f.wrist_rad,
                    f.vote.votes,
                    f.vote.total
                );
            }
            None => out.push_str(",,,,,\n"),
        }
        counts.decisions += 1;
    }
    write(dir, stem, "decisions", &out)?;
    let mut out = String::from(HAND_HEADER);
    out.push('\n');
    for h in reader.hand_states()?.iter().filter(|h| within(h.timestamp)) {
        let _ = writeln!(
            out,
            "{:.6},{},{},{},{},{},{},{}",
            secs(h.timestamp, origin),
            h.timestamp.as_ns(),
            h.wrist_rad,
            h.aperture_mm,
            h.grasp_type.name(),
            h.thumb_in_transition,
            h.grip_force_n,
            h.main_drive_raw
        );
        counts.hand += 1;
    }
    write(dir, stem, "hand", &out)?;
    let mut out = String::from(EMG_HEADER);
    out.push('\n');
    for e in reader.emg()?.iter().filter(|e| within(e.timestamp)) {
        let (a, b) = e.normalised.map_or((String::new(), String::new()), |n| (n[0].to_string(), n[1].to_string()));
        let _ = writeln!(
            out,
            "{:.6},{},{},{},{a},{b}",
            secs(e.timestamp, origin),
            e.timestamp.as_ns(),
            e.counts[0],
            e.counts[1]
        );
        counts.emg += 1;
    }
    write(dir, stem, "emg", &out)?;
    Ok(counts)
}

fn write(dir: &Path, stem: &str, what: &str, text: &str) -> Result<()> {
    let path = dir.join(format!("{stem}_{what}.csv"));
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}
