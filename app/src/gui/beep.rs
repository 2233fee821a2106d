//! The trial runner's beep. In the paper's experiment the loss of contact force after a grasp
//! stopped the TAT timer "with a beep" (Castro & Dosen 2022, 2.6), so the experimenter knows
//! the trial is over without looking. [`Beeper`] plays a short sine tone with raised-cosine
//! fades ([`tone`]) on the default audio output (cpal; ALSA on Linux) from its own
//! `dorsal-beep` thread, so the GUI never waits on audio. A machine without an audio output (a
//! headless test machine) gets [`BeepStatus::Unavailable`], which the runner shows beside its
//! visual flash; a beep never fails a trial.

use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use cpal::{FromSample, SampleFormat, SizedSample, StreamConfig};
use serde::{Deserialize, Serialize};

/// The tone.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BeepParams {
    /// Pitch, hertz. Default 1000 Hz: the usual alert tone, where hearing is most sensitive
    /// and far from the hand's motor noise (own choice; the paper does not give one).
    pub frequency_hz: f32,
    /// Length, seconds. Default 0.2 s: clearly a beep, over well before the next trial.
    pub duration_secs: f32,
    /// Fade in and out, seconds. Default 10 ms: long enough that the tone starts and ends
    /// without a click, short against the duration.
    pub fade_secs: f32,
    /// Peak level, fraction of full scale. Default 0.25: audible in a lab without startling.
    pub amplitude: f32,
}

impl Default for BeepParams {
    fn default() -> Self {
        Self { frequency_hz: 1000.0, duration_secs: 0.2, fade_secs: 0.01, amplitude: 0.25 }
    }
}

/// The mono samples of the tone at `sample_rate_hz`: `amplitude * sin(2 pi f t)` with a
/// raised-cosine ramp `0.5 (1 - cos(pi t / fade))` at each end. Empty for a non-positive or
/// non-finite rate, duration or frequency; the level is clamped to [0, 1].
pub fn tone(params: &BeepParams, sample_rate_hz: u32) -> Vec<f32> {
    let rate = sample_rate_hz as f32;
    let valid = |x: f32| x.is_finite() && x > 0.0;
    if sample_rate_hz == 0 || !valid(params.duration_secs) || !valid(params.frequency_hz) {
        return Vec::new();
    }
    let n = (params.duration_secs * rate).round() as usize;
    let fade = if params.fade_secs.is_finite() { params.fade_secs.clamp(0.0, params.duration_secs / 2.0) } else { 0.0 };
    let level = if params.amplitude.is_finite() { params.amplitude.clamp(0.0, 1.0) } else { 0.0 };
    let omega = std::f32::consts::TAU * params.frequency_hz / rate;
    (0..n)
        .map(|i| {
            let t = i as f32 / rate;
            let edge = t.min(params.duration_secs - t);
            let ramp = if fade > 0.0 && edge < fade {
                0.5 * (1.0 - (std::f32::consts::PI * edge / fade).cos())
            } else {
                1.0
            };
            level * ramp * (omega * i as f32).sin()
        })
        .collect()
}

/// What the beeper has done.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum BeepStatus {
    /// Nothing asked yet.
    #[default]
    Idle,
    /// Beeps played so far.
    Played(u32),
    /// No beep can be played here, and why (no output device, the device refused the stream).
    Unavailable(String),
}

/// Plays beeps on its own thread (see the module docs).
#[derive(Debug)]
pub struct Beeper {
    tx: Option<SyncSender<()>>,
    status: Arc<Mutex<BeepStatus>>,
}

impl Beeper {
    /// Starts the beeper's thread; the audio device is opened at each beep.
    pub fn start(params: BeepParams) -> Self {
        let status = Arc::new(Mutex::new(BeepStatus::Idle));
        // One beep waiting is enough: stops closer together than a beep are one event.
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let shared = Arc::clone(&status);
        match std::thread::Builder::new().name("dorsal-beep".into()).spawn(move || serve(&rx, &params, &shared)) {
            Ok(_) => Self { tx: Some(tx), status },
            Err(e) => {
                *status.lock().unwrap_or_else(PoisonError::into_inner) =
                    BeepStatus::Unavailable(format!("cannot start the beep thread: {e}"));
                Self { tx: None, status }
            }
        }
    }

    /// Asks for a beep; never waits. A beep already waiting absorbs this one.
    pub fn beep(&self) {
        if let Some(tx) = &self.tx
            && let Err(TrySendError::Disconnected(())) = tx.try_send(())
        {
            self.set(BeepStatus::Unavailable("the beep thread has stopped".into()));
        }
    }

    /// What the beeper has done so far.
    pub fn status(&self) -> BeepStatus {
        self.status.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    fn set(&self, s: BeepStatus) {
        *self.status.lock().unwrap_or_else(PoisonError::into_inner) = s;
    }
}

fn serve(rx: &Receiver<()>, params: &BeepParams, status: &Mutex<BeepStatus>) {
    let mut played = 0u32;
    while rx.recv().is_ok() {
        let next = match play(params) {
            Ok(()) => {
                played += 1;
                BeepStatus::Played(played)
            }
            Err(why) => BeepStatus::Unavailable(why),
        };
        *status.lock().unwrap_or_else(PoisonError::into_inner) = next;
    }
}

/// Extra time the stream stays open after the tone, so the device's buffer drains.
const DRAIN: Duration = Duration::from_millis(100);

fn play(params: &BeepParams) -> Result<(), String> {
    let host = cpal::default_host();
    let device = host.default_output_device().ok_or_else(|| "no audio output device".to_string())?;
    let supported = device.default_output_config().map_err(|e| format!("audio output: {e}"))?;
    let format = supported.sample_format();
    let config: StreamConfig = supported.into();
    let samples: Arc<[f32]> = tone(params, config.sample_rate).into();
    let stream = match format {
        SampleFormat::F32 => play_as::<f32>(&device, config, samples),
        SampleFormat::I16 => play_as::<i16>(&device, config, samples),
        SampleFormat::U16 => play_as::<u16>(&device, config, samples),
        SampleFormat::I32 => play_as::<i32>(&device, config, samples),
        SampleFormat::U8 => play_as::<u8>(&device, config, samples),
        other => Err(format!("audio output: unsupported sample format {other}")),
    }?;
    // The tone plays while the stream is open.
    std::thread::sleep(Duration::from_secs_f32(params.duration_secs.clamp(0.0, 2.0)) + DRAIN);
    drop(stream);
    Ok(())
}

/// Opens a stream writing `samples` (then silence) to every channel and starts it; it plays
/// while the returned stream is held.
fn play_as<T: SizedSample + FromSample<f32>>(
    device: &cpal::Device,
    config: StreamConfig,
    samples: Arc<[f32]>,
) -> Result<cpal::Stream, String> {
    let channels = usize::from(config.channels.max(1));
    let mut next = 0usize;
    let stream = device
        .build_output_stream(
            config,
            move |data: &mut [T], _: &cpal::OutputCallbackInfo| {
                for frame in data.chunks_mut(channels) {
                    let v = T::from_sample(samples.get(next).copied().unwrap_or(0.0));
                    next += 1;
                    frame.fill(v);
                }
            },
            |_err| {},
            None,
        )
        .map_err(|e| format!("audio output: {e}"))?;
    stream.play().map_err(|e| format!("audio output: {e}"))?;
    Ok(stream)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tone_has_its_length_pitch_level_and_soft_edges() {
        let p = BeepParams::default();
        let s = tone(&p, 48_000);
        assert_eq!(s.len(), 9_600, "0.2 s at 48 kHz");
        let peak = s.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!((peak - 0.25).abs() < 1e-3, "peak {peak}");
        // Soft edges: the first and last samples are silent, the ramp rises over 10 ms.
        assert!(s[0].abs() < 1e-6 && s[s.len() - 1].abs() < 1e-2);
        let early = s[..48].iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(early < 0.05, "the first millisecond is quiet: {early}");
        // 1000 Hz: 2 zero crossings per millisecond in the steady middle.
        let middle = &s[2_400..7_200];
        let crossings = middle.windows(2).filter(|w| (w[0] < 0.0) != (w[1] < 0.0)).count();
        assert!((190..=210).contains(&crossings), "{crossings} crossings in 100 ms");
    }

    #[test]
    fn bad_tone_parameters_give_silence_not_a_panic() {
        assert!(tone(&BeepParams::default(), 0).is_empty());
        assert!(tone(&BeepParams { duration_secs: f32::NAN, ..BeepParams::default() }, 48_000).is_empty());
        assert!(tone(&BeepParams { frequency_hz: -5.0, ..BeepParams::default() }, 48_000).is_empty());
        let loud = tone(&BeepParams { amplitude: 9.0, fade_secs: f32::INFINITY, ..BeepParams::default() }, 8_000);
        assert!(loud.iter().all(|v| v.abs() <= 1.0));
    }

    #[test]
    fn a_beep_is_played_or_reported_unavailable() {
        let b = Beeper::start(BeepParams::default());
        assert_eq!(b.status(), BeepStatus::Idle);
        let asked = std::time::Instant::now();
        // Two requests in a row: the second is absorbed by the first (a one-slot queue).
        b.beep();
        b.beep();
        let deadline = asked + Duration::from_secs(5);
        while b.status() == BeepStatus::Idle && std::time::Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        let s = b.status();
        println!("beep on this machine: {s:?}");
        match s {
            BeepStatus::Played(n) => assert!(n >= 1),
            BeepStatus::Unavailable(why) => assert!(!why.is_empty()),
            BeepStatus::Idle => panic!("the beep thread did not answer within 5 s"),
        }
    }

    /// The whole path (device, stream, samples, close) on ALSA's `null` output, which this
    /// machine has without a sound card: the test above runs again in a child process whose
    /// ALSA configuration makes `null` the default device.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_beep_plays_through_alsa_on_its_null_device() {
        let conf = std::env::temp_dir().join(format!("dorsal-asound-null-{}.conf", std::process::id()));
        std::fs::write(&conf, "pcm.!default {\n  type null\n}\n").expect("write the ALSA configuration");
        let exe = std::env::current_exe().expect("the test binary");
        let out = std::process::Command::new(exe)
            .args(["gui::beep::tests::a_beep_is_played_or_reported_unavailable", "--exact"])
            .args(["--nocapture", "--test-threads=1"])
            .env("ALSA_CONFIG_PATH", &conf)
            .output()
            .expect("the test binary runs");
        let _ = std::fs::remove_file(&conf);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
        assert!(stdout.contains("beep on this machine: Played(1)"), "{stdout}");
    }
}
