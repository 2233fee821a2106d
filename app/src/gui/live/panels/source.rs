//! Source: the simulated scene and target, the camera's intrinsics, the depth quality, and the
//! place where recordings will be opened.

use egui::RichText;

use dorsal_drivers::sim::SceneId;

use super::super::{LiveBackend, PointColoring};
use super::{opt, row, warn};

fn scene_label(b: &LiveBackend, id: SceneId) -> String {
    match (id, b.summary(id)) {
        (SceneId::Phase1(_), Some(s)) => {
            s.targets.first().map_or(id.to_string(), |t| format!("{id}  object {:02} {}", t.object_id, t.tag))
        }
        (SceneId::Phase2(_), Some(s)) => format!("{id}  {} objects", s.parts.len()),
        _ => id.to_string(),
    }
}

/// Draws the Source panel.
pub fn ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    let current: Option<SceneId> = b.settings.scene.parse().ok();
    let mut chosen = current;
    let ids: Vec<SceneId> = b.summaries.iter().map(|s| s.id).collect();
    egui::ComboBox::from_label("Scene")
        .selected_text(current.map_or_else(|| b.settings.scene.clone(), |id| scene_label(b, id)))
        .width(200.0)
        .show_ui(ui, |ui| {
            for id in ids {
                let text = scene_label(b, id);
                ui.selectable_value(&mut chosen, Some(id), text);
            }
        });
    let mut place = b.settings.place;
    if let Some(s) = current.and_then(|id| b.summary(id))
        && s.targets.len() > 1
    {
        let targets = s.targets.clone();
        let text = |p: u8| {
            targets
                .iter()
                .find(|t| t.place == p)
                .map_or(format!("place {p}"), |t| format!("place {p}: {:02} {} ({})", t.object_id, t.tag, t.approach))
        };
        egui::ComboBox::from_label("Target").selected_text(text(place)).width(200.0).show_ui(ui, |ui| {
            for t in &targets {
                ui.selectable_value(&mut place, t.place, text(t.place));
            }
        });
    }
    if let Some(id) = chosen
        && (chosen != current || place != b.settings.place)
    {
        let place = if chosen != current { 1 } else { place };
        b.select_scene(id, place);
    }
    ui.horizontal(|ui| {
        ui.label("Colour points by");
        let c = &mut b.settings.coloring;
        ui.radio_value(c, PointColoring::Segment, "segment");
        ui.radio_value(c, PointColoring::Depth, "depth");
        ui.radio_value(c, PointColoring::Plain, "plain");
    });
    ui.checkbox(&mut b.show_ground_truth, "Show the target's true size");
    if b.show_ground_truth
        && let Some(t) = b.scene_data.as_ref().and_then(|s| s.target(b.settings.place))
    {
        let g = &t.ground_truth;
        let dims: Vec<String> = g.dims_mm.iter().map(|d| format!("{d:.0}")).collect();
        ui.label(format!(
            "{:02} {}: {} {} mm, grasp {} at {:.0} mm, approach {}",
            g.object_id,
            g.tag,
            g.kind,
            dims.join(" x "),
            g.grasp,
            g.grasp_dim_mm,
            g.approach
        ));
    }

    ui.add_space(4.0);
    ui.label(RichText::new("Simulated D435").strong());
    let cam = b.settings.params.world.camera;
    let intr = b.builder.frame().map_or(cam.intrinsics, |f| f.frame.depth.intrinsics);
    egui::Grid::new("source_intrinsics").num_columns(2).show(ui, |ui| {
        row(ui, "image px", format!("{} x {}", intr.width_px, intr.height_px));
        row(ui, "fx, fy px", format!("{:.3}, {:.3}", intr.fx_px, intr.fy_px));
        row(ui, "ppx, ppy px", format!("{:.3}, {:.3}", intr.ppx_px, intr.ppy_px));
        row(ui, "frame rate Hz", format!("{:.0}", b.settings.params.world.frame_rate_hz));
        row(ui, "frames rendered", opt(b.snapshot.world, |w| w.frames.to_string()));
        row(ui, "min depth mm", format!("{:.0}", cam.min_depth_m() * 1e3));
    });

    ui.add_space(4.0);
    ui.label(RichText::new("Depth quality").strong());
    let q = b.depth_quality;
    egui::Grid::new("source_depth_quality").num_columns(2).show(ui, |ui| {
        row(ui, "valid in crop box %", opt(q, |q| format!("{:.1}", q.crop_valid_fraction * 100.0)));
        row(ui, "valid in frame %", opt(q, |q| format!("{:.1}", q.frame_valid_fraction * 100.0)));
        row(ui, "target depth mm", opt(q.and_then(|q| q.target_depth_m), |z| format!("{:.0}", z * 1e3)));
    });
    if let Some(z) = q.and_then(|q| q.target_depth_m)
        && z < cam.min_depth_m()
    {
        warn(
            ui,
            format!(
                "Target at {:.0} mm: nearer than the D435 minimum depth ({:.0} mm); its depth is missing or wrong",
                z * 1e3,
                cam.min_depth_m() * 1e3
            ),
        );
    }
    if let Some(e) = &b.error {
        warn(ui, e.clone());
    }

    ui.separator();
    recordings_ui(ui, b);
}

/// Recording this session (ring buffer, session file) and opening recordings as the source.
fn recordings_ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    ui.label(RichText::new("Recordings").strong());
    let stats = b.handle.as_ref().and_then(|h| h.recording()).map(|r| r.stats());
    match b.recording_file().map(std::path::Path::to_path_buf) {
        Some(path) => {
            ui.label(format!("recording to {}", path.display()));
            if ui.button("Stop recording").clicked() {
                b.stop_file_recording();
            }
        }
        None => {
            ui.horizontal(|ui| {
                let secs = b.settings.recording.ring_secs;
                if ui
                    .add_enabled(secs > 0.0 && b.ring_save.is_none(), egui::Button::new(format!("Save last {secs:.0} s (B)")))
                    .on_hover_text("Write the ring buffer to a new file in the recordings folder")
                    .clicked()
                {
                    b.save_ring();
                }
                if ui.button("Record session").on_hover_text("Restart the loop recording to a new file").clicked() {
                    b.start_file_recording();
                }
            });
            let mut secs = b.settings.recording.ring_secs;
            let changed = ui
                .add(egui::Slider::new(&mut secs, 0.0..=60.0).step_by(1.0).text("ring buffer s (0 = off)"))
                .drag_stopped();
            b.settings.recording.ring_secs = secs;
            if changed {
                b.restart_in_place();
            }
        }
    }
    let to_file = b.recording_file().is_some();
    if let Some(s) = stats {
        egui::Grid::new("source_recording_stats").num_columns(2).show(ui, |ui| {
            row(ui, if to_file { "messages written" } else { "messages into the ring" }, s.written.to_string());
            row(ui, "queue (max / capacity)", format!("{} / {}", s.max_queue_depth, s.queue_capacity));
            row(ui, "dropped (queue full)", s.dropped_full.to_string());
            if to_file {
                row(ui, "file MB", format!("{:.1}", s.bytes as f64 / 1e6));
            }
        });
        if s.dropped_full > 0 {
            warn(ui, format!("{} messages lost to a full recording queue", s.dropped_full));
        }
    }
    let dir = b.settings.recording.dir.clone();
    ui.label(format!("in {}", dir.display()));
    let files = super::super::recording::list_recordings(&dir);
    if files.is_empty() {
        ui.weak("No recordings there yet.");
    }
    let mut open = None;
    for f in &files {
        let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        ui.horizontal(|ui| {
            if ui.small_button("Open").on_hover_text(format!("Play back {}", f.display())).clicked() {
                open = Some(f.clone());
            }
            ui.label(name);
        });
    }
    if ui.button("Open recording…").on_hover_text("MCAP session recorded by Dorsal").clicked()
        && let Some(p) = rfd::FileDialog::new().add_filter("MCAP", &["mcap"]).set_directory(&dir).pick_file()
    {
        open = Some(p);
    }
    if let Some(p) = open {
        b.open_recording(&p);
    }
}
