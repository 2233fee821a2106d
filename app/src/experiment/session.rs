//! A trial session run by an experimenter (paper 2.6-2.7), as plain data: no GUI, no clock of
//! its own. The GUI (or a test) feeds it key presses and runtime events with their times.
//!
//! - **Start** (the verbal command) starts the TAT timer of the current planned trial.
//! - The **takeover** (autonomous to volitional) is recorded with the grasp the hand had.
//! - **Contact**: force at or above the holding force marks the object as grasped; the loss of
//!   contact force after that stops the timer (the paper's beep) and records the trial.
//! - **Redo**, **abort** and **failed** are one key each. Nothing recorded is ever overwritten:
//!   the rows only grow; a redo appends a new row for the same planned trial and marks the old
//!   one as superseded (in [`SessionRow::superseded`], and only the newest row of a trial counts
//!   in [`TrialSession::records_for_analysis`]).

use dorsal_core::hand::GraspType;
use dorsal_core::stats::TrialRecord;
use dorsal_core::time::Timestamp;

use super::protocol::{PlannedTrial, Protocol};

/// Grip force from which an object counts as held, newtons (robin's 5 N, facts.md "Control").
pub const HOLD_FORCE_N: f32 = 5.0;

/// Where the session is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SessionState {
    /// Waiting for the start key of the current trial.
    Ready,
    /// The timer runs since `started`.
    Running {
        /// When the start key was pressed.
        started: Timestamp,
        /// The object is held (contact force reached).
        grasped: bool,
    },
    /// Every planned trial is recorded.
    Finished,
}

/// One recorded row with its bookkeeping.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionRow {
    /// The row as written to the trial table.
    pub record: TrialRecord,
    /// Index of the planned trial.
    pub planned: usize,
    /// A later row redid this trial.
    pub superseded: bool,
}

/// The session (see the module docs).
#[derive(Clone, Debug)]
pub struct TrialSession {
    subject: String,
    protocol: Protocol,
    current: usize,
    state: SessionState,
    takeover: Option<(Timestamp, GraspType)>,
    session_start: Option<Timestamp>,
    rows: Vec<SessionRow>,
}

impl TrialSession {
    /// A session of `subject` over `protocol`, at its first trial.
    pub fn new(subject: &str, protocol: Protocol) -> Self {
        let state = if protocol.trials.is_empty() { SessionState::Finished } else { SessionState::Ready };
        Self { subject: subject.to_string(), protocol, current: 0, state, takeover: None, session_start: None, rows: Vec::new() }
    }

    /// When the first trial was started (the origin of the rows' `t_start_s` / `t_end_s`).
    pub fn session_start(&self) -> Option<Timestamp> {
        self.session_start
    }

    /// The subject.
    pub fn subject(&self) -> &str {
        &self.subject
    }

    /// The state.
    pub fn state(&self) -> SessionState {
        self.state
    }

    /// The trial to run now (target, block, trial number, expected grasp); `None` when finished.
    pub fn current(&self) -> Option<&PlannedTrial> {
        self.protocol.trials.get(self.current)
    }

    /// Every row recorded so far, oldest first.
    pub fn rows(&self) -> &[SessionRow] {
        &self.rows
    }

    /// The rows that enter the analysis: the newest row of each planned trial.
    pub fn records_for_analysis(&self) -> Vec<TrialRecord> {
        self.rows.iter().filter(|r| !r.superseded).map(|r| r.record.clone()).collect()
    }

    /// Seconds the timer has run at `now`; `None` when it does not run.
    pub fn elapsed_secs(&self, now: Timestamp) -> Option<f64> {
        match self.state {
            SessionState::Running { started, .. } => Some(now.secs_since(started)),
            _ => None,
        }
    }

    /// The start key: starts the timer. Ignored unless ready.
    pub fn start(&mut self, now: Timestamp) {
        if self.state == SessionState::Ready {
            self.session_start.get_or_insert(now);
            self.takeover = None;
            self.state = SessionState::Running { started: now, grasped: false };
        }
    }

    /// The controller left autonomous control with the hand in `grasp`; the first takeover of a
    /// trial counts.
    pub fn takeover(&mut self, now: Timestamp, grasp: GraspType) {
        if matches!(self.state, SessionState::Running { .. }) && self.takeover.is_none() {
            self.takeover = Some((now, grasp));
        }
    }

    /// The hand's grip force at `now`. Returns true when this stopped the timer (the loss of
    /// contact force after a grasp: the moment to beep).
    pub fn contact_force(&mut self, now: Timestamp, force_n: f32) -> bool {
        let SessionState::Running { started, grasped } = self.state else { return false };
        if !grasped && force_n >= HOLD_FORCE_N {
            self.state = SessionState::Running { started, grasped: true };
            false
        } else if grasped && force_n < HOLD_FORCE_N {
            self.record(started, now, true);
            true
        } else {
            false
        }
    }

    /// The "failed" key: records the running trial as unsuccessful and moves on.
    pub fn fail(&mut self, now: Timestamp) {
        if let SessionState::Running { started, .. } = self.state {
            self.record(started, now, false);
        }
    }

    /// The abort key: stops the running timer without recording; the same trial is ready again.
    pub fn abort(&mut self) {
        if matches!(self.state, SessionState::Running { .. }) {
            self.state = SessionState::Ready;
            self.takeover = None;
        }
    }

    /// The redo key: the last recorded trial is run again (its row stays, marked superseded
    /// once the new one is recorded). Ignored while a trial runs or before any row.
    pub fn redo(&mut self) {
        if matches!(self.state, SessionState::Running { .. }) {
            return;
        }
        if let Some(last) = self.rows.iter().rev().find(|r| !r.superseded) {
            self.current = last.planned;
            self.state = SessionState::Ready;
        }
    }

    fn record(&mut self, started: Timestamp, now: Timestamp, success: bool) {
        let Some(plan) = self.protocol.trials.get(self.current).cloned() else { return };
        let origin = self.session_start.unwrap_or(started);
        let record = TrialRecord {
            subject: self.subject.clone(),
            phase: plan.phase,
            block: plan.block,
            trial: plan.trial,
            object: plan.object,
            scene: plan.scene_letter.clone(),
            tat_s: now.secs_since(started).max(0.0),
            takeover_s: self.takeover.map(|(t, _)| t.secs_since(started).max(0.0)),
            grasp_at_takeover: self.takeover.map(|(_, g)| g),
            expected_grasp: plan.expected_grasp,
            success,
            recording: None,
            t_start_s: started.secs_since(origin),
            t_end_s: now.secs_since(origin).max(started.secs_since(origin)),
        };
        for r in self.rows.iter_mut().filter(|r| r.planned == self.current) {
            r.superseded = true;
        }
        self.rows.push(SessionRow { record, planned: self.current, superseded: false });
        self.takeover = None;
        // The next trial is the first planned one without a row.
        let next = (0..self.protocol.trials.len()).find(|i| !self.rows.iter().any(|r| r.planned == *i));
        match next {
            Some(i) => {
                self.current = i;
                self.state = SessionState::Ready;
            }
            None => {
                self.current = self.protocol.trials.len();
                self.state = SessionState::Finished;
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the times compared are sums of exact binary fractions.
mod tests {
    use super::*;
    use crate::experiment::protocol::phase1;

    fn t(s: f64) -> Timestamp {
        Timestamp::from_secs(s)
    }

    #[test]
    fn start_takeover_grasp_and_release_record_a_trial() {
        let mut s = TrialSession::new("S01", phase1().unwrap());
        assert_eq!(s.current().unwrap().object.number(), 1);
        s.contact_force(t(0.5), 20.0);
        assert!(s.rows().is_empty(), "nothing runs before the start key");
        s.start(t(10.0));
        assert_eq!(s.elapsed_secs(t(11.5)), Some(1.5));
        s.takeover(t(13.0), GraspType::Palmar);
        s.takeover(t(13.5), GraspType::Lateral);
        assert!(!s.contact_force(t(14.0), 2.0), "below the holding force: not grasped yet");
        assert!(!s.contact_force(t(14.5), 30.0));
        assert!(s.contact_force(t(18.25), 1.0), "loss of contact force stops the timer");
        let r = &s.rows()[0].record;
        assert_eq!((r.tat_s, r.takeover_s, r.grasp_at_takeover), (8.25, Some(3.0), Some(GraspType::Palmar)));
        assert!(r.success && r.trial == 1 && r.t_start_s == 0.0 && r.t_end_s == 8.25);
        assert_eq!(s.state(), SessionState::Ready);
        assert_eq!(s.current().unwrap().object.number(), 2);
    }

    #[test]
    fn redo_abort_and_failed_never_overwrite() {
        let mut s = TrialSession::new("S01", phase1().unwrap());
        s.start(t(0.0));
        s.fail(t(4.0));
        assert!(!s.rows()[0].record.success);
        s.redo();
        assert_eq!(s.current().unwrap().trial, 1, "redo runs trial 1 again");
        s.start(t(10.0));
        s.abort();
        assert_eq!((s.rows().len(), s.state()), (1, SessionState::Ready), "abort records nothing");
        s.start(t(20.0));
        s.contact_force(t(21.0), 10.0);
        s.contact_force(t(27.0), 0.0);
        assert_eq!(s.rows().len(), 2, "the failed row stays");
        assert!(s.rows()[0].superseded && !s.rows()[1].superseded);
        let used = s.records_for_analysis();
        assert_eq!(used.len(), 1);
        assert!(used[0].success && used[0].tat_s == 7.0);
        assert_eq!(s.current().unwrap().trial, 2);
    }

    #[test]
    fn the_session_finishes_after_the_last_trial() {
        let p = Protocol::from_json(r#"{"blocks": 1, "items": [{"object": "04"}]}"#, "p.json").unwrap();
        let mut s = TrialSession::new("S02", p);
        s.start(t(1.0));
        s.fail(t(2.0));
        assert_eq!(s.state(), SessionState::Finished);
        assert!(s.current().is_none());
        s.start(t(3.0));
        assert_eq!(s.state(), SessionState::Finished);
        s.redo();
        assert_eq!(s.state(), SessionState::Ready);
    }
}
