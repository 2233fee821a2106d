//! Pipeline (paper 2.3): crop box, voxel grid, supervoxels and LCCP, RANSAC, minimum segment
//! size and the decision filters' windows, edited live (sent through the bounded parameter
//! queue and applied by the perception thread at its next frame boundary); the stage timings,
//! the rate and each model's score.

use egui::RichText;

use super::super::LiveBackend;
use super::{opt, row, scaled_slider};

/// Draws the Pipeline panel.
pub fn ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    let mut changed = false;
    {
        let p = &mut b.settings.params.perception;
        let seg = &mut p.pipeline.segmentation;
        ui.label(RichText::new("Crop box (camera frame)").strong());
        changed |= scaled_slider(ui, &mut seg.crop.max_m.x, 1e3, 20.0..=200.0, "crop half width x mm");
        seg.crop.min_m.x = -seg.crop.max_m.x;
        changed |= scaled_slider(ui, &mut seg.crop.max_m.y, 1e3, 20.0..=200.0, "crop half height y mm");
        seg.crop.min_m.y = -seg.crop.max_m.y;
        changed |= scaled_slider(ui, &mut seg.crop.min_m.z, 1e3, 50.0..=300.0, "crop near z mm");
        changed |= scaled_slider(ui, &mut seg.crop.max_m.z, 1e3, 150.0..=800.0, "crop far z mm");
        ui.label(RichText::new("Segmentation").strong());
        changed |= scaled_slider(ui, &mut seg.voxel.leaf_m, 1e3, 1.0..=10.0, "voxel leaf mm");
        // At most the leaf runs VCCS and LCCP on the voxels themselves.
        changed |= scaled_slider(ui, &mut seg.vccs_voxel_m, 1e3, 1.0..=10.0, "supervoxel cell mm");
        changed |= scaled_slider(ui, &mut seg.supervoxel.seed_resolution_m, 1e3, 2.0..=40.0, "supervoxel seed mm");
        changed |= ui.add(egui::Slider::new(&mut seg.supervoxel.spatial_importance, 0.0..=10.0).text("spatial importance")).changed();
        changed |= ui.add(egui::Slider::new(&mut seg.supervoxel.normal_importance, 0.0..=10.0).text("normal importance")).changed();
        changed |= scaled_slider(ui, &mut seg.lccp.concavity_tolerance_rad, 1f32.to_degrees(), 0.0..=45.0, "concavity tolerance deg");
        changed |= ui.checkbox(&mut seg.lccp.smoothness_check, "LCCP smoothness check").changed();
        changed |= ui.add(egui::Slider::new(&mut seg.lccp.smoothness_threshold, 0.0..=1.0).text("smoothness threshold")).changed();
        changed |= ui.add(egui::Slider::new(&mut seg.lccp.min_segment_voxels, 1..=500).text("min segment voxels")).changed();
        ui.label(RichText::new("RANSAC").strong());
        let r = &mut p.pipeline.fit.ransac;
        changed |= scaled_slider(ui, &mut r.distance_threshold_m, 1e3, 0.2..=10.0, "RANSAC threshold mm");
        changed |= ui.add(egui::Slider::new(&mut r.max_iterations, 10..=5000).logarithmic(true).text("RANSAC max iterations")).changed();
        ui.label(RichText::new("Decision filters").strong());
        let f = &mut p.filter;
        changed |= ui.add(egui::Slider::new(&mut f.wrist_window, 1..=100).text("wrist window samples")).changed();
        changed |= ui.add(egui::Slider::new(&mut f.size_window, 1..=100).text("size window samples")).changed();
        changed |= ui.add(egui::Slider::new(&mut f.type_window, 1..=100).text("grasp vote window samples")).changed();
        if seg.crop.max_m.z <= seg.crop.min_m.z {
            seg.crop.max_m.z = seg.crop.min_m.z + 0.01;
        }
    }
    if ui.button("Pipeline defaults").clicked() {
        b.settings.params.perception = Default::default();
        changed = true;
    }
    if changed {
        b.push_perception_params();
    }
    let applied = b.snapshot.perception.as_ref().map(|p| p.params_generation);
    let sent = b.running.as_ref().map_or(0, |r| r.updates_sent);
    ui.label(format!("updates sent {sent}, applied {}", opt(applied, |g| g.to_string())));

    ui.add_space(4.0);
    ui.label(RichText::new("Timing").strong());
    let out = b.snapshot.perception.clone();
    let detail = out.as_ref().and_then(|o| o.detail.clone());
    let t = detail.as_ref().map(|d| d.timings);
    egui::Grid::new("pipeline_timing").num_columns(2).show(ui, |ui| {
        row(ui, "rate Hz", opt(b.perception_rate_hz, |r| format!("{r:.1}")));
        row(ui, "perceive + decide ms", opt(out.as_ref(), |o| format!("{:.1}", o.perceive_ms)));
        row(ui, "crop ms", opt(t, |t| format!("{:.1}", t.crop_ms)));
        row(ui, "voxel ms", opt(t, |t| format!("{:.1}", t.voxel_ms)));
        row(ui, "segment ms", opt(t, |t| format!("{:.1}", t.segment_ms)));
        row(ui, "target ms", opt(t, |t| format!("{:.1}", t.target_ms)));
        row(ui, "fit ms", opt(t, |t| format!("{:.1}", t.fit_ms)));
        row(ui, "points in crop", opt(detail.as_ref(), |d| d.segmentation.points_in_crop.to_string()));
        row(ui, "voxels", opt(detail.as_ref(), |d| d.segmentation.voxels_m.len().to_string()));
        row(ui, "supervoxels", opt(detail.as_ref(), |d| d.segmentation.supervoxel_count.to_string()));
        row(ui, "segments", opt(detail.as_ref(), |d| d.segments.len().to_string()));
    });
    ui.label(RichText::new("Model scores").strong());
    match &detail {
        Some(d) if !d.fits.is_empty() => {
            egui::Grid::new("pipeline_scores").num_columns(4).striped(true).show(ui, |ui| {
                ui.label("model");
                ui.label("score");
                ui.label("inliers %");
                ui.label("rms mm");
                ui.end_row();
                for (i, f) in d.fits.iter().enumerate() {
                    let name = f.primitive.kind().to_string();
                    let text = if d.best == Some(i) { RichText::new(format!("{name} (best)")).strong() } else { RichText::new(name) };
                    ui.label(text);
                    ui.label(format!("{:.3}", f.score));
                    ui.label(format!("{:.0}", f.inlier_fraction * 100.0));
                    ui.label(format!("{:.2}", f.rms_m * 1e3));
                    ui.end_row();
                }
            });
        }
        _ => {
            ui.weak("no fit in the newest frame");
        }
    }
}
