//! `dorsal view S.mcap`: opens a session recording in the GUI (playback, timeline, flags,
//! what-if; [`dorsal_app::gui::playback`]).

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;

/// Options of `dorsal view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// The session recording (MCAP).
    pub file: PathBuf,
}

/// Opens `path` in the GUI; returns when the window closes.
pub fn open(path: &Path) -> Result<()> {
    // Load before opening the window, so a bad file is an error on the command line.
    let data = dorsal_app::gui::playback::SessionData::load(path, &Default::default())?;
    drop(data);
    let path = path.to_path_buf();
    dorsal_app::gui::run_with(move |ctx| match dorsal_app::gui::playback::open_recording(&path, ctx) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("dorsal view: {}", dorsal_app::error_report(&e));
            Box::new(dorsal_app::gui::DemoBackend::new(Default::default()))
        }
    })
}

/// Runs the command.
pub fn run(args: &ViewArgs) -> Result<()> {
    open(&args.file)
}
