//! `dorsal render` and `dorsal fit` together on simulated views of Table 1 objects:
//! - a box that the fit sees as one plane is measured by that plane (paper 2.4 casts the aiming
//!   ray only when two or three faces are seen). Before, the ray passed beside the plane, met the
//!   side of the one-plane box's 5 mm placeholder depth and reported a 5 mm grasping width;
//! - views where LCCP merges the object with the table: the finer retry keeps a grazing top face
//!   with its box, and the support split takes objects off the table (before, the target was
//!   the table, a 150 mm "cuboid" the size of the crop box).

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn dorsal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dorsal")).args(args).output().expect("dorsal runs")
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dorsal-fit-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

/// Renders a simulated view to the PCD file `out` with `dorsal render` and the scene options
/// `args`.
fn render(args: &[&str], out: &str) {
    let args: Vec<&str> = ["render"].iter().chain(args).chain(&["--out", out]).copied().collect();
    let out = dorsal(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// The `dorsal fit --json` report of `scene` / `target` rendered from `distance_m` at wrist
/// angle `wrist_deg`.
fn fit_view(scene: &str, target: &str, distance_m: &str, wrist_deg: &str) -> Value {
    let pcd = tmp(&format!("{}_{target}_{distance_m}_{wrist_deg}.pcd", scene.replace('/', "_")));
    let pcd = pcd.to_str().expect("utf-8 path");
    let wrist = format!("--wrist-deg={wrist_deg}");
    render(&["--scene", scene, "--target", target, "--distance-m", distance_m, &wrist], pcd);
    let out = dorsal(&["fit", pcd, &wrist, "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn a_box_seen_as_one_plane_is_measured_by_that_plane() {
    // Object 13, the 25 x 65 x 101 mm pill box, from its end at 0.30 m (Phase II scene B place 1):
    // the target is the part of its top face the camera sees, fitted as one plane.
    let v = fit_view("phase2/B", "1", "0.30", "0");
    let model = &v["model"];
    assert_eq!(model["kind"], "cuboid", "{model}");
    let dims: Vec<f64> = model["dims_m"].as_array().expect("dims").iter().filter_map(Value::as_f64).collect();
    assert!(dims.iter().any(|d| (d - 0.005).abs() < 1e-4), "one plane: the 5 mm placeholder depth in {dims:?}");
    let width_mm = model["face"]["width_m"].as_f64().expect("a face") * 1e3;
    assert!((width_mm - 25.0).abs() <= 5.0, "aimed face {width_mm} mm wide, the box is 25 mm");
}

/// The aimed face's width of a cuboid model, mm.
fn face_width_mm(v: &Value) -> f64 {
    assert_eq!(v["model"]["kind"], "cuboid", "{}", v["model"]);
    v["model"]["face"]["width_m"].as_f64().expect("a face") * 1e3
}

#[test]
fn a_grazing_top_face_stays_with_its_box_on_the_finer_retry() {
    // The pill box from 0.28 m at wrist -45 deg: 4 mm cells merge it with the table, 2 mm voxels
    // leave its grazing top face as a 7 mm strip apart from the end face, and the strip was the
    // target. 3 mm cells keep both faces in one segment.
    let v = fit_view("phase2/B", "1", "0.28", "-45");
    let cells_m = v["refined_vccs_voxel_m"].as_f64().expect("segmented again");
    assert!((cells_m - 0.003).abs() < 1e-6, "retried on {cells_m} m cells");
    let width_mm = face_width_mm(&v);
    assert!((width_mm - 25.0).abs() <= 5.0, "aimed face {width_mm} mm wide, the box is 25 mm");
}

#[test]
fn objects_merged_with_the_table_are_split_off_it() {
    // (scene, place, distance, wrist, Table 1 grasping dimension in mm): the matches box (15)
    // from 0.34 m and the mini milk carton (11) from 0.32 m at full pronation.
    for (scene, place, distance_m, wrist_deg, grasp_mm) in
        [("phase2/C", "2", "0.34", "0", 17.0), ("phase2/A", "1", "0.32", "90", 55.0)]
    {
        let v = fit_view(scene, place, distance_m, wrist_deg);
        assert_eq!(v["support_split"], true, "{scene} {place}: {}", v["segments"]);
        let width_mm = face_width_mm(&v);
        assert!((width_mm - grasp_mm).abs() <= 5.0, "{scene} {place}: aimed face {width_mm} mm, Table 1 {grasp_mm} mm");
    }
}

/// A rendered view of the can of Phase I place 3, for the output tests below.
fn can_view(name: &str) -> String {
    let pcd = tmp(name);
    let pcd = pcd.to_str().expect("utf-8 path").to_owned();
    render(&["--scene", "phase1/03"], &pcd);
    pcd
}

#[test]
fn a_reader_that_closes_the_pipe_early_ends_fit_without_a_panic() {
    // `dorsal fit --json | head -1`: the reader is gone before the report is written. `println!`
    // panicked there; the output is now dropped and the command succeeds.
    let pcd = can_view("closed_pipe.pcd");
    let mut child = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["fit", &pcd, "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("dorsal runs");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("dorsal ends");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_missing_file_is_named_with_its_os_error_once() {
    let missing = std::env::temp_dir().join("dorsal_no_such_capture.pcd");
    let out = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["fit", &missing.display().to_string()])
        .output()
        .expect("dorsal runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("dorsal_no_such_capture.pcd: cannot read"), "{stderr}");
    assert_eq!(stderr.matches("os error 2").count(), 1, "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_stdout_that_cannot_be_written_fails_fit_with_a_message() {
    // A full disk (Linux's /dev/full): not a closed pipe, so the user is told and the status fails.
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        return; // No /dev/full on this system.
    };
    let pcd = can_view("full_stdout.pcd");
    let out = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["fit", &pcd])
        .stdout(full)
        .output()
        .expect("dorsal runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("cannot write to stdout"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_cap_merged_with_its_can_is_segmented_again_under_the_aim() {
    // The 34 mm spray cap on its 53 mm can from 0.28 m at full pronation: 4 mm cells merge them
    // (the step at the can's shoulder), and the merged target's centroid lies 34 mm below the aim.
    // The off-aim retry segments it again on 3 mm cells, where the cap is a segment of its own.
    let v = fit_view("phase1/02", "1", "0.28", "90");
    assert_eq!(v["model"]["kind"], "cylinder", "{}", v["model"]);
    let diameter_mm = v["model"]["diameter_m"].as_f64().expect("a diameter") * 1e3;
    assert!((diameter_mm - 34.0).abs() <= 3.0, "the cap is 34 mm across, the fit {diameter_mm} mm");
    assert!((v["refined_vccs_voxel_m"].as_f64().expect("segmented again") - 0.003).abs() < 1e-6);
    assert!(v["target"]["aim_distance_m"].as_f64().expect("a target") < 0.01, "{}", v["target"]);
}

#[test]
fn an_off_aim_retry_that_finds_nothing_nearer_changes_nothing() {
    // Box 01 aimed 30 mm beside its centre: the retry fires (the centroid is 35 mm from the aim),
    // finds the same box on 3 mm cells, and the 4 mm result stays, the same as with the check off.
    let pcd = tmp("off_aim_box.pcd");
    let pcd = pcd.to_str().expect("utf-8 path");
    render(&["--scene", "phase1/01"], pcd);
    let off = tmp("off_aim_off.json");
    std::fs::write(&off, r#"{"segmentation": {"fallback": {"off_aim_retry_distance_m": 1e9}}}"#).expect("params");
    let fit = |extra: &[&str]| -> Value {
        let mut args = vec!["fit", pcd, "--aim=0.03,0", "--json"];
        args.extend_from_slice(extra);
        let out = dorsal(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).expect("one JSON object")
    };
    let with_check = fit(&[]);
    let without = fit(&["--params", off.to_str().expect("utf-8 path")]);
    assert!(with_check["target"]["aim_distance_m"].as_f64().expect("a target") > 0.02, "{}", with_check["target"]);
    assert!(with_check["refined_vccs_voxel_m"].is_null());
    assert_eq!(with_check["model"]["kind"], "cuboid");
    for key in ["segments", "target", "fits", "model"] {
        assert_eq!(with_check[key], without[key], "{key}");
    }
}

/// `dorsal fit --json` of the real capture `data/pcl/<file>` with the crop box and aim point.
fn fit_capture(file: &str, crop: &str, aim: &str) -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pcl/").to_owned() + file;
    let out = dorsal(&["fit", &path, &format!("--crop={crop}"), &format!("--aim={aim}"), "--json"]);
    assert!(out.status.success(), "{file}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn the_real_captures_give_a_cuboid_carton_and_a_cylinder_mug_through_the_whole_pipeline() {
    // The crop boxes and aim points of data/pcl/README.md (issue 3's acceptance), and the mug
    // aimed 14 mm beside the README's point, still over the mug: there a 124-voxel segment at
    // the mug's right edge (by its handle) has its centroid nearer the aim than the mug's (18
    // against 41 mm), and before rule 5 of target selection it became the target, a
    // 17.9 x 15.8 mm "cuboid".
    let carton = fit_capture("milk_cartoon_all_small_clorox.pcd", "-0.14,-0.26,0.68,0.02,-0.01,0.93", "-0.06,-0.135");
    assert_eq!(carton["model"]["kind"], "cuboid", "{}", carton["model"]);
    let dims: Vec<f64> = carton["model"]["dims_m"].as_array().expect("dims").iter().filter_map(Value::as_f64).collect();
    assert!(dims.iter().any(|d| (d - 0.2).abs() < 0.01), "the carton is about 200 mm tall: {dims:?}");
    for aim in ["0.07,0.07", "0.08,0.06"] {
        let mug = fit_capture("table_scene_mug_stereo_textured.pcd", "-0.01,-0.01,0.69,0.17,0.15,0.94", aim);
        assert_eq!(mug["model"]["kind"], "cylinder", "aim {aim}: {}", mug["model"]);
        let d_mm = mug["model"]["diameter_m"].as_f64().expect("a diameter") * 1e3;
        assert!((70.0..=90.0).contains(&d_mm), "aim {aim}: mug diameter {d_mm} mm");
        // The noise check measured the capture and kept robin's seeds (0.18 mm here; it re-seeds
        // above 0.8 mm).
        let residual_mm = mug["plane_residual_m"].as_f64().expect("a plane residual") * 1e3;
        assert!(residual_mm > 0.0 && residual_mm < 0.8, "aim {aim}: plane residual {residual_mm} mm");
        assert!(mug["noisy_seed_resolution_m"].is_null(), "aim {aim}: {}", mug["noisy_seed_resolution_m"]);
    }
}
