//! Shared helpers of the recording tests: temporary paths, a synthetic depth stream with the
//! D435's noise and artefacts (facts.md), and the other 100 Hz streams.

#![allow(dead_code, reason = "each test file uses a different subset")]

use std::path::PathBuf;

use dorsal_core::camera::Intrinsics;
use dorsal_core::depth::DepthFrame;
use dorsal_core::hand::{GraspType, HandState, VelocityCommand};
use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::EmgRecord;

/// A fresh path in the temporary directory, unique per process and name.
pub fn temp_path(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dorsal-recording-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(format!("{name}.mcap"));
    let _ = std::fs::remove_file(&p);
    p
}

/// Frame period at 90 fps, ns.
pub const DEPTH_PERIOD_NS: u64 = 11_111_111;
/// 100 Hz, ns.
pub const HAND_PERIOD_NS: u64 = 10_000_000;

/// A 424 x 240 frame of a table 350 mm away, tilted, with a can on it that moves a little with
/// `phase`: 1 mm quantisation, depth noise RMS = Z^2 s / (f B) with s = 0.08 and B = 50.03 mm
/// (Intel tuning guide, facts.md), the no-depth band of f B / Z pixels on the left edge, and
/// 1 % random holes.
pub fn synthetic_depth(rng: &mut SeededRng, index: u64, timestamp: Timestamp) -> DepthFrame {
    let k = Intrinsics::D435_424X240;
    let (w, h) = (k.width_px as usize, k.height_px as usize);
    let phase = index as f64 * 0.05;
    let can_u = 212.0 + 25.0 * phase.sin();
    let can_r_px = 45.0;
    let mut z16 = vec![0u16; w * h];
    for v in 0..h {
        for u in 0..w {
            let table_mm = 350.0 + 0.6 * (v as f64 - 120.0);
            let du = u as f64 - can_u;
            let dv = v as f64 - 110.0;
            let mut z_mm = table_mm;
            if du.abs() < can_r_px && dv.abs() < 70.0 {
                // A cylinder of radius 35 mm at 220 mm, axis vertical in the image.
                let x = du / can_r_px;
                z_mm = 220.0 - 35.0 * (1.0 - x * x).sqrt();
            }
            let band_px = k.fx_px as f64 * 50.03 / z_mm;
            if (u as f64) < band_px || rng.chance(0.01) {
                continue;
            }
            let rms_mm = z_mm * z_mm * 0.08 / (k.fx_px as f64 * 50.03);
            z16[v * w + u] = (z_mm + rms_mm * rng.gaussian()).round().clamp(1.0, 65535.0) as u16;
        }
    }
    DepthFrame::new(k, z16, DepthFrame::D435_DEPTH_UNIT_M, timestamp, index).expect("valid frame")
}

/// A plausible hand state at step `i` of 100 Hz.
pub fn hand_state(i: u64) -> HandState {
    let s = i as f32 * 0.01;
    HandState {
        timestamp: Timestamp::from_ns(i * HAND_PERIOD_NS),
        wrist_rad: 0.8 * s.sin(),
        aperture_mm: 60.0 + 30.0 * (0.5 * s).cos(),
        grasp_type: if (i / 300).is_multiple_of(2) { GraspType::Palmar } else { GraspType::Lateral },
        thumb_in_transition: i % 300 < 10,
        grip_force_n: if i % 500 > 400 { 12.5 } else { 0.0 },
        main_drive_raw: (160 + i % 96) as u8,
        emg_counts: [(i % 857) as u16, (3 * i % 857) as u16, 0, 0, 0, 0, 0, 0],
    }
}

/// An EMG sample at step `i` of 100 Hz.
pub fn emg(i: u64) -> EmgRecord {
    EmgRecord {
        timestamp: Timestamp::from_ns(i * HAND_PERIOD_NS),
        counts: [(i * 7 % 857) as u16, (i * 13 % 857) as u16],
        normalised: (i > 3).then(|| [(i % 100) as f32 / 100.0, ((i + 50) % 100) as f32 / 100.0]),
    }
}

/// A command at step `i` of 100 Hz.
pub fn command(i: u64) -> VelocityCommand {
    let a = (i % 10) as f32 / 10.0;
    VelocityCommand::from_channels(
        Timestamp::from_ns(i * HAND_PERIOD_NS),
        [a, 0.0, 0.0, 1.0 - a, 0.5, 0.0, 0.0, 0.0],
    )
}
