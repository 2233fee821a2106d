//! Errors of the point-cloud readers and writers.
//!
//! [`FormatError`] is what reading and writing files return; its `Display` always starts with the
//! file (the path given, or the name given to `parse_*`) and then says what is wrong: which header
//! field, which line and field of ASCII data, how many bytes were expected, where an LZF stream
//! went wrong. [`EncodeError`] is what in-memory encoding returns (there is no file yet); writing
//! wraps it into [`FormatError::Encode`] with the path.

use thiserror::Error;

use super::lzf::LzfError;

/// Why a point-cloud file could not be read or written.
#[derive(Debug, Error)]
pub enum FormatError {
    /// The operating system refused to read or write the file.
    #[error("{file}: {action}: {source}")]
    Io {
        /// The path.
        file: String,
        /// "cannot read" or "cannot write".
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file extension is neither `.pcd` nor `.ply`.
    #[error("{file}: unknown point-cloud file extension {extension:?} (expected .pcd or .ply)")]
    UnknownExtension {
        /// The path.
        file: String,
        /// The extension found (empty when there is none).
        extension: String,
    },
    /// The file does not start like the format it was read as.
    #[error("{file}: not a {format} file: {problem}")]
    NotThisFormat {
        /// The file.
        file: String,
        /// "PCD" or "PLY".
        format: &'static str,
        /// What was found instead.
        problem: String,
    },
    /// A header field (line) is missing, repeated, malformed or unsupported.
    #[error("{file}: header field {field}: {problem}")]
    Header {
        /// The file.
        file: String,
        /// The field, e.g. `WIDTH`, `TYPE`, `element vertex`, `property x`.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// PCD `POINTS` disagrees with `WIDTH * HEIGHT`.
    #[error("{file}: POINTS {points} but WIDTH*HEIGHT = {product}")]
    PointCountMismatch {
        /// The file.
        file: String,
        /// The `POINTS` value.
        points: u64,
        /// `WIDTH * HEIGHT`.
        product: u64,
    },
    /// The header asks for more points, or more bytes, than are accepted.
    #[error("{file}: {problem}")]
    TooLarge {
        /// The file.
        file: String,
        /// Which size and the limit.
        problem: String,
    },
    /// The data ends before everything the header announces was read.
    #[error("{file}: data ends after {got} of {needed} {unit}{context}")]
    Truncated {
        /// The file.
        file: String,
        /// Units present.
        got: u64,
        /// Units needed (or at least needed, for variable-length PLY elements).
        needed: u64,
        /// "bytes", "points", "vertex elements", ...
        unit: String,
        /// Extra location, e.g. " (element face 3, property vertex_indices)", or empty.
        context: String,
    },
    /// A value in the data cannot be parsed or is out of range.
    #[error("{file}: {location}: {problem}")]
    BadValue {
        /// The file.
        file: String,
        /// Where: e.g. "line 14, field rgba" or "element vertex 3, property red".
        location: String,
        /// What is wrong.
        problem: String,
    },
    /// Data sizes that disagree with each other (e.g. the `binary_compressed` size words).
    #[error("{file}: {problem}")]
    Inconsistent {
        /// The file.
        file: String,
        /// What disagrees.
        problem: String,
    },
    /// The `binary_compressed` LZF stream is corrupt.
    #[error("{file}: bad LZF data at file byte {file_offset}: {source}")]
    Lzf {
        /// The file.
        file: String,
        /// Byte offset in the file of the bad token (stream offset plus where the stream starts).
        file_offset: u64,
        /// The decoder's error, with the stream offset.
        source: LzfError,
    },
    /// The cloud and extra fields given to a writer cannot be written.
    #[error("{file}: cannot encode: {source}")]
    Encode {
        /// The path being written.
        file: String,
        /// What is wrong with the data.
        source: EncodeError,
    },
}

/// Why a cloud and its extra fields cannot be encoded (in memory, before any file exists).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EncodeError {
    /// An extra field has the wrong number of values.
    #[error("extra field {name:?} has {got} values but {points} points x COUNT {count} = {expected}")]
    ExtraLength {
        /// Field name.
        name: String,
        /// Values present.
        got: usize,
        /// Points in the cloud (PLY: finite points are selected later, the length is checked
        /// against all points).
        points: usize,
        /// Elements per point.
        count: usize,
        /// `points * count`.
        expected: usize,
    },
    /// An extra field name is empty, has whitespace or non-ASCII characters, or clashes.
    #[error("extra field {name:?}: {problem}")]
    BadName {
        /// Field name.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// An extra field's COUNT is 0.
    #[error("extra field {name:?}: COUNT must be at least 1")]
    ZeroCount {
        /// Field name.
        name: String,
    },
    /// A stored bit pattern does not fit the field's scalar size.
    #[error("extra field {name:?}: value {index} has bits {bits:#x}, wider than its {size_bytes} byte(s)")]
    ValueTooWide {
        /// Field name.
        name: String,
        /// Index into the field's values.
        index: usize,
        /// The bits.
        bits: u64,
        /// The scalar size.
        size_bytes: usize,
    },
    /// The format cannot hold this scalar type.
    #[error("extra field {name:?}: {format} has no {scalar} type")]
    UnsupportedType {
        /// Field name.
        name: String,
        /// "PLY".
        format: &'static str,
        /// The type, e.g. "U8 (64-bit unsigned)".
        scalar: String,
    },
    /// An organized cloud whose grid does not match its length.
    #[error("organized cloud is {width}x{height} but holds {len} points")]
    BadGrid {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Points held.
        len: usize,
    },
    /// Too many points or bytes for the format.
    #[error("{problem}")]
    TooLarge {
        /// Which size and the limit.
        problem: String,
    },
}
