//! Broken files give errors that name the file and the exact problem: truncation at several
//! offsets, wrong counts, garbage headers, corrupt LZF streams, absurd sizes, IO failures.

#![allow(clippy::unwrap_used, reason = "test helpers: a panic is a failed test, as clippy.toml allows in #[test]s")]

use std::path::Path;

use dorsal_core::PointCloud;
use dorsal_drivers::formats::{
    ExtraField, FormatError, PcdEncoding, PlyEncoding, encode_pcd, encode_ply, parse_pcd, parse_ply, read_cloud,
    read_pcd, write_pcd,
};
use glam::Vec3;

const MILK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pcl/milk.pcd");
const CYLINDER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/synthetic/cyl53x132_z250.pcd");

/// Byte offset where the data of a PCD file starts.
fn data_start(bytes: &[u8]) -> usize {
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(2000)]).into_owned();
    let data = text.find("\nDATA ").unwrap();
    data + text[data + 1..].find('\n').unwrap() + 2
}

fn pcd_err(bytes: &[u8], name: &str) -> String {
    let e = parse_pcd(bytes, name).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{name}: ")), "error does not name the file: {e}");
    e
}

fn ply_err(bytes: &[u8], name: &str) -> String {
    let e = parse_ply(bytes, name).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{name}: ")), "error does not name the file: {e}");
    e
}

fn small_cloud() -> (PointCloud, Vec<ExtraField>) {
    let points: Vec<Vec3> = (0..12).map(|i| Vec3::new(i as f32 * 0.25, -(i as f32), 1.0 + i as f32)).collect();
    let rgba = ExtraField::from_u32("rgba", &(0..12).map(|i| 0xff00_0000 | (i * 77)).collect::<Vec<_>>());
    (PointCloud::organized(points, 4, 3).unwrap(), vec![rgba])
}

#[test]
fn truncated_compressed_capture() {
    let bytes = std::fs::read(MILK).unwrap();
    let start = data_start(&bytes);
    // Inside the header: the DATA line is never reached; a cut inside a line leaves a bad keyword.
    let width_line = bytes.windows(7).position(|w| w == b"\nWIDTH ").unwrap() + 1;
    let e = pcd_err(&bytes[..width_line], "milk.pcd");
    assert_eq!(e, "milk.pcd: header field DATA: missing (the header ends without a DATA line)");
    let e = pcd_err(&bytes[..width_line + 3], "milk.pcd");
    assert_eq!(e, "milk.pcd: header field WID: unknown header line");
    // Right after the header: the two size words are missing.
    let e = pcd_err(&bytes[..start], "milk.pcd");
    assert_eq!(e, "milk.pcd: data ends after 0 of 8 bytes (the two size words)");
    let e = pcd_err(&bytes[..start + 5], "milk.pcd");
    assert_eq!(e, "milk.pcd: data ends after 5 of 8 bytes (the two size words)");
    // Inside the LZF stream, at several places. (PCL left 3913 bytes after the stream in this
    // file; they are ignored.)
    let compressed = u32::from_le_bytes(bytes[start..start + 4].try_into().unwrap()) as usize;
    let total = 8 + compressed;
    assert!(start + total < bytes.len());
    for cut in [start + 8, start + 100, start + total / 2, start + total - 1] {
        let e = pcd_err(&bytes[..cut], "milk.pcd");
        assert_eq!(e, format!("milk.pcd: data ends after {} of {total} bytes", cut - start));
    }
}

#[test]
fn truncated_binary_capture() {
    let bytes = std::fs::read(CYLINDER).unwrap();
    let start = data_start(&bytes);
    let needed = 640 * 480 * 12;
    for cut in [start, start + 1, start + 1234, start + needed - 1] {
        let e = pcd_err(&bytes[..cut], "cyl53x132_z250.pcd");
        assert_eq!(e, format!("cyl53x132_z250.pcd: data ends after {} of {needed} bytes", cut - start));
    }
}

#[test]
fn truncated_ascii_and_ply() {
    let (cloud, extras) = small_cloud();
    let ascii = encode_pcd(&cloud, &extras, PcdEncoding::Ascii).unwrap();
    let start = data_start(&ascii);
    // Cut after the fifth line of data.
    let cut = start + ascii[start..].iter().enumerate().filter(|&(_, &b)| b == b'\n').nth(4).unwrap().0 + 1;
    let e = pcd_err(&ascii[..cut], "small.pcd");
    assert_eq!(e, "small.pcd: data ends after 5 of 12 points");
    // A cut inside a line leaves a short line.
    let e = pcd_err(&ascii[..cut + 3], "small.pcd");
    assert!(e.contains("small.pcd: line 17: expected 4 values, found"), "{e}");

    let binary = encode_ply(&cloud, &extras, PlyEncoding::BinaryLittleEndian).unwrap();
    let header = binary.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    for cut in [header, header + 7, binary.len() - 1] {
        let e = ply_err(&binary[..cut], "small.ply");
        assert_eq!(
            e,
            format!(
                "small.ply: data ends after {} of {} bytes (element vertex holds 12 x 16 bytes)",
                cut - header,
                12 * 16
            )
        );
    }
    let ascii = encode_ply(&cloud, &extras, PlyEncoding::Ascii).unwrap();
    let text = String::from_utf8(ascii).unwrap();
    let cut = text.rfind('\n').unwrap();
    let cut = text[..cut].rfind('\n').unwrap() + 1;
    let e = ply_err(&text.as_bytes()[..cut], "small.ply");
    assert_eq!(e, "small.ply: data ends after 11 of 12 vertex elements (at element vertex 11, property x)");
}

#[test]
fn wrong_counts() {
    let (cloud, extras) = small_cloud();
    let good = String::from_utf8(encode_pcd(&cloud, &extras, PcdEncoding::Ascii).unwrap()).unwrap();
    let e = pcd_err(good.replace("POINTS 12", "POINTS 100").as_bytes(), "counts.pcd");
    assert_eq!(e, "counts.pcd: POINTS 100 but WIDTH*HEIGHT = 12");
    let e = pcd_err(good.replace("SIZE 4 4 4 4", "SIZE 4 4 4").as_bytes(), "counts.pcd");
    assert_eq!(e, "counts.pcd: header field SIZE: 3 values for 4 FIELDS");
    let e = pcd_err(good.replace("COUNT 1 1 1 1", "COUNT 1 1 1 2").as_bytes(), "counts.pcd");
    assert!(e.contains("counts.pcd: line 12: expected 5 values, found 4"), "{e}");
    let e = pcd_err(good.replace("WIDTH 4", "WIDTH abc").as_bytes(), "counts.pcd");
    assert_eq!(e, "counts.pcd: header field WIDTH: \"abc\" is not a number");
    let e = pcd_err(good.replace("HEIGHT 3", "HEIGHT 3.5").as_bytes(), "counts.pcd");
    assert!(e.contains("header field HEIGHT: \"3.5\" is not a whole number"), "{e}");

    // The binary size words disagree with the header.
    let mut compressed = encode_pcd(&cloud, &extras, PcdEncoding::BinaryCompressed).unwrap();
    let start = data_start(&compressed);
    compressed[start + 4] ^= 1;
    let e = pcd_err(&compressed, "counts.pcd");
    assert!(e.contains("counts.pcd: binary_compressed uncompressed size is 193 bytes but POINTS 12"), "{e}");

    let ply = String::from_utf8(encode_ply(&cloud, &extras, PlyEncoding::Ascii).unwrap()).unwrap();
    let e = ply_err(ply.replace("element vertex 12", "element vertex 13").as_bytes(), "counts.ply");
    assert!(e.contains("data ends after 12 of 13 vertex elements"), "{e}");
    let e = ply_err(ply.replace("element vertex 12", "element vertex -1").as_bytes(), "counts.ply");
    assert!(e.contains("header field element vertex: \"-1\" is not a number"), "{e}");
}

#[test]
fn garbage_headers() {
    let e = pcd_err(b"", "empty.pcd");
    assert_eq!(e, "empty.pcd: not a PCD file: no header");
    let e = pcd_err(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR", "image.pcd");
    assert!(e.contains("image.pcd: not a PCD file: header line 1 is not text"), "{e}");
    let e = pcd_err(b"<html><body>404</body></html>\n", "page.pcd");
    assert!(e.contains("page.pcd: not a PCD file: line 1 starts with \"<html><body>404</body></html>\""), "{e}");
    let e = pcd_err(b"# only comments\n# and more\n", "comments.pcd");
    assert_eq!(e, "comments.pcd: not a PCD file: no header");
    let e = pcd_err(b"VERSION 9\n", "future.pcd");
    assert!(e.contains("header field VERSION: \"9\" is not a supported version"), "{e}");
    let e = pcd_err(b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nDATA ascii\n", "nodata.pcd");
    assert_eq!(e, "nodata.pcd: data ends after 0 of 1 points");
    let e = ply_err(b"", "empty.ply");
    assert_eq!(e, "empty.ply: not a PLY file: the file is empty");
    let e = ply_err(b"VERSION 0.7\n", "pcd.ply");
    assert_eq!(e, "pcd.ply: not a PLY file: first line is \"VERSION 0.7\" instead of \"ply\"");
    let e = ply_err(b"ply\nformat ascii 1.0\nvertex 3\nend_header\n", "odd.ply");
    assert_eq!(e, "odd.ply: header field vertex: unknown header line");
}

#[test]
fn bad_lzf_streams_give_the_offset() {
    let bytes = std::fs::read(MILK).unwrap();
    let start = data_start(&bytes);
    // The first token must be a literal; make it a back reference into nothing.
    let mut bad = bytes.clone();
    bad[start + 8] = 0x20;
    let e = pcd_err(&bad, "milk.pcd");
    assert_eq!(
        e,
        format!(
            "milk.pcd: bad LZF data at file byte {}: back reference at stream offset 0 reaches {} bytes back \
             but only 0 bytes have been decoded",
            start + 8,
            usize::from(bad[start + 9]) + 1
        )
    );
    // A huge literal-run length late in the stream overruns the announced size or the stream.
    let mut bad = bytes.clone();
    let compressed = u32::from_le_bytes(bytes[start..start + 4].try_into().unwrap()) as usize;
    let end = start + 8 + compressed;
    for b in &mut bad[end - 40..end] {
        *b = 0x1f;
    }
    let e = pcd_err(&bad, "milk.pcd");
    assert!(e.starts_with("milk.pcd: bad LZF data at file byte "), "{e}");
    let offset: usize = e["milk.pcd: bad LZF data at file byte ".len()..].split(':').next().unwrap().parse().unwrap();
    assert!(offset >= start + 8 && offset < bytes.len(), "{offset}");
    assert!(e.contains("stream offset"), "{e}");

    // A compressed size far too small for the announced data.
    let (cloud, extras) = small_cloud();
    let mut tiny = encode_pcd(&cloud, &extras, PcdEncoding::BinaryCompressed).unwrap();
    let start = data_start(&tiny);
    tiny[start..start + 4].copy_from_slice(&1u32.to_le_bytes());
    let e = pcd_err(&tiny, "tiny.pcd");
    assert!(e.contains("tiny.pcd: binary_compressed: 1 LZF bytes cannot decode to 192 bytes"), "{e}");
}

#[test]
fn absurd_sizes_are_refused_before_allocating() {
    let head = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n";
    let e = pcd_err(format!("{head}WIDTH 65536\nHEIGHT 32769\nDATA binary\n").as_bytes(), "huge.pcd");
    assert_eq!(e, "huge.pcd: header announces 2147549184 points; more than 2^31 are refused");
    // Within the limit, but the data is not there: refused from the file size, nothing allocated.
    let e = pcd_err(format!("{head}WIDTH 2147483648\nHEIGHT 1\nDATA binary\n").as_bytes(), "big.pcd");
    assert_eq!(e, "big.pcd: data ends after 0 of 25769803776 bytes");
    let e = pcd_err(format!("{head}POINTS 2000000000\nDATA ascii\n1 2 3\n").as_bytes(), "big.pcd");
    assert_eq!(e, "big.pcd: data ends after 1 of 2000000000 points");
    // 300 million points of 12 bytes fit the u32 size word, but not in 10 LZF bytes.
    let mut compressed = format!("{head}POINTS 300000000\nDATA binary_compressed\n").into_bytes();
    compressed.extend_from_slice(&10u32.to_le_bytes());
    compressed.extend_from_slice(&3_600_000_000u32.to_le_bytes());
    compressed.extend_from_slice(&[0; 10]);
    let e = pcd_err(&compressed, "big.pcd");
    assert!(e.contains("10 LZF bytes cannot decode to 3600000000 bytes"), "{e}");
    let e = pcd_err(
        b"FIELDS x y z h\nSIZE 4 4 4 8\nTYPE F F F U\nCOUNT 1 1 1 4611686018427387904\nPOINTS 2\nDATA binary\n",
        "count.pcd",
    );
    assert!(e.contains("count.pcd: header field COUNT"), "{e}");
    let e = pcd_err(
        b"FIELDS x y z h\nSIZE 4 4 4 8\nTYPE F F F U\nCOUNT 1 1 1 100000000000\nPOINTS 2\nDATA ascii\n1 2 3 4\n",
        "count.pcd",
    );
    assert!(e.contains("count.pcd: line 7: expected 100000000003 values, found 4"), "{e}");

    let ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\nproperty float x\n\
                property float y\nproperty float z\nend_header\n";
    let e = ply_err(ply, "big.ply");
    assert!(e.contains("data ends after 0 of 24000000000 bytes"), "{e}");
    let ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                property float z\nelement face 1\nproperty list uint uint v\nend_header\n\
                \0\0\0\0\0\0\0\0\0\0\0\0\xff\xff\xff\xff";
    let e = ply_err(ply, "list.ply");
    assert!(e.contains("data ends after 16 of 17179869196 bytes (element face 0, property v)"), "{e}");
    let ply = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
                element face 1\nproperty list int int v\nend_header\n1 2 3 -4\n";
    let e = ply_err(ply, "list.ply");
    assert_eq!(e, "list.ply: element face 0, property v: negative list length");
}

#[test]
fn io_errors_name_the_path() {
    let missing = Path::new(env!("CARGO_TARGET_TMPDIR")).join("no_such_dir/nothing.pcd");
    let e = read_pcd(&missing).unwrap_err();
    assert!(matches!(e, FormatError::Io { .. }));
    let text = e.to_string();
    assert!(text.contains("no_such_dir/nothing.pcd: cannot read:"), "{text}");
    let e = read_cloud(&missing.with_extension("ply")).unwrap_err().to_string();
    assert!(e.contains("nothing.ply: cannot read:"), "{e}");
    let (cloud, extras) = small_cloud();
    let e = write_pcd(&missing, &cloud, &extras, PcdEncoding::Binary).unwrap_err().to_string();
    assert!(e.contains("nothing.pcd: cannot write:"), "{e}");
}
