//! `dorsal`: the workbench binary. With no subcommand it opens the GUI; the subcommands run
//! the same pipeline, simulators and links headless.

mod cli;

use clap::{Parser, Subcommand};

/// Dorsal: a workbench for semi-autonomous prosthesis control with a depth camera on the hand.
#[derive(Debug, Parser)]
#[command(name = "dorsal", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Analyse a trial table as the paper does (2.7): tables, statistics and box plots.
    Analyze(cli::analyze::AnalyzeArgs),
    /// Time the perception pipeline per stage over the simulated test set (one core).
    Bench(cli::bench::BenchArgs),
    /// Run the virtual experiment: simulated subjects, Phase I and/or II, analysis and figures.
    Experiment(cli::experiment::ExperimentArgs),
    /// Measure the perception pipeline's accuracy on every simulated Table 1 target.
    Eval(cli::eval::EvalArgs),
    /// Run the perception pipeline on one frame from a PCD/PLY file or a recording (MCAP, .bag, .db3).
    Fit(cli::fit::FitArgs),
    /// Run the simulated hand behind the Michelangelo bridge's UDP protocol.
    HandSim(cli::hand_sim::HandSimArgs),
    /// Record a session headless to MCAP (simulator and scripted user, or a depth recording).
    Record(cli::record::RecordArgs),
    /// Re-run a recorded session through the pipeline and compare the decisions.
    Replay(cli::replay::ReplayArgs),
    /// Render one simulated D435 frame of a scene to a PCD file.
    Render(cli::render::RenderArgs),
    /// The simulated scenes.
    Scene(cli::scene::SceneArgs),
    /// Open a session recording in the GUI (timeline, plots, flags, what-if).
    View(cli::view::ViewArgs),
    /// Run one headless trial: approach, pre-shape, EMG takeover, grasp, carry to B, release.
    Trial(cli::trial::TrialArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Some(Command::Analyze(args)) => cli::analyze::run(args),
        Some(Command::Bench(args)) => cli::bench::run(args),
        Some(Command::Eval(args)) => cli::eval::run(args),
        Some(Command::Experiment(args)) => cli::experiment::run(args),
        Some(Command::Fit(args)) => cli::fit::run(args),
        Some(Command::HandSim(args)) => cli::hand_sim::run(args),
        Some(Command::Record(args)) => cli::record::run(args),
        Some(Command::Replay(args)) => cli::replay::run(args),
        Some(Command::Render(args)) => cli::render::run(args),
        Some(Command::Scene(args)) => cli::scene::run(args),
        Some(Command::Trial(args)) => cli::trial::run(args),
        Some(Command::View(args)) => cli::view::run(args),
        None => dorsal_app::gui::run(),
    };
    match result {
        Ok(()) if cli::stdout_failed() => std::process::ExitCode::FAILURE,
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dorsal: {}", dorsal_app::error_report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}
