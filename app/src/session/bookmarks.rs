//! Bookmarks saved into a finished session file. An MCAP file's summary and index are written
//! at its end, so a message cannot be appended in place; instead the file is copied message by
//! message (every channel as it is, [`Record::Raw`]) into a new file beside it with the new
//! bookmarks on `/dorsal/bookmark`, the copy is read back and checked (every old message count
//! plus the new bookmarks), synced, and only then renamed over the original (an atomic
//! replace on the same file system). If anything fails, the original is untouched and the
//! temporary file removed: no data is ever lost.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use dorsal_drivers::recording::{Bookmark, Channel, Record, SessionReader, WriterParams, save_records};

/// The temporary file next to `path` a rewrite goes through.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.bookmarks.tmp"))
}

/// Adds `bookmarks` to the session file `path` (see the module docs). Returns the number of
/// bookmarks in the file afterwards.
pub fn add_bookmarks(path: &Path, bookmarks: &[Bookmark]) -> Result<usize> {
    if bookmarks.is_empty() {
        return Ok(SessionReader::open(path)?.bookmarks()?.len());
    }
    let reader = SessionReader::open(path).with_context(|| format!("opening {}", path.display()))?;
    if let Some(r) = reader.recovery() {
        bail!("{}: the file is damaged ({}); not rewriting it", path.display(), r.reason);
    }
    let before = reader.message_counts().clone();
    let info = reader.session_info().cloned().unwrap_or_default();
    let tmp = temp_path(path);
    let mut failed: Option<anyhow::Error> = None;
    let copied = reader.all_messages().map_while(|m| match m {
        Ok(m) => match m.channel {
            Some(channel) => Some(Some(Record::Raw { channel, timestamp: m.log_time, data: m.data })),
            None => Some(None),
        },
        Err(e) => {
            failed = Some(anyhow::Error::from(e));
            None
        }
    });
    let new = bookmarks.iter().filter_map(|b| {
        serde_json::to_vec(b).ok().map(|json| Record::Json { channel: Channel::Bookmark, timestamp: b.timestamp, json })
    });
    let params = WriterParams { chunk_max_wall: None, ..WriterParams::default() };
    let saved = save_records(&tmp, &info, &params, copied.flatten().chain(new));
    let check = || -> Result<usize> {
        saved?;
        if let Some(e) = failed.take() {
            return Err(e.context(format!("reading {}", path.display())));
        }
        let copy = SessionReader::open(&tmp)?;
        for (topic, n) in &before {
            let got = copy.message_counts().get(topic).copied().unwrap_or(0);
            let want = if topic == Channel::Bookmark.topic() { n + bookmarks.len() as u64 } else { *n };
            if got != want {
                bail!("the copy has {got} messages on {topic}, expected {want}");
            }
        }
        let marks = copy.bookmarks()?.len();
        std::fs::File::open(&tmp).and_then(|f| f.sync_all()).context("syncing the copy")?;
        Ok(marks)
    };
    match check() {
        Ok(marks) => {
            std::fs::rename(&tmp, path).with_context(|| format!("replacing {}", path.display()))?;
            Ok(marks)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e.context(format!("{}: bookmarks not saved, the file is unchanged", path.display())))
        }
    }
}
