//! Parameter files name only what they change: every `...Params` struct a user can give as JSON
//! (`--params`, trial and experiment files, live settings) takes its defaults for the fields
//! left out, at any depth, and an empty object is the defaults.

use dorsal_core::control::{ControllerParams, EmgCalibrationParams, EmgParams, ModeParams, ThumbParams};
use dorsal_core::decision::{DecisionParams, FilterParams};
use dorsal_core::perception::crop::CropBoxParams;
use dorsal_core::perception::lccp::LccpParams;
use dorsal_core::perception::normals::NormalParams;
use dorsal_core::perception::pipeline::PipelineParams;
use dorsal_core::perception::supervoxel::SupervoxelParams;
use dorsal_core::perception::target::TargetParams;
use dorsal_core::perception::voxel::VoxelGridParams;
use dorsal_drivers::emg::{EmgSimParams, KeyDriveParams, ScriptedUserParams};
use dorsal_drivers::hand::{SimHandLinkParams, SimHandParams, WireParams};
use dorsal_drivers::sim::{ApproachParams, D435SimParams};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

/// `{}` gives the defaults, and so does the default's JSON with any one top-level field left out.
fn partial_objects_take_the_defaults<T: Default + PartialEq + std::fmt::Debug + Serialize + DeserializeOwned>(name: &str) {
    let empty: T = serde_json::from_value(json!({})).unwrap_or_else(|e| panic!("{name} from {{}}: {e}"));
    assert_eq!(empty, T::default(), "{name}");
    let Value::Object(full) = serde_json::to_value(T::default()).expect("serialises") else {
        panic!("{name} is not an object")
    };
    for field in full.keys() {
        let mut fewer = full.clone();
        fewer.remove(field);
        let parsed: T = serde_json::from_value(Value::Object(fewer)).unwrap_or_else(|e| panic!("{name} without {field}: {e}"));
        assert_eq!(parsed, T::default(), "{name} without {field}");
    }
}

#[test]
fn every_parameter_struct_takes_its_defaults_for_missing_fields() {
    partial_objects_take_the_defaults::<PipelineParams>("PipelineParams");
    partial_objects_take_the_defaults::<CropBoxParams>("CropBoxParams");
    partial_objects_take_the_defaults::<VoxelGridParams>("VoxelGridParams");
    partial_objects_take_the_defaults::<NormalParams>("NormalParams");
    partial_objects_take_the_defaults::<SupervoxelParams>("SupervoxelParams");
    partial_objects_take_the_defaults::<LccpParams>("LccpParams");
    partial_objects_take_the_defaults::<TargetParams>("TargetParams");
    partial_objects_take_the_defaults::<DecisionParams>("DecisionParams");
    partial_objects_take_the_defaults::<FilterParams>("FilterParams");
    partial_objects_take_the_defaults::<ControllerParams>("ControllerParams");
    partial_objects_take_the_defaults::<ModeParams>("ModeParams");
    partial_objects_take_the_defaults::<ThumbParams>("ThumbParams");
    partial_objects_take_the_defaults::<EmgParams>("EmgParams");
    partial_objects_take_the_defaults::<EmgCalibrationParams>("EmgCalibrationParams");
    partial_objects_take_the_defaults::<EmgSimParams>("EmgSimParams");
    partial_objects_take_the_defaults::<ScriptedUserParams>("ScriptedUserParams");
    partial_objects_take_the_defaults::<KeyDriveParams>("KeyDriveParams");
    partial_objects_take_the_defaults::<WireParams>("WireParams");
    partial_objects_take_the_defaults::<SimHandLinkParams>("SimHandLinkParams");
    partial_objects_take_the_defaults::<SimHandParams>("SimHandParams");
    partial_objects_take_the_defaults::<ApproachParams>("ApproachParams");
    partial_objects_take_the_defaults::<D435SimParams>("D435SimParams");
}

#[test]
fn one_nested_field_changes_that_field_only() {
    let p: PipelineParams =
        serde_json::from_value(json!({"segmentation": {"lccp": {"use_sanity_criterion": false}}})).expect("parses");
    let d = PipelineParams::default();
    assert!(!p.segmentation.lccp.use_sanity_criterion);
    let restored = PipelineParams {
        segmentation: dorsal_core::perception::segmentation::SegmentationParams {
            lccp: LccpParams { use_sanity_criterion: true, ..p.segmentation.lccp },
            ..p.segmentation
        },
        ..p.clone()
    };
    assert_eq!(restored, d);
}
