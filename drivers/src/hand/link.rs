//! The hand link: how the controller sends velocity commands and reads the hand's state, whatever
//! is on the other side (paper 2.1: velocity commands and sensor data at 100 Hz over Bluetooth,
//! relayed by the vendor bridge over UDP).
//!
//! [`SimHandLink`] puts the simulated hand behind the trait in-process; the caller advances it
//! with explicit time. [`crate::hand::UdpBridgeLink`] is the real link.

use dorsal_core::hand::{HandState, VelocityCommand};
use dorsal_core::time::Timestamp;
use serde::{Deserialize, Serialize};

use super::DEFAULT_LINK_TIMEOUT_SECS;
use super::sim_hand::{SimHand, SimHandError};
use super::wire::{HandCommand, WireError};
use crate::emg::EmgError;

/// A link to the hand. Non-blocking: `send` and `poll_state` return at once.
pub trait HandLink: Send {
    /// Sends one velocity command. The hand stops by itself when no command arrives for 100 ms,
    /// so the controller must keep sending (at 100 Hz), stop commands included.
    fn send(&mut self, cmd: &VelocityCommand) -> Result<(), LinkError>;

    /// The newest state received since the last call, if any; never blocks. Malformed datagrams
    /// are counted in [`LinkStats::malformed`] and dropped.
    fn poll_state(&mut self) -> Option<HandState>;

    /// Counters and health of the link.
    fn stats(&self) -> LinkStats;

    /// Re-opens the link (re-binds the socket for UDP).
    fn reconnect(&mut self) -> Result<(), LinkError>;
}

/// Counters and health of a link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkStats {
    /// Valid state datagrams received.
    pub packets_received: u64,
    /// Datagrams dropped as malformed (wrong length, impossible values).
    pub malformed: u64,
    /// Commands sent.
    pub sent: u64,
    /// Commands that failed to send.
    pub send_errors: u64,
    /// Times the link was re-opened (asked or automatic).
    pub reconnects: u64,
    /// When the newest valid state arrived.
    pub last_state_at: Option<Timestamp>,
    /// Seconds since then, at the time of the `stats` call.
    pub last_state_age_secs: Option<f64>,
    /// True while a valid state arrived within the link timeout (100 ms by default).
    pub link_up: bool,
    /// The longest silence between two valid states seen so far, seconds (as the receiver saw
    /// it: a stalled receiver counts too). `None` before the second state.
    #[serde(default)]
    pub max_state_gap_secs: Option<f64>,
}

impl LinkStats {
    /// Counts one valid state received at `now`: the counter, the time and the longest gap.
    pub fn record_state(&mut self, now: Timestamp) {
        if let Some(last) = self.last_state_at {
            let gap = now.secs_since(last).max(0.0);
            self.max_state_gap_secs = Some(self.max_state_gap_secs.map_or(gap, |g| g.max(gap)));
        }
        self.packets_received += 1;
        self.last_state_at = Some(now);
    }
}

/// Why a link or the hand server failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The local socket could not be bound.
    #[error("cannot bind UDP socket on {addr}: {source}")]
    Bind {
        /// The address.
        addr: std::net::SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// A datagram could not be sent.
    #[error("cannot send to {addr}: {source}")]
    Send {
        /// The destination.
        addr: std::net::SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// Another socket operation failed.
    #[error("UDP socket, {what}: {source}")]
    Socket {
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// There is no open socket (a re-bind failed); [`HandLink::reconnect`] retries.
    #[error("link is not connected")]
    NotConnected,
    /// A configuration value is invalid.
    #[error("invalid link configuration {field}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A command could not be encoded.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The simulated hand rejected its parameters.
    #[error(transparent)]
    Sim(#[from] SimHandError),
    /// The EMG simulator rejected its parameters.
    #[error(transparent)]
    Emg(#[from] EmgError),
    /// The server thread could not start or panicked.
    #[error("hand simulator thread: {0}")]
    Thread(String),
}

pub(crate) fn check_timeout(field: &'static str, secs: f64) -> Result<(), LinkError> {
    if secs.is_finite() && secs > 0.0 {
        Ok(())
    } else {
        Err(LinkError::Config { field, reason: format!("{secs} must be finite and positive seconds") })
    }
}

/// Parameters of [`SimHandLink`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimHandLinkParams {
    /// No state for this long is a link loss, seconds. Default
    /// [`DEFAULT_LINK_TIMEOUT_SECS`] (100 ms).
    pub link_timeout_secs: f64,
}

impl Default for SimHandLinkParams {
    fn default() -> Self {
        Self { link_timeout_secs: DEFAULT_LINK_TIMEOUT_SECS }
    }
}

/// The simulated hand behind [`HandLink`], in-process. Commands sent are delivered at the next
/// [`SimHandLink::advance`], which steps the hand to the given time and makes its newest state
/// available to [`HandLink::poll_state`]. [`SimHandLink::set_link_cut`] simulates a radio loss:
/// commands and states are then lost, so the hand's watchdog stops it and the link goes down.
#[derive(Debug)]
pub struct SimHandLink {
    hand: SimHand,
    params: SimHandLinkParams,
    pending: Option<HandCommand>,
    newest: Option<HandState>,
    now: Option<Timestamp>,
    last_tick: Option<u64>,
    cut: bool,
    stats: LinkStats,
}

impl SimHandLink {
    /// A link to `hand`.
    pub fn new(hand: SimHand, params: SimHandLinkParams) -> Result<Self, LinkError> {
        check_timeout("link_timeout_secs", params.link_timeout_secs)?;
        Ok(Self {
            hand,
            params,
            pending: None,
            newest: None,
            now: None,
            last_tick: None,
            cut: false,
            stats: LinkStats::default(),
        })
    }

    /// Steps the hand to `now`, delivering the newest command sent since the last advance, and
    /// returns the hand's state (whether or not the link delivers it).
    pub fn advance(&mut self, now: Timestamp) -> HandState {
        let cmd = self.pending.take();
        let state = self.hand.step(now, cmd.as_ref());
        self.now = Some(now);
        let tick = self.hand.ticks();
        let fresh = self.last_tick != Some(tick);
        self.last_tick = Some(tick);
        if fresh && !self.cut {
            self.newest = Some(state);
            self.stats.record_state(now);
        }
        state
    }

    /// Sends any command (a position command, too).
    pub fn send_command(&mut self, cmd: HandCommand) {
        self.stats.sent += 1;
        if !self.cut {
            self.pending = Some(cmd);
        }
    }

    /// Cuts (`true`) or restores the simulated radio link.
    pub fn set_link_cut(&mut self, cut: bool) {
        self.cut = cut;
        if cut {
            self.pending = None;
            self.newest = None;
        }
    }

    /// The simulated hand.
    pub fn hand(&self) -> &SimHand {
        &self.hand
    }

    /// The simulated hand, to place objects or attach the EMG.
    pub fn hand_mut(&mut self) -> &mut SimHand {
        &mut self.hand
    }
}

impl HandLink for SimHandLink {
    fn send(&mut self, cmd: &VelocityCommand) -> Result<(), LinkError> {
        self.send_command(HandCommand::Velocity(*cmd));
        Ok(())
    }

    fn poll_state(&mut self) -> Option<HandState> {
        self.newest.take()
    }

    fn stats(&self) -> LinkStats {
        let age = match (self.now, self.stats.last_state_at) {
            (Some(now), Some(last)) => Some(now.secs_since(last).max(0.0)),
            _ => None,
        };
        LinkStats {
            last_state_age_secs: age,
            link_up: age.is_some_and(|a| a <= self.params.link_timeout_secs),
            ..self.stats
        }
    }

    /// Nothing to re-open in-process; counts the reconnect. A cut link stays cut.
    fn reconnect(&mut self) -> Result<(), LinkError> {
        self.stats.reconnects += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_longest_silence_between_states_is_kept() {
        let mut s = LinkStats::default();
        s.record_state(Timestamp::from_secs(1.0));
        assert_eq!(s.max_state_gap_secs, None, "one state has no gap");
        for t in [1.01, 1.02, 1.17, 1.18] {
            s.record_state(Timestamp::from_secs(t));
        }
        assert_eq!(s.packets_received, 5);
        assert_eq!(s.last_state_at, Some(Timestamp::from_secs(1.18)));
        let gap = s.max_state_gap_secs.expect("a gap");
        assert!((gap - 0.15).abs() < 1e-6, "{gap}");
    }
}
