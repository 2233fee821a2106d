//! The grasp direction vector and the wrist reference it gives (paper 2.4, Figure 3D).
//!
//! ## The hand's axes (a definition; the paper gives none)
//! The camera sits on the back of the hand, so the hand's axes are fixed in the camera frame
//! X'Y'Z' (x right, y down, z forward; see [`crate::frames`]):
//! - `Y'` is the palm normal: at full pronation (`+90 deg`, frames aligned) the palm faces
//!   socket `+Y` (down with the forearm horizontal) and the camera looks forward over the
//!   fingers.
//! - **Palmar grasp** closes thumb against fingers along the palm normal `Y'`, so the object's
//!   long dimension must lie along `X'` (across the palm). At neutral (`0`, thumb up) `X'` is
//!   vertical: a vertical can approached from the front is grasped with the hand vertical.
//! - **Lateral grasp** closes the thumb onto the side of the index finger, along `X'`, so the
//!   object's long dimension must lie along `Y'`. At full pronation (hand horizontal, palm
//!   down) `Y'` is vertical, so a small upright cap is pinched sideways across its diameter
//!   with its axis along the palm normal (paper Figure 2: "hand horizontal, lateral grasp").
//!
//! So the wrist reference is the wrist angle at which `X'` lies along the grasp direction
//! vector, where the vector is the object's long axis for palmar grasp and that axis turned by
//! 90 deg for lateral grasp (paper: "the grasping direction vector is rotated clockwise in case
//! lateral grasp is selected").
//!
//! ## "Clockwise"
//! Clockwise in the camera image plane X'OY' as the user sees it, from behind the camera looking
//! along `+Z'` (x right, y down, as on a screen): `+X'` turns into `+Y'`, i.e.
//! `(x, y) -> (-y, x)`, a +90 deg turn about `Z'` in the right-handed sense. A direction is a
//! line (theta and theta + pi are the same grasp), so turning by -90 deg would give the same
//! wrist reference; the sign only fixes which way [`WristSolution::direction_socket`] points.
//!
//! ## From the direction to the wrist angle
//! The wrist turns the hand about the socket `Z` axis, and `Z' = Z` (the optical axis stays
//! along the forearm), so projecting on the camera X'OY' plane is dropping the socket `z`
//! component. With [`crate::frames::socket_from_camera`], `X'` expressed in the socket frame at
//! wrist angle `w` points at the angle `w - pronation_max` from socket `X`. For a projected
//! direction at angle `phi` (socket frame, `atan2(y, x)`) the wrist angles that align `X'` with
//! the line are `w = phi + pronation_max + k pi`. The direction is first expressed in the socket
//! frame with `socket_from_camera`, so the result depends only on the object's pose relative to
//! the socket, not on the wrist angle at which the frame was taken (otherwise the loop would
//! chase itself).
//!
//! ## Flip and clamp
//! The range (70 deg supination to 90 deg pronation) spans 160 deg, less than the 180 deg period
//! of a line, so a 20 deg gap of directions cannot be reached. The paper flips a direction that
//! needs more pronation than available by 180 deg ("interpreted as a supination angle") and the
//! result is clamped into the range. Dorsal picks, among `phi + pronation_max + k pi`, the one in
//! the half-open 180 deg window centred on the middle of the range (`[-80, 100)` deg by
//! default), then clamps it: a reachable direction gets its exact angle, an unreachable one gets
//! the nearer end of the range. This is the paper's flip for directions past the middle of the
//! gap, and it puts the discontinuity in the middle of the gap instead of at exactly full
//! pronation, where horizontal objects seen from the top would make it flicker between +90 and
//! -70 deg. [`wrist_from_line`] can also take the previous wrist reference and then keeps to the
//! same end of the range while the direction stays in the gap (hysteresis for the filter).

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::frames::WristRange;
use crate::geometry::UnitVec3;
use crate::hand::GraspType;

/// Turns a direction clockwise by 90 deg in the X'OY' plane as seen from behind the camera:
/// `(x, y, z) -> (-y, x, z)` (see the module docs). Valid in the camera and the socket frame
/// alike, since both share the `z` axis the wrist turns about.
pub fn turn_clockwise_quarter(v: Vec3) -> Vec3 {
    Vec3::new(-v.y, v.x, v.z)
}

/// The hand axis that must lie along the object's long dimension, in the camera frame: `X'`
/// for palmar grasp, `Y'` for lateral grasp (see the module docs).
pub fn object_axis_camera(grasp: GraspType) -> UnitVec3 {
    match grasp {
        GraspType::Palmar => UnitVec3::X,
        GraspType::Lateral => UnitVec3::Y,
    }
}

/// The axis along which thumb and fingers close, in the camera frame: `Y'` (palm normal) for
/// palmar grasp, `X'` for lateral grasp.
pub fn closing_axis_camera(grasp: GraspType) -> UnitVec3 {
    match grasp {
        GraspType::Palmar => UnitVec3::Y,
        GraspType::Lateral => UnitVec3::X,
    }
}

/// How the wrist reference was found.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WristSolution {
    /// The wrist reference, radians, pronation positive, inside the range.
    pub wrist_rad: f32,
    /// The wrist angle that aligns the hand exactly, in the 180 deg window centred on the range
    /// (may lie up to 10 deg outside the range by default), radians. The filters average this.
    pub required_rad: f32,
    /// True when the direction vector (as the primitive gave it) was flipped by 180 deg.
    pub flipped: bool,
    /// True when `required_rad` lay outside the range and was clamped.
    pub clamped: bool,
    /// The grasp direction projected on the X'OY' plane, in the socket frame, unit length, after
    /// the flip: at `required_rad` the camera `X'` axis points along it.
    pub direction_socket: UnitVec3,
}

/// Wraps an angle into `[-pi/2, pi/2)` (the period of a line).
pub fn wrap_line(angle_rad: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let w = (angle_rad + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
    // rem_euclid can return exactly PI for tiny negative inputs; keep the half-open interval.
    if w >= FRAC_PI_2 { w - PI } else { w }
}

/// Wraps an angle into `(-pi, pi]`.
pub fn wrap_angle(angle_rad: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let w = (angle_rad + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// The middle of the wrist range, radians (`+10 deg` by default).
pub fn range_centre_rad(range: &WristRange) -> f32 {
    0.5 * (range.pronation_max_rad - range.supination_max_rad)
}

/// Brings any representative of a wrist line angle (period pi) into the window centred on the
/// range and clamps it. Returns `(wrist_rad, required_rad, clamped)`.
///
/// When the line falls in the unreachable gap and `previous_rad` is given, the end of the range
/// nearer to `previous_rad` is kept (hysteresis); otherwise the nearer end of the range.
pub fn wrist_from_line(line_rad: f32, range: &WristRange, previous_rad: Option<f32>) -> (f32, f32, bool) {
    let centre = range_centre_rad(range);
    let required = centre + wrap_line(line_rad - centre);
    let lo = -range.supination_max_rad;
    let hi = range.pronation_max_rad;
    if (lo..=hi).contains(&required) {
        return (required, required, false);
    }
    let wrist = match previous_rad.filter(|p| p.is_finite()) {
        Some(prev) => {
            if (prev - hi).abs() <= (prev - lo).abs() {
                hi
            } else {
                lo
            }
        }
        None => range.clamp(required),
    };
    (wrist, required, true)
}

/// The wrist reference for a grasp direction given in the socket frame (already turned for
/// lateral grasp). `None` when its projection on the X'OY' plane is shorter than
/// `min_projected_norm` (the direction is too close to the optical axis for its angle to mean
/// anything).
pub fn wrist_for_direction(
    direction_socket: Vec3,
    range: &WristRange,
    min_projected_norm: f32,
) -> Option<WristSolution> {
    let p = Vec2::new(direction_socket.x, direction_socket.y);
    let norm = p.length();
    if !norm.is_finite() || norm < min_projected_norm || norm <= 0.0 {
        return None;
    }
    let p = p / norm;
    let phi = p.y.atan2(p.x);
    // The wrist that aligns +X' with the vector as given (not the line).
    let aligned = wrap_angle(phi + range.pronation_max_rad);
    let (wrist_rad, required_rad, clamped) = wrist_from_line(aligned, range, None);
    let flipped = wrap_angle(required_rad - aligned).abs() > std::f32::consts::FRAC_PI_2;
    let d = if flipped { -p } else { p };
    let direction_socket = UnitVec3::new(Vec3::new(d.x, d.y, 0.0))?;
    Some(WristSolution { wrist_rad, required_rad, flipped, clamped, direction_socket })
}

/// The camera `X'` axis in the socket frame at wrist angle `wrist_rad` (the rotation part of
/// [`crate::frames::socket_from_camera`]).
pub fn camera_x_in_socket(wrist_rad: f32, range: &WristRange) -> Vec3 {
    let a = wrist_rad - range.pronation_max_rad;
    Vec3::new(a.cos(), a.sin(), 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{CameraMount, socket_from_camera};

    fn deg(d: f32) -> f32 {
        d.to_radians()
    }

    #[test]
    fn camera_x_matches_socket_from_camera() {
        let range = WristRange::default();
        for w in [-70.0f32, -30.0, 0.0, 45.0, 90.0] {
            let t = socket_from_camera(deg(w), &range, &CameraMount::default());
            let x = t.transform_vector(Vec3::X);
            assert!((x - camera_x_in_socket(deg(w), &range)).length() < 1e-6, "w = {w}");
        }
    }

    #[test]
    fn clockwise_turns_x_into_y() {
        assert!((turn_clockwise_quarter(Vec3::X) - Vec3::Y).length() < 1e-7);
        assert!((turn_clockwise_quarter(Vec3::Y) + Vec3::X).length() < 1e-7);
    }

    #[test]
    fn wraps_lines_and_angles() {
        assert!((wrap_line(deg(100.0)) - deg(-80.0)).abs() < 1e-6);
        assert!((wrap_line(deg(-90.0)) - deg(-90.0)).abs() < 1e-6);
        assert!((wrap_line(deg(90.0)) - deg(-90.0)).abs() < 1e-6);
        assert!((wrap_angle(deg(270.0)) - deg(-90.0)).abs() < 1e-5);
        assert!((wrap_angle(deg(180.0)) - deg(180.0)).abs() < 1e-5);
    }

    #[test]
    fn socket_axes_give_full_pronation_and_neutral() {
        let range = WristRange::default();
        let x = wrist_for_direction(Vec3::X, &range, 0.1).unwrap();
        assert!((x.wrist_rad - deg(90.0)).abs() < 1e-5);
        assert!(!x.clamped);
        let y = wrist_for_direction(Vec3::Y, &range, 0.1).unwrap();
        assert!(y.wrist_rad.abs() < 1e-5);
        // -Y needs the same line: same wrist, flipped sign.
        let my = wrist_for_direction(-Vec3::Y, &range, 0.1).unwrap();
        assert!(my.wrist_rad.abs() < 1e-5);
        assert_ne!(y.flipped, my.flipped);
        assert!((y.direction_socket.get() - my.direction_socket.get()).length() < 1e-6);
    }

    #[test]
    fn unreachable_directions_go_to_the_nearer_end_of_the_range() {
        let range = WristRange::default();
        // Needs 95 deg of pronation: nearer to +90.
        let a = Vec3::new(deg(5.0).cos(), deg(5.0).sin(), 0.0);
        let s = wrist_for_direction(a, &range, 0.1).unwrap();
        assert!(s.clamped);
        assert!((s.wrist_rad - deg(90.0)).abs() < 1e-5);
        assert!((s.required_rad - deg(95.0)).abs() < 1e-4);
        // Needs 105 deg of pronation = -75 deg: flipped to supination and clamped to -70.
        let b = Vec3::new(deg(15.0).cos(), deg(15.0).sin(), 0.0);
        let s = wrist_for_direction(b, &range, 0.1).unwrap();
        assert!(s.clamped);
        assert!((s.wrist_rad + deg(70.0)).abs() < 1e-5);
        assert!((s.required_rad + deg(75.0)).abs() < 1e-4);
        assert!(s.flipped);
    }

    #[test]
    fn hysteresis_keeps_the_previous_end_in_the_gap() {
        let range = WristRange::default();
        let (w, _, clamped) = wrist_from_line(deg(101.0), &range, Some(deg(88.0)));
        assert!(clamped);
        assert!((w - deg(90.0)).abs() < 1e-6);
        let (w, _, _) = wrist_from_line(deg(99.0), &range, Some(deg(-65.0)));
        assert!((w + deg(70.0)).abs() < 1e-6);
        // Reachable lines ignore the previous value.
        let (w, _, clamped) = wrist_from_line(deg(30.0), &range, Some(deg(-65.0)));
        assert!(!clamped);
        assert!((w - deg(30.0)).abs() < 1e-6);
    }

    #[test]
    fn directions_along_the_optical_axis_have_no_wrist() {
        let range = WristRange::default();
        assert!(wrist_for_direction(Vec3::new(0.05, 0.0, 1.0), &range, 0.1).is_none());
        assert!(wrist_for_direction(Vec3::new(f32::NAN, 0.0, 1.0), &range, 0.1).is_none());
    }
}
