//! The thumb transition between the two grips, as the Michelangelo hand does it: the thumb only
//! moves between the palmar and the lateral position when the hand is fully open, and an "open"
//! command in the other grip is what moves it (facts.md, "Prosthesis link": between the two
//! grips' main-drive ranges the thumb moves from one grip to the other).
//!
//! A grasp type change therefore goes through three phases, driven by the [`HandState`] the
//! controller receives each step:
//! 1. [`ThumbPhase::Opening`]: open in the current grip until the hand is fully open (aperture
//!    within `fully_open_tolerance_mm` of the grip's maximum), or until the opening has gone on
//!    for `open_timeout_secs` (an obstacle or a sensor that never reads fully open must not
//!    stall the change);
//! 2. [`ThumbPhase::Switching`]: command "open" in the target grip, which moves the thumb;
//!    the hand reports `thumb_in_transition` meanwhile;
//! 3. [`ThumbPhase::Settled`]: the hand reports the target grip and no transition: normal
//!    control resumes.
//!
//! If the target changes back during phase 1 the change is abandoned at once; during phase 2
//! the thumb is driven towards whichever grip is the target now.

use serde::{Deserialize, Serialize};

use super::emg::secs_to_ns;
use crate::hand::{GraspType, HandState};
use crate::time::Timestamp;

/// Tolerances of the thumb transition.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ThumbParams {
    /// How close to the grip's maximum aperture counts as fully open, millimetres. Default
    /// 3 mm: about two main-drive counts (facts.md: palmar spans 110 mm over 95 counts, lateral
    /// 70 mm over 90 counts), and it covers the lateral calibration curve topping out at
    /// 69 mm rather than 70 mm.
    pub fully_open_tolerance_mm: f32,
    /// Longest opening before switching anyway, seconds. Default 1 s: a full opening at the
    /// speed limit takes 110 mm / 162.5 mm/s = 0.68 s (paper 2.1, 3.1), plus margin.
    pub open_timeout_secs: f64,
}

impl Default for ThumbParams {
    fn default() -> Self {
        Self { fully_open_tolerance_mm: 3.0, open_timeout_secs: 1.0 }
    }
}

/// Where a grasp type change stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "phase", rename_all = "snake_case")]
pub enum ThumbPhase {
    /// The hand is in the wanted grip.
    #[default]
    Settled,
    /// Opening fully in the current grip before the switch.
    Opening {
        /// The grip wanted.
        target: GraspType,
        /// When the opening started.
        since: Timestamp,
    },
    /// Commanding "open" in the target grip: the thumb moves.
    Switching {
        /// The grip wanted.
        target: GraspType,
    },
}

/// What the grip motor should do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum GripAction {
    /// The hand is in the wanted grip: control its aperture normally.
    Track(GraspType),
    /// Open in this grip at the speed limit (phase 1 in the hand's grip, phase 2 in the target).
    Open(GraspType),
}

/// The transition state machine.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ThumbTransition {
    phase: ThumbPhase,
}

impl ThumbTransition {
    /// Settled.
    pub fn new() -> Self {
        Self::default()
    }

    /// The current phase.
    pub fn phase(&self) -> ThumbPhase {
        self.phase
    }

    /// Forgets any change in progress.
    pub fn reset(&mut self) {
        self.phase = ThumbPhase::Settled;
    }

    /// One step towards `target` given the hand's reported state.
    pub fn step(
        &mut self,
        now: Timestamp,
        hand: &HandState,
        target: GraspType,
        params: &ThumbParams,
    ) -> GripAction {
        if hand.thumb_in_transition {
            self.phase = ThumbPhase::Switching { target };
            return GripAction::Open(target);
        }
        if hand.grasp_type == target {
            self.phase = ThumbPhase::Settled;
            return GripAction::Track(target);
        }
        let since = match self.phase {
            ThumbPhase::Switching { target: t } if t == target => return GripAction::Open(target),
            ThumbPhase::Opening { target: t, since } if t == target => since,
            _ => now,
        };
        let fully_open =
            hand.aperture_mm >= hand.grasp_type.max_aperture_mm() - params.fully_open_tolerance_mm;
        let timed_out = now.as_ns().saturating_sub(since.as_ns()) >= secs_to_ns(params.open_timeout_secs);
        if fully_open || timed_out {
            self.phase = ThumbPhase::Switching { target };
            GripAction::Open(target)
        } else {
            self.phase = ThumbPhase::Opening { target, since };
            GripAction::Open(hand.grasp_type)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hand(grasp_type: GraspType, aperture_mm: f32, in_transition: bool) -> HandState {
        HandState {
            timestamp: Timestamp::ZERO,
            wrist_rad: 0.0,
            aperture_mm,
            grasp_type,
            thumb_in_transition: in_transition,
            grip_force_n: 0.0,
            main_drive_raw: 0,
            emg_counts: [0; 8],
        }
    }

    fn t(ms: u64) -> Timestamp {
        Timestamp::from_ns(ms * 1_000_000)
    }

    #[test]
    fn change_goes_open_switch_settle() {
        let p = ThumbParams::default();
        let mut th = ThumbTransition::new();
        assert_eq!(
            th.step(t(0), &hand(GraspType::Palmar, 50.0, false), GraspType::Palmar, &p),
            GripAction::Track(GraspType::Palmar)
        );
        // Target lateral: open palmar first.
        assert_eq!(
            th.step(t(10), &hand(GraspType::Palmar, 50.0, false), GraspType::Lateral, &p),
            GripAction::Open(GraspType::Palmar)
        );
        assert!(matches!(th.phase(), ThumbPhase::Opening { target: GraspType::Lateral, .. }));
        // Fully open: open in lateral, which moves the thumb.
        assert_eq!(
            th.step(t(20), &hand(GraspType::Palmar, 108.0, false), GraspType::Lateral, &p),
            GripAction::Open(GraspType::Lateral)
        );
        assert_eq!(th.phase(), ThumbPhase::Switching { target: GraspType::Lateral });
        // The hand has not started moving yet: keep switching.
        assert_eq!(
            th.step(t(30), &hand(GraspType::Palmar, 108.0, false), GraspType::Lateral, &p),
            GripAction::Open(GraspType::Lateral)
        );
        assert_eq!(
            th.step(t(40), &hand(GraspType::Palmar, 108.0, true), GraspType::Lateral, &p),
            GripAction::Open(GraspType::Lateral)
        );
        // Arrived.
        assert_eq!(
            th.step(t(50), &hand(GraspType::Lateral, 69.0, false), GraspType::Lateral, &p),
            GripAction::Track(GraspType::Lateral)
        );
        assert_eq!(th.phase(), ThumbPhase::Settled);
    }

    #[test]
    fn opening_times_out_and_target_can_change_back() {
        let p = ThumbParams::default();
        let mut th = ThumbTransition::new();
        let stuck = hand(GraspType::Lateral, 40.0, false);
        assert_eq!(th.step(t(0), &stuck, GraspType::Palmar, &p), GripAction::Open(GraspType::Lateral));
        assert_eq!(th.step(t(999), &stuck, GraspType::Palmar, &p), GripAction::Open(GraspType::Lateral));
        assert_eq!(th.step(t(1000), &stuck, GraspType::Palmar, &p), GripAction::Open(GraspType::Palmar));
        let mut th = ThumbTransition::new();
        th.step(t(0), &stuck, GraspType::Palmar, &p);
        assert_eq!(th.step(t(10), &stuck, GraspType::Lateral, &p), GripAction::Track(GraspType::Lateral));
        assert_eq!(th.phase(), ThumbPhase::Settled);
    }
}
