//! Controller: the mode, the gains, speed limits, deadbands and thresholds (applied by
//! restarting the loop: the controller takes its parameters when it is made), STOP and resume.

use egui::{Color32, RichText};

use dorsal_core::control::Mode;

use super::super::LiveBackend;
use super::{WARN_COLOR, row, scaled_slider};

/// rpm per rad/s.
const RAD_S_TO_RPM: f32 = 60.0 / std::f32::consts::TAU;

fn mode_color(m: Mode) -> Color32 {
    match m {
        Mode::Autonomous => Color32::from_rgb(120, 180, 255),
        Mode::Volitional => Color32::from_rgb(255, 200, 80),
        Mode::Holding => Color32::from_rgb(110, 210, 110),
        Mode::Released => Color32::from_rgb(200, 160, 255),
        Mode::Stopped => WARN_COLOR,
    }
}

/// Draws the Controller panel.
pub fn ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    let c = b.snapshot.control;
    ui.horizontal(|ui| {
        ui.label("mode");
        match c {
            Some(c) => ui.label(RichText::new(c.mode.name()).color(mode_color(c.mode)).strong().size(16.0)),
            None => ui.label("—"),
        };
    });
    if let Some(c) = c {
        ui.label(format!("status: {:?}", c.status));
    }
    ui.horizontal(|ui| {
        let stop = egui::Button::new(RichText::new("Stop hand").strong().color(Color32::WHITE))
            .fill(Color32::from_rgb(200, 30, 30));
        if ui.add(stop).clicked() {
            b.set_stopped(true);
        }
        if ui.add_enabled(b.stopped, egui::Button::new("Resume")).clicked() {
            b.set_stopped(false);
        }
    });
    if b.stopped {
        ui.label(RichText::new("STOPPED: zero velocity").color(WARN_COLOR).strong());
    }

    ui.add_space(4.0);
    let p = &mut b.settings.params.control.controller;
    egui::Grid::new("controller_params").num_columns(1).show(ui, |ui| {
        ui.add(egui::Slider::new(&mut p.wrist_gain_per_s, 0.5..=20.0).text("K1 wrist gain 1/s"));
        ui.end_row();
        ui.add(egui::Slider::new(&mut p.size_gain_per_s, 0.5..=20.0).text("K2 aperture gain 1/s"));
        ui.end_row();
        scaled_slider(ui, &mut p.wrist_speed_limit_rad_s, RAD_S_TO_RPM, 1.0..=25.0, "wrist speed limit rpm");
        ui.end_row();
        ui.add(egui::Slider::new(&mut p.grip_speed_limit_mm_s, 10.0..=325.0).text("grip speed limit mm/s"));
        ui.end_row();
        scaled_slider(ui, &mut p.wrist_deadband_rad, 1.0f32.to_degrees(), 0.0..=15.0, "wrist deadband deg");
        ui.end_row();
        ui.add(egui::Slider::new(&mut p.size_deadband_mm, 0.0..=15.0).text("aperture deadband mm"));
        ui.end_row();
        ui.add(egui::Slider::new(&mut p.mode.hold_force_n, 1.0..=30.0).text("holding force threshold N"));
        ui.end_row();
        ui.add(egui::Slider::new(&mut p.emg.onset_threshold, 0.05..=0.9).text("EMG takeover threshold (0-1)"));
        ui.end_row();
        ui.add(egui::Slider::new(&mut p.emg.coactivation_threshold, 0.05..=0.9).text("co-activation threshold (0-1)"));
        ui.end_row();
    });
    let pending = b.restart_pending();
    ui.horizontal(|ui| {
        if ui.add_enabled(pending, egui::Button::new("Apply (restarts the loop)")).clicked() {
            b.restart_in_place();
        }
        if ui.button("Defaults").clicked() {
            b.settings.params.control = Default::default();
        }
    });
    if pending {
        ui.weak("edited: not applied yet");
    }
    if let Some(r) = &b.running {
        let k = r.params.control.controller;
        egui::Grid::new("controller_running").num_columns(2).show(ui, |ui| {
            row(ui, "running K1, K2 1/s", format!("{:.1}, {:.1}", k.wrist_gain_per_s, k.size_gain_per_s));
        });
    }
}
