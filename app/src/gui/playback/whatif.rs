//! What-if: the replay engine ([`crate::session::replay`]) on a worker thread with edited
//! parameters, so the GUI stays responsive; progress and cancel through atomics.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError};

use crate::runtime::perception_thread::PerceptionParams;
use crate::session::replay::{ReplayParams, ReplayReport, replay_with_progress};
use dorsal_drivers::recording::SessionReader;

/// A running or finished re-run.
#[derive(Debug)]
pub struct WhatIfJob {
    done: Arc<AtomicUsize>,
    total: Arc<AtomicUsize>,
    cancel: Arc<AtomicBool>,
    rx: Receiver<Result<ReplayReport, String>>,
}

impl WhatIfJob {
    /// Starts re-running `path` with `params` (the whole perception parameters, recorded seed
    /// included); `ctx` is asked to repaint as frames finish.
    pub fn start(path: PathBuf, params: &PerceptionParams, ctx: egui::Context) -> Result<Self, String> {
        let over = serde_json::to_value(params).map_err(|e| e.to_string())?;
        let done = Arc::new(AtomicUsize::new(0));
        let total = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let (d, t, c) = (Arc::clone(&done), Arc::clone(&total), Arc::clone(&cancel));
        std::thread::Builder::new()
            .name("dorsal-whatif".into())
            .spawn(move || {
                let result = SessionReader::open(&path).map_err(|e| e.to_string()).and_then(|r| {
                    replay_with_progress(&r, &ReplayParams::Override(over), |i, n| {
                        d.store(i, Ordering::Relaxed);
                        t.store(n, Ordering::Relaxed);
                        ctx.request_repaint();
                        !c.load(Ordering::Relaxed)
                    })
                    .map_err(|e| crate::error_report(&e))
                });
                let _ = tx.send(result);
                ctx.request_repaint();
            })
            .map_err(|e| format!("cannot start the what-if thread: {e}"))?;
        Ok(Self { done, total, cancel, rx })
    }

    /// Frames done and to do.
    pub fn progress(&self) -> (usize, usize) {
        (self.done.load(Ordering::Relaxed), self.total.load(Ordering::Relaxed))
    }

    /// Asks the worker to stop after the current frame.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// The result once finished.
    pub fn poll(&self) -> Option<Result<ReplayReport, String>> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Err("the what-if thread stopped".into())),
        }
    }

    /// Waits for the result (tests).
    pub fn wait(self) -> Result<ReplayReport, String> {
        self.rx.recv().map_err(|_| "the what-if thread stopped".to_string())?
    }
}

impl Drop for WhatIfJob {
    fn drop(&mut self) {
        self.cancel();
    }
}
