//! `dorsal experiment --phase 1|2|both --subjects N --seed S --out DIR [--protocol FILE]
//! [--link sim|udp] [--record]`: the virtual experiment (paper 2.6-2.7,
//! `dorsal_app::experiment`). Simulated subjects run the protocol headless through the real
//! pipeline, controller and simulated hand.
//!
//! - `--link sim` (default): in-process lockstep with a mocked clock; subjects run in parallel
//!   on every core, with the same result for a seed on any machine.
//! - `--link udp`: every trial in real time on the threaded runtime against one `dorsal
//!   hand-sim` process over UDP (the real wire format), which keeps the hand's configuration
//!   from trial to trial; subjects one after another, about 7 s per trial.
//! - `--record`: one MCAP recording per trial in `DIR/recordings/` (opens in `dorsal view`,
//!   replays with `dorsal replay`), named in the trial table's `recording` column. Refused if
//!   that folder already holds recordings: nothing recorded is overwritten.
//!
//! Writes into DIR: `trials.csv` (the trial table: each row appended as its trial ends, so an
//! interrupted run keeps its finished trials, then rewritten in protocol order; a DIR that
//! already has one is refused), `system.json` and a system-side table, the
//! analysis (`results.json`, `results.md`) and the figures (SVG, PNG), and `experiment.json`
//! (the settings, the subjects, the link, the run time).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;

use dorsal_app::experiment::protocol::{Protocol, phase1, phase2};
use dorsal_app::experiment::subject::Subject;
use dorsal_app::experiment::{ExperimentParams, RunOptions, SystemFacts, TrialMode, TrialRunner, run_experiment};
use dorsal_app::results::{ResultsParams, write_results};
use dorsal_app::runtime::trial::{TrialError, run_realtime_trial_recorded};
use dorsal_core::stats::{AnalysisParams, TrialRecord, analyse};
use dorsal_core::time::{Clock, MonotonicClock};
use dorsal_drivers::hand::DEFAULT_LINK_TIMEOUT_SECS;
use dorsal_drivers::trials::{append_trial, write_trials};

use super::trial::LinkArg;
use super::udp_hand::{UdpHand, UdpPorts};

/// The folder of the trial recordings inside the output folder.
pub const RECORDINGS_DIR: &str = "recordings";

/// Which phases to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PhaseArg {
    /// Phase I: objects 01-10 alone, 5 blocks.
    #[value(name = "1")]
    One,
    /// Phase II: scenes A-D, 3 blocks.
    #[value(name = "2")]
    Two,
    /// Phase I, then Phase II.
    Both,
}

/// Options of `dorsal experiment`.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// The phases (ignored with --protocol).
    #[arg(long, value_enum, default_value_t = PhaseArg::Both)]
    pub phase: PhaseArg,
    /// A custom protocol file (JSON, see `dorsal_app::experiment::protocol`) instead of --phase.
    #[arg(long)]
    pub protocol: Option<PathBuf>,
    /// Number of simulated subjects.
    #[arg(long, default_value_t = 10)]
    pub subjects: usize,
    /// Seed of everything (subjects, Phase II scene order, camera, EMG, RANSAC).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Experiment parameters as JSON (an `ExperimentParams` object; missing fields default).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// The hand link: `sim` in-process lockstep (fast, deterministic), or `udp` real time
    /// against a `dorsal hand-sim` process the command starts and stops.
    #[arg(long, value_enum, default_value_t = LinkArg::Sim)]
    pub link: LinkArg,
    /// UDP: no hand state for this long is a link loss (the trial fails), milliseconds.
    #[arg(long, default_value_t = DEFAULT_LINK_TIMEOUT_SECS * 1000.0)]
    pub link_timeout_ms: f64,
    /// Record every trial (one MCAP file each) into DIR/recordings.
    #[arg(long)]
    pub record: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Serialize)]
struct ExperimentFile<'a> {
    protocols: Vec<&'a str>,
    subjects: &'a [Subject],
    seed: u64,
    link: &'a str,
    recordings: Option<&'a str>,
    trials: usize,
    successes: usize,
    wall_secs: f64,
    threads: usize,
    failures: Vec<String>,
    params: &'a ExperimentParams,
}

/// Runs the command.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    if args.subjects == 0 {
        bail!("--subjects must be at least 1");
    }
    let params: ExperimentParams = match &args.params {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| format!("{}: not a valid experiment parameter file", p.display()))?
        }
        None => ExperimentParams::default(),
    };
    let protocols: Vec<Protocol> = match (&args.protocol, args.phase) {
        (Some(file), _) => vec![Protocol::from_file(file)?],
        (None, PhaseArg::One) => vec![phase1()?],
        (None, PhaseArg::Two) => vec![phase2(args.seed)?],
        (None, PhaseArg::Both) => vec![phase1()?, phase2(args.seed)?],
    };
    let total: usize = protocols.iter().map(|p| p.trials.len()).sum::<usize>() * args.subjects;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    // Rows are appended as trials finish (an interrupted run keeps them), then the whole table
    // is rewritten in protocol order at the end; an earlier run's table is never overwritten.
    let trials_csv = args.out.join("trials.csv");
    if trials_csv.exists() {
        bail!("{} exists; choose another --out (nothing recorded is overwritten)", trials_csv.display());
    }
    let record_dir = args.out.join(RECORDINGS_DIR);
    if args.record {
        let used = std::fs::read_dir(&record_dir).map(|mut d| d.next().is_some()).unwrap_or(false);
        if used {
            bail!(
                "{} already holds recordings; choose another --out (nothing recorded is overwritten)",
                record_dir.display()
            );
        }
        std::fs::create_dir_all(&record_dir).with_context(|| format!("cannot create {}", record_dir.display()))?;
    }
    // The UDP hand serves every trial; the runner gives each its own link on it.
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let udp = match args.link {
        LinkArg::Sim => None,
        LinkArg::Udp => Some(UdpHand::open(UdpPorts::default(), args.seed, args.link_timeout_ms / 1000.0, &clock)?),
    };
    let runner = |spec: &dorsal_app::runtime::trial::TrialSpec, sink| {
        let hand = udp.as_ref().ok_or_else(|| TrialError("no UDP hand".into()))?;
        let backend = hand.backend(&clock).map_err(|e| TrialError(dorsal_app::error_report(&e)))?;
        run_realtime_trial_recorded(spec, backend, Arc::clone(&clock), LinkArg::Udp.name(), sink)
    };
    let runner: &TrialRunner<'_> = &runner;
    let options = RunOptions {
        mode: if udp.is_some() { TrialMode::RealTime(runner) } else { TrialMode::Lockstep },
        record_dir: args.record.then_some(record_dir.as_path()),
    };

    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr()) };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} trials ({per_sec}, eta {eta}) {msg}")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    let started = Instant::now();
    let append_error: Mutex<Option<String>> = Mutex::new(None);
    let result = run_experiment(&protocols, args.subjects, args.seed, &params, &options, &|t| {
        if let Err(e) = append_trial(&trials_csv, &t.record) {
            let mut first = append_error.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            first.get_or_insert_with(|| e.to_string());
        }
        bar.inc(1);
        if !t.record.success {
            bar.set_message(format!("last failure: {} {} {}", t.record.subject, t.record.object, t.report.failure.as_deref().unwrap_or("")));
        }
    })?;
    bar.finish_and_clear();
    let wall_secs = started.elapsed().as_secs_f64();

    let records: Vec<TrialRecord> = result.trials.iter().map(|t| t.record.clone()).collect();
    write_trials(&trials_csv, &records)?;
    if let Some(e) = append_error.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner) {
        eprintln!("warning: appending rows while running failed ({e}); the final table is complete");
    }
    let facts = SystemFacts::of(&result.trials);
    std::fs::write(args.out.join("system.json"), serde_json::to_string_pretty(&facts)?)
        .context("cannot write system.json")?;
    let analysis = analyse(&records, &AnalysisParams::default());
    let written = write_results(&args.out, &analysis, &[facts.markdown()], &ResultsParams::default())?;
    let successes = records.iter().filter(|r| r.success).count();
    let file = ExperimentFile {
        protocols: protocols.iter().map(|p| p.name.as_str()).collect(),
        subjects: &result.subjects,
        seed: args.seed,
        link: args.link.name(),
        recordings: args.record.then_some(RECORDINGS_DIR),
        trials: records.len(),
        successes,
        wall_secs,
        threads: rayon::current_num_threads(),
        failures: result
            .trials
            .iter()
            .filter(|t| !t.record.success)
            .map(|t| {
                let r = &t.record;
                format!(
                    "{} phase {} block {} trial {} object {}: {}",
                    r.subject,
                    r.phase,
                    r.block,
                    r.trial,
                    r.object,
                    t.report.failure.as_deref().unwrap_or("unknown")
                )
            })
            .collect(),
        params: &params,
    };
    std::fs::write(args.out.join("experiment.json"), serde_json::to_string_pretty(&file)?)
        .context("cannot write experiment.json")?;

    outln!(
        "{} subjects, {} trials ({} successful) in {:.1} s on {} threads; wrote {} and {} result files to {}",
        args.subjects,
        records.len(),
        successes,
        wall_secs,
        rayon::current_num_threads(),
        trials_csv.display(),
        written.len(),
        args.out.display()
    );
    for p in &analysis.phases {
        let blocks: Vec<String> = p.blocks.iter().map(|b| format!("{}{{{:.2}}}", format_args!("{:.2}", b.median_s), b.iqr_s)).collect();
        outln!("phase {}: block median TAT {{IQR}} s: {}", p.phase, blocks.join(", "));
    }
    if let Some((phase, object, rate)) = facts.worst_grasp_rate() {
        outln!(
            "held with the Table 1 grasp type: {:.1} % of all trials; lowest object: phase {phase} object {object} {:.1} %",
            100.0 * facts.held_with_expected_grasp as f64 / facts.trials.max(1) as f64,
            100.0 * rate
        );
    }
    Ok(())
}
