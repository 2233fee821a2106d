//! `compressedDepth` payloads of `sensor_msgs/msg/CompressedImage`, as librealsense 2.57+
//! writes them into ROS2 recordings (layout of ROS `compressed_depth_image_transport`).
//!
//! Found by recording synthetic frames with pyrealsense2 2.59.1 and reading the file
//! (`tools/realsense_fixtures.py`): the message `format` is `"16UC1; compressedDepth png"`, and
//! `data` is a 12-byte little-endian `ConfigHeader` followed by a PNG:
//!
//! | bytes | field                                  | librealsense 2.59 writes |
//! |-------|----------------------------------------|--------------------------|
//! | 0..4  | `int32 format` (0 = `INV_DEPTH`/PNG, 1 = RVL) | 0                 |
//! | 4..12 | `float32 depthParam[2]` (inverse-depth quantisation, 32FC1 only) | 0, 0 |
//! | 12..  | PNG, 16-bit greyscale, big-endian samples = the Z16 counts | |
//!
//! Only 16-bit depth in PNG is decoded; RVL and quantised 32FC1 payloads give a clear error.

use super::convert::{self, ConvertError, DepthImage};

/// Bytes of the `ConfigHeader` in front of the compressed image.
const CONFIG_HEADER_BYTES: usize = 12;
/// `ConfigHeader::format` value for PNG-compressed depth.
const FORMAT_PNG: i32 = 0;
/// `ConfigHeader::format` value for RVL-compressed depth.
const FORMAT_RVL: i32 = 1;
/// The PNG signature.
const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1A, b'\n'];

fn err(detail: impl Into<String>) -> ConvertError {
    ConvertError::Compression(detail.into())
}

/// Decodes one `compressedDepth` payload given the message's `format` string.
pub fn decode(format: &str, data: &[u8]) -> Result<DepthImage, ConvertError> {
    let (encoding, codec) = match format.split_once(';') {
        Some((enc, rest)) => {
            let rest = rest.trim();
            let codec = rest
                .strip_prefix("compressedDepth")
                .ok_or_else(|| err(format!("format {format:?} is not a compressedDepth format")))?;
            (enc.trim(), codec.trim())
        }
        None => return Err(err(format!("format {format:?} is not \"<encoding>; compressedDepth <codec>\""))),
    };
    if !convert::is_z16_encoding(encoding) {
        return Err(ConvertError::Encoding(encoding.to_string()));
    }
    let Some(head) = data.get(..CONFIG_HEADER_BYTES) else {
        return Err(err(format!("{} bytes, shorter than the 12-byte ConfigHeader", data.len())));
    };
    let mode = i32::from_le_bytes([head[0], head[1], head[2], head[3]]);
    let body = &data[CONFIG_HEADER_BYTES..];
    match (codec, mode) {
        ("png" | "", FORMAT_PNG) => decode_png(body),
        ("rvl", _) | (_, FORMAT_RVL) => Err(err("RVL compressedDepth is not supported (only PNG)")),
        _ => Err(err(format!("codec {codec:?} with ConfigHeader format {mode} is not PNG depth"))),
    }
}

/// Decodes a 16-bit greyscale PNG into Z16 counts.
fn decode_png(png_bytes: &[u8]) -> Result<DepthImage, ConvertError> {
    if !png_bytes.starts_with(&PNG_SIGNATURE) {
        return Err(err("payload after the ConfigHeader is not a PNG (no PNG signature)"));
    }
    let mut decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(|e| err(format!("PNG: {e}")))?;
    let (width_px, height_px, color, depth) = {
        let info = reader.info();
        (info.width, info.height, info.color_type, info.bit_depth)
    };
    if color != png::ColorType::Grayscale || depth != png::BitDepth::Sixteen {
        return Err(err(format!("PNG is {color:?} {depth:?}, 16-bit greyscale expected")));
    }
    let size = reader.output_buffer_size().ok_or_else(|| err("PNG image size overflows"))?;
    let mut buf = vec![0u8; size];
    let out = reader.next_frame(&mut buf).map_err(|e| err(format!("PNG: {e}")))?;
    convert::z16_from_bytes(width_px, height_px, out.line_size, true, &buf[..out.buffer_size()])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_of(width: u32, height: u32, counts: &[u16]) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, width, height);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Sixteen);
            let mut w = enc.write_header().unwrap();
            let be: Vec<u8> = counts.iter().flat_map(|c| c.to_be_bytes()).collect();
            w.write_image_data(&be).unwrap();
        }
        out
    }

    #[test]
    fn decodes_header_plus_png() {
        let counts = [0u16, 400, 65535, 1, 2, 3];
        let mut payload = vec![0u8; CONFIG_HEADER_BYTES];
        payload.extend(png_of(3, 2, &counts));
        let img = decode("16UC1; compressedDepth png", &payload).unwrap();
        assert_eq!((img.width_px, img.height_px), (3, 2));
        assert_eq!(img.counts, counts);
        assert!(matches!(decode("32FC1; compressedDepth png", &payload), Err(ConvertError::Encoding(_))));
        assert!(decode("16UC1; compressedDepth rvl", &payload).unwrap_err().to_string().contains("RVL"));
        assert!(decode("16UC1; png", &payload).is_err());
        assert!(decode("16UC1; compressedDepth png", &payload[..10]).is_err());
        // Cut in the signature, in IHDR, in the IDAT header and in the compressed pixels
        // (ConfigHeader 12 + signature 8 + IHDR 25 bytes, then IDAT).
        let iend = 12;
        for cut in [13, 30, 50, payload.len() - iend - 6] {
            assert!(decode("16UC1; compressedDepth png", &payload[..cut]).is_err(), "cut at {cut}");
        }
        assert!(decode("16UC1; compressedDepth png", &payload[..payload.len() - iend]).is_err());
    }
}
