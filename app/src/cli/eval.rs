//! `dorsal eval`: accuracy of the perception pipeline on every simulated Table 1 target.
//!
//! Columns: `dim` is Table 1's grasping dimension; `err_med` / `err_p90` the absolute error of
//! the measured grasping dimension against each frame's true one (for a box, the width of the true
//! box's aimed face from that frame, see [`super::sweep`]); `t1_p90` the p90 against Table 1's;
//! `fb%` the share of frames whose coarse-grid segmentation was redone on finer cells; `sp%` the
//! share whose target was a support with objects on it, split (`perception::support_split`).

use anyhow::Result;
use clap::Args;
use serde_json::{Value, json};

use super::fit::load_params;
use super::summary::{median, quantile};
use super::sweep::{FrameOutcome, JitterParams, run_target, targets};

/// Options of `dorsal eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Seed of the sensor noise, the aiming jitter and RANSAC.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames per target.
    #[arg(long, default_value_t = 20)]
    pub frames: usize,
    /// Pipeline parameters (JSON); defaults otherwise.
    #[arg(long)]
    pub params: Option<std::path::PathBuf>,
    /// Camera distance range around each approach's grasping distance, millimetres, as
    /// `NEAR,FAR` (uniform per frame). The default, -30,50, is a user pre-shaping on the way in;
    /// other ranges test poses the defaults never show (e.g. 50,120: from further out).
    #[arg(long, default_value = "-30,50", allow_hyphen_values = true)]
    pub distance_mm: String,
    /// Largest sideways displacement of the camera from the aim line, millimetres.
    #[arg(long, default_value_t = 8.0, allow_negative_numbers = true)]
    pub lateral_mm: f32,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Accuracy figures over a set of frames.
#[derive(Debug)]
pub struct Accuracy {
    /// Frames.
    pub frames: usize,
    /// Fraction of frames whose chosen model has the ground-truth kind.
    pub kind_accuracy: f64,
    /// Fraction of frames whose target segment lies on the target part.
    pub target_hit_rate: f64,
    /// Fraction of frames with no model at all.
    pub no_model_rate: f64,
    /// Fraction of frames whose coarse-grid segmentation was redone on finer cells (the
    /// merged-support check, `SegmentationParams::fallback`).
    pub fallback_rate: f64,
    /// Fraction of frames whose target was a support with objects on it, split
    /// (`dorsal_core::perception::support_split`).
    pub support_split_rate: f64,
    /// Median absolute grasping-dimension error over frames with the right kind, against each
    /// frame's true grasping dimension ([`super::sweep`]), mm.
    pub size_error_median_mm: f64,
    /// 90th percentile of the same, mm.
    pub size_error_p90_mm: f64,
    /// Median absolute error against Table 1's grasping dimension instead, mm.
    pub table1_error_median_mm: f64,
    /// 90th percentile of the same, mm.
    pub table1_error_p90_mm: f64,
    /// Median signed error against the true dimension (bias), mm.
    pub size_bias_mm: f64,
    /// Median total pipeline time, ms.
    pub total_median_ms: f64,
    /// 99th percentile total pipeline time, ms.
    pub total_p99_ms: f64,
}

/// Computes the accuracy figures.
pub fn accuracy(frames: &[&FrameOutcome]) -> Accuracy {
    let n = frames.len().max(1) as f64;
    let right: Vec<&&FrameOutcome> =
        frames.iter().filter(|f| f.result.primitive().map(|p| p.kind()) == Some(f.truth.kind)).collect();
    let signed: Vec<f64> =
        right.iter().filter_map(|f| f.grasp_dim_mm.map(|d| f64::from(d - f.true_grasp_dim_mm))).collect();
    let abs: Vec<f64> = signed.iter().map(|e| e.abs()).collect();
    let table1: Vec<f64> =
        right.iter().filter_map(|f| f.grasp_dim_mm.map(|d| f64::from(d - f.truth.grasp_dim_mm).abs())).collect();
    let totals: Vec<f64> = frames.iter().map(|f| f64::from(f.result.timings.total_ms)).collect();
    Accuracy {
        frames: frames.len(),
        kind_accuracy: right.len() as f64 / n,
        target_hit_rate: frames.iter().filter(|f| f.target_hit).count() as f64 / n,
        no_model_rate: frames.iter().filter(|f| f.result.primitive().is_none()).count() as f64 / n,
        fallback_rate: frames.iter().filter(|f| f.result.segmentation.refined_vccs_voxel_m.is_some()).count() as f64 / n,
        support_split_rate: frames.iter().filter(|f| f.result.segmentation.support_split).count() as f64 / n,
        size_error_median_mm: median(abs.clone()),
        size_error_p90_mm: quantile(abs, 0.9),
        table1_error_median_mm: median(table1.clone()),
        table1_error_p90_mm: quantile(table1, 0.9),
        size_bias_mm: median(signed),
        total_median_ms: median(totals.clone()),
        total_p99_ms: quantile(totals, 0.99),
    }
}

fn accuracy_json(a: &Accuracy) -> Value {
    let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
    json!({
        "frames": a.frames, "kind_accuracy": a.kind_accuracy, "target_hit_rate": a.target_hit_rate,
        "no_model_rate": a.no_model_rate, "fallback_rate": a.fallback_rate,
        "support_split_rate": a.support_split_rate,
        "size_error_mm": {"median": num(a.size_error_median_mm), "p90": num(a.size_error_p90_mm),
                          "bias_median": num(a.size_bias_mm)},
        "table1_error_mm": {"median": num(a.table1_error_median_mm), "p90": num(a.table1_error_p90_mm)},
        "total_ms": {"median": num(a.total_median_ms), "p99": num(a.total_p99_ms)},
    })
}

/// Runs the command.
pub fn run(args: &EvalArgs) -> Result<()> {
    if args.frames == 0 {
        anyhow::bail!("--frames must be at least 1");
    }
    let mut params = load_params(args.params.as_ref())?;
    params.seed = args.seed;
    let list = targets()?;
    let distance = super::args::parse_numbers("--distance-mm", &args.distance_mm, 2).map_err(anyhow::Error::msg)?;
    let (near_mm, far_mm) = (distance[0], distance[1]);
    if !(near_mm.is_finite() && far_mm.is_finite() && near_mm <= far_mm) {
        anyhow::bail!("--distance-mm: NEAR,FAR must be finite with NEAR <= FAR, got \"{}\"", args.distance_mm);
    }
    if !(args.lateral_mm.is_finite() && args.lateral_mm >= 0.0) {
        anyhow::bail!("--lateral-mm must be a finite number >= 0, got {}", args.lateral_mm);
    }
    let jitter = JitterParams {
        distance_min_m: near_mm * 1e-3,
        distance_max_m: far_mm * 1e-3,
        lateral_max_m: args.lateral_mm * 1e-3,
    };
    let mut all: Vec<FrameOutcome> = Vec::new();
    let mut per_target = Vec::new();
    for (i, (scene, place)) in list.iter().enumerate() {
        if !args.json {
            eprint!("\r[{:>2}/{}] {scene} place {place}   ", i + 1, list.len());
        }
        let outcomes = run_target(scene, *place, args.frames, args.seed, &params, &jitter, 1, &mut || {})?;
        per_target.push((scene.clone(), *place, outcomes.len()));
        all.extend(outcomes);
    }
    if !args.json {
        eprintln!();
    }
    let mut rows = Vec::new();
    let mut start = 0;
    for (scene, place, n) in &per_target {
        let frames: Vec<&FrameOutcome> = all[start..start + n].iter().collect();
        start += n;
        let a = accuracy(&frames);
        let Some(first) = frames.first() else { continue };
        let t = &first.truth;
        let mut kinds = std::collections::BTreeMap::<String, usize>::new();
        for f in &frames {
            *kinds.entry(f.result.primitive().map_or("none", |p| p.kind().name()).to_owned()).or_default() += 1;
        }
        rows.push((scene.clone(), *place, t.clone(), a, kinds));
    }
    let overall = accuracy(&all.iter().collect::<Vec<_>>());
    if args.json {
        let objects: Vec<Value> = rows
            .iter()
            .map(|(scene, place, t, a, kinds)| {
                let mut v = accuracy_json(a);
                v["scene"] = json!(scene);
                v["place"] = json!(place);
                v["object"] = json!(format!("{:02}", t.object_id));
                v["tag"] = json!(t.tag);
                v["expected_kind"] = json!(t.kind.name());
                v["grasp_dim_mm"] = json!(t.grasp_dim_mm);
                v["models"] = json!(kinds);
                v
            })
            .collect();
        let out = json!({"seed": args.seed, "frames_per_target": args.frames,
                         "distance_mm": [near_mm, far_mm], "lateral_mm": args.lateral_mm,
                         "targets": objects, "overall": accuracy_json(&overall)});
        outln!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    outln!(
        "{:<10} {:>2} {:<20} {:<8} {:>5} {:>7} {:>7} {:>8} {:>8} {:>8} {:>7} {:>5} {:>5}  models",
        "scene", "pl", "object", "kind", "dim", "kind%", "hit%", "err_med", "err_p90", "t1_p90", "t_med", "fb%", "sp%"
    );
    for (scene, place, t, a, kinds) in &rows {
        outln!(
            "{:<10} {:>2} {:02} {:<17} {:<8} {:>5.0} {:>7.1} {:>7.1} {:>8.2} {:>8.2} {:>8.2} {:>7.3} {:>5.0} {:>5.0}  {}",
            scene,
            place,
            t.object_id,
            t.tag.chars().take(17).collect::<String>(),
            t.kind.name(),
            t.grasp_dim_mm,
            a.kind_accuracy * 100.0,
            a.target_hit_rate * 100.0,
            a.size_error_median_mm,
            a.size_error_p90_mm,
            a.table1_error_p90_mm,
            a.total_median_ms,
            a.fallback_rate * 100.0,
            a.support_split_rate * 100.0,
            kinds.iter().map(|(k, n)| format!("{k} {n}")).collect::<Vec<_>>().join(", ")
        );
    }
    outln!(
        "overall: {} frames, model kind right {:.1} %, target hit {:.1} %, redone on finer cells {:.1} %, support split {:.1} %, grasping dimension error median {:.2} mm, p90 {:.2} mm (bias {:+.2} mm; against Table 1: median {:.2} mm, p90 {:.2} mm), total time median {:.3} ms, p99 {:.3} ms",
        overall.frames,
        overall.kind_accuracy * 100.0,
        overall.target_hit_rate * 100.0,
        overall.fallback_rate * 100.0,
        overall.support_split_rate * 100.0,
        overall.size_error_median_mm,
        overall.size_error_p90_mm,
        overall.size_bias_mm,
        overall.table1_error_median_mm,
        overall.table1_error_p90_mm,
        overall.total_median_ms,
        overall.total_p99_ms
    );
    Ok(())
}
