//! Decision (paper 2.4): the model and its dimensions, the grasp type, size and wrist angle raw
//! and filtered, the vote margin, and the decision tree's path.

use egui::RichText;

use dorsal_core::shapes::Primitive;

use super::super::LiveBackend;
use super::{opt, row, warn};

fn dims(p: &Primitive) -> String {
    match p {
        Primitive::Sphere(s) => format!("diameter {:.0} mm", s.radius_m * 2e3),
        Primitive::Cylinder(c) => format!("diameter {:.0} mm, length {:.0} mm", c.radius_m * 2e3, c.length_m * 1e3),
        Primitive::Cuboid(b) => format!("{:.0} x {:.0} x {:.0} mm", b.dims_m[0] * 1e3, b.dims_m[1] * 1e3, b.dims_m[2] * 1e3),
    }
}

/// Draws the Decision panel.
pub fn ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    let out = b.snapshot.perception.clone();
    let Some(out) = out else {
        ui.weak("no perception result yet");
        return;
    };
    let d = out.decision.as_ref();
    let f = out.filtered.as_ref();
    egui::Grid::new("decision_values").num_columns(3).striped(true).show(ui, |ui| {
        ui.label("");
        ui.label("raw");
        ui.label("filtered");
        ui.end_row();
        ui.label("model");
        ui.label(opt(out.model, |m| m.to_string()));
        ui.label("");
        ui.end_row();
        ui.label("grasp type");
        ui.label(opt(d, |d| d.grasp_type.to_string()));
        ui.label(opt(f, |f| f.grasp_type.to_string()));
        ui.end_row();
        ui.label("grasp size mm");
        ui.label(opt(d, |d| format!("{:.0}{}", d.size_mm, if d.size_clamped { " (clamped)" } else { "" })));
        ui.label(opt(f, |f| format!("{:.0}", f.size_mm)));
        ui.end_row();
        ui.label("wrist deg");
        ui.label(opt(d, |d| format!("{:.1}{}", d.wrist_rad.to_degrees(), if d.wrist_flipped { " (flipped)" } else { "" })));
        ui.label(opt(f, |f| format!("{:.1}", f.wrist_rad.to_degrees())));
        ui.end_row();
    });
    egui::Grid::new("decision_more").num_columns(2).show(ui, |ui| {
        row(ui, "dimensions", opt(out.primitive.as_ref(), dims));
        row(ui, "grasp dimension mm", opt(d, |d| format!("{:.0}", d.grasp_dim_m * 1e3)));
        row(ui, "length mm", opt(d.and_then(|d| d.length_m), |l| format!("{:.0}", l * 1e3)));
        row(ui, "approach", opt(d.and_then(|d| d.approach), |a| format!("{a:?}").to_lowercase()));
        row(ui, "wrist needed deg", opt(d, |d| format!("{:.1}", d.wrist_required_rad.to_degrees())));
        row(
            ui,
            "vote (of window)",
            opt(f, |f| format!("{} {}/{}, margin {}", f.vote.winner, f.vote.votes, f.vote.total, f.vote.margin)),
        );
        row(ui, "aimed face mm", opt(out.face, |a| format!("{:.0} x {:.0}", a.length_m * 1e3, a.width_m * 1e3)));
    });
    ui.label(RichText::new("Decision tree path").strong());
    match d {
        Some(d) => {
            for (i, r) in d.path.iter().enumerate() {
                ui.label(format!("{}. {r}", i + 1));
            }
            for fb in &d.fallbacks {
                ui.weak(format!("fallback: {fb:?}"));
            }
        }
        None => {
            ui.weak("no decision in the newest frame");
        }
    }
    if let Some(e) = &out.decision_error {
        warn(ui, e.clone());
    }
}
