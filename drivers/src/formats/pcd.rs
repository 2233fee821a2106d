//! PCD, the Point Cloud Data format of the Point Cloud Library (PCL), version 0.7.
//!
//! # Header
//!
//! A PCD file starts with a text header, one `KEYWORD values...` line each; lines starting with
//! `#` are comments. The header ends with the `DATA` line; the data starts right after its
//! newline. The keywords, in the order PCL writes them:
//!
//! | line | meaning |
//! |---|---|
//! | `VERSION 0.7` | format version (`.7`, `0.6`, `.6`, `0.5`, `.5` are accepted too) |
//! | `FIELDS x y z rgba` | the field names of one point, in storage order (old files say `COLUMNS`) |
//! | `SIZE 4 4 4 4` | bytes of one element of each field: 1, 2, 4 or 8 |
//! | `TYPE F F F U` | element type of each field: `U` unsigned, `I` signed, `F` float |
//! | `COUNT 1 1 1 1` | elements per field (e.g. 33 for an FPFH histogram); optional, default all 1 |
//! | `WIDTH 640` | columns of an organized cloud, or the point count of an unorganized one |
//! | `HEIGHT 480` | rows; 1 means unorganized |
//! | `VIEWPOINT tx ty tz qw qx qy qz` | sensor pose in the cloud frame (optional; read, checked, dropped) |
//! | `POINTS 307200` | number of points, must equal `WIDTH * HEIGHT` (optional when both are given) |
//! | `DATA binary_compressed` | `ascii`, `binary` or `binary_compressed` |
//!
//! Headers without `WIDTH` and `HEIGHT` (older files) are read as `POINTS x 1`. A cloud with
//! `HEIGHT > 1` is organized: point `(row, col)` is point `row * WIDTH + col`, row-major, and a
//! NaN coordinate marks a pixel without a measurement. (A `WIDTH x 1` grid is therefore read back
//! as unorganized, following PCL's rule that only `HEIGHT > 1` is organized.) PCD has no
//! `is_dense` line: PCL derives it from the data, and so do [`dorsal_core::PointCloud`]'s users.
//!
//! `x`, `y` and `z` must be `F 4` or `F 8` with `COUNT 1`; `F 8` is rounded to f32. Every other
//! field becomes an [`ExtraField`] (raw bits, see [`super`]); fields named `_` (PCL's padding) and
//! fields with `COUNT 0` are stepped over.
//!
//! # Data
//!
//! * **ascii**: one point per line, all elements of all fields separated by spaces, in field
//!   order; floats as decimal text, `nan` for NaN. Empty lines are skipped, lines after the last
//!   point are ignored.
//! * **binary**: `POINTS` records back to back, each the concatenation of its fields' elements,
//!   little endian, no padding between records (the record size is the sum of `SIZE * COUNT`).
//! * **binary_compressed**: a little-endian `u32` with the compressed size, a `u32` with the
//!   uncompressed size, then that many bytes of [`lzf`] data. Decompressed, the data
//!   is stored **by field**, not by point: all `x` values, then all `y`, then every further field's
//!   `SIZE * COUNT` bytes for each point in turn. The uncompressed size must equal
//!   `POINTS * record size`.
//!
//! The writer writes `VERSION 0.7`, `x y z` as `F 4`, then the extra fields, `VIEWPOINT 0 0 0 1 0 0
//! 0`, and keeps NaN points in place (organized clouds keep their grid). Floats in ASCII are the
//! shortest text that parses back to the same value, so ASCII round trips are exact.
//!
//! The format is described in PCL's documentation ("The PCD (Point Cloud Data) file format",
//! pointclouds.org) and was checked against the captures in `data/pcl`.

use std::path::Path;

use dorsal_core::PointCloud;
use glam::Vec3;

use super::error::{EncodeError, FormatError};
use super::{
    CloudFile, ExtraField, MAX_POINTS, MIN_ASCII_BYTES_PER_VALUE, ScalarKind, ScalarType, WRITER_COMMENT,
    ascii_capacity, excerpt, push_ascii_row, lzf, next_line, read_file, validate_extras, write_file,
};

/// How the point data of a PCD file is stored (the `DATA` line).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PcdEncoding {
    /// `DATA ascii`: text, one point per line.
    Ascii,
    /// `DATA binary`: little-endian records, one per point.
    Binary,
    /// `DATA binary_compressed`: LZF-compressed, stored field by field.
    BinaryCompressed,
}

impl PcdEncoding {
    /// The word on the `DATA` line.
    pub fn keyword(self) -> &'static str {
        match self {
            Self::Ascii => "ascii",
            Self::Binary => "binary",
            Self::BinaryCompressed => "binary_compressed",
        }
    }
}

/// Bytes of the two size words in front of `binary_compressed` data.
const COMPRESSED_PREFIX_BYTES: usize = 8;
/// Bytes of `x y z` as written (three `F 4`).
const XYZ_BYTES: usize = 3 * 4;
/// Values accepted on the `VERSION` line.
const ACCEPTED_VERSIONS: [&str; 6] = ["0.7", ".7", "0.6", ".6", "0.5", ".5"];

/// What a field's values become.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    /// Coordinate 0, 1 or 2.
    Coordinate(usize),
    /// Index into the extra fields.
    Extra(usize),
    /// Padding or empty: stepped over.
    Skip,
}

/// One field of the header.
#[derive(Clone, Debug)]
struct Field {
    name: String,
    scalar: ScalarType,
    count: usize,
    /// Byte offset of the field in a binary record.
    offset: usize,
    role: Role,
}

/// A parsed PCD header.
#[derive(Clone, Debug)]
struct Header {
    fields: Vec<Field>,
    width: u32,
    height: u32,
    points: usize,
    /// Bytes of one binary record.
    record_bytes: usize,
    encoding: PcdEncoding,
    /// Byte offset of the data.
    data_start: usize,
    /// Number of header lines (for ASCII line numbers).
    header_lines: usize,
}

/// The raw header lines, before they are checked against each other.
#[derive(Default)]
struct RawHeader<'a> {
    fields: Option<Vec<&'a str>>,
    sizes: Option<Vec<&'a str>>,
    types: Option<Vec<&'a str>>,
    counts: Option<Vec<&'a str>>,
    width: Option<u32>,
    height: Option<u32>,
    points: Option<u64>,
    version: Option<()>,
    viewpoint: Option<()>,
}

/// A header-field error.
fn header_err(file: &str, field: &str, problem: impl Into<String>) -> FormatError {
    FormatError::Header { file: file.to_owned(), field: field.to_owned(), problem: problem.into() }
}

/// Parses a non-negative integer header value.
fn parse_integer<T: std::str::FromStr + std::fmt::Display>(
    file: &str,
    field: &str,
    token: &str,
    max: T,
) -> Result<T, FormatError> {
    token.parse::<T>().map_err(|_| {
        if token.parse::<f64>().is_ok() {
            header_err(file, field, format!("{token:?} is not a whole number from 0 to {max}"))
        } else {
            header_err(file, field, format!("{token:?} is not a number"))
        }
    })
}

/// Exactly one value for `field`.
fn single<'a>(file: &str, field: &str, values: &[&'a str]) -> Result<&'a str, FormatError> {
    match values {
        [v] => Ok(v),
        _ => Err(header_err(file, field, format!("expected 1 value, found {}", values.len()))),
    }
}

/// Stores a header value, refusing a second line with the same keyword.
fn set_once<T>(file: &str, field: &str, slot: &mut Option<T>, value: T) -> Result<(), FormatError> {
    if slot.is_some() {
        return Err(header_err(file, field, "given twice"));
    }
    *slot = Some(value);
    Ok(())
}

/// Reads the header lines up to and including `DATA`.
fn parse_header(bytes: &[u8], file: &str) -> Result<Header, FormatError> {
    let mut raw = RawHeader::default();
    let mut pos = 0;
    let mut line_no = 0;
    let mut seen_keyword = false;
    let encoding = loop {
        let Some((line, next)) = next_line(bytes, pos) else {
            return Err(if seen_keyword {
                header_err(file, "DATA", "missing (the header ends without a DATA line)")
            } else {
                FormatError::NotThisFormat { file: file.to_owned(), format: "PCD", problem: "no header".into() }
            });
        };
        pos = next;
        line_no += 1;
        let Ok(text) = std::str::from_utf8(line) else {
            return Err(if seen_keyword {
                header_err(file, &format!("line {line_no}"), format!("not text: {}", excerpt(line)))
            } else {
                let problem = format!("header line {line_no} is not text: {}", excerpt(line));
                FormatError::NotThisFormat { file: file.to_owned(), format: "PCD", problem }
            });
        };
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let mut tokens = text.split_ascii_whitespace();
        let keyword = tokens.next().unwrap_or_default();
        let values: Vec<&str> = tokens.collect();
        match keyword {
            "VERSION" => {
                let v = single(file, keyword, &values)?;
                if !ACCEPTED_VERSIONS.contains(&v) {
                    return Err(header_err(file, keyword, format!("{v:?} is not a supported version (0.5 to 0.7)")));
                }
                set_once(file, keyword, &mut raw.version, ())?;
            }
            "FIELDS" | "COLUMNS" => set_once(file, "FIELDS", &mut raw.fields, values)?,
            "SIZE" => set_once(file, keyword, &mut raw.sizes, values)?,
            "TYPE" => set_once(file, keyword, &mut raw.types, values)?,
            "COUNT" => set_once(file, keyword, &mut raw.counts, values)?,
            "WIDTH" => {
                let v = parse_integer(file, keyword, single(file, keyword, &values)?, u32::MAX)?;
                set_once(file, keyword, &mut raw.width, v)?;
            }
            "HEIGHT" => {
                let v = parse_integer(file, keyword, single(file, keyword, &values)?, u32::MAX)?;
                set_once(file, keyword, &mut raw.height, v)?;
            }
            "POINTS" => {
                let v = parse_integer(file, keyword, single(file, keyword, &values)?, u64::MAX)?;
                set_once(file, keyword, &mut raw.points, v)?;
            }
            "VIEWPOINT" => {
                if values.len() != 7 {
                    return Err(header_err(file, keyword, format!("expected 7 numbers, found {}", values.len())));
                }
                if let Some(bad) = values.iter().find(|v| v.parse::<f64>().is_err()) {
                    return Err(header_err(file, keyword, format!("{bad:?} is not a number")));
                }
                set_once(file, keyword, &mut raw.viewpoint, ())?;
            }
            "DATA" => {
                break match single(file, keyword, &values)? {
                    "ascii" => PcdEncoding::Ascii,
                    "binary" => PcdEncoding::Binary,
                    "binary_compressed" => PcdEncoding::BinaryCompressed,
                    other => {
                        return Err(header_err(
                            file,
                            keyword,
                            format!("{other:?} is not ascii, binary or binary_compressed"),
                        ));
                    }
                };
            }
            other if !seen_keyword => {
                return Err(FormatError::NotThisFormat {
                    file: file.to_owned(),
                    format: "PCD",
                    problem: format!("line {line_no} starts with {}", excerpt(other.as_bytes())),
                });
            }
            other => return Err(header_err(file, other, "unknown header line")),
        }
        seen_keyword = true;
    };
    finish_header(raw, encoding, pos, line_no, file)
}

/// Checks the header lines against each other and lays out the fields.
fn finish_header(
    raw: RawHeader<'_>,
    encoding: PcdEncoding,
    data_start: usize,
    header_lines: usize,
    file: &str,
) -> Result<Header, FormatError> {
    let names = raw.fields.ok_or_else(|| header_err(file, "FIELDS", "missing"))?;
    let sizes = raw.sizes.ok_or_else(|| header_err(file, "SIZE", "missing"))?;
    let types = raw.types.ok_or_else(|| header_err(file, "TYPE", "missing"))?;
    let counts = raw.counts.unwrap_or_else(|| vec!["1"; names.len()]);
    for (field, values) in [("SIZE", &sizes), ("TYPE", &types), ("COUNT", &counts)] {
        if values.len() != names.len() {
            return Err(header_err(
                file,
                field,
                format!("{} values for {} FIELDS", values.len(), names.len()),
            ));
        }
    }
    let mut fields = Vec::with_capacity(names.len());
    let mut offset: usize = 0;
    let mut extras = 0;
    let mut coordinates = [false; 3];
    for (((&name, &size), &letter), &count) in names.iter().zip(&sizes).zip(&types).zip(&counts) {
        let size_bytes: usize = parse_integer(file, "SIZE", size, usize::MAX)?;
        let kind = match letter {
            "U" | "u" => ScalarKind::Unsigned,
            "I" | "i" => ScalarKind::Signed,
            "F" | "f" => ScalarKind::Float,
            other => return Err(header_err(file, "TYPE", format!("{other:?} is not U, I or F"))),
        };
        let scalar = ScalarType::new(kind, size_bytes)
            .ok_or_else(|| header_err(file, "SIZE", format!("{size:?} is not 1, 2, 4 or 8")))?;
        let count: usize = parse_integer(file, "COUNT", count, usize::MAX)?;
        let role = match name {
            "x" | "y" | "z" => {
                let axis = usize::from(name.as_bytes()[0] - b'x');
                if (scalar != ScalarType::F32 && scalar != ScalarType::F64) || count != 1 {
                    return Err(header_err(
                        file,
                        name,
                        format!(
                            "TYPE {} SIZE {} COUNT {count}; x, y and z must be F 4 or F 8 with COUNT 1",
                            scalar.pcd_letter(),
                            scalar.size_bytes()
                        ),
                    ));
                }
                if std::mem::replace(&mut coordinates[axis], true) {
                    return Err(header_err(file, "FIELDS", format!("{name:?} appears twice")));
                }
                Role::Coordinate(axis)
            }
            "_" => Role::Skip,
            _ if count == 0 => Role::Skip,
            _ => {
                if fields.iter().any(|f: &Field| f.name == name && f.role != Role::Skip) {
                    return Err(header_err(file, "FIELDS", format!("{name:?} appears twice")));
                }
                extras += 1;
                Role::Extra(extras - 1)
            }
        };
        let field_bytes = size_bytes.checked_mul(count);
        let next = field_bytes.and_then(|b| offset.checked_add(b)).ok_or_else(|| {
            header_err(file, "COUNT", format!("{count:?} x SIZE {size_bytes} makes an impossible record size"))
        })?;
        fields.push(Field { name: name.to_owned(), scalar, count, offset, role });
        offset = next;
    }
    if let Some(axis) = coordinates.iter().position(|&seen| !seen) {
        let name = ["x", "y", "z"][axis];
        return Err(header_err(file, "FIELDS", format!("no {name:?} field (x, y and z are required)")));
    }
    let (width, height, points) = match (raw.width, raw.height, raw.points) {
        (Some(w), Some(h), points) => {
            let product = u64::from(w) * u64::from(h);
            let points = points.unwrap_or(product);
            if points != product {
                return Err(FormatError::PointCountMismatch { file: file.to_owned(), points, product });
            }
            (w, h, points)
        }
        (None, None, Some(points)) => {
            let w = u32::try_from(points).map_err(|_| too_many_points(file, points))?;
            (w, 1, points)
        }
        (None, None, None) => return Err(header_err(file, "POINTS", "missing (and no WIDTH and HEIGHT)")),
        (Some(_), None, _) => return Err(header_err(file, "HEIGHT", "missing (WIDTH is given)")),
        (None, Some(_), _) => return Err(header_err(file, "WIDTH", "missing (HEIGHT is given)")),
    };
    if points > MAX_POINTS {
        return Err(too_many_points(file, points));
    }
    let points = points as usize;
    if points.checked_mul(offset).is_none() {
        return Err(FormatError::TooLarge {
            file: file.to_owned(),
            problem: format!("{points} points of {offset} bytes each is more data than a PCD file can hold"),
        });
    }
    Ok(Header { fields, width, height, points, record_bytes: offset, encoding, data_start, header_lines })
}

/// The error for a point count above [`MAX_POINTS`].
fn too_many_points(file: &str, points: u64) -> FormatError {
    FormatError::TooLarge {
        file: file.to_owned(),
        problem: format!("header announces {points} points; more than 2^31 are refused"),
    }
}

/// Reads a PCD file (see the module docs for what is accepted).
pub fn read_pcd(path: &Path) -> Result<CloudFile, FormatError> {
    let bytes = read_file(path)?;
    parse_pcd(&bytes, &path.display().to_string())
}

/// Parses PCD bytes; `name` is used in error messages (usually the file name).
pub fn parse_pcd(bytes: &[u8], name: &str) -> Result<CloudFile, FormatError> {
    let header = parse_header(bytes, name)?;
    let mut extras: Vec<ExtraField> = header
        .fields
        .iter()
        .filter(|f| matches!(f.role, Role::Extra(_)))
        .map(|f| ExtraField { name: f.name.clone(), scalar: f.scalar, count: f.count, bits: Vec::new() })
        .collect();
    let data = bytes.get(header.data_start..).unwrap_or_default();
    let points_m = match header.encoding {
        PcdEncoding::Ascii => decode_ascii(data, &header, &mut extras, name)?,
        PcdEncoding::Binary => {
            let needed = header.points * header.record_bytes;
            let records = data.get(..needed).ok_or_else(|| truncated_bytes(name, data.len(), needed, ""))?;
            decode_binary(records, &header, Layout::Records, &mut extras, name)?
        }
        PcdEncoding::BinaryCompressed => {
            let plain = decompress(data, &header, name)?;
            decode_binary(&plain, &header, Layout::Columns, &mut extras, name)?
        }
    };
    let cloud = if header.height > 1 {
        PointCloud::organized(points_m, header.width, header.height).ok_or_else(|| {
            FormatError::Inconsistent { file: name.to_owned(), problem: "decoded point count is off".into() }
        })?
    } else {
        PointCloud::unorganized(points_m)
    };
    Ok(CloudFile { cloud, fields: extras })
}

/// A [`FormatError::Truncated`] in bytes.
fn truncated_bytes(file: &str, got: usize, needed: usize, context: &str) -> FormatError {
    FormatError::Truncated {
        file: file.to_owned(),
        got: got as u64,
        needed: needed as u64,
        unit: "bytes".to_owned(),
        context: context.to_owned(),
    }
}

/// Unpacks `binary_compressed` data: checks the size words against the header, then inflates.
fn decompress(data: &[u8], header: &Header, file: &str) -> Result<Vec<u8>, FormatError> {
    let words = data
        .get(..COMPRESSED_PREFIX_BYTES)
        .ok_or_else(|| truncated_bytes(file, data.len(), COMPRESSED_PREFIX_BYTES, " (the two size words)"))?;
    let compressed = u32::from_le_bytes([words[0], words[1], words[2], words[3]]) as usize;
    let uncompressed = u32::from_le_bytes([words[4], words[5], words[6], words[7]]) as usize;
    let needed = header.points * header.record_bytes;
    if uncompressed != needed {
        return Err(FormatError::Inconsistent {
            file: file.to_owned(),
            problem: format!(
                "binary_compressed uncompressed size is {uncompressed} bytes but POINTS {} x {} bytes per \
                 point = {needed}",
                header.points, header.record_bytes
            ),
        });
    }
    let stream = data
        .get(COMPRESSED_PREFIX_BYTES..COMPRESSED_PREFIX_BYTES + compressed)
        .ok_or_else(|| truncated_bytes(file, data.len(), COMPRESSED_PREFIX_BYTES + compressed, ""))?;
    if needed > compressed.saturating_mul(lzf::MAX_EXPANSION) {
        return Err(FormatError::Inconsistent {
            file: file.to_owned(),
            problem: format!(
                "binary_compressed: {compressed} LZF bytes cannot decode to {needed} bytes (LZF expands at \
                 most {}x)",
                lzf::MAX_EXPANSION
            ),
        });
    }
    lzf::decompress(stream, needed).map_err(|source| FormatError::Lzf {
        file: file.to_owned(),
        file_offset: (header.data_start + COMPRESSED_PREFIX_BYTES + source.offset()) as u64,
        source,
    })
}

/// How binary values are arranged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    /// `binary`: one record per point.
    Records,
    /// `binary_compressed` after inflating: one column per field.
    Columns,
}

/// Converts the bits of an `F 4` or `F 8` coordinate to f32.
fn coordinate(scalar: ScalarType, bits: u64) -> f32 {
    if scalar.size_bytes() == 8 { f64::from_bits(bits) as f32 } else { f32::from_bits(bits as u32) }
}

/// Decodes `binary` records or inflated `binary_compressed` columns (`data` holds exactly
/// `points * record_bytes` bytes).
fn decode_binary(
    data: &[u8],
    header: &Header,
    layout: Layout,
    extras: &mut [ExtraField],
    file: &str,
) -> Result<Vec<Vec3>, FormatError> {
    let n = header.points;
    let lost = |name: &str| FormatError::Inconsistent {
        file: file.to_owned(),
        problem: format!("field {name:?} lies outside the data"),
    };
    // The bytes of each point's elements of `field`: one record slice per point, or consecutive
    // pieces of the field's column.
    let per_point = |field: &Field| {
        let field_bytes = field.scalar.size_bytes() * field.count;
        let (base, stride) = match layout {
            Layout::Records => (field.offset, header.record_bytes),
            Layout::Columns => (n * field.offset, field_bytes),
        };
        data.get(base..)
            .unwrap_or_default()
            .chunks(stride)
            .map(move |chunk| chunk.get(..field_bytes).unwrap_or_default())
            .take(n)
    };
    let axis_field = |axis: usize| {
        header.fields.iter().find(|f| f.role == Role::Coordinate(axis)).ok_or_else(|| lost(["x", "y", "z"][axis]))
    };
    let coordinates = |field: &Field| {
        let scalar = field.scalar;
        per_point(field).map(move |bytes| coordinate(scalar, scalar.decode(bytes, false)))
    };
    let (x, y, z) = (axis_field(0)?, axis_field(1)?, axis_field(2)?);
    let points_m: Vec<Vec3> = coordinates(x)
        .zip(coordinates(y))
        .zip(coordinates(z))
        .map(|((x, y), z)| Vec3::new(x, y, z))
        .collect();
    if points_m.len() != n {
        return Err(lost("x"));
    }
    for field in &header.fields {
        let Role::Extra(index) = field.role else { continue };
        let extra = extras.get_mut(index).ok_or_else(|| lost(&field.name))?;
        let size = field.scalar.size_bytes();
        let values = n * field.count;
        let decode = |bytes: &[u8]| field.scalar.decode(bytes, false);
        match layout {
            Layout::Columns => {
                // The column holds the values in the order they are kept: point-major.
                let start = n * field.offset;
                let column = data.get(start..start + values * size).ok_or_else(|| lost(&field.name))?;
                extra.bits = column.chunks_exact(size).map(decode).collect();
            }
            Layout::Records => {
                extra.bits.reserve_exact(values);
                for bytes in per_point(field) {
                    extra.bits.extend(bytes.chunks_exact(size).map(decode));
                }
            }
        }
        if extra.bits.len() != values {
            return Err(lost(&field.name));
        }
    }
    Ok(points_m)
}

/// Decodes `DATA ascii`: one point per non-empty line.
fn decode_ascii(
    data: &[u8],
    header: &Header,
    extras: &mut [ExtraField],
    file: &str,
) -> Result<Vec<Vec3>, FormatError> {
    let values_per_point: usize = header.fields.iter().map(|f| f.count).sum();
    let capacity = header.points.min(data.len() / values_per_point.max(1).saturating_mul(MIN_ASCII_BYTES_PER_VALUE) + 1);
    let mut points_m = Vec::with_capacity(capacity);
    for (extra, field) in extras.iter_mut().zip(header.fields.iter().filter(|f| matches!(f.role, Role::Extra(_)))) {
        extra.bits.reserve(capacity.saturating_mul(field.count).min(data.len() / MIN_ASCII_BYTES_PER_VALUE + 1));
    }
    let mut pos = 0;
    let mut line_no = header.header_lines;
    let mut tokens: Vec<&str> = Vec::with_capacity(values_per_point.min(data.len() / MIN_ASCII_BYTES_PER_VALUE + 1));
    while points_m.len() < header.points {
        let Some((line, next)) = next_line(data, pos) else {
            return Err(FormatError::Truncated {
                file: file.to_owned(),
                got: points_m.len() as u64,
                needed: header.points as u64,
                unit: "points".to_owned(),
                context: String::new(),
            });
        };
        pos = next;
        line_no += 1;
        let text = std::str::from_utf8(line).map_err(|_| FormatError::BadValue {
            file: file.to_owned(),
            location: format!("line {line_no}"),
            problem: format!("not text: {}", excerpt(line)),
        })?;
        tokens.clear();
        tokens.extend(text.split_ascii_whitespace());
        if tokens.is_empty() {
            continue;
        }
        if tokens.len() != values_per_point {
            return Err(FormatError::BadValue {
                file: file.to_owned(),
                location: format!("line {line_no}"),
                problem: format!("expected {values_per_point} values, found {}", tokens.len()),
            });
        }
        let mut point = Vec3::ZERO;
        let mut values = tokens.iter();
        for field in &header.fields {
            for _ in 0..field.count {
                let token = values.next().copied().unwrap_or_default();
                let bits = field.scalar.parse_ascii(token).ok_or_else(|| FormatError::BadValue {
                    file: file.to_owned(),
                    location: format!("line {line_no}, field {}", field.name),
                    problem: format!("{token:?} is not a {} value", field.scalar),
                });
                match field.role {
                    Role::Coordinate(axis) => point[axis] = coordinate(field.scalar, bits?),
                    Role::Extra(index) => {
                        if let Some(extra) = extras.get_mut(index) {
                            extra.bits.push(bits?);
                        }
                    }
                    Role::Skip => {}
                }
            }
        }
        points_m.push(point);
    }
    Ok(points_m)
}

/// Grid of a cloud for the header: organized clouds keep theirs, others are `len x 1`.
fn grid(cloud: &PointCloud) -> Result<(u32, u32), EncodeError> {
    let len = cloud.len();
    if len as u64 > MAX_POINTS {
        return Err(EncodeError::TooLarge { problem: format!("{len} points; at most 2^31 are written") });
    }
    match cloud.layout {
        dorsal_core::CloudLayout::Organized { width, height } => {
            if u64::from(width) * u64::from(height) != len as u64 {
                return Err(EncodeError::BadGrid { width, height, len });
            }
            Ok((width, height))
        }
        dorsal_core::CloudLayout::Unorganized => Ok((len as u32, 1)),
    }
}

/// Encodes a cloud and its extra fields as a PCD v0.7 file.
///
/// `x y z` are written as `F 4`, then every extra field with its own type and `COUNT`. All points
/// are written, NaN ones included, so an organized cloud keeps its grid. Fails when an extra
/// field does not match the cloud (length, name, value width) or the cloud is too large.
pub fn encode_pcd(
    cloud: &PointCloud,
    extras: &[ExtraField],
    encoding: PcdEncoding,
) -> Result<Vec<u8>, EncodeError> {
    let (width, height) = grid(cloud)?;
    let n = cloud.len();
    validate_extras(extras, n)?;
    let mut header = format!("# .PCD v0.7 - Point Cloud Data file format, {WRITER_COMMENT}\nVERSION 0.7\nFIELDS x y z");
    for f in extras {
        header.push(' ');
        header.push_str(&f.name);
    }
    header.push_str("\nSIZE 4 4 4");
    for f in extras {
        header.push_str(&format!(" {}", f.scalar.size_bytes()));
    }
    header.push_str("\nTYPE F F F");
    for f in extras {
        header.push_str(&format!(" {}", f.scalar.pcd_letter()));
    }
    header.push_str("\nCOUNT 1 1 1");
    for f in extras {
        header.push_str(&format!(" {}", f.count));
    }
    header.push_str(&format!(
        "\nWIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {}\n",
        encoding.keyword()
    ));
    let record_bytes = XYZ_BYTES + extras.iter().map(|f| f.scalar.size_bytes() * f.count).sum::<usize>();
    let data_bytes = n.checked_mul(record_bytes).ok_or_else(|| EncodeError::TooLarge {
        problem: format!("{n} points of {record_bytes} bytes overflow"),
    })?;
    let mut out = header.into_bytes();
    match encoding {
        PcdEncoding::Ascii => {
            let values_per_point = 3 + extras.iter().map(|f| f.count).sum::<usize>();
            let mut text = String::with_capacity(ascii_capacity(n, values_per_point));
            for (p, point) in cloud.points_m.iter().enumerate() {
                push_ascii_row(&mut text, *point, extras, p);
            }
            out.extend_from_slice(text.as_bytes());
        }
        PcdEncoding::Binary => {
            out.reserve(data_bytes);
            for (p, point) in cloud.points_m.iter().enumerate() {
                for v in point.to_array() {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                for f in extras {
                    for &bits in &f.bits[p * f.count..(p + 1) * f.count] {
                        f.scalar.encode_le(bits, &mut out);
                    }
                }
            }
        }
        PcdEncoding::BinaryCompressed => {
            let uncompressed = u32::try_from(data_bytes).map_err(|_| EncodeError::TooLarge {
                problem: format!("{data_bytes} bytes of point data; binary_compressed holds at most 4 GiB"),
            })?;
            let mut columns = Vec::with_capacity(data_bytes);
            for axis in 0..3 {
                for point in &cloud.points_m {
                    columns.extend_from_slice(&point[axis].to_le_bytes());
                }
            }
            for f in extras {
                for &bits in &f.bits {
                    f.scalar.encode_le(bits, &mut columns);
                }
            }
            let packed = lzf::compress(&columns);
            let compressed = u32::try_from(packed.len()).map_err(|_| EncodeError::TooLarge {
                problem: format!("{} compressed bytes; binary_compressed holds at most 4 GiB", packed.len()),
            })?;
            out.extend_from_slice(&compressed.to_le_bytes());
            out.extend_from_slice(&uncompressed.to_le_bytes());
            out.extend_from_slice(&packed);
        }
    }
    Ok(out)
}

/// Writes a cloud and its extra fields as a PCD v0.7 file (see [`encode_pcd`]).
pub fn write_pcd(
    path: &Path,
    cloud: &PointCloud,
    extras: &[ExtraField],
    encoding: PcdEncoding,
) -> Result<(), FormatError> {
    let bytes = encode_pcd(cloud, extras, encoding)
        .map_err(|source| FormatError::Encode { file: path.display().to_string(), source })?;
    write_file(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_err(text: &str) -> String {
        parse_pcd(text.as_bytes(), "t.pcd").unwrap_err().to_string()
    }

    const HEAD: &str = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n";

    #[test]
    fn header_errors_name_the_field() {
        let e = parse_err(&format!("{HEAD}WIDTH abc\nHEIGHT 1\nDATA ascii\n"));
        assert_eq!(e, "t.pcd: header field WIDTH: \"abc\" is not a number");
        let e = parse_err(&format!("{HEAD}WIDTH 10\nHEIGHT 9\nPOINTS 100\nDATA ascii\n"));
        assert_eq!(e, "t.pcd: POINTS 100 but WIDTH*HEIGHT = 90");
        let e = parse_err(&format!("{HEAD}WIDTH -3\nHEIGHT 1\nDATA ascii\n"));
        assert!(e.contains("WIDTH: \"-3\" is not a whole number"), "{e}");
        let e = parse_err("FIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n");
        assert_eq!(e, "t.pcd: header field SIZE: 2 values for 3 FIELDS");
        let e = parse_err("FIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nPOINTS 1\nDATA ascii\n");
        assert!(e.contains("SIZE: \"3\" is not 1, 2, 4 or 8"), "{e}");
        let e = parse_err("FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nPOINTS 1\nDATA ascii\n");
        assert!(e.contains("TYPE: \"Q\" is not U, I or F"), "{e}");
        let e = parse_err("FIELDS x y z\nSIZE 4 4 2\nTYPE F F U\nPOINTS 1\nDATA ascii\n");
        assert!(e.contains("header field z: TYPE U SIZE 2"), "{e}");
        let e = parse_err("FIELDS x y\nSIZE 4 4\nTYPE F F\nPOINTS 1\nDATA ascii\n");
        assert!(e.contains("FIELDS: no \"z\" field"), "{e}");
        let e = parse_err(&format!("{HEAD}POINTS 1\nDATA zip\n"));
        assert!(e.contains("DATA: \"zip\" is not ascii"), "{e}");
        let e = parse_err(&format!("{HEAD}POINTS 1\n"));
        assert!(e.contains("header field DATA: missing"), "{e}");
        let e = parse_err(&format!("{HEAD}POINTS 1\nPOINTS 1\nDATA ascii\n"));
        assert!(e.contains("POINTS: given twice"), "{e}");
        let e = parse_err(&format!("{HEAD}POINTS 3000000000\nDATA ascii\n"));
        assert!(e.contains("3000000000 points; more than 2^31"), "{e}");
        let e = parse_err(&format!("{HEAD}WIDTH 65536\nHEIGHT 65536\nDATA binary\n"));
        assert!(e.contains("4294967296 points"), "{e}");
        let e = parse_err(&format!("{HEAD}POINTS 1\nBOGUS 1\nDATA ascii\n"));
        assert!(e.contains("header field BOGUS: unknown header line"), "{e}");
        let e = parse_err("hello world\n");
        assert!(e.contains("t.pcd: not a PCD file: line 1 starts with \"hello\""), "{e}");
        let e = parse_err("FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 0 1\nPOINTS 1\nDATA ascii\n");
        assert!(e.contains("COUNT: 5 values for 4 FIELDS"), "{e}");
    }

    #[test]
    fn old_header_without_width_count_viewpoint() {
        let text = "# .PCD v.6\nVERSION .6\nFIELDS x y z i\nSIZE 4 4 8 2\nTYPE F F F I\nPOINTS 2\nDATA ascii\n\
                    1 2 3 -4\n\n0.5 nan 1e-3 7\n";
        let f = parse_pcd(text.as_bytes(), "old.pcd").unwrap();
        assert!(!f.cloud.is_organized());
        assert_eq!(f.cloud.len(), 2);
        assert_eq!(f.cloud.points_m[0], Vec3::new(1.0, 2.0, 3.0));
        assert!(f.cloud.points_m[1].y.is_nan());
        assert_eq!(f.cloud.points_m[1].z.to_bits(), 1e-3f32.to_bits());
        let i = f.field("i").unwrap();
        assert_eq!(i.scalar, ScalarType::I16);
        assert_eq!(i.bits, vec![0xfffc, 7]);
        assert_eq!(i.value_f64(0, 0), Some(-4.0));
    }

    #[test]
    fn ascii_errors_name_line_and_field() {
        let head = "FIELDS x y z rgb\nSIZE 4 4 4 1\nTYPE F F F U\nPOINTS 2\nDATA ascii\n";
        let e = parse_err(&format!("{head}1 2 3 4\n1 2 3 300\n"));
        assert_eq!(e, "t.pcd: line 7, field rgb: \"300\" is not a U1 (8-bit unsigned) value");
        let e = parse_err(&format!("{head}1 2 3 4\n1 2 3\n"));
        assert_eq!(e, "t.pcd: line 7: expected 4 values, found 3");
        let e = parse_err(&format!("{head}1 2 3 4\n"));
        assert_eq!(e, "t.pcd: data ends after 1 of 2 points");
    }

    #[test]
    fn double_coordinates_and_multi_count_binary() {
        let mut bytes =
            b"VERSION 0.7\nFIELDS h x y z\nSIZE 1 8 8 8\nTYPE U F F F\nCOUNT 2 1 1 1\nWIDTH 2\nHEIGHT 2\nDATA binary\n"
                .to_vec();
        for p in 0..4u8 {
            bytes.extend_from_slice(&[p, 200 + p]);
            for v in [f64::from(p) * 0.5, -1.25, f64::NAN] {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        let f = parse_pcd(&bytes, "d.pcd").unwrap();
        assert_eq!(f.cloud.layout, dorsal_core::CloudLayout::Organized { width: 2, height: 2 });
        assert_eq!(f.cloud.points_m[3].x.to_bits(), 1.5f32.to_bits());
        assert_eq!(f.cloud.points_m[3].y.to_bits(), (-1.25f32).to_bits());
        assert!(f.cloud.points_m.iter().all(|p| p.z.is_nan()));
        let h = f.field("h").unwrap();
        assert_eq!((h.scalar, h.count), (ScalarType::U8, 2));
        assert_eq!(h.bits, vec![0, 200, 1, 201, 2, 202, 3, 203]);
        assert_eq!(h.value_f64(2, 1), Some(202.0));
        assert_eq!(h.value_f64(2, 2), None);
        let e = parse_err("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 2 1\nPOINTS 1\nDATA ascii\n");
        assert!(e.contains("header field y: TYPE F SIZE 4 COUNT 2"), "{e}");
    }

    #[test]
    fn padding_and_count_zero_are_skipped() {
        let mut bytes = b"FIELDS x _ y z e\nSIZE 4 4 4 4 2\nTYPE F U F F U\nCOUNT 1 1 1 1 0\nPOINTS 1\nDATA binary\n".to_vec();
        for v in [1.0f32, 0.0, 2.0, 3.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let f = parse_pcd(&bytes, "pad.pcd").unwrap();
        assert_eq!(f.cloud.points_m, vec![Vec3::new(1.0, 2.0, 3.0)]);
        assert!(f.fields.is_empty());
    }

    #[test]
    fn encode_rejects_bad_extras() {
        let cloud = PointCloud::unorganized(vec![Vec3::ONE; 3]);
        let short = ExtraField::from_u32("rgba", &[1, 2]);
        let e = encode_pcd(&cloud, &[short], PcdEncoding::Binary).unwrap_err();
        assert!(e.to_string().contains("\"rgba\" has 2 values but 3 points"), "{e}");
        let spaced = ExtraField::from_u32("a b", &[1, 2, 3]);
        assert!(matches!(encode_pcd(&cloud, &[spaced], PcdEncoding::Ascii), Err(EncodeError::BadName { .. })));
        let x = ExtraField::from_u32("x", &[1, 2, 3]);
        assert!(matches!(encode_pcd(&cloud, &[x], PcdEncoding::Ascii), Err(EncodeError::BadName { .. })));
        let mut wide = ExtraField::from_u32("w", &[1, 2, 3]);
        wide.scalar = ScalarType::U8;
        wide.bits[1] = 256;
        assert!(matches!(
            encode_pcd(&cloud, &[wide], PcdEncoding::Ascii),
            Err(EncodeError::ValueTooWide { index: 1, .. })
        ));
        let mut grid = PointCloud::organized(vec![Vec3::ONE; 4], 2, 2).unwrap();
        grid.points_m.pop();
        assert!(matches!(encode_pcd(&grid, &[], PcdEncoding::Ascii), Err(EncodeError::BadGrid { .. })));
    }
}
