//! The Dorsal workbench GUI: an eframe (wgpu) window with the shell ([`app`]) around the 3D
//! viewport ([`viewport`]).
//!
//! [`run`] opens the workbench on the live loop ([`live::LiveBackend`]: simulated camera, hand
//! and EMG, Phase I object 01 in front of the hand, the last session's settings restored);
//! [`run_demo`] opens the synthetic demo scene; [`run_with`] takes any [`app::Backend`].

pub mod app;
pub mod beep;
pub mod demo;
pub mod live;
pub mod playback;
pub mod trials;
pub mod viewport;

pub use app::{AppState, Backend, DepthImageRef, DorsalApp, PanelId, PanelSide, Repaint};
pub use demo::{DemoBackend, DemoParams};
pub use live::{LiveBackend, LiveSettings};

/// Window title.
pub const WINDOW_TITLE: &str = "Dorsal";

/// Initial window size, points: fits a 1280 x 800 screen (the smallest laptop screens in use).
const INITIAL_SIZE_PX: [f32; 2] = [1280.0, 800.0];
/// Smallest window size, points: both side panels and a usable viewport.
const MIN_SIZE_PX: [f32; 2] = [800.0, 500.0];

/// eframe options of the Dorsal window: wgpu renderer, no depth buffer or MSAA for egui's
/// pass (the viewport renders offscreen with its own depth buffer).
pub fn native_options() -> eframe::NativeOptions {
    eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title(WINDOW_TITLE)
            .with_inner_size(INITIAL_SIZE_PX)
            .with_min_inner_size(MIN_SIZE_PX),
        renderer: eframe::Renderer::Wgpu,
        depth_buffer: 0,
        multisampling: 0,
        ..Default::default()
    }
}

/// Opens the window with the backend made by `make_backend` (given the egui context, so a
/// backend fed by other threads can keep it to request repaints). Returns when the window
/// closes.
pub fn run_with(make_backend: impl FnOnce(&egui::Context) -> Box<dyn Backend> + 'static) -> anyhow::Result<()> {
    eframe::run_native(
        WINDOW_TITLE,
        native_options(),
        Box::new(move |cc| {
            let backend = make_backend(&cc.egui_ctx);
            Ok(Box::new(DorsalApp::new(cc, backend)))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the Dorsal window failed: {e}"))
}

/// Opens the window titled "Dorsal" with the synthetic demo scene.
pub fn run_demo() -> anyhow::Result<()> {
    run_with(|_| Box::new(DemoBackend::new(DemoParams::default())))
}

/// Opens the workbench on the live loop with the settings of the last session (eframe
/// persistence) or the defaults (Phase I object 01, simulated hand).
pub fn run() -> anyhow::Result<()> {
    eframe::run_native(
        WINDOW_TITLE,
        native_options(),
        Box::new(|cc| {
            let backend = LiveBackend::from_storage(Some(cc.egui_ctx.clone()), cc.storage);
            Ok(Box::new(DorsalApp::new(cc, Box::new(backend))))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the Dorsal window failed: {e}"))
}
