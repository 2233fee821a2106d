//! From what librealsense delivers (a live SDK frame or a recorded message) to a
//! [`DepthFrame`]. The file readers ([`super::bag`], [`super::db3`]) and the live camera
//! (`super::live`, feature `realsense`) all build their frames here, so the path the fixture
//! tests exercise is the one the camera uses.
//!
//! Conventions (librealsense): Z16 depth is one `u16` count per pixel, `0` = no depth, metres =
//! count x depth unit; frame timestamps are milliseconds (`rs2_get_frame_timestamp`); ROS
//! messages carry `time` as seconds + nanoseconds; `K` of `sensor_msgs/CameraInfo` is the
//! row-major 3x3 camera matrix, `K[0] = fx`, `K[2] = ppx`, `K[4] = fy`, `K[5] = ppy`.

use dorsal_core::camera::Intrinsics;
use dorsal_core::depth::{DepthFrame, DepthFrameError};
use dorsal_core::time::Timestamp;

/// Nanoseconds per second.
const NS_PER_SEC: u64 = 1_000_000_000;
/// Nanoseconds per millisecond.
const NS_PER_MS: f64 = 1.0e6;
/// Bytes of one Z16 sample.
const Z16_BYTES: usize = 2;

/// Why a depth image could not become a [`DepthFrame`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConvertError {
    /// The image encoding is not 16-bit depth.
    #[error("encoding {0:?} is not 16-bit depth (mono16, 16UC1 or Z16)")]
    Encoding(String),
    /// A compressed payload that cannot be decoded.
    #[error("compressedDepth payload: {0}")]
    Compression(String),
    /// The row stride cannot hold a row of 16-bit pixels.
    #[error("row step {step_bytes} bytes is shorter than {width_px} px x 2 bytes")]
    Step {
        /// Bytes per row declared.
        step_bytes: usize,
        /// Pixels per row.
        width_px: u32,
    },
    /// The pixel buffer is shorter than `height x step` (a cut message), or its size overflows.
    #[error("pixel data is {found} bytes, {height_px} rows x {step_bytes} bytes = {expected} expected")]
    DataSize {
        /// Bytes needed.
        expected: usize,
        /// Bytes present.
        found: usize,
        /// Rows.
        height_px: u32,
        /// Bytes per row.
        step_bytes: usize,
    },
    /// A pixel buffer whose length is not width x height.
    #[error("{found} pixels for a {width_px}x{height_px} px image")]
    PixelCount {
        /// Image width.
        width_px: u32,
        /// Image height.
        height_px: u32,
        /// Pixels present.
        found: usize,
    },
    /// The image size does not match the stream's intrinsics.
    #[error("image is {width_px}x{height_px} px, the stream's intrinsics say {expected_width_px}x{expected_height_px}")]
    ImageSize {
        /// Image width.
        width_px: u32,
        /// Image height.
        height_px: u32,
        /// Width from the intrinsics.
        expected_width_px: u32,
        /// Height from the intrinsics.
        expected_height_px: u32,
    },
    /// A timestamp that is negative, not finite or has nanoseconds >= 1 s.
    #[error("timestamp {0} is not a valid time")]
    Timestamp(String),
    /// Intrinsics that are not usable.
    #[error("{0}")]
    Intrinsics(String),
    /// The frame itself is inconsistent (see [`DepthFrame::new`]).
    #[error("{0}")]
    Frame(#[from] DepthFrameError),
}

/// One depth image as decoded, before it becomes a [`DepthFrame`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width_px: u32,
    /// Height in pixels.
    pub height_px: u32,
    /// Z16 counts, row-major, `width_px * height_px` of them, `0` = no depth.
    pub counts: Vec<u16>,
}

impl DepthImage {
    /// An image from row-major counts; the count must be `width_px * height_px`.
    pub fn new(width_px: u32, height_px: u32, counts: Vec<u16>) -> Result<Self, ConvertError> {
        let expected = (width_px as usize).checked_mul(height_px as usize);
        if expected != Some(counts.len()) {
            return Err(ConvertError::PixelCount { width_px, height_px, found: counts.len() });
        }
        Ok(Self { width_px, height_px, counts })
    }
}

/// Whether a ROS image encoding holds 16-bit depth counts: `mono16` (ROS1 RealSense bags),
/// `16UC1` (ROS depth convention), `z16`/`Z16` (librealsense format name).
pub fn is_z16_encoding(encoding: &str) -> bool {
    matches!(encoding, "mono16" | "16UC1" | "z16" | "Z16")
}

/// Reads `height_px` rows of `width_px` 16-bit samples from `data`, each row starting
/// `step_bytes` after the previous one. Bytes after `height_px * step_bytes` are ignored
/// (newer SDKs append a 4-byte float to `sensor_msgs/Image` data); row padding past
/// `2 * width_px` bytes is skipped. `big_endian` selects the byte order of a sample
/// (little-endian in librealsense buffers, big-endian in PNG).
pub fn z16_from_bytes(
    width_px: u32,
    height_px: u32,
    step_bytes: usize,
    big_endian: bool,
    data: &[u8],
) -> Result<DepthImage, ConvertError> {
    let row_bytes = (width_px as usize).saturating_mul(Z16_BYTES);
    if step_bytes < row_bytes {
        return Err(ConvertError::Step { step_bytes, width_px });
    }
    let needed = step_bytes.checked_mul(height_px as usize);
    let Some(expected) = needed.filter(|&n| n <= data.len()) else {
        return Err(ConvertError::DataSize {
            expected: needed.unwrap_or(usize::MAX),
            found: data.len(),
            height_px,
            step_bytes,
        });
    };
    let mut counts = Vec::with_capacity(width_px as usize * height_px as usize);
    if row_bytes > 0 {
        for row in data[..expected].chunks_exact(step_bytes) {
            counts.extend(row[..row_bytes].chunks_exact(Z16_BYTES).map(|b| {
                let pair = [b[0], b[1]];
                if big_endian { u16::from_be_bytes(pair) } else { u16::from_le_bytes(pair) }
            }));
        }
    }
    DepthImage::new(width_px, height_px, counts)
}

/// A time from a ROS `time` (seconds, nanoseconds).
pub fn timestamp_from_ros(secs: u32, nsecs: u32) -> Result<Timestamp, ConvertError> {
    if u64::from(nsecs) >= NS_PER_SEC {
        return Err(ConvertError::Timestamp(format!("{secs} s + {nsecs} ns")));
    }
    Ok(Timestamp::from_ns(u64::from(secs) * NS_PER_SEC + u64::from(nsecs)))
}

/// A time from a librealsense frame timestamp in milliseconds, rounded to the nanosecond.
pub fn timestamp_from_ms(ms: f64) -> Result<Timestamp, ConvertError> {
    let ns = ms * NS_PER_MS;
    if !(ns.is_finite() && ns >= 0.0 && ns < u64::MAX as f64) {
        return Err(ConvertError::Timestamp(format!("{ms} ms")));
    }
    Ok(Timestamp::from_ns(ns.round() as u64))
}

/// Intrinsics from focal lengths and principal point in pixels, validated.
pub fn intrinsics(
    width_px: u32,
    height_px: u32,
    fx_px: f64,
    fy_px: f64,
    ppx_px: f64,
    ppy_px: f64,
) -> Result<Intrinsics, ConvertError> {
    let k = Intrinsics {
        width_px,
        height_px,
        fx_px: fx_px as f32,
        fy_px: fy_px as f32,
        ppx_px: ppx_px as f32,
        ppy_px: ppy_px as f32,
    };
    k.validate().map_err(ConvertError::Intrinsics)?;
    Ok(k)
}

/// Intrinsics from a ROS `CameraInfo` camera matrix `K` (row-major 3x3):
/// `K[0] = fx`, `K[2] = ppx`, `K[4] = fy`, `K[5] = ppy`.
pub fn intrinsics_from_k(width_px: u32, height_px: u32, k: &[f64; 9]) -> Result<Intrinsics, ConvertError> {
    intrinsics(width_px, height_px, k[0], k[4], k[2], k[5])
}

/// The [`DepthFrame`] of a decoded image: checks that its size matches `intrinsics` and that
/// the depth unit is usable. `frame_number` is the SDK's frame counter.
pub fn depth_frame(
    intrinsics: Intrinsics,
    image: DepthImage,
    depth_unit_m: f32,
    timestamp: Timestamp,
    frame_number: u64,
) -> Result<DepthFrame, ConvertError> {
    if image.width_px != intrinsics.width_px || image.height_px != intrinsics.height_px {
        return Err(ConvertError::ImageSize {
            width_px: image.width_px,
            height_px: image.height_px,
            expected_width_px: intrinsics.width_px,
            expected_height_px: intrinsics.height_px,
        });
    }
    Ok(DepthFrame::new(intrinsics, image.counts, depth_unit_m, timestamp, frame_number)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_rows_with_padding_and_trailing_bytes() {
        // 2x2 px, step 6 bytes (2 bytes of padding), 4 trailing bytes (the SDK's float).
        let data = [1, 0, 2, 0, 9, 9, 3, 0, 4, 1, 9, 9, 0xAA, 0xBB, 0xCC, 0xDD];
        let img = z16_from_bytes(2, 2, 6, false, &data).unwrap();
        assert_eq!(img.counts, vec![1, 2, 3, 0x0104]);
        let be = z16_from_bytes(2, 1, 4, true, &[1, 0, 0, 2]).unwrap();
        assert_eq!(be.counts, vec![0x0100, 2]);
        assert!(matches!(z16_from_bytes(2, 2, 3, false, &data), Err(ConvertError::Step { .. })));
        assert!(matches!(
            z16_from_bytes(2, 3, 6, false, &data),
            Err(ConvertError::DataSize { expected: 18, found: 16, .. })
        ));
        assert!(matches!(
            z16_from_bytes(u32::MAX, u32::MAX, usize::MAX, false, &data),
            Err(ConvertError::DataSize { .. })
        ));
    }

    #[test]
    fn timestamps_and_intrinsics() {
        assert_eq!(timestamp_from_ros(1, 234_500_000).unwrap().as_ns(), 1_234_500_000);
        assert!(timestamp_from_ros(1, 1_000_000_000).is_err());
        assert_eq!(timestamp_from_ms(1_245.611_111).unwrap().as_ns(), 1_245_611_111);
        assert!(timestamp_from_ms(f64::NAN).is_err());
        assert!(timestamp_from_ms(-1.0).is_err());
        let k = [211.403, 0.0, 212.56, 0.0, 211.403, 117.725, 0.0, 0.0, 1.0];
        let i = intrinsics_from_k(424, 240, &k).unwrap();
        assert_eq!(i, Intrinsics::D435_424X240);
        assert!(intrinsics_from_k(424, 240, &[0.0; 9]).is_err());
    }

    #[test]
    fn frame_checks_size_against_intrinsics() {
        let k = Intrinsics { width_px: 2, height_px: 1, fx_px: 1.0, fy_px: 1.0, ppx_px: 1.0, ppy_px: 0.5 };
        let img = DepthImage { width_px: 2, height_px: 1, counts: vec![0, 500] };
        let f = depth_frame(k, img.clone(), 0.001, Timestamp::from_ns(5), 7).unwrap();
        assert_eq!(f.depth_m(1, 0), Some(0.5));
        assert_eq!(f.frame_index, 7);
        let wrong = Intrinsics { width_px: 1, height_px: 2, ..k };
        assert!(matches!(depth_frame(wrong, img.clone(), 0.001, Timestamp::ZERO, 0), Err(ConvertError::ImageSize { .. })));
        assert!(matches!(depth_frame(k, img, f32::NAN, Timestamp::ZERO, 0), Err(ConvertError::Frame(_))));
    }
}
