//! Control at 100 Hz (paper 2.1-2.2, Figure 1's control branch): every tick reads the hand's
//! newest state (wrist, aperture, grip, force and the EMG that travels with it), takes the
//! newest reference from perception, steps the [`Controller`] and sends its velocity command.
//!
//! Safety (the controller's rules, [`dorsal_core::control::controller`]): no decision for 100 ms
//! makes the reference stale and stops autonomous motion; no hand state for 100 ms (link loss)
//! stops all motion, since the EMG arrives in the same states; a command is sent every tick,
//! stop included, to keep the hand's 100 ms watchdog fed; malformed datagrams never reach here
//! (the link counts and drops them).
//!
//! [`ControlStage::tick`] is the step; [`spawn_control_thread`] runs it on a thread named
//! `dorsal-control` at a fixed period on a real clock.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use dorsal_core::control::{
    ControlInputs, ControlOutput, Controller, ControllerParams, EmgCalibration, EmgCalibrationParams,
    EmgNormalised, EmgProcessor, EmgSample, Mode, ModeCause, ModeEvent, Reference, TrialSummary, TrialTimer,
};
use dorsal_core::decision::FilteredDecision;
use dorsal_core::hand::{HandState, VelocityCommand};
use dorsal_core::rng::SeededRng;
use dorsal_core::time::{Clock, Timestamp};
use dorsal_drivers::emg::{EmgActivation, EmgChannel, EmgSimParams, EmgSimulator};
use dorsal_drivers::hand::LinkStats;

use super::channels::Slot;
use super::hand_backend::HandBackend;
use super::messages::{ControlSnapshot, EventLog, EventSource, PerceptionOutput, SimControl, TrialEvent};

/// Shortest control period the thread runs at, seconds (10 kHz: far above any hand's rate; a
/// smaller or invalid period is raised to it).
pub const MIN_PERIOD_SECS: f64 = 1e-4;

/// Noise stream of the calibration recordings (forked from the session seed).
pub const CALIBRATION_STREAM: u64 = 0x0043_414c;

/// Parameters of the control stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ControlParams {
    /// The controller ([`ControllerParams::default`]: paper 2.2 and 3.1, robin).
    pub controller: ControllerParams,
    /// EMG moving-average window, samples. Default 10 (robin: EMG smoothed over 10 samples).
    pub emg_smoothing_window: usize,
    /// Control period, seconds. Default 0.01 (paper 2.1: commands at 100 Hz).
    pub period_secs: f64,
}

impl Default for ControlParams {
    fn default() -> Self {
        Self { controller: ControllerParams::default(), emg_smoothing_window: 10, period_secs: 0.01 }
    }
}

/// Calibrates the EMG as the paper's sessions did before the trials (robin: a 3 s rest for the
/// baseline, a 3 s maximum contraction of each muscle for its maximum), recorded from an
/// electrode simulator with `params` (the same electrodes the hand reads) and noise from `seed`'s
/// [`CALIBRATION_STREAM`] fork. Samples are 10 ms apart (100 Hz).
pub fn calibrate_emg(params: &EmgSimParams, seed: u64) -> Result<EmgCalibration, String> {
    let mut sim = EmgSimulator::new(*params, SeededRng::new(seed).fork(CALIBRATION_STREAM))
        .map_err(|e| e.to_string())?;
    let period_ns = (1e9 / params.output_rate_hz).round() as u64;
    let mut t = 0u64;
    let mut samples = |recording: Vec<[u16; 2]>| -> Vec<EmgSample> {
        recording
            .into_iter()
            .map(|counts| {
                t += 1;
                EmgSample { timestamp: Timestamp::from_ns(t * period_ns), counts }
            })
            .collect()
    };
    let rest = samples(sim.calibration_rest());
    let flex = samples(sim.calibration_max(EmgChannel::Flexor));
    let ext = samples(sim.calibration_max(EmgChannel::Extensor));
    EmgCalibration::from_recordings(&rest, [&flex, &ext], &EmgCalibrationParams::default())
        .map_err(|e| e.to_string())
}

/// A change of the link's health.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkEvent {
    /// The first state arrived.
    Up,
    /// No state for the link timeout (100 ms).
    Lost,
    /// States arrive again.
    Restored,
}

impl LinkEvent {
    /// Event kind name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Up => "link_up",
            Self::Lost => "link_lost",
            Self::Restored => "link_restored",
        }
    }
}

/// What one control tick did.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlTick {
    /// The tick's time.
    pub now: Timestamp,
    /// The controller's output (its command was sent).
    pub output: ControlOutput,
    /// The newest hand state (possibly from an earlier tick).
    pub hand: Option<HandState>,
    /// True when a state arrived in this tick.
    pub fresh_state: bool,
    /// The link's health after the tick.
    pub link: LinkStats,
    /// A change of the link's health in this tick.
    pub link_event: Option<LinkEvent>,
    /// The reference the controller used.
    pub reference: Option<Reference>,
    /// The newest smoothed decision.
    pub filtered: Option<FilteredDecision>,
    /// The newest smoothed, normalised EMG.
    pub emg: Option<EmgNormalised>,
}

impl ControlTick {
    /// The snapshot other stages see.
    pub fn snapshot(&self) -> ControlSnapshot {
        ControlSnapshot {
            timestamp: self.now,
            hand: self.hand,
            reference: self.reference,
            filtered: self.filtered,
            mode: self.output.mode,
            status: self.output.status,
            link_up: self.link.link_up,
            command_is_stop: self.output.command.is_stop(),
            link: self.link,
            emg: self.emg,
        }
    }

    /// This tick's mode and link events as trial events.
    pub fn events(&self) -> Vec<TrialEvent> {
        let mut out: Vec<TrialEvent> = self.output.events.iter().map(mode_event).collect();
        if let Some(l) = self.link_event {
            out.push(TrialEvent::new(self.now, EventSource::Link, l.name()));
        }
        out
    }
}

/// The name of a mode cause, for event details.
pub fn cause_name(c: &ModeCause) -> &'static str {
    match c {
        ModeCause::ExtensionCommand => "extension_command",
        ModeCause::GripForce => "grip_force",
        ModeCause::ContactReleased { .. } => "contact_released",
        ModeCause::Relaxed => "relaxed",
        ModeCause::Cancelled => "cancelled",
        ModeCause::StopPressed => "stop_pressed",
        ModeCause::StopReleased => "stop_released",
    }
}

/// A mode transition as a trial event (`mode_<new mode>`, detail = the cause).
pub fn mode_event(e: &ModeEvent) -> TrialEvent {
    TrialEvent::with_detail(
        e.timestamp,
        EventSource::Mode,
        &format!("mode_{}", e.to.name()),
        cause_name(&e.cause).into(),
    )
}

/// The control step (see the module docs).
#[derive(Debug)]
pub struct ControlStage {
    params: ControlParams,
    controller: Controller,
    emg: EmgProcessor,
    timer: TrialTimer,
    hand: Option<HandState>,
    emg_latest: Option<EmgNormalised>,
    reference: Option<Reference>,
    filtered: Option<FilteredDecision>,
    link_up: Option<bool>,
    ticks: u64,
    moving_while_down: u64,
    send_errors: u64,
}

impl ControlStage {
    /// A stage in autonomous mode with the EMG `calibration`.
    pub fn new(params: ControlParams, calibration: EmgCalibration) -> Self {
        Self {
            params,
            controller: Controller::new(params.controller),
            emg: EmgProcessor::new(calibration, params.emg_smoothing_window),
            timer: TrialTimer::new(),
            hand: None,
            emg_latest: None,
            reference: None,
            filtered: None,
            link_up: None,
            ticks: 0,
            moving_while_down: 0,
            send_errors: 0,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &ControlParams {
        &self.params
    }

    /// Starts the trial timer at `t` (the start command; TAT, paper 2.7).
    pub fn start_trial(&mut self, t: Timestamp) {
        self.timer.start(t);
    }

    /// The trial timer's measurements.
    pub fn trial(&self) -> TrialSummary {
        self.timer.summary()
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.controller.mode()
    }

    /// Ticks run.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Commands with motion sent while the link was down (the safety rules keep this at 0).
    pub fn moving_while_link_down(&self) -> u64 {
        self.moving_while_down
    }

    /// Commands that failed to send.
    pub fn send_errors(&self) -> u64 {
        self.send_errors
    }

    /// One tick at `now`: poll the hand, take `perception`'s reference if it is newer, step the
    /// controller, send the command.
    pub fn tick(
        &mut self,
        now: Timestamp,
        backend: &mut HandBackend,
        perception: Option<&PerceptionOutput>,
        stop: bool,
    ) -> ControlTick {
        self.ticks += 1;
        let link = backend.link();
        let fresh = link.poll_state();
        if let Some(state) = fresh {
            self.hand = Some(state);
            let sample =
                EmgSample { timestamp: state.timestamp, counts: [state.emg_counts[0], state.emg_counts[1]] };
            self.emg_latest = Some(self.emg.push(&sample));
        }
        if let Some(p) = perception {
            if let Some(r) = p.reference
                && self.reference.is_none_or(|old| r.timestamp >= old.timestamp)
            {
                self.reference = Some(r);
            }
            if p.filtered.is_some() {
                self.filtered = p.filtered;
            }
        }
        // A link the hand's states stopped coming over is down: whatever the controller's own
        // staleness check says at this instant, nothing but stop goes out while it is down.
        let link_down = self.link_up.is_some() && !link.stats().link_up;
        let inputs = ControlInputs { hand: self.hand, reference: self.reference, emg: self.emg_latest, stop };
        let mut output = self.controller.step(now, &inputs);
        if link_down {
            output.command = VelocityCommand::stop(now);
        }
        if link.send(&output.command).is_err() {
            self.send_errors += 1;
        }
        let stats = link.stats();
        let link_event = match (self.link_up, stats.link_up) {
            (None, true) => Some(LinkEvent::Up),
            (Some(true), false) => Some(LinkEvent::Lost),
            (Some(false), true) => Some(LinkEvent::Restored),
            _ => None,
        };
        if stats.link_up || self.link_up.is_some() {
            self.link_up = Some(stats.link_up);
        }
        // Counts motion sent while the link was known to be down (a stop override that failed).
        if link_down && !output.command.is_stop() {
            self.moving_while_down += 1;
        }
        for e in &output.events {
            self.timer.observe(e);
        }
        ControlTick {
            now,
            output,
            hand: self.hand,
            fresh_state: fresh.is_some(),
            link: stats,
            link_event,
            reference: self.reference,
            filtered: self.filtered,
            emg: self.emg_latest,
        }
    }
}

/// The ends of the control thread.
#[derive(Debug, Clone)]
pub struct ControlChannels {
    /// Perception outputs in (the newest is used).
    pub perception: Slot<Arc<PerceptionOutput>>,
    /// The world's physics in (the newest is applied every tick).
    pub sim: Slot<SimControl>,
    /// Snapshots out, every tick.
    pub snapshots: Slot<ControlSnapshot>,
    /// Mode and link events out.
    pub events: EventLog,
    /// The emergency stop input (the controller's stop).
    pub emergency_stop: Arc<AtomicBool>,
}

/// Called with every tick (e.g. to record a trial).
pub type TickObserver = Box<dyn FnMut(&ControlTick) + Send>;

/// Runs `stage` against `backend` on a thread named `dorsal-control`, one tick every
/// `params.period_secs` of `clock`, until `stop` is set; then sends a final stop command and
/// returns the stage and the backend. `observer` sees every tick.
pub fn spawn_control_thread(
    mut stage: ControlStage,
    mut backend: HandBackend,
    channels: ControlChannels,
    clock: Arc<dyn Clock>,
    stop: Arc<AtomicBool>,
    mut observer: Option<TickObserver>,
) -> std::io::Result<JoinHandle<(ControlStage, HandBackend)>> {
    let p = stage.params().period_secs;
    let period =
        Duration::from_secs_f64(if p.is_finite() { p.max(MIN_PERIOD_SECS) } else { MIN_PERIOD_SECS });
    std::thread::Builder::new().name("dorsal-control".into()).spawn(move || {
        let mut next = Instant::now();
        while !stop.load(Ordering::Acquire) {
            if let Some((_, sim)) = channels.sim.latest() {
                backend.apply_sim(&sim);
            }
            let now = clock.now();
            backend.advance(now);
            let perception = channels.perception.latest().map(|(_, p)| p);
            let estop = channels.emergency_stop.load(Ordering::Acquire);
            let tick = stage.tick(now, &mut backend, perception.as_deref(), estop);
            channels.snapshots.publish(tick.snapshot());
            if let Some(o) = observer.as_mut() {
                o(&tick);
            }
            for e in tick.events() {
                channels.events.push(e);
            }
            next += period;
            let now_i = Instant::now();
            if next > now_i {
                std::thread::sleep(next - now_i);
            } else {
                // Fell behind (a stalled machine): keep the rhythm from now, no burst of ticks.
                next = now_i;
            }
        }
        // Leave the hand still (its watchdog would stop it 100 ms later anyway), the user's
        // muscles at rest and nothing between the fingers: a hand that serves the next session
        // (a hand-sim over UDP) must not start it with this one's extension burst or object.
        let now = clock.now();
        backend.apply_sim(&SimControl { timestamp: now, object_width_mm: None, activation: EmgActivation::REST });
        let _ = backend.link().send(&VelocityCommand::stop(now));
        (stage, backend)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dorsal_core::control::ControlStatus;
    use dorsal_core::hand::GraspType;
    use dorsal_drivers::hand::SimHandParams;

    fn output(now: Timestamp, wrist_rad: f32) -> PerceptionOutput {
        PerceptionOutput {
            frame_timestamp: now,
            frame_index: 0,
            produced_at: now,
            wrist_rad: 0.0,
            model: None,
            primitive: None,
            face: None,
            decision: None,
            decision_error: None,
            filtered: None,
            reference: Some(Reference {
                wrist_rad,
                size_mm: 80.0,
                grasp_type: GraspType::Palmar,
                timestamp: now,
            }),
            perceive_ms: 0.0,
            params_generation: 0,
            detail: None,
        }
    }

    fn setup() -> (ControlStage, HandBackend) {
        let cal = calibrate_emg(&EmgSimParams::default(), 1).expect("calibrates");
        let stage = ControlStage::new(ControlParams::default(), cal);
        let backend =
            HandBackend::in_process(SimHandParams::default(), EmgSimParams::default(), 1).expect("hand");
        (stage, backend)
    }

    fn t(i: u64) -> Timestamp {
        Timestamp::from_ns(i * 10_000_000)
    }

    #[test]
    fn calibration_puts_rest_near_zero_and_contractions_above() {
        let cal = calibrate_emg(&EmgSimParams::default(), 5).expect("calibrates");
        for c in 0..2 {
            assert!(cal.max_counts[c] > cal.baseline_counts[c] + 300.0, "{cal:?}");
        }
        let rest = cal.normalise(cal.baseline_counts);
        assert!(rest[0] < 0.01 && rest[1] < 0.01);
    }

    #[test]
    fn moves_towards_the_reference_and_stops_when_perception_goes_quiet() {
        let (mut stage, mut backend) = setup();
        let mut last = None;
        for i in 0..30 {
            backend.advance(t(i));
            let tick = stage.tick(t(i), &mut backend, Some(&output(t(i), 1.2)), false);
            last = Some(tick);
        }
        let tick = last.expect("ticks");
        assert_eq!(tick.output.status, ControlStatus::Tracking);
        assert!(tick.output.command.pronation > 0.0, "turning towards +69 deg");
        assert_eq!(tick.link_event, None);
        // No more results: 100 ms later the reference is stale and the hand is told to stop.
        let mut statuses = Vec::new();
        for i in 30..45 {
            backend.advance(t(i));
            let tick = stage.tick(t(i), &mut backend, None, false);
            statuses.push((i, tick.output.status, tick.output.command.is_stop()));
        }
        let stale: Vec<_> = statuses.iter().filter(|s| s.1 == ControlStatus::StaleReference).collect();
        assert!(stale.first().is_some_and(|s| s.0 <= 40), "{statuses:?}");
        assert!(stale.iter().all(|s| s.2), "stale reference means zero velocity");
    }

    #[test]
    fn a_cut_link_stops_all_motion_and_is_reported() {
        let (mut stage, mut backend) = setup();
        let mut events = Vec::new();
        for i in 0..20 {
            backend.advance(t(i));
            let tick = stage.tick(t(i), &mut backend, Some(&output(t(i), 1.2)), false);
            events.extend(tick.link_event);
        }
        assert_eq!(events, vec![LinkEvent::Up]);
        assert!(backend.set_link_cut(true));
        let mut after = Vec::new();
        for i in 20..60 {
            backend.advance(t(i));
            // Perception keeps producing: only the link is gone.
            let tick = stage.tick(t(i), &mut backend, Some(&output(t(i), 1.2)), false);
            events.extend(tick.link_event);
            after.push((i, tick.output.status, tick.output.command.is_stop(), tick.link.link_up));
        }
        assert_eq!(events, vec![LinkEvent::Up, LinkEvent::Lost]);
        let down = after.iter().position(|a| !a.3).expect("the link goes down");
        assert!(after[down].0 <= 31, "lost within the 100 ms timeout (+1 tick): {:?}", after[down]);
        assert!(after[down..].iter().all(|a| a.2 && a.1 == ControlStatus::StaleHand), "{after:?}");
        assert_eq!(stage.moving_while_link_down(), 0);
        backend.set_link_cut(false);
        backend.advance(t(61));
        let tick = stage.tick(t(61), &mut backend, Some(&output(t(61), 1.2)), false);
        assert_eq!(tick.link_event, Some(LinkEvent::Restored));
    }
}
