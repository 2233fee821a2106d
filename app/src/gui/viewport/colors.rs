//! Colour helpers for the app's colour modes: by depth (a Turbo-like rainbow), by segment (a
//! stable palette keyed by label), plain.
//!
//! The depth map follows the shape of Google's Turbo colormap (Mikhailov 2019: dark blue, cyan,
//! green, yellow, red, dark red; monotone lightness in the middle) with eleven anchors picked by
//! eye and linear interpolation between them; it is not Turbo's exact table.

use glam::Vec3;

use super::scene::ScenePoint;

/// Anchors of the depth map at t = 0, 0.1, ..., 1 (sRGB).
const DEPTH_ANCHORS: [[u8; 3]; 11] = [
    [48, 18, 59],
    [67, 99, 216],
    [40, 167, 239],
    [26, 222, 196],
    [82, 251, 126],
    [164, 252, 60],
    [225, 220, 55],
    [252, 166, 50],
    [240, 98, 26],
    [198, 41, 8],
    [122, 4, 3],
];

/// Colour of the no-data value (black, opaque).
pub const NO_DATA_COLOR: [u8; 4] = [0, 0, 0, 255];

/// The depth map at `t` in [0, 1] (clamped; NaN gives [`NO_DATA_COLOR`]). Opaque.
pub fn turbo_like(t: f32) -> [u8; 4] {
    if t.is_nan() {
        return NO_DATA_COLOR;
    }
    let x = t.clamp(0.0, 1.0) * (DEPTH_ANCHORS.len() - 1) as f32;
    let i = (x.floor() as usize).min(DEPTH_ANCHORS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (DEPTH_ANCHORS[i], DEPTH_ANCHORS[i + 1]);
    let mix = |k: usize| (f32::from(a[k]) + (f32::from(b[k]) - f32::from(a[k])) * f).round() as u8;
    [mix(0), mix(1), mix(2), 255]
}

/// Depth colour of a value in `[near, far]` (same units for all three). A degenerate range
/// (`far <= near`) maps everything to the middle of the map.
pub fn depth_color(depth: f32, near: f32, far: f32) -> [u8; 4] {
    if far > near { turbo_like((depth - near) / (far - near)) } else { turbo_like(0.5) }
}

/// Saturation of the segment palette (own choice: vivid but not neon on a dark background).
const SEGMENT_SATURATION: f32 = 0.65;
/// Value (brightness) of the segment palette.
const SEGMENT_VALUE: f32 = 0.95;
/// Hue step between consecutive labels, in turns: the golden-ratio conjugate, so neighbouring
/// labels get well-separated hues and the colour of a label never depends on the others.
const GOLDEN_RATIO_CONJUGATE: f32 = 0.618_034;

/// A stable colour for a segment label: the same label always gets the same colour.
pub fn segment_color(label: u32) -> [u8; 4] {
    // Wrap the label before multiplying so large labels keep their precision in f32.
    let hue = ((label % 1_000_003) as f32 * GOLDEN_RATIO_CONJUGATE).fract();
    let [r, g, b] = hsv_to_rgb(hue, SEGMENT_SATURATION, SEGMENT_VALUE);
    [r, g, b, 255]
}

/// HSV (all in [0, 1], hue in turns) to sRGB bytes.
fn hsv_to_rgb(h: f32, s: f32, v: f32) -> [u8; 3] {
    let h6 = h.rem_euclid(1.0) * 6.0;
    let c = v * s;
    let x = c * (1.0 - ((h6 % 2.0) - 1.0).abs());
    let m = v - c;
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let byte = |u: f32| ((u + m).clamp(0.0, 1.0) * 255.0).round() as u8;
    [byte(r), byte(g), byte(b)]
}

/// Colours points by their depth along `direction` from `origin` (metres), mapping
/// `[near_m, far_m]` onto the depth map. A zero or non-finite direction colours everything
/// with the middle of the map.
pub fn color_by_depth(points: &mut [ScenePoint], origin_m: Vec3, direction: Vec3, near_m: f32, far_m: f32) {
    let dir = direction.normalize_or_zero();
    for p in points {
        let depth = if dir == Vec3::ZERO { f32::NAN } else { (p.position() - origin_m).dot(dir) };
        p.color = if depth.is_nan() { turbo_like(0.5) } else { depth_color(depth, near_m, far_m) };
    }
}

/// Colours points by label with [`segment_color`]. Does nothing unless there is exactly one
/// label per point.
pub fn color_by_segment(points: &mut [ScenePoint], labels: &[u32]) {
    if labels.len() != points.len() {
        return;
    }
    for (p, &label) in points.iter_mut().zip(labels) {
        p.color = segment_color(label);
    }
}

/// Gives every point the same colour.
pub fn color_plain(points: &mut [ScenePoint], color: [u8; 4]) {
    for p in points {
        p.color = color;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_map_ends_and_clamps() {
        assert_eq!(turbo_like(0.0), [48, 18, 59, 255]);
        assert_eq!(turbo_like(1.0), [122, 4, 3, 255]);
        assert_eq!(turbo_like(-3.0), turbo_like(0.0));
        assert_eq!(turbo_like(7.0), turbo_like(1.0));
        assert_eq!(turbo_like(f32::NAN), NO_DATA_COLOR);
        // Halfway between two anchors is their mean.
        let mid = turbo_like(0.05);
        assert_eq!(mid[0], ((48 + 67) as f32 / 2.0).round() as u8);
    }

    #[test]
    fn segment_colours_are_stable_and_distinct() {
        assert_eq!(segment_color(3), segment_color(3));
        let colours: Vec<_> = (0..8).map(segment_color).collect();
        for i in 0..colours.len() {
            for j in (i + 1)..colours.len() {
                assert_ne!(colours[i], colours[j], "labels {i} and {j}");
            }
        }
    }

    #[test]
    fn colour_by_depth_uses_the_direction() {
        let mut pts = vec![
            ScenePoint { position_m: [0.0, 0.0, 0.1], color: [0; 4] },
            ScenePoint { position_m: [0.0, 0.0, 0.3], color: [0; 4] },
        ];
        color_by_depth(&mut pts, Vec3::ZERO, Vec3::Z, 0.1, 0.3);
        assert_eq!(pts[0].color, turbo_like(0.0));
        assert_eq!(pts[1].color, turbo_like(1.0));
    }

    #[test]
    fn colour_by_segment_needs_one_label_per_point() {
        let mut pts = vec![ScenePoint::default(); 2];
        color_by_segment(&mut pts, &[1]);
        assert_eq!(pts[0].color, [0; 4]);
        color_by_segment(&mut pts, &[1, 2]);
        assert_eq!(pts[1].color, segment_color(2));
    }
}
