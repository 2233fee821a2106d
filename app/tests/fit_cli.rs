//! `dorsal render` and `dorsal fit` together: a simulated view of a Table 1 box that the fit
//! sees as one plane is measured by that plane (paper 2.4 casts the aiming ray only when two or
//! three faces are seen). Before, the ray passed beside the plane, met the side of the one-plane
//! box's 5 mm placeholder depth and reported a 5 mm grasping width.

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

/// The `dorsal fit --json` report of `scene` / `target` rendered from `distance_m`.
fn fit_view(scene: &str, target: &str, distance_m: &str) -> Value {
    let pcd = tmp(&format!("{}_{target}_{distance_m}.pcd", scene.replace('/', "_")));
    let pcd = pcd.to_str().expect("utf-8 path");
    let out = dorsal(&["render", "--scene", scene, "--target", target, "--distance-m", distance_m, "--out", pcd]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = dorsal(&["fit", pcd, "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn a_box_seen_as_one_plane_is_measured_by_that_plane() {
    // Object 13, the 25 x 65 x 101 mm pill box, from its end at 0.30 m (Phase II scene B place 1):
    // the target is the part of its top face the camera sees, fitted as one plane.
    let v = fit_view("phase2/B", "1", "0.30");
    let model = &v["model"];
    assert_eq!(model["kind"], "cuboid", "{model}");
    let dims: Vec<f64> = model["dims_m"].as_array().expect("dims").iter().filter_map(Value::as_f64).collect();
    assert!(dims.iter().any(|d| (d - 0.005).abs() < 1e-4), "one plane: the 5 mm placeholder depth in {dims:?}");
    let width_mm = model["face"]["width_m"].as_f64().expect("a face") * 1e3;
    assert!((width_mm - 25.0).abs() <= 5.0, "aimed face {width_mm} mm wide, the box is 25 mm");
}
