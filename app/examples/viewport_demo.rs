//! Opens the Dorsal window on the synthetic demo scene.
//!
//! `cargo run -p dorsal --example viewport_demo -- [--points N] [--animate] [--bench]`
//! - `--points N`: cloud size (default 30 000).
//! - `--animate`: turn the wrist continuously.
//! - `--bench`: redraw the 3D view as fast as possible (the overlay is marked changed every frame,
//!   so the viewport's 3D pass runs each time), printing the frame rate every 2 s.

use std::time::{Duration, Instant};

use dorsal_app::gui::viewport::ViewportScene;
use dorsal_app::gui::{Backend, DemoBackend, DemoParams, DepthImageRef, PanelId, Repaint};

/// Counts frames and prints the rate (the demo backend does the rest).
struct Bench {
    inner: DemoBackend,
    /// A copy of the demo's scene whose overlay generation changes every frame.
    scene: ViewportScene,
    /// The demo's overlay generation last copied.
    inner_overlay_generation: u64,
    frames: u32,
    since: Instant,
}

/// How often the rate is printed.
const REPORT_EVERY: Duration = Duration::from_secs(2);

impl Backend for Bench {
    fn update(&mut self, ctx: &egui::Context) -> Repaint {
        let _ = self.inner.update(ctx);
        let inner = self.inner.scene();
        if inner.generation != self.scene.generation || inner.overlay_generation != self.inner_overlay_generation {
            self.inner_overlay_generation = inner.overlay_generation;
            self.scene = inner.clone();
        }
        self.scene.overlay_generation = self.scene.overlay_generation.wrapping_add(1 << 32);
        self.frames += 1;
        let elapsed = self.since.elapsed();
        if elapsed >= REPORT_EVERY {
            let fps = f64::from(self.frames) / elapsed.as_secs_f64();
            println!("{fps:.1} fps ({} points, {:.1} ms per frame)", self.inner.scene().points.len(), 1e3 / fps);
            self.frames = 0;
            self.since = Instant::now();
        }
        Repaint::Now
    }
    fn scene(&self) -> &ViewportScene {
        &self.scene
    }
    fn depth_image(&self) -> Option<DepthImageRef<'_>> {
        self.inner.depth_image()
    }
    fn panels(&self) -> Vec<PanelId> {
        self.inner.panels()
    }
    fn panel_ui(&mut self, ui: &mut egui::Ui, panel: PanelId) {
        self.inner.panel_ui(ui, panel);
    }
    fn stop(&mut self) {
        self.inner.stop();
    }
    fn on_key(&mut self, key: egui::Key, pressed: bool, modifiers: egui::Modifiers) {
        self.inner.on_key(key, pressed, modifiers);
    }
    fn status(&self) -> String {
        self.inner.status()
    }
}

fn main() -> anyhow::Result<()> {
    let mut params = DemoParams::default();
    let (mut animate, mut bench) = (false, false);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--points" => {
                let n = args.next().ok_or_else(|| anyhow::anyhow!("--points needs a number"))?;
                params.point_count = n.parse().map_err(|e| anyhow::anyhow!("--points {n}: {e}"))?;
            }
            "--animate" => animate = true,
            "--bench" => bench = true,
            other => anyhow::bail!("unknown argument {other:?} (try --points N, --animate, --bench)"),
        }
    }
    dorsal_app::gui::run_with(move |_| {
        let mut demo = DemoBackend::new(params);
        demo.animate = animate;
        if bench {
            let scene = demo.scene().clone();
            let inner_overlay_generation = scene.overlay_generation;
            Box::new(Bench { inner: demo, scene, inner_overlay_generation, frames: 0, since: Instant::now() })
        } else {
            Box::new(demo)
        }
    })
}
