//! The live Intel RealSense D435 (cargo feature `realsense`), through `realsense-rust` 1.3 and
//! Intel's librealsense2, which must be installed to build with this feature.
//!
//! The paper's camera (Castro & Dosen 2022, section 2.1; facts.md): a D435 on the back of the
//! hand streaming depth at 424 x 240 px, Z16, 90 fps. The stream's intrinsics and depth unit are
//! read from the device (each unit is calibrated differently), and every frame goes through
//! [`super::convert`] like the recorded ones.
//!
//! Hot-plug: when a frame does not arrive, the device list is checked; an unplugged camera gives
//! [`LiveError::DeviceLost`], and the next [`LiveCamera::next_frame`] tries to open the same
//! serial number again (so a caller that keeps calling resumes when the camera is back).

use std::collections::HashSet;
use std::ffi::CString;
use std::time::Duration;

use dorsal_core::camera::Intrinsics;
use dorsal_core::depth::DepthFrame;
use realsense_rust::config::Config;
use realsense_rust::context::Context;
use realsense_rust::frame::{DepthFrame as RsDepthFrame, FrameEx, PixelKind};
use realsense_rust::kind::{Rs2CameraInfo, Rs2Format, Rs2Option, Rs2ProductLine, Rs2StreamKind};
use realsense_rust::pipeline::{ActivePipeline, FrameWaitError, InactivePipeline};

use super::convert::{self, ConvertError, DepthImage};

/// Settings of the live camera.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveParams {
    /// Serial number of the camera to open; `None` opens the first camera whose name contains
    /// [`LiveParams::model`].
    pub serial: Option<String>,
    /// Product-name fragment a camera must have when no serial is given. Default `"D435"` (the
    /// paper's camera; D435i units are named "Intel RealSense D435I" and match too).
    pub model: String,
    /// Depth width. Default 424 px (paper section 2.1).
    pub width_px: u32,
    /// Depth height. Default 240 px (paper section 2.1).
    pub height_px: u32,
    /// Frame rate. Default 90 fps (paper section 2.1).
    pub fps_hz: u32,
    /// How long [`LiveCamera::next_frame`] waits for a frame. Default 1 s: 90 frame periods
    /// (11 ms each), long enough for the first frames after start (auto-exposure settles in a
    /// few hundred ms) and short enough to notice an unplugged camera quickly.
    pub frame_timeout_secs: f64,
}

impl Default for LiveParams {
    fn default() -> Self {
        Self {
            serial: None,
            model: "D435".to_string(),
            width_px: 424,
            height_px: 240,
            fps_hz: 90,
            frame_timeout_secs: 1.0,
        }
    }
}

/// A camera librealsense sees.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraSummary {
    /// Product name, e.g. "Intel RealSense D435".
    pub name: String,
    /// Serial number.
    pub serial: String,
}

/// Why the live camera cannot deliver.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LiveError {
    /// No (matching) camera is connected.
    #[error("no RealSense camera found: {0}")]
    NoCamera(String),
    /// The camera was unplugged or stopped answering; the next frame request retries.
    #[error("RealSense camera {serial} was disconnected (next_frame() retries opening it)")]
    DeviceLost {
        /// Serial number of the lost camera.
        serial: String,
    },
    /// No frame within the timeout while the camera is still listed.
    #[error("RealSense camera {serial}: no depth frame within {secs} s")]
    Timeout {
        /// Serial number.
        serial: String,
        /// The timeout.
        secs: f64,
    },
    /// The camera cannot stream what was asked for.
    #[error("RealSense camera {serial}: cannot stream depth {width_px}x{height_px} Z16 at {fps_hz} fps: {detail}")]
    Stream {
        /// Serial number.
        serial: String,
        /// Width asked for.
        width_px: u32,
        /// Height asked for.
        height_px: u32,
        /// Rate asked for.
        fps_hz: u32,
        /// librealsense's message.
        detail: String,
    },
    /// A librealsense call failed.
    #[error("librealsense: {0}")]
    Sdk(String),
    /// Bad settings.
    #[error("live camera settings: {0}")]
    Params(String),
    /// A frame could not be converted.
    #[error("RealSense frame: {0}")]
    Frame(#[from] ConvertError),
}

/// Cameras librealsense currently sees.
fn list(context: &Context) -> Vec<CameraSummary> {
    let info = |d: &realsense_rust::device::Device, what| {
        d.info(what).map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
    };
    context
        .query_devices(HashSet::from([Rs2ProductLine::Depth]))
        .iter()
        .map(|d| CameraSummary { name: info(d, Rs2CameraInfo::Name), serial: info(d, Rs2CameraInfo::SerialNumber) })
        .collect()
}

/// Lists the RealSense cameras connected now.
pub fn connected_cameras() -> Result<Vec<CameraSummary>, LiveError> {
    let context = Context::new().map_err(|e| LiveError::Sdk(e.to_string()))?;
    Ok(list(&context))
}

/// A streaming D435: depth frames with the device's intrinsics and depth unit.
pub struct LiveCamera {
    params: LiveParams,
    frame_timeout: Duration,
    context: Context,
    pipeline: Option<ActivePipeline>,
    camera: CameraSummary,
    intrinsics: Intrinsics,
    depth_unit_m: f32,
}

impl std::fmt::Debug for LiveCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveCamera")
            .field("camera", &self.camera)
            .field("streaming", &self.pipeline.is_some())
            .field("intrinsics", &self.intrinsics)
            .field("depth_unit_m", &self.depth_unit_m)
            .finish()
    }
}

/// A started pipeline with what the device reports about its depth stream.
struct Started {
    pipeline: ActivePipeline,
    intrinsics: Intrinsics,
    depth_unit_m: f32,
}

fn start(context: &Context, params: &LiveParams, camera: &CameraSummary) -> Result<Started, LiveError> {
    let stream_err = |detail: String| LiveError::Stream {
        serial: camera.serial.clone(),
        width_px: params.width_px,
        height_px: params.height_px,
        fps_hz: params.fps_hz,
        detail,
    };
    let serial = CString::new(camera.serial.clone())
        .map_err(|_| LiveError::Params(format!("serial {:?} contains a NUL byte", camera.serial)))?;
    let mut config = Config::new();
    config.enable_device_from_serial(&serial).map_err(|e| LiveError::Sdk(e.to_string()))?;
    config
        .enable_stream(
            Rs2StreamKind::Depth,
            None,
            params.width_px as usize,
            params.height_px as usize,
            Rs2Format::Z16,
            params.fps_hz as usize,
        )
        .map_err(|e| stream_err(e.to_string()))?;
    let inactive = InactivePipeline::try_from(context).map_err(|e| LiveError::Sdk(e.to_string()))?;
    let pipeline = inactive.start(Some(config)).map_err(|e| stream_err(e.to_string()))?;

    let profile = pipeline
        .profile()
        .streams()
        .iter()
        .find(|s| s.kind() == Rs2StreamKind::Depth)
        .map(|s| s.intrinsics())
        .ok_or_else(|| stream_err("the started pipeline has no depth stream".into()))?
        .map_err(|e| stream_err(format!("no depth intrinsics: {e}")))?;
    let intrinsics = convert::intrinsics(
        profile.width() as u32,
        profile.height() as u32,
        f64::from(profile.fx()),
        f64::from(profile.fy()),
        f64::from(profile.ppx()),
        f64::from(profile.ppy()),
    )?;
    let depth_unit_m = pipeline
        .profile()
        .device()
        .sensors()
        .iter()
        .find_map(|s| s.get_option(Rs2Option::DepthUnits))
        .ok_or_else(|| stream_err("no sensor reports the Depth Units option".into()))?;
    Ok(Started { pipeline, intrinsics, depth_unit_m })
}

/// The camera `params` asks for among those connected.
fn choose(context: &Context, params: &LiveParams) -> Result<CameraSummary, LiveError> {
    let cameras = list(context);
    if cameras.is_empty() {
        return Err(LiveError::NoCamera(
            "librealsense sees no device (is the camera on a USB 3 port, and are Intel's udev rules installed?)"
                .into(),
        ));
    }
    let seen = || cameras.iter().map(|c| format!("{} ({})", c.name, c.serial)).collect::<Vec<_>>().join(", ");
    let found = match &params.serial {
        Some(serial) => cameras.iter().find(|c| &c.serial == serial),
        None => cameras.iter().find(|c| c.name.contains(&params.model)),
    };
    found.cloned().ok_or_else(|| match &params.serial {
        Some(serial) => LiveError::NoCamera(format!("no camera with serial {serial}; connected: {}", seen())),
        None => LiveError::NoCamera(format!("no {} among the connected cameras: {}", params.model, seen())),
    })
}

impl LiveCamera {
    /// Opens the camera `params` names (or the first D435) and starts depth streaming.
    pub fn open(params: LiveParams) -> Result<Self, LiveError> {
        let frame_timeout = Duration::try_from_secs_f64(params.frame_timeout_secs)
            .ok()
            .filter(|d| !d.is_zero())
            .ok_or_else(|| {
                LiveError::Params(format!(
                    "frame_timeout_secs = {} must be a positive number of seconds",
                    params.frame_timeout_secs
                ))
            })?;
        if params.width_px == 0 || params.height_px == 0 || params.fps_hz == 0 {
            return Err(LiveError::Params(format!(
                "{}x{} px at {} fps is not a stream",
                params.width_px, params.height_px, params.fps_hz
            )));
        }
        let context = Context::new().map_err(|e| LiveError::Sdk(e.to_string()))?;
        let camera = choose(&context, &params)?;
        let started = start(&context, &params, &camera)?;
        Ok(Self {
            params,
            frame_timeout,
            context,
            pipeline: Some(started.pipeline),
            camera,
            intrinsics: started.intrinsics,
            depth_unit_m: started.depth_unit_m,
        })
    }

    /// Name and serial number of the open camera.
    pub fn camera(&self) -> &CameraSummary {
        &self.camera
    }

    /// The depth stream's intrinsics as the device reports them.
    pub fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    /// Metres per Z16 count as the device reports it.
    pub fn depth_unit_m(&self) -> f32 {
        self.depth_unit_m
    }

    /// Whether the pipeline is running (false after [`LiveError::DeviceLost`] until reopened).
    pub fn is_streaming(&self) -> bool {
        self.pipeline.is_some()
    }

    /// Reopens the same camera (by serial number) after it was lost.
    pub fn reconnect(&mut self) -> Result<(), LiveError> {
        self.pipeline = None;
        let wanted = LiveParams { serial: Some(self.camera.serial.clone()), ..self.params.clone() };
        let camera = choose(&self.context, &wanted)?;
        let started = start(&self.context, &wanted, &camera)?;
        self.intrinsics = started.intrinsics;
        self.depth_unit_m = started.depth_unit_m;
        self.pipeline = Some(started.pipeline);
        Ok(())
    }

    /// Waits for the next depth frame. After the camera was lost, first tries to reopen it.
    pub fn next_frame(&mut self) -> Result<DepthFrame, LiveError> {
        if self.pipeline.is_none() {
            self.reconnect()?;
        }
        let timeout = self.frame_timeout;
        let waited = match self.pipeline.as_mut() {
            Some(p) => p.wait(Some(timeout)),
            None => return Err(LiveError::DeviceLost { serial: self.camera.serial.clone() }),
        };
        match waited {
            Ok(frames) => {
                let Some(depth) = frames.frames_of_type::<RsDepthFrame>().into_iter().next() else {
                    return Err(LiveError::Sdk("a frame set without a depth frame".into()));
                };
                self.convert(&depth)
            }
            Err(e) => {
                let still_there = list(&self.context).iter().any(|c| c.serial == self.camera.serial);
                if !still_there {
                    self.pipeline = None;
                    return Err(LiveError::DeviceLost { serial: self.camera.serial.clone() });
                }
                match e {
                    FrameWaitError::DidTimeoutBeforeFrameArrival => Err(LiveError::Timeout {
                        serial: self.camera.serial.clone(),
                        secs: self.params.frame_timeout_secs,
                    }),
                    other => Err(LiveError::Sdk(other.to_string())),
                }
            }
        }
    }

    /// An SDK depth frame as a [`DepthFrame`], through [`convert`] like the recordings.
    fn convert(&self, frame: &RsDepthFrame) -> Result<DepthFrame, LiveError> {
        let mut counts = Vec::with_capacity(frame.width() * frame.height());
        for pixel in frame.iter() {
            match pixel {
                PixelKind::Z16 { depth } => counts.push(*depth),
                _ => return Err(LiveError::Frame(ConvertError::Encoding("a depth frame that is not Z16".into()))),
            }
        }
        let image = DepthImage::new(frame.width() as u32, frame.height() as u32, counts)?;
        let timestamp = convert::timestamp_from_ms(frame.timestamp())?;
        Ok(convert::depth_frame(self.intrinsics, image, self.depth_unit_m, timestamp, frame.frame_number())?)
    }
}
