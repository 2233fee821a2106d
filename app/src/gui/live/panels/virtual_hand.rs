//! Experiment: the virtual hand's pose (mouse: ctrl + drag in the 3D view, or drag the values;
//! keys: see Help), back to the approach pose, and the scripted approach of the current target.

use glam::{EulerRot, Quat, Vec3};

use dorsal_core::Isometry3;

use super::super::LiveBackend;
use super::{labelled, opt, row};
use crate::runtime::UserSource;

/// Draws the Experiment panel.
pub fn ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    let scripted = b.running.as_ref().is_some_and(|r| r.user == UserSource::Scripted);
    ui.horizontal(|ui| {
        if !scripted {
            if ui.button("Run scripted approach").clicked() {
                b.run_scripted();
            }
        } else if ui.button("Back to the keyboard").clicked() {
            b.end_scripted();
        }
        if ui.add_enabled(!scripted, egui::Button::new("Approach pose")).clicked() {
            b.pose = b.home_pose;
        }
    });
    if scripted {
        let phase = b.snapshot.world.and_then(|w| w.user_phase);
        ui.label(format!("scripted user: {}", opt(phase, |p| format!("{p:?}"))));
        if b.handle.as_ref().is_some_and(|h| h.user_finished()) {
            ui.label("the scripted trial has ended");
        }
    }
    ui.add_enabled_ui(!scripted, |ui| {
        let t = b.pose.translation_m * 1e3;
        let (yaw, pitch, roll) = b.pose.rotation.to_euler(EulerRot::ZXY);
        let mut v = [t.x, t.y, t.z, yaw.to_degrees(), pitch.to_degrees(), roll.to_degrees()];
        let mut changed = false;
        egui::Grid::new("virtual_hand_pose").num_columns(2).show(ui, |ui| {
            for (i, name) in ["x mm", "y mm", "z mm", "turn deg", "tilt deg", "roll deg"].into_iter().enumerate() {
                changed |= labelled(ui, name, egui::DragValue::new(&mut v[i]).speed(1.0).max_decimals(0)).changed();
            }
        });
        if changed {
            let r = Quat::from_euler(EulerRot::ZXY, v[3].to_radians(), v[4].to_radians(), v[5].to_radians());
            b.pose = Isometry3::new(r, Vec3::new(v[0], v[1], v[2]) * 1e-3);
        }
    });
    let w = b.snapshot.world;
    egui::Grid::new("virtual_hand_world").num_columns(2).show(ui, |ui| {
        row(ui, "object", opt(w, |w| format!("{:?}", w.contact).to_lowercase()));
        row(
            ui,
            "camera to target mm",
            opt(b.depth_quality.and_then(|q| q.target_depth_m), |z| format!("{:.0}", z * 1e3)),
        );
    });
    ui.weak("Keys: W/S A/D R/V move, I/K J/L U/O turn, H approach pose (Help lists them).");
    ui.weak("Mouse: ctrl + left drag in the 3D view moves the hand, ctrl + right drag turns it.");
}
