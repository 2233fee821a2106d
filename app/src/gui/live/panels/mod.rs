//! The side panels of the live workbench, one file each. Every label carries its unit.

pub mod controller;
pub mod decision;
pub mod emg;
pub mod hand_link;
pub mod pipeline;
pub mod source;
pub mod virtual_hand;

use egui::{Color32, RichText};

/// Colour of warnings (LINK LOST, too near, errors).
pub const WARN_COLOR: Color32 = Color32::from_rgb(255, 90, 70);
/// Colour of good news (link up).
pub const OK_COLOR: Color32 = Color32::from_rgb(110, 210, 110);

/// A two-column grid row: name, value.
pub fn row(ui: &mut egui::Ui, name: &str, value: impl Into<egui::WidgetText>) {
    ui.label(name);
    ui.label(value);
    ui.end_row();
}

/// A grid row: a name and a widget labelled by it (for screen readers and tests). Returns the
/// widget's response.
pub fn labelled(ui: &mut egui::Ui, name: &str, widget: impl egui::Widget) -> egui::Response {
    let label = ui.label(name);
    let r = ui.add(widget).labelled_by(label.id);
    ui.end_row();
    r
}

/// A value that may be missing, formatted, or an em dash.
pub fn opt<T>(v: Option<T>, f: impl FnOnce(T) -> String) -> String {
    v.map_or_else(|| "—".to_owned(), f)
}

/// A warning line.
pub fn warn(ui: &mut egui::Ui, text: impl Into<String>) {
    ui.label(RichText::new(text.into()).color(WARN_COLOR).strong());
}

/// A slider in display units over a value stored in SI units: `scale` = display units per SI
/// unit (1000 for mm over m). Returns true when it changed.
pub fn scaled_slider(
    ui: &mut egui::Ui,
    value_si: &mut f32,
    scale: f32,
    range: std::ops::RangeInclusive<f32>,
    text: &str,
) -> bool {
    let mut shown = *value_si * scale;
    let changed = ui.add(egui::Slider::new(&mut shown, range).text(text)).changed();
    if changed {
        *value_si = shown / scale;
    }
    changed
}
