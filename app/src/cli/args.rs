//! Parsing of the command line's small value lists (`x,y`, `x0,y0,z0,x1,y1,z1`). Errors name
//! the option and say what was expected.

use glam::{Vec2, Vec3};

/// Parses `n` comma-separated finite numbers for `option`.
pub fn parse_numbers(option: &str, text: &str, n: usize) -> Result<Vec<f32>, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != n {
        return Err(format!("{option}: expected {n} comma-separated numbers, got {} in \"{text}\"", parts.len()));
    }
    parts
        .iter()
        .enumerate()
        .map(|(i, p)| match p.parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!("{option}: value {} (\"{p}\") is not a finite number", i + 1)),
        })
        .collect()
}

/// `x0,y0,z0,x1,y1,z1` in metres: a box given by two opposite corners (any order).
pub fn parse_box_m(option: &str, text: &str) -> Result<(Vec3, Vec3), String> {
    let v = parse_numbers(option, text, 6)?;
    let a = Vec3::new(v[0], v[1], v[2]);
    let b = Vec3::new(v[3], v[4], v[5]);
    let (min, max) = (a.min(b), a.max(b));
    if (max - min).min_element() <= 0.0 {
        return Err(format!("{option}: the box {text} has no volume"));
    }
    Ok((min, max))
}

/// `x,y` in metres.
pub fn parse_vec2_m(option: &str, text: &str) -> Result<Vec2, String> {
    let v = parse_numbers(option, text, 2)?;
    Ok(Vec2::new(v[0], v[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_boxes_and_points_and_names_the_option_on_error() {
        let (min, max) = parse_box_m("--crop", "0.1,-0.2,0.9, -0.1,0.2,0.7").expect("valid box");
        assert_eq!(min, Vec3::new(-0.1, -0.2, 0.7));
        assert_eq!(max, Vec3::new(0.1, 0.2, 0.9));
        assert!(parse_box_m("--crop", "0,0,0,1,1").unwrap_err().contains("--crop"));
        assert!(parse_box_m("--crop", "0,0,0,1,0,1").unwrap_err().contains("no volume"));
        assert!(parse_vec2_m("--aim", "0.1,nan").unwrap_err().contains("value 2"));
        assert_eq!(parse_vec2_m("--aim", "0.07, 0.07").expect("ok"), Vec2::new(0.07, 0.07));
    }
}
