//! Hand link: simulated hand or the Michelangelo bridge over UDP, connect and disconnect, the
//! link's health (LINK LOST shown prominently, issue 4) and the hand's state.

use egui::RichText;

use super::super::{LinkKind, LiveBackend};
use super::{OK_COLOR, WARN_COLOR, labelled, opt, row};

/// Draws the Hand link panel.
pub fn ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    let active = b.running.as_ref().map(|r| r.link);
    ui.horizontal(|ui| {
        ui.radio_value(&mut b.settings.link, LinkKind::Simulated, LinkKind::Simulated.label());
        ui.radio_value(&mut b.settings.link, LinkKind::UdpBridge, LinkKind::UdpBridge.label());
    });
    let udp = b.settings.link == LinkKind::UdpBridge;
    ui.add_enabled_ui(udp, |ui| {
        egui::Grid::new("hand_link_udp").num_columns(2).show(ui, |ui| {
            let u = &mut b.settings.udp;
            labelled(ui, "bridge host", egui::TextEdit::singleline(&mut u.host).desired_width(120.0));
            labelled(ui, "state port (local)", egui::DragValue::new(&mut u.state_port));
            labelled(ui, "command port", egui::DragValue::new(&mut u.command_port));
            labelled(ui, "hand-sim sim port (0 = real hand)", egui::DragValue::new(&mut u.sim_port));
        });
    });
    if udp && b.settings.udp.sim_port == 0 {
        ui.weak("No sim port: a simulated hand gets no object contact and no muscle activations (E, F) from here.");
    }
    ui.horizontal(|ui| {
        if ui.button("Connect").on_hover_text("Restart the loop with the chosen hand link").clicked() {
            b.restart_in_place();
        }
        let can_disconnect = active == Some(LinkKind::UdpBridge);
        if ui
            .add_enabled(can_disconnect, egui::Button::new("Disconnect"))
            .on_hover_text("Back to the simulated hand")
            .clicked()
        {
            b.settings.link = LinkKind::Simulated;
            b.restart_in_place();
        }
    });
    ui.label(format!("active link: {}", active.map_or("none", LinkKind::label)));

    let c = b.snapshot.control;
    match c {
        Some(c) if c.link.link_up => {
            ui.label(RichText::new("LINK UP").color(OK_COLOR).strong().size(16.0));
        }
        Some(_) => {
            ui.label(RichText::new("LINK LOST").color(WARN_COLOR).strong().size(20.0));
        }
        None => {
            ui.label(RichText::new("NO LINK").color(WARN_COLOR).strong().size(16.0));
        }
    }
    let link = c.map(|c| c.link);
    egui::Grid::new("hand_link_stats").num_columns(2).show(ui, |ui| {
        row(ui, "state rate Hz", opt(b.packet_rate_hz, |r| format!("{r:.0}")));
        row(ui, "last state age ms", opt(link.and_then(|l| l.last_state_age_secs), |a| format!("{:.0}", a * 1e3)));
        row(ui, "states received", opt(link, |l| l.packets_received.to_string()));
        row(ui, "malformed dropped", opt(link, |l| l.malformed.to_string()));
        row(ui, "commands sent", opt(link, |l| l.sent.to_string()));
        row(ui, "send errors", opt(link, |l| l.send_errors.to_string()));
        row(ui, "reconnects", opt(link, |l| l.reconnects.to_string()));
    });
    ui.add_space(4.0);
    ui.label(RichText::new("Hand state").strong());
    let h = c.and_then(|c| c.hand);
    egui::Grid::new("hand_state").num_columns(2).show(ui, |ui| {
        row(ui, "wrist deg", opt(h, |h| format!("{:.1}", h.wrist_rad.to_degrees())));
        row(ui, "aperture mm", opt(h, |h| format!("{:.1}", h.aperture_mm)));
        row(ui, "grasp", opt(h, |h| format!("{}{}", h.grasp_type, if h.thumb_in_transition { " (thumb moving)" } else { "" })));
        row(ui, "grip force N", opt(h, |h| format!("{:.1}", h.grip_force_n)));
    });
}
