//! The real hand link: UDP to the Michelangelo vendor bridge (facts.md "Prosthesis link": the
//! bridge sends 35-byte states to port 8052 and takes commands on port 8051, on 127.0.0.1).
//!
//! One non-blocking socket bound to `bind_ip:state_port` receives the states and sends the
//! commands to `host:command_port`. Every poll drains the socket and keeps the newest valid
//! state, stamped with the link's clock at reception (the datagram carries no time). Datagrams
//! from any sender are accepted; malformed ones are counted and dropped.
//!
//! Link loss: a poll that finds no valid state within `link_timeout_secs` (100 ms) sets
//! `link_up = false`. The age is judged at the poll, after draining the socket, so a receiver
//! that did not poll for a while (a stalled control thread) finds the queued states and is not
//! down; the states' own silence is what counts. The link
//! re-binds its socket when asked ([`HandLink::reconnect`]), when a socket error closed it, and,
//! with `auto_reconnect_secs`, every that many seconds while the link is down. Re-binding keeps
//! the port actually bound, so a link opened on port 0 keeps its port.

use std::io::ErrorKind;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::Arc;

use dorsal_core::hand::{HandState, VelocityCommand};
use dorsal_core::time::{Clock, Timestamp};
use serde::{Deserialize, Serialize};

use super::link::{HandLink, LinkError, LinkStats, check_timeout};
use super::wire::{HandCommand, WireParams, decode_state, encode_velocity};
use super::{DEFAULT_COMMAND_PORT, DEFAULT_LINK_TIMEOUT_SECS, DEFAULT_STATE_PORT};

/// Receive buffer, bytes: an Ethernet MTU, so an oversized datagram arrives truncated but still
/// longer than 35 bytes and is rejected as the wrong length.
const RECV_BUF_LEN: usize = 1500;
/// Most datagrams one poll drains (a flood cannot hold the control loop: 1 s of states at 100 Hz
/// ten times over).
const MAX_DRAIN_PER_POLL: usize = 1000;

/// Configuration of [`UdpBridgeLink`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UdpBridgeConfig {
    /// The bridge's address; commands go to `host:command_port`. Default 127.0.0.1 (facts.md).
    pub host: IpAddr,
    /// Local address the state socket binds. Default 127.0.0.1: the bridge runs on the same PC,
    /// and nothing else on the network can then command the hand.
    pub bind_ip: IpAddr,
    /// Local port the states arrive on. Default 8052 (facts.md); 0 picks a free port.
    pub state_port: u16,
    /// The bridge's command port. Default 8051 (facts.md).
    pub command_port: u16,
    /// No state for this long is a link loss, seconds. Default 0.1 s
    /// ([`DEFAULT_LINK_TIMEOUT_SECS`]).
    pub link_timeout_secs: f64,
    /// While the link is down, re-bind the socket this often, seconds; `None` = only when asked.
    /// Default 1 s: own choice, ten times the timeout, so a bridge restart is picked up within a
    /// second without re-binding on every short dropout.
    pub auto_reconnect_secs: Option<f64>,
    /// Wire mapping. Default [`WireParams::default`].
    pub wire: WireParams,
}

impl Default for UdpBridgeConfig {
    fn default() -> Self {
        Self {
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            bind_ip: IpAddr::V4(Ipv4Addr::LOCALHOST),
            state_port: DEFAULT_STATE_PORT,
            command_port: DEFAULT_COMMAND_PORT,
            link_timeout_secs: DEFAULT_LINK_TIMEOUT_SECS,
            auto_reconnect_secs: Some(1.0),
            wire: WireParams::default(),
        }
    }
}

impl UdpBridgeConfig {
    /// Checks the timeouts, the command port and the wire parameters.
    pub fn validate(&self) -> Result<(), LinkError> {
        check_timeout("link_timeout_secs", self.link_timeout_secs)?;
        if let Some(s) = self.auto_reconnect_secs {
            check_timeout("auto_reconnect_secs", s)?;
        }
        if self.command_port == 0 {
            return Err(LinkError::Config { field: "command_port", reason: "must not be 0".into() });
        }
        self.wire.validate()?;
        Ok(())
    }

    /// Where commands go.
    pub fn command_addr(&self) -> SocketAddr {
        SocketAddr::new(self.host, self.command_port)
    }
}

/// The UDP link to the vendor bridge (see the module docs).
pub struct UdpBridgeLink {
    config: UdpBridgeConfig,
    clock: Arc<dyn Clock>,
    socket: Option<UdpSocket>,
    bound_port: u16,
    last_bind_at: Timestamp,
    /// When [`HandLink::poll_state`] last looked at the socket.
    last_poll_at: Option<Timestamp>,
    stats: LinkStats,
    buf: Vec<u8>,
}

impl std::fmt::Debug for UdpBridgeLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UdpBridgeLink")
            .field("config", &self.config)
            .field("bound_port", &self.bound_port)
            .field("connected", &self.socket.is_some())
            .field("stats", &self.stats)
            .finish()
    }
}

fn bind(ip: IpAddr, port: u16) -> Result<UdpSocket, LinkError> {
    let addr = SocketAddr::new(ip, port);
    let socket = UdpSocket::bind(addr).map_err(|source| LinkError::Bind { addr, source })?;
    socket.set_nonblocking(true).map_err(|source| LinkError::Socket { what: "set non-blocking", source })?;
    Ok(socket)
}

impl UdpBridgeLink {
    /// Binds `bind_ip:state_port` and opens the link; time comes from `clock`.
    pub fn connect(config: UdpBridgeConfig, clock: Arc<dyn Clock>) -> Result<Self, LinkError> {
        config.validate()?;
        let socket = bind(config.bind_ip, config.state_port)?;
        Self::with_socket(config, socket, clock)
    }

    /// Opens the link on a socket the caller has already bound (its port becomes the state
    /// port): lets a caller learn the port before starting the other side.
    pub fn with_socket(
        config: UdpBridgeConfig,
        socket: UdpSocket,
        clock: Arc<dyn Clock>,
    ) -> Result<Self, LinkError> {
        config.validate()?;
        socket
            .set_nonblocking(true)
            .map_err(|source| LinkError::Socket { what: "set non-blocking", source })?;
        let local =
            socket.local_addr().map_err(|source| LinkError::Socket { what: "local address", source })?;
        let now = clock.now();
        Ok(Self {
            config: UdpBridgeConfig { bind_ip: local.ip(), state_port: local.port(), ..config },
            clock,
            socket: Some(socket),
            bound_port: local.port(),
            last_bind_at: now,
            last_poll_at: None,
            stats: LinkStats::default(),
            buf: vec![0u8; RECV_BUF_LEN],
        })
    }

    /// The local port states arrive on (the bound one, also when configured as 0).
    pub fn local_state_port(&self) -> u16 {
        self.bound_port
    }

    /// The configuration, with the bound address and port.
    pub fn config(&self) -> &UdpBridgeConfig {
        &self.config
    }

    /// True while a socket is open.
    pub fn is_connected(&self) -> bool {
        self.socket.is_some()
    }

    /// Sends any command (a position command, too).
    pub fn send_command(&mut self, cmd: &HandCommand) -> Result<(), LinkError> {
        let bytes = cmd.encode()?;
        self.send_bytes(&bytes)
    }

    fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        if self.socket.is_none() {
            self.rebind()?;
        }
        let addr = self.config.command_addr();
        let Some(socket) = self.socket.as_ref() else {
            return Err(LinkError::NotConnected);
        };
        match socket.send_to(bytes, addr) {
            Ok(_) => {
                self.stats.sent += 1;
                Ok(())
            }
            // An earlier command bounced (no bridge listening yet): the error is the ICMP
            // report, not this send; try once more.
            Err(e) if matches!(e.kind(), ErrorKind::ConnectionRefused | ErrorKind::ConnectionReset) => {
                match socket.send_to(bytes, addr) {
                    Ok(_) => {
                        self.stats.sent += 1;
                        Ok(())
                    }
                    Err(source) => {
                        self.stats.send_errors += 1;
                        Err(LinkError::Send { addr, source })
                    }
                }
            }
            Err(source) => {
                self.stats.send_errors += 1;
                Err(LinkError::Send { addr, source })
            }
        }
    }

    fn rebind(&mut self) -> Result<(), LinkError> {
        self.socket = None;
        self.last_bind_at = self.clock.now();
        self.stats.reconnects += 1;
        self.socket = Some(bind(self.config.bind_ip, self.bound_port)?);
        Ok(())
    }

    fn link_age_secs(&self, now: Timestamp) -> Option<f64> {
        self.stats.last_state_at.map(|t| now.secs_since(t).max(0.0))
    }

    /// Whether the link is up as of the newest poll: a valid state had arrived within the link
    /// timeout when the socket was last looked at. A receiver that was not polling (a stalled
    /// control thread) finds the states queued when it looks again, so its own stall is not a
    /// loss; a hand that went silent is, at the first poll after the timeout.
    fn up_at_last_poll(&self) -> bool {
        let age = self.last_poll_at.and_then(|p| self.link_age_secs(p));
        self.socket.is_some() && age.is_some_and(|a| a <= self.config.link_timeout_secs)
    }

    fn maybe_auto_reconnect(&mut self, now: Timestamp) {
        let Some(every) = self.config.auto_reconnect_secs else {
            if self.socket.is_none() {
                // A socket error closed it: re-open even without periodic re-binding.
                let _ = self.rebind();
            }
            return;
        };
        let down = self.link_age_secs(now).is_none_or(|a| a > self.config.link_timeout_secs);
        let due = now.secs_since(self.last_bind_at) >= every;
        if (self.socket.is_none() || down) && due {
            // A failed re-bind leaves the socket closed; the next due time retries.
            let _ = self.rebind();
        }
    }
}

impl HandLink for UdpBridgeLink {
    fn send(&mut self, cmd: &VelocityCommand) -> Result<(), LinkError> {
        let bytes = encode_velocity(cmd);
        self.send_bytes(&bytes)
    }

    fn poll_state(&mut self) -> Option<HandState> {
        let now = self.clock.now();
        self.last_poll_at = Some(now);
        let newest = self.drain(now);
        // After the drain: states queued during a stall of this thread count as arrived.
        self.maybe_auto_reconnect(now);
        newest
    }

    fn stats(&self) -> LinkStats {
        LinkStats {
            last_state_age_secs: self.link_age_secs(self.clock.now()),
            link_up: self.up_at_last_poll(),
            ..self.stats
        }
    }

    fn reconnect(&mut self) -> Result<(), LinkError> {
        self.rebind()
    }
}

impl UdpBridgeLink {
    /// Reads every queued datagram; returns the newest valid state.
    fn drain(&mut self, now: Timestamp) -> Option<HandState> {
        let socket = self.socket.as_ref()?;
        let mut newest = None;
        let mut close = false;
        for _ in 0..MAX_DRAIN_PER_POLL {
            match socket.recv_from(&mut self.buf) {
                Ok((n, _from)) => match decode_state(&self.buf[..n], &self.config.wire, now) {
                    Ok(state) => {
                        self.stats.record_state(now);
                        newest = Some(state);
                    }
                    Err(_) => self.stats.malformed += 1,
                },
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                // ICMP reports of earlier sends and signals: not about the state stream.
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::ConnectionRefused | ErrorKind::ConnectionReset | ErrorKind::Interrupted
                    ) => {}
                Err(_) => {
                    close = true;
                    break;
                }
            }
        }
        if close {
            self.socket = None;
        }
        newest
    }
}
