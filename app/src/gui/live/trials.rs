//! The trial runner in the live workbench (issue 7, paper 2.6-2.7): the experimenter picks the
//! subject and protocol, the workbench shows the planned trial large ([`crate::gui::trials`]),
//! switches the simulator to the trial's scene and target, and feeds the
//! [`TrialSession`] with the loop's takeover and grip force. Every finished trial is saved from
//! the ring buffer into its own recording (`trial-S01-p1-b1-t1-<UTC>.mcap` in the recordings
//! folder) and appended to the trial table CSV with the file and its time range (seconds on the
//! recording's clock). A row the CSV could not take is kept and written again on the next
//! frame, so nothing recorded is lost.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use dorsal_core::control::Mode;
use dorsal_core::hand::GraspType;
use dorsal_core::stats::TrialRecord;
use dorsal_core::time::Timestamp;
use dorsal_drivers::sim::SceneId;

use super::LiveBackend;
use crate::experiment::protocol::{Protocol, phase1, phase2};
use crate::experiment::session::TrialSession;
use crate::gui::beep::{BeepParams, BeepStatus, Beeper};
use crate::gui::trials::{RunnerState, TrialEvents, results_panel, runner_panel};

/// Which protocol the runner uses.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProtocolChoice {
    /// Phase I: objects 01-10, 5 blocks.
    #[default]
    Phase1,
    /// Phase II: scenes A-D in a seeded order per block, 3 blocks.
    Phase2,
    /// A custom protocol file (JSON).
    Custom(PathBuf),
}

/// The runner's settings (persisted with the workbench's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrialSettings {
    /// Subject id as written to the table, e.g. `S01`.
    pub subject: String,
    /// The protocol.
    pub protocol: ProtocolChoice,
    /// Seed of the Phase II scene order.
    pub order_seed: u64,
    /// The trial table the rows are appended to (created with its header when missing).
    pub table: PathBuf,
}

impl Default for TrialSettings {
    fn default() -> Self {
        Self { subject: "S01".into(), protocol: ProtocolChoice::Phase1, order_seed: 1, table: "recordings/trials.csv".into() }
    }
}

/// A running session of the trial runner.
#[derive(Debug)]
pub struct TrialRunner {
    /// The session (plain data).
    pub session: TrialSession,
    /// The runner panel's own state.
    pub state: RunnerState,
    /// Rows of the session already handed to the table.
    handled: usize,
    /// Rows the table has not taken yet (retried every frame).
    pub unwritten: Vec<TrialRecord>,
    /// Rows written to the table.
    pub written: usize,
    last_mode: Option<Mode>,
    takeover: Option<(Timestamp, GraspType)>,
    force: Option<(Timestamp, f32)>,
    now: Timestamp,
    /// The beep at the stop of the timer, started at the first stop (so a session that never
    /// stops a timer never opens the audio device).
    beeper: Option<Beeper>,
}

/// The protocol of `choice`.
pub fn load_protocol(choice: &ProtocolChoice, order_seed: u64) -> Result<Protocol, String> {
    match choice {
        ProtocolChoice::Phase1 => phase1().map_err(|e| e.to_string()),
        ProtocolChoice::Phase2 => phase2(order_seed).map_err(|e| e.to_string()),
        ProtocolChoice::Custom(path) => Protocol::from_file(path).map_err(|e| e.to_string()),
    }
}

impl LiveBackend {
    /// Starts a session with the runner's settings (an error if the protocol does not load).
    pub fn begin_trials(&mut self) {
        match load_protocol(&self.settings.trials.protocol, self.settings.trials.order_seed) {
            Ok(p) => {
                let session = TrialSession::new(&self.settings.trials.subject, p);
                self.trials = Some(TrialRunner {
                    session,
                    state: RunnerState::default(),
                    handled: 0,
                    unwritten: Vec::new(),
                    written: 0,
                    last_mode: None,
                    takeover: None,
                    force: None,
                    now: self.clock.now(),
                    beeper: None,
                });
                self.follow_planned_trial();
            }
            Err(e) => self.error = Some(format!("protocol: {e}")),
        }
    }

    /// The running trial session, if any.
    pub fn trial_runner(&self) -> Option<&TrialRunner> {
        self.trials.as_ref()
    }

    /// Puts the simulator on the planned trial's scene and target when it is not there yet and
    /// no trial is running.
    fn follow_planned_trial(&mut self) {
        let Some(plan) = self.trials.as_ref().and_then(|t| t.session.current()).cloned() else { return };
        let scene: SceneId = plan.scene;
        let here = self.running.as_ref().is_some_and(|r| r.scene == scene && r.place == plan.place);
        if !here {
            self.select_scene(scene, plan.place);
        }
    }

    /// Feeds the session with the loop's news (called every frame): the takeover (autonomous
    /// to volitional or holding), the grip force; hands finished rows to the table.
    pub(crate) fn poll_trials(&mut self) {
        let now = self.clock.now();
        let control = self.snapshot.control;
        let Some(t) = self.trials.as_mut() else { return };
        t.now = now;
        if let Some(c) = control {
            let took_over = t.last_mode == Some(Mode::Autonomous) && matches!(c.mode, Mode::Volitional | Mode::Holding);
            if took_over && let Some(h) = c.hand {
                t.takeover = Some((c.timestamp, h.grasp_type));
            }
            t.last_mode = Some(c.mode);
            t.force = c.hand.map(|h| (h.timestamp, h.grip_force_n));
        }
        self.write_rows();
    }

    fn write_rows(&mut self) {
        let new_rows: Vec<TrialRecord> = match self.trials.as_mut() {
            Some(t) if t.session.rows().len() > t.handled => {
                let rows = t.session.rows()[t.handled..].iter().map(|r| r.record.clone()).collect();
                t.handled = t.session.rows().len();
                rows
            }
            _ => Vec::new(),
        };
        let origin = self.trials.as_ref().map(|t| t.session.session_start());
        for mut record in new_rows {
            // The session's times count from its first start; the recording's clock is the
            // loop's, the same one the session was fed with.
            if let Some(Some(origin)) = origin {
                record.t_start_s += origin.as_secs();
                record.t_end_s += origin.as_secs();
            }
            let prefix = format!("trial-{}-p{}-b{}-t{}", record.subject, record.phase, record.block, record.trial);
            record.recording = self.save_ring_as(&prefix).map(|p| p.display().to_string());
            if let Some(t) = self.trials.as_mut() {
                t.unwritten.push(record);
            }
        }
        let table = self.settings.trials.table.clone();
        let Some(t) = self.trials.as_mut() else { return };
        if !t.unwritten.is_empty()
            && let Some(dir) = table.parent().filter(|d| !d.as_os_str().is_empty())
            && let Err(e) = std::fs::create_dir_all(dir)
        {
            self.error = Some(format!("cannot create {}: {e}", dir.display()));
            return;
        }
        while let Some(r) = t.unwritten.first() {
            match dorsal_drivers::trials::append_trial(&table, r) {
                Ok(()) => {
                    t.unwritten.remove(0);
                    t.written += 1;
                }
                Err(e) => {
                    self.error = Some(format!("trial table (kept, will retry): {e}"));
                    return;
                }
            }
        }
        if t.unwritten.is_empty() && t.session.state() == crate::experiment::session::SessionState::Ready {
            self.follow_planned_trial();
        }
    }
}

/// The trial runner section of the Experiment panel.
pub fn ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    ui.separator();
    ui.strong("Trial runner");
    if b.trials.is_none() {
        ui.horizontal(|ui| {
            let label = ui.label("subject");
            ui.add(egui::TextEdit::singleline(&mut b.settings.trials.subject).desired_width(60.0))
                .labelled_by(label.id);
        });
        let p = &mut b.settings.trials.protocol;
        ui.horizontal(|ui| {
            ui.radio_value(p, ProtocolChoice::Phase1, "Phase I");
            ui.radio_value(p, ProtocolChoice::Phase2, "Phase II");
            if ui.radio(matches!(p, ProtocolChoice::Custom(_)), "custom JSON…").clicked()
                && let Some(path) = rfd::FileDialog::new().add_filter("JSON", &["json"]).pick_file()
            {
                *p = ProtocolChoice::Custom(path);
            }
        });
        if let ProtocolChoice::Custom(path) = &b.settings.trials.protocol {
            ui.weak(path.display().to_string());
        }
        ui.label(format!("table: {}", b.settings.trials.table.display()));
        if ui.button("Begin session").clicked() {
            b.begin_trials();
        }
        return;
    }
    let mut end = false;
    if let Some(t) = b.trials.as_mut() {
        let TrialRunner { session, state, .. } = t;
        let mut events = EventsView { now: t.now, takeover: t.takeover.take(), force: t.force };
        if runner_panel(ui, session, &mut events, state) {
            t.beeper.get_or_insert_with(|| Beeper::start(BeepParams::default())).beep();
        }
        t.takeover = events.takeover;
        if let Some(BeepStatus::Unavailable(why)) = t.beeper.as_ref().map(Beeper::status) {
            ui.weak(format!("no beep ({why}): the stop is shown by the flash"));
        }
        ui.label(format!("{} rows in {}", t.written, b.settings.trials.table.display()));
        if !t.unwritten.is_empty() {
            ui.colored_label(egui::Color32::from_rgb(230, 140, 40), format!("{} rows not yet in the table", t.unwritten.len()));
        }
        results_panel(ui, &t.session);
        end = ui.button("End session").clicked() && t.unwritten.is_empty();
    }
    if end {
        b.trials = None;
    }
}

/// The events as the runner panel takes them (a view of the runner's fields, so the panel can
/// borrow the session mutably at the same time).
struct EventsView {
    now: Timestamp,
    takeover: Option<(Timestamp, GraspType)>,
    force: Option<(Timestamp, f32)>,
}

impl TrialEvents for EventsView {
    fn now(&self) -> Timestamp {
        self.now
    }
    fn take_takeover(&mut self) -> Option<(Timestamp, GraspType)> {
        self.takeover.take()
    }
    fn grip_force(&self) -> Option<(Timestamp, f32)> {
        self.force
    }
}
