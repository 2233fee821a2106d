//! Experimenter panels of the trial runner (paper 2.6-2.7), on a
//! [`crate::experiment::session::TrialSession`]:
//! - [`runner_panel`]: subject, block, trial, target, approach side and expected grasp in large
//!   text; keys Space = start, Backspace = redo, Escape = abort, X = failed (none of them moves
//!   the virtual hand or drives the simulated EMG), and a button for each. The stop of the TAT
//!   timer (loss of contact force) is signalled by a visual flash, and the panel returns true
//!   so the caller beeps ([`crate::gui::beep`]; the workbench does).
//! - [`results_panel`]: box plots of the recorded TATs per block (egui_plot).
//!
//! The runtime reaches the panels through [`TrialEvents`]; the live backend implements it.

use dorsal_core::hand::GraspType;
use dorsal_core::time::Timestamp;
use egui_plot::{BoxElem, BoxPlot, BoxSpread, Plot};

use crate::experiment::session::{SessionState, TrialSession};
use crate::plots::box_stats;

/// What the runtime tells the runner since the last frame.
pub trait TrialEvents {
    /// The time now on the session clock.
    fn now(&self) -> Timestamp;
    /// A takeover since the last call: when, with which grasp.
    fn take_takeover(&mut self) -> Option<(Timestamp, GraspType)>;
    /// The hand's newest grip force, newtons, and when.
    fn grip_force(&self) -> Option<(Timestamp, f32)>;
}

/// Starts the TAT timer (the experimenter's verbal command).
pub const START_KEY: egui::Key = egui::Key::Space;
/// Runs the last recorded trial again (a new row; the old one stays, marked superseded).
pub const REDO_KEY: egui::Key = egui::Key::Backspace;
/// Abandons the running trial without a row.
pub const ABORT_KEY: egui::Key = egui::Key::Escape;
/// Records the running trial as failed.
pub const FAILED_KEY: egui::Key = egui::Key::X;

/// How long the stop flash stays, seconds (a clearly visible cue, shorter than a reaction to it).
pub const FLASH_SECS: f64 = 0.6;

/// Font size of the experimenter's large text, points (readable from a few metres).
pub const LARGE_TEXT_PT: f32 = 32.0;

/// The runner's own state between frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunnerState {
    /// When the timer last stopped (for the flash).
    pub stopped_at: Option<Timestamp>,
}

/// The runner panel (see the module docs). Returns true when the timer stopped in this frame
/// (the beep moment).
pub fn runner_panel(ui: &mut egui::Ui, session: &mut TrialSession, events: &mut dyn TrialEvents, state: &mut RunnerState) -> bool {
    let now = events.now();
    let keys_free = !ui.ctx().egui_wants_keyboard_input();
    let (mut start, mut redo, mut abort, mut fail) = ui.input(|i| {
        (
            keys_free && i.key_pressed(START_KEY),
            keys_free && i.key_pressed(REDO_KEY),
            keys_free && i.key_pressed(ABORT_KEY),
            keys_free && i.key_pressed(FAILED_KEY),
        )
    });
    ui.horizontal(|ui| {
        start |= ui.button("Start (Space)").clicked();
        redo |= ui.button("Redo (Backspace)").clicked();
        abort |= ui.button("Abort (Esc)").clicked();
        fail |= ui.button("Failed (X)").clicked();
    });
    if start {
        session.start(now);
    }
    if abort {
        session.abort();
    }
    if fail {
        session.fail(now);
    }
    if redo {
        session.redo();
    }
    if let Some((t, g)) = events.take_takeover() {
        session.takeover(t, g);
    }
    let mut stopped = false;
    if let Some((t, f)) = events.grip_force()
        && session.contact_force(t, f)
    {
        stopped = true;
        state.stopped_at = Some(t);
    }
    let large = |s: String| egui::RichText::new(s).size(LARGE_TEXT_PT);
    ui.label(large(format!("Subject {}", session.subject())));
    match session.current() {
        Some(p) => {
            ui.label(large(format!("Phase {}  Block {}  Trial {}", p.phase, p.block, p.trial)));
            let scene = p.scene_letter.as_deref().map(|l| format!(" (scene {l}{})", p.place)).unwrap_or_default();
            ui.label(large(format!("Target {}{scene}", p.object)));
            let side = dorsal_drivers::sim::table1::table1_entry(p.object.number())
                .ok()
                .and_then(|e| if p.phase == 1 { e.phase1.map(|x| x.approach) } else { Some(e.phase2.approach) })
                .map_or_else(|| "-".to_string(), |a| format!("{a:?}").to_lowercase());
            ui.label(large(format!("Approach: {side}")));
            ui.label(large(format!("Grasp: {}", p.expected_grasp.name())));
        }
        None => {
            ui.label(large("All trials recorded".to_string()));
        }
    }
    let status = match session.state() {
        SessionState::Ready => "Ready: Space to start".to_string(),
        SessionState::Running { grasped, .. } => format!(
            "Running {:.1} s{}",
            session.elapsed_secs(now).unwrap_or(0.0),
            if grasped { ", object held" } else { "" }
        ),
        SessionState::Finished => "Finished".to_string(),
    };
    let flash = state.stopped_at.is_some_and(|t| now.secs_since(t) < FLASH_SECS);
    let text = egui::RichText::new(status).size(LARGE_TEXT_PT);
    ui.label(if flash { text.background_color(egui::Color32::YELLOW).color(egui::Color32::BLACK) } else { text });
    if let Some(last) = session.rows().last() {
        let r = &last.record;
        ui.label(format!(
            "Last: object {} TAT {:.2} s, takeover {}, grasp at takeover {}, {}",
            r.object,
            r.tat_s,
            r.takeover_s.map_or("-".to_string(), |t| format!("{t:.2} s")),
            r.grasp_at_takeover.map_or("-", GraspType::name),
            if r.success { "success" } else { "failed" }
        ));
    }
    stopped
}

/// The results panel: a box plot of the recorded successful TATs per block.
pub fn results_panel(ui: &mut egui::Ui, session: &TrialSession) {
    let records = session.records_for_analysis();
    let mut blocks: Vec<u32> = records.iter().map(|r| r.block).collect();
    blocks.sort_unstable();
    blocks.dedup();
    let boxes: Vec<BoxElem> = blocks
        .iter()
        .filter_map(|&b| {
            let v: Vec<f64> = records.iter().filter(|r| r.block == b && r.success).map(|r| r.tat_s).collect();
            let s = box_stats(&v)?;
            Some(
                BoxElem::new(f64::from(b), BoxSpread::new(s.whisker_low, s.q1, s.median, s.q3, s.whisker_high))
                    .name(format!("Block {b}")),
            )
        })
        .collect();
    ui.label(format!("{} trials recorded, {} in the analysis", session.rows().len(), records.len()));
    Plot::new("trial_results")
        .x_axis_label("Block")
        .y_axis_label("TAT (s)")
        .height(240.0)
        .show(ui, |plot| plot.box_plot(BoxPlot::new("TAT per block", boxes)));
}
