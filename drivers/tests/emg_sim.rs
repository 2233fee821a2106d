//! The simulated EMG: levels, cross-talk, gains, timing, determinism, calibration recordings.

use dorsal_core::rng::SeededRng;
use dorsal_drivers::emg::{EmgActivation, EmgChannel, EmgSimParams, EmgSimulator};

fn sim(params: EmgSimParams, seed: u64) -> EmgSimulator {
    EmgSimulator::new(params, SeededRng::new(seed)).expect("valid parameters")
}

fn mean_std(samples: &[[u16; 2]], ch: usize) -> (f64, f64) {
    let n = samples.len() as f64;
    let mean = samples.iter().map(|s| f64::from(s[ch])).sum::<f64>() / n;
    let var = samples.iter().map(|s| (f64::from(s[ch]) - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[test]
fn rest_is_a_low_noisy_baseline() {
    let mut e = sim(EmgSimParams::default(), 1);
    let rest = e.calibration_rest();
    assert_eq!(rest.len(), 300, "3 s at 100 Hz");
    for ch in 0..2 {
        let (mean, std) = mean_std(&rest, ch);
        // 0.02 * 640 = 12.8 counts expected.
        assert!((mean - 12.8).abs() < 2.5, "channel {ch} rest mean {mean}");
        assert!(std > 0.3 && std < 4.0, "channel {ch} rest spread {std}");
    }
    assert!(rest[0][0] > 5, "the first sample is already at baseline");
}

#[test]
fn maximum_contraction_reads_the_full_activation_counts_with_cross_talk() {
    let mut e = sim(EmgSimParams::default(), 2);
    let max = e.calibration_max(EmgChannel::Flexor);
    assert_eq!(max.len(), 300);
    let (flexor, spread) = mean_std(&max[20..], 0);
    assert!((flexor - 640.0).abs() < 40.0, "flexor max {flexor}");
    assert!(spread > 10.0 && spread < 120.0, "envelope fluctuates: {spread}");
    let (extensor, _) = mean_std(&max[20..], 1);
    // Cross-talk 0.1 of 640 plus rest noise, combined: sqrt(0.1^2 + 0.02^2) * 640 = 65.
    assert!((extensor - 65.3).abs() < 10.0, "cross-talk {extensor}");
    let mut e = sim(EmgSimParams::default(), 2);
    let max = e.calibration_max(EmgChannel::Extensor);
    let (extensor, _) = mean_std(&max[20..], 1);
    assert!((extensor - 640.0).abs() < 40.0);
}

#[test]
fn counts_grow_linearly_with_activation() {
    let levels = [0.2f32, 0.4, 0.6, 0.8];
    let means: Vec<f64> = levels
        .iter()
        .map(|&a| {
            let mut e = sim(EmgSimParams::default(), 5);
            let s = e.record(EmgActivation::new(a, 0.0), 200);
            mean_std(&s[20..], 0).0
        })
        .collect();
    assert!(means.windows(2).all(|w| w[1] > w[0]), "{means:?}");
    for (&a, &m) in levels.iter().zip(&means) {
        let expected = (f64::from(a).powi(2) + 0.02f64.powi(2)).sqrt() * 640.0;
        assert!((m - expected).abs() < 0.07 * expected, "activation {a}: {m} vs {expected}");
    }
}

#[test]
fn gains_scale_and_the_clamp_holds() {
    let params = EmgSimParams { gain: [0.5, 3.0], crosstalk: 0.0, ..EmgSimParams::default() };
    let mut e = sim(params, 9);
    let s = e.record(EmgActivation::new(1.0, 1.0), 200);
    let (half, _) = mean_std(&s[20..], 0);
    assert!((half - 320.0).abs() < 25.0, "gain 0.5: {half}");
    assert!(s.iter().all(|c| c[1] <= 856));
    assert!(s[20..].iter().filter(|c| c[1] == 856).count() > 150, "gain 3 saturates at 856");
}

#[test]
fn the_envelope_follows_a_step_within_100_ms() {
    let mut e = sim(EmgSimParams::default(), 4);
    e.record(EmgActivation::REST, 30);
    let step = e.record(EmgActivation::new(0.0, 1.0), 30);
    // The 100 ms moving average ramps over 10 samples: about half way after 50 ms.
    assert!(step[4][1] > 180 && step[4][1] < 460, "50 ms after onset: {}", step[4][1]);
    assert!(step[0][1] < step[9][1]);
    let (full, _) = mean_std(&step[10..], 1);
    assert!(full > 560.0, "after 100 ms: {full}");
    let off = e.record(EmgActivation::REST, 15);
    assert!(off[12][1] < 30, "back at rest 120 ms after the offset: {}", off[12][1]);
}

#[test]
fn same_seed_same_counts_other_seed_other_counts() {
    let script = |seed| {
        let mut e = sim(EmgSimParams::default(), seed);
        let mut out = e.record(EmgActivation::new(0.3, 0.7), 50);
        out.extend(e.record(EmgActivation::REST, 50));
        out
    };
    assert_eq!(script(11), script(11));
    assert_ne!(script(11), script(12));
}

#[test]
fn bad_parameters_are_refused() {
    for params in [
        EmgSimParams { output_rate_hz: 300.0, ..EmgSimParams::default() },
        EmgSimParams { crosstalk: f32::NAN, ..EmgSimParams::default() },
        EmgSimParams { crosstalk: 1.5, ..EmgSimParams::default() },
        EmgSimParams { shaping_centre_hz: 600.0, ..EmgSimParams::default() },
        EmgSimParams { envelope_window_secs: 0.0, ..EmgSimParams::default() },
        EmgSimParams { gain: [1.0, -1.0], ..EmgSimParams::default() },
        EmgSimParams { full_activation_counts: 0.0, ..EmgSimParams::default() },
    ] {
        assert!(EmgSimulator::new(params, SeededRng::new(0)).is_err(), "{params:?}");
    }
    // NaN and out-of-range activations are clamped, not propagated.
    let mut e = sim(EmgSimParams::default(), 0);
    let s = e.record(EmgActivation { flexor: f32::NAN, extensor: 7.0 }, 30);
    assert!(s[29][0] < 120 && s[29][1] > 450, "{:?}", s[29]);
}

#[test]
fn calibration_from_the_recordings_normalises_a_contraction() {
    // What a calibration routine does with the recordings: baseline = rest mean, max = MVC mean;
    // then a 0.6 contraction normalises to about 0.6.
    let mut e = sim(EmgSimParams::default(), 21);
    let rest = e.calibration_rest();
    let max = e.calibration_max(EmgChannel::Extensor);
    let (base, _) = mean_std(&rest, 1);
    let (top, _) = mean_std(&max[20..], 1);
    let s = e.record(EmgActivation::new(0.0, 0.6), 100);
    let (m, _) = mean_std(&s[20..], 1);
    let normalised = (m - base) / (top - base);
    assert!((normalised - 0.6).abs() < 0.06, "normalised {normalised}");
}
