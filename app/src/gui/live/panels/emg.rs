//! EMG: the two channels' levels, a scrolling plot with the takeover and co-activation
//! thresholds, the calibration recordings (robin: 3 s rest, 3 s maximum contraction each), and
//! the keys that drive the simulated muscles.

use egui::RichText;
use egui::Color32;
use egui_plot::{HLine, Line, Plot, PlotPoints};

use super::super::{CalibrationStep, LiveBackend};
use super::{opt, row, warn};

/// Plot colours: flexor, extensor, the takeover threshold, the co-activation threshold.
const FLEXOR_COLOR: Color32 = Color32::from_rgb(90, 160, 255);
const EXTENSOR_COLOR: Color32 = Color32::from_rgb(255, 170, 60);
const TAKEOVER_COLOR: Color32 = Color32::from_rgb(255, 80, 80);
const COACTIVATION_COLOR: Color32 = Color32::from_rgb(170, 170, 170);

/// Draws the EMG panel.
pub fn ui(ui: &mut egui::Ui, b: &mut LiveBackend) {
    let emg = b.snapshot.control.and_then(|c| c.emg);
    let raw = b.snapshot.control.and_then(|c| c.hand).map(|h| [h.emg_counts[0], h.emg_counts[1]]);
    for (i, name) in ["flexor", "extensor"].into_iter().enumerate() {
        let v = emg.map_or(0.0, |e| e.values[i]);
        let counts = opt(raw, |r| r[i].to_string());
        ui.add(egui::ProgressBar::new(v).text(format!("{name} {:.0} % ({counts} counts)", v * 100.0)));
    }
    let p = b.settings.params.control.controller.emg;
    let running = b.running.as_ref().map_or(p, |r| r.params.control.controller.emg);
    let trace = &b.emg_trace;
    let flex: PlotPoints<'_> = trace.iter().map(|s| [s[0], s[1]]).collect();
    let ext: PlotPoints<'_> = trace.iter().map(|s| [s[0], s[2]]).collect();
    Plot::new("emg_plot")
        .height(120.0)
        .include_y(0.0)
        .include_y(1.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .x_axis_label("s")
        .show(ui, |plot| {
            plot.line(Line::new("flexor", flex).color(FLEXOR_COLOR));
            plot.line(Line::new("extensor", ext).color(EXTENSOR_COLOR));
            plot.hline(HLine::new("takeover", f64::from(running.onset_threshold)).color(TAKEOVER_COLOR));
            plot.hline(
                HLine::new("co-activation", f64::from(running.coactivation_threshold)).color(COACTIVATION_COLOR),
            );
        });
    ui.horizontal_wrapped(|ui| {
        for (name, color) in [
            ("flexor", FLEXOR_COLOR),
            ("extensor", EXTENSOR_COLOR),
            ("takeover threshold", TAKEOVER_COLOR),
            ("co-activation threshold", COACTIVATION_COLOR),
        ] {
            ui.label(RichText::new(name).color(color));
        }
    });
    ui.weak("Hold E: extension (takeover, open). Hold F: flexion (close). Both: co-contraction.");

    ui.add_space(4.0);
    ui.label(RichText::new("Calibration").strong());
    let recording = b.calibration.recording.as_ref().map(|(s, t, n)| (*s, t.elapsed().as_secs_f64(), n.len()));
    ui.horizontal_wrapped(|ui| {
        for (i, step) in CalibrationStep::ALL.into_iter().enumerate() {
            let done = b.calibration.recorded[i].is_some();
            let text = if done { format!("{} (done)", step.label()) } else { step.label().to_owned() };
            if ui.add_enabled(recording.is_none(), egui::Button::new(text)).clicked() {
                b.start_calibration(step);
            }
        }
    });
    if let Some((step, secs, n)) = recording {
        ui.label(format!("recording {:?}: {secs:.1} s, {n} samples", step));
    }
    let complete = b.calibration.recorded.iter().all(Option::is_some);
    if ui.add_enabled(complete && recording.is_none(), egui::Button::new("Apply calibration (restarts the loop)")).clicked()
    {
        b.apply_calibration();
    }
    if let Some(c) = b.calibration.applied {
        egui::Grid::new("emg_calibration").num_columns(2).show(ui, |ui| {
            row(ui, "rest counts", format!("{:.0}, {:.0}", c.baseline_counts[0], c.baseline_counts[1]));
            row(ui, "max counts", format!("{:.0}, {:.0}", c.max_counts[0], c.max_counts[1]));
        });
    } else {
        ui.weak("using the simulated electrodes' calibration");
    }
    if let Some(e) = &b.calibration.error {
        warn(ui, e.clone());
    }
}
