//! The simulated hand behind the bridge's UDP protocol, in real time (`dorsal hand-sim`): a
//! stand-in for the Michelangelo and its vendor bridge (facts.md "Prosthesis link").
//!
//! One thread owns a [`SimHand`] and a socket bound to `bind_ip:command_port`. It takes commands
//! there (velocity and position; malformed datagrams are counted and dropped, never acted on),
//! steps the hand on the monotonic clock, and sends a 35-byte state to `host:state_port` at
//! `rate_hz` (100 Hz). The hand's 100 ms watchdog stops it when the commands stop. EMG channels 0
//! and 1 come from an attached [`EmgSimulator`] at a fixed activation (rest by default).

use std::io::ErrorKind;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use dorsal_core::rng::SeededRng;
use dorsal_core::time::{Clock, MonotonicClock};
use serde::{Deserialize, Serialize};

use super::link::LinkError;
use super::sim_hand::{ContactModel, SimHand, SimHandParams, SimHandTruth};
use super::wire::{HandCommand, decode_command};
use super::{DEFAULT_COMMAND_PORT, DEFAULT_STATE_PORT};
use crate::emg::{EmgActivation, EmgSimParams, EmgSimulator};

/// Shortest socket wait, so that a deadline just reached never becomes a zero (invalid) timeout.
const MIN_WAIT: Duration = Duration::from_micros(100);
/// Receive buffer, bytes (see the UDP link).
const RECV_BUF_LEN: usize = 1500;
/// Highest state rate the server accepts, Hz: the hand model ticks at 100 Hz; more than ten
/// states per tick is only load.
const MAX_RATE_HZ: f64 = 1000.0;

/// Configuration of the simulated hand server.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandSimServerConfig {
    /// Where the states go: `host:state_port`. Default 127.0.0.1 (facts.md).
    pub host: IpAddr,
    /// Local address the command socket binds. Default 127.0.0.1.
    pub bind_ip: IpAddr,
    /// Port the states are sent to. Default 8052 (facts.md).
    pub state_port: u16,
    /// Port commands are taken on. Default 8051 (facts.md); 0 picks a free port
    /// ([`HandSimServer::command_port`] tells which).
    pub command_port: u16,
    /// State rate, Hz. Default 100 Hz (paper 2.1).
    pub rate_hz: f64,
    /// Width of the object part between the fingers, millimetres; `None` = nothing to grasp.
    /// Default `None`.
    pub object_width_mm: Option<f32>,
    /// Contact stiffness, N/mm. Default [`ContactModel::default`]'s.
    pub contact_stiffness_n_per_mm: f32,
    /// The simulated hand. Default [`SimHandParams::default`].
    pub hand: SimHandParams,
    /// The EMG simulator; `None` = EMG channels read 0. Default `Some(EmgSimParams::default())`.
    pub emg: Option<EmgSimParams>,
    /// The constant muscle activation the EMG simulator sees. Default rest.
    pub emg_activation: EmgActivation,
    /// Seed of the EMG noise. Default 0.
    pub seed: u64,
}

impl Default for HandSimServerConfig {
    fn default() -> Self {
        Self {
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            bind_ip: IpAddr::V4(Ipv4Addr::LOCALHOST),
            state_port: DEFAULT_STATE_PORT,
            command_port: DEFAULT_COMMAND_PORT,
            rate_hz: 100.0,
            object_width_mm: None,
            contact_stiffness_n_per_mm: ContactModel::default().stiffness_n_per_mm,
            hand: SimHandParams::default(),
            emg: Some(EmgSimParams::default()),
            emg_activation: EmgActivation::REST,
            seed: 0,
        }
    }
}

/// Server counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ServerStats {
    /// Valid commands received.
    pub commands_received: u64,
    /// Datagrams dropped as malformed.
    pub malformed: u64,
    /// States sent.
    pub states_sent: u64,
    /// States that failed to send.
    pub send_errors: u64,
}

#[derive(Debug, Default)]
struct Shared {
    commands_received: AtomicU64,
    malformed: AtomicU64,
    states_sent: AtomicU64,
    send_errors: AtomicU64,
    truth: Mutex<Option<SimHandTruth>>,
}

/// A running simulated hand server. Dropping it stops the thread and waits for it.
#[derive(Debug)]
pub struct HandSimServer {
    command_port: u16,
    state_addr: SocketAddr,
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Result<(), LinkError>>>,
}

fn build_hand(config: &HandSimServerConfig) -> Result<SimHand, LinkError> {
    let mut hand = SimHand::new(config.hand)?;
    hand.set_contact(ContactModel {
        object_width_mm: config.object_width_mm,
        stiffness_n_per_mm: config.contact_stiffness_n_per_mm,
    })?;
    if let Some(params) = config.emg {
        hand.attach_emg(EmgSimulator::new(params, SeededRng::new(config.seed))?);
        hand.set_activation(config.emg_activation);
    }
    Ok(hand)
}

impl HandSimServer {
    /// Binds the command socket and starts the server thread; it runs until [`HandSimServer::stop`]
    /// or drop.
    pub fn start(config: HandSimServerConfig) -> Result<Self, LinkError> {
        Self::start_with_stop(config, Arc::new(AtomicBool::new(false)))
    }

    /// As [`HandSimServer::start`], also stopping when `stop` becomes true.
    pub fn start_with_stop(config: HandSimServerConfig, stop: Arc<AtomicBool>) -> Result<Self, LinkError> {
        if !(config.rate_hz.is_finite() && config.rate_hz > 0.0 && config.rate_hz <= MAX_RATE_HZ) {
            return Err(LinkError::Config {
                field: "rate_hz",
                reason: format!("{} must lie in (0, {MAX_RATE_HZ}] Hz", config.rate_hz),
            });
        }
        if config.state_port == 0 {
            return Err(LinkError::Config { field: "state_port", reason: "must not be 0".into() });
        }
        let hand = build_hand(&config)?;
        let addr = SocketAddr::new(config.bind_ip, config.command_port);
        let socket = UdpSocket::bind(addr).map_err(|source| LinkError::Bind { addr, source })?;
        let command_port =
            socket.local_addr().map_err(|source| LinkError::Socket { what: "local address", source })?.port();
        let state_addr = SocketAddr::new(config.host, config.state_port);
        let shared = Arc::new(Shared::default());
        let period = Duration::from_secs_f64(1.0 / config.rate_hz);
        let thread = {
            let (stop, shared) = (Arc::clone(&stop), Arc::clone(&shared));
            std::thread::Builder::new()
                .name("dorsal-hand-sim".into())
                .spawn(move || serve(socket, hand, state_addr, period, &stop, &shared))
                .map_err(|e| LinkError::Thread(e.to_string()))?
        };
        Ok(Self { command_port, state_addr, stop, shared, thread: Some(thread) })
    }

    /// The port commands are taken on.
    pub fn command_port(&self) -> u16 {
        self.command_port
    }

    /// Where the states go.
    pub fn state_addr(&self) -> SocketAddr {
        self.state_addr
    }

    /// The counters so far.
    pub fn stats(&self) -> ServerStats {
        let s = &self.shared;
        ServerStats {
            commands_received: s.commands_received.load(Ordering::Relaxed),
            malformed: s.malformed.load(Ordering::Relaxed),
            states_sent: s.states_sent.load(Ordering::Relaxed),
            send_errors: s.send_errors.load(Ordering::Relaxed),
        }
    }

    /// The simulated hand's unquantised state at the last state sent.
    pub fn truth(&self) -> Option<SimHandTruth> {
        self.shared.truth.lock().ok().and_then(|g| *g)
    }

    /// True while the server thread runs.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the thread and waits for it; returns its error if it failed.
    pub fn stop(mut self) -> Result<(), LinkError> {
        self.stop.store(true, Ordering::Release);
        self.join_thread()
    }

    /// Waits until the thread ends (when the stop flag given to
    /// [`HandSimServer::start_with_stop`] is set, or on a socket error).
    pub fn join(mut self) -> Result<(), LinkError> {
        self.join_thread()
    }

    fn join_thread(&mut self) -> Result<(), LinkError> {
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| LinkError::Thread("the server thread panicked".into()))?,
            None => Ok(()),
        }
    }
}

impl Drop for HandSimServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        // An error here has no one to go to; `stop` reports it.
        let _ = self.join_thread();
    }
}

/// Runs the simulated hand server until `stop` becomes true (the `dorsal hand-sim` command).
pub fn run_hand_sim_server(config: HandSimServerConfig, stop: Arc<AtomicBool>) -> Result<(), LinkError> {
    HandSimServer::start_with_stop(config, stop)?.join()
}

fn serve(
    socket: UdpSocket,
    mut hand: SimHand,
    state_addr: SocketAddr,
    period: Duration,
    stop: &AtomicBool,
    shared: &Shared,
) -> Result<(), LinkError> {
    let clock = MonotonicClock::new();
    let layout = hand.params().wire.layout;
    let mut buf = vec![0u8; RECV_BUF_LEN];
    let mut pending: Option<HandCommand> = None;
    let mut next = Instant::now();
    while !stop.load(Ordering::Acquire) {
        let now_i = Instant::now();
        if now_i >= next {
            hand.step(clock.now(), pending.take().as_ref());
            let sent = hand.datagram().encode(&layout).ok().and_then(|b| socket.send_to(&b, state_addr).ok());
            let counter = if sent.is_some() { &shared.states_sent } else { &shared.send_errors };
            counter.fetch_add(1, Ordering::Relaxed);
            if let Ok(mut g) = shared.truth.lock() {
                *g = Some(hand.truth());
            }
            next += period;
            if next <= now_i {
                // Fell behind (a stalled machine): resume the rhythm from now, no burst.
                next = now_i + period;
            }
            continue;
        }
        socket
            .set_read_timeout(Some((next - now_i).max(MIN_WAIT)))
            .map_err(|source| LinkError::Socket { what: "set read timeout", source })?;
        match socket.recv_from(&mut buf) {
            Ok((n, _from)) => match decode_command(&buf[..n], clock.now()) {
                Ok(cmd) => {
                    pending = Some(cmd);
                    shared.commands_received.fetch_add(1, Ordering::Relaxed);
                }
                Err(_) => {
                    shared.malformed.fetch_add(1, Ordering::Relaxed);
                }
            },
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock
                        | ErrorKind::TimedOut
                        | ErrorKind::Interrupted
                        | ErrorKind::ConnectionRefused
                        | ErrorKind::ConnectionReset
                ) => {}
            Err(source) => return Err(LinkError::Socket { what: "receive commands", source }),
        }
    }
    Ok(())
}
