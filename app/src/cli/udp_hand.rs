//! The UDP hand of `dorsal trial --link udp` and `dorsal experiment --link udp`: a `dorsal
//! hand-sim` process on loopback, reached through the real wire format (issue 4).
//!
//! [`UdpHand::open`] binds the state port once and uses the hand-sim listening on the given
//! ports if one answers, else starts one on free ports (stopped when the [`UdpHand`] is
//! dropped). Each trial gets a fresh [`HandBackend`] on a clone of the same socket
//! ([`UdpHand::backend`]), so one hand serves a whole session and keeps its configuration from
//! one trial to the next, as the real hand does (paper 2.6).

use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use dorsal_app::runtime::hand_backend::HandBackend;
use dorsal_core::time::Clock;
use dorsal_drivers::hand::{HandLink, UdpBridgeConfig, UdpBridgeLink};

/// How long to listen for an already running hand-sim before starting one, seconds (it sends
/// 100 states a second).
const PROBE_SECS: f64 = 0.3;
/// How long a started hand-sim may take to send its first state, seconds.
const FIRST_STATE_SECS: f64 = 10.0;
/// How long a trial's fresh link may wait for a state from the running hand-sim, seconds (ten
/// times its normal 10 ms period would already be a link loss; this only covers a stalled
/// machine between trials).
const NEXT_STATE_SECS: f64 = 2.0;
/// How often to look for a state while waiting: half the hand-sim's 10 ms state period.
const STATE_POLL: Duration = Duration::from_millis(5);

/// Where the hand-sim is, as given on the command line.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UdpPorts {
    /// The port states arrive on.
    pub state: Option<u16>,
    /// The hand-sim's command port.
    pub command: Option<u16>,
    /// The hand-sim's simulation-control port.
    pub sim: Option<u16>,
}

/// A started hand-sim process, stopped on drop.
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

/// A hand-sim reached over UDP (see the module docs).
pub struct UdpHand {
    socket: UdpSocket,
    state_port: u16,
    command_port: u16,
    sim_port: u16,
    link_timeout_secs: f64,
    process: Option<HandSimProcess>,
}

impl UdpHand {
    /// Opens the hand: the running hand-sim at `ports` if all three are given and it answers,
    /// else one started on free ports with `seed`. `link_timeout_secs` is the link-loss rule of
    /// every trial's link.
    pub fn open(ports: UdpPorts, seed: u64, link_timeout_secs: f64, clock: &Arc<dyn Clock>) -> Result<Self> {
        let explicit = match (ports.state, ports.command, ports.sim) {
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
        let mut hand = Self { socket, state_port, command_port, sim_port, link_timeout_secs, process: None };
        let mut link = hand.link(clock)?;
        if explicit.is_none() || !wait_for_state(&mut link, PROBE_SECS) {
            hand.process = Some(spawn_hand_sim(state_port, command_port, sim_port, seed)?);
            if !wait_for_state(&mut link, FIRST_STATE_SECS) {
                bail!("dorsal hand-sim sent no state within {FIRST_STATE_SECS} s (state port {state_port})");
            }
        }
        Ok(hand)
    }

    fn link(&self, clock: &Arc<dyn Clock>) -> Result<UdpBridgeLink> {
        let config = UdpBridgeConfig {
            command_port: self.command_port,
            state_port: self.state_port,
            link_timeout_secs: self.link_timeout_secs,
            ..UdpBridgeConfig::default()
        };
        let socket = self.socket.try_clone().context("cannot share the state socket")?;
        UdpBridgeLink::with_socket(config, socket, Arc::clone(clock)).context("cannot open the hand link")
    }

    /// A backend for one trial: a link on the shared socket that has drained the states queued
    /// since the last trial and seen a fresh one, and the simulation-control socket.
    pub fn backend(&self, clock: &Arc<dyn Clock>) -> Result<HandBackend> {
        let mut link = self.link(clock)?;
        if !wait_for_state(&mut link, NEXT_STATE_SECS) {
            bail!("the hand-sim (state port {}) sent no state within {NEXT_STATE_SECS} s", self.state_port);
        }
        let sim_addr = SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), self.sim_port);
        HandBackend::udp(link, Some(sim_addr)).context("cannot open the simulation-control socket")
    }
}
