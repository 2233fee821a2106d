//! Playback of a recorded session as a source of the shell (issue 6): [`PlaybackBackend`]
//! implements [`Backend`] with a timeline under the viewport (play / pause, speed, step one
//! frame back and forth, loop a range, scrub, jump to events, bookmarks and flags; hand, EMG and
//! decision plots sharing the time axis), the recorded frame's cloud and perception result in
//! the viewport, and what-if: the pipeline re-run on the recorded frames with edited parameters
//! ([`whatif`], the library's [`crate::session::replay`]), recorded and re-run decisions side by
//! side, differing frames marked on the timeline.
//!
//! [`open_recording`] is the entry point for other backends (the live backend's Source panel)
//! and for `dorsal view`.

pub mod data;
pub mod scene;
pub mod timeline;
pub mod whatif;

use std::path::{Path, PathBuf};

use anyhow::Result;

use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::Bookmark;

use super::app::{Backend, DepthImageRef, PanelId, Repaint};
use super::viewport::ViewportScene;
use crate::runtime::perception_thread::PerceptionParams;
use crate::session::flags::Flag;
use crate::session::replay::ReplayReport;
pub use data::{PlaybackParams, SessionData};
pub use timeline::{panel_ui, timeline_ui};
use whatif::WhatIfJob;

/// Opens `path` as a playback backend (the shell's [`Backend`]).
pub fn open_recording(path: &Path, ctx: &egui::Context) -> Result<Box<dyn Backend>> {
    Ok(Box::new(PlaybackBackend::open(path, ctx, PlaybackParams::default())?))
}

/// Makes the backend that takes over when a recording is closed (the live simulator, with the
/// settings it had when the recording was opened).
pub type ReturnTo = Box<dyn FnOnce(&egui::Context) -> Box<dyn Backend>>;

/// How long one playback frame is drawn before the next, when playing: 60 Hz.
pub const PLAY_REPAINT: std::time::Duration = std::time::Duration::from_millis(16);

/// The playback backend (see the module docs).
pub struct PlaybackBackend {
    data: SessionData,
    params: PlaybackParams,
    ctx: egui::Context,
    cursor_s: f64,
    playing: bool,
    speed: f64,
    loop_on: bool,
    loop_a_s: f64,
    loop_b_s: f64,
    last_time: Option<f64>,
    scene: ViewportScene,
    shown: Option<(usize, Option<Timestamp>)>,
    generation: u64,
    edited: PerceptionParams,
    job: Option<WhatIfJob>,
    report: Option<ReplayReport>,
    bookmark_note: String,
    pending: Vec<Bookmark>,
    message: String,
    return_to: Option<ReturnTo>,
    close_requested: bool,
}

impl std::fmt::Debug for PlaybackBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlaybackBackend")
            .field("path", &self.data.path)
            .field("cursor_s", &self.cursor_s)
            .field("playing", &self.playing)
            .finish_non_exhaustive()
    }
}

impl PlaybackBackend {
    /// Loads the recording.
    pub fn open(path: &Path, ctx: &egui::Context, params: PlaybackParams) -> Result<Self> {
        let data = SessionData::load(path, &params)?;
        let edited = data.initial_params.clone();
        let end = data.duration_secs();
        let mut b = Self {
            data,
            params,
            ctx: ctx.clone(),
            cursor_s: 0.0,
            playing: false,
            speed: 1.0,
            loop_on: false,
            loop_a_s: 0.0,
            loop_b_s: end,
            last_time: None,
            scene: ViewportScene::default(),
            shown: None,
            generation: 0,
            edited,
            job: None,
            report: None,
            bookmark_note: String::new(),
            pending: Vec::new(),
            message: String::new(),
            return_to: None,
            close_requested: false,
        };
        b.refresh_scene();
        Ok(b)
    }

    /// Gives the backend to return to when the recording is closed ([`Self::close`]); without
    /// one, the recording cannot be closed (as under `dorsal view`).
    pub fn set_return_to(&mut self, return_to: ReturnTo) {
        self.return_to = Some(return_to);
    }

    /// True when [`Self::close`] has somewhere to go back to.
    pub fn can_close(&self) -> bool {
        self.return_to.is_some()
    }

    /// Closes the recording: the shell swaps to the backend given by [`Self::set_return_to`]
    /// after this frame. Bookmarks not yet saved are saved first, so none is lost; if that
    /// fails the recording stays open and says why.
    pub fn close(&mut self) {
        if !self.pending.is_empty()
            && let Err(e) = self.save_bookmarks()
        {
            self.message = format!("bookmarks not saved, recording kept open: {}", crate::error_report(&e));
            return;
        }
        self.stop();
        self.close_requested = self.return_to.is_some();
    }

    /// The session.
    pub fn data(&self) -> &SessionData {
        &self.data
    }

    /// The cursor, seconds since the start.
    pub fn cursor_secs(&self) -> f64 {
        self.cursor_s
    }

    /// The held frame shown.
    pub fn frame_position(&self) -> Option<usize> {
        self.data.frame_at(self.cursor_s)
    }

    /// True while playing.
    pub fn is_playing(&self) -> bool {
        self.playing
    }

    /// Play or pause.
    pub fn set_playing(&mut self, on: bool) {
        self.playing = on;
        self.last_time = None;
        if on && self.cursor_s >= self.data.duration_secs() {
            self.cursor_s = if self.loop_on { self.loop_a_s } else { 0.0 };
        }
    }

    /// Moves the cursor to `s` seconds (clamped to the recording).
    pub fn seek(&mut self, s: f64) {
        self.cursor_s = if s.is_finite() { s.clamp(0.0, self.data.duration_secs()) } else { 0.0 };
        self.refresh_scene();
    }

    /// Steps `n` held frames forward (negative: back) and stops playing.
    pub fn step(&mut self, n: i64) {
        self.playing = false;
        let Some(i) = self.frame_position() else { return };
        let j = (i as i64 + n).clamp(0, self.data.frames.len() as i64 - 1) as usize;
        if let Some(f) = self.data.frames.get(j) {
            self.seek(self.data.secs(f.timestamp));
        }
    }

    /// Loops `[a, b]` seconds (swapped if reversed) or stops looping.
    pub fn set_loop(&mut self, on: bool, a_s: f64, b_s: f64) {
        self.loop_on = on;
        self.loop_a_s = a_s.min(b_s).max(0.0);
        self.loop_b_s = a_s.max(b_s).min(self.data.duration_secs());
    }

    /// Playback speed (1 = real time).
    pub fn set_speed(&mut self, speed: f64) {
        if speed.is_finite() && speed > 0.0 {
            self.speed = speed;
        }
    }

    /// The automatic flags.
    pub fn flags(&self) -> &[Flag] {
        &self.data.flags
    }

    /// Jumps to flag `i`.
    pub fn jump_to_flag(&mut self, i: usize) {
        if let Some(t) = self.data.flags.get(i).map(|f| f.timestamp) {
            self.seek(self.data.secs(t));
        }
    }

    /// The next (or previous, `forward = false`) flag after the cursor, if any; jumps there.
    pub fn jump_flag(&mut self, forward: bool) -> Option<usize> {
        let eps = 1e-6;
        let times: Vec<f64> = self.data.flags.iter().map(|f| self.data.secs(f.timestamp)).collect();
        let i = if forward {
            times.iter().position(|&t| t > self.cursor_s + eps)
        } else {
            times.iter().rposition(|&t| t < self.cursor_s - eps)
        }?;
        self.jump_to_flag(i);
        Some(i)
    }

    /// Bookmarks added here and not yet saved into the file.
    pub fn pending_bookmarks(&self) -> &[Bookmark] {
        &self.pending
    }

    /// Adds a bookmark at the cursor (saved with [`PlaybackBackend::save_bookmarks`]).
    pub fn add_bookmark(&mut self, note: &str) {
        let t = Timestamp::from_ns(self.data.start.as_ns() + (self.cursor_s * 1e9).round() as u64);
        self.pending.push(Bookmark { timestamp: t, note: note.to_string() });
    }

    /// Writes the pending bookmarks into the file ([`crate::session::bookmarks`]) and reloads.
    pub fn save_bookmarks(&mut self) -> Result<usize> {
        let n = crate::session::bookmarks::add_bookmarks(&self.data.path, &self.pending)?;
        self.pending.clear();
        let cursor = self.cursor_s;
        self.data = SessionData::load(&self.data.path, &self.params)?;
        self.seek(cursor);
        Ok(n)
    }

    /// The parameters the what-if re-run uses (starts as the recorded ones).
    pub fn edited_params_mut(&mut self) -> &mut PerceptionParams {
        &mut self.edited
    }

    /// Starts the re-run with the edited parameters.
    pub fn rerun(&mut self) {
        self.report = None;
        match WhatIfJob::start(self.data.path.clone(), &self.edited, self.ctx.clone()) {
            Ok(j) => self.job = Some(j),
            Err(e) => self.message = e,
        }
    }

    /// Waits for a running re-run (tests and scripts).
    pub fn wait_rerun(&mut self) -> Option<&ReplayReport> {
        if let Some(j) = self.job.take() {
            match j.wait() {
                Ok(r) => self.report = Some(r),
                Err(e) => self.message = e,
            }
        }
        self.report.as_ref()
    }

    /// The newest finished re-run.
    pub fn report(&self) -> Option<&ReplayReport> {
        self.report.as_ref()
    }

    fn crop(&self) -> dorsal_core::perception::crop::CropBoxParams {
        self.edited.pipeline.segmentation.crop
    }

    fn refresh_scene(&mut self) {
        let pos = self.frame_position();
        let rec_t = self.data.perception_at(self.cursor_s).map(|p| p.timestamp);
        let key = pos.map(|p| (p, rec_t));
        if key == self.shown {
            return;
        }
        self.shown = key;
        self.generation += 1;
        if let Some(f) = pos.and_then(|p| self.data.frames.get(p)) {
            let perception = self.data.perception_at(self.cursor_s);
            self.scene = scene::frame_scene(f, perception, &self.crop(), self.params.max_depth_m, self.generation);
        }
    }

    fn advance(&mut self, now: f64) {
        let dt = self.last_time.map_or(0.0, |t| (now - t).max(0.0));
        self.last_time = Some(now);
        let mut s = self.cursor_s + dt * self.speed;
        let end = if self.loop_on { self.loop_b_s } else { self.data.duration_secs() };
        if s >= end {
            if self.loop_on {
                s = self.loop_a_s;
            } else {
                s = end;
                self.playing = false;
            }
        }
        self.seek(s);
    }

    fn export_frame_dialog(&mut self) {
        let Some(f) = self.frame_position().and_then(|p| self.data.frames.get(p)) else { return };
        let file = rfd::FileDialog::new()
            .add_filter("Point cloud", &["pcd", "ply"])
            .set_file_name(format!("frame_{}.pcd", f.frame_index))
            .save_file();
        if let Some(path) = file {
            self.message = match crate::session::export::export_frame(f, &path) {
                Ok(()) => format!("frame {} written to {}", f.frame_index, path.display()),
                Err(e) => crate::error_report(&e),
            };
        }
    }

    fn export_csv_dialog(&mut self) {
        let Some(dir) = rfd::FileDialog::new().pick_folder() else { return };
        let (a, b) = if self.loop_on { (self.loop_a_s, self.loop_b_s) } else { (0.0, self.data.duration_secs()) };
        let t = |s: f64| Timestamp::from_ns(self.data.start.as_ns() + (s * 1e9).round() as u64);
        let stem = self.data.path.file_stem().map_or("session".to_string(), |s| s.to_string_lossy().into_owned());
        self.message = match dorsal_drivers::recording::SessionReader::open(&self.data.path)
            .map_err(anyhow::Error::from)
            .and_then(|r| crate::session::export::export_csv(&r, t(a), t(b), &dir, &stem))
        {
            Ok(c) => format!(
                "{} decisions, {} hand states, {} EMG rows ({a:.2}-{b:.2} s) written to {}",
                c.decisions,
                c.hand,
                c.emg,
                dir.display()
            ),
            Err(e) => crate::error_report(&e),
        };
    }

    /// The file.
    pub fn path(&self) -> PathBuf {
        self.data.path.clone()
    }
}

impl Backend for PlaybackBackend {
    fn update(&mut self, ctx: &egui::Context) -> Repaint {
        if let Some(r) = self.job.as_ref().and_then(WhatIfJob::poll) {
            self.job = None;
            match r {
                Ok(r) => {
                    self.message = format!("re-run: {} of {} frames differ", r.differences, r.frames);
                    self.report = Some(r);
                }
                Err(e) => self.message = e,
            }
        }
        if self.playing {
            let now = ctx.input(|i| i.time);
            self.advance(now);
            return Repaint::After(PLAY_REPAINT);
        }
        if self.job.is_some() { Repaint::After(PLAY_REPAINT * 6) } else { Repaint::OnInput }
    }

    fn scene(&self) -> &ViewportScene {
        &self.scene
    }

    fn depth_image(&self) -> Option<DepthImageRef<'_>> {
        let f = self.frame_position().and_then(|p| self.data.frames.get(p))?;
        Some(DepthImageRef {
            width_px: f.intrinsics.width_px as usize,
            height_px: f.intrinsics.height_px as usize,
            z16: &f.z16,
            max_depth_mm: self.params.max_depth_m / f.depth_unit_m.max(f32::MIN_POSITIVE),
        })
    }

    fn panels(&self) -> Vec<PanelId> {
        vec![PanelId::Source, PanelId::Perception, PanelId::Decision, PanelId::Hand, PanelId::Experiment]
    }

    fn panel_ui(&mut self, ui: &mut egui::Ui, panel: PanelId) {
        panel_ui(self, ui, panel);
    }

    fn stop(&mut self) {
        self.playing = false;
        if let Some(j) = &self.job {
            j.cancel();
        }
    }

    fn on_key(&mut self, key: egui::Key, pressed: bool, _modifiers: egui::Modifiers) {
        if !pressed {
            return;
        }
        match key {
            egui::Key::Space => self.set_playing(!self.playing),
            egui::Key::ArrowLeft => self.step(-1),
            egui::Key::ArrowRight => self.step(1),
            _ => {}
        }
    }

    fn status(&self) -> String {
        let frame = self.frame_position().and_then(|p| self.data.frames.get(p)).map(|f| f.frame_index);
        let name = self.data.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let mut s = format!(
            "{name}: {:.3} / {:.3} s, frame {}",
            self.cursor_s,
            self.data.duration_secs(),
            frame.map_or("-".into(), |f| f.to_string())
        );
        if !self.message.is_empty() {
            s.push_str(" | ");
            s.push_str(&self.message);
        }
        s
    }

    fn has_timeline(&self) -> bool {
        true
    }

    fn timeline_ui(&mut self, ui: &mut egui::Ui) {
        timeline_ui(self, ui);
    }

    fn take_replacement(&mut self) -> Option<Box<dyn Backend>> {
        if !self.close_requested {
            return None;
        }
        self.close_requested = false;
        let back = self.return_to.take()?;
        Some(back(&self.ctx))
    }
}
