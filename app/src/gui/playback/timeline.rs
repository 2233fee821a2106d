//! The playback backend's widgets: the timeline strip (transport, scrub bar, plots sharing the
//! time axis) and the side-panel sections (source, events, bookmarks, export; recorded
//! perception and the what-if parameters; recorded and re-run decisions; hand; flags).

use egui::{Color32, RichText};
use egui_plot::{Line, Plot, PlotPoints, VLine};

use super::PlaybackBackend;
use crate::gui::app::PanelId;

/// Colour of the cursor line.
const CURSOR_COLOR: Color32 = Color32::from_rgb(240, 240, 240);
/// Colour of flags on the timeline.
const FLAG_COLOR: Color32 = Color32::from_rgb(255, 170, 0);
/// Colour of bookmarks on the timeline.
const BOOKMARK_COLOR: Color32 = Color32::from_rgb(80, 160, 255);
/// Colour of frames where the re-run differs.
const DIFF_COLOR: Color32 = Color32::from_rgb(230, 40, 40);
/// Colour of the re-run's series.
const RERUN_COLOR: Color32 = Color32::from_rgb(230, 90, 200);
/// Smallest height of one plot, points.
const MIN_PLOT_PX: f32 = 40.0;

fn fmt_s(s: f64) -> String {
    format!("{s:.3} s")
}

/// Draws the timeline strip.
pub fn timeline_ui(b: &mut PlaybackBackend, ui: &mut egui::Ui) {
    let dur = b.data.duration_secs();
    ui.horizontal(|ui| {
        if ui.button("|< Flag").on_hover_text("Previous flag").clicked() {
            b.jump_flag(false);
        }
        if ui.button("< Step").on_hover_text("One frame back (Left)").clicked() {
            b.step(-1);
        }
        let label = if b.playing { "Pause" } else { "Play" };
        if ui.button(label).on_hover_text("Play or pause (Space)").clicked() {
            b.set_playing(!b.playing);
        }
        if ui.button("Step >").on_hover_text("One frame forward (Right)").clicked() {
            b.step(1);
        }
        if ui.button("Flag >|").on_hover_text("Next flag").clicked() {
            b.jump_flag(true);
        }
        let mut speed = b.speed;
        egui::ComboBox::from_label("Speed").selected_text(format!("x{speed}")).show_ui(ui, |ui| {
            for s in b.params.speeds {
                ui.selectable_value(&mut speed, s, format!("x{s}"));
            }
        });
        b.set_speed(speed);
        let (mut on, a, bb) = (b.loop_on, b.loop_a_s, b.loop_b_s);
        ui.checkbox(&mut on, "Loop");
        if ui.button("Set A").on_hover_text("Loop start at the cursor").clicked() {
            b.set_loop(on, b.cursor_s, bb);
        } else if ui.button("Set B").on_hover_text("Loop end at the cursor").clicked() {
            b.set_loop(on, a, b.cursor_s);
        } else {
            b.set_loop(on, a, bb);
        }
        ui.label(format!("A {} B {}", fmt_s(b.loop_a_s), fmt_s(b.loop_b_s)));
        ui.separator();
        ui.label(format!("{} / {}", fmt_s(b.cursor_s), fmt_s(dur)));
    });
    let mut s = b.cursor_s;
    let slider = egui::Slider::new(&mut s, 0.0..=dur.max(1e-3)).show_value(false).text("Time");
    ui.spacing_mut().slider_width = (ui.available_width() - 60.0).max(100.0);
    if ui.add(slider).changed() {
        b.playing = false;
        b.seek(s);
    }
    plots_ui(b, ui);
}

/// The time marks drawn on every plot (unnamed, so they stay out of the legends): flags
/// (orange), bookmarks (blue), frames where the re-run differs (red), the cursor (white).
fn marks(b: &PlaybackBackend) -> Vec<VLine> {
    let d = &b.data;
    let mut v = Vec::new();
    for f in &d.flags {
        v.push(VLine::new("", d.secs(f.timestamp)).color(FLAG_COLOR).width(1.0));
    }
    for m in d.bookmarks.iter().chain(&b.pending) {
        v.push(VLine::new("", d.secs(m.timestamp)).color(BOOKMARK_COLOR).width(1.5));
    }
    if let Some(r) = &b.report {
        for c in r.comparisons.iter().filter(|c| c.differs()) {
            v.push(VLine::new("", d.secs(c.timestamp)).color(DIFF_COLOR).width(1.0));
        }
    }
    v.push(VLine::new("", b.cursor_s).color(CURSOR_COLOR).width(1.5));
    v
}

fn plots_ui(b: &mut PlaybackBackend, ui: &mut egui::Ui) {
    let h = ((ui.available_height() - 12.0) / 3.0).max(MIN_PLOT_PX);
    let group = ui.scope_id().with("playback_time_axis");
    let d = &b.data;
    let dur = d.duration_secs();
    let series = |pts: Vec<[f64; 2]>| PlotPoints::from(pts);
    let wrist: Vec<[f64; 2]> = d.hand.iter().map(|s| [d.secs(s.timestamp), f64::from(s.wrist_rad.to_degrees())]).collect();
    let aperture: Vec<[f64; 2]> = d.hand.iter().map(|s| [d.secs(s.timestamp), f64::from(s.aperture_mm)]).collect();
    let flex: Vec<[f64; 2]> = d
        .emg
        .iter()
        .filter_map(|e| e.normalised.map(|n| [d.secs(e.timestamp), f64::from(n[0])]))
        .collect();
    let ext: Vec<[f64; 2]> = d
        .emg
        .iter()
        .filter_map(|e| e.normalised.map(|n| [d.secs(e.timestamp), f64::from(n[1])]))
        .collect();
    let size: Vec<[f64; 2]> = d.filtered.iter().map(|f| [d.secs(f.timestamp), f64::from(f.decision.size_mm)]).collect();
    let raw_size: Vec<[f64; 2]> = d.raw.iter().map(|f| [d.secs(f.timestamp), f64::from(f.decision.size_mm)]).collect();
    let rerun: Vec<[f64; 2]> = b
        .report
        .as_ref()
        .map(|r| {
            r.comparisons
                .iter()
                .filter_map(|c| c.replayed.filtered.map(|f| [d.secs(c.timestamp), f64::from(f.size_mm)]))
                .collect()
        })
        .unwrap_or_default();
    let plot = |name: &str| {
        Plot::new(name)
            .height(h)
            .link_axis(group, [true, false])
            .link_cursor(group, [true, false])
            .include_x(0.0)
            .include_x(dur)
            .allow_scroll(false)
            .allow_boxed_zoom(false)
            .legend(egui_plot::Legend::default())
    };
    // One set of event marks for all three plots; a click on any plot gives the time under it.
    let marks = marks(b);
    let show = |ui: &mut egui::Ui, name: &str, lines: Vec<Line<'_>>| -> Option<f64> {
        let r = plot(name).show(ui, |p| {
            for l in lines {
                p.line(l);
            }
            for v in &marks {
                p.vline(v.clone());
            }
        });
        r.response
            .clicked()
            .then(|| r.response.interact_pointer_pos().map(|pos| r.transform.value_from_position(pos).x))
            .flatten()
    };
    let clicked = [
        show(ui, "playback_hand", vec![Line::new("wrist, deg", series(wrist)), Line::new("aperture, mm", series(aperture))]),
        show(ui, "playback_emg", vec![Line::new("flexor, 0-1", series(flex)), Line::new("extensor, 0-1", series(ext))]),
        show(
            ui,
            "playback_decision",
            vec![
                Line::new("size before filters, mm", series(raw_size)),
                Line::new("size recorded, mm", series(size)),
                Line::new("size re-run, mm", series(rerun)).color(RERUN_COLOR),
            ],
        ),
    ]
    .into_iter()
    .flatten()
    .last();
    if let Some(x) = clicked {
        b.playing = false;
        b.seek(x);
    }
}

/// Draws one side-panel section.
pub fn panel_ui(b: &mut PlaybackBackend, ui: &mut egui::Ui, panel: PanelId) {
    match panel {
        PanelId::Source => source_ui(b, ui),
        PanelId::Perception => perception_ui(b, ui),
        PanelId::Decision => decision_ui(b, ui),
        PanelId::Hand => hand_ui(b, ui),
        PanelId::Experiment => flags_ui(b, ui),
        _ => {}
    }
}

fn source_ui(b: &mut PlaybackBackend, ui: &mut egui::Ui) {
    if b.can_close() && ui.button("Close recording (back to the simulator)").clicked() {
        b.close();
    }
    let d = &b.data;
    ui.label(RichText::new(d.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()).strong());
    ui.label(format!("Recording, {:.2} s", d.duration_secs()));
    if d.frame_stride > 1 {
        ui.label(format!("{} of {} depth frames held (every {})", d.frames.len(), d.total_frames, d.frame_stride));
    } else {
        ui.label(format!("{} depth frames", d.total_frames));
    }
    for (k, v) in &d.info.extra {
        ui.weak(format!("{k}: {v}"));
    }
    if let Some(r) = &d.recovery {
        ui.colored_label(DIFF_COLOR, format!("cut off: {r}"));
    }
    let mut jump = None;
    egui::CollapsingHeader::new("Events").default_open(false).show(ui, |ui| {
        for e in &d.events {
            let s = d.secs(e.timestamp);
            if ui.small_button(format!("{s:.3} s {}", e.text)).clicked() {
                jump = Some(s);
            }
        }
    });
    ui.separator();
    ui.label("Bookmarks");
    for m in d.bookmarks.iter().chain(&b.pending) {
        let s = d.secs(m.timestamp);
        if ui.small_button(format!("{s:.3} s {}", m.note)).clicked() {
            jump = Some(s);
        }
    }
    ui.horizontal(|ui| {
        ui.add(egui::TextEdit::singleline(&mut b.bookmark_note).hint_text("note").desired_width(120.0));
        if ui.button("Add bookmark").clicked() {
            let note = std::mem::take(&mut b.bookmark_note);
            b.add_bookmark(&note);
        }
    });
    if !b.pending.is_empty() && ui.button(format!("Save {} bookmarks into the file", b.pending.len())).clicked() {
        b.message = match b.save_bookmarks() {
            Ok(n) => format!("{n} bookmarks in the file"),
            Err(e) => crate::error_report(&e),
        };
    }
    ui.separator();
    ui.horizontal(|ui| {
        if ui.button("Export frame...").on_hover_text("The current frame as PCD or PLY").clicked() {
            b.export_frame_dialog();
        }
        if ui.button("Export CSV...").on_hover_text("Decisions, hand and EMG of the loop range (or all)").clicked() {
            b.export_csv_dialog();
        }
    });
    if let Some(s) = jump {
        b.playing = false;
        b.seek(s);
    }
}

fn perception_ui(b: &mut PlaybackBackend, ui: &mut egui::Ui) {
    match b.data.perception_at(b.cursor_s) {
        Some(p) => {
            ui.label(format!("Frame {} ({} segments)", p.frame_index, p.segments.len()));
            match (p.chosen, p.chosen_fit()) {
                (Some(m), Some(f)) => ui.label(format!("Model {} score {:.2}", m.name(), f.score)),
                _ => ui.label("No model"),
            };
            if let Some(t) = p.target {
                ui.label(format!("Target at {:.0} mm, {:.1} mm from the aim", t.centroid_m.z * 1e3, t.aim_distance_m * 1e3));
            } else {
                ui.label("No target");
            }
        }
        None => {
            ui.label("No processed frame yet");
        }
    }
    ui.separator();
    ui.label(RichText::new("What-if parameters").strong());
    let p = &mut b.edited;
    egui::Grid::new("whatif_params").num_columns(2).show(ui, |ui| {
        let label = ui.label("Size offset, mm");
        ui.add(egui::DragValue::new(&mut p.decision.size_offset_mm).range(0.0..=100.0).speed(0.5)).labelled_by(label.id);
        ui.end_row();
        let mut l_mm = p.decision.length_threshold_m * 1e3;
        let label = ui.label("Length threshold, mm");
        if ui.add(egui::DragValue::new(&mut l_mm).range(10.0..=300.0).speed(1.0)).labelled_by(label.id).changed() {
            p.decision.length_threshold_m = l_mm * 1e-3;
        }
        ui.end_row();
        let mut g_mm = p.decision.grasp_size_threshold_m * 1e3;
        let label = ui.label("Grasp size threshold, mm");
        if ui.add(egui::DragValue::new(&mut g_mm).range(10.0..=200.0).speed(1.0)).labelled_by(label.id).changed() {
            p.decision.grasp_size_threshold_m = g_mm * 1e-3;
        }
        ui.end_row();
        let label = ui.label("Min inlier fraction");
        ui.add(egui::DragValue::new(&mut p.pipeline.fit.select.min_inlier_fraction).range(0.0..=1.0).speed(0.01)).labelled_by(label.id);
        ui.end_row();
        let mut leaf_mm = p.pipeline.segmentation.voxel.leaf_m * 1e3;
        let label = ui.label("Voxel leaf, mm");
        if ui.add(egui::DragValue::new(&mut leaf_mm).range(1.0..=20.0).speed(0.1)).labelled_by(label.id).changed() {
            p.pipeline.segmentation.voxel.leaf_m = leaf_mm * 1e-3;
        }
        ui.end_row();
        let label = ui.label("Vote window");
        ui.add(egui::DragValue::new(&mut p.filter.type_window).range(1..=100)).labelled_by(label.id);
        ui.end_row();
    });
    ui.horizontal(|ui| {
        let running = b.job.is_some();
        if ui.add_enabled(!running, egui::Button::new("Re-run")).clicked() {
            b.rerun();
        }
        if ui.button("Recorded parameters").clicked() {
            b.edited = b.data.initial_params.clone();
        }
    });
    if let Some(j) = &b.job {
        let (done, total) = j.progress();
        ui.add(egui::ProgressBar::new(if total > 0 { done as f32 / total as f32 } else { 0.0 }).text(format!("{done}/{total}")));
    } else if let Some(r) = &b.report {
        ui.label(format!("Re-run: {} of {} frames differ", r.differences, r.frames));
    }
}

fn decision_line(d: Option<&dorsal_core::decision::GraspDecision>, f: Option<&dorsal_core::decision::FilteredDecision>) -> [String; 2] {
    [
        d.map_or("-".into(), |d| format!("{} {} {:.0} mm {:.0} deg", d.model.name(), d.grasp_type.name(), d.size_mm, d.wrist_rad.to_degrees())),
        f.map_or("-".into(), |f| format!("{} {:.0} mm {:.0} deg", f.grasp_type.name(), f.size_mm, f.wrist_rad.to_degrees())),
    ]
}

fn decision_ui(b: &mut PlaybackBackend, ui: &mut egui::Ui) {
    let Some(p) = b.data.perception_at(b.cursor_s) else {
        ui.label("No processed frame yet");
        return;
    };
    let (raw, filtered) = b.data.decisions_at(p.timestamp);
    let rec = decision_line(raw, filtered);
    let comparison = b.report.as_ref().and_then(|r| r.comparisons.iter().find(|c| c.timestamp == p.timestamp));
    let re = comparison.map(|c| decision_line(c.replayed.raw.as_ref(), c.replayed.filtered.as_ref()));
    egui::Grid::new("decisions_side_by_side").num_columns(3).striped(true).show(ui, |ui| {
        ui.label("");
        ui.label(RichText::new("recorded").strong());
        ui.label(RichText::new("re-run").strong());
        ui.end_row();
        for (i, name) in ["tree", "filtered"].iter().enumerate() {
            ui.label(*name);
            ui.label(&rec[i]);
            ui.label(re.as_ref().map_or("-", |r| r[i].as_str()));
            ui.end_row();
        }
    });
    if let Some(c) = comparison {
        if c.differs() {
            ui.colored_label(DIFF_COLOR, format!("differs: {}", c.differences.join(", ")));
        } else {
            ui.label("same");
        }
    }
    if let Some(d) = raw {
        egui::CollapsingHeader::new("Tree path").default_open(false).show(ui, |ui| {
            for r in &d.path {
                ui.weak(format!("{:?}: {:.4} {:?} {:.4} -> {}", r.rule, r.value, r.comparison, r.threshold, r.outcome));
            }
        });
    }
}

fn hand_ui(b: &mut PlaybackBackend, ui: &mut egui::Ui) {
    let d = &b.data;
    let n = d.hand.partition_point(|h| d.secs(h.timestamp) <= b.cursor_s);
    match n.checked_sub(1).and_then(|i| d.hand.get(i)) {
        Some(h) => {
            ui.label(format!("Wrist {:.1} deg", h.wrist_rad.to_degrees()));
            ui.label(format!("Aperture {:.1} mm, {}", h.aperture_mm, h.grasp_type.name()));
            ui.label(format!("Grip force {:.2} N", h.grip_force_n));
        }
        None => {
            ui.label("No hand state yet");
        }
    }
}

fn flags_ui(b: &mut PlaybackBackend, ui: &mut egui::Ui) {
    ui.label(RichText::new(format!("Flags ({})", b.data.flags.len())).strong());
    let mut jump = None;
    for (i, f) in b.data.flags.iter().enumerate() {
        let s = b.data.secs(f.timestamp);
        if ui.small_button(format!("{s:.3} s {}: {}", f.kind.name(), f.detail)).clicked() {
            jump = Some(i);
        }
    }
    if let Some(r) = &b.report {
        ui.separator();
        ui.label(format!("Re-run differs on {} frames", r.differences));
        let first: Vec<(f64, u64)> = r
            .comparisons
            .iter()
            .filter(|c| c.differs())
            .take(50)
            .map(|c| (b.data.secs(c.timestamp), c.frame_index))
            .collect();
        let mut seek = None;
        for (s, idx) in first {
            if ui.small_button(format!("{s:.3} s frame {idx}")).clicked() {
                seek = Some(s);
            }
        }
        if let Some(s) = seek {
            b.seek(s);
        }
    }
    if let Some(i) = jump {
        b.playing = false;
        b.jump_to_flag(i);
    }
}
