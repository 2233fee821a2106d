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
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use dorsal_app::runtime::hand_backend::HandBackend;
use dorsal_app::runtime::perception_thread::PerceptionSource;
use dorsal_app::runtime::trial::{TrialParams, TrialReport, TrialSpec, run_lockstep_trial, run_realtime_trial};
use dorsal_core::time::{Clock, MonotonicClock};
use dorsal_drivers::hand::{HandLink, UdpBridgeConfig, UdpBridgeLink};
use dorsal_drivers::sim::SceneId;

/// How long to listen for an already running hand-sim before starting one, seconds (it sends
/// 100 states a second).
const PROBE_SECS: f64 = 0.3;
/// How long a started hand-sim may take to send its first state, seconds.
const FIRST_STATE_SECS: f64 = 10.0;
/// How often to look for the first state: half the hand-sim's 10 ms state period.
const STATE_POLL: Duration = Duration::from_millis(5);

/// The hand link of a trial.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LinkArg {
    /// The simulated hand in-process, lockstep.
    Sim,
    /// A `dorsal hand-sim` process over UDP, real time.
    Udp,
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

/// A started hand-sim process, killed on drop.
struct HandSimProcess {
    child: Child,
}

impl Drop for HandSimProcess {
    fn drop(&mut self) {
        // Closing its stdin stops it; kill it too in case it is stuck.
        drop(self.child.stdin.take());
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> Result<u16> {
    let s = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).context("cannot bind a free UDP port")?;
    Ok(s.local_addr()?.port())
}

fn spawn_hand_sim(state_port: u16, command_port: u16, sim_port: u16, seed: u64) -> Result<HandSimProcess> {
    let exe = std::env::current_exe().context("cannot find the dorsal executable")?;
    let child = Command::new(exe)
        .args(["hand-sim", "--stop-on-stdin-eof"])
        .args(["--state-port", &state_port.to_string()])
        .args(["--command-port", &command_port.to_string()])
        .args(["--sim-port", &sim_port.to_string()])
        .args(["--seed", &seed.to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start dorsal hand-sim")?;
    Ok(HandSimProcess { child })
}

/// Polls `link` until a state arrives or `secs` pass.
fn wait_for_state(link: &mut UdpBridgeLink, secs: f64) -> bool {
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < secs {
        if link.poll_state().is_some() {
            return true;
        }
        std::thread::sleep(STATE_POLL);
    }
    false
}

fn run_udp(spec: &TrialSpec, args: &TrialArgs) -> Result<TrialReport> {
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let explicit = match (args.state_port, args.command_port, args.sim_port) {
        (Some(s), Some(c), Some(m)) => Some((s, c, m)),
        (None, None, None) => None,
        _ => bail!("--state-port, --command-port and --sim-port go together"),
    };
    let state_port = explicit.map_or(0, |p| p.0);
    let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, state_port))
        .with_context(|| format!("cannot bind the state port {state_port}"))?;
    let state_port = socket.local_addr()?.port();
    let (command_port, sim_port) = match explicit {
        Some((_, c, m)) => (c, m),
        None => (free_port()?, free_port()?),
    };
    let config = UdpBridgeConfig { command_port, state_port, ..UdpBridgeConfig::default() };
    let mut link = UdpBridgeLink::with_socket(config, socket, Arc::clone(&clock))
        .context("cannot open the hand link")?;
    let mut process = None;
    if explicit.is_none() || !wait_for_state(&mut link, PROBE_SECS) {
        process = Some(spawn_hand_sim(state_port, command_port, sim_port, spec.seed)?);
        if !wait_for_state(&mut link, FIRST_STATE_SECS) {
            bail!("dorsal hand-sim sent no state within {FIRST_STATE_SECS} s (state port {state_port})");
        }
    }
    let sim_addr = SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), sim_port);
    let backend =
        HandBackend::udp(link, Some(sim_addr)).context("cannot open the simulation-control socket")?;
    let report = run_realtime_trial(spec, backend, clock, "udp")?;
    drop(process);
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
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report)?;
    }
    match &report.failure {
        None => Ok(()),
        Some(f) => bail!("trial {} place {} failed: {f}", report.scene, report.place),
    }
}
