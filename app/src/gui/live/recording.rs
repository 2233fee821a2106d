//! Recording from the live workbench (issue 6): the loop always keeps the last seconds in a ring
//! buffer (key B or the Source panel saves them, so a failure is caught without recording
//! everything); a whole session can be recorded to a file; and a recording is opened as a
//! source, replacing this backend by the playback backend until it is closed.
//!
//! Files go to [`RecordingSettings::dir`], named by the UTC time they were started
//! (`ring-20261212-173501.mcap`, `session-...`), so nothing recorded is ever overwritten.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use dorsal_drivers::recording::RingSaveJob;

use super::LiveBackend;
use crate::gui::playback::{PlaybackBackend, PlaybackParams};
use crate::runtime::recording::RecordingSink;

pub use super::settings::RecordingSettings;

/// A ring save in progress: where, and the writer's job.
pub struct RingSave {
    /// The file being written.
    pub path: PathBuf,
    job: RingSaveJob,
}

impl std::fmt::Debug for RingSave {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RingSave").field("path", &self.path).finish_non_exhaustive()
    }
}

/// Seconds per day.
const DAY_SECS: u64 = 86_400;

/// `YYYYMMDD-HHMMSS` (UTC) of `unix_secs`, by the proleptic Gregorian calendar (days to civil
/// date after H. Hinnant's `civil_from_days`, public-domain algorithm description).
pub fn utc_stamp(unix_secs: u64) -> String {
    let days = (unix_secs / DAY_SECS) as i64;
    let secs = unix_secs % DAY_SECS;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}{month:02}{day:02}-{:02}{:02}{:02}", secs / 3600, secs % 3600 / 60, secs % 60)
}

/// A new file `dir/prefix-STAMP.mcap` that does not exist yet (a suffix `-2`, `-3`, ... is added
/// when two are made within a second).
pub fn new_session_path(dir: &Path, prefix: &str) -> PathBuf {
    let secs = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let stamp = utc_stamp(secs);
    let mut path = dir.join(format!("{prefix}-{stamp}.mcap"));
    let mut n = 2;
    while path.exists() {
        path = dir.join(format!("{prefix}-{stamp}-{n}.mcap"));
        n += 1;
    }
    path
}

/// The `.mcap` files in `dir`, sorted by name (missing or unreadable folder: none).
pub fn list_recordings(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("mcap")))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

impl LiveBackend {
    /// The sink the next loop starts with: the session file while recording one, else the ring
    /// (none when the ring is set to 0 s).
    pub(crate) fn recording_sink(&self) -> Option<RecordingSink> {
        match &self.recording_file {
            Some(path) => Some(RecordingSink::file(path.clone())),
            None if self.settings.recording.ring_secs > 0.0 => {
                Some(RecordingSink::ring(self.settings.recording.ring_secs))
            }
            None => None,
        }
    }

    /// The last notice for the user (what was saved, opened or restarted).
    pub fn notice(&self) -> Option<&str> {
        self.notice.as_deref()
    }

    /// The file the session is being recorded to, if any.
    pub fn recording_file(&self) -> Option<&Path> {
        self.recording_file.as_deref()
    }

    /// Starts recording the session to a new file (the loop restarts with a file sink; the hand
    /// keeps its pose).
    pub fn start_file_recording(&mut self) {
        let dir = self.settings.recording.dir.clone();
        if let Err(e) = std::fs::create_dir_all(&dir) {
            self.error = Some(format!("cannot create the recordings folder {}: {e}", dir.display()));
            return;
        }
        let path = new_session_path(&dir, "session");
        self.recording_file = Some(path.clone());
        self.restart_in_place();
        self.notice = Some(format!("recording to {}", path.display()));
    }

    /// Ends the session file (the loop restarts with the ring); the file is complete on disk.
    pub fn stop_file_recording(&mut self) {
        let Some(path) = self.recording_file.take() else { return };
        self.restart_in_place();
        self.notice = Some(format!("recorded {}", path.display()));
    }

    /// Saves the ring's last seconds to a new file (key B). Reports through the notice line
    /// when the writer is done.
    pub fn save_ring(&mut self) {
        self.save_ring_as("ring");
    }

    /// Saves the ring's last seconds to a new file `prefix-<UTC>.mcap` in the recordings folder
    /// and returns its path (`None`, with the reason shown, when there is no ring or a save is
    /// still being written).
    pub fn save_ring_as(&mut self, prefix: &str) -> Option<PathBuf> {
        if self.ring_save.is_some() {
            self.notice = Some("a ring save is still being written".into());
            return None;
        }
        let Some(rec) = self.handle.as_ref().and_then(|h| h.recording()) else {
            self.error = Some("no ring buffer: set its length above 0 s (Source panel)".into());
            return None;
        };
        let dir = self.settings.recording.dir.clone();
        if let Err(e) = std::fs::create_dir_all(&dir) {
            self.error = Some(format!("cannot create the recordings folder {}: {e}", dir.display()));
            return None;
        }
        let path = new_session_path(&dir, prefix);
        match rec.save_ring(&path) {
            Ok(job) => {
                self.notice = Some(format!("saving the last {:.0} s to {}", self.settings.recording.ring_secs, path.display()));
                self.ring_save = Some(RingSave { path: path.clone(), job });
                Some(path)
            }
            Err(e) => {
                self.error = Some(e.to_string());
                None
            }
        }
    }

    /// Looks whether a ring save finished (called every frame).
    pub(crate) fn poll_ring_save(&mut self) {
        if self.ring_save.as_ref().is_some_and(|s| s.job.is_done())
            && let Some(s) = self.ring_save.take()
        {
            match s.job.wait() {
                Ok(r) => {
                    self.notice = Some(format!(
                        "saved {} messages ({:.1} MB) to {}",
                        r.records,
                        r.bytes as f64 / 1e6,
                        r.path.display()
                    ));
                }
                Err(e) => self.error = Some(format!("{}: {e}", s.path.display())),
            }
        }
    }

    /// Opens `path` as the source: the playback backend replaces this one after this frame (the
    /// loop stops), and closing the recording comes back to the simulator with these settings.
    pub fn open_recording(&mut self, path: &Path) {
        let Some(ctx) = self.ctx.clone() else {
            self.error = Some("the window is not ready yet".into());
            return;
        };
        match PlaybackBackend::open(path, &ctx, PlaybackParams::default()) {
            Ok(mut playback) => {
                let settings = self.settings.clone();
                let calibration = self.calibration.applied;
                playback.set_return_to(Box::new(move |ctx: &egui::Context| {
                    let mut live = LiveBackend::new_with_calibration(Some(ctx.clone()), settings, calibration);
                    live.notice = Some("back to the simulator".into());
                    Box::new(live)
                }));
                self.replacement = Some(Box::new(playback));
            }
            Err(e) => self.error = Some(format!("{}: {}", path.display(), crate::error_report(&e))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps_match_known_dates() {
        assert_eq!(utc_stamp(0), "19700101-000000");
        // 2026-12-12 17:35:01 UTC.
        assert_eq!(utc_stamp(1_797_096_901), "20261212-173501");
        // 2024-02-29 23:59:59 UTC (leap day).
        assert_eq!(utc_stamp(1_709_251_199), "20240229-235959");
    }

    #[test]
    fn new_session_paths_never_name_an_existing_file() {
        let dir = std::env::temp_dir().join(format!("dorsal-rec-names-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let a = new_session_path(&dir, "ring");
        std::fs::write(&a, b"x").unwrap();
        let b = new_session_path(&dir, "ring");
        assert_ne!(a, b);
        assert!(!b.exists());
        assert_eq!(list_recordings(&dir), vec![a.clone()]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
