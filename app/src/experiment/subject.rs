//! Simulated subjects of the virtual experiment: the human side of paper 2.6.
//!
//! Each subject draws fixed traits from its own seeded stream: a reaction time to the start
//! command, a movement speed, an aiming accuracy (how far the camera's optical axis passes from
//! the indicated target), a postural sway of the aim, a confirmation look (how long they watch a
//! settled pre-shape before taking over) and a learning rate. Every trial then draws the
//! direction of that trial's aiming error and the phase of the sway.
//!
//! **Practice.** The four "novice" quantities improve with the number `n` of trials done so far
//! (Phase I and Phase II count together) by the exponential law of practice, which fits
//! individual learners better than the power law (Heathcote, Brown & Mewhort 2000, "The power law
//! repealed: the case for an exponential law of practice"): `x(n) = x_expert + (x_novice -
//! x_expert) · exp(-(n - 1) / tau)`. With `tau` near 30 trials the gain spreads over the five
//! Phase I blocks with most of it by block 3, the shape of the paper's Figure 8A (9.9 s in block
//! 1, 7.9 s in block 3, 6.8 s in block 5).
//!
//! **What the subject sees.** The experimenter names the grasp (paper 2.6), so the subject takes
//! over only when the settled pre-shape shows it ([`UserParams::instructed_grasp`]); a settled
//! pre-shape with the other grasp makes them re-aim closer to the target
//! ([`UserParams::correction_fraction`]). The system side (perception, decision, filters,
//! controller, hand) is the real pipeline; only the person is modelled.
//!
//! The human parameters below are not measured on the paper's participants (the paper reports
//! only TATs); they are plausible values from the motor-control literature named at each field,
//! with the novice and expert movement levels chosen so that simulated TATs land in the paper's
//! range. The TATs the experiment reports still come out of the simulated trials: how long the
//! pipeline takes to settle, flips of the decision, re-aiming after wrong pre-shapes and failures
//! all add to them.

use serde::{Deserialize, Serialize};

use dorsal_core::hand::GraspType;
use dorsal_core::rng::SeededRng;

use crate::runtime::scripted_user::UserParams;

/// A quantity that improves with practice: `expert + (novice - expert) · exp(-(n - 1) / tau)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PracticeCurve {
    /// Value at the first trial.
    pub novice: f64,
    /// Asymptote after long practice.
    pub expert: f64,
}

impl PracticeCurve {
    /// The value at trial `n` (from 1) with time constant `tau_trials` (trials).
    pub fn at(&self, n: u32, tau_trials: f64) -> f64 {
        let done = f64::from(n.max(1) - 1);
        self.expert + (self.novice - self.expert) * (-done / tau_trials.max(1e-3)).exp()
    }
}

/// The population the subjects are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SubjectParams {
    /// Reaction time to the verbal start command, seconds. Default 0.6 s novice, 0.30 s
    /// expert: simple auditory reaction times are 0.15-0.2 s; a command that starts a whole
    /// reach with an unfamiliar device adds a decision (choice reaction times 0.3-0.5 s).
    pub reaction_secs: PracticeCurve,
    /// Factor on the scripted user's movement durations (approach 1.5 s, reach 0.6 s, lift and
    /// lower 0.4 s, carry 1.0 s). Default 1.87 novice, 0.92 expert: a first-time user of a
    /// prosthesis on a bypass socket moves carefully; the expert moves a little faster than the
    /// brisk reach of [`UserParams::default`]. Calibrated, with the confirmation look and the
    /// reaction time, so that block medians land near the paper's (Figure 8A): with the system's
    /// own share of a trial measured at about 1.5 s (pre-shape, takeover, closing, release),
    /// the novice-to-expert gap of these three is about 4.9 s of TAT.
    pub movement_scale: PracticeCurve,
    /// How long the subject watches a settled pre-shape before taking over, seconds. Default
    /// 1.2 s novice, 0.3 s expert (the scripted user's 0.3 s: a reaction to a seen event plus a
    /// short check; a novice checks longer, paper 2.6 "when they judged that the prosthesis was
    /// properly configured").
    pub confirm_secs: PracticeCurve,
    /// Standard deviation of the aiming error (distance of the optical axis from the target's
    /// centre), metres. Default 0.020 novice, 0.007 expert: with minimal instructions (paper 2.6)
    /// a first aim is off by about the size of a small object; practised pointing with a
    /// hand-held device reaches a few millimetres (own estimate).
    pub aim_sd_m: PracticeCurve,
    /// Amplitude of the aim's postural sway, metres. Default 0.003 (arm postural tremor and sway
    /// move a pointed hand by a few millimetres at arm's length).
    pub sway_m: f32,
    /// Sway frequency range, hertz. Default 0.3-0.8 Hz (postural sway lies below 1 Hz).
    pub sway_hz: [f32; 2],
    /// Median learning time constant, trials. Default 30: two thirds of the gain within the
    /// first 30 trials (three Phase I blocks), as in the paper's Figure 8A.
    pub tau_trials: f64,
    /// Between-subject spread of the time constant (standard deviation of its logarithm).
    /// Default 0.3 (some learn twice as fast as others).
    pub tau_sd: f64,
    /// Between-subject spread of speed, aiming and confirmation (log-normal factor, standard
    /// deviation of its logarithm). Default 0.15 (subjects differ by about ±15 %; the paper's
    /// block IQRs are 1-2 s on medians of 7-10 s).
    pub skill_sd: f64,
    /// Trial-to-trial spread of the movement durations (log-normal, standard deviation of the
    /// logarithm). Default 0.08.
    pub trial_sd: f64,
    /// Part of the aiming error removed per correction ([`UserParams::correction_fraction`]).
    /// Default 0.6.
    pub correction_fraction: f32,
}

impl Default for SubjectParams {
    fn default() -> Self {
        Self {
            reaction_secs: PracticeCurve { novice: 0.6, expert: 0.30 },
            movement_scale: PracticeCurve { novice: 1.87, expert: 0.92 },
            confirm_secs: PracticeCurve { novice: 1.2, expert: 0.3 },
            aim_sd_m: PracticeCurve { novice: 0.020, expert: 0.007 },
            sway_m: 0.003,
            sway_hz: [0.3, 0.8],
            tau_trials: 30.0,
            tau_sd: 0.3,
            skill_sd: 0.15,
            trial_sd: 0.08,
            correction_fraction: 0.6,
        }
    }
}

/// One simulated subject's fixed traits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Subject {
    /// Identifier, `S01`...
    pub id: String,
    /// Learning time constant, trials.
    pub tau_trials: f64,
    /// Factor on movement durations (log-normal around 1).
    pub speed_factor: f64,
    /// Factor on the aiming error (log-normal around 1).
    pub aim_factor: f64,
    /// Factor on the confirmation look (log-normal around 1).
    pub confirm_factor: f64,
    /// Sway frequency, hertz.
    pub sway_hz: f32,
}

/// Stream of subject `k`'s traits (forked from the experiment seed).
pub fn subject_stream(k: usize) -> u64 {
    0x5355_424a_0000_0000 | k as u64
}

impl Subject {
    /// Subject number `k` (0-based; id `S{k+1:02}`) drawn from `rng`.
    pub fn draw(k: usize, params: &SubjectParams, rng: &mut SeededRng) -> Self {
        let mut lognormal = |sd: f64| (sd * rng.gaussian()).exp();
        let speed_factor = lognormal(params.skill_sd);
        let aim_factor = lognormal(params.skill_sd);
        let confirm_factor = lognormal(params.skill_sd);
        let tau_trials = params.tau_trials * (params.tau_sd * rng.gaussian()).exp();
        let sway_hz = rng.uniform_range(f64::from(params.sway_hz[0]), f64::from(params.sway_hz[1])) as f32;
        Self { id: format!("S{:02}", k + 1), tau_trials, speed_factor, aim_factor, confirm_factor, sway_hz }
    }

    /// The scripted user for this subject's `n`-th trial (from 1), drawing the trial's own
    /// variation from `rng`; `base` gives the timeouts and levels.
    pub fn user_for_trial(
        &self,
        n: u32,
        instructed: GraspType,
        width_mm: f32,
        params: &SubjectParams,
        base: &UserParams,
        rng: &mut SeededRng,
    ) -> UserParams {
        let a = self.tau_trials;
        let trial_factor = (params.trial_sd * rng.gaussian()).exp();
        let aim_sd = params.aim_sd_m.at(n, a) * self.aim_factor;
        let direction = rng.uniform_range(0.0, std::f64::consts::TAU);
        // |N(0, sd)| in a random direction (a 2-D Gaussian error would be Rayleigh-distributed;
        // the half-normal keeps the same sd per direction and is simpler to reason about).
        let magnitude = (aim_sd * rng.gaussian()).abs();
        let phase = [rng.uniform_range(0.0, std::f64::consts::TAU) as f32, rng.uniform_range(0.0, std::f64::consts::TAU) as f32];
        UserParams {
            reaction_secs: params.reaction_secs.at(n, a) * trial_factor,
            movement_scale: params.movement_scale.at(n, a) * self.speed_factor * trial_factor,
            settle_secs: params.confirm_secs.at(n, a) * self.confirm_factor,
            aim_offset_m: [(magnitude * direction.cos()) as f32, (magnitude * direction.sin()) as f32],
            aim_sway_m: params.sway_m,
            aim_sway_hz: self.sway_hz,
            aim_sway_phase_rad: phase,
            instructed_grasp: Some(instructed),
            instructed_width_mm: Some(width_mm),
            correction_fraction: params.correction_fraction,
            ..*base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn practice_curve_falls_from_novice_to_expert() {
        let c = PracticeCurve { novice: 2.0, expert: 1.0 };
        assert!((c.at(1, 30.0) - 2.0).abs() < 1e-12);
        assert!((c.at(0, 30.0) - 2.0).abs() < 1e-12, "n = 0 counts as the first trial");
        assert!((c.at(31, 30.0) - (1.0 + (-1f64).exp())).abs() < 1e-12, "one time constant");
        let later: Vec<f64> = [2, 10, 50, 1000].iter().map(|&n| c.at(n, 30.0)).collect();
        assert!(later.windows(2).all(|w| w[1] < w[0]));
        assert!(later[3] > 1.0 && later[3] < 1.001);
    }

    #[test]
    fn subjects_are_drawn_deterministically_and_improve() {
        let p = SubjectParams::default();
        let root = SeededRng::new(5);
        let a = Subject::draw(0, &p, &mut root.fork(subject_stream(0)));
        let b = Subject::draw(0, &p, &mut root.fork(subject_stream(0)));
        let c = Subject::draw(1, &p, &mut root.fork(subject_stream(1)));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(c.id, "S02");
        let base = UserParams::default();
        let u1 = a.user_for_trial(1, GraspType::Lateral, 34.0, &p, &base, &mut SeededRng::new(1));
        let u50 = a.user_for_trial(50, GraspType::Lateral, 34.0, &p, &base, &mut SeededRng::new(1));
        assert!(u50.movement_scale < u1.movement_scale && u50.settle_secs < u1.settle_secs);
        assert!(u50.reaction_secs < u1.reaction_secs);
        let e = |u: &UserParams| u.aim_offset_m[0].hypot(u.aim_offset_m[1]);
        assert!(e(&u50) < e(&u1), "same draws, smaller spread");
        assert_eq!(u1.instructed_grasp, Some(GraspType::Lateral));
        assert!((u1.takeover_level - base.takeover_level).abs() < f32::EPSILON);
    }
}
