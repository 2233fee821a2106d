//! Who makes the muscle activations: a scripted user for tests and the simulated experiment, and a
//! keyboard drive for the GUI.
//!
//! The paper's user takes over from the automatic controller with a wrist extension, then closes
//! and opens the hand with the flexor and extensor channels (direct proportional control), and
//! robin switches grips in manual mode with a co-contraction (both channels above 0.2 within
//! 150 ms) (paper 2.2; facts.md "Control"). The helpers below make exactly those gestures.

use dorsal_core::time::Timestamp;
use serde::{Deserialize, Serialize};

use super::{EmgActivation, EmgError, check_param, unit};

/// Activation of both channels in a co-contraction made by [`Segment::co_contraction`] and by
/// the keyboard drive when both keys are held. 0.5: well above robin's 0.2 co-activation
/// threshold and its 0.15 contraction threshold, and a comfortable half of a maximum contraction.
pub const CO_CONTRACTION_LEVEL: f32 = 0.5;

/// One timed piece of a script: constant activations from `t_start_secs` to `t_end_secs` (times
/// since the clock's epoch), with the script's ramps at both ends.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Start, seconds since the epoch.
    pub t_start_secs: f64,
    /// End, seconds since the epoch; after the start.
    pub t_end_secs: f64,
    /// The plateau activations.
    pub activation: EmgActivation,
}

impl Segment {
    /// A segment holding `activation` over `[t_start_secs, t_end_secs]`.
    pub fn new(t_start_secs: f64, t_end_secs: f64, activation: EmgActivation) -> Self {
        Self { t_start_secs, t_end_secs, activation }
    }

    /// A wrist extension at `level` starting at `t_secs` for `duration_secs` (the takeover
    /// gesture, and "open" in direct control).
    pub fn extension_burst(t_secs: f64, duration_secs: f64, level: f32) -> Self {
        Self::new(t_secs, t_secs + duration_secs, EmgActivation::new(0.0, level))
    }

    /// A wrist flexion at `level` starting at `t_secs` for `duration_secs` ("close" in direct
    /// control).
    pub fn flexion(t_secs: f64, duration_secs: f64, level: f32) -> Self {
        Self::new(t_secs, t_secs + duration_secs, EmgActivation::new(level, 0.0))
    }

    /// Both muscles at [`CO_CONTRACTION_LEVEL`] starting at `t_secs` for `duration_secs` (robin's
    /// grip switch in manual mode).
    pub fn co_contraction(t_secs: f64, duration_secs: f64) -> Self {
        Self::new(
            t_secs,
            t_secs + duration_secs,
            EmgActivation::new(CO_CONTRACTION_LEVEL, CO_CONTRACTION_LEVEL),
        )
    }

    /// The ramped activation of this segment at `t_secs`: a trapezoid rising over `ramp_secs`
    /// from the start and falling over `ramp_secs` to the end (a triangle when shorter than two
    /// ramps); zero outside.
    pub fn activation_at(&self, t_secs: f64, ramp_secs: f64) -> EmgActivation {
        if !(t_secs >= self.t_start_secs && t_secs <= self.t_end_secs) {
            return EmgActivation::REST;
        }
        let shape = if ramp_secs > 0.0 {
            ((t_secs - self.t_start_secs) / ramp_secs)
                .min((self.t_end_secs - t_secs) / ramp_secs)
                .clamp(0.0, 1.0)
        } else {
            1.0
        } as f32;
        EmgActivation::new(self.activation.flexor * shape, self.activation.extensor * shape)
    }
}

/// Parameters of [`ScriptedUser`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ScriptedUserParams {
    /// Rise and fall time of each segment, seconds. Default 0.05 s: voluntary contractions reach
    /// their plateau in some tens of milliseconds (muscle activation dynamics); short against the
    /// 100 ms envelope window, so the envelope's own rise dominates.
    pub ramp_secs: f64,
}

impl Default for ScriptedUserParams {
    fn default() -> Self {
        Self { ramp_secs: 0.05 }
    }
}

/// A user following a script of timed segments. Where segments overlap, each channel takes the
/// larger activation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScriptedUser {
    params: ScriptedUserParams,
    segments: Vec<Segment>,
}

impl ScriptedUser {
    /// A script; every segment must have finite times with start before end and activations in
    /// `[0, 1]`.
    pub fn new(params: ScriptedUserParams, segments: Vec<Segment>) -> Result<Self, EmgError> {
        check_param("ramp_secs", params.ramp_secs, params.ramp_secs >= 0.0, "must not be negative")?;
        for (index, s) in segments.iter().enumerate() {
            if !(s.t_start_secs.is_finite() && s.t_end_secs.is_finite()) {
                return Err(EmgError::BadSegment { index, reason: "times must be finite" });
            }
            if s.t_end_secs <= s.t_start_secs {
                return Err(EmgError::BadSegment { index, reason: "end must come after start" });
            }
            let levels = s.activation.as_array();
            if !levels.iter().all(|v| (0.0..=1.0).contains(v)) {
                return Err(EmgError::BadSegment { index, reason: "activations must lie in [0, 1]" });
            }
        }
        Ok(Self { params, segments })
    }

    /// The segments.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The end of the last segment, seconds (0 for an empty script).
    pub fn end_secs(&self) -> f64 {
        self.segments.iter().map(|s| s.t_end_secs).fold(0.0, f64::max)
    }

    /// The activation at time `t`.
    pub fn activation_at(&self, t: Timestamp) -> EmgActivation {
        let t_secs = t.as_secs();
        self.segments
            .iter()
            .map(|s| s.activation_at(t_secs, self.params.ramp_secs))
            .fold(EmgActivation::REST, EmgActivation::max)
    }
}

/// The keys held down on the keyboard.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeldKeys {
    /// E: wrist extension.
    pub extension: bool,
    /// F: wrist flexion.
    pub flexion: bool,
}

/// Parameters of [`KeyDrive`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KeyDriveParams {
    /// Activation of a single held key. Default 0.6: a moderate contraction, well above robin's
    /// 0.15 threshold, leaving room below the maximum.
    pub level: f32,
    /// Activation of both channels when both keys are held. Default [`CO_CONTRACTION_LEVEL`].
    pub co_contraction_level: f32,
    /// Time to ramp from 0 to full activation (and back), seconds. Default 0.15 s: a key press
    /// becomes a contraction that builds up like a person's instead of a step, and still reaches
    /// 0.6 within 90 ms, inside robin's 150 ms co-activation window.
    pub ramp_secs: f32,
}

impl Default for KeyDriveParams {
    fn default() -> Self {
        Self { level: 0.6, co_contraction_level: CO_CONTRACTION_LEVEL, ramp_secs: 0.15 }
    }
}

/// Held keys to activations, with ramps: E = extension, F = flexion, both = co-contraction.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyDrive {
    params: KeyDriveParams,
    current: EmgActivation,
    last: Option<Timestamp>,
}

impl KeyDrive {
    /// A drive at rest.
    pub fn new(params: KeyDriveParams) -> Result<Self, EmgError> {
        let l = f64::from(params.level);
        check_param("level", l, (0.0..=1.0).contains(&l), "must lie in [0, 1]")?;
        let c = f64::from(params.co_contraction_level);
        check_param("co_contraction_level", c, (0.0..=1.0).contains(&c), "must lie in [0, 1]")?;
        let r = f64::from(params.ramp_secs);
        check_param("ramp_secs", r, r >= 0.0, "must not be negative")?;
        Ok(Self { params, current: EmgActivation::REST, last: None })
    }

    /// The target activation for a set of held keys.
    pub fn target(&self, keys: HeldKeys) -> EmgActivation {
        let p = &self.params;
        match (keys.flexion, keys.extension) {
            (true, true) => EmgActivation::new(p.co_contraction_level, p.co_contraction_level),
            (true, false) => EmgActivation::new(p.level, 0.0),
            (false, true) => EmgActivation::new(0.0, p.level),
            (false, false) => EmgActivation::REST,
        }
    }

    /// Moves the activations towards the held keys' target at `1 / ramp_secs` per second since
    /// the previous update (the first update only records the time) and returns them.
    pub fn update(&mut self, now: Timestamp, keys: HeldKeys) -> EmgActivation {
        let target = self.target(keys);
        let dt = self.last.map_or(0.0, |t| now.secs_since(t).max(0.0)) as f32;
        self.last = Some(now);
        let step = if self.params.ramp_secs > 0.0 { dt / self.params.ramp_secs } else { f32::INFINITY };
        let towards = |c: f32, t: f32| unit(c + (t - c).clamp(-step, step));
        self.current = EmgActivation {
            flexor: towards(self.current.flexor, target.flexor),
            extensor: towards(self.current.extensor, target.extensor),
        };
        self.current
    }

    /// The current activations.
    pub fn activation(&self) -> EmgActivation {
        self.current
    }
}
