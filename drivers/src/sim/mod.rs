//! Simulators: the D435 depth camera, the scenes of the paper, the virtual hand pose.
//!
//! - [`camera`]: [`D435Sim`] renders a [`Scene`] into a `DepthFrame` with the camera's
//!   artefacts ([`noise`]); [`raycast`] gives the ideal depth and per-pixel part labels.
//! - [`objects`], [`scenes`]: the sixteen Table 1 objects and the paper's Phase I and Phase II
//!   scenes with ground truth ([`table1`]).
//! - [`hand_pose`], [`approach`]: where the hand and camera are while approaching a target.

pub mod approach;
pub mod camera;
pub mod hand_pose;
pub mod noise;
pub mod objects;
pub mod raycast;
pub mod scene;
pub mod scenes;
pub mod shapes;
pub mod table1;

pub use approach::{ApproachError, ApproachParams, ApproachPath};
pub use camera::{D435Sim, D435SimParams, MinDepthBehaviour, SimParamsError};
pub use hand_pose::HandPose;
pub use raycast::{PixelLabel, RayCastImage};
pub use scene::{Approach, GroundTruth, Scene, SceneError, SceneId, ScenePart, Table, TargetSpec};
pub use scenes::{SceneSummary, build_scene, describe_scenes, scene_ids};
pub use shapes::{ClipPlane, PartShape};
