//! `dorsal analyze TRIALS.csv --out DIR [--json]`: the paper's analysis (section 2.7) of a trial
//! table, headless. Writes `results.json`, `results.md` and the box plots of Figures 8-10 (SVG
//! and PNG) into DIR (see `dorsal_app::results`); `--json` also prints the analysis to stdout.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use dorsal_app::results::{ResultsParams, write_results};
use dorsal_core::stats::{AnalysisParams, analyse};
use dorsal_drivers::trials::read_trials;

/// Options of `dorsal analyze`.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// The trial table (CSV with the columns of `dorsal_drivers::trials::COLUMNS`).
    pub trials: PathBuf,
    /// Folder for results.json, results.md and the figures (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Print the analysis as JSON to stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: &AnalyzeArgs) -> Result<()> {
    let trials = read_trials(&args.trials)?;
    let analysis = analyse(&trials, &AnalysisParams::default());
    let written = write_results(&args.out, &analysis, &[], &ResultsParams::default())?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&analysis)?);
    } else {
        outln!(
            "{} trials, {} used; {} phase(s); wrote {} files to {}",
            analysis.trials_total,
            analysis.trials_used,
            analysis.phases.len(),
            written.len(),
            args.out.display()
        );
    }
    Ok(())
}
