//! EMG processing: calibration, normalisation, smoothing, onset and co-contraction detection.
//!
//! Two Ottobock 13E200=50 electrodes over the wrist flexors and extensors (paper 2.1) give
//! rectified, amplified envelopes that the hand reports as counts 0-856 at 100 Hz (facts.md,
//! "EMG"). Channel [`FLEXOR`] (0) closes the hand, channel [`EXTENSOR`] (1) opens it and takes
//! over control (paper 2.2; robin reads them in this order).
//!
//! - **Calibration** ([`EmgCalibration::from_recordings`]): the baseline of each channel is the
//!   mean of a 3 s rest recording; its maximum is the peak of the smoothed envelope during a
//!   3 s maximum contraction of that channel's muscle (robin: "baseline from 3 s rest,
//!   normalised to a 3 s maximum contraction"). The peak of the *smoothed* signal is used so
//!   that a maximal contraction during control, smoothed the same way, reads about 1.0.
//! - **Normalisation**: `(x - baseline) / (max - baseline)`, clamped to `[0, 1]`.
//! - **Smoothing** ([`EmgProcessor`]): moving average over 10 samples (robin), 100 ms at 100 Hz,
//!   applied to the counts before normalisation (the two commute except for the clamp).
//! - **Onset** ([`EmgDetector`]): a channel is active once it has stayed above the contraction
//!   threshold (0.15, robin) for a minimum duration. Hodges & Bui 1996 use 20-100 ms; Dorsal
//!   takes 50 ms, five samples at 100 Hz, the middle of that range: long enough to reject the
//!   single-sample spikes of motion artefacts, short enough not to be felt as lag.
//! - **Co-contraction**: both channels rise above the co-activation threshold (0.2, robin) with
//!   their crossing times within 150 ms of each other (robin). It fires once and latches until
//!   both channels fall below the contraction threshold; while latched no channel is active.
//! - **Discrete command** (the takeover): a channel's burst is a command when the channel has
//!   stayed above the contraction threshold for `max(onset duration, co-activation window)`
//!   (150 ms by default) while the other channel stayed below the co-activation threshold. So
//!   a co-contraction is never taken for a command; the price is 150 ms of latency. A burst
//!   gives one command; the channel must fall below the threshold to give another.

use serde::{Deserialize, Serialize};

use crate::decision::filters::MovingAverage;
use crate::time::Timestamp;

/// Index of the flexor channel (closes the hand).
pub const FLEXOR: usize = 0;
/// Index of the extensor channel (opens the hand; takes over control).
pub const EXTENSOR: usize = 1;
/// Largest count the hand reports for an EMG channel (facts.md).
pub const EMG_COUNTS_MAX: u16 = 856;

/// Two raw EMG channels as the hand reports them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EmgSample {
    /// When they were measured.
    pub timestamp: Timestamp,
    /// Counts 0-856, `[flexor, extensor]`.
    pub counts: [u16; 2],
}

/// Two smoothed, normalised EMG channels in `[0, 1]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EmgNormalised {
    /// When they were measured.
    pub timestamp: Timestamp,
    /// `[flexor, extensor]`, 0 = rest, 1 = calibrated maximum.
    pub values: [f32; 2],
}

/// Calibration protocol and checks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EmgCalibrationParams {
    /// Length of the rest recording, seconds. Default 3 s (robin).
    pub rest_secs: f64,
    /// Length of each maximum-contraction recording, seconds. Default 3 s (robin).
    pub contraction_secs: f64,
    /// Fraction of the protocol length a recording must span to be accepted. Default 0.9: a
    /// recording may lose a few samples at either end (start/stop latency) but not more.
    pub min_coverage: f64,
    /// Smoothing window, samples. Default 10 (robin).
    pub smoothing_window: usize,
    /// Smallest accepted `max - baseline`, counts. Default 20 counts (2.3 % of the 856-count
    /// scale): below it the "contraction" cannot be told from rest and normalising by it would
    /// turn noise into full-scale commands.
    pub min_range_counts: f32,
}

impl Default for EmgCalibrationParams {
    fn default() -> Self {
        Self {
            rest_secs: 3.0,
            contraction_secs: 3.0,
            min_coverage: 0.9,
            smoothing_window: 10,
            min_range_counts: 20.0,
        }
    }
}

/// Why a calibration was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EmgCalibrationError {
    /// The named recording holds no samples.
    Empty {
        /// `"rest"`, `"flexor contraction"` or `"extensor contraction"`.
        recording: &'static str,
    },
    /// The named recording is shorter than the protocol asks.
    TooShort {
        /// Which recording.
        recording: &'static str,
        /// Its span, seconds.
        span_secs: f64,
        /// The shortest accepted span, seconds.
        required_secs: f64,
    },
    /// The contraction of a channel did not rise far enough above its rest level.
    NoContraction {
        /// Channel index.
        channel: usize,
        /// `max - baseline`, counts.
        range_counts: f32,
        /// The smallest accepted range, counts.
        min_range_counts: f32,
    },
}

impl std::fmt::Display for EmgCalibrationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Empty { recording } => write!(f, "EMG calibration: the {recording} recording is empty"),
            Self::TooShort { recording, span_secs, required_secs } => write!(
                f,
                "EMG calibration: the {recording} recording spans {span_secs:.2} s, \
                 at least {required_secs:.2} s needed"
            ),
            Self::NoContraction { channel, range_counts, min_range_counts } => write!(
                f,
                "EMG calibration: channel {channel} rose only {range_counts:.1} counts above rest \
                 (at least {min_range_counts:.1} needed)"
            ),
        }
    }
}

impl std::error::Error for EmgCalibrationError {}

/// Per-channel rest level and maximum, counts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmgCalibration {
    /// Mean count at rest, `[flexor, extensor]`.
    pub baseline_counts: [f32; 2],
    /// Count at maximum contraction (peak of the smoothed envelope), `[flexor, extensor]`.
    pub max_counts: [f32; 2],
}

fn span_secs(samples: &[EmgSample]) -> f64 {
    match (samples.first(), samples.last()) {
        (Some(a), Some(b)) => b.timestamp.secs_since(a.timestamp).max(0.0),
        _ => 0.0,
    }
}

fn check_recording(
    recording: &'static str,
    samples: &[EmgSample],
    protocol_secs: f64,
    params: &EmgCalibrationParams,
) -> Result<(), EmgCalibrationError> {
    if samples.is_empty() {
        return Err(EmgCalibrationError::Empty { recording });
    }
    let span = span_secs(samples);
    let required = protocol_secs * params.min_coverage;
    if span < required {
        return Err(EmgCalibrationError::TooShort { recording, span_secs: span, required_secs: required });
    }
    Ok(())
}

impl EmgCalibration {
    /// Calibrates from a rest recording of both channels and one maximum-contraction recording
    /// per channel (`[flexor contraction, extensor contraction]`).
    pub fn from_recordings(
        rest: &[EmgSample],
        contractions: [&[EmgSample]; 2],
        params: &EmgCalibrationParams,
    ) -> Result<Self, EmgCalibrationError> {
        check_recording("rest", rest, params.rest_secs, params)?;
        let names = ["flexor contraction", "extensor contraction"];
        for (c, rec) in contractions.iter().enumerate() {
            check_recording(names[c], rec, params.contraction_secs, params)?;
        }
        let mut baseline = [0.0f32; 2];
        for (c, b) in baseline.iter_mut().enumerate() {
            let sum: f64 = rest.iter().map(|s| f64::from(s.counts[c])).sum();
            *b = (sum / rest.len() as f64) as f32;
        }
        let mut max = [0.0f32; 2];
        for c in 0..2 {
            let mut smooth = MovingAverage::new(params.smoothing_window);
            let mut peak = f32::MIN;
            for s in contractions[c] {
                if let Some(m) = smooth.push(s.timestamp, f32::from(s.counts[c])) {
                    peak = peak.max(m);
                }
            }
            let range = peak - baseline[c];
            if range.is_nan() || range < params.min_range_counts {
                return Err(EmgCalibrationError::NoContraction {
                    channel: c,
                    range_counts: range,
                    min_range_counts: params.min_range_counts,
                });
            }
            max[c] = peak;
        }
        Ok(Self { baseline_counts: baseline, max_counts: max })
    }

    /// `(x - baseline) / (max - baseline)` clamped to `[0, 1]` per channel (counts may be
    /// fractional after smoothing). A non-finite input or a degenerate calibration gives 0.
    pub fn normalise(&self, counts: [f32; 2]) -> [f32; 2] {
        let mut out = [0.0; 2];
        for (c, o) in out.iter_mut().enumerate() {
            let range = self.max_counts[c] - self.baseline_counts[c];
            let v = (counts[c] - self.baseline_counts[c]) / range;
            *o = if v.is_finite() && range > 0.0 { v.clamp(0.0, 1.0) } else { 0.0 };
        }
        out
    }
}

/// Raw samples in, smoothed normalised values out.
#[derive(Clone, Debug, PartialEq)]
pub struct EmgProcessor {
    calibration: EmgCalibration,
    smooth: [MovingAverage; 2],
}

impl EmgProcessor {
    /// A processor smoothing over `smoothing_window` samples (robin: 10).
    pub fn new(calibration: EmgCalibration, smoothing_window: usize) -> Self {
        Self {
            calibration,
            smooth: [MovingAverage::new(smoothing_window), MovingAverage::new(smoothing_window)],
        }
    }

    /// Smooths and normalises one sample.
    pub fn push(&mut self, sample: &EmgSample) -> EmgNormalised {
        let mut smoothed = [0.0f32; 2];
        for (c, s) in smoothed.iter_mut().enumerate() {
            *s = self.smooth[c].push(sample.timestamp, f32::from(sample.counts[c])).unwrap_or(0.0);
        }
        EmgNormalised { timestamp: sample.timestamp, values: self.calibration.normalise(smoothed) }
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &EmgCalibration {
        &self.calibration
    }
}

/// Thresholds of onset and co-contraction detection.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EmgParams {
    /// Contraction threshold on the normalised signal. Default 0.15 (robin).
    pub onset_threshold: f32,
    /// Minimum time above the threshold before a channel is active, seconds. Default 0.05 s
    /// (Hodges & Bui 1996: 20-100 ms; see the module docs).
    pub onset_min_duration_secs: f64,
    /// Co-activation threshold. Default 0.2 (robin).
    pub coactivation_threshold: f32,
    /// Largest gap between the two channels' crossings of the co-activation threshold for a
    /// co-contraction, seconds. Default 0.15 s (robin).
    pub coactivation_window_secs: f64,
}

impl Default for EmgParams {
    fn default() -> Self {
        Self {
            onset_threshold: 0.15,
            onset_min_duration_secs: 0.05,
            coactivation_threshold: 0.2,
            coactivation_window_secs: 0.15,
        }
    }
}

/// What the detector makes of one sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EmgActivity {
    /// The sample's timestamp.
    pub timestamp: Timestamp,
    /// The normalised values (non-finite read as 0).
    pub values: [f32; 2],
    /// Channel above the threshold for at least the onset duration, and no co-contraction.
    pub active: [bool; 2],
    /// Proportional drive: `(value - threshold) / (1 - threshold)` in `[0, 1]` while active,
    /// else 0.
    pub drive: [f32; 2],
    /// A discrete command fired on this sample (see the module docs).
    pub command: [bool; 2],
    /// A co-contraction was detected on this sample.
    pub co_contraction: bool,
    /// A co-contraction is in progress (latched until both channels relax).
    pub co_contracting: bool,
    /// Both channels are below the contraction threshold.
    pub relaxed: bool,
}

/// Seconds to whole nanoseconds (negative and non-finite -> 0), so that durations compare
/// exactly on the 10 ms sample grid.
pub(crate) fn secs_to_ns(secs: f64) -> u64 {
    if secs.is_finite() && secs > 0.0 { (secs * 1e9).round() as u64 } else { 0 }
}

/// Onset, command and co-contraction detection on a stream of normalised samples.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EmgDetector {
    params: EmgParams,
    above_since: [Option<Timestamp>; 2],
    coact_since: [Option<Timestamp>; 2],
    /// The other channel co-activated during this channel's burst.
    spoiled: [bool; 2],
    fired: [bool; 2],
    latched: bool,
    last: Option<EmgActivity>,
}

impl EmgDetector {
    /// A detector at rest.
    pub fn new(params: EmgParams) -> Self {
        Self { params, ..Self::default() }
    }

    /// Processes one sample. A sample not newer than the previous one is not processed again:
    /// the previous activity is returned without its one-shot events.
    pub fn push(&mut self, sample: &EmgNormalised) -> EmgActivity {
        if let Some(last) = self.last
            && sample.timestamp <= last.timestamp
        {
            return EmgActivity { command: [false; 2], co_contraction: false, ..last };
        }
        let p = self.params;
        let t = sample.timestamp;
        let v = sample.values.map(|x| if x.is_finite() { x } else { 0.0 });
        for (c, &vc) in v.iter().enumerate() {
            if vc > p.onset_threshold {
                self.above_since[c].get_or_insert(t);
            } else {
                self.above_since[c] = None;
                self.spoiled[c] = false;
                self.fired[c] = false;
            }
            if vc > p.coactivation_threshold {
                self.coact_since[c].get_or_insert(t);
            } else {
                self.coact_since[c] = None;
            }
        }
        for c in 0..2 {
            if self.above_since[c].is_some() && self.coact_since[1 - c].is_some() {
                self.spoiled[c] = true;
            }
        }
        let window_ns = secs_to_ns(p.coactivation_window_secs);
        let onset_ns = secs_to_ns(p.onset_min_duration_secs);
        let mut co_contraction = false;
        if let [Some(a), Some(b)] = self.coact_since
            && !self.latched
            && a.as_ns().abs_diff(b.as_ns()) <= window_ns
        {
            self.latched = true;
            co_contraction = true;
        }
        let relaxed = self.above_since.iter().all(Option::is_none);
        if relaxed {
            self.latched = false;
        }
        let command_after_ns = onset_ns.max(window_ns);
        let mut out = EmgActivity {
            timestamp: t,
            values: v,
            co_contraction,
            co_contracting: self.latched,
            relaxed,
            ..EmgActivity::default()
        };
        for (c, &vc) in v.iter().enumerate() {
            let Some(since) = self.above_since[c] else { continue };
            let held_ns = t.as_ns().saturating_sub(since.as_ns());
            if self.latched {
                continue;
            }
            if held_ns >= onset_ns {
                out.active[c] = true;
                out.drive[c] = ((vc - p.onset_threshold) / (1.0 - p.onset_threshold)).clamp(0.0, 1.0);
            }
            if held_ns >= command_after_ns && !self.spoiled[c] && !self.fired[c] {
                self.fired[c] = true;
                out.command[c] = true;
            }
        }
        self.last = Some(out);
        out
    }

    /// The last activity, `None` before the first sample.
    pub fn last(&self) -> Option<EmgActivity> {
        self.last
    }

    /// The thresholds in use.
    pub fn params(&self) -> &EmgParams {
        &self.params
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_NS: u64 = 10_000_000;

    fn t(i: u64) -> Timestamp {
        Timestamp::from_ns(1_000_000_000 + i * DT_NS)
    }

    fn recording(n: u64, counts: impl Fn(u64) -> [u16; 2]) -> Vec<EmgSample> {
        (0..n).map(|i| EmgSample { timestamp: t(i), counts: counts(i) }).collect()
    }

    #[test]
    fn calibration_from_rest_and_contractions() {
        let rest = recording(301, |i| [40 + (i % 3) as u16, 60]);
        let flex = recording(301, |i| [if (100..200).contains(&i) { 540 } else { 50 }, 70]);
        let ext = recording(301, |i| [45, if (100..200).contains(&i) { 700 } else { 70 }]);
        let cal =
            EmgCalibration::from_recordings(&rest, [&flex, &ext], &EmgCalibrationParams::default()).unwrap();
        assert!((cal.baseline_counts[0] - 41.0).abs() < 0.01);
        assert!((cal.baseline_counts[1] - 60.0).abs() < 1e-4);
        assert!((cal.max_counts[0] - 540.0).abs() < 1e-3);
        assert!((cal.max_counts[1] - 700.0).abs() < 1e-3);
        let n = cal.normalise([290.5, 60.0]);
        assert!((n[0] - 0.5).abs() < 1e-4);
        assert!(n[1].abs() < 1e-6);
        // Clamped both ways.
        let clamped = cal.normalise([0.0, 856.0]);
        assert!(clamped[0].abs() < 1e-9 && (clamped[1] - 1.0).abs() < 1e-9);
        assert!(cal.normalise([f32::NAN, 100.0])[0].abs() < 1e-9);
    }

    #[test]
    fn calibration_refuses_short_empty_and_flat_recordings() {
        let p = EmgCalibrationParams::default();
        let rest = recording(301, |_| [40, 60]);
        let good = recording(301, |i| [if i > 100 { 500 } else { 40 }, if i > 100 { 500 } else { 60 }]);
        let short = recording(100, |_| [500, 500]);
        assert_eq!(
            EmgCalibration::from_recordings(&[], [&good, &good], &p),
            Err(EmgCalibrationError::Empty { recording: "rest" })
        );
        let e = EmgCalibration::from_recordings(&rest, [&good, &short], &p).unwrap_err();
        assert!(matches!(e, EmgCalibrationError::TooShort { recording: "extensor contraction", .. }));
        assert!(e.to_string().contains("extensor contraction"));
        let flat = recording(301, |_| [45, 65]);
        let e = EmgCalibration::from_recordings(&rest, [&flat, &good], &p).unwrap_err();
        assert!(matches!(e, EmgCalibrationError::NoContraction { channel: 0, .. }));
    }

    #[test]
    fn processor_smooths_over_ten_samples() {
        let cal = EmgCalibration { baseline_counts: [0.0, 0.0], max_counts: [100.0, 100.0] };
        let mut p = EmgProcessor::new(cal, 10);
        let mut last = EmgNormalised::default();
        for i in 0..10 {
            last = p.push(&EmgSample { timestamp: t(i), counts: [if i == 9 { 100 } else { 0 }, 50] });
        }
        // One 100-count sample among ten: 0.1.
        assert!((last.values[0] - 0.1).abs() < 1e-6);
        assert!((last.values[1] - 0.5).abs() < 1e-6);
        for i in 10..20 {
            last = p.push(&EmgSample { timestamp: t(i), counts: [100, 50] });
        }
        assert!((last.values[0] - 1.0).abs() < 1e-6);
    }

    fn run(det: &mut EmgDetector, values: impl Fn(u64) -> [f32; 2], n: u64) -> Vec<EmgActivity> {
        (0..n).map(|i| det.push(&EmgNormalised { timestamp: t(i), values: values(i) })).collect()
    }

    #[test]
    fn onset_needs_the_minimum_duration() {
        let mut d = EmgDetector::new(EmgParams::default());
        // A 40 ms burst (4 samples) never becomes active.
        let out = run(&mut d, |i| [0.0, if (10..14).contains(&i) { 0.5 } else { 0.0 }], 30);
        assert!(out.iter().all(|a| !a.active[EXTENSOR] && !a.command[EXTENSOR]));
        // A sustained burst: active after 50 ms, command after 150 ms, once.
        let mut d = EmgDetector::new(EmgParams::default());
        let out = run(&mut d, |i| [0.0, if i >= 10 { 0.5 } else { 0.0 }], 60);
        let first_active = out.iter().position(|a| a.active[EXTENSOR]).unwrap();
        assert_eq!(first_active, 15);
        let commands: Vec<usize> = (0..60).filter(|&i| out[i].command[EXTENSOR]).collect();
        assert_eq!(commands, vec![25]);
        let drive = out[30].drive[EXTENSOR];
        assert!((drive - (0.5 - 0.15) / 0.85).abs() < 1e-6);
        assert!(!out[0].active[FLEXOR]);
    }

    #[test]
    fn a_new_burst_gives_a_new_command() {
        let mut d = EmgDetector::new(EmgParams::default());
        let burst = |i: u64| (10..40).contains(&i) || (60..90).contains(&i);
        let out = run(&mut d, |i| [0.0, if burst(i) { 0.4 } else { 0.0 }], 100);
        assert_eq!(out.iter().filter(|a| a.command[EXTENSOR]).count(), 2);
    }

    #[test]
    fn co_contraction_is_detected_once_and_gives_no_command() {
        let mut d = EmgDetector::new(EmgParams::default());
        // Extensor first, flexor 80 ms later: within 150 ms.
        let out = run(
            &mut d,
            |i| {
                [if (18..60).contains(&i) { 0.5 } else { 0.0 }, if (10..60).contains(&i) { 0.5 } else { 0.0 }]
            },
            80,
        );
        assert_eq!(out.iter().filter(|a| a.co_contraction).count(), 1);
        assert!(out[18].co_contraction);
        assert!(out.iter().all(|a| !a.command[EXTENSOR] && !a.command[FLEXOR]));
        // Latched (nothing active) until both relax.
        assert!(out[30..60].iter().all(|a| a.co_contracting && !a.active[0] && !a.active[1]));
        assert!(!out[65].co_contracting && out[65].relaxed);
    }

    #[test]
    fn crossings_too_far_apart_are_not_a_co_contraction() {
        let mut d = EmgDetector::new(EmgParams::default());
        // Extensor at 10, flexor at 30 (200 ms later): the extensor command fired at 25 first.
        let out = run(&mut d, |i| [if i >= 30 { 0.5 } else { 0.0 }, if i >= 10 { 0.5 } else { 0.0 }], 50);
        assert!(out.iter().all(|a| !a.co_contraction));
        assert!(out[25].command[EXTENSOR]);
        // The flexor burst is spoiled by the active extensor: no flexor command.
        assert!(out.iter().all(|a| !a.command[FLEXOR]));
    }

    #[test]
    fn repeated_samples_are_not_processed_twice() {
        let mut d = EmgDetector::new(EmgParams::default());
        let out = run(&mut d, |i| [0.0, if i >= 10 { 0.5 } else { 0.0 }], 26);
        assert!(out[25].command[EXTENSOR]);
        let again = d.push(&EmgNormalised { timestamp: t(25), values: [0.0, 0.5] });
        assert!(!again.command[EXTENSOR]);
        assert!(again.active[EXTENSOR]);
    }
}
