//! The simulated hand behind the bridge's UDP protocol, in real time (`dorsal hand-sim`): a
//! stand-in for the Michelangelo and its vendor bridge (facts.md "Prosthesis link").
//!
//! One thread owns a [`SimHand`] and a socket bound to `bind_ip:command_port`. It takes commands
//! there (velocity and position; malformed datagrams are counted and dropped, never acted on),
//! steps the hand on the monotonic clock, and sends a 35-byte state to `host:state_port` at
//! `rate_hz` (100 Hz). The hand's 100 ms watchdog stops it when the commands stop. EMG channels 0
//! and 1 come from an attached [`EmgSimulator`] at a fixed activation (rest by default).
//!
//! ## Simulation control (not part of the Michelangelo protocol)
//! With [`HandSimServerConfig::sim_port`] set, a second socket on `bind_ip:sim_port` (8053 by
//! convention, [`DEFAULT_SIM_PORT`]) takes [`SimControlDatagram`]s from the simulated world. They
//! stand for physics the real hand gets from the real world: the width of the object between the
//! fingers (the hand's [`ContactModel`]) and the user's two muscle activations (which the
//! attached EMG simulator turns into the EMG channels of the state datagram, so that the EMG
//! reaches the controller exactly as on the real hand). The 12-byte datagram, little endian:
//!
//! | bytes | field |
//! |---|---|
//! | 0-3 | magic `DSIM` |
//! | 4 | version, 1 |
//! | 5 | flags: bit 0 = an object is between the fingers (bits 1-7 must be 0) |
//! | 6-7 | object width, u16, 0.1 mm units (must be > 0 when bit 0 is set, 0 otherwise) |
//! | 8-9 | flexor activation, u16, 1/10000 of a maximum contraction (0-10000) |
//! | 10-11 | extensor activation, u16, same units |
//!
//! A datagram of another length, magic, version or with out-of-range fields is counted in
//! [`ServerStats::sim_malformed`] and dropped, never acted on. The object width is applied only
//! when it differs from the last one received, so that repeating it does not reset the contact
//! (the hand drops a released object by itself).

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
/// Most simulation-control datagrams one loop pass drains (a flood cannot stall the hand).
const MAX_SIM_DRAIN: usize = 100;

/// Conventional port of the simulation-control socket (the bridge uses 8051 and 8052).
pub const DEFAULT_SIM_PORT: u16 = 8053;

/// A simulation-control datagram (see the module docs): physics for the simulated hand.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SimControlDatagram {
    /// Width of the object between the fingers, millimetres (0.1 mm resolution, at most
    /// 6553.5 mm); `None` = nothing to grasp.
    pub object_width_mm: Option<f32>,
    /// The user's muscle activations (1/10000 resolution).
    pub activation: EmgActivation,
}

/// Why a simulation-control datagram was refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("simulation-control datagram: {0}")]
pub struct SimControlError(pub String);

impl SimControlDatagram {
    /// Length in bytes.
    pub const LEN: usize = 12;
    /// The magic bytes.
    pub const MAGIC: [u8; 4] = *b"DSIM";
    /// The format version.
    pub const VERSION: u8 = 1;
    /// Activation units per maximum contraction.
    const ACTIVATION_SCALE: f32 = 10_000.0;
    /// Width units per millimetre.
    const WIDTH_PER_MM: f32 = 10.0;

    /// Encodes; a width that is not finite and positive is an error, activations are clamped to
    /// `[0, 1]`.
    pub fn encode(&self) -> Result<[u8; Self::LEN], SimControlError> {
        let mut b = [0u8; Self::LEN];
        b[..4].copy_from_slice(&Self::MAGIC);
        b[4] = Self::VERSION;
        if let Some(w) = self.object_width_mm {
            let units = (w * Self::WIDTH_PER_MM).round();
            if !(w.is_finite() && units >= 1.0 && units <= f32::from(u16::MAX)) {
                return Err(SimControlError(format!("object width {w} mm is outside 0.1..6553.5 mm")));
            }
            b[5] = 1;
            b[6..8].copy_from_slice(&(units as u16).to_le_bytes());
        }
        let a = self.activation.clamped();
        let level = |v: f32| ((v * Self::ACTIVATION_SCALE).round() as u16).to_le_bytes();
        b[8..10].copy_from_slice(&level(a.flexor));
        b[10..12].copy_from_slice(&level(a.extensor));
        Ok(b)
    }

    /// Decodes, refusing anything but a well-formed datagram.
    pub fn decode(bytes: &[u8]) -> Result<Self, SimControlError> {
        if bytes.len() != Self::LEN {
            return Err(SimControlError(format!("{} bytes, {} expected", bytes.len(), Self::LEN)));
        }
        if bytes[..4] != Self::MAGIC {
            return Err(SimControlError("bad magic".into()));
        }
        if bytes[4] != Self::VERSION {
            return Err(SimControlError(format!("version {}, {} expected", bytes[4], Self::VERSION)));
        }
        let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
        let width = u16_at(6);
        let object_width_mm = match bytes[5] {
            0 if width == 0 => None,
            1 if width > 0 => Some(f32::from(width) / Self::WIDTH_PER_MM),
            f => return Err(SimControlError(format!("flags {f:#04x} with width {width}"))),
        };
        let level = |i: usize| {
            let v = u16_at(i);
            if f32::from(v) <= Self::ACTIVATION_SCALE {
                Ok(f32::from(v) / Self::ACTIVATION_SCALE)
            } else {
                Err(SimControlError(format!("activation {v} above {}", Self::ACTIVATION_SCALE)))
            }
        };
        Ok(Self { object_width_mm, activation: EmgActivation::new(level(8)?, level(10)?) })
    }
}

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
    /// Port of the simulation-control socket (see the module docs); `None` = no such socket.
    /// Default `None`; [`DEFAULT_SIM_PORT`] (8053) by convention, 0 picks a free port
    /// ([`HandSimServer::sim_port`] tells which).
    pub sim_port: Option<u16>,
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
            sim_port: None,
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
    /// Valid simulation-control datagrams received.
    pub sim_received: u64,
    /// Simulation-control datagrams dropped as malformed.
    pub sim_malformed: u64,
}

#[derive(Debug, Default)]
struct Shared {
    commands_received: AtomicU64,
    malformed: AtomicU64,
    states_sent: AtomicU64,
    send_errors: AtomicU64,
    sim_received: AtomicU64,
    sim_malformed: AtomicU64,
    truth: Mutex<Option<SimHandTruth>>,
}

/// A running simulated hand server. Dropping it stops the thread and waits for it.
#[derive(Debug)]
pub struct HandSimServer {
    command_port: u16,
    sim_port: Option<u16>,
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
        let sim_socket = match config.sim_port {
            Some(port) => {
                let addr = SocketAddr::new(config.bind_ip, port);
                let s = UdpSocket::bind(addr).map_err(|source| LinkError::Bind { addr, source })?;
                s.set_nonblocking(true)
                    .map_err(|source| LinkError::Socket { what: "set non-blocking", source })?;
                Some(s)
            }
            None => None,
        };
        let sim_port = match &sim_socket {
            Some(s) => Some(
                s.local_addr().map_err(|source| LinkError::Socket { what: "local address", source })?.port(),
            ),
            None => None,
        };
        let state_addr = SocketAddr::new(config.host, config.state_port);
        let shared = Arc::new(Shared::default());
        let period = Duration::from_secs_f64(1.0 / config.rate_hz);
        let stiffness = config.contact_stiffness_n_per_mm;
        let thread = {
            let (stop, shared) = (Arc::clone(&stop), Arc::clone(&shared));
            std::thread::Builder::new()
                .name("dorsal-hand-sim".into())
                .spawn(move || {
                    let sim = sim_socket.map(|socket| SimChannel { socket, stiffness, last_width: None });
                    serve(socket, sim, hand, state_addr, period, &stop, &shared)
                })
                .map_err(|e| LinkError::Thread(e.to_string()))?
        };
        Ok(Self { command_port, sim_port, state_addr, stop, shared, thread: Some(thread) })
    }

    /// The port commands are taken on.
    pub fn command_port(&self) -> u16 {
        self.command_port
    }

    /// The port simulation-control datagrams are taken on, if the socket is open.
    pub fn sim_port(&self) -> Option<u16> {
        self.sim_port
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
            sim_received: s.sim_received.load(Ordering::Relaxed),
            sim_malformed: s.sim_malformed.load(Ordering::Relaxed),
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

/// The simulation-control socket and what it last applied.
struct SimChannel {
    socket: UdpSocket,
    stiffness: f32,
    last_width: Option<f32>,
}

impl SimChannel {
    /// Drains the socket and applies every well-formed datagram to the hand.
    fn drain(&mut self, hand: &mut SimHand, buf: &mut [u8], shared: &Shared) {
        for _ in 0..MAX_SIM_DRAIN {
            match self.socket.recv_from(buf) {
                Ok((n, _from)) => match SimControlDatagram::decode(&buf[..n]) {
                    Ok(d) => {
                        hand.set_activation(d.activation);
                        if d.object_width_mm != self.last_width {
                            let contact = ContactModel {
                                object_width_mm: d.object_width_mm,
                                stiffness_n_per_mm: self.stiffness,
                            };
                            // The width was validated by `decode` and the stiffness at start.
                            if hand.set_contact(contact).is_ok() {
                                self.last_width = d.object_width_mm;
                            }
                        }
                        shared.sim_received.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(_) => {
                        shared.sim_malformed.fetch_add(1, Ordering::Relaxed);
                    }
                },
                // Nothing more to read, or an ICMP report / signal: not a datagram.
                Err(_) => break,
            }
        }
    }
}

fn serve(
    socket: UdpSocket,
    mut sim: Option<SimChannel>,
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
        if let Some(sim) = sim.as_mut() {
            sim.drain(&mut hand, &mut buf, shared);
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand::WireParams;
    use crate::hand::wire::decode_state;
    use dorsal_core::time::Timestamp;

    #[test]
    fn sim_control_round_trips_and_refuses_malformed_datagrams() {
        let d = SimControlDatagram { object_width_mm: Some(53.0), activation: EmgActivation::new(0.25, 0.6) };
        let b = d.encode().expect("valid");
        assert_eq!(&b[..5], b"DSIM\x01");
        let back = SimControlDatagram::decode(&b).expect("decodes");
        assert_eq!(back.object_width_mm, Some(53.0));
        assert!(
            (back.activation.flexor - 0.25).abs() < 1e-4 && (back.activation.extensor - 0.6).abs() < 1e-4
        );
        let none = SimControlDatagram { object_width_mm: None, activation: EmgActivation::REST };
        assert_eq!(SimControlDatagram::decode(&none.encode().expect("valid")).expect("decodes"), none);
        assert!(SimControlDatagram { object_width_mm: Some(f32::NAN), ..none }.encode().is_err());
        assert!(SimControlDatagram { object_width_mm: Some(0.0), ..none }.encode().is_err());
        let mut bad = b;
        bad[0] = b'X';
        assert!(SimControlDatagram::decode(&bad).unwrap_err().0.contains("magic"));
        let mut bad = b;
        bad[4] = 2;
        assert!(SimControlDatagram::decode(&bad).unwrap_err().0.contains("version"));
        let mut bad = b;
        bad[5] = 0; // width given but the flag says no object
        assert!(SimControlDatagram::decode(&bad).is_err());
        let mut bad = b;
        bad[10..12].copy_from_slice(&10_001u16.to_le_bytes());
        assert!(SimControlDatagram::decode(&bad).unwrap_err().0.contains("activation"));
        assert!(SimControlDatagram::decode(&b[..11]).unwrap_err().0.contains("11 bytes"));
    }

    #[test]
    fn the_sim_port_sets_the_emg_and_counts_garbage() {
        let states = UdpSocket::bind("127.0.0.1:0").expect("a free port");
        states.set_read_timeout(Some(Duration::from_millis(50))).expect("timeout");
        let state_port = states.local_addr().expect("bound").port();
        let config =
            HandSimServerConfig { state_port, command_port: 0, sim_port: Some(0), ..Default::default() };
        let server = HandSimServer::start(config).expect("starts");
        let sim_addr =
            SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), server.sim_port().expect("sim socket"));
        let sender = UdpSocket::bind("127.0.0.1:0").expect("a free port");
        sender.send_to(b"not a sim datagram", sim_addr).expect("sent");
        let strong = SimControlDatagram { object_width_mm: None, activation: EmgActivation::new(0.0, 1.0) };
        let bytes = strong.encode().expect("valid");
        let wire = WireParams::default();
        let mut buf = [0u8; 64];
        let start = Instant::now();
        let mut extensor = 0u16;
        while start.elapsed() < Duration::from_secs(3) && extensor < 300 {
            sender.send_to(&bytes, sim_addr).expect("sent");
            if let Ok((n, _)) = states.recv_from(&mut buf)
                && let Ok(s) = decode_state(&buf[..n], &wire, Timestamp::ZERO)
            {
                extensor = s.emg_counts[1];
            }
        }
        assert!(extensor >= 300, "a full extension reads about 640 counts, got {extensor}");
        let stats = server.stats();
        assert_eq!(stats.sim_malformed, 1);
        assert!(stats.sim_received >= 1);
        server.stop().expect("stops cleanly");
    }
}
