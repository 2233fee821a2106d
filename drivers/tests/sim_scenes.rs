//! The scene library against Table 1 (paper 2.6, `drivers/data/table1.json`).

use std::collections::BTreeMap;

use dorsal_core::geometry::Isometry3;
use dorsal_core::shapes::{ModelKind, Primitive};
use dorsal_core::time::Timestamp;
use dorsal_drivers::sim::raycast::PixelLabel;
use dorsal_drivers::sim::scenes::{AREA_A_M, AREA_B_M};
use dorsal_drivers::sim::{
    Approach, D435Sim, D435SimParams, PartShape, Scene, SceneError, SceneId, build_scene, describe_scenes, scene_ids,
};
use glam::{Quat, Vec3};
use parry3d::math::Pose;
use serde_json::Value;

const TABLE1: &str = include_str!("../data/table1.json");

fn table1_objects() -> Vec<Value> {
    let v: Value = serde_json::from_str(TABLE1).expect("table1.json is JSON");
    v["objects"].as_array().expect("an objects array").clone()
}

fn all_scenes() -> Vec<Scene> {
    scene_ids().into_iter().map(|id| build_scene(id).expect("library scene")).collect()
}

fn pose(t: &Isometry3) -> Pose {
    Pose::from_parts(t.translation_m, t.rotation)
}

#[test]
fn every_scene_builds_with_its_targets() {
    let ids = scene_ids();
    assert_eq!(ids.len(), 14);
    for id in &ids {
        assert_eq!(id.to_string().parse::<SceneId>().unwrap(), *id);
        let scene = build_scene(*id).unwrap();
        assert_eq!(scene.id, Some(*id));
        let places: Vec<u8> = scene.targets.iter().map(|t| t.place).collect();
        match id {
            SceneId::Phase1(_) => assert_eq!(places, vec![1]),
            SceneId::Phase2(_) => assert_eq!(places, vec![1, 2, 3, 4]),
        }
        assert_eq!(scene.default_target().unwrap().place, 1);
        for t in &scene.targets {
            assert!(scene.parts[t.part].ground_truth.as_ref() == Some(&t.ground_truth));
            assert_eq!(t.approach, t.ground_truth.approach);
        }
        let err = scene.target_or_err(5).unwrap_err();
        assert!(matches!(err, SceneError::UnknownTarget { place: 5, .. }), "{err}");
    }
    // Phase I 02 and 03 are the same spray can with different targets.
    let (p2, p3) = (build_scene(SceneId::Phase1(2)).unwrap(), build_scene(SceneId::Phase1(3)).unwrap());
    assert_eq!(p2.parts, p3.parts);
    assert_eq!(p2.targets[0].ground_truth.tag, "cap_wd_spray");
    assert_eq!(p3.targets[0].ground_truth.tag, "can_wd_spray");
    // Phase II A2 and A3 are cap and body of one spray can.
    let a = build_scene(SceneId::Phase2('A')).unwrap();
    let (cap, body) = (&a.parts[a.target(2).unwrap().part], &a.parts[a.target(3).unwrap().part]);
    let axis_gap = (cap.center_m() - body.center_m()).truncate().length();
    assert!(axis_gap < 1e-6, "cap off the body's axis by {axis_gap}");
    assert!((cap.center_m().z - (0.132 + 0.0135)).abs() < 1e-5);
    assert!(matches!(build_scene(SceneId::Phase1(11)), Err(SceneError::UnknownScene(_))));
    assert!(matches!(build_scene(SceneId::Phase2('E')), Err(SceneError::UnknownScene(_))));
    assert!("phase2/Q".parse::<SceneId>().unwrap_err().to_string().contains("phase2/Q"));
    assert!(((AREA_B_M - AREA_A_M).length() - 0.5).abs() < 1e-6);
}

#[test]
fn ground_truth_matches_table1_for_all_sixteen_objects() {
    let scenes = all_scenes();
    let mut seen = BTreeMap::new();
    for obj in table1_objects() {
        let id = obj["id"].as_u64().unwrap() as u8;
        for (phase, key) in [(1, "phase1"), (2, "phase2")] {
            if obj[key].is_null() {
                continue;
            }
            let targets: Vec<_> = scenes
                .iter()
                .filter(|s| matches!((phase, s.id.unwrap()), (1, SceneId::Phase1(_)) | (2, SceneId::Phase2(_))))
                .flat_map(|s| s.targets.iter().map(move |t| (s.id.unwrap(), t)))
                .filter(|(_, t)| t.ground_truth.object_id == id)
                .collect();
            assert_eq!(targets.len(), 1, "object {id} in phase {phase}: {} targets", targets.len());
            let (scene_id, t) = targets[0];
            let gt = &t.ground_truth;
            assert_eq!(gt.tag, obj["tag"].as_str().unwrap());
            assert_eq!(gt.kind.name(), obj["model"].as_str().unwrap());
            assert_eq!(gt.grasp.name(), obj["grasp"].as_str().unwrap());
            assert_eq!(gt.approach.name(), obj[key]["approach"].as_str().unwrap(), "object {id} phase {phase}");
            assert!((gt.grasp_dim_mm - obj["grasp_dim_mm"].as_f64().unwrap() as f32).abs() < 1e-6);
            let dims: Vec<f32> = obj["dims_mm"].as_array().unwrap().iter().map(|d| d.as_f64().unwrap() as f32).collect();
            assert_eq!(gt.dims_mm, dims);
            assert_eq!(gt.transparent, obj["transparent"].as_bool().unwrap_or(false));
            match (phase, scene_id) {
                (1, SceneId::Phase1(n)) => {
                    assert_eq!(n, id.clamp(1, 10));
                    assert_eq!(t.place, 1);
                }
                (2, SceneId::Phase2(letter)) => {
                    assert_eq!(format!("{letter}{}", t.place), obj["phase2"]["scene"].as_str().unwrap());
                }
                _ => panic!("object {id} in the wrong phase's scene {scene_id}"),
            }
            seen.insert((id, phase), scene_id);
        }
    }
    assert_eq!(seen.len(), 16 + 10);
}

#[test]
fn parts_have_table1_dimensions() {
    for scene in all_scenes() {
        for t in &scene.targets {
            let part = &scene.parts[t.part];
            let gt = &t.ground_truth;
            let mm = |m: f32| m * 1000.0;
            let close = |a: f32, b: f32| (a - b).abs() < 0.01;
            match (&part.shape, part.true_primitive().unwrap()) {
                (PartShape::Ball(_), Primitive::Sphere(s)) => {
                    assert_eq!(gt.kind, ModelKind::Sphere);
                    assert!(close(mm(s.diameter_m()), gt.dims_mm[0]), "{}", part.name);
                }
                (PartShape::Cylinder(_), Primitive::Cylinder(c)) => {
                    assert!(close(mm(c.diameter_m()), gt.dims_mm[0]), "{}", part.name);
                    assert!(close(mm(c.length_m), gt.dims_mm[1]), "{}", part.name);
                }
                (PartShape::Cuboid(_) | PartShape::RoundedSlab(_), prim) => {
                    let mut ours: Vec<f32> = (part.shape.half_extents_m() * 2000.0).to_array().to_vec();
                    ours.sort_by(f32::total_cmp);
                    let mut theirs = gt.dims_mm.clone();
                    theirs.sort_by(f32::total_cmp);
                    for (a, b) in ours.iter().zip(&theirs) {
                        assert!(close(*a, *b), "{}: {ours:?} vs {theirs:?}", part.name);
                    }
                    if let Primitive::Cylinder(spine) = prim {
                        // The wallet: its spine is a 26 mm cylinder along the 200 mm edge.
                        assert_eq!(gt.object_id, 14);
                        assert!(close(mm(spine.diameter_m()), 26.0) && close(mm(spine.length_m), 200.0));
                    }
                }
                (shape, prim) => panic!("{}: shape {shape:?} with primitive {prim:?}", part.name),
            }
        }
    }
}

/// The face of a box seen from the approach: (width, length) in millimetres.
fn seen_face_mm(world_from_part: &Isometry3, dims_mm: Vec3, approach_dir: Vec3) -> (f32, f32) {
    let axes = [Vec3::X, Vec3::Y, Vec3::Z].map(|a| world_from_part.transform_vector(a));
    let facing = |i: usize| axes[i].dot(approach_dir).abs();
    let normal = if facing(0) >= facing(1) && facing(0) >= facing(2) { 0 } else if facing(1) >= facing(2) { 1 } else { 2 };
    let d = dims_mm.to_array();
    let others: Vec<f32> = (0..3).filter(|&i| i != normal).map(|i| d[i]).collect();
    (others[0].min(others[1]), others[0].max(others[1]))
}

#[test]
fn boxes_show_the_grasp_dimension_as_the_width_of_the_face_seen() {
    let expected: BTreeMap<(char, u8), (f32, f32)> = [
        (('1', 1), (91.0, 143.0)),
        (('1', 7), (34.0, 175.0)),
        (('1', 8), (52.0, 143.0)),
        (('2', 1), (91.0, 143.0)),
        (('2', 7), (34.0, 175.0)),
        (('2', 8), (52.0, 143.0)),
        (('2', 11), (55.0, 95.0)),
        (('2', 13), (25.0, 65.0)),
        (('2', 15), (17.0, 58.0)),
    ]
    .into_iter()
    .collect();
    let mut checked = 0;
    for scene in all_scenes() {
        let phase = match scene.id.unwrap() {
            SceneId::Phase1(_) => '1',
            SceneId::Phase2(_) => '2',
        };
        for t in &scene.targets {
            let part = &scene.parts[t.part];
            let PartShape::Cuboid(c) = &part.shape else { continue };
            let face = seen_face_mm(&part.world_from_part, c.half_extents * 2000.0, t.approach_dir.get());
            let want = expected[&(phase, t.ground_truth.object_id)];
            assert!((face.0 - want.0).abs() < 0.01 && (face.1 - want.1).abs() < 0.01, "{}: {face:?}", part.name);
            assert!((face.0 - t.ground_truth.grasp_dim_mm).abs() < 0.01);
            checked += 1;
        }
    }
    assert_eq!(checked, expected.len());
}

#[test]
fn phase2_objects_stand_close_but_apart_on_the_table() {
    for scene in all_scenes() {
        let table = scene.table.unwrap();
        // Every object rests on the table top.
        let mut lowest: BTreeMap<u8, f32> = BTreeMap::new();
        for p in &scene.parts {
            let aabb = p.shape.to_shared_shape().compute_aabb(&pose(&p.world_from_part));
            let z = lowest.entry(p.object_id).or_insert(f32::MAX);
            *z = z.min(aabb.mins.z);
            assert!(table.covers(p.center_m().x, p.center_m().y), "{} off the table", p.name);
            assert!((p.center_m().truncate() - AREA_A_M.truncate()).length() < 0.2, "{} far from area A", p.name);
        }
        for (object, z) in &lowest {
            // The spray cap (02) sits on its can, not on the table.
            if *object != 2 {
                assert!(z.abs() < 2e-4, "object {object} lowest point at {z} m in {}", scene.name());
            }
        }
        if !matches!(scene.id, Some(SceneId::Phase2(_))) {
            continue;
        }
        let objects: Vec<u8> = lowest.keys().copied().filter(|&o| o != 2).collect();
        // Scene A's spray can holds two places (A2, A3).
        assert_eq!(objects.len(), if scene.id == Some(SceneId::Phase2('A')) { 3 } else { 4 });
        for &a in &objects {
            let mut nearest = f32::MAX;
            for &b in objects.iter().filter(|&&b| b != a) {
                for pa in scene.parts.iter().filter(|p| p.object_id == a || (a == 3 && p.object_id == 2)) {
                    for pb in scene.parts.iter().filter(|p| p.object_id == b || (b == 3 && p.object_id == 2)) {
                        let d = parry3d::query::distance(
                            &pose(&pa.world_from_part),
                            pa.shape.to_shared_shape().as_ref(),
                            &pose(&pb.world_from_part),
                            pb.shape.to_shared_shape().as_ref(),
                        )
                        .unwrap();
                        nearest = nearest.min(d.distance);
                    }
                }
            }
            assert!((0.01..0.08).contains(&nearest), "object {a} in {}: nearest neighbour {nearest} m", scene.name());
        }
    }
}

#[test]
fn clear_parts_read_through_in_library_scenes() {
    let sim = D435Sim::new(D435SimParams::ideal(), 0).unwrap();
    // Deodorant cap 16 from straight above: the centre ray meets the opaque dome with nothing
    // clear in front of it.
    let c = build_scene(SceneId::Phase2('C')).unwrap();
    let t = c.target(4).unwrap();
    let cam = Isometry3::new(Quat::from_rotation_arc(Vec3::Z, Vec3::NEG_Z), t.aim_point_m + Vec3::Z * 0.2);
    let ideal = sim.ray_cast(&c, &cam);
    let (u, v) = (212, 118);
    let i = v * 424 + u;
    assert_eq!(ideal.label(u as u32, v as u32), PixelLabel::Part(t.part));
    assert!((ideal.z_m[i] - 0.181).abs() < 1e-3, "dome depth {}", ideal.z_m[i]);
    assert!(ideal.clear_z_m[i].is_infinite(), "clear surface at {}", ideal.clear_z_m[i]);
    // From the side, low down, the ray passes the clear rim and reads through it.
    let r = 0.019;
    let rim = t.aim_point_m - Vec3::Z * (0.65 * r);
    let cam = Isometry3::new(Quat::from_rotation_arc(Vec3::Z, Vec3::NEG_Y), rim + Vec3::Y * 0.2);
    let ideal = sim.ray_cast(&c, &cam);
    assert!(ideal.clear_z_m[i] < ideal.z_m[i], "rim {} before {}", ideal.clear_z_m[i], ideal.z_m[i]);
    assert!((ideal.clear_z_m[i] - (0.2 - r * (1.0f32 - 0.65 * 0.65).sqrt())).abs() < 1e-3);
    assert_ne!(ideal.label(u as u32, v as u32), PixelLabel::Part(t.part));
    // Bottle 09 from the front: below the label the clear base shows the table behind it.
    let p9 = build_scene(SceneId::Phase1(9)).unwrap();
    let t = &p9.targets[0];
    let below = t.aim_point_m - Vec3::Z * 0.055;
    let dir = t.approach_dir.get();
    let cam = Isometry3::new(Quat::from_rotation_arc(Vec3::Z, dir), below - dir * 0.2);
    let ideal = sim.ray_cast(&p9, &cam);
    let i = 118 * 424 + 212;
    assert!(ideal.clear_z_m[i].is_finite() && (ideal.clear_z_m[i] - (0.2 - 0.0315)).abs() < 3e-3);
    assert!(ideal.z_m[i] > 0.3 && ideal.z_m[i].is_finite(), "seen through the bottle: {}", ideal.z_m[i]);
    assert_eq!(ideal.label(212, 118), PixelLabel::Table);
    assert!(!matches!(ideal.label(212, 118), PixelLabel::Part(p) if p9.parts[p].object_id == 9));
    let frame = sim.render(&p9, &cam, Timestamp::ZERO, 0);
    assert!(frame.depth_m(212, 118).is_some_and(|z| z > 0.3));
}

#[test]
fn scene_listing_covers_every_part_and_target() {
    let list = describe_scenes().unwrap();
    assert_eq!(list.len(), 14);
    let json = serde_json::to_string(&list).unwrap();
    for obj in table1_objects() {
        assert!(json.contains(obj["tag"].as_str().unwrap()));
    }
    for (summary, scene) in list.iter().zip(all_scenes()) {
        assert_eq!(Some(summary.id), scene.id);
        assert_eq!(summary.parts.len(), scene.parts.len());
        assert_eq!(summary.targets.len(), scene.targets.len());
        for t in &summary.targets {
            assert!(summary.parts[t.part].ground_truth.is_some());
        }
    }
    let top = list.iter().flat_map(|s| &s.targets).filter(|t| t.approach == Approach::Top).count();
    // Top approaches: 04, 06, 08, 10 in Phase I; 04, 05, 08, 10, 12, 16 in Phase II.
    assert_eq!(top, 10);
}
