//! The control mode state machine (paper 2.2; thresholds from robin, facts.md "Control").
//!
//! ```text
//!             extension command                 grip force >= 5 N
//! Autonomous ------------------> Volitional --------------------> Holding
//!     ^  ^                          |   ^                             |
//!     |  |    opened fully and      |   | (co-contraction cycles      | force gone and
//!     |  +--- kept opening 0.5 s ---+   |  palmar/lateral/rotation    | hand opened
//!     |       (cancel)                  |  in all three)              v
//!     +------------ EMG relaxed ---------------------------------- Released
//!                                                 (force back >= 5 N -> Holding)
//! any mode --stop--> Stopped --stop released--> Holding if an object is held, else Autonomous
//! ```
//!
//! - **Autonomous -> Volitional**: a discrete wrist-extension command
//!   ([`super::emg::EmgDetector`]: extensor above 0.15 for 150 ms with the flexor below the
//!   co-activation threshold, so never a co-contraction). The extension burst that took over is
//!   then ignored until it relaxes, so that taking over does not open the hand. The volitional
//!   DoF starts in the grip the hand is in.
//! - **Volitional**: direct proportional control with the two channels (robin): the flexor
//!   closes, the extensor opens (in the rotation DoF: flexor pronates, extensor supinates), at a
//!   speed proportional to the activation above threshold; the stronger channel wins. A
//!   co-contraction switches the DoF palmar -> lateral -> rotation -> palmar and stops motion
//!   until both channels relax.
//! - **Volitional -> Holding**: grip force >= 5 N (robin's "object held" threshold).
//! - **Holding -> Released**: the force has fallen below `contact_lost_force_n` **and** the hand
//!   opened: its aperture reached `release_open_fraction` of the grip's maximum, or the user has
//!   kept commanding "open" for `release_open_secs` since the contact was lost. A momentary dip
//!   of force while the user holds still does not release. The event carries the moment the
//!   contact was lost: the end of the TAT (paper 2.7: "the loss of contact force").
//! - **Released -> Autonomous**: as soon as both EMG channels are below the contraction
//!   threshold, so that the opening burst is not read as a new takeover (paper 2.2: "the
//!   automatic control is reactivated by opening the hand and releasing the object").
//! - **Volitional -> Autonomous** (cancel; Dorsal's addition so that an accidental takeover can
//!   be undone without grasping anything): the hand is at least `release_open_fraction` open and
//!   the user keeps opening for `release_open_secs`.
//! - **Stopped**: a stop input always wins; on release the machine goes to Holding if the grip
//!   force says an object is held (autonomous control would otherwise move the hand and drop
//!   it), else to Autonomous.

use serde::{Deserialize, Serialize};

use super::emg::{EXTENSOR, EmgActivity, FLEXOR, secs_to_ns};
use crate::hand::{GraspType, HandState};
use crate::time::Timestamp;

/// The control mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Computer vision drives wrist, grasp type and size (the start mode, paper 2.2).
    #[default]
    Autonomous,
    /// The user drives the hand with EMG.
    Volitional,
    /// The user holds an object (grip force above threshold), still under EMG control.
    Holding,
    /// The object has been let go; waiting for the EMG to relax.
    Released,
    /// Stopped by the stop input: zero velocity.
    Stopped,
}

impl Mode {
    /// Lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Autonomous => "autonomous",
            Self::Volitional => "volitional",
            Self::Holding => "holding",
            Self::Released => "released",
            Self::Stopped => "stopped",
        }
    }

    /// True in the modes where the user drives the hand with EMG.
    pub fn is_volitional(self) -> bool {
        matches!(self, Self::Volitional | Self::Holding | Self::Released)
    }
}

/// The degree of freedom EMG drives in volitional control (robin's cycle).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VolitionalDof {
    /// Open / close in palmar grip.
    #[default]
    Palmar,
    /// Open / close in lateral grip.
    Lateral,
    /// Pronate (flexor) / supinate (extensor).
    Rotation,
}

impl VolitionalDof {
    /// The next DoF in the co-contraction cycle.
    pub fn next(self) -> Self {
        match self {
            Self::Palmar => Self::Lateral,
            Self::Lateral => Self::Rotation,
            Self::Rotation => Self::Palmar,
        }
    }

    /// The grip of a grip DoF.
    pub fn grasp(self) -> Option<GraspType> {
        match self {
            Self::Palmar => Some(GraspType::Palmar),
            Self::Lateral => Some(GraspType::Lateral),
            Self::Rotation => None,
        }
    }

    /// The grip DoF of a grasp type.
    pub fn of_grasp(g: GraspType) -> Self {
        match g {
            GraspType::Palmar => Self::Palmar,
            GraspType::Lateral => Self::Lateral,
        }
    }
}

/// Why the mode changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "cause", rename_all = "snake_case")]
pub enum ModeCause {
    /// A wrist-extension EMG command (the takeover).
    ExtensionCommand,
    /// The grip force reached the holding threshold.
    GripForce,
    /// The contact force was lost (at `contact_lost_at`) and the hand opened.
    ContactReleased {
        /// When the force first fell below the contact-lost threshold.
        contact_lost_at: Timestamp,
    },
    /// Both EMG channels relaxed after a release.
    Relaxed,
    /// The user opened the hand fully and kept opening without having held anything.
    Cancelled,
    /// The stop input was set.
    StopPressed,
    /// The stop input was released.
    StopReleased,
}

/// One mode transition.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeEvent {
    /// When it happened (the step's `now`).
    pub timestamp: Timestamp,
    /// The mode left.
    pub from: Mode,
    /// The mode entered.
    pub to: Mode,
    /// Why.
    pub cause: ModeCause,
    /// The hand's state at that step, if a fresh one was known (the grasp at takeover).
    pub hand: Option<HandState>,
}

/// Thresholds of the mode machine.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ModeParams {
    /// Grip force that means an object is held, newtons. Default 5 N (robin).
    pub hold_force_n: f32,
    /// Grip force below which the contact is lost, newtons. Default 2.5 N: half the holding
    /// threshold, a hysteresis band so that force noise around 5 N does not flicker between
    /// holding and released.
    pub contact_lost_force_n: f32,
    /// Aperture, as a fraction of the grip's maximum, that counts as "opened". Default 0.8:
    /// 88 mm palmar and 56 mm lateral clear the largest Table 1 grasping dimensions of each
    /// grip (85 mm ball, 38 mm cap).
    pub release_open_fraction: f32,
    /// Continuous "open" command that counts as "opened" whatever the aperture, seconds.
    /// Default 0.5 s: well past the 150 ms co-contraction window and short EMG bursts, so only
    /// a deliberate opening counts.
    pub release_open_secs: f64,
}

impl Default for ModeParams {
    fn default() -> Self {
        Self {
            hold_force_n: 5.0,
            contact_lost_force_n: 2.5,
            release_open_fraction: 0.8,
            release_open_secs: 0.5,
        }
    }
}

/// What the user asks for in volitional control, as proportional drive in `[0, 1]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Intent {
    /// Nothing (rest, co-contraction, or not in a volitional mode).
    #[default]
    Rest,
    /// Flexor: close (rotation DoF: pronate).
    Flex(f32),
    /// Extensor: open (rotation DoF: supinate).
    Extend(f32),
}

/// The result of one step of the mode machine.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModeStep {
    /// Transitions made in this step, in order.
    pub events: Vec<ModeEvent>,
    /// The user's volitional intent (always [`Intent::Rest`] outside volitional modes).
    pub intent: Intent,
}

/// The mode machine.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModeMachine {
    params: ModeParams,
    onset_threshold: f32,
    mode: Mode,
    dof: VolitionalDof,
    ignore: [bool; 2],
    contact_lost_at: Option<Timestamp>,
    opening_since: Option<Timestamp>,
}

impl ModeMachine {
    /// Starts in [`Mode::Autonomous`]. `onset_threshold` is the EMG contraction threshold (a
    /// channel below it is relaxed).
    pub fn new(params: ModeParams, onset_threshold: f32) -> Self {
        Self { params, onset_threshold, ..Self::default() }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The volitional DoF (kept between takeovers for display).
    pub fn dof(&self) -> VolitionalDof {
        self.dof
    }

    /// When the contact was lost in the current holding, if it was.
    pub fn contact_lost_at(&self) -> Option<Timestamp> {
        self.contact_lost_at
    }

    fn go(
        &mut self,
        now: Timestamp,
        to: Mode,
        cause: ModeCause,
        hand: Option<&HandState>,
        events: &mut Vec<ModeEvent>,
    ) {
        events.push(ModeEvent { timestamp: now, from: self.mode, to, cause, hand: hand.copied() });
        self.mode = to;
        if to != Mode::Holding {
            self.contact_lost_at = None;
        }
    }

    fn held(&self, hand: Option<&HandState>) -> bool {
        hand.is_some_and(|h| h.grip_force_n >= self.params.hold_force_n)
    }

    fn opened(&self, hand: Option<&HandState>) -> bool {
        hand.is_some_and(|h| {
            h.aperture_mm >= self.params.release_open_fraction * h.grasp_type.max_aperture_mm()
        })
    }

    fn opening_for(&self, now: Timestamp, from: Option<Timestamp>) -> bool {
        let start = match (self.opening_since, from) {
            (Some(a), Some(b)) => a.max(b),
            (Some(a), None) => a,
            (None, _) => return false,
        };
        now.as_ns().saturating_sub(start.as_ns()) >= secs_to_ns(self.params.release_open_secs)
    }

    /// One step. `hand` must be fresh and finite (the controller checks), `activity` is this
    /// step's EMG activity (`None` when there is no fresh EMG: treated as rest).
    pub fn step(
        &mut self,
        now: Timestamp,
        stop: bool,
        hand: Option<&HandState>,
        activity: Option<&EmgActivity>,
    ) -> ModeStep {
        let mut events = Vec::new();
        if stop {
            if self.mode != Mode::Stopped {
                self.go(now, Mode::Stopped, ModeCause::StopPressed, hand, &mut events);
            }
            self.opening_since = None;
            return ModeStep { events, intent: Intent::Rest };
        }
        if self.mode == Mode::Stopped {
            let to = if self.held(hand) { Mode::Holding } else { Mode::Autonomous };
            if to == Mode::Holding {
                self.dof = hand.map_or(self.dof, |h| VolitionalDof::of_grasp(h.grasp_type));
            }
            self.go(now, to, ModeCause::StopReleased, hand, &mut events);
            return ModeStep { events, intent: Intent::Rest };
        }
        // A channel we ignore becomes usable again once it relaxes.
        for c in [FLEXOR, EXTENSOR] {
            if activity.is_none_or(|a| a.values[c] <= self.onset_threshold) {
                self.ignore[c] = false;
            }
        }
        if self.mode.is_volitional() && activity.is_some_and(|a| a.co_contraction) {
            self.dof = self.dof.next();
        }
        let intent = match activity {
            Some(a) if self.mode.is_volitional() && !a.co_contracting => {
                let flex = if self.ignore[FLEXOR] { 0.0 } else { a.drive[FLEXOR] };
                let ext = if self.ignore[EXTENSOR] { 0.0 } else { a.drive[EXTENSOR] };
                if flex > 0.0 && flex >= ext {
                    Intent::Flex(flex)
                } else if ext > 0.0 {
                    Intent::Extend(ext)
                } else {
                    Intent::Rest
                }
            }
            _ => Intent::Rest,
        };
        let opening = matches!(intent, Intent::Extend(_)) && self.dof != VolitionalDof::Rotation;
        self.opening_since = if opening { Some(self.opening_since.unwrap_or(now)) } else { None };

        match self.mode {
            Mode::Autonomous => {
                if activity.is_some_and(|a| a.command[EXTENSOR]) {
                    self.dof = hand.map_or(self.dof, |h| VolitionalDof::of_grasp(h.grasp_type));
                    self.ignore[EXTENSOR] = true;
                    self.opening_since = None;
                    self.go(now, Mode::Volitional, ModeCause::ExtensionCommand, hand, &mut events);
                    return ModeStep { events, intent: Intent::Rest };
                }
            }
            Mode::Volitional => {
                if self.held(hand) {
                    self.go(now, Mode::Holding, ModeCause::GripForce, hand, &mut events);
                } else if self.opened(hand) && self.opening_for(now, None) {
                    self.go(now, Mode::Autonomous, ModeCause::Cancelled, hand, &mut events);
                    return ModeStep { events, intent: Intent::Rest };
                }
            }
            Mode::Holding => {
                if let Some(h) = hand {
                    if h.grip_force_n < self.params.contact_lost_force_n {
                        self.contact_lost_at.get_or_insert(now);
                    } else if h.grip_force_n >= self.params.hold_force_n {
                        self.contact_lost_at = None;
                    }
                    if let Some(lost) = self.contact_lost_at
                        && h.grip_force_n < self.params.contact_lost_force_n
                        && (self.opened(hand) || self.opening_for(now, Some(lost)))
                    {
                        self.go(
                            now,
                            Mode::Released,
                            ModeCause::ContactReleased { contact_lost_at: lost },
                            hand,
                            &mut events,
                        );
                    }
                }
            }
            Mode::Released => {
                if self.held(hand) {
                    self.go(now, Mode::Holding, ModeCause::GripForce, hand, &mut events);
                } else if activity.is_none_or(|a| a.relaxed) {
                    self.go(now, Mode::Autonomous, ModeCause::Relaxed, hand, &mut events);
                    return ModeStep { events, intent: Intent::Rest };
                }
            }
            Mode::Stopped => {}
        }
        ModeStep { events, intent }
    }
}
