//! The electrode simulator: muscle activation to the counts the hand reports.
//!
//! Model (facts.md "EMG"; Furui et al. 2017, a scale-mixture model of sEMG: the signal is
//! zero-mean Gaussian noise whose variance is set by the muscle activation), per channel `i` at
//! the internal rate `f_s` (1 kHz):
//!
//! 1. `s_i[n] = H(w_i)[n] / sigma_H`: white unit Gaussian `w_i` through the shaping filter `H`
//!    (an RBJ band-pass biquad centred at 80 Hz, Q 0.7, the surface-EMG band), normalised by its
//!    noise gain `sigma_H = sqrt(sum h[n]^2)` so that `s_i` has unit variance.
//! 2. `r_i = a_i * s_i`: standard deviation proportional to the activation `a_i` in `[0, 1]`.
//! 3. `m_i = r_i + c * r_j + b * v_i`: cross-talk `c` from the other muscle, plus white
//!    baseline noise `v_i` of standard deviation `b` (electrode and amplifier noise at rest).
//! 4. Rectified `|m_i|` and smoothed by a moving average over 100 ms (the electrode's on-board
//!    envelope).
//! 5. Sampled every 10 ms (100 Hz) and scaled to counts:
//!    `count = round(g_i * env / sqrt(2/pi) * C_full)`, clamped to 0..=856. `E|N(0,1)| = sqrt(2/pi)`,
//!    so a steady full activation reads `g_i * C_full` counts on average.
//!
//! Deterministic: the same parameters and seed give the same counts.
//!
//! Not modelled: Furui's random (inverse-gamma) fluctuation of the variance itself; here the
//! variance follows the activation exactly, and the envelope's spread comes from the finite
//! 100 ms window alone.

use std::collections::VecDeque;

use dorsal_core::rng::SeededRng;
use serde::{Deserialize, Serialize};

use super::{CALIBRATION_SECS, EMG_USED_CHANNELS, EmgActivation, EmgChannel, EmgError, check_param};
use crate::hand::wire::EMG_MAX_COUNT;

/// Mean of the absolute value of a standard normal deviate, `sqrt(2 / pi)`.
const MEAN_ABS_STANDARD_NORMAL: f64 = 0.797_884_560_802_865_4;

/// Parameters of [`EmgSimulator`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EmgSimParams {
    /// Internal (raw signal) sample rate, Hz. Default 1000 Hz: above twice the 20-450 Hz
    /// surface-EMG band's bulk, so the shaping filter has room, and a whole multiple of 100 Hz.
    pub internal_rate_hz: f64,
    /// Output (envelope) rate, Hz. Default 100 Hz (paper 2.1; facts.md: envelopes at 100 Hz).
    /// Must divide `internal_rate_hz`.
    pub output_rate_hz: f64,
    /// Envelope moving-average window, seconds. Default 0.1 s (facts.md: smooth over 100 ms).
    pub envelope_window_secs: f64,
    /// Shaping filter centre frequency, Hz. Default 80 Hz: the surface-EMG power spectrum peaks
    /// between about 50 and 150 Hz (De Luca 1997).
    pub shaping_centre_hz: f64,
    /// Shaping filter quality factor. Default 0.7: a broad band (37-151 Hz at -3 dB around 80 Hz).
    pub shaping_q: f64,
    /// Fraction of the other muscle's signal each electrode picks up. Default 0.1: forearm
    /// cross-talk is commonly 5-20 %; 0.1 keeps a full single contraction below robin's 0.15
    /// contraction threshold on the other channel, so it is not read as a co-contraction.
    pub crosstalk: f32,
    /// Baseline noise standard deviation, as a fraction of a full activation's. Default 0.02:
    /// about 13 counts at rest with the default scale (well under robin's 0.15 threshold, and
    /// nonzero so that a calibration's rest recording has a spread).
    pub rest_noise: f32,
    /// Mean counts of a steady full activation at gain 1. Default 640 (about 75 % of the 856
    /// full scale): the envelope's fluctuations at full contraction stay mostly below the clamp.
    pub full_activation_counts: f32,
    /// Electrode gain per channel (flexor, extensor); the 13E200's gain potentiometer. Default 1.
    pub gain: [f32; EMG_USED_CHANNELS],
}

impl Default for EmgSimParams {
    fn default() -> Self {
        Self {
            internal_rate_hz: 1000.0,
            output_rate_hz: 100.0,
            envelope_window_secs: 0.1,
            shaping_centre_hz: 80.0,
            shaping_q: 0.7,
            crosstalk: 0.1,
            rest_noise: 0.02,
            full_activation_counts: 640.0,
            gain: [1.0, 1.0],
        }
    }
}

impl EmgSimParams {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), EmgError> {
        let fs = self.internal_rate_hz;
        let fo = self.output_rate_hz;
        check_param("internal_rate_hz", fs, fs > 0.0, "must be positive")?;
        check_param(
            "output_rate_hz",
            fo,
            fo > 0.0 && fo <= fs,
            "must be positive and at most the internal rate",
        )?;
        let ratio = fs / fo;
        check_param(
            "output_rate_hz",
            fo,
            (ratio - ratio.round()).abs() < 1e-9,
            "must divide the internal rate",
        )?;
        let w = self.envelope_window_secs;
        check_param("envelope_window_secs", w, w * fs >= 1.0, "must span at least one internal sample")?;
        let fc = self.shaping_centre_hz;
        check_param("shaping_centre_hz", fc, fc > 0.0 && fc < fs / 2.0, "must lie between 0 and Nyquist")?;
        check_param("shaping_q", self.shaping_q, self.shaping_q > 0.0, "must be positive")?;
        let c = f64::from(self.crosstalk);
        check_param("crosstalk", c, (0.0..=1.0).contains(&c), "must lie in [0, 1]")?;
        let b = f64::from(self.rest_noise);
        check_param("rest_noise", b, b >= 0.0, "must not be negative")?;
        let full = f64::from(self.full_activation_counts);
        check_param("full_activation_counts", full, full > 0.0, "must be positive")?;
        for g in self.gain {
            check_param("gain", f64::from(g), g >= 0.0, "must not be negative")?;
        }
        Ok(())
    }
}

/// A direct-form-I biquad.
#[derive(Clone, Copy, Debug)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl Biquad {
    /// RBJ audio-EQ-cookbook band-pass, 0 dB peak gain.
    fn band_pass(centre_hz: f64, q: f64, rate_hz: f64) -> Self {
        let w0 = std::f64::consts::TAU * centre_hz / rate_hz;
        let alpha = w0.sin() / (2.0 * q);
        let a0 = 1.0 + alpha;
        Self {
            b: [alpha / a0, 0.0, -alpha / a0],
            a: [-2.0 * w0.cos() / a0, (1.0 - alpha) / a0],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }

    fn process(&mut self, x0: f64) -> f64 {
        let y0 = self.b[0] * x0 + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [x0, self.x[0]];
        self.y = [y0, self.y[0]];
        y0
    }

    /// Noise gain: `sqrt(sum h[n]^2)` of the impulse response, summed until it has decayed.
    fn noise_gain(&self) -> f64 {
        let mut probe = Self { x: [0.0; 2], y: [0.0; 2], ..*self };
        let mut energy = 0.0;
        let mut input = 1.0;
        // The band-pass poles have radius sqrt(a2) < 1; the tail below 1e-12 of the peak adds
        // nothing. The cap bounds the loop for very narrow filters.
        let max_samples = 1_000_000;
        for n in 0..max_samples {
            let h = probe.process(input);
            input = 0.0;
            energy += h * h;
            if n > 16 && h.abs() < 1e-12 && probe.y[1].abs() < 1e-12 {
                break;
            }
        }
        energy.sqrt()
    }
}

/// Per-channel signal chain state.
#[derive(Clone, Debug)]
struct Chain {
    shaping: Biquad,
    /// The rectified samples of the last envelope window.
    window: VecDeque<f64>,
}

/// The two-electrode EMG simulator (see the module docs for the model).
#[derive(Clone, Debug)]
pub struct EmgSimulator {
    params: EmgSimParams,
    rng: SeededRng,
    chains: [Chain; EMG_USED_CHANNELS],
    shaping_gain: f64,
    window_len: usize,
    internal_per_output: usize,
    samples_out: u64,
}

impl EmgSimulator {
    /// A simulator drawing its noise from `rng`. The envelope window is pre-filled by running it
    /// at rest for one window, so the first sample already reads the resting baseline.
    pub fn new(params: EmgSimParams, rng: SeededRng) -> Result<Self, EmgError> {
        params.validate()?;
        let shaping = Biquad::band_pass(params.shaping_centre_hz, params.shaping_q, params.internal_rate_hz);
        let shaping_gain = shaping.noise_gain();
        check_param("shaping filter noise gain", shaping_gain, shaping_gain > 0.0, "must be positive")?;
        let window_len = (params.envelope_window_secs * params.internal_rate_hz).round().max(1.0) as usize;
        let internal_per_output = (params.internal_rate_hz / params.output_rate_hz).round().max(1.0) as usize;
        let chain = Chain { shaping, window: VecDeque::with_capacity(window_len + 1) };
        let mut sim = Self {
            params,
            rng,
            chains: [chain.clone(), chain],
            shaping_gain,
            window_len,
            internal_per_output,
            samples_out: 0,
        };
        for _ in 0..window_len {
            sim.internal_step(EmgActivation::REST);
        }
        Ok(sim)
    }

    /// The parameters.
    pub fn params(&self) -> &EmgSimParams {
        &self.params
    }

    /// Output samples produced so far.
    pub fn samples_produced(&self) -> u64 {
        self.samples_out
    }

    fn internal_step(&mut self, activation: EmgActivation) {
        let a = activation.clamped().as_array();
        let mut r = [0.0f64; EMG_USED_CHANNELS];
        for (ri, (chain, ai)) in r.iter_mut().zip(self.chains.iter_mut().zip(a)) {
            let s = chain.shaping.process(self.rng.gaussian()) / self.shaping_gain;
            *ri = f64::from(ai) * s;
        }
        let c = f64::from(self.params.crosstalk);
        let b = f64::from(self.params.rest_noise);
        for i in 0..EMG_USED_CHANNELS {
            let other = r[EMG_USED_CHANNELS - 1 - i];
            let m = r[i] + c * other + b * self.rng.gaussian();
            let chain = &mut self.chains[i];
            chain.window.push_back(m.abs());
            if chain.window.len() > self.window_len {
                chain.window.pop_front();
            }
        }
    }

    fn counts_now(&self) -> [u16; EMG_USED_CHANNELS] {
        let mut out = [0u16; EMG_USED_CHANNELS];
        for (i, o) in out.iter_mut().enumerate() {
            let chain = &self.chains[i];
            let env = chain.window.iter().sum::<f64>() / chain.window.len().max(1) as f64;
            let counts = f64::from(self.params.gain[i]) * env / MEAN_ABS_STANDARD_NORMAL
                * f64::from(self.params.full_activation_counts);
            *o = counts.round().clamp(0.0, f64::from(EMG_MAX_COUNT)) as u16;
        }
        out
    }

    /// Advances by one output period (10 ms by default) at `activation` and returns the counts
    /// of both channels (flexor, extensor).
    pub fn sample(&mut self, activation: EmgActivation) -> [u16; EMG_USED_CHANNELS] {
        for _ in 0..self.internal_per_output {
            self.internal_step(activation);
        }
        self.samples_out += 1;
        self.counts_now()
    }

    /// `n` consecutive samples at a constant activation.
    pub fn record(&mut self, activation: EmgActivation, n: usize) -> Vec<[u16; EMG_USED_CHANNELS]> {
        (0..n).map(|_| self.sample(activation)).collect()
    }

    /// Number of output samples in one calibration recording ([`CALIBRATION_SECS`]).
    pub fn calibration_len(&self) -> usize {
        (CALIBRATION_SECS * self.params.output_rate_hz).round() as usize
    }

    /// The samples of a 3 s rest (both muscles relaxed), from which a calibration computes the
    /// baseline.
    pub fn calibration_rest(&mut self) -> Vec<[u16; EMG_USED_CHANNELS]> {
        let n = self.calibration_len();
        self.record(EmgActivation::REST, n)
    }

    /// The samples of a 3 s maximum contraction of one muscle (activation 1, the other relaxed),
    /// from which a calibration computes that channel's maximum.
    pub fn calibration_max(&mut self, channel: EmgChannel) -> Vec<[u16; EMG_USED_CHANNELS]> {
        let n = self.calibration_len();
        self.record(EmgActivation::only(channel, 1.0), n)
    }
}
