//! The JSON and text forms of a perception result (the `dorsal fit` contract).

use dorsal_core::perception::pipeline::{PerceptionResult, StageTimings};
use dorsal_core::shapes::Primitive;
use serde_json::{Value, json};

fn v3(v: glam::Vec3) -> Value {
    json!([v.x, v.y, v.z])
}

/// The chosen model as JSON (`null` when there is none).
pub fn model_json(result: &PerceptionResult) -> Value {
    let Some(fit) = result.model() else { return Value::Null };
    let mut m = serde_json::Map::new();
    m.insert("kind".into(), json!(fit.primitive.kind().name()));
    m.insert("center_m".into(), v3(fit.primitive.center_m()));
    m.insert("inlier_fraction".into(), json!(fit.inlier_fraction));
    m.insert("score".into(), json!(fit.score));
    match fit.primitive {
        Primitive::Sphere(s) => {
            m.insert("diameter_m".into(), json!(s.diameter_m()));
        }
        Primitive::Cylinder(c) => {
            m.insert("diameter_m".into(), json!(c.diameter_m()));
            m.insert("axis".into(), v3(c.axis.get()));
            m.insert("length_m".into(), json!(c.length_m));
        }
        Primitive::Cuboid(b) => {
            m.insert("axes".into(), json!(b.axes.iter().map(|a| v3(a.get())).collect::<Vec<_>>()));
            m.insert("dims_m".into(), json!(b.dims_m));
            let face = result.face.map(|f| {
                json!({"length_m": f.length_m, "width_m": f.width_m, "center_m": v3(f.center_m),
                       "normal": v3(f.normal.get())})
            });
            m.insert("face".into(), face.unwrap_or(Value::Null));
        }
    }
    Value::Object(m)
}

/// Timings as JSON, milliseconds.
pub fn timings_json(t: &StageTimings) -> Value {
    json!({"crop": t.crop_ms, "voxel": t.voxel_ms, "segment": t.segment_ms, "target": t.target_ms,
           "fit": t.fit_ms, "total": t.total_ms})
}

/// The whole result as the `dorsal fit --json` object.
pub fn result_json(file: &str, result: &PerceptionResult, timings: &StageTimings) -> Value {
    json!({
        "file": file,
        "points_in_crop": result.segmentation.points_in_crop,
        "points_after_voxel": result.segmentation.voxels_m.len(),
        "segments": result.segments.iter().map(|s| json!({
            "label": s.label, "points": s.points, "centroid_m": v3(s.centroid_m)})).collect::<Vec<_>>(),
        "target": result.target.map(|t| json!({
            "label": t.label, "points": t.points, "centroid_m": v3(t.centroid_m),
            "aim_distance_m": t.aim_distance_m})).unwrap_or(Value::Null),
        "fits": result.fits.iter().map(|f| json!({
            "kind": f.primitive.kind().name(), "score": f.score, "inlier_fraction": f.inlier_fraction}))
            .collect::<Vec<_>>(),
        "model": model_json(result),
        "refined_vccs_voxel_m": result.segmentation.refined_vccs_voxel_m,
        "plane_residual_m": result.segmentation.plane_residual_m,
        "noisy_seed_resolution_m": result.segmentation.noisy_seed_resolution_m,
        "support_split": result.segmentation.support_split,
        "timings_ms": timings_json(timings),
    })
}

/// A short human-readable summary.
pub fn result_text(file: &str, result: &PerceptionResult, timings: &StageTimings) -> String {
    let mut s = format!(
        "{file}: {} points in the crop box, {} after the voxel grid, {} segments\n",
        result.segmentation.points_in_crop,
        result.segmentation.voxels_m.len(),
        result.segments.len()
    );
    if let Some(seed_m) = result.segmentation.noisy_seed_resolution_m {
        s += &format!(
            "noisy depth (median supervoxel plane residual {:.2} mm): segmented with {:.0} mm supervoxel seeds\n",
            result.segmentation.plane_residual_m.unwrap_or(f32::NAN) * 1e3,
            seed_m * 1e3
        );
    }
    if let Some(cells_m) = result.segmentation.refined_vccs_voxel_m {
        s += &format!(
            "segmented again on {:.1} mm cells: the first target looked like parts merged (a support and \
             an object, or a part under the aim and one beside it)\n",
            cells_m * 1e3
        );
    }
    if result.segmentation.support_split {
        s += "the target was a support with objects on it: split into the support and the objects\n";
    }
    match result.target {
        Some(t) => s += &format!(
            "target: segment {} ({} points) at ({:.1}, {:.1}, {:.1}) mm, {:.1} mm from the aim point\n",
            t.label,
            t.points,
            t.centroid_m.x * 1e3,
            t.centroid_m.y * 1e3,
            t.centroid_m.z * 1e3,
            t.aim_distance_m * 1e3
        ),
        None => s += "target: none\n",
    }
    for f in &result.fits {
        s += &format!(
            "  fit {:<8} score {:.3}  inliers {:.1} %\n",
            f.primitive.kind().name(),
            f.score,
            f.inlier_fraction * 100.0
        );
    }
    match result.primitive() {
        Some(Primitive::Sphere(p)) => s += &format!("model: sphere, diameter {:.1} mm\n", p.diameter_m() * 1e3),
        Some(Primitive::Cylinder(c)) => {
            s += &format!("model: cylinder, diameter {:.1} mm, length {:.1} mm\n", c.diameter_m() * 1e3, c.length_m * 1e3)
        }
        Some(Primitive::Cuboid(b)) => {
            s += &format!(
                "model: cuboid, {:.1} x {:.1} x {:.1} mm",
                b.dims_m[0] * 1e3,
                b.dims_m[1] * 1e3,
                b.dims_m[2] * 1e3
            );
            if let Some(f) = result.face {
                s += &format!(", aimed face {:.1} x {:.1} mm (length x width)", f.length_m * 1e3, f.width_m * 1e3);
            }
            s += "\n";
        }
        None => s += "model: none\n",
    }
    s += &format!(
        "timings: crop {:.3} ms, voxel {:.3} ms, segment {:.3} ms, target {:.3} ms, fit {:.3} ms, total {:.3} ms\n",
        timings.crop_ms, timings.voxel_ms, timings.segment_ms, timings.target_ms, timings.fit_ms, timings.total_ms
    );
    s
}
