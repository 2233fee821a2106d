//! `dorsal bench`: per-stage timings of the perception pipeline over the simulated test set,
//! on one core (a one-thread pool; the fits run serially). Each frame goes in as the camera
//! delivers it, a Z16 depth image, so the crop stage includes the deprojection; it also sums the
//! kept points into the voxel grid's runs as it goes, and the voxel stage sorts those runs into
//! the grid. Measures and prints; asserts nothing.
//!
//! `--reference` also runs the pipeline, after every frame, on one fixed frame (the first
//! target's first frame): the same work every time, so the spread of its times is the machine's
//! own, taken in the same minutes as the frames'. On a shared or virtual machine, whose host can
//! stop the core for milliseconds, it tells the frames' p99 apart from the host's.

use anyhow::Result;
use clap::Args;
use dorsal_core::perception::pipeline::{StageTimings, perceive};
use serde_json::{Value, json};

use super::fit::load_params;
use super::summary::{median, quantile};
use super::sweep::{JitterParams, first_frame, run_target, targets};

/// Options of `dorsal bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Frames per target.
    #[arg(long, default_value_t = 20)]
    pub frames: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Pipeline parameters (JSON); defaults otherwise.
    #[arg(long)]
    pub params: Option<std::path::PathBuf>,
    /// Pipeline runs per frame; each frame counts its fastest run (the same result every run).
    /// More than 1 filters out the stalls of a shared or virtual machine, which single runs
    /// include; the p99 then shows the pipeline's own heavy frames.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// After every frame, also time one fixed frame (module docs) and report it as `reference`.
    #[arg(long)]
    pub reference: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Reads one stage's time from a result.
type StageGetter = fn(&StageTimings) -> f32;

/// A one-line description of the machine: CPU model, its cores, and how many this process may
/// use when fewer (`taskset` pins the bench to one).
pub fn machine() -> String {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let cpu = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split(':').nth(1))
        .map_or_else(|| "unknown CPU".to_owned(), |m| m.trim().to_owned());
    let online = cpuinfo.lines().filter(|l| l.starts_with("processor")).count();
    let usable = std::thread::available_parallelism().map_or(0, std::num::NonZero::get);
    match online {
        0 => format!("{cpu}, {usable} cores"),
        n if usable < n => format!("{cpu}, {n} cores ({usable} available to this process)"),
        n => format!("{cpu}, {n} cores"),
    }
}

/// Runs the command.
pub fn run(args: &BenchArgs) -> Result<()> {
    if args.frames == 0 {
        anyhow::bail!("--frames must be at least 1");
    }
    if args.repeat == 0 {
        anyhow::bail!("--repeat must be at least 1");
    }
    let mut params = load_params(args.params.as_ref())?;
    params.seed = args.seed;
    params.parallel_fit = false;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).thread_name(|_| "bench".into()).build()?;
    let list = targets()?;
    let jitter = JitterParams::default();
    let mut timings: Vec<StageTimings> = Vec::new();
    let mut cpu_ms: Vec<f64> = Vec::new();
    // The fixed frame of `--reference`, with the seed of the bench's own first frame.
    let reference = match (args.reference, list.first()) {
        (true, Some((scene, place))) => {
            let f = first_frame(scene, *place, args.seed, &jitter)?;
            Some((f.frame, f.socket_from_camera, params.clone()))
        }
        _ => None,
    };
    let mut reference_ms: Vec<f64> = Vec::new();
    let mut time_reference = || {
        if let Some((frame, socket_from_camera, frame_params)) = &reference {
            reference_ms.push(f64::from(perceive(frame, socket_from_camera, frame_params).timings.total_ms));
        }
    };
    for (i, (scene, place)) in list.iter().enumerate() {
        if !args.json {
            eprint!("\r[{:>2}/{}] {scene} place {place}   ", i + 1, list.len());
        }
        let outcomes = pool.install(|| {
            run_target(scene, *place, args.frames, args.seed, &params, &jitter, args.repeat, &mut time_reference)
        })?;
        timings.extend(outcomes.iter().map(|o| o.result.timings));
        cpu_ms.extend(outcomes.iter().map(|o| o.cpu_ms));
    }
    if !args.json {
        eprintln!();
    }
    let stages: [(&str, StageGetter); 6] = [
        ("crop", |t| t.crop_ms),
        ("voxel", |t| t.voxel_ms),
        ("segment", |t| t.segment_ms),
        ("target", |t| t.target_ms),
        ("fit", |t| t.fit_ms),
        ("total", |t| t.total_ms),
    ];
    let row = |name, xs: Vec<f64>| {
        (name, median(xs.clone()), quantile(xs.clone(), 0.99), xs.iter().copied().fold(0.0, f64::max))
    };
    let mut rows: Vec<(&str, f64, f64, f64)> =
        stages.iter().map(|(name, get)| row(*name, timings.iter().map(|t| f64::from(get(t))).collect())).collect();
    // The same total as thread CPU time: without the time the guest's scheduler kept the thread
    // waiting, but with the time a virtual machine's host stopped the core (the guest cannot see it).
    rows.push(row("total_cpu", cpu_ms));
    let reference_runs = reference_ms.len();
    let reference_row = (reference_runs > 0).then(|| row("reference", reference_ms));
    let profile = if cfg!(debug_assertions) { "debug" } else { "release" };
    if args.json {
        let mut stages_json = serde_json::Map::new();
        for (name, med, p99, max) in &rows {
            stages_json.insert((*name).to_owned(), json!({"median_ms": med, "p99_ms": p99, "max_ms": max}));
        }
        let mut out = json!({"frames": timings.len(), "repeat": args.repeat, "machine": machine(), "threads": 1,
                             "build": profile, "stages": Value::Object(stages_json)});
        if let Some((_, med, p99, max)) = reference_row {
            out["reference"] = json!({"runs": reference_runs, "median_ms": med, "p99_ms": p99, "max_ms": max});
        }
        outln!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    let runs = if args.repeat > 1 { format!(", each the fastest of {} runs", args.repeat) } else { String::new() };
    outln!("{} frames{runs}, one thread, {profile} build, on {}", timings.len(), machine());
    outln!("{:<9} {:>10} {:>10} {:>10}", "stage", "median ms", "p99 ms", "max ms");
    for (name, med, p99, max) in rows.into_iter().chain(reference_row) {
        outln!("{name:<9} {med:>10.3} {p99:>10.3} {max:>10.3}");
    }
    outln!("(crop .. total: wall clock per frame, from the Z16 depth image; the crop deprojects and sums");
    outln!(" the kept points into the voxel grid's runs, the voxel stage sorts the runs into the grid;");
    outln!(" total_cpu: the thread's CPU time per frame, which a virtual machine's host stops count in");
    if reference_runs > 0 {
        outln!(" too; reference: total of one fixed frame, run {reference_runs} times between the frames,");
        outln!(" whose spread is the machine's own)");
    } else {
        outln!(" too)");
    }
    Ok(())
}
