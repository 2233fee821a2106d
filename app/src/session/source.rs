//! Any depth recording as a sequence of frames: Dorsal session recordings (MCAP,
//! `/dorsal/depth/z16`) and RealSense Viewer recordings (ROS1 `.bag`, ROS2 `.db3`, through
//! [`dorsal_drivers::realsense::DepthRecording`]).

use std::io::Read;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use dorsal_core::depth::DepthFrame;
use dorsal_drivers::realsense::DepthRecording;
use dorsal_drivers::recording::{Channel, SessionReader};

/// The 8 magic bytes an MCAP file starts with (MCAP specification, "Magic").
pub const MCAP_MAGIC: [u8; 8] = *b"\x89MCAP0\r\n";

/// An opened depth recording.
#[derive(Debug)]
pub enum DepthSource {
    /// A Dorsal session recording.
    Mcap(Box<SessionReader>),
    /// A RealSense recording.
    RealSense(Box<DepthRecording>),
}

/// True when `path` starts with the MCAP magic.
pub fn is_mcap(path: &Path) -> bool {
    let mut magic = [0u8; 8];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok() && magic == MCAP_MAGIC
}

/// True when `path` names a recording rather than a point-cloud file: an MCAP file, a `.bag`
/// or `.db3` file, or a directory (a rosbag2 folder).
pub fn is_recording(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    path.is_dir() || matches!(ext.as_deref(), Some("mcap" | "bag" | "db3")) || is_mcap(path)
}

impl DepthSource {
    /// Opens `path`: MCAP by its magic bytes, otherwise a RealSense recording.
    pub fn open(path: &Path) -> Result<Self> {
        if is_mcap(path) {
            let r = SessionReader::open(path).with_context(|| format!("opening {}", path.display()))?;
            Ok(Self::Mcap(Box::new(r)))
        } else {
            let r = DepthRecording::open(path).with_context(|| format!("opening {}", path.display()))?;
            Ok(Self::RealSense(Box::new(r)))
        }
    }

    /// The file.
    pub fn path(&self) -> PathBuf {
        match self {
            Self::Mcap(r) => r.path().to_path_buf(),
            Self::RealSense(r) => r.path().to_path_buf(),
        }
    }

    /// Number of depth frames.
    pub fn frame_count(&self) -> usize {
        match self {
            Self::Mcap(r) => r.count(Channel::DepthZ16) as usize,
            Self::RealSense(r) => r.frame_count(),
        }
    }

    /// Frame `n` (0-based, file order). The error names the file and the frame, and the
    /// valid range when `n` is out of it.
    pub fn frame(&self, n: usize) -> Result<DepthFrame> {
        let count = self.frame_count();
        let path = self.path();
        if n >= count {
            bail!(
                "{}: frame {n} is out of range: the recording has {count} depth frames (0..={})",
                path.display(),
                count.saturating_sub(1)
            );
        }
        match self {
            Self::Mcap(r) => match r.iter_depth_frames().nth(n) {
                Some(f) => f.with_context(|| format!("{}: frame {n}", path.display())),
                None => bail!("{}: frame {n}: the file ends before it", path.display()),
            },
            Self::RealSense(r) => r.frame(n).with_context(|| format!("{}: frame {n}", path.display())),
        }
    }

    /// Every frame in order, one at a time.
    pub fn frames(&self) -> Box<dyn Iterator<Item = Result<DepthFrame>> + '_> {
        match self {
            Self::Mcap(r) => Box::new(r.iter_depth_frames().map(|f| f.map_err(anyhow::Error::from))),
            Self::RealSense(r) => Box::new(r.iter().map(|f| f.map_err(anyhow::Error::from))),
        }
    }
}
