//! The virtual experiment (paper 2.6-2.7): simulated subjects run the Phase I and Phase II
//! protocols headless through the real perception pipeline, decision, controller and simulated
//! hand, in lockstep with a mocked clock.
//!
//! - [`protocol`]: the protocols (Phase I, Phase II, custom JSON).
//! - [`subject`]: the simulated subjects (reaction time, speed, aiming error and sway, the
//!   confirmation look, practice).
//! - [`run_experiment`]: every subject's trials in order, subjects in parallel (rayon), each
//!   subject and trial seeded from the experiment seed, so the result is the same serial or
//!   parallel and on any machine. The hand keeps its configuration from one trial to the next
//!   (paper 2.6), and in Phase II the objects of a scene already carried to area B stay there.
//!   [`RunOptions`] choose lockstep (above) or a real-time [`TrialRunner`] (the command's UDP
//!   hand-sim, subjects one after another), and whether every trial is recorded (one MCAP file
//!   per trial, named in the trial table; a lockstep recording waits for the writer so nothing
//!   is lost, and replays with zero differences).
//! - [`session`]: an experimenter's trial session as plain data (TAT timer, takeover, redo,
//!   abort, failed; append-only rows).
//! - [`SystemFacts`]: what the system did per object (model and grasp type at takeover, time
//!   from the start of aiming to a settled pre-shape, decision flips).
//!
//! **Speed.** Perception runs at 10 Hz ([`ExperimentParams::default`]), pipelined with 100 ms
//! processing as on the paper's system (5-16 Hz, 3.1), rather than on every 90 fps camera frame;
//! while the user has taken over, frames are neither rendered nor perceived (the controller
//! ignores perception in volitional mode, 2.2).

pub mod protocol;
pub mod session;
pub mod subject;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use dorsal_core::hand::GraspType;
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::ModelKind;
use dorsal_core::stats::describe::describe;
use dorsal_core::stats::{ObjectId, TrialRecord};

use crate::runtime::recording::{RecordingOutcome, RecordingSink};
use crate::runtime::trial::{
    FinalHand, TrialError, TrialParams, TrialReport, TrialSpec, run_lockstep_trial_recorded,
};
use dorsal_drivers::recording::{SessionInfo, WriterParams};
use protocol::{PlannedTrial, Protocol};
use subject::{Subject, SubjectParams, subject_stream};

/// Everything an experiment runs with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExperimentParams {
    /// The trial (world, pipeline, controller, hand; the user's timeouts and levels).
    pub trial: TrialParams,
    /// The population of subjects.
    pub subjects: SubjectParams,
    /// Time between the end of one trial and the start of the next on the session clock,
    /// seconds (the experimenter places the next object). Default 5 s (own estimate; only the
    /// trial table's `t_start_s`/`t_end_s` use it).
    pub inter_trial_secs: f64,
}

/// The perception rate of the experiment's trials, hertz: 10 Hz, the middle of the paper's
/// 5-16 Hz (3.1).
pub const PERCEPTION_RATE_HZ: f64 = 10.0;

/// Oldest usable reference in the experiment's trials, seconds: 0.25 s, two and a half
/// perception periods (one frame without a decision does not stop the hand; the paper's 5 Hz
/// frames were 200 ms apart).
pub const EXPERIMENT_MAX_REFERENCE_AGE_SECS: f64 = 0.25;

impl Default for ExperimentParams {
    fn default() -> Self {
        let defaults = TrialParams::default();
        let mut control = defaults.control;
        control.controller.max_reference_age_secs = EXPERIMENT_MAX_REFERENCE_AGE_SECS;
        let trial = TrialParams {
            lockstep_perception_period_secs: Some(1.0 / PERCEPTION_RATE_HZ),
            control,
            ..defaults
        };
        Self { trial, subjects: SubjectParams::default(), inter_trial_secs: 5.0 }
    }
}

/// One trial's outcome with its plan and the subject's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentTrial {
    /// The trial-table row.
    pub record: TrialRecord,
    /// The plan.
    pub plan: PlannedTrial,
    /// Reaction time the subject had, seconds (the start of aiming).
    pub reaction_secs: f64,
    /// The run's report.
    pub report: TrialReport,
}

/// A whole experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentResult {
    /// The subjects.
    pub subjects: Vec<Subject>,
    /// Every trial, subject by subject, in protocol order.
    pub trials: Vec<ExperimentTrial>,
}

/// Stream of the seeds of subject's trial `i` (forked from the subject's stream).
const TRIAL_STREAM: u64 = 0x5452_0000_0000;

/// A trial run outside the lockstep loop: the spec and where to record it, to the report and
/// the recording's outcome. The command's real-time UDP runner is one
/// (`dorsal experiment --link udp`).
pub type TrialRunner<'a> = dyn Fn(&TrialSpec, Option<RecordingSink>) -> Result<(TrialReport, Option<RecordingOutcome>), TrialError>
    + Sync
    + 'a;

/// How an experiment runs its trials.
#[derive(Clone, Copy)]
pub enum TrialMode<'a> {
    /// In-process lockstep with a mocked clock: deterministic for the seed, subjects in
    /// parallel.
    Lockstep,
    /// Through the runner, one trial at a time (real time shares one hand and the machine).
    RealTime(&'a TrialRunner<'a>),
}

impl std::fmt::Debug for TrialMode<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Lockstep => "Lockstep",
            Self::RealTime(_) => "RealTime",
        })
    }
}

/// How [`run_experiment`] runs and what it keeps.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions<'a> {
    /// Lockstep or through a runner.
    pub mode: TrialMode<'a>,
    /// Record every trial into this folder, one MCAP file per trial named by
    /// [`recording_name`]; the trial-table row's `recording` is the file's name relative to
    /// the folder's parent (e.g. `recordings/trial-S01-p1-b1-t1.mcap`). Each recording's log
    /// time starts at the trial's start (lockstep) or the runtime's start (real time).
    pub record_dir: Option<&'a std::path::Path>,
}

impl Default for RunOptions<'_> {
    fn default() -> Self {
        Self { mode: TrialMode::Lockstep, record_dir: None }
    }
}

/// The file name of a trial's recording: `trial-S01-p1-b2-t3.mcap` (subject, phase, block,
/// trial), the GUI trial runner's names without its UTC suffix.
pub fn recording_name(subject: &str, plan: &PlannedTrial) -> String {
    format!("trial-{subject}-p{}-b{}-t{}.mcap", plan.phase, plan.block, plan.trial)
}

/// The writer of an experiment's recordings: no Foxglove point clouds (the largest channel;
/// Dorsal's replay recomputes them), and in lockstep it waits for room rather than dropping,
/// since a lockstep trial runs many times faster than real time.
fn experiment_writer(mode: TrialMode<'_>) -> WriterParams {
    WriterParams {
        foxglove_clouds: false,
        wait_when_full: matches!(mode, TrialMode::Lockstep),
        ..WriterParams::default()
    }
}

/// One subject's whole session: `protocols` one after another.
fn run_subject(
    k: usize,
    protocols: &[Protocol],
    params: &ExperimentParams,
    seed: u64,
    options: &RunOptions<'_>,
    progress: &(dyn Fn(&ExperimentTrial) + Sync),
) -> Result<(Subject, Vec<ExperimentTrial>), TrialError> {
    let root = SeededRng::new(seed).fork(subject_stream(k));
    let subject = Subject::draw(k, &params.subjects, &mut root.clone());
    let mut hand: Option<FinalHand> = None;
    let mut out = Vec::new();
    let mut n = 0u32;
    let mut clock_s = 0.0;
    for protocol in protocols {
        let mut taken: Vec<(u32, dorsal_drivers::sim::SceneId, u8)> = Vec::new();
        for plan in &protocol.trials {
            n += 1;
            let mut rng = root.fork(TRIAL_STREAM + u64::from(n));
            let trial_seed = rng.next_u64();
            let mut trial = params.trial.clone();
            trial.user =
                subject.user_for_trial(
                n,
                plan.expected_grasp,
                plan.grasp_dim_mm,
                &params.subjects,
                &params.trial.user,
                &mut rng,
            );
            if let Some(h) = hand {
                trial.hand = h.carried_into(&params.trial.hand);
            }
            trial.removed_places = taken
                .iter()
                .filter(|(b, s, p)| *b == plan.block && *s == plan.scene && *p != plan.place)
                .map(|t| t.2)
                .collect();
            let reaction_secs = trial.user.reaction_secs;
            let spec = TrialSpec { scene: plan.scene, place: plan.place, seed: trial_seed, params: trial };
            let name = recording_name(&subject.id, plan);
            let sink = options.record_dir.map(|dir| RecordingSink::File {
                path: dir.join(&name),
                info: SessionInfo {
                    session: name.trim_end_matches(".mcap").to_string(),
                    subject: subject.id.clone(),
                    description: format!(
                        "virtual experiment ({}), phase {} block {} trial {}, object {}",
                        protocol.name, plan.phase, plan.block, plan.trial, plan.object
                    ),
                    ..SessionInfo::default()
                },
                writer: experiment_writer(options.mode),
            });
            let (report, recorded) = match options.mode {
                TrialMode::Lockstep => run_lockstep_trial_recorded(&spec, sink)?,
                TrialMode::RealTime(run) => run(&spec, sink)?,
            };
            let recording = match (options.record_dir, recorded) {
                (Some(dir), Some(r)) => {
                    if let Some(e) = r.error {
                        return Err(TrialError(format!("recording {}: {e}", dir.join(&name).display())));
                    }
                    if r.stats.dropped_full > 0 || r.stats.dropped_closed > 0 {
                        return Err(TrialError(format!(
                            "recording {}: {} messages lost to a full queue, {} to a stopped writer",
                            dir.join(&name).display(),
                            r.stats.dropped_full,
                            r.stats.dropped_closed
                        )));
                    }
                    let folder = dir.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
                    Some(if folder.is_empty() { name.clone() } else { format!("{folder}/{name}") })
                }
                _ => None,
            };
            if report.final_hand.is_some() {
                hand = report.final_hand;
            }
            if report.held_grasp_type.is_some() {
                taken.push((plan.block, plan.scene, plan.place));
            }
            let tat_s = report.tat_s.unwrap_or(report.trial_secs);
            let record = TrialRecord {
                subject: subject.id.clone(),
                phase: plan.phase,
                block: plan.block,
                trial: plan.trial,
                object: plan.object,
                scene: plan.scene_letter.clone(),
                tat_s,
                takeover_s: report.takeover_s,
                grasp_at_takeover: report.at_takeover.map(|t| t.grasp_type),
                expected_grasp: plan.expected_grasp,
                success: report.success,
                recording,
                t_start_s: clock_s,
                t_end_s: clock_s + report.trial_secs,
            };
            clock_s += report.trial_secs + params.inter_trial_secs;
            let t = ExperimentTrial { record, plan: plan.clone(), reaction_secs, report };
            progress(&t);
            out.push(t);
        }
    }
    Ok((subject, out))
}

/// Runs `protocols` for `subjects` simulated subjects (see the module docs), as `options`
/// say. `progress` is called after every trial, from the worker threads.
pub fn run_experiment(
    protocols: &[Protocol],
    subjects: usize,
    seed: u64,
    params: &ExperimentParams,
    options: &RunOptions<'_>,
    progress: &(dyn Fn(&ExperimentTrial) + Sync),
) -> Result<ExperimentResult, TrialError> {
    params.trial.validate()?;
    let subject = |k| run_subject(k, protocols, params, seed, options, progress);
    let per_subject: Vec<Result<(Subject, Vec<ExperimentTrial>), TrialError>> = match options.mode {
        TrialMode::Lockstep => (0..subjects).into_par_iter().map(subject).collect(),
        TrialMode::RealTime(_) => (0..subjects).map(subject).collect(),
    };
    let mut result = ExperimentResult { subjects: Vec::new(), trials: Vec::new() };
    for r in per_subject {
        let (s, t) = r?;
        result.subjects.push(s);
        result.trials.extend(t);
    }
    Ok(result)
}

/// What the system did for one object over its trials.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectFacts {
    /// Phase.
    pub phase: u32,
    /// Object.
    pub object: ObjectId,
    /// Table 1 model.
    pub expected_model: ModelKind,
    /// Table 1 grasp.
    pub expected_grasp: GraspType,
    /// Trials.
    pub trials: usize,
    /// Successful trials (held with the Table 1 grasp, carried, released).
    pub successes: usize,
    /// Trials whose object was held with the Table 1 grasp type.
    pub held_with_expected_grasp: usize,
    /// Trials with a takeover.
    pub takeovers: usize,
    /// Takeovers with the Table 1 model as the newest perceived model.
    pub model_right_at_takeover: usize,
    /// Takeovers with the hand in the Table 1 grasp type.
    pub grasp_right_at_takeover: usize,
    /// Median time from the start of aiming (the end of the reaction time: the camera points at
    /// the target all along the approach) to the settled pre-shape, seconds; `None` if never.
    pub aim_to_settled_median_s: Option<f64>,
    /// Its interquartile range, seconds.
    pub aim_to_settled_iqr_s: Option<f64>,
    /// Trials whose pre-shape never settled before the takeover.
    pub never_settled: usize,
    /// Mean decision flips (changes of the reference's grasp type) per trial.
    pub flips_per_trial: f64,
    /// Trials with at least one flip.
    pub trials_with_flips: usize,
    /// Mean aim corrections per trial.
    pub corrections_per_trial: f64,
    /// Median TAT of the successful trials, seconds.
    pub tat_median_s: Option<f64>,
}

/// The system-side facts of an experiment, per phase and object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SystemFacts {
    /// Per phase and object, in that order.
    pub objects: Vec<ObjectFacts>,
    /// Trials of all phases.
    pub trials: usize,
    /// Trials held with the Table 1 grasp type, over all phases.
    pub held_with_expected_grasp: usize,
}

impl SystemFacts {
    /// The facts of `trials`.
    pub fn of(trials: &[ExperimentTrial]) -> Self {
        let mut groups: BTreeMap<(u32, ObjectId), Vec<&ExperimentTrial>> = BTreeMap::new();
        for t in trials {
            groups.entry((t.record.phase, t.record.object)).or_default().push(t);
        }
        let objects = groups
            .into_iter()
            .map(|((phase, object), ts)| {
                let first = &ts[0].report.expected;
                let takeovers: Vec<_> = ts.iter().filter_map(|t| t.report.at_takeover).collect();
                let settle: Vec<f64> =
                    ts.iter().filter_map(|t| t.report.settled_s.map(|s| (s - t.reaction_secs).max(0.0))).collect();
                let s = describe(&settle).ok();
                let tats: Vec<f64> = ts.iter().filter(|t| t.record.success).map(|t| t.record.tat_s).collect();
                let n = ts.len() as f64;
                ObjectFacts {
                    phase,
                    object,
                    expected_model: first.model,
                    expected_grasp: first.grasp_type,
                    trials: ts.len(),
                    successes: ts.iter().filter(|t| t.record.success).count(),
                    held_with_expected_grasp: ts
                        .iter()
                        .filter(|t| t.report.held_grasp_type == Some(t.report.expected.grasp_type))
                        .count(),
                    takeovers: takeovers.len(),
                    model_right_at_takeover: takeovers.iter().filter(|t| t.model == Some(first.model)).count(),
                    grasp_right_at_takeover: takeovers.iter().filter(|t| t.grasp_type == first.grasp_type).count(),
                    aim_to_settled_median_s: s.map(|s| s.median),
                    aim_to_settled_iqr_s: s.map(|s| s.iqr),
                    never_settled: ts.len() - settle.len(),
                    flips_per_trial: ts.iter().map(|t| f64::from(t.report.decision_flips)).sum::<f64>() / n,
                    trials_with_flips: ts.iter().filter(|t| t.report.decision_flips > 0).count(),
                    corrections_per_trial: ts.iter().map(|t| f64::from(t.report.aim_corrections)).sum::<f64>() / n,
                    tat_median_s: describe(&tats).ok().map(|s| s.median),
                }
            })
            .collect();
        Self {
            objects,
            trials: trials.len(),
            held_with_expected_grasp: trials
                .iter()
                .filter(|t| t.report.held_grasp_type == Some(t.report.expected.grasp_type))
                .count(),
        }
    }

    /// The lowest per-object share of trials held with the Table 1 grasp type, and its object.
    pub fn worst_grasp_rate(&self) -> Option<(u32, ObjectId, f64)> {
        self.objects
            .iter()
            .map(|o| (o.phase, o.object, o.held_with_expected_grasp as f64 / o.trials.max(1) as f64))
            .min_by(|a, b| a.2.total_cmp(&b.2))
    }

    /// The facts as a Markdown section.
    pub fn markdown(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "## System-side facts per object\n");
        let _ = writeln!(
            out,
            "Held = the object was held with its Table 1 grasp type. At takeover: the newest perceived model \
             and the hand's grasp type when the subject took over. Aim to settled: from the start of aiming \
             (end of the reaction time) to the settled pre-shape, M{{IQR}} s. Flips: changes of the \
             reference's grasp type during autonomous control. Re-aims: corrections after a settled \
             pre-shape with the wrong grasp.\n"
        );
        let _ = writeln!(
            out,
            "| phase | object | model | grasp | trials | success | held | model right | grasp right | aim to settled (s) | never settled | flips/trial | trials with flips | re-aims/trial | TAT median (s) |"
        );
        let _ = writeln!(out, "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        let pct = |a: usize, b: usize| if b == 0 { "-".to_string() } else { format!("{:.1} %", 100.0 * a as f64 / b as f64) };
        for o in &self.objects {
            let settle = match (o.aim_to_settled_median_s, o.aim_to_settled_iqr_s) {
                (Some(m), Some(i)) => format!("{m:.2}{{{i:.2}}}"),
                _ => "-".into(),
            };
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2} | {} | {:.2} | {} |",
                o.phase,
                o.object,
                o.expected_model.name(),
                o.expected_grasp.name(),
                o.trials,
                pct(o.successes, o.trials),
                pct(o.held_with_expected_grasp, o.trials),
                pct(o.model_right_at_takeover, o.takeovers),
                pct(o.grasp_right_at_takeover, o.takeovers),
                settle,
                o.never_settled,
                o.flips_per_trial,
                o.trials_with_flips,
                o.corrections_per_trial,
                o.tat_median_s.map_or("-".into(), |t| format!("{t:.2}"))
            );
        }
        let _ = writeln!(
            out,
            "\nOverall: {} of {} trials held with the Table 1 grasp type ({}).",
            self.held_with_expected_grasp,
            self.trials,
            pct(self.held_with_expected_grasp, self.trials)
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_experiment_params_are_valid_trial_params() {
        let p = ExperimentParams::default();
        assert!(p.trial.validate().is_ok());
        let mut bad = p.clone();
        bad.trial.lockstep_perception_period_secs = Some(0.3);
        assert!(bad.trial.validate().unwrap_err().0.contains("lockstep_perception_period_secs"));
    }
}
