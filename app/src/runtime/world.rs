//! The simulated world of a trial: the scene at area A, the virtual prosthesis moving in it, the
//! D435 on the back of the hand, and the object between the fingers (paper 2.6, Figure 4A).
//!
//! - **Pose**: the user places the socket (`world_from_socket`); the wrist angle comes from the
//!   hand. The camera follows from the paper's frames (2.3):
//!   `world_from_camera = world_from_socket * socket_from_camera(wrist)`.
//! - **Camera**: [`World::render`] renders the simulated D435 ([`D435Sim`]) from the current
//!   camera pose at the frame's timestamp; frame `k` of a trial uses noise stream `k`, so a trial
//!   is deterministic for a seed. Each frame also carries the target's true primitive in the
//!   camera frame when the target lies in the paper's crop box ([`TruePercept`]), for the
//!   ground-truth perception mode that tells perception errors from control errors.
//! - **Contact**: the hand's grasp centre is a point fixed in the socket frame
//!   ([`WorldParams::grasp_center_in_socket_m`]). Once it is within
//!   [`WorldParams::contact_distance_m`] of the target's aim point, the target lies between the
//!   fingers: the world asks the hand for a contact of the target part's Table 1 grasp dimension
//!   (the simulated hand's [`dorsal_drivers::hand::ContactModel`]). When the hand reports a grip
//!   force of at least the holding force (5 N, robin), the target's rigid body is attached to the
//!   socket and moves with it; when the force is gone again it is let go where it is.
//! - **Rigid bodies**: the parts of one Table 1 object move together; the spray can's cap (02)
//!   sits on its body (03) (Table 1: "on top of 03"), so the two are one body.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::geometry::{Isometry3, UnitVec3};
use dorsal_core::hand::HandState;
use dorsal_core::perception::aimed_face::AimedFace;
use dorsal_core::shapes::{Cuboid, Cylinder, Primitive, Sphere};
use dorsal_core::time::Timestamp;
use dorsal_drivers::sim::{ApproachParams, ApproachPath, D435Sim, D435SimParams, Scene, TargetSpec};

use super::messages::{CameraFrame, TruePercept};

/// Objects that form one rigid body: the spray can's cap 02 on its body 03 (Table 1).
const JOINED_OBJECTS: [[u8; 2]; 1] = [[2, 3]];

/// Parameters of the simulated world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WorldParams {
    /// The simulated D435. Default [`D435SimParams::default`] (all artefacts on).
    pub camera: D435SimParams,
    /// Camera frame rate, Hz. Default 90 (paper 2.1: 424 x 240 at 90 fps).
    pub frame_rate_hz: f64,
    /// The wrist's range (paper 2.3).
    pub wrist_range: WristRange,
    /// Where the camera sits on the hand ([`CameraMount::default`]).
    pub mount: CameraMount,
    /// The approach paths ([`ApproachParams::default`]: from 0.6 m to 0.2 m).
    pub approach: ApproachParams,
    /// The point between thumb and fingers where a grasped object sits, socket frame, metres.
    /// Default (0, 0, 0.10): on the wrist's rotation axis (the Michelangelo's palm is centred on
    /// it, so turning the wrist does not move the grasp), 100 mm forward of the wrist joint:
    /// own estimate for an adult-sized hand, whose palm centre lies about 40 mm beyond the
    /// camera's 60 mm mount position ([`CameraMount::default`]).
    pub grasp_center_in_socket_m: Vec3,
    /// The target is between the fingers when the grasp centre is this close to its aim point,
    /// metres. Default 0.02: the scripted reach ends on the aim point; 2 cm is the slack of a
    /// hand that closes around an object rather than on a point.
    pub contact_distance_m: f32,
    /// Grip force from which the object is held and moves with the hand, newtons. Default 5 N
    /// (robin, facts.md "Control").
    pub hold_force_n: f32,
    /// Half side of the crop box across the optical axis, metres, for the ground truth's
    /// visibility. Default 0.075 (paper 2.3: 150 x 150 mm).
    pub crop_half_width_m: f32,
    /// Near end of the crop box along the optical axis, metres. Default 0.115 (paper 2.3).
    pub crop_near_m: f32,
    /// Far end of the crop box, metres. Default 0.365 (paper 2.3: 250 mm deep from 115 mm).
    pub crop_far_m: f32,
}

impl Default for WorldParams {
    fn default() -> Self {
        Self {
            camera: D435SimParams::default(),
            frame_rate_hz: 90.0,
            wrist_range: WristRange::default(),
            mount: CameraMount::default(),
            approach: ApproachParams::default(),
            grasp_center_in_socket_m: Vec3::new(0.0, 0.0, 0.10),
            contact_distance_m: 0.02,
            hold_force_n: 5.0,
            crop_half_width_m: 0.075,
            crop_near_m: 0.115,
            crop_far_m: 0.365,
        }
    }
}

/// Where the target object is with respect to the hand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactPhase {
    /// Not between the fingers.
    Free,
    /// Between the fingers, not (yet) held.
    BetweenFingers,
    /// Held: it moves with the hand.
    Held,
    /// Was held and has been let go.
    LetGo,
}

/// A change the world made, for the trial's event list.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum WorldEvent {
    /// The contact phase changed.
    Contact {
        /// The new phase.
        phase: ContactPhase,
    },
}

/// An error building the world.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldError(pub String);

impl std::fmt::Display for WorldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for WorldError {}

/// The simulated world (see the module docs).
#[derive(Clone, Debug)]
pub struct World {
    params: WorldParams,
    scene: Scene,
    target: TargetSpec,
    path: ApproachPath,
    camera: D435Sim,
    body_parts: Vec<usize>,
    initial_part_poses: Vec<Isometry3>,
    world_from_socket: Isometry3,
    wrist_rad: f32,
    phase: ContactPhase,
    socket_from_parts: Vec<Isometry3>,
    frames_rendered: u64,
}

fn joined(a: u8, b: u8) -> bool {
    a == b || JOINED_OBJECTS.iter().any(|pair| pair.contains(&a) && pair.contains(&b))
}

/// A primitive moved by `t` (`t` maps the primitive's frame into the new one).
pub fn transform_primitive(p: &Primitive, t: &Isometry3) -> Option<Primitive> {
    let axis = |a: UnitVec3| UnitVec3::new(t.transform_vector(a.get()));
    Some(match p {
        Primitive::Sphere(s) => Primitive::Sphere(Sphere::new(t.transform_point(s.center_m), s.radius_m)?),
        Primitive::Cylinder(c) => Primitive::Cylinder(Cylinder {
            center_m: t.transform_point(c.center_m),
            axis: axis(c.axis)?,
            radius_m: c.radius_m,
            length_m: c.length_m,
        }),
        Primitive::Cuboid(b) => Primitive::Cuboid(Cuboid {
            center_m: t.transform_point(b.center_m),
            axes: [axis(b.axes[0])?, axis(b.axes[1])?, axis(b.axes[2])?],
            dims_m: b.dims_m,
        }),
    })
}

/// The face of a true cuboid (camera frame) turned most towards the camera: the face the user
/// aims at from the approach side. `socket_from_camera` gives the socket z axis for the hit
/// point.
pub fn facing_face(cuboid: &Cuboid, socket_from_camera: &Isometry3) -> Option<AimedFace> {
    let to_camera = (-cuboid.center_m).try_normalize()?;
    let (normal_axis, _) = (0..3)
        .map(|i| (i, cuboid.axes[i].get().dot(to_camera).abs()))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))?;
    let n = cuboid.axes[normal_axis].get();
    let normal = if n.dot(to_camera) >= 0.0 { n } else { -n };
    let center_m = cuboid.center_m + normal * (0.5 * cuboid.dims_m[normal_axis]);
    let (a, b) = ((normal_axis + 1) % 3, (normal_axis + 2) % 3);
    let (long, short) = if cuboid.dims_m[a] >= cuboid.dims_m[b] { (a, b) } else { (b, a) };
    let camera_from_socket = socket_from_camera.inverse();
    let origin = camera_from_socket.transform_point(Vec3::ZERO);
    let dir = camera_from_socket.transform_vector(Vec3::Z);
    let denom = dir.dot(normal);
    let hit_m = if denom.abs() > f32::EPSILON {
        origin + dir * ((center_m - origin).dot(normal) / denom)
    } else {
        center_m
    };
    Some(AimedFace {
        normal_axis,
        center_m,
        normal: UnitVec3::new(normal)?,
        length_axis: cuboid.axes[long],
        width_axis: cuboid.axes[short],
        length_m: cuboid.dims_m[long],
        width_m: cuboid.dims_m[short],
        hit_m,
    })
}

impl World {
    /// The world of `scene` with its target at `place`; the camera noise uses `seed`. The hand
    /// starts at the beginning of the approach path at `initial_wrist_rad`.
    pub fn new(
        scene: Scene,
        place: u8,
        params: WorldParams,
        seed: u64,
        initial_wrist_rad: f32,
    ) -> Result<Self, WorldError> {
        if !(params.frame_rate_hz.is_finite() && params.frame_rate_hz > 0.0) {
            return Err(WorldError(format!(
                "WorldParams.frame_rate_hz = {} must be positive",
                params.frame_rate_hz
            )));
        }
        if !(params.contact_distance_m.is_finite() && params.contact_distance_m > 0.0) {
            return Err(WorldError(format!(
                "WorldParams.contact_distance_m = {} must be positive",
                params.contact_distance_m
            )));
        }
        if !params.grasp_center_in_socket_m.is_finite() {
            return Err(WorldError("WorldParams.grasp_center_in_socket_m must be finite".into()));
        }
        let target = scene.target_or_err(place).map_err(|e| WorldError(e.to_string()))?.clone();
        let path = ApproachPath::new(&target, &params.approach, params.wrist_range, params.mount)
            .map_err(|e| WorldError(e.to_string()))?;
        let camera = D435Sim::new(params.camera, seed).map_err(|e| WorldError(e.to_string()))?;
        let target_object =
            scene.parts.get(target.part).map(|p| p.object_id).unwrap_or(target.ground_truth.object_id);
        let body_parts: Vec<usize> = scene
            .parts
            .iter()
            .enumerate()
            .filter(|(_, p)| joined(p.object_id, target_object))
            .map(|(i, _)| i)
            .collect();
        let initial_part_poses = scene.parts.iter().map(|p| p.world_from_part).collect();
        let start = path.pose_at(0.0, initial_wrist_rad);
        Ok(Self {
            params,
            scene,
            target,
            path,
            camera,
            body_parts,
            initial_part_poses,
            world_from_socket: start.world_from_socket,
            wrist_rad: start.wrist_rad,
            phase: ContactPhase::Free,
            socket_from_parts: Vec::new(),
            frames_rendered: 0,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &WorldParams {
        &self.params
    }

    /// The scene as it is now (the target moves when carried).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The target.
    pub fn target(&self) -> &TargetSpec {
        &self.target
    }

    /// The approach path to the target.
    pub fn path(&self) -> &ApproachPath {
        &self.path
    }

    /// Where the socket is.
    pub fn world_from_socket(&self) -> Isometry3 {
        self.world_from_socket
    }

    /// The wrist angle the world uses, radians.
    pub fn wrist_rad(&self) -> f32 {
        self.wrist_rad
    }

    /// The contact phase.
    pub fn contact_phase(&self) -> ContactPhase {
        self.phase
    }

    /// Frames rendered so far.
    pub fn frames_rendered(&self) -> u64 {
        self.frames_rendered
    }

    /// The camera pose now.
    pub fn world_from_camera(&self) -> Isometry3 {
        self.world_from_socket * self.socket_from_camera()
    }

    /// `socket_from_camera` at the current wrist angle.
    pub fn socket_from_camera(&self) -> Isometry3 {
        socket_from_camera(self.wrist_rad, &self.params.wrist_range, &self.params.mount)
    }

    /// The grasp centre, world frame, metres.
    pub fn grasp_center_m(&self) -> Vec3 {
        self.world_from_socket.transform_point(self.params.grasp_center_in_socket_m)
    }

    /// The target's aim point now (it moves when carried), world frame, metres.
    pub fn aim_point_m(&self) -> Vec3 {
        let moved = self.part_motion(self.target.part);
        moved.transform_point(self.target.aim_point_m)
    }

    /// How the part has moved since the start: `world_from_part_now * part_from_world_start`.
    fn part_motion(&self, part: usize) -> Isometry3 {
        match (self.scene.parts.get(part), self.initial_part_poses.get(part)) {
            (Some(p), Some(start)) => p.world_from_part * start.inverse(),
            _ => Isometry3::IDENTITY,
        }
    }

    /// How far the target has been moved since the start, world frame, metres.
    pub fn target_displacement_m(&self) -> Vec3 {
        self.aim_point_m() - self.target.aim_point_m
    }

    /// Places the socket (non-finite poses are ignored) and sets the wrist angle the camera pose
    /// uses (clamped to the range; non-finite keeps the previous angle).
    pub fn set_hand(&mut self, world_from_socket: Isometry3, wrist_rad: f32) {
        if world_from_socket.rotation.is_finite() && world_from_socket.translation_m.is_finite() {
            self.world_from_socket = world_from_socket;
        }
        if wrist_rad.is_finite() {
            self.wrist_rad = self.params.wrist_range.clamp(wrist_rad);
        }
        if self.phase == ContactPhase::Held {
            let parts = &mut self.scene.parts;
            for (&i, s_from_p) in self.body_parts.iter().zip(&self.socket_from_parts) {
                if let Some(p) = parts.get_mut(i) {
                    p.world_from_part = world_from_socket * *s_from_p;
                }
            }
        }
    }

    /// Updates the contact from the hand's newest state (`None`: no news, the phase can still
    /// change with the pose) and returns the phase change, if any.
    pub fn update_contact(&mut self, hand: Option<&HandState>) -> Option<WorldEvent> {
        let near = self.grasp_center_m().distance(self.aim_point_m()) <= self.params.contact_distance_m;
        let force = hand.map(|h| h.grip_force_n).filter(|f| f.is_finite());
        let next = match self.phase {
            ContactPhase::Free if near => ContactPhase::BetweenFingers,
            ContactPhase::BetweenFingers if force.is_some_and(|f| f >= self.params.hold_force_n) => {
                ContactPhase::Held
            }
            ContactPhase::BetweenFingers if !near => ContactPhase::Free,
            ContactPhase::Held if force.is_some_and(|f| f <= 0.0) => ContactPhase::LetGo,
            p => p,
        };
        if next == self.phase {
            return None;
        }
        if next == ContactPhase::Held {
            let socket_from_world = self.world_from_socket.inverse();
            self.socket_from_parts = self
                .body_parts
                .iter()
                .filter_map(|&i| self.scene.parts.get(i))
                .map(|p| socket_from_world * p.world_from_part)
                .collect();
        }
        self.phase = next;
        Some(WorldEvent::Contact { phase: next })
    }

    /// The object width the hand should feel between its fingers now, millimetres: the target's
    /// Table 1 grasp dimension while it is between the fingers or held, else `None`.
    pub fn object_width_mm(&self) -> Option<f32> {
        match self.phase {
            ContactPhase::BetweenFingers | ContactPhase::Held => Some(self.target.ground_truth.grasp_dim_mm),
            ContactPhase::Free | ContactPhase::LetGo => None,
        }
    }

    /// The target's true primitive in the current camera frame, when its aim point lies in the
    /// crop box.
    pub fn true_percept(&self) -> Option<TruePercept> {
        let camera_from_world = self.world_from_camera().inverse();
        let aim_c = camera_from_world.transform_point(self.aim_point_m());
        let p = &self.params;
        let inside = aim_c.x.abs() <= p.crop_half_width_m
            && aim_c.y.abs() <= p.crop_half_width_m
            && (p.crop_near_m..=p.crop_far_m).contains(&aim_c.z);
        if !inside {
            return None;
        }
        let world_prim = self.scene.parts.get(self.target.part)?.true_primitive()?;
        let primitive = transform_primitive(&world_prim, &camera_from_world)?;
        let face = match &primitive {
            Primitive::Cuboid(b) => facing_face(b, &self.socket_from_camera()),
            _ => None,
        };
        Some(TruePercept { primitive, face })
    }

    /// The time of frame `index` at the configured frame rate.
    pub fn frame_time(&self, index: u64) -> Timestamp {
        Timestamp::from_ns((index as f64 * 1e9 / self.params.frame_rate_hz).round() as u64)
    }

    /// What the camera needs to render frame `index` at `timestamp` from the current pose,
    /// without holding the world while it renders. `reported_wrist_rad` is the wrist angle the
    /// hand reported (what perception is told; the camera itself sits at the world's wrist
    /// angle); non-finite means the world's. Counts the frame in [`World::frames_rendered`].
    pub fn frame_job(&mut self, index: u64, timestamp: Timestamp, reported_wrist_rad: f32) -> FrameJob {
        self.frames_rendered += 1;
        let wrist = if reported_wrist_rad.is_finite() {
            self.params.wrist_range.clamp(reported_wrist_rad)
        } else {
            self.wrist_rad
        };
        FrameJob {
            scene: self.scene.clone(),
            world_from_camera: self.world_from_camera(),
            wrist_rad: wrist,
            socket_from_camera: socket_from_camera(wrist, &self.params.wrist_range, &self.params.mount),
            truth: self.true_percept(),
            index,
            timestamp,
        }
    }

    /// Renders frame `index` at `timestamp` from the current camera pose (see
    /// [`World::frame_job`]).
    pub fn render(&mut self, index: u64, timestamp: Timestamp, reported_wrist_rad: f32) -> CameraFrame {
        let job = self.frame_job(index, timestamp, reported_wrist_rad);
        job.render(&self.camera)
    }

    /// The simulated camera.
    pub fn camera(&self) -> &D435Sim {
        &self.camera
    }
}

/// One frame to render: a copy of the scene and the poses at capture time.
#[derive(Clone, Debug)]
pub struct FrameJob {
    /// The scene at capture time.
    pub scene: Scene,
    /// The camera pose.
    pub world_from_camera: Isometry3,
    /// The wrist angle perception is told, radians.
    pub wrist_rad: f32,
    /// `socket_from_camera` at that wrist angle.
    pub socket_from_camera: Isometry3,
    /// The target's true primitive, if in the crop box.
    pub truth: Option<TruePercept>,
    /// Frame index (the camera's noise stream).
    pub index: u64,
    /// Capture time.
    pub timestamp: Timestamp,
}

impl FrameJob {
    /// Renders the frame with `camera`.
    pub fn render(&self, camera: &D435Sim) -> CameraFrame {
        CameraFrame {
            depth: camera.render(&self.scene, &self.world_from_camera, self.timestamp, self.index),
            wrist_rad: self.wrist_rad,
            socket_from_camera: self.socket_from_camera,
            truth: self.truth,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dorsal_core::hand::GraspType;
    use dorsal_drivers::sim::{SceneId, build_scene};

    fn world(id: &str, place: u8) -> World {
        let scene = build_scene(id.parse::<SceneId>().expect("scene id")).expect("scene");
        World::new(scene, place, WorldParams::default(), 1, 0.0).expect("world")
    }

    fn hand(force_n: f32) -> HandState {
        HandState {
            timestamp: Timestamp::ZERO,
            wrist_rad: 0.0,
            aperture_mm: 80.0,
            grasp_type: GraspType::Palmar,
            thumb_in_transition: false,
            grip_force_n: force_n,
            main_drive_raw: 200,
            emg_counts: [0; 8],
        }
    }

    #[test]
    fn the_target_is_seen_at_the_end_of_the_approach_and_not_at_the_start() {
        let mut w = world("phase1/03", 1);
        assert!(w.true_percept().is_none(), "0.6 m away the can is beyond the crop box");
        let end = w.path().pose_at(1.0, 0.0);
        w.set_hand(end.world_from_socket, end.wrist_rad);
        let truth = w.true_percept().expect("in the crop box");
        match truth.primitive {
            Primitive::Cylinder(c) => {
                assert!((c.center_m - Vec3::new(0.0, 0.0, 0.2)).length() < 1e-4, "{:?}", c.center_m);
                assert!((c.radius_m - 0.0265).abs() < 1e-6);
            }
            other => panic!("expected the can's cylinder, got {other:?}"),
        }
        let frame = w.render(0, Timestamp::from_ns(5), f32::NAN);
        assert_eq!(frame.depth.frame_index, 0);
        assert_eq!(frame.depth.timestamp, Timestamp::from_ns(5));
        assert!(frame.depth.valid_fraction() > 0.1);
        assert_eq!(w.frames_rendered(), 1);
    }

    #[test]
    fn the_object_is_held_carried_and_let_go() {
        let mut w = world("phase1/02", 1);
        let end = w.path().pose_at(1.0, 0.0);
        w.set_hand(end.world_from_socket, 0.0);
        assert_eq!(w.update_contact(Some(&hand(0.0))), None);
        assert_eq!(w.object_width_mm(), None);
        // Reach: bring the grasp centre onto the aim point.
        let delta = w.aim_point_m() - w.grasp_center_m();
        let reach =
            Isometry3::new(end.world_from_socket.rotation, end.world_from_socket.translation_m + delta);
        w.set_hand(reach, 0.0);
        assert_eq!(
            w.update_contact(Some(&hand(0.0))),
            Some(WorldEvent::Contact { phase: ContactPhase::BetweenFingers })
        );
        assert_eq!(w.object_width_mm(), Some(34.0), "the cap's Table 1 grasp dimension");
        assert_eq!(
            w.update_contact(Some(&hand(12.0))),
            Some(WorldEvent::Contact { phase: ContactPhase::Held })
        );
        // Carry 0.5 m to the right: the cap and the can's body (one rigid body) move with it.
        let carried = Isometry3::new(reach.rotation, reach.translation_m + Vec3::new(0.5, 0.0, 0.0));
        w.set_hand(carried, 0.0);
        assert!((w.target_displacement_m() - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-4);
        let body = w.scene().parts.iter().find(|p| p.object_id == 3).expect("the can body");
        let start_x = dorsal_drivers::sim::scenes::AREA_A_M.x;
        assert!((body.center_m().x - (start_x + 0.5)).abs() < 1e-4);
        assert_eq!(
            w.update_contact(Some(&hand(0.0))),
            Some(WorldEvent::Contact { phase: ContactPhase::LetGo })
        );
        // Let go: the hand moves away, the object stays.
        w.set_hand(reach, 0.0);
        assert!((w.target_displacement_m() - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-4);
        assert_eq!(w.object_width_mm(), None);
    }

    #[test]
    fn the_facing_cuboid_face_has_the_grasp_dimension_as_width() {
        // Box 13 from the front: the 65 x 25 face.
        let mut w = world("phase2/B", 1);
        let end = w.path().pose_at(1.0, 0.0);
        w.set_hand(end.world_from_socket, 0.0);
        let truth = w.true_percept().expect("visible");
        let face = truth.face.expect("a cuboid has a face");
        assert!((face.width_m - 0.025).abs() < 1e-5, "{face:?}");
        assert!((face.length_m - 0.065).abs() < 1e-5, "{face:?}");
        assert!(face.normal.get().z < -0.9, "the face looks back at the camera");
    }

    #[test]
    fn bad_parameters_are_named() {
        let scene = build_scene(SceneId::Phase1(1)).expect("scene");
        let p = WorldParams { frame_rate_hz: 0.0, ..WorldParams::default() };
        let e = World::new(scene.clone(), 1, p, 0, 0.0).expect_err("rejected");
        assert!(e.0.contains("frame_rate_hz"));
        let e = World::new(scene, 3, WorldParams::default(), 0, 0.0).expect_err("no place 3");
        assert!(e.0.contains("place 3"), "{e}");
    }
}
