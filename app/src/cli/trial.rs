//! `dorsal trial --scene S [--target N] [--link sim|udp] [--seed S] [--json]`: one trial of the
//! paper's experiment (2.6), headless. A scripted user approaches the target, waits for the
//! pre-shape, takes over by EMG, closes, lifts, carries the object to area B and opens; the
//! command prints the events, the TAT (start to loss of contact force, 2.7), and the grasp at
//! the takeover against Table 1.
//!
//! `--link sim` (default) runs in-process in lockstep: deterministic for a seed. `--link udp` runs
//! in real time against a `dorsal hand-sim` process: the one listening on `--command-port` /
//! `--sim-port` and sending to `--state-port` if all three are given and it answers, else one
//! the command starts on free ports and stops at the end. The world's physics (the object
//! between the fingers, the user's muscles) reach it as simulation-control datagrams on its sim
//! port; the EMG comes back in its state datagrams.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use dorsal_app::runtime::perception_thread::PerceptionSource;
use dorsal_app::runtime::trial::{TrialParams, TrialReport, TrialSpec, run_lockstep_trial, run_realtime_trial};
use dorsal_core::time::{Clock, MonotonicClock};
use dorsal_drivers::hand::DEFAULT_LINK_TIMEOUT_SECS;
use dorsal_drivers::sim::SceneId;

use super::udp_hand::{UdpHand, UdpPorts};

/// The hand link of a trial.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LinkArg {
    /// The simulated hand in-process, lockstep.
    Sim,
    /// A `dorsal hand-sim` process over UDP, real time.
    Udp,
}

impl LinkArg {
    /// The link's name as on the command line, in reports and result files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sim => "sim",
            Self::Udp => "udp",
        }
    }
}

/// Where primitives come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PerceptionArg {
    /// The perception pipeline on the simulated depth frames.
    Pipeline,
    /// The target's true primitive (diagnosis: perfect perception).
    Truth,
}

/// Options of `dorsal trial`.
#[derive(Debug, Args)]
pub struct TrialArgs {
    /// The scene: phase1/01 .. phase1/10 or phase2/A .. phase2/D.
    #[arg(long)]
    pub scene: String,
    /// The target's place in the scene (1-4 in Phase II; Phase I scenes have place 1).
    #[arg(long, default_value_t = 1)]
    pub target: u8,
    /// The hand link.
    #[arg(long, value_enum, default_value_t = LinkArg::Sim)]
    pub link: LinkArg,
    /// Seed of every noise source (camera, EMG, RANSAC).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where primitives come from.
    #[arg(long, value_enum, default_value_t = PerceptionArg::Pipeline)]
    pub perception: PerceptionArg,
    /// Trial parameters as JSON (a `TrialParams` object; missing fields take their defaults).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// UDP: the port states arrive on (with --command-port and --sim-port: use a running hand-sim).
    #[arg(long)]
    pub state_port: Option<u16>,
    /// UDP: the hand-sim's command port.
    #[arg(long)]
    pub command_port: Option<u16>,
    /// UDP: the hand-sim's simulation-control port.
    #[arg(long)]
    pub sim_port: Option<u16>,
    /// UDP: no hand state for this long is a link loss (autonomous motion stops, the trial
    /// fails), milliseconds. The default is issue 4's 100 ms (ten missed 100 Hz states).
    #[arg(long, default_value_t = DEFAULT_LINK_TIMEOUT_SECS * 1000.0)]
    pub link_timeout_ms: f64,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

fn load_params(args: &TrialArgs) -> Result<TrialParams> {
    let mut params = match &args.params {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            serde_json::from_str(&text)
                .with_context(|| format!("{}: not a valid trial parameter file", p.display()))?
        }
        None => TrialParams::default(),
    };
    params.perception.source = match args.perception {
        PerceptionArg::Pipeline => PerceptionSource::Pipeline,
        PerceptionArg::Truth => PerceptionSource::GroundTruth,
    };
    Ok(params)
}

fn run_udp(spec: &TrialSpec, args: &TrialArgs) -> Result<TrialReport> {
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let ports = UdpPorts { state: args.state_port, command: args.command_port, sim: args.sim_port };
    let hand = UdpHand::open(ports, spec.seed, args.link_timeout_ms / 1000.0, &clock)?;
    let report = run_realtime_trial(spec, hand.backend(&clock)?, clock, LinkArg::Udp.name())?;
    drop(hand);
    Ok(report)
}

fn print_text(r: &TrialReport) -> Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "trial {} place {} ({}), link {}, seed {}", r.scene, r.place, r.target, r.link, r.seed)?;
    for e in &r.events {
        let detail = e.detail.as_deref().map(|d| format!(" ({d})")).unwrap_or_default();
        writeln!(
            out,
            "  {:>7.3} s  {:<6} {}{detail}",
            e.t_s,
            format!("{:?}", e.source).to_lowercase(),
            e.kind
        )?;
    }
    let x = &r.expected;
    match &r.at_takeover {
        Some(t) => {
            writeln!(
                out,
                "at takeover: {} grasp, aperture {:.1} mm, wrist {:.1} deg (model {})",
                t.grasp_type,
                t.size_mm,
                t.wrist_deg,
                t.model.map_or("none", |m| m.name())
            )?;
            if let Some(rf) = &t.reference {
                writeln!(
                    out,
                    "  reference:  {} grasp, size {:.1} mm, wrist {:.1} deg",
                    rf.grasp_type, rf.size_mm, rf.wrist_deg
                )?;
            }
        }
        None => writeln!(out, "no takeover")?,
    }
    writeln!(
        out,
        "Table 1:     {} grasp, grasping dimension {} mm ({} model)",
        x.grasp_type, x.grasp_dim_mm, x.model
    )?;
    let p = &r.perception;
    writeln!(
        out,
        "perception ({}): {} frames, {} decisions; models sphere/cylinder/cuboid {}/{}/{}; votes palmar/lateral {}/{}; \
         {:.1} ms mean, {:.1} ms max",
        match p.source {
            PerceptionSource::Pipeline => "pipeline",
            PerceptionSource::GroundTruth => "ground truth",
        },
        p.frames,
        p.decisions,
        p.models[0],
        p.models[1],
        p.models[2],
        p.grasp_votes[0],
        p.grasp_votes[1],
        p.mean_ms,
        p.max_ms
    )?;
    match r.tat_s {
        Some(t) => writeln!(out, "TAT {t:.2} s")?,
        None => writeln!(out, "TAT: none (not released)")?,
    }
    match &r.failure {
        None => writeln!(out, "success ({:.2} s of trial in {:.1} s wall time)", r.trial_secs, r.wall_secs)?,
        Some(f) => writeln!(out, "FAILED: {f}")?,
    }
    Ok(())
}

/// Runs the command; a trial that ran but failed is an error after its report is printed.
pub fn run(args: &TrialArgs) -> Result<()> {
    let scene: SceneId = args.scene.parse()?;
    let spec = TrialSpec { scene, place: args.target, seed: args.seed, params: load_params(args)? };
    let report = match args.link {
        LinkArg::Sim => run_lockstep_trial(&spec)?,
        LinkArg::Udp => run_udp(&spec, args)?,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report)?;
    }
    match &report.failure {
        None => Ok(()),
        Some(f) => bail!("trial {} place {} failed: {f}", report.scene, report.place),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_names_are_the_command_line_values() {
        for link in LinkArg::value_variants() {
            let value = link.to_possible_value().expect("every link is a value");
            assert_eq!(link.name(), value.get_name());
        }
    }
}
