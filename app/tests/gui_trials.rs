//! The trial runner and results panels, headless with a fake runtime: large text shows the
//! trial, keys start and fail trials, the loss of contact force stops the timer.

use dorsal_app::experiment::protocol::phase1;
use dorsal_app::experiment::session::{SessionState, TrialSession};
use dorsal_app::gui::trials::{RunnerState, TrialEvents, results_panel, runner_panel};
use dorsal_core::hand::GraspType;
use dorsal_core::time::Timestamp;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

/// A runtime whose clock, takeovers and grip force the test sets.
#[derive(Default)]
struct FakeRuntime {
    now_s: f64,
    takeover: Option<(Timestamp, GraspType)>,
    force: Option<(Timestamp, f32)>,
}

impl TrialEvents for FakeRuntime {
    fn now(&self) -> Timestamp {
        Timestamp::from_secs(self.now_s)
    }
    fn take_takeover(&mut self) -> Option<(Timestamp, GraspType)> {
        self.takeover.take()
    }
    fn grip_force(&self) -> Option<(Timestamp, f32)> {
        self.force
    }
}

struct State {
    session: TrialSession,
    runtime: FakeRuntime,
    runner: RunnerState,
    stops: u32,
}

fn harness() -> Harness<'static, State> {
    let state = State {
        session: TrialSession::new("S03", phase1().expect("Phase I")),
        runtime: FakeRuntime::default(),
        runner: RunnerState::default(),
        stops: 0,
    };
    Harness::new_ui_state(
        |ui, s: &mut State| {
            if runner_panel(ui, &mut s.session, &mut s.runtime, &mut s.runner) {
                s.stops += 1;
            }
            results_panel(ui, &s.session);
        },
        state,
    )
}

#[test]
fn the_runner_shows_the_trial_and_records_it_from_keys_and_force() {
    let mut h = harness();
    h.run();
    for label in ["Subject S03", "Phase 1  Block 1  Trial 1", "Target 01", "Approach: side", "Grasp: palmar"] {
        h.get_by_label(label);
    }
    h.get_by_label("Ready: Space to start");
    h.state_mut().runtime.now_s = 2.0;
    h.key_press(egui::Key::Space);
    h.run();
    assert!(matches!(h.state().session.state(), SessionState::Running { .. }));
    h.state_mut().runtime.now_s = 4.0;
    h.state_mut().runtime.takeover = Some((Timestamp::from_secs(4.0), GraspType::Palmar));
    h.state_mut().runtime.force = Some((Timestamp::from_secs(5.0), 25.0));
    h.run();
    h.state_mut().runtime.now_s = 9.5;
    h.state_mut().runtime.force = Some((Timestamp::from_secs(9.5), 0.0));
    h.run();
    assert_eq!(h.state().stops, 1, "the loss of contact force stopped the timer once");
    let row = &h.state().session.rows()[0].record;
    assert!((row.tat_s - 7.5).abs() < 1e-9 && row.grasp_at_takeover == Some(GraspType::Palmar));
    h.get_by_label("Target 02");
    h.get_by_label("Grasp: lateral");
    h.get_by_label("1 trials recorded, 1 in the analysis");
    // F records a failed trial and moves on; nothing before it is touched.
    h.state_mut().runtime.force = None;
    h.key_press(egui::Key::Space);
    h.run();
    h.key_press(egui::Key::X);
    h.run();
    let rows = h.state().session.rows();
    assert_eq!(rows.len(), 2);
    assert!(rows[0].record.success && !rows[1].record.success);
    h.get_by_label("Target 03");
    // The buttons do what the keys do: start, then abort (no row), then start and fail.
    h.get_by_label("Start (Space)").click();
    h.run();
    assert!(matches!(h.state().session.state(), SessionState::Running { .. }));
    h.get_by_label("Abort (Esc)").click();
    h.run();
    assert_eq!(h.state().session.rows().len(), 2, "an aborted trial adds no row");
    h.get_by_label("Target 03");
    h.get_by_label("Start (Space)").click();
    h.run();
    h.get_by_label("Failed (X)").click();
    h.run();
    let rows = h.state().session.rows();
    assert_eq!(rows.len(), 3);
    assert!(!rows[2].record.success);
    h.get_by_label("Target 04");
}
