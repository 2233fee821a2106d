//! The hand on the other side of the loop: the simulated hand in-process, or a `dorsal hand-sim`
//! process (or the real bridge) over UDP. Both take velocity commands and give states through
//! [`HandLink`]; both also take the simulated world's physics ([`SimControl`]: the object
//! between the fingers and the user's muscle activations), in-process directly, over UDP as
//! simulation-control datagrams on the hand-sim's sim port
//! ([`dorsal_drivers::hand::server::SimControlDatagram`]). The EMG then comes back in the hand's
//! state, as on the real hand.

use std::net::{SocketAddr, UdpSocket};

use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;
use dorsal_drivers::emg::{EmgSimParams, EmgSimulator};
use dorsal_drivers::hand::server::SimControlDatagram;
use dorsal_drivers::hand::{
    ContactModel, HandLink, LinkError, SimHand, SimHandLink, SimHandLinkParams, SimHandParams, UdpBridgeLink,
};

use super::messages::SimControl;

/// Noise stream of the in-process hand's EMG simulator (forked from the trial seed).
pub const EMG_NOISE_STREAM: u64 = 0x0045_4d47;

/// The simulated hand in-process.
#[derive(Debug)]
pub struct InProcessHand {
    link: SimHandLink,
    last_width: Option<Option<f32>>,
}

/// A hand over UDP, with the simulation-control socket of a `dorsal hand-sim` process.
#[derive(Debug)]
pub struct UdpHand {
    link: UdpBridgeLink,
    sim: Option<(UdpSocket, SocketAddr)>,
    sim_errors: u64,
}

/// The hand the control stage talks to.
#[derive(Debug)]
pub enum HandBackend {
    /// In-process simulated hand, stepped with the loop's clock.
    InProcess(Box<InProcessHand>),
    /// Over UDP (a hand-sim process in real time).
    Udp(Box<UdpHand>),
}

impl HandBackend {
    /// An in-process simulated hand with an EMG simulator drawing noise from `seed`'s
    /// [`EMG_NOISE_STREAM`] fork.
    pub fn in_process(hand: SimHandParams, emg: EmgSimParams, seed: u64) -> Result<Self, LinkError> {
        let mut sim = SimHand::new(hand)?;
        sim.attach_emg(EmgSimulator::new(emg, SeededRng::new(seed).fork(EMG_NOISE_STREAM))?);
        let link = SimHandLink::new(sim, SimHandLinkParams::default())?;
        Ok(Self::InProcess(Box::new(InProcessHand { link, last_width: None })))
    }

    /// A UDP link; `sim_addr` is the hand-sim's simulation-control socket (`None` for a real
    /// hand, whose physics needs no help).
    pub fn udp(link: UdpBridgeLink, sim_addr: Option<SocketAddr>) -> Result<Self, LinkError> {
        let sim = match sim_addr {
            Some(addr) => {
                let local = SocketAddr::new(link.config().bind_ip, 0);
                let s = UdpSocket::bind(local).map_err(|source| LinkError::Bind { addr: local, source })?;
                Some((s, addr))
            }
            None => None,
        };
        Ok(Self::Udp(Box::new(UdpHand { link, sim, sim_errors: 0 })))
    }

    /// Steps an in-process hand to `now` (delivering the newest command); nothing over UDP.
    pub fn advance(&mut self, now: Timestamp) {
        if let Self::InProcess(h) = self {
            h.link.advance(now);
        }
    }

    /// Hands the world's physics to the hand. Over UDP a send error is counted
    /// ([`HandBackend::sim_errors`]) and the datagram lost; the next one repeats the state.
    pub fn apply_sim(&mut self, sim: &SimControl) {
        match self {
            Self::InProcess(h) => {
                let hand = h.link.hand_mut();
                hand.set_activation(sim.activation);
                if h.last_width != Some(sim.object_width_mm) {
                    let contact =
                        ContactModel { object_width_mm: sim.object_width_mm, ..ContactModel::default() };
                    // A width the hand refuses (not finite, not positive) leaves no object.
                    let applied =
                        hand.set_contact(contact).or_else(|_| hand.set_contact(ContactModel::default()));
                    if applied.is_ok() {
                        h.last_width = Some(sim.object_width_mm);
                    }
                }
            }
            Self::Udp(h) => {
                if let Some((socket, addr)) = &h.sim {
                    let d = SimControlDatagram {
                        object_width_mm: sim.object_width_mm,
                        activation: sim.activation,
                    };
                    let sent = d.encode().ok().and_then(|b| socket.send_to(&b, *addr).ok());
                    if sent.is_none() {
                        h.sim_errors += 1;
                    }
                }
            }
        }
    }

    /// The link.
    pub fn link(&mut self) -> &mut dyn HandLink {
        match self {
            Self::InProcess(h) => &mut h.link,
            Self::Udp(h) => &mut h.link,
        }
    }

    /// The link, read-only.
    pub fn link_ref(&self) -> &dyn HandLink {
        match self {
            Self::InProcess(h) => &h.link,
            Self::Udp(h) => &h.link,
        }
    }

    /// The simulated hand's true (unquantised) wrist angle, in-process only.
    pub fn true_wrist_rad(&self) -> Option<f32> {
        match self {
            Self::InProcess(h) => Some(h.link.hand().truth().wrist_rad),
            Self::Udp(_) => None,
        }
    }

    /// Cuts or restores an in-process link (a simulated radio loss); false over UDP.
    pub fn set_link_cut(&mut self, cut: bool) -> bool {
        match self {
            Self::InProcess(h) => {
                h.link.set_link_cut(cut);
                true
            }
            Self::Udp(_) => false,
        }
    }

    /// Simulation-control datagrams that could not be sent.
    pub fn sim_errors(&self) -> u64 {
        match self {
            Self::InProcess(_) => 0,
            Self::Udp(h) => h.sim_errors,
        }
    }
}
