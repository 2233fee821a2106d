//! Scripted users and the keyboard drive.

use dorsal_core::time::Timestamp;
use dorsal_drivers::emg::user::CO_CONTRACTION_LEVEL;
use dorsal_drivers::emg::{
    EmgActivation, EmgError, HeldKeys, KeyDrive, KeyDriveParams, ScriptedUser, ScriptedUserParams, Segment,
};

fn at(secs: f64) -> Timestamp {
    Timestamp::from_secs(secs)
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-5
}

#[test]
fn segments_ramp_in_and_out() {
    let user = ScriptedUser::new(
        ScriptedUserParams::default(),
        vec![Segment::extension_burst(1.0, 0.5, 0.8), Segment::flexion(2.0, 1.0, 0.4)],
    )
    .unwrap();
    assert_eq!(user.activation_at(at(0.5)), EmgActivation::REST);
    let rising = user.activation_at(at(1.01));
    assert!(close(rising.extensor, 0.8 * 0.01 / 0.05) && rising.flexor == 0.0, "{rising:?}");
    let plateau = user.activation_at(at(1.25));
    assert!(close(plateau.extensor, 0.8) && plateau.flexor == 0.0);
    let falling = user.activation_at(at(1.49));
    assert!(close(falling.extensor, 0.8 * 0.01 / 0.05));
    assert_eq!(user.activation_at(at(1.7)), EmgActivation::REST);
    let f = user.activation_at(at(2.5));
    assert!(close(f.flexor, 0.4) && f.extensor == 0.0);
    assert!((user.end_secs() - 3.0).abs() < 1e-12);
}

#[test]
fn overlapping_segments_take_the_larger_activation_per_channel() {
    let user = ScriptedUser::new(
        ScriptedUserParams { ramp_secs: 0.0 },
        vec![
            Segment::co_contraction(0.0, 1.0),
            Segment::flexion(0.5, 1.0, 0.9),
            Segment::extension_burst(0.5, 0.2, 0.1),
        ],
    )
    .unwrap();
    let a = user.activation_at(at(0.6));
    assert!(close(a.flexor, 0.9) && close(a.extensor, CO_CONTRACTION_LEVEL), "{a:?}");
    let b = user.activation_at(at(0.2));
    assert!(close(b.flexor, CO_CONTRACTION_LEVEL) && close(b.extensor, CO_CONTRACTION_LEVEL));
}

#[test]
fn malformed_scripts_name_the_segment() {
    let cases = [
        (
            vec![Segment::flexion(0.0, 1.0, 0.5), Segment::flexion(2.0, -1.0, 0.5)],
            1,
            "end must come after start",
        ),
        (vec![Segment::flexion(f64::NAN, 1.0, 0.5)], 0, "times must be finite"),
        (
            vec![Segment::new(0.0, 1.0, EmgActivation { flexor: 1.5, extensor: 0.0 })],
            0,
            "activations must lie in [0, 1]",
        ),
    ];
    for (segments, index, reason) in cases {
        assert_eq!(
            ScriptedUser::new(ScriptedUserParams::default(), segments),
            Err(EmgError::BadSegment { index, reason })
        );
    }
    assert!(ScriptedUser::new(ScriptedUserParams { ramp_secs: -1.0 }, vec![]).is_err());
    assert_eq!(
        ScriptedUser::new(ScriptedUserParams::default(), vec![]).unwrap().activation_at(at(1.0)),
        EmgActivation::REST
    );
}

#[test]
fn key_drive_ramps_towards_the_held_keys() {
    let mut k = KeyDrive::new(KeyDriveParams::default()).unwrap();
    let e = HeldKeys { extension: true, flexion: false };
    assert_eq!(k.update(at(1.0), e), EmgActivation::REST, "the first update only records the time");
    let a = k.update(at(1.05), e);
    assert!(close(a.extensor, 0.05 / 0.15) && a.flexor == 0.0, "{a:?}");
    let a = k.update(at(1.2), e);
    assert!(close(a.extensor, 0.6), "holds at the key level: {a:?}");
    let both = HeldKeys { extension: true, flexion: true };
    let a = k.update(at(1.215), both);
    assert!(close(a.extensor, 0.6 - 0.1) && close(a.flexor, 0.1), "{a:?}");
    let a = k.update(at(2.0), both);
    assert!(close(a.extensor, CO_CONTRACTION_LEVEL) && close(a.flexor, CO_CONTRACTION_LEVEL));
    let a = k.update(at(2.03), HeldKeys::default());
    assert!(close(a.flexor, CO_CONTRACTION_LEVEL - 0.2));
    let a = k.update(at(3.0), HeldKeys { extension: false, flexion: true });
    assert!(close(a.flexor, 0.6) && a.extensor == 0.0);
    assert_eq!(k.activation(), a);
    // Time going backwards does not move anything.
    assert_eq!(k.update(at(0.0), HeldKeys::default()), a);
    assert!(KeyDrive::new(KeyDriveParams { level: 2.0, ..KeyDriveParams::default() }).is_err());
    let mut instant = KeyDrive::new(KeyDriveParams { ramp_secs: 0.0, ..KeyDriveParams::default() }).unwrap();
    instant.update(at(0.0), e);
    assert!(close(instant.update(at(0.001), e).extensor, 0.6));
}
