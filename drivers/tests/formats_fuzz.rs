//! Property tests: no input makes a reader panic (random bytes, random truncations and random
//! single-byte corruptions of valid files in every encoding), and LZF round-trips any data.

#![allow(clippy::unwrap_used, reason = "test helpers: a panic is a failed test, as clippy.toml allows in #[test]s")]

use dorsal_core::PointCloud;
use dorsal_drivers::formats::lzf::{MAX_EXPANSION, compress, decompress};
use dorsal_drivers::formats::{
    ExtraField, PcdEncoding, PlyEncoding, ScalarType, encode_pcd, encode_ply, parse_pcd, parse_ply,
};
use glam::Vec3;
use proptest::prelude::*;

/// A small organized cloud with NaN holes and three extra fields, encoded in all five ways.
fn valid_files() -> Vec<(&'static str, Vec<u8>, bool)> {
    let points: Vec<Vec3> = (0..24)
        .map(|i| if i % 5 == 0 { Vec3::NAN } else { Vec3::new(i as f32 * 0.1, 1.0 - i as f32, 0.5 + i as f32) })
        .collect();
    let cloud = PointCloud::organized(points, 6, 4).unwrap();
    let extras = vec![
        ExtraField::from_u32("rgba", &(0..24).map(|i| i * 0x0101_0101).collect::<Vec<_>>()),
        ExtraField { name: "normal".into(), scalar: ScalarType::F32, count: 3, bits: (0..72).map(|i| u64::from((i as f32).to_bits())).collect() },
        ExtraField { name: "label".into(), scalar: ScalarType::I16, count: 1, bits: (0..24).map(|i| i * 1000 % 65536).collect() },
    ];
    // (name, bytes, every truncation must fail)
    vec![
        ("a.pcd", encode_pcd(&cloud, &extras, PcdEncoding::Ascii).unwrap(), false),
        ("b.pcd", encode_pcd(&cloud, &extras, PcdEncoding::Binary).unwrap(), true),
        ("c.pcd", encode_pcd(&cloud, &extras, PcdEncoding::BinaryCompressed).unwrap(), true),
        ("a.ply", encode_ply(&cloud, &extras, PlyEncoding::Ascii).unwrap(), false),
        ("b.ply", encode_ply(&cloud, &extras, PlyEncoding::BinaryLittleEndian).unwrap(), true),
    ]
}

/// Parses with the reader the name asks for; an error must name the file.
fn parse(name: &str, bytes: &[u8]) -> Result<usize, String> {
    let result = if name.ends_with(".pcd") { parse_pcd(bytes, name) } else { parse_ply(bytes, name) };
    match result {
        Ok(f) => {
            assert!(f.fields.iter().all(|x| x.bits.len() == f.cloud.len() * x.count));
            Ok(f.cloud.len())
        }
        Err(e) => {
            let text = e.to_string();
            assert!(text.starts_with(&format!("{name}: ")), "{text}");
            Err(text)
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
        let _ = parse("r.pcd", &bytes);
        let _ = parse("r.ply", &bytes);
    }

    #[test]
    fn random_data_after_a_valid_header_never_panics(
        which in 0usize..5,
        tail in proptest::collection::vec(any::<u8>(), 0..600),
    ) {
        let files = valid_files();
        let (name, bytes, _) = &files[which];
        let header_end = bytes.windows(5).position(|w| w == b"DATA ").map(|p| p + 5)
            .or_else(|| bytes.windows(11).position(|w| w == b"end_header\n").map(|p| p + 11))
            .unwrap();
        let header_end = header_end + bytes[header_end..].iter().position(|&b| b == b'\n').unwrap_or(0) + 1;
        let mut mixed = bytes[..header_end.min(bytes.len())].to_vec();
        mixed.extend_from_slice(&tail);
        let _ = parse(name, &mixed);
    }

    #[test]
    fn truncations_never_panic(which in 0usize..5, fraction in 0.0f64..1.0) {
        let files = valid_files();
        let (name, bytes, must_fail) = &files[which];
        let cut = (bytes.len() as f64 * fraction) as usize;
        let result = parse(name, &bytes[..cut]);
        if *must_fail {
            prop_assert!(result.is_err(), "{name} cut at {cut} of {} parsed", bytes.len());
        }
    }

    #[test]
    fn single_byte_corruptions_never_panic(which in 0usize..5, position in 0.0f64..1.0, value in any::<u8>()) {
        let files = valid_files();
        let (name, bytes, _) = &files[which];
        let mut bad = bytes.clone();
        let at = ((bytes.len() as f64 * position) as usize).min(bytes.len() - 1);
        bad[at] = value;
        if let Ok(n) = parse(name, &bad) {
            // A corruption that still parses changes values, never the number of points.
            prop_assert!(n == 24 || name.ends_with(".ply"), "{name}: {n} points");
        }
    }

    #[test]
    fn lzf_round_trips_random_data(data in proptest::collection::vec(any::<u8>(), 0..20_000)) {
        let packed = compress(&data);
        prop_assert!(packed.len() <= data.len() + data.len().div_ceil(32));
        prop_assert_eq!(decompress(&packed, data.len()).unwrap(), data);
    }

    #[test]
    fn lzf_round_trips_repetitive_data(
        pieces in proptest::collection::vec((proptest::collection::vec(0u8..4, 1..40), 1usize..400), 1..30),
    ) {
        // Short patterns from a 4-letter alphabet, each repeated many times: long and overlapping
        // back references, matches at the window edge, runs longer than 264 bytes.
        let data: Vec<u8> = pieces.iter().flat_map(|(p, times)| p.iter().copied().cycle().take(p.len() * times)).collect();
        let packed = compress(&data);
        if data.len() > 1000 {
            prop_assert!(packed.len() * 2 < data.len(), "{} -> {}", data.len(), packed.len());
        }
        prop_assert_eq!(decompress(&packed, data.len()).unwrap(), data);
    }

    #[test]
    fn lzf_decoder_never_panics(stream in proptest::collection::vec(any::<u8>(), 0..3000), len in 0usize..20_000) {
        if let Ok(out) = decompress(&stream, len) {
            prop_assert_eq!(out.len(), len);
            prop_assert!(len <= stream.len() * MAX_EXPANSION);
        }
    }

    #[test]
    fn lzf_decoder_survives_corrupted_streams(
        data in proptest::collection::vec(0u8..3, 100..3000),
        position in 0.0f64..1.0,
        value in any::<u8>(),
    ) {
        let mut packed = compress(&data);
        let at = ((packed.len() as f64 * position) as usize).min(packed.len() - 1);
        packed[at] = value;
        if let Err(e) = decompress(&packed, data.len()) {
            prop_assert!(e.offset() <= packed.len());
        }
    }
}
