//! Perception and decision after every camera frame (paper 2.3-2.4, Figure 1's vision branch).
//!
//! [`PerceptionStage::process`] turns one [`CameraFrame`] into a [`PerceptionOutput`]: [`perceive`]
//! crops the depth frame (straight from its counts, without making a cloud) and finds the target
//! and its best primitive, [`decide`] turns it into a grasp type, size and wrist reference, and
//! the [`DecisionFilter`] smooths the stream (moving averages of 20 samples, a majority vote of 10, paper 2.4). A frame without a
//! primitive (nothing in the crop box, no target, no fit) or with a primitive the decision
//! refuses adds nothing to the filters and yields no reference, so the controller's reference
//! ages and autonomous motion stops after 100 ms without results.
//!
//! [`PerceptionSource::GroundTruth`] skips the pipeline and uses the target's true primitive that
//! simulated frames carry: the same decision and control on perfect perception, to tell
//! perception errors from decision or control errors.
//!
//! [`spawn_perception_thread`] runs the stage on its own named thread in real time: it takes the
//! newest frame from a newest-wins slot (frames it was too slow for are skipped), applies
//! parameter updates at frame boundaries, and publishes each output to a newest-wins slot.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use dorsal_core::control::Reference;
use dorsal_core::decision::{DecisionFilter, DecisionParams, FilterParams, decide};
use dorsal_core::perception::pipeline::{PipelineParams, perceive};
use dorsal_core::rng::SeededRng;
use dorsal_core::time::Clock;

use super::channels::{BoundedQueue, Slot, SlotWait};
use super::messages::{CameraFrame, PerceptionOutput};

/// Where the primitive comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionSource {
    /// The perception pipeline on the depth frame (the paper's system).
    #[default]
    Pipeline,
    /// The target's true primitive from the simulated scene (diagnosis only).
    GroundTruth,
}

impl PerceptionSource {
    /// Lowercase name for the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Pipeline => "pipeline",
            Self::GroundTruth => "truth",
        }
    }

    /// Parses [`PerceptionSource::name`].
    pub fn parse(s: &str) -> Option<Self> {
        [Self::Pipeline, Self::GroundTruth].into_iter().find(|p| p.name() == s)
    }
}

/// Parameters of the perception stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PerceptionParams {
    /// Pipeline or ground truth. Default the pipeline.
    pub source: PerceptionSource,
    /// The pipeline's parameters ([`PipelineParams::default`]: the paper's and robin's). Its
    /// `seed` is the trial's RANSAC seed; frame `k` uses the `k`-th fork of it, so every frame
    /// draws fresh samples and a trial stays deterministic for a seed.
    pub pipeline: PipelineParams,
    /// Decision thresholds ([`DecisionParams::default`], paper 2.4 and robin).
    pub decision: DecisionParams,
    /// Filter windows ([`FilterParams::default`]: 20, 20, 10 samples, paper 2.4).
    pub filter: FilterParams,
}

/// A change of parameters, applied at the next frame boundary.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamUpdate {
    /// New perception parameters; a change of the filter windows empties the filters.
    Perception(Box<PerceptionParams>),
    /// Empty the decision filters (a new target).
    ResetFilters,
}

/// Perception plus decision, frame by frame (see the module docs).
#[derive(Debug)]
pub struct PerceptionStage {
    params: PerceptionParams,
    filter: DecisionFilter,
    frames: u64,
    decisions: u64,
    generation: u64,
}

impl PerceptionStage {
    /// A stage with empty filters.
    pub fn new(params: PerceptionParams) -> Self {
        let filter = DecisionFilter::new(params.filter, params.decision.wrist_range);
        Self { params, filter, frames: 0, decisions: 0, generation: 0 }
    }

    /// The parameters.
    pub fn params(&self) -> &PerceptionParams {
        &self.params
    }

    /// Frames processed.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Frames that produced a decision.
    pub fn decisions(&self) -> u64 {
        self.decisions
    }

    /// Parameter updates applied so far.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Applies an update (call between frames).
    pub fn apply(&mut self, update: ParamUpdate) {
        self.generation += 1;
        match update {
            ParamUpdate::Perception(p) => {
                let windows_changed = p.filter != self.params.filter
                    || p.decision.wrist_range != self.params.decision.wrist_range;
                self.params = *p;
                if windows_changed {
                    self.filter = DecisionFilter::new(self.params.filter, self.params.decision.wrist_range);
                }
            }
            ParamUpdate::ResetFilters => self.filter.reset(),
        }
    }

    /// Processes one frame; `clock` stamps the output's `produced_at`.
    pub fn process(&mut self, frame: &CameraFrame, clock: &dyn Clock) -> PerceptionOutput {
        let start = Instant::now();
        self.frames += 1;
        let (primitive, face, detail) = match self.params.source {
            PerceptionSource::Pipeline => {
                let mut p = self.params.pipeline.clone();
                p.seed = SeededRng::new(self.params.pipeline.seed).fork(frame.depth.frame_index).next_u64();
                let result = perceive(&frame.depth, &frame.socket_from_camera, &p);
                (result.primitive().copied(), result.face, Some(Arc::new(result)))
            }
            PerceptionSource::GroundTruth => match frame.truth {
                Some(t) => (Some(t.primitive), t.face, None),
                None => (None, None, None),
            },
        };
        let decided =
            primitive.map(|p| decide(&p, face.as_ref(), &frame.socket_from_camera, &self.params.decision));
        let (decision, decision_error) = match decided {
            Some(Ok(d)) => (Some(d), None),
            Some(Err(e)) => (None, Some(e.to_string())),
            None => (None, None),
        };
        let filtered = match &decision {
            Some(d) => Some(self.filter.push(frame.timestamp(), d)),
            None => self.filter.last(),
        };
        let produced_at = clock.now();
        let reference = match (&decision, filtered) {
            (Some(_), Some(f)) => {
                self.decisions += 1;
                Some(Reference { timestamp: produced_at, ..Reference::from_filtered(&f) })
            }
            _ => None,
        };
        PerceptionOutput {
            frame_timestamp: frame.timestamp(),
            frame_index: frame.depth.frame_index,
            produced_at,
            wrist_rad: frame.wrist_rad,
            model: primitive.map(|p| p.kind()),
            primitive,
            face,
            decision,
            decision_error,
            filtered,
            reference,
            perceive_ms: start.elapsed().as_secs_f32() * 1e3,
            params_generation: self.generation,
            detail,
        }
    }
}

/// How long the perception thread waits for a frame before looking at the stop flag again.
const FRAME_WAIT: Duration = Duration::from_millis(20);

/// The ends of the perception thread.
#[derive(Debug, Clone)]
pub struct PerceptionChannels {
    /// Frames in (newest wins).
    pub frames: Slot<CameraFrame>,
    /// Outputs out (newest wins).
    pub outputs: Slot<Arc<PerceptionOutput>>,
    /// Parameter updates in (bounded), applied before the next frame.
    pub updates: BoundedQueue<ParamUpdate>,
}

/// Called with every output (e.g. to record a trial).
pub type OutputObserver = Box<dyn FnMut(&PerceptionOutput) + Send>;

/// Runs `stage` on a thread named `dorsal-perception` until `stop` is set or the frame slot is
/// closed. `observer` sees every output.
pub fn spawn_perception_thread(
    mut stage: PerceptionStage,
    channels: PerceptionChannels,
    clock: Arc<dyn Clock>,
    stop: Arc<AtomicBool>,
    mut observer: Option<OutputObserver>,
) -> std::io::Result<JoinHandle<PerceptionStage>> {
    std::thread::Builder::new().name("dorsal-perception".into()).spawn(move || {
        while !stop.load(Ordering::Acquire) {
            match channels.frames.wait_take(FRAME_WAIT) {
                SlotWait::Value(_, frame) => {
                    for u in channels.updates.drain() {
                        stage.apply(u);
                    }
                    let out = stage.process(&frame, clock.as_ref());
                    if let Some(o) = observer.as_mut() {
                        o(&out);
                    }
                    channels.outputs.publish(Arc::new(out));
                }
                SlotWait::TimedOut => {}
                SlotWait::Closed => break,
            }
        }
        stage
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dorsal_core::hand::GraspType;
    use dorsal_core::shapes::{ModelKind, Primitive, Sphere};
    use dorsal_core::time::{ManualClock, Timestamp};
    use dorsal_drivers::sim::{SceneId, build_scene};

    use crate::runtime::world::{World, WorldParams};

    fn world() -> World {
        let scene = build_scene(SceneId::Phase1(3)).expect("scene");
        World::new(scene, 1, WorldParams::default(), 3, 0.0).expect("world")
    }

    fn at_grasp_distance(w: &mut World) {
        let end = w.path().pose_at(1.0, 0.0);
        w.set_hand(end.world_from_socket, 0.0);
    }

    #[test]
    fn ground_truth_frames_make_references_stamped_when_produced() {
        let mut w = world();
        let params =
            PerceptionParams { source: PerceptionSource::GroundTruth, ..PerceptionParams::default() };
        let mut stage = PerceptionStage::new(params);
        let clock = ManualClock::new(Timestamp::from_secs(1.05));
        // Far away: nothing in the crop box, nothing decided, no reference.
        let far = w.render(0, Timestamp::from_secs(1.0), 0.0);
        let out = stage.process(&far, &clock);
        assert_eq!((out.model, out.reference, out.filtered), (None, None, None));
        at_grasp_distance(&mut w);
        let near = w.render(1, Timestamp::from_secs(1.0), 0.0);
        let out = stage.process(&near, &clock);
        assert_eq!(out.model, Some(ModelKind::Cylinder));
        assert_eq!(out.frame_timestamp, Timestamp::from_secs(1.0));
        assert_eq!(out.frame_index, 1);
        let r = out.reference.expect("a decision gives a reference");
        assert_eq!(r.timestamp, Timestamp::from_secs(1.05), "stamped when produced, not when captured");
        assert_eq!(r.grasp_type, GraspType::Palmar);
        assert!((r.size_mm - 83.0).abs() < 0.5, "53 mm + 30 mm offset, got {}", r.size_mm);
        assert_eq!(stage.decisions(), 1);
        // A primitive the decision refuses: an error, no reference; the filters keep their state.
        let mut bad = near.clone();
        let nan = Sphere { center_m: glam::Vec3::NAN, radius_m: 0.02 };
        bad.truth =
            Some(crate::runtime::messages::TruePercept { primitive: Primitive::Sphere(nan), face: None });
        let out = stage.process(&bad, &clock);
        assert!(out.decision_error.is_some_and(|e| e.contains("center_m")));
        assert_eq!(out.reference, None);
        assert!(out.filtered.is_some());
    }

    #[test]
    fn updates_apply_at_frame_boundaries() {
        let mut w = world();
        at_grasp_distance(&mut w);
        let mut stage = PerceptionStage::new(PerceptionParams {
            source: PerceptionSource::GroundTruth,
            ..Default::default()
        });
        let clock = ManualClock::new(Timestamp::ZERO);
        let f = w.render(0, Timestamp::ZERO, 0.0);
        assert_eq!(stage.process(&f, &clock).params_generation, 0);
        let mut p = stage.params().clone();
        p.decision.size_offset_mm = 10.0;
        p.filter.size_window = 1;
        stage.apply(ParamUpdate::Perception(Box::new(p)));
        let out = stage.process(&f, &clock);
        assert_eq!(out.params_generation, 1);
        let size = out.filtered.expect("filtered").size_mm;
        assert!((size - 63.0).abs() < 0.5, "the new offset and window are in force: {size}");
        stage.apply(ParamUpdate::ResetFilters);
        assert_eq!(stage.generation(), 2);
    }

    #[test]
    fn the_pipeline_models_the_rendered_can() {
        let mut w = world();
        at_grasp_distance(&mut w);
        let mut stage = PerceptionStage::new(PerceptionParams::default());
        let clock = ManualClock::new(Timestamp::ZERO);
        let out = stage.process(&w.render(0, Timestamp::ZERO, 0.0), &clock);
        assert_eq!(out.model, Some(ModelKind::Cylinder));
        assert!(out.detail.is_some());
        assert_eq!(out.decision.map(|d| d.grasp_type), Some(GraspType::Palmar));
    }
}
