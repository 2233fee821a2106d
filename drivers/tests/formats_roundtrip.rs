//! Writing then reading gives back the same cloud: every PCD encoding, both PLY encodings, through
//! files and in memory, for a real capture and for a synthetic cloud with every kind of extra field.

#![allow(clippy::unwrap_used, reason = "test helpers: a panic is a failed test, as clippy.toml allows in #[test]s")]

use std::path::{Path, PathBuf};

use dorsal_core::rng::SeededRng;
use dorsal_core::{CloudLayout, PointCloud};
use dorsal_drivers::formats::{
    CloudFile, ExtraField, PcdEncoding, PlyEncoding, ScalarKind, ScalarType, encode_pcd, encode_ply, parse_pcd,
    parse_ply, read_cloud, read_pcd, write_pcd, write_ply,
};
use glam::Vec3;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/pcl/milk_cartoon_all_small_clorox.pcd");

const PCD_ENCODINGS: [PcdEncoding; 3] = [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed];
const PLY_ENCODINGS: [PlyEncoding; 2] = [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian];

fn tmp(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("formats_roundtrip");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Same layout, same NaN positions (per coordinate), bit-identical finite coordinates.
fn assert_same_points(a: &PointCloud, b: &PointCloud, what: &str) {
    assert_eq!(a.layout, b.layout, "{what}: layout");
    assert_eq!(a.len(), b.len(), "{what}: length");
    for (i, (p, q)) in a.points_m.iter().zip(&b.points_m).enumerate() {
        for axis in 0..3 {
            let (u, v) = (p[axis], q[axis]);
            if u.is_nan() {
                assert!(v.is_nan(), "{what}: point {i} axis {axis}: NaN became {v}");
            } else {
                assert_eq!(u.to_bits(), v.to_bits(), "{what}: point {i} axis {axis}: {u} became {v}");
            }
        }
    }
}

/// Same fields; bits identical, except that NaN floats only need to stay NaN when `exact_nan` is
/// false (ASCII does not keep NaN payloads).
fn assert_same_extras(a: &[ExtraField], b: &[ExtraField], exact_nan: bool, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: number of extra fields");
    for (f, g) in a.iter().zip(b) {
        assert_eq!((&f.name, f.scalar, f.count), (&g.name, g.scalar, g.count), "{what}");
        assert_eq!(f.bits.len(), g.bits.len(), "{what}: {}", f.name);
        for (i, (&u, &v)) in f.bits.iter().zip(&g.bits).enumerate() {
            let both_nan = f.scalar.kind() == ScalarKind::Float
                && f.scalar.to_f64(u).is_some_and(f64::is_nan)
                && g.scalar.to_f64(v).is_some_and(f64::is_nan);
            if exact_nan || !both_nan {
                assert_eq!(u, v, "{what}: field {} value {i}", f.name);
            }
        }
    }
}

/// An organized 9 x 7 cloud with NaN holes, negative zero, tiny and huge values, and extra fields
/// of every scalar type, COUNT 1 and 3, including a float field holding a NaN colour pattern.
fn synthetic(seed: u64) -> (PointCloud, Vec<ExtraField>) {
    let (w, h) = (9u32, 7u32);
    let n = (w * h) as usize;
    let mut rng = SeededRng::new(seed);
    let mut points = Vec::with_capacity(n);
    for i in 0..n {
        let p = match i % 11 {
            0 => Vec3::NAN,
            1 => Vec3::new(f32::NAN, 0.5, 1.0),
            2 => Vec3::new(-0.0, 1e-30, 3.0e7),
            3 => Vec3::new(f32::from_bits(1), f32::MAX, f32::MIN_POSITIVE),
            _ => Vec3::new(
                rng.uniform_range(-1.0, 1.0) as f32,
                rng.uniform_range(-1.0, 1.0) as f32,
                rng.uniform_range(0.1, 3.0) as f32,
            ),
        };
        points.push(p);
    }
    let cloud = PointCloud::organized(points, w, h).unwrap();
    let mut bits = |scalar: ScalarType, count: usize| -> Vec<u64> {
        (0..n * count)
            .map(|_| {
                let mask = if scalar.size_bytes() == 8 { u64::MAX } else { (1 << (8 * scalar.size_bytes())) - 1 };
                match scalar.kind() {
                    ScalarKind::Float if scalar.size_bytes() == 4 => {
                        u64::from((rng.uniform_range(-10.0, 10.0) as f32).to_bits())
                    }
                    ScalarKind::Float if scalar.size_bytes() == 8 => rng.gaussian().to_bits(),
                    _ => rng.next_u64() & mask,
                }
            })
            .collect()
    };
    let mut extras = vec![
        ExtraField { name: "rgba".into(), scalar: ScalarType::U32, count: 1, bits: bits(ScalarType::U32, 1) },
        ExtraField { name: "normal".into(), scalar: ScalarType::F32, count: 3, bits: bits(ScalarType::F32, 3) },
        ExtraField { name: "curvature".into(), scalar: ScalarType::F64, count: 1, bits: bits(ScalarType::F64, 1) },
        ExtraField { name: "label".into(), scalar: ScalarType::I16, count: 1, bits: bits(ScalarType::I16, 1) },
        ExtraField { name: "ring".into(), scalar: ScalarType::U8, count: 1, bits: bits(ScalarType::U8, 1) },
        ExtraField { name: "flags".into(), scalar: ScalarType::I8, count: 3, bits: bits(ScalarType::I8, 3) },
        ExtraField { name: "id".into(), scalar: ScalarType::I32, count: 1, bits: bits(ScalarType::I32, 1) },
        ExtraField { name: "w".into(), scalar: ScalarType::U16, count: 1, bits: bits(ScalarType::U16, 1) },
    ];
    // PCL packs colour into a float; with alpha 0xff this is a NaN bit pattern.
    let mut rgb = ExtraField::from_f32("rgb", &vec![0.0; n]);
    for (i, b) in rgb.bits.iter_mut().enumerate() {
        *b = u64::from(if i % 2 == 0 { 0xff80_2040u32 | i as u32 } else { 0x0012_3456 + i as u32 });
    }
    extras.push(rgb);
    (cloud, extras)
}

/// The synthetic extras plus the 64-bit and small-float types only PCD can hold.
fn pcd_only_extras(n: usize) -> Vec<ExtraField> {
    vec![
        ExtraField { name: "stamp".into(), scalar: ScalarType::U64, count: 1, bits: (0..n as u64).map(|i| u64::MAX - i).collect() },
        ExtraField { name: "offset".into(), scalar: ScalarType::I64, count: 2, bits: (0..2 * n as u64).map(|i| i.wrapping_neg()).collect() },
        ExtraField {
            name: "half".into(),
            scalar: ScalarType::new(ScalarKind::Float, 2).unwrap(),
            count: 1,
            bits: (0..n as u64).map(|i| i * 977 % 65536).collect(),
        },
    ]
}

#[test]
fn synthetic_pcd_round_trips_in_every_encoding() {
    let (cloud, mut extras) = synthetic(7);
    extras.extend(pcd_only_extras(cloud.len()));
    for encoding in PCD_ENCODINGS {
        let what = format!("{encoding:?}");
        let bytes = encode_pcd(&cloud, &extras, encoding).unwrap();
        let back = parse_pcd(&bytes, "synthetic.pcd").unwrap();
        assert_same_points(&cloud, &back.cloud, &what);
        assert_same_extras(&extras, &back.fields, encoding != PcdEncoding::Ascii, &what);
        // Encoding again gives the same bytes: the writer is deterministic and keeps everything.
        if encoding != PcdEncoding::Ascii {
            assert_eq!(encode_pcd(&back.cloud, &back.fields, encoding).unwrap(), bytes, "{what}");
        }
    }
}

#[test]
fn unorganized_pcd_stays_unorganized() {
    let (cloud, extras) = synthetic(3);
    let flat = PointCloud::unorganized(cloud.points_m.clone());
    for encoding in PCD_ENCODINGS {
        let back = parse_pcd(&encode_pcd(&flat, &extras, encoding).unwrap(), "flat.pcd").unwrap();
        assert_eq!(back.cloud.layout, CloudLayout::Unorganized);
        assert_same_points(&flat, &back.cloud, &format!("{encoding:?}"));
    }
}

#[test]
fn header_is_what_pcl_writes() {
    let (cloud, extras) = synthetic(1);
    let bytes = encode_pcd(&cloud, &extras[..2], PcdEncoding::Binary).unwrap();
    let text = String::from_utf8_lossy(&bytes[..300]);
    let expected = "VERSION 0.7\nFIELDS x y z rgba normal\nSIZE 4 4 4 4 4\nTYPE F F F U F\nCOUNT 1 1 1 1 3\n\
                    WIDTH 9\nHEIGHT 7\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 63\nDATA binary\n";
    assert!(text.contains(expected), "{text}");
    assert_eq!(bytes.len(), text.find("DATA binary\n").unwrap() + 12 + 63 * (12 + 4 + 12));
}

#[test]
fn synthetic_ply_round_trips_finite_points() {
    let (cloud, extras) = synthetic(11);
    let finite: Vec<usize> = (0..cloud.len()).filter(|&i| cloud.points_m[i].is_finite()).collect();
    assert!(finite.len() < cloud.len() && !finite.is_empty());
    let expected_cloud = PointCloud::unorganized(finite.iter().map(|&i| cloud.points_m[i]).collect());
    // PLY has no COUNT: `normal` (COUNT 3) comes back as normal_0, normal_1, normal_2.
    let mut expected_extras = Vec::new();
    for f in &extras {
        for k in 0..f.count {
            let name = if f.count == 1 { f.name.clone() } else { format!("{}_{k}", f.name) };
            let bits = finite.iter().map(|&i| f.bits[i * f.count + k]).collect();
            expected_extras.push(ExtraField { name, scalar: f.scalar, count: 1, bits });
        }
    }
    for encoding in PLY_ENCODINGS {
        let what = format!("{encoding:?}");
        let back = parse_ply(&encode_ply(&cloud, &extras, encoding).unwrap(), "synthetic.ply").unwrap();
        assert_same_points(&expected_cloud, &back.cloud, &what);
        assert_same_extras(&expected_extras, &back.fields, encoding != PlyEncoding::Ascii, &what);
    }
}

#[test]
fn ply_refuses_64_bit_fields() {
    let (cloud, _) = synthetic(2);
    let e = write_ply(&tmp("refused.ply"), &cloud, &pcd_only_extras(cloud.len())[..1], PlyEncoding::Ascii)
        .unwrap_err()
        .to_string();
    assert!(e.contains("refused.ply: cannot encode: extra field \"stamp\": PLY has no U8"), "{e}");
}

fn real_scene() -> CloudFile {
    read_pcd(Path::new(SCENE)).unwrap()
}

#[test]
fn real_capture_round_trips_through_files() {
    let original = real_scene();
    for encoding in PCD_ENCODINGS {
        let path = tmp(&format!("scene_{encoding:?}.pcd"));
        write_pcd(&path, &original.cloud, &original.fields, encoding).unwrap();
        let back = read_cloud(&path).unwrap();
        let what = format!("{encoding:?}");
        assert_eq!(back.cloud.layout, CloudLayout::Organized { width: 640, height: 480 }, "{what}");
        assert_eq!(back.cloud.finite_count(), 241_407, "{what}");
        assert_same_points(&original.cloud, &back.cloud, &what);
        assert_same_extras(&original.fields, &back.fields, true, &what);
    }
    for encoding in PLY_ENCODINGS {
        let path = tmp(&format!("scene_{encoding:?}.ply"));
        write_ply(&path, &original.cloud, &original.fields, encoding).unwrap();
        let back = read_cloud(&path).unwrap();
        let what = format!("{encoding:?}");
        assert_eq!(back.cloud.layout, CloudLayout::Unorganized, "{what}");
        assert_eq!(back.cloud.len(), 241_407, "{what}");
        let finite: Vec<usize> =
            (0..original.cloud.len()).filter(|&i| original.cloud.points_m[i].is_finite()).collect();
        for (j, &i) in finite.iter().enumerate() {
            assert_eq!(back.cloud.points_m[j].to_array().map(f32::to_bits), original.cloud.points_m[i].to_array().map(f32::to_bits));
        }
        let rgba = back.field("rgba").unwrap();
        let original_rgba = original.field("rgba").unwrap();
        assert!(finite.iter().enumerate().all(|(j, &i)| rgba.bits[j] == original_rgba.bits[i]), "{what}");
    }
}

#[test]
fn compressed_rewrite_of_real_capture_is_not_larger_than_pcl() {
    // Our LZF should match PCL's on the same data (within 5 %): a weak compressor would make
    // recordings much bigger.
    let original = real_scene();
    let ours = encode_pcd(&original.cloud, &original.fields, PcdEncoding::BinaryCompressed).unwrap();
    let theirs = std::fs::metadata(SCENE).unwrap().len() as f64;
    assert!((ours.len() as f64) < theirs * 1.05, "{} vs {theirs}", ours.len());
}
