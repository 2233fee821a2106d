//! PLY, the Stanford polygon file format, as a point-cloud container.
//!
//! # Header
//!
//! A PLY file starts with a text header, one line each, ending with `end_header`:
//!
//! ```text
//! ply
//! format binary_little_endian 1.0        (or ascii, binary_big_endian)
//! comment any text                       (also obj_info; ignored)
//! element vertex 13704                   (an element name and how many instances follow)
//! property float x                       (a scalar property of the element above)
//! property float y
//! property float z
//! property uchar red
//! element face 2000
//! property list uchar int vertex_indices (a list: a count, then that many items)
//! end_header
//! ```
//!
//! Scalar types: `char`/`int8`, `uchar`/`uint8`, `short`/`int16`, `ushort`/`uint16`,
//! `int`/`int32`, `uint`/`uint32`, `float`/`float32`, `double`/`float64` (1, 2, 4, 4, 8 bytes as
//! in PCD). A list property names the type of its count and the type of its items.
//!
//! # Data
//!
//! The elements follow in header order, each as `count` instances, each instance its properties in
//! header order:
//!
//! * **ascii**: numbers separated by white space (one instance per line by convention; this reader
//!   only relies on the white space); a list is its count followed by its items.
//! * **binary_little_endian** / **binary_big_endian**: the values packed with no padding; a list
//!   is its count (in the count type), then the items.
//!
//! # What is kept
//!
//! The `vertex` element becomes the points: `x`, `y`, `z` must be `float` or `double` (rounded to
//! f32); every other scalar vertex property becomes an [`ExtraField`] with `COUNT 1` in file order;
//! list properties of vertices and all other elements (faces, edges, ...) are read over and
//! dropped. The cloud is unorganized.
//!
//! The writer writes `x y z` as `float`, then the extra fields (a field with `COUNT c > 1` becomes
//! `c` properties `name_0` .. `name_{c-1}`, which read back as separate fields), and only the
//! points with all three coordinates finite, with their extra values. ASCII floats are the shortest
//! text that parses back to the same value. PLY has no 64-bit integers or 1- and 2-byte floats:
//! such fields are refused.
//!
//! The format is described by Greg Turk's "The PLY Polygon File Format" (Stanford, 1994).

use std::path::Path;

use dorsal_core::PointCloud;
use glam::Vec3;

use super::error::{EncodeError, FormatError};
use super::{
    CloudFile, ExtraField, MAX_POINTS, MIN_ASCII_BYTES_PER_VALUE, ScalarKind, ScalarType, WRITER_COMMENT,
    ascii_capacity, excerpt, push_ascii_row, next_line, read_file, validate_extras, write_file,
};

/// How PLY data is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PlyEncoding {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
}

/// How PLY data is stored, as read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Storage {
    Ascii,
    Binary { big_endian: bool },
}

/// A property's type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Scalar(ScalarType),
    List { count: ScalarType, item: ScalarType },
}

/// A property of an element.
#[derive(Clone, Debug)]
struct Property {
    name: String,
    kind: Kind,
}

/// An element of the header.
#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: u64,
    properties: Vec<Property>,
}

/// A parsed PLY header.
#[derive(Clone, Debug)]
struct Header {
    storage: Storage,
    elements: Vec<Element>,
    data_start: usize,
}

/// What a vertex property's values become.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Coordinate(usize),
    Extra(usize),
    Skip,
}

/// The PLY scalar type called `name`.
fn scalar_from_name(name: &str) -> Option<ScalarType> {
    Some(match name {
        "char" | "int8" => ScalarType::I8,
        "uchar" | "uint8" => ScalarType::U8,
        "short" | "int16" => ScalarType::I16,
        "ushort" | "uint16" => ScalarType::U16,
        "int" | "int32" => ScalarType::I32,
        "uint" | "uint32" => ScalarType::U32,
        "float" | "float32" => ScalarType::F32,
        "double" | "float64" => ScalarType::F64,
        _ => return None,
    })
}

/// The PLY name of a scalar type, if PLY has it.
fn scalar_name(scalar: ScalarType) -> Option<&'static str> {
    Some(match scalar {
        ScalarType::I8 => "char",
        ScalarType::U8 => "uchar",
        ScalarType::I16 => "short",
        ScalarType::U16 => "ushort",
        ScalarType::I32 => "int",
        ScalarType::U32 => "uint",
        ScalarType::F32 => "float",
        ScalarType::F64 => "double",
        _ => return None,
    })
}

/// A header-field error.
fn header_err(file: &str, field: &str, problem: impl Into<String>) -> FormatError {
    FormatError::Header { file: file.to_owned(), field: field.to_owned(), problem: problem.into() }
}

/// Parses a property type name for `property NAME`.
fn property_type(file: &str, field: &str, token: &str) -> Result<ScalarType, FormatError> {
    scalar_from_name(token).ok_or_else(|| header_err(file, field, format!("{token:?} is not a PLY type")))
}

/// Reads the header lines up to and including `end_header`.
fn parse_header(bytes: &[u8], file: &str) -> Result<Header, FormatError> {
    let not_ply = |problem: String| FormatError::NotThisFormat { file: file.to_owned(), format: "PLY", problem };
    let (first, mut pos) = next_line(bytes, 0).ok_or_else(|| not_ply("the file is empty".into()))?;
    if first != b"ply" {
        return Err(not_ply(format!("first line is {} instead of \"ply\"", excerpt(first))));
    }
    let mut storage = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line_no = 1;
    loop {
        let Some((line, next)) = next_line(bytes, pos) else {
            return Err(header_err(file, "end_header", "missing (the header never ends)"));
        };
        pos = next;
        line_no += 1;
        let text = std::str::from_utf8(line)
            .map_err(|_| header_err(file, &format!("line {line_no}"), format!("not text: {}", excerpt(line))))?;
        let tokens: Vec<&str> = text.split_ascii_whitespace().collect();
        match tokens.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["end_header"] => break,
            ["format", kind, _version] => {
                let s = match *kind {
                    "ascii" => Storage::Ascii,
                    "binary_little_endian" => Storage::Binary { big_endian: false },
                    "binary_big_endian" => Storage::Binary { big_endian: true },
                    other => {
                        return Err(header_err(
                            file,
                            "format",
                            format!("{other:?} is not ascii, binary_little_endian or binary_big_endian"),
                        ));
                    }
                };
                if storage.replace(s).is_some() {
                    return Err(header_err(file, "format", "given twice"));
                }
            }
            ["format", ..] => return Err(header_err(file, "format", "expected `format <kind> <version>`")),
            ["element", name, count] => {
                let field = format!("element {name}");
                let count = count.parse::<u64>().map_err(|_| {
                    header_err(file, &field, format!("{count:?} is not a number of instances"))
                })?;
                if elements.iter().any(|e| e.name == *name) {
                    return Err(header_err(file, &field, "given twice"));
                }
                elements.push(Element { name: (*name).to_owned(), count, properties: Vec::new() });
            }
            ["element", ..] => return Err(header_err(file, "element", "expected `element <name> <count>`")),
            ["property", rest @ ..] => {
                let (name, kind) = match rest {
                    ["list", count, item, name] => {
                        let field = format!("property {name}");
                        let count = property_type(file, &field, count)?;
                        let item = property_type(file, &field, item)?;
                        if count.kind() == ScalarKind::Float {
                            return Err(header_err(file, &field, "a list count must be an integer type"));
                        }
                        (*name, Kind::List { count, item })
                    }
                    [ty, name] => (*name, Kind::Scalar(property_type(file, &format!("property {name}"), ty)?)),
                    _ => {
                        return Err(header_err(
                            file,
                            "property",
                            "expected `property <type> <name>` or `property list <type> <type> <name>`",
                        ));
                    }
                };
                let field = format!("property {name}");
                let element =
                    elements.last_mut().ok_or_else(|| header_err(file, &field, "comes before any element"))?;
                if element.properties.iter().any(|p| p.name == name) {
                    return Err(header_err(file, &field, format!("given twice in element {}", element.name)));
                }
                element.properties.push(Property { name: name.to_owned(), kind });
            }
            [other, ..] => return Err(header_err(file, other, "unknown header line")),
        }
    }
    let storage = storage.ok_or_else(|| header_err(file, "format", "missing"))?;
    Ok(Header { storage, elements, data_start: pos })
}

/// The vertex element's roles and the empty extra fields; checks x, y, z.
fn vertex_roles(vertex: &Element, file: &str) -> Result<(Vec<Role>, Vec<ExtraField>), FormatError> {
    if vertex.count > MAX_POINTS {
        return Err(FormatError::TooLarge {
            file: file.to_owned(),
            problem: format!("header announces {} vertices; more than 2^31 are refused", vertex.count),
        });
    }
    let mut roles = Vec::with_capacity(vertex.properties.len());
    let mut extras = Vec::new();
    let mut seen = [false; 3];
    for property in &vertex.properties {
        let axis = ["x", "y", "z"].iter().position(|&a| a == property.name);
        let role = match (axis, property.kind) {
            (Some(axis), Kind::Scalar(scalar)) if scalar == ScalarType::F32 || scalar == ScalarType::F64 => {
                seen[axis] = true;
                Role::Coordinate(axis)
            }
            (Some(_), kind) => {
                let ty = match kind {
                    Kind::Scalar(s) => scalar_name(s).unwrap_or("?").to_owned(),
                    Kind::List { .. } => "list".to_owned(),
                };
                return Err(header_err(
                    file,
                    &format!("property {}", property.name),
                    format!("is {ty}; x, y and z must be float or double"),
                ));
            }
            (None, Kind::Scalar(scalar)) => {
                extras.push(ExtraField { name: property.name.clone(), scalar, count: 1, bits: Vec::new() });
                Role::Extra(extras.len() - 1)
            }
            (None, Kind::List { .. }) => Role::Skip,
        };
        roles.push(role);
    }
    if let Some(axis) = seen.iter().position(|&s| !s) {
        let name = ["x", "y", "z"][axis];
        return Err(header_err(file, "element vertex", format!("no property {name:?} (x, y and z are required)")));
    }
    Ok((roles, extras))
}

/// Reads a PLY file (see the module docs for what is kept).
pub fn read_ply(path: &Path) -> Result<CloudFile, FormatError> {
    let bytes = read_file(path)?;
    parse_ply(&bytes, &path.display().to_string())
}

/// Parses PLY bytes; `name` is used in error messages (usually the file name).
pub fn parse_ply(bytes: &[u8], name: &str) -> Result<CloudFile, FormatError> {
    let header = parse_header(bytes, name)?;
    let vertex = header
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .ok_or_else(|| header_err(name, "element vertex", "missing"))?;
    let (roles, extras) = vertex_roles(vertex, name)?;
    let data = bytes.get(header.data_start..).unwrap_or_default();
    let mut sink = VertexSink { roles, extras, points_m: Vec::new(), point: Vec3::ZERO };
    match header.storage {
        Storage::Ascii => read_ascii(data, &header.elements, &mut sink, name)?,
        Storage::Binary { big_endian } => read_binary(data, big_endian, &header.elements, &mut sink, name)?,
    }
    Ok(CloudFile { cloud: PointCloud::unorganized(sink.points_m), fields: sink.extras })
}

/// Collects the vertex element's values.
struct VertexSink {
    roles: Vec<Role>,
    extras: Vec<ExtraField>,
    points_m: Vec<Vec3>,
    /// The vertex being read.
    point: Vec3,
}

impl VertexSink {
    /// Reserves room for `n` vertices (already bounded by the data size).
    fn reserve(&mut self, n: usize) {
        self.points_m.reserve(n);
        for extra in &mut self.extras {
            extra.bits.reserve(n);
        }
    }

    /// Stores scalar property `index` of the current vertex.
    fn put(&mut self, index: usize, scalar: ScalarType, bits: u64) {
        match self.roles.get(index) {
            Some(Role::Coordinate(axis)) => {
                self.point[*axis] =
                    if scalar == ScalarType::F64 { f64::from_bits(bits) as f32 } else { f32::from_bits(bits as u32) };
            }
            Some(Role::Extra(i)) => {
                if let Some(extra) = self.extras.get_mut(*i) {
                    extra.bits.push(bits);
                }
            }
            Some(Role::Skip) | None => {}
        }
    }

    /// Ends the current vertex.
    fn finish(&mut self) {
        self.points_m.push(self.point);
        self.point = Vec3::ZERO;
    }
}

/// Where in the data a value belongs, for error messages.
fn location(element: &Element, instance: u64, property: &Property) -> String {
    format!("element {} {instance}, property {}", element.name, property.name)
}

/// The numeric value of a list count; `None` when negative.
fn list_len(scalar: ScalarType, bits: u64) -> Option<u64> {
    match scalar.kind() {
        ScalarKind::Unsigned => Some(bits),
        _ => scalar.to_f64(bits).filter(|v| *v >= 0.0).map(|v| v as u64),
    }
}

/// Reads the binary data of all elements.
fn read_binary(
    data: &[u8],
    big_endian: bool,
    elements: &[Element],
    sink: &mut VertexSink,
    file: &str,
) -> Result<(), FormatError> {
    let mut pos = 0usize;
    for element in elements {
        if element.properties.is_empty() || element.count == 0 {
            continue;
        }
        let is_vertex = element.name == "vertex";
        let fixed: Option<u64> = element.properties.iter().try_fold(0u64, |sum, p| match p.kind {
            Kind::Scalar(s) => Some(sum + s.size_bytes() as u64),
            Kind::List { .. } => None,
        });
        let remaining = (data.len() - pos) as u64;
        if let Some(record) = fixed {
            let needed = element.count.saturating_mul(record);
            if needed > remaining {
                return Err(FormatError::Truncated {
                    file: file.to_owned(),
                    got: data.len() as u64,
                    needed: pos as u64 + needed,
                    unit: "bytes".to_owned(),
                    context: format!(" (element {} holds {} x {record} bytes)", element.name, element.count),
                });
            }
            if !is_vertex {
                pos += needed as usize;
                continue;
            }
        }
        if is_vertex {
            // Every vertex takes at least one byte per property: bounds the allocation.
            sink.reserve(element.count.min(remaining / element.properties.len() as u64) as usize);
        }
        for instance in 0..element.count {
            for (index, property) in element.properties.iter().enumerate() {
                let take = |pos: usize, n: u64| -> Result<&[u8], FormatError> {
                    let end = (pos as u64).saturating_add(n);
                    usize::try_from(end).ok().and_then(|end| data.get(pos..end)).ok_or_else(|| {
                        FormatError::Truncated {
                            file: file.to_owned(),
                            got: data.len() as u64,
                            needed: end,
                            unit: "bytes".to_owned(),
                            context: format!(" ({})", location(element, instance, property)),
                        }
                    })
                };
                match property.kind {
                    Kind::Scalar(scalar) => {
                        let bytes = take(pos, scalar.size_bytes() as u64)?;
                        pos += bytes.len();
                        if is_vertex {
                            sink.put(index, scalar, scalar.decode(bytes, big_endian));
                        }
                    }
                    Kind::List { count, item } => {
                        let bytes = take(pos, count.size_bytes() as u64)?;
                        pos += bytes.len();
                        let len = list_len(count, count.decode(bytes, big_endian)).ok_or_else(|| {
                            FormatError::BadValue {
                                file: file.to_owned(),
                                location: location(element, instance, property),
                                problem: "negative list length".to_owned(),
                            }
                        })?;
                        let items = take(pos, len.saturating_mul(item.size_bytes() as u64))?;
                        pos += items.len();
                    }
                }
            }
            if is_vertex {
                sink.finish();
            }
        }
    }
    Ok(())
}

/// Reads the ASCII data of all elements.
fn read_ascii(data: &[u8], elements: &[Element], sink: &mut VertexSink, file: &str) -> Result<(), FormatError> {
    let mut tokens = data.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty());
    for element in elements {
        if element.properties.is_empty() {
            continue;
        }
        let is_vertex = element.name == "vertex";
        if is_vertex {
            let bound = data.len() as u64 / (MIN_ASCII_BYTES_PER_VALUE * element.properties.len()) as u64;
            sink.reserve(element.count.min(bound) as usize);
        }
        for instance in 0..element.count {
            for (index, property) in element.properties.iter().enumerate() {
                let mut next = |scalar: ScalarType| -> Result<u64, FormatError> {
                    let token = tokens.next().ok_or_else(|| FormatError::Truncated {
                        file: file.to_owned(),
                        got: instance,
                        needed: element.count,
                        unit: format!("{} elements", element.name),
                        context: format!(" (at {})", location(element, instance, property)),
                    })?;
                    std::str::from_utf8(token).ok().and_then(|t| scalar.parse_ascii(t)).ok_or_else(|| {
                        FormatError::BadValue {
                            file: file.to_owned(),
                            location: location(element, instance, property),
                            problem: format!(
                                "{} is not a {} value",
                                excerpt(token),
                                scalar_name(scalar).unwrap_or("?")
                            ),
                        }
                    })
                };
                match property.kind {
                    Kind::Scalar(scalar) => {
                        let bits = next(scalar)?;
                        if is_vertex {
                            sink.put(index, scalar, bits);
                        }
                    }
                    Kind::List { count, item } => {
                        let len = list_len(count, next(count)?).ok_or_else(|| FormatError::BadValue {
                            file: file.to_owned(),
                            location: location(element, instance, property),
                            problem: "negative list length".to_owned(),
                        })?;
                        for _ in 0..len {
                            next(item)?;
                        }
                    }
                }
            }
            if is_vertex {
                sink.finish();
            }
        }
    }
    Ok(())
}

/// Encodes the finite points of a cloud and their extra fields as a PLY file.
///
/// `x y z` are written as `float`, then each extra field in its own type (`COUNT c > 1` as `c`
/// properties `name_0`..). Points with a non-finite coordinate are left out, with their extra
/// values. Fails when an extra field does not match the cloud or has a type PLY lacks.
pub fn encode_ply(
    cloud: &PointCloud,
    extras: &[ExtraField],
    encoding: PlyEncoding,
) -> Result<Vec<u8>, EncodeError> {
    let n = cloud.len();
    if n as u64 > MAX_POINTS {
        return Err(EncodeError::TooLarge { problem: format!("{n} points; at most 2^31 are written") });
    }
    validate_extras(extras, n)?;
    let mut names: Vec<String> = vec!["x".into(), "y".into(), "z".into()];
    let mut properties = String::new();
    for f in extras {
        let ty = scalar_name(f.scalar).ok_or_else(|| EncodeError::UnsupportedType {
            name: f.name.clone(),
            format: "PLY",
            scalar: f.scalar.to_string(),
        })?;
        for k in 0..f.count {
            let name = if f.count == 1 { f.name.clone() } else { format!("{}_{k}", f.name) };
            if names.contains(&name) {
                return Err(EncodeError::BadName {
                    name: f.name.clone(),
                    problem: format!("its PLY property {name:?} clashes with another"),
                });
            }
            properties.push_str(&format!("property {ty} {name}\n"));
            names.push(name);
        }
    }
    let finite: Vec<usize> = (0..n).filter(|&i| cloud.points_m[i].is_finite()).collect();
    let format = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
    };
    let header = format!(
        "ply\nformat {format} 1.0\ncomment {WRITER_COMMENT}\nelement vertex {}\nproperty float x\n\
         property float y\nproperty float z\n{properties}end_header\n",
        finite.len()
    );
    let mut out = header.into_bytes();
    match encoding {
        PlyEncoding::Ascii => {
            let values_per_point = 3 + extras.iter().map(|f| f.count).sum::<usize>();
            let mut text = String::with_capacity(ascii_capacity(finite.len(), values_per_point));
            for &p in &finite {
                push_ascii_row(&mut text, cloud.points_m[p], extras, p);
            }
            out.extend_from_slice(text.as_bytes());
        }
        PlyEncoding::BinaryLittleEndian => {
            for &p in &finite {
                for v in cloud.points_m[p].to_array() {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                for f in extras {
                    for &bits in &f.bits[p * f.count..(p + 1) * f.count] {
                        f.scalar.encode_le(bits, &mut out);
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Writes the finite points of a cloud and their extra fields as a PLY file (see
/// [`encode_ply`]).
pub fn write_ply(
    path: &Path,
    cloud: &PointCloud,
    extras: &[ExtraField],
    encoding: PlyEncoding,
) -> Result<(), FormatError> {
    let bytes = encode_ply(cloud, extras, encoding)
        .map_err(|source| FormatError::Encode { file: path.display().to_string(), source })?;
    write_file(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(bytes: &[u8]) -> String {
        parse_ply(bytes, "m.ply").unwrap_err().to_string()
    }

    #[test]
    fn ascii_with_faces_and_lists() {
        let text = "ply\r\nformat ascii 1.0\r\ncomment hi\r\nelement vertex 3\r\nproperty float x\r\n\
                    property double y\r\nproperty float z\r\nproperty list uchar int idx\r\nproperty uchar red\r\n\
                    element face 1\r\nproperty list uchar int vertex_indices\r\nend_header\r\n\
                    0 1 2 2 7 8 255\r\n3 4 5 0 0\r\n6 7 8e-1 1 -3 9\r\n3 0 1 2\r\n";
        let f = parse_ply(text.as_bytes(), "a.ply").unwrap();
        assert_eq!(f.cloud.points_m, vec![Vec3::new(0.0, 1.0, 2.0), Vec3::new(3.0, 4.0, 5.0), Vec3::new(6.0, 7.0, 0.8)]);
        assert_eq!(f.fields.len(), 1);
        assert_eq!(f.fields[0].name, "red");
        assert_eq!(f.fields[0].bits, vec![255, 0, 9]);
    }

    #[test]
    fn big_endian_is_read() {
        let mut bytes = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                          property float z\nproperty short s\nend_header\n"
            .to_vec();
        for v in [1.5f32, -2.0, 3.25] {
            bytes.extend_from_slice(&v.to_be_bytes());
        }
        bytes.extend_from_slice(&(-2i16).to_be_bytes());
        let f = parse_ply(&bytes, "be.ply").unwrap();
        assert_eq!(f.cloud.points_m, vec![Vec3::new(1.5, -2.0, 3.25)]);
        assert_eq!(f.fields[0].value_f64(0, 0), Some(-2.0));
    }

    #[test]
    fn binary_faces_after_vertices_are_walked() {
        let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement face 2\nproperty list uchar uint v\n\
                          element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
            .to_vec();
        bytes.extend_from_slice(&[3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 1, 9, 0, 0, 0]);
        for v in [1.0f32, 2.0, 3.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let f = parse_ply(&bytes, "f.ply").unwrap();
        assert_eq!(f.cloud.points_m, vec![Vec3::new(1.0, 2.0, 3.0)]);
        let cut = err(&bytes[..bytes.len() - 15]);
        assert!(cut.contains("m.ply: data ends after"), "{cut}");
        assert!(cut.contains("element face 1, property v"), "{cut}");
    }

    #[test]
    fn header_errors_name_the_field() {
        let e = err(b"plx\n");
        assert_eq!(e, "m.ply: not a PLY file: first line is \"plx\" instead of \"ply\"");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex many\nend_header\n");
        assert!(e.contains("header field element vertex: \"many\" is not a number"), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n");
        assert!(e.contains("element vertex: no property \"z\""), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty int x\nend_header\n");
        assert!(e.contains("property x: is int"), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nproperty float x\nend_header\n");
        assert!(e.contains("property x: comes before any element"), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n");
        assert!(e.contains("property x: \"half\" is not a PLY type"), "{e}");
        let e = err(b"ply\nformat zip 1.0\n");
        assert!(e.contains("format: \"zip\""), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex 1\n");
        assert!(e.contains("end_header: missing"), "{e}");
        let e = err(b"ply\nelement vertex 1\nend_header\n");
        assert!(e.contains("format: missing"), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nelement face 1\nend_header\n");
        assert!(e.contains("element vertex: missing"), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex 3000000000\nproperty float x\nend_header\n");
        assert!(e.contains("3000000000 vertices"), "{e}");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
                      property float z\nproperty uchar r\nend_header\n1 2 3 4\n1 2 3 400\n");
        assert_eq!(e, "m.ply: element vertex 1, property r: \"400\" is not a uchar value");
        let e = err(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
                      property float z\nend_header\n1 2 3 4 5\n");
        assert!(e.contains("data ends after 1 of 2 vertex elements (at element vertex 1, property z)"), "{e}");
    }

    #[test]
    fn encode_refuses_what_ply_lacks() {
        let cloud = PointCloud::unorganized(vec![Vec3::ONE; 2]);
        let mut wide = ExtraField::from_u32("t", &[1, 2]);
        wide.scalar = ScalarType::U64;
        let e = encode_ply(&cloud, &[wide], PlyEncoding::Ascii).unwrap_err();
        assert!(e.to_string().contains("PLY has no U8 (64-bit unsigned) type"), "{e}");
        let normal = ExtraField { name: "n".into(), scalar: ScalarType::F32, count: 2, bits: vec![0; 4] };
        let clash = ExtraField::from_f32("n_1", &[0.0, 0.0]);
        let e = encode_ply(&cloud, &[normal, clash], PlyEncoding::Ascii).unwrap_err();
        assert!(matches!(e, EncodeError::BadName { .. }), "{e}");
    }
}
