//! Decoding the few ROS messages a depth recording needs, in both serialisations:
//!
//! * ROS1 (bag v2.0): little-endian, packed (no alignment); `string` = `u32` length + bytes;
//!   `Header` = `seq: u32, stamp: (secs: u32, nsecs: u32), frame_id: string`.
//! * ROS2 (rosbag2 `cdr`): OMG CDR (XCDR1) after a 4-byte encapsulation header
//!   (`00 01 00 00` = little-endian, `00 00 00 00` = big-endian); every primitive is aligned to
//!   its size, counted from the end of the encapsulation header; `string` = `u32` length
//!   including the terminating NUL + bytes; `Header` = `stamp: (sec: i32, nanosec: u32),
//!   frame_id: string` (no `seq`).
//!
//! Both: `T[]` = `u32` count + elements, `T[N]` = N elements. Message definitions from
//! `sensor_msgs` (Image, CompressedImage, CameraInfo) and `std_msgs` (Float32, String).
//! Malformed input gives an error naming the field and the byte offset; nothing panics.

use super::convert;
use dorsal_core::time::Timestamp;

/// Which serialisation a message uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Dialect {
    /// ROS1 bag messages.
    Ros1,
    /// ROS2 CDR messages (the encapsulation header tells the byte order).
    Cdr,
}

/// Bytes of the CDR encapsulation header.
const CDR_ENCAPSULATION_BYTES: usize = 4;
/// Largest primitive, and so the largest CDR alignment.
const MAX_ALIGN: usize = 8;

/// A cursor over one serialised message.
pub(crate) struct WireReader<'a> {
    buf: &'a [u8],
    pos: usize,
    origin: usize,
    dialect: Dialect,
    big_endian: bool,
}

impl<'a> WireReader<'a> {
    /// A reader over `buf`; for CDR, reads and checks the encapsulation header.
    pub(crate) fn new(buf: &'a [u8], dialect: Dialect) -> Result<Self, String> {
        match dialect {
            Dialect::Ros1 => Ok(Self { buf, pos: 0, origin: 0, dialect, big_endian: false }),
            Dialect::Cdr => {
                let Some(head) = buf.get(..CDR_ENCAPSULATION_BYTES) else {
                    return Err(format!("{} bytes, too short for the CDR encapsulation header", buf.len()));
                };
                let big_endian = match (head[0], head[1]) {
                    (0, 0) => true,
                    (0, 1) => false,
                    (a, b) => return Err(format!("CDR encapsulation {a:02x} {b:02x} is not plain CDR (00 00 or 00 01)")),
                };
                let origin = CDR_ENCAPSULATION_BYTES;
                Ok(Self { buf, pos: origin, origin, dialect, big_endian })
            }
        }
    }

    /// Bytes not read yet.
    pub(crate) fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn align(&mut self, size: usize, field: &str) -> Result<(), String> {
        if self.dialect == Dialect::Cdr && size > 1 {
            let a = size.min(MAX_ALIGN);
            let pad = (a - (self.pos - self.origin) % a) % a;
            if pad > self.remaining() {
                return Err(self.short(field, pad));
            }
            self.pos += pad;
        }
        Ok(())
    }

    fn short(&self, field: &str, wanted: usize) -> String {
        format!("cut short at byte {} reading {field} ({wanted} bytes wanted, {} left)", self.pos, self.remaining())
    }

    /// `n` raw bytes.
    pub(crate) fn bytes(&mut self, n: usize, field: &str) -> Result<&'a [u8], String> {
        if n > self.remaining() {
            return Err(self.short(field, n));
        }
        let out = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N], String> {
        self.align(N, field)?;
        let b = self.bytes(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(b);
        if self.big_endian {
            out.reverse();
        }
        Ok(out)
    }

    /// A `uint8` / `bool`.
    pub(crate) fn u8(&mut self, field: &str) -> Result<u8, String> {
        Ok(self.array::<1>(field)?[0])
    }

    /// A `uint32`.
    pub(crate) fn u32(&mut self, field: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.array::<4>(field)?))
    }

    /// An `int32`.
    pub(crate) fn i32(&mut self, field: &str) -> Result<i32, String> {
        Ok(i32::from_le_bytes(self.array::<4>(field)?))
    }

    /// A `float32`.
    pub(crate) fn f32(&mut self, field: &str) -> Result<f32, String> {
        Ok(f32::from_le_bytes(self.array::<4>(field)?))
    }

    /// A `float64`.
    pub(crate) fn f64(&mut self, field: &str) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.array::<8>(field)?))
    }

    /// A sequence length, checked against the bytes left (`element_bytes` each).
    fn len(&mut self, element_bytes: usize, field: &str) -> Result<usize, String> {
        let n = self.u32(field)? as usize;
        if n.saturating_mul(element_bytes) > self.remaining() {
            return Err(format!(
                "{field} announces {n} elements of {element_bytes} bytes at byte {}, only {} bytes left",
                self.pos,
                self.remaining()
            ));
        }
        Ok(n)
    }

    /// A `string` (UTF-8; a CDR string's terminating NUL is dropped).
    pub(crate) fn string(&mut self, field: &str) -> Result<String, String> {
        let n = self.len(1, field)?;
        let mut raw = self.bytes(n, field)?;
        if self.dialect == Dialect::Cdr {
            match raw.split_last() {
                Some((0, body)) => raw = body,
                None => {}
                Some(_) => return Err(format!("{field}: CDR string without its terminating NUL")),
            }
        }
        String::from_utf8(raw.to_vec()).map_err(|_| format!("{field} is not UTF-8"))
    }

    /// A `uint8[]`, borrowed.
    pub(crate) fn byte_seq(&mut self, field: &str) -> Result<&'a [u8], String> {
        let n = self.len(1, field)?;
        self.bytes(n, field)
    }

    /// A `float64[]`.
    pub(crate) fn f64_seq(&mut self, field: &str) -> Result<Vec<f64>, String> {
        let n = self.len(8, field)?;
        (0..n).map(|_| self.f64(field)).collect()
    }

    /// A `float64[N]`.
    pub(crate) fn f64_array<const N: usize>(&mut self, field: &str) -> Result<[f64; N], String> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    /// A `std_msgs/Header`: its stamp and, for ROS1, `seq`.
    pub(crate) fn header(&mut self) -> Result<RosHeader, String> {
        let seq = match self.dialect {
            Dialect::Ros1 => Some(self.u32("header.seq")?),
            Dialect::Cdr => None,
        };
        let secs = match self.dialect {
            Dialect::Ros1 => self.u32("header.stamp.secs")?,
            Dialect::Cdr => {
                let s = self.i32("header.stamp.sec")?;
                u32::try_from(s).map_err(|_| format!("header.stamp.sec = {s} is negative"))?
            }
        };
        let nsecs = self.u32("header.stamp.nsec")?;
        let stamp = convert::timestamp_from_ros(secs, nsecs).map_err(|e| format!("header.stamp: {e}"))?;
        let frame_id = self.string("header.frame_id")?;
        Ok(RosHeader { seq, stamp, frame_id })
    }
}

/// A `std_msgs/Header`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct RosHeader {
    /// ROS1 sequence number (librealsense writes the frame number there); `None` in ROS2.
    pub(crate) seq: Option<u32>,
    /// Header time.
    pub(crate) stamp: Timestamp,
    /// Frame id.
    #[allow(dead_code)] // reason: decoded for completeness of the header; not used yet.
    pub(crate) frame_id: String,
}

/// A `sensor_msgs/Image` with its pixel bytes borrowed.
#[derive(Clone, Debug)]
pub(crate) struct ImageMsg<'a> {
    pub(crate) header: RosHeader,
    pub(crate) height_px: u32,
    pub(crate) width_px: u32,
    pub(crate) encoding: String,
    pub(crate) big_endian: bool,
    pub(crate) step_bytes: u32,
    pub(crate) data: &'a [u8],
}

/// Decodes a `sensor_msgs/Image`.
pub(crate) fn image(buf: &[u8], dialect: Dialect) -> Result<ImageMsg<'_>, String> {
    let mut r = WireReader::new(buf, dialect)?;
    let header = r.header()?;
    let height_px = r.u32("height")?;
    let width_px = r.u32("width")?;
    let encoding = r.string("encoding")?;
    let big_endian = match r.u8("is_bigendian")? {
        0 => false,
        1 => true,
        v => return Err(format!("is_bigendian = {v}, must be 0 or 1")),
    };
    let step_bytes = r.u32("step")?;
    let data = r.byte_seq("data")?;
    Ok(ImageMsg { header, height_px, width_px, encoding, big_endian, step_bytes, data })
}

/// A `sensor_msgs/CompressedImage` with its payload borrowed.
#[derive(Clone, Debug)]
pub(crate) struct CompressedImageMsg<'a> {
    pub(crate) format: String,
    pub(crate) data: &'a [u8],
}

/// Decodes a `sensor_msgs/CompressedImage`.
pub(crate) fn compressed_image(buf: &[u8], dialect: Dialect) -> Result<CompressedImageMsg<'_>, String> {
    let mut r = WireReader::new(buf, dialect)?;
    // The stamp is the recording time in librealsense's ROS2 files; frame times come from the
    // metadata topic.
    let _header = r.header()?;
    let format = r.string("format")?;
    let data = r.byte_seq("data")?;
    Ok(CompressedImageMsg { format, data })
}

/// The parts of a `sensor_msgs/CameraInfo` a depth stream needs.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct CameraInfoMsg {
    pub(crate) height_px: u32,
    pub(crate) width_px: u32,
    pub(crate) distortion_model: String,
    pub(crate) d: Vec<f64>,
    pub(crate) k: [f64; 9],
}

/// Decodes a `sensor_msgs/CameraInfo` up to `K` (the rest is not needed).
pub(crate) fn camera_info(buf: &[u8], dialect: Dialect) -> Result<CameraInfoMsg, String> {
    let mut r = WireReader::new(buf, dialect)?;
    let _ = r.header()?;
    let height_px = r.u32("height")?;
    let width_px = r.u32("width")?;
    let distortion_model = r.string("distortion_model")?;
    let d = r.f64_seq("D")?;
    let k = r.f64_array::<9>("K")?;
    Ok(CameraInfoMsg { height_px, width_px, distortion_model, d, k })
}

/// Decodes a `std_msgs/Float32`.
pub(crate) fn float32(buf: &[u8], dialect: Dialect) -> Result<f32, String> {
    WireReader::new(buf, dialect)?.f32("data")
}

/// Decodes a `std_msgs/String`.
pub(crate) fn string(buf: &[u8], dialect: Dialect) -> Result<String, String> {
    WireReader::new(buf, dialect)?.string("data")
}

/// Splits librealsense's `key=value;key=value;` text (ROS2 recordings store stream info,
/// metadata and options this way) into pairs; entries without `=` are skipped.
pub(crate) fn key_values(text: &str) -> impl Iterator<Item = (&str, &str)> {
    text.split(';').filter_map(|kv| kv.split_once('=')).map(|(k, v)| (k.trim(), v.trim()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cdr_image() -> Vec<u8> {
        // Encapsulation LE; stamp 1 s + 2 ns; frame_id "Depth"; height 1, width 2; "mono16";
        // is_bigendian 0; step 4; data [10, 0, 20, 0].
        let mut b = vec![0, 1, 0, 0];
        b.extend(1i32.to_le_bytes());
        b.extend(2u32.to_le_bytes());
        b.extend(6u32.to_le_bytes());
        b.extend(b"Depth\0");
        b.extend([0, 0]); // align to 4
        b.extend(1u32.to_le_bytes());
        b.extend(2u32.to_le_bytes());
        b.extend(7u32.to_le_bytes());
        b.extend(b"mono16\0");
        b.push(0);
        b.extend(4u32.to_le_bytes());
        b.extend(4u32.to_le_bytes());
        b.extend([10, 0, 20, 0]);
        b
    }

    #[test]
    fn decodes_cdr_image_with_alignment() {
        let b = cdr_image();
        let m = image(&b, Dialect::Cdr).unwrap();
        assert_eq!(m.header.stamp.as_ns(), 1_000_000_002);
        assert_eq!(m.header.seq, None);
        assert_eq!(m.header.frame_id, "Depth");
        assert_eq!((m.width_px, m.height_px, m.step_bytes), (2, 1, 4));
        assert_eq!(m.encoding, "mono16");
        assert_eq!(m.data, &[10, 0, 20, 0]);
        for cut in 0..b.len() {
            assert!(image(&b[..cut], Dialect::Cdr).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn decodes_ros1_header_and_rejects_bad_values() {
        let mut b = Vec::new();
        b.extend(7u32.to_le_bytes());
        b.extend(3u32.to_le_bytes());
        b.extend(5u32.to_le_bytes());
        b.extend(0u32.to_le_bytes());
        let mut r = WireReader::new(&b, Dialect::Ros1).unwrap();
        let h = r.header().unwrap();
        assert_eq!((h.seq, h.stamp.as_ns()), (Some(7), 3_000_000_005));
        assert!(WireReader::new(&[2, 0, 0, 0], Dialect::Cdr).is_err());
        let mut huge = vec![0, 1, 0, 0];
        huge.extend(u32::MAX.to_le_bytes());
        assert!(string(&huge, Dialect::Cdr).unwrap_err().contains("announces"));
        assert_eq!(key_values("a=1;b = 2;;c").collect::<Vec<_>>(), vec![("a", "1"), ("b", "2")]);
    }
}
