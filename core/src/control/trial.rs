//! The time to accomplish the task (TAT, paper 2.7): "from the moment the participant started
//! moving toward the target until he/she released the object", measured from the
//! experimenter's start command to the beep at the loss of contact force. [`TrialTimer`] takes
//! the start time from the caller and everything else from the controller's [`ModeEvent`]s:
//! the takeover is the last `Autonomous -> Volitional` transition before the release, the end is
//! the `contact_lost_at` of the `Holding -> Released` transition.

use serde::{Deserialize, Serialize};

use super::mode::{Mode, ModeCause, ModeEvent};
use crate::hand::HandState;
use crate::time::Timestamp;

/// What a trial measured so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrialSummary {
    /// The start command.
    pub started_at: Option<Timestamp>,
    /// The (last) takeover.
    pub takeover_at: Option<Timestamp>,
    /// Start to takeover, seconds.
    pub takeover_secs: Option<f64>,
    /// The hand's state at the takeover: the grasp the autonomous control had prepared.
    pub grasp_at_takeover: Option<HandState>,
    /// How many takeovers the trial took (cancelled ones included).
    pub takeovers: u32,
    /// When the contact force was lost (the end of the trial).
    pub contact_lost_at: Option<Timestamp>,
    /// The TAT, seconds.
    pub tat_secs: Option<f64>,
}

/// Measures one trial at a time from mode events.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrialTimer {
    summary: TrialSummary,
}

impl TrialTimer {
    /// A timer that has not started.
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts a trial at `t` (the start command), forgetting the previous one.
    pub fn start(&mut self, t: Timestamp) {
        self.summary = TrialSummary { started_at: Some(t), ..TrialSummary::default() };
    }

    /// True between the start and the release.
    pub fn running(&self) -> bool {
        self.summary.started_at.is_some() && self.summary.tat_secs.is_none()
    }

    /// Takes note of a mode event. Events before the start or after the release are ignored.
    pub fn observe(&mut self, e: &ModeEvent) {
        if !self.running() {
            return;
        }
        let Some(start) = self.summary.started_at else { return };
        match (e.from, e.to, e.cause) {
            (Mode::Autonomous, Mode::Volitional, _) => {
                self.summary.takeover_at = Some(e.timestamp);
                self.summary.takeover_secs = Some(e.timestamp.secs_since(start));
                self.summary.grasp_at_takeover = e.hand;
                self.summary.takeovers += 1;
            }
            (Mode::Holding, Mode::Released, ModeCause::ContactReleased { contact_lost_at }) => {
                self.summary.contact_lost_at = Some(contact_lost_at);
                self.summary.tat_secs = Some(contact_lost_at.secs_since(start));
            }
            _ => {}
        }
    }

    /// The measurements so far.
    pub fn summary(&self) -> TrialSummary {
        self.summary
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand::GraspType;

    fn ev(secs: f64, from: Mode, to: Mode, cause: ModeCause) -> ModeEvent {
        ModeEvent { timestamp: Timestamp::from_secs(secs), from, to, cause, hand: None }
    }

    #[test]
    fn tat_runs_from_start_to_contact_loss() {
        let mut timer = TrialTimer::new();
        // Before the start: ignored.
        timer.observe(&ev(0.5, Mode::Autonomous, Mode::Volitional, ModeCause::ExtensionCommand));
        assert_eq!(timer.summary().takeovers, 0);
        timer.start(Timestamp::from_secs(1.0));
        assert!(timer.running());
        let hand = HandState {
            timestamp: Timestamp::from_secs(4.0),
            wrist_rad: 0.2,
            aperture_mm: 64.0,
            grasp_type: GraspType::Lateral,
            thumb_in_transition: false,
            grip_force_n: 0.0,
            main_drive_raw: 20,
            emg_counts: [0; 8],
        };
        timer.observe(&ModeEvent {
            hand: Some(hand),
            ..ev(4.0, Mode::Autonomous, Mode::Volitional, ModeCause::ExtensionCommand)
        });
        timer.observe(&ev(5.0, Mode::Volitional, Mode::Holding, ModeCause::GripForce));
        let lost = Timestamp::from_secs(8.25);
        timer.observe(&ev(
            8.5,
            Mode::Holding,
            Mode::Released,
            ModeCause::ContactReleased { contact_lost_at: lost },
        ));
        let s = timer.summary();
        assert!(!timer.running());
        assert!((s.takeover_secs.unwrap() - 3.0).abs() < 1e-9);
        assert_eq!(s.grasp_at_takeover.map(|h| h.grasp_type), Some(GraspType::Lateral));
        assert!((s.tat_secs.unwrap() - 7.25).abs() < 1e-9);
        assert_eq!(s.takeovers, 1);
        // After the release: ignored until the next start.
        timer.observe(&ev(9.0, Mode::Autonomous, Mode::Volitional, ModeCause::ExtensionCommand));
        assert_eq!(timer.summary().takeovers, 1);
    }

    #[test]
    fn the_last_takeover_counts() {
        let mut timer = TrialTimer::new();
        timer.start(Timestamp::from_secs(0.0));
        timer.observe(&ev(2.0, Mode::Autonomous, Mode::Volitional, ModeCause::ExtensionCommand));
        timer.observe(&ev(3.0, Mode::Volitional, Mode::Autonomous, ModeCause::Cancelled));
        timer.observe(&ev(4.5, Mode::Autonomous, Mode::Volitional, ModeCause::ExtensionCommand));
        let s = timer.summary();
        assert_eq!(s.takeovers, 2);
        assert!((s.takeover_secs.unwrap() - 4.5).abs() < 1e-9);
        assert_eq!(s.tat_secs, None);
    }
}
