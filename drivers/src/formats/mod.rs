//! Point-cloud and recording file formats.
//!
//! Two point-cloud formats are read and written here, both into a [`CloudFile`]: the positions as
//! a [`dorsal_core::PointCloud`] (f32 metres, NaN = no point) and every other per-point field as an
//! [`ExtraField`].
//!
//! * **PCD** (PCL's Point Cloud Data, v0.7; v0.6 and v0.5 headers are read too): see [`pcd`] for
//!   the header fields and the `ascii`, `binary` and `binary_compressed` layouts. Organized clouds
//!   (`HEIGHT > 1`) stay organized; NaN points are kept in place.
//! * **PLY** (Stanford polygon format): see [`ply`] for the header and the `ascii`,
//!   `binary_little_endian` (read and write) and `binary_big_endian` (read) layouts. Only the
//!   `vertex` element becomes points; faces and other elements are stepped over. PLY clouds are
//!   unorganized and hold finite points only.
//! * **LZF** (the compressor behind `binary_compressed`): see [`lzf`].
//!
//! [`read_cloud`] picks the reader from the file extension.
//!
//! # Extra fields
//!
//! Anything besides `x`, `y`, `z` is kept as an [`ExtraField`]: a name, the stored scalar type
//! ([`ScalarType`]: unsigned, signed or float of 1, 2, 4 or 8 bytes, exactly as in the file), the
//! number of elements per point (PCD `COUNT`; always 1 from PLY), and the values as **raw bit
//! patterns** zero-extended into `u64` (`bits[point * count + element]`). Raw bits make every
//! round trip exact, including PCL's colour packed into a float (`rgb` as `F 4`, often a NaN bit
//! pattern) and 64-bit integers; [`ExtraField::value_f64`] gives the numeric value. PCD fields
//! named `_` (PCL's padding) are skipped.
//!
//! # Robustness
//!
//! No input makes a reader panic. Headers are checked before any allocation: point counts above
//! [`MAX_POINTS`] are refused, every size product is a checked multiplication, binary data must be
//! present in full before it is decoded, and a compressed size claim is bounded by
//! [`lzf::MAX_EXPANSION`] times the stream length. Every error names the file and the problem
//! (see [`FormatError`]).

pub mod error;
pub mod lzf;
pub mod pcd;
pub mod ply;

use std::fmt::Write as _;
use std::path::Path;

use dorsal_core::PointCloud;

pub use error::{EncodeError, FormatError};
pub use lzf::LzfError;
pub use pcd::{PcdEncoding, encode_pcd, parse_pcd, read_pcd, write_pcd};
pub use ply::{PlyEncoding, encode_ply, parse_ply, read_ply, write_ply};

/// Largest number of points (or PLY vertices) a reader accepts, and a writer writes: 2^31. From
/// the issue: above it a header is taken as corrupt (PCL itself indexes points with 32-bit ints).
pub const MAX_POINTS: u64 = 1 << 31;

/// Comment line the writers put into headers.
const WRITER_COMMENT: &str = "written by dorsal-drivers";
/// Fewest bytes one ASCII value takes (a digit and a separator): bounds allocations by the data
/// size before the data is parsed.
const MIN_ASCII_BYTES_PER_VALUE: usize = 2;
/// Typical bytes per ASCII value written (e.g. `-0.1316076 `), to size the output buffer once.
const TYPICAL_ASCII_BYTES_PER_VALUE: usize = 11;
/// Longest excerpt of file content quoted in an error message.
const MAX_EXCERPT: usize = 40;

/// Output buffer size for `points` ASCII lines of `values_per_point` values.
fn ascii_capacity(points: usize, values_per_point: usize) -> usize {
    points.saturating_mul(values_per_point).saturating_mul(TYPICAL_ASCII_BYTES_PER_VALUE)
}

/// Appends one ASCII line for point `index`: x y z, then every extra field's values, each
/// written so that it parses back to the same bits.
fn push_ascii_row(text: &mut String, point: glam::Vec3, extras: &[ExtraField], index: usize) {
    for (axis, v) in point.to_array().into_iter().enumerate() {
        if axis > 0 {
            text.push(' ');
        }
        ScalarType::F32.format_ascii(u64::from(v.to_bits()), text);
    }
    for f in extras {
        for &bits in &f.bits[index * f.count..(index + 1) * f.count] {
            text.push(' ');
            f.scalar.format_ascii(bits, text);
        }
    }
    text.push('\n');
}

/// A point cloud read from a file, with its other per-point fields.
#[derive(Clone, Debug, PartialEq)]
pub struct CloudFile {
    /// The positions (metres; NaN = no point); organized for PCD files with `HEIGHT > 1`.
    pub cloud: PointCloud,
    /// The other per-point fields, in file order (e.g. `rgba`, `normal_x`, `intensity`).
    pub fields: Vec<ExtraField>,
}

impl CloudFile {
    /// The extra field called `name`, if any.
    pub fn field(&self, name: &str) -> Option<&ExtraField> {
        self.fields.iter().find(|f| f.name == name)
    }
}

/// Unsigned, signed or floating point (PCD `TYPE` `U`, `I`, `F`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScalarKind {
    /// Unsigned integer.
    Unsigned,
    /// Two's-complement signed integer.
    Signed,
    /// IEEE 754 binary floating point (only 4 and 8 bytes have a numeric value here).
    Float,
}

/// A stored scalar: kind and size in bytes (1, 2, 4 or 8). Little endian on write.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ScalarType {
    kind: ScalarKind,
    size_bytes: u8,
}

impl ScalarType {
    /// 8-bit unsigned (PCD `U 1`, PLY `uchar`).
    pub const U8: Self = Self { kind: ScalarKind::Unsigned, size_bytes: 1 };
    /// 16-bit unsigned (PCD `U 2`, PLY `ushort`).
    pub const U16: Self = Self { kind: ScalarKind::Unsigned, size_bytes: 2 };
    /// 32-bit unsigned (PCD `U 4`, PLY `uint`).
    pub const U32: Self = Self { kind: ScalarKind::Unsigned, size_bytes: 4 };
    /// 64-bit unsigned (PCD `U 8`; PLY has none).
    pub const U64: Self = Self { kind: ScalarKind::Unsigned, size_bytes: 8 };
    /// 8-bit signed (PCD `I 1`, PLY `char`).
    pub const I8: Self = Self { kind: ScalarKind::Signed, size_bytes: 1 };
    /// 16-bit signed (PCD `I 2`, PLY `short`).
    pub const I16: Self = Self { kind: ScalarKind::Signed, size_bytes: 2 };
    /// 32-bit signed (PCD `I 4`, PLY `int`).
    pub const I32: Self = Self { kind: ScalarKind::Signed, size_bytes: 4 };
    /// 64-bit signed (PCD `I 8`; PLY has none).
    pub const I64: Self = Self { kind: ScalarKind::Signed, size_bytes: 8 };
    /// 32-bit float (PCD `F 4`, PLY `float`).
    pub const F32: Self = Self { kind: ScalarKind::Float, size_bytes: 4 };
    /// 64-bit float (PCD `F 8`, PLY `double`).
    pub const F64: Self = Self { kind: ScalarKind::Float, size_bytes: 8 };

    /// A scalar type; `None` unless `size_bytes` is 1, 2, 4 or 8. (`Float` of 1 or 2 bytes is
    /// accepted and kept as raw bits; it has no numeric value here.)
    pub fn new(kind: ScalarKind, size_bytes: usize) -> Option<Self> {
        matches!(size_bytes, 1 | 2 | 4 | 8).then_some(Self { kind, size_bytes: size_bytes as u8 })
    }

    /// Unsigned, signed or float.
    pub fn kind(self) -> ScalarKind {
        self.kind
    }

    /// Bytes per value: 1, 2, 4 or 8.
    pub fn size_bytes(self) -> usize {
        usize::from(self.size_bytes)
    }

    /// The PCD `TYPE` letter.
    pub fn pcd_letter(self) -> char {
        match self.kind {
            ScalarKind::Unsigned => 'U',
            ScalarKind::Signed => 'I',
            ScalarKind::Float => 'F',
        }
    }

    /// Mask of the bits a value of this size may use.
    fn mask(self) -> u64 {
        if self.size_bytes >= 8 { u64::MAX } else { (1u64 << (8 * u32::from(self.size_bytes))) - 1 }
    }

    /// True when `bits` fits in this size (no bits above `8 * size_bytes`).
    pub fn holds(self, bits: u64) -> bool {
        bits & !self.mask() == 0
    }

    /// The numeric value of a bit pattern of this type (signed values sign-extended); `None` for
    /// 1- and 2-byte floats.
    pub fn to_f64(self, bits: u64) -> Option<f64> {
        let bits = bits & self.mask();
        match (self.kind, self.size_bytes) {
            (ScalarKind::Unsigned, _) => Some(bits as f64),
            (ScalarKind::Signed, size) => Some(sign_extend(bits, size) as f64),
            (ScalarKind::Float, 4) => Some(f64::from(f32::from_bits(bits as u32))),
            (ScalarKind::Float, 8) => Some(f64::from_bits(bits)),
            (ScalarKind::Float, _) => None,
        }
    }

    /// Reads one value from exactly `size_bytes` bytes (0 when the slice has another length).
    fn decode(self, bytes: &[u8], big_endian: bool) -> u64 {
        let value = match self.size_bytes {
            1 => bytes.first().map(|&b| u64::from(b)),
            2 => <[u8; 2]>::try_from(bytes)
                .ok()
                .map(|a| u64::from(if big_endian { u16::from_be_bytes(a) } else { u16::from_le_bytes(a) })),
            4 => <[u8; 4]>::try_from(bytes)
                .ok()
                .map(|a| u64::from(if big_endian { u32::from_be_bytes(a) } else { u32::from_le_bytes(a) })),
            _ => <[u8; 8]>::try_from(bytes)
                .ok()
                .map(|a| if big_endian { u64::from_be_bytes(a) } else { u64::from_le_bytes(a) }),
        };
        value.unwrap_or(0)
    }

    /// Appends one value, little endian.
    fn encode_le(self, bits: u64, out: &mut Vec<u8>) {
        out.extend_from_slice(&bits.to_le_bytes()[..self.size_bytes()]);
    }

    /// Parses an ASCII token into a bit pattern; `None` when it is not a number of this type or
    /// out of range. Floats accept `nan`, `inf` and exponents; 1- and 2-byte floats accept only
    /// integer bit patterns (how the writer prints them).
    fn parse_ascii(self, token: &str) -> Option<u64> {
        match (self.kind, self.size_bytes) {
            (ScalarKind::Unsigned, _) => token.parse::<u64>().ok().filter(|&v| self.holds(v)),
            (ScalarKind::Signed, size) => {
                let v = token.parse::<i64>().ok()?;
                let bits_n = 8 * u32::from(size);
                let (lo, hi) = if bits_n >= 64 {
                    (i64::MIN, i64::MAX)
                } else {
                    (-(1i64 << (bits_n - 1)), (1i64 << (bits_n - 1)) - 1)
                };
                (lo..=hi).contains(&v).then_some(v as u64 & self.mask())
            }
            (ScalarKind::Float, 4) => token.parse::<f32>().ok().map(|v| u64::from(v.to_bits())),
            (ScalarKind::Float, 8) => token.parse::<f64>().ok().map(f64::to_bits),
            (ScalarKind::Float, _) => token.parse::<u64>().ok().filter(|&v| self.holds(v)),
        }
    }

    /// Appends the ASCII form of a bit pattern (floats: shortest text that parses back to the same
    /// value; NaN as `nan`).
    fn format_ascii(self, bits: u64, out: &mut String) {
        let bits = bits & self.mask();
        match (self.kind, self.size_bytes) {
            (ScalarKind::Unsigned, _) => {
                let _ = write!(out, "{bits}");
            }
            (ScalarKind::Signed, size) => {
                let _ = write!(out, "{}", sign_extend(bits, size));
            }
            (ScalarKind::Float, 4) => push_f32(out, f32::from_bits(bits as u32)),
            (ScalarKind::Float, 8) => push_f64(out, f64::from_bits(bits)),
            (ScalarKind::Float, _) => {
                let _ = write!(out, "{bits}");
            }
        }
    }
}

impl std::fmt::Display for ScalarType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}{} ({}-bit ", self.pcd_letter(), self.size_bytes, 8 * u32::from(self.size_bytes))?;
        f.write_str(match self.kind {
            ScalarKind::Unsigned => "unsigned)",
            ScalarKind::Signed => "signed)",
            ScalarKind::Float => "float)",
        })
    }
}

/// Sign-extends the low `size_bytes * 8` bits of `bits`.
fn sign_extend(bits: u64, size_bytes: u8) -> i64 {
    let shift = 64 - 8 * u32::from(size_bytes.clamp(1, 8));
    ((bits << shift) as i64) >> shift
}

/// Magnitudes printed in positional notation; outside this range the exponent form is shorter.
/// Both are Rust's shortest round-trip representations.
const POSITIONAL_RANGE: std::ops::Range<f64> = 1e-5..1e16;

/// Appends an f32 as the shortest decimal that parses back to the same f32 (`nan`, `inf`, `-inf`
/// for the non-finite ones, as PCL writes them).
fn push_f32(out: &mut String, v: f32) {
    if v.is_nan() {
        out.push_str("nan");
    } else if v.is_infinite() {
        out.push_str(if v > 0.0 { "inf" } else { "-inf" });
    } else if v == 0.0 || POSITIONAL_RANGE.contains(&f64::from(v.abs())) {
        let _ = write!(out, "{v}");
    } else {
        let _ = write!(out, "{v:e}");
    }
}

/// Appends an f64 as the shortest decimal that parses back to the same f64.
fn push_f64(out: &mut String, v: f64) {
    if v.is_nan() {
        out.push_str("nan");
    } else if v.is_infinite() {
        out.push_str(if v > 0.0 { "inf" } else { "-inf" });
    } else if v == 0.0 || POSITIONAL_RANGE.contains(&v.abs()) {
        let _ = write!(out, "{v}");
    } else {
        let _ = write!(out, "{v:e}");
    }
}

/// One per-point field besides `x`, `y`, `z`, stored as raw bit patterns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ExtraField {
    /// Field name as in the file (e.g. `rgba`, `normal_x`, `intensity`, `red`).
    pub name: String,
    /// Stored type and size.
    pub scalar: ScalarType,
    /// Elements per point (PCD `COUNT`, at least 1; PLY fields have 1).
    pub count: usize,
    /// Raw bit patterns, zero-extended to 64 bits, point-major: `bits[point * count + element]`.
    /// For `F 4` this is `f32::to_bits`, for signed types the two's-complement pattern of the
    /// stored size (e.g. `-1` as `I 2` is `0xffff`).
    pub bits: Vec<u64>,
}

impl ExtraField {
    /// A single-element `F 4` field from f32 values.
    pub fn from_f32(name: &str, values: &[f32]) -> Self {
        let bits = values.iter().map(|v| u64::from(v.to_bits())).collect();
        Self { name: name.to_owned(), scalar: ScalarType::F32, count: 1, bits }
    }

    /// A single-element `F 8` field from f64 values.
    pub fn from_f64(name: &str, values: &[f64]) -> Self {
        let bits = values.iter().map(|v| v.to_bits()).collect();
        Self { name: name.to_owned(), scalar: ScalarType::F64, count: 1, bits }
    }

    /// A single-element `U 4` field from u32 values (e.g. PCL's packed `rgba`).
    pub fn from_u32(name: &str, values: &[u32]) -> Self {
        let bits = values.iter().map(|&v| u64::from(v)).collect();
        Self { name: name.to_owned(), scalar: ScalarType::U32, count: 1, bits }
    }

    /// Number of points the values cover (`bits.len() / count`; 0 when `count` is 0).
    pub fn point_count(&self) -> usize {
        self.bits.len().checked_div(self.count).unwrap_or(0)
    }

    /// The numeric value of element `element` of point `point`; `None` out of range or for 1- and
    /// 2-byte floats.
    pub fn value_f64(&self, point: usize, element: usize) -> Option<f64> {
        if element >= self.count {
            return None;
        }
        let index = point.checked_mul(self.count)?.checked_add(element)?;
        self.scalar.to_f64(*self.bits.get(index)?)
    }

    /// Checks the field against a cloud of `points` points for writing: a printable name other
    /// than `x`, `y`, `z`, `COUNT >= 1`, `points * count` values, each fitting its size.
    fn validate(&self, points: usize) -> Result<(), EncodeError> {
        let name = &self.name;
        if name.is_empty() || !name.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(EncodeError::BadName {
                name: name.clone(),
                problem: "names must be non-empty printable ASCII without spaces".to_owned(),
            });
        }
        if matches!(name.as_str(), "x" | "y" | "z") {
            return Err(EncodeError::BadName {
                name: name.clone(),
                problem: "x, y and z come from the cloud itself".to_owned(),
            });
        }
        if self.count == 0 {
            return Err(EncodeError::ZeroCount { name: name.clone() });
        }
        let expected = points.checked_mul(self.count).ok_or_else(|| EncodeError::TooLarge {
            problem: format!("extra field {name:?}: {points} points x COUNT {} overflows", self.count),
        })?;
        if self.bits.len() != expected {
            return Err(EncodeError::ExtraLength {
                name: name.clone(),
                got: self.bits.len(),
                points,
                count: self.count,
                expected,
            });
        }
        if let Some((index, &bits)) = self.bits.iter().enumerate().find(|&(_, &b)| !self.scalar.holds(b)) {
            return Err(EncodeError::ValueTooWide {
                name: name.clone(),
                index,
                bits,
                size_bytes: self.scalar.size_bytes(),
            });
        }
        Ok(())
    }
}

/// Checks all extra fields for writing: each valid, names unique.
fn validate_extras(extras: &[ExtraField], points: usize) -> Result<(), EncodeError> {
    for (i, field) in extras.iter().enumerate() {
        field.validate(points)?;
        if extras[..i].iter().any(|f| f.name == field.name) {
            return Err(EncodeError::BadName { name: field.name.clone(), problem: "appears twice".to_owned() });
        }
    }
    Ok(())
}

/// Reads a `.pcd` or `.ply` file, chosen by the extension (case-insensitive).
pub fn read_cloud(path: &Path) -> Result<CloudFile, FormatError> {
    let extension = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match extension.as_str() {
        "pcd" => read_pcd(path),
        "ply" => read_ply(path),
        _ => Err(FormatError::UnknownExtension { file: path.display().to_string(), extension }),
    }
}

/// Reads a whole file, naming it in the error.
fn read_file(path: &Path) -> Result<Vec<u8>, FormatError> {
    std::fs::read(path).map_err(|source| FormatError::Io {
        file: path.display().to_string(),
        action: "cannot read",
        source,
    })
}

/// Writes a whole file, naming it in the error.
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), FormatError> {
    std::fs::write(path, bytes).map_err(|source| FormatError::Io {
        file: path.display().to_string(),
        action: "cannot write",
        source,
    })
}

/// Splits off the next line (without `\n` and a trailing `\r`) starting at `start`; returns the
/// line and the offset after its newline (or the end of `bytes`).
fn next_line(bytes: &[u8], start: usize) -> Option<(&[u8], usize)> {
    let rest = bytes.get(start..).filter(|r| !r.is_empty())?;
    let (line, next) = match rest.iter().position(|&b| b == b'\n') {
        Some(nl) => (&rest[..nl], start + nl + 1),
        None => (rest, bytes.len()),
    };
    Some((line.strip_suffix(b"\r").unwrap_or(line), next))
}

/// A short quoted excerpt of possibly binary text, for error messages.
fn excerpt(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(MAX_EXCERPT)]).into_owned();
    if bytes.len() > MAX_EXCERPT { format!("{text:?}...") } else { format!("{text:?}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_ascii_round_trips() {
        let cases: [(ScalarType, &str, u64); 8] = [
            (ScalarType::U8, "255", 255),
            (ScalarType::I8, "-1", 0xff),
            (ScalarType::I16, "-32768", 0x8000),
            (ScalarType::I64, "-2", u64::MAX - 1),
            (ScalarType::U64, "18446744073709551615", u64::MAX),
            (ScalarType::F32, "0.1", u64::from(0.1f32.to_bits())),
            (ScalarType::F64, "-2.5", (-2.5f64).to_bits()),
            (ScalarType::new(ScalarKind::Float, 2).unwrap(), "15360", 15360),
        ];
        for (scalar, text, bits) in cases {
            assert_eq!(scalar.parse_ascii(text), Some(bits), "{scalar} {text}");
            let mut s = String::new();
            scalar.format_ascii(bits, &mut s);
            assert_eq!(s, text);
        }
        assert_eq!(ScalarType::U8.parse_ascii("256"), None);
        assert_eq!(ScalarType::I8.parse_ascii("-129"), None);
        assert_eq!(ScalarType::U16.parse_ascii("-1"), None);
        assert_eq!(ScalarType::F32.parse_ascii("1.0.0"), None);
        assert_eq!(ScalarType::I16.to_f64(0xffff), Some(-1.0));
        assert_eq!(ScalarType::new(ScalarKind::Float, 3), None);
    }

    #[test]
    fn float_text_round_trips_extremes() {
        for v in [f32::MIN_POSITIVE, 1e-30, f32::MAX, -0.0, 1e-5, 123_456.79, 1.0 / 3.0, f32::from_bits(1)] {
            let mut s = String::new();
            push_f32(&mut s, v);
            assert_eq!(s.parse::<f32>().unwrap().to_bits(), v.to_bits(), "{s}");
            assert!(s.len() < 16, "{s}");
        }
    }

    #[test]
    fn lines_strip_crlf() {
        let b = b"a\r\nbc\nd";
        assert_eq!(next_line(b, 0), Some((&b"a"[..], 3)));
        assert_eq!(next_line(b, 3), Some((&b"bc"[..], 6)));
        assert_eq!(next_line(b, 6), Some((&b"d"[..], 7)));
        assert_eq!(next_line(b, 7), None);
    }
}
