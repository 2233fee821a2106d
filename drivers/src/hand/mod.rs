//! The Michelangelo hand (paper 2.1): the bridge's UDP wire format, a simulated hand, and the
//! link the controller talks through.
//!
//! - [`wire`]: the 35-byte state datagram and the velocity and position commands (facts.md,
//!   robin `hand_michelangelo.h`).
//! - [`sim_hand`]: the simulated hand, stepped with explicit time.
//! - [`link`]: the [`HandLink`] trait the controller uses, its statistics and errors, and
//!   [`SimHandLink`], the in-process simulated hand behind that trait.
//! - [`udp`]: [`UdpBridgeLink`], the real link: commands to the vendor bridge on port 8051,
//!   states from it on port 8052.
//! - [`server`]: the simulated hand behind the same UDP protocol, in real time on its own thread
//!   (`dorsal hand-sim`).
//!
//! Safety rules shared by all of them: the hand stops when no command arrived for 100 ms; no
//! state for 100 ms is a link loss (`link_up = false`); malformed datagrams are counted and
//! dropped, never acted on.

pub mod link;
pub mod server;
pub mod sim_hand;
pub mod udp;
pub mod wire;

pub use link::{HandLink, LinkError, LinkStats, SimHandLink, SimHandLinkParams};
pub use server::{HandSimServer, HandSimServerConfig, ServerStats, run_hand_sim_server};
pub use sim_hand::{ContactModel, GripStatus, SimHand, SimHandError, SimHandParams, SimHandTruth};
pub use udp::{UdpBridgeConfig, UdpBridgeLink};
pub use wire::{HandCommand, PositionCommand, StateDatagram, StateLayout, WireError, WireParams};

/// Default port the bridge sends states to (facts.md, robin).
pub const DEFAULT_STATE_PORT: u16 = 8052;
/// Default port the bridge takes commands on (facts.md, robin).
pub const DEFAULT_COMMAND_PORT: u16 = 8051;
/// Default time without a state after which the link counts as lost, seconds (ten missed states
/// at 100 Hz; the same 100 ms as the hand's command watchdog).
pub const DEFAULT_LINK_TIMEOUT_SECS: f64 = 0.1;
