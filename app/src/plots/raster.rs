//! SVG to PNG with `resvg`, drawing text with the Ubuntu Light font egui ships
//! (`epaint_default_fonts`), so no system font is needed and the pictures are the same on every
//! machine.

/// Why a figure could not be rasterised.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    /// The SVG did not parse.
    #[error("SVG not understood: {0}")]
    Svg(String),
    /// The picture size is zero or too large for the scale.
    #[error("cannot make a {width} x {height} px picture")]
    Size {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
    },
    /// PNG encoding failed.
    #[error("PNG encoding failed: {0}")]
    Png(String),
}

/// Largest picture side, px (a guard against absurd scales).
pub const MAX_SIDE_PX: u32 = 16_384;

/// Renders `svg` at `scale` (2.0 = twice the SVG's pixel size) to PNG bytes.
pub fn svg_to_png(svg: &str, scale: f32) -> Result<Vec<u8>, RasterError> {
    render_svg(svg, scale)?.encode_png().map_err(|e| RasterError::Png(e.to_string()))
}

/// Renders `svg` at `scale` to a premultiplied RGBA picture.
pub fn render_svg(svg: &str, scale: f32) -> Result<resvg::tiny_skia::Pixmap, RasterError> {
    let mut options = resvg::usvg::Options::default();
    let db = options.fontdb_mut();
    db.load_font_data(epaint_default_fonts::UBUNTU_LIGHT.to_vec());
    db.set_sans_serif_family("Ubuntu");
    options.font_family = "Ubuntu".to_string();
    let tree = resvg::usvg::Tree::from_str(svg, &options).map_err(|e| RasterError::Svg(e.to_string()))?;
    let size = tree.size();
    let (width, height) = ((size.width() * scale).ceil() as u32, (size.height() * scale).ceil() as u32);
    if !(scale.is_finite() && scale > 0.0) || width == 0 || height == 0 || width > MAX_SIDE_PX || height > MAX_SIDE_PX
    {
        return Err(RasterError::Size { width, height });
    }
    let mut pixmap = resvg::tiny_skia::Pixmap::new(width, height).ok_or(RasterError::Size { width, height })?;
    resvg::render(&tree, resvg::tiny_skia::Transform::from_scale(scale, scale), &mut pixmap.as_mut());
    Ok(pixmap)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_text_and_shapes_and_rejects_bad_input() {
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="40" height="20"><rect width="40" height="20" fill="white"/><text x="2" y="15" font-size="14">TAT</text></svg>"#;
        let png = svg_to_png(svg, 2.0).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        // Width and height from the IHDR chunk: 80 x 40.
        assert_eq!(u32::from_be_bytes([png[16], png[17], png[18], png[19]]), 80);
        assert_eq!(u32::from_be_bytes([png[20], png[21], png[22], png[23]]), 40);
        // The text was drawn: dark pixels where it stands, none at the right edge.
        let pixmap = render_svg(svg, 1.0).unwrap();
        let dark = |x: u32, y: u32| pixmap.pixel(x, y).is_some_and(|p| p.red() < 128);
        assert!((2..28).any(|x| (4..16).any(|y| dark(x, y))), "no glyph drawn");
        assert!(!(36..40).any(|x| (0..20).any(|y| dark(x, y))));
        assert!(matches!(svg_to_png("not svg", 1.0), Err(RasterError::Svg(_))));
        assert!(matches!(svg_to_png(svg, 0.0), Err(RasterError::Size { .. })));
    }
}
