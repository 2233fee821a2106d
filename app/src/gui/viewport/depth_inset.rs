//! A depth image shown as a small picture: Z16 counts through the depth colormap, no-depth
//! pixels black.
//!
//! The texture is kept in egui's memory under the widget's id and re-uploaded only when the
//! image content changes (a hash of the counts, size and range is compared each frame; hashing
//! 424 x 240 counts takes well under a millisecond).

use std::hash::{Hash, Hasher};

use egui::{Color32, ColorImage, TextureHandle, TextureOptions};

use super::colors::{NO_DATA_COLOR, depth_color};

/// The colour of one count: black for 0 (no depth), else the depth map over
/// `[0, max_depth_mm]` (counts are millimetres, the D435's default depth unit).
pub fn depth_pixel(z_mm: u16, max_depth_mm: f32) -> Color32 {
    let c = if z_mm == 0 { NO_DATA_COLOR } else { depth_color(f32::from(z_mm), 0.0, max_depth_mm) };
    Color32::from_rgb(c[0], c[1], c[2])
}

/// The colour image of a depth buffer, or `None` if the buffer does not hold
/// `width * height` counts or is empty.
pub fn depth_image(width: usize, height: usize, z16: &[u16], max_depth_mm: f32) -> Option<ColorImage> {
    if width == 0 || height == 0 || width.checked_mul(height)? != z16.len() {
        return None;
    }
    let pixels = z16.iter().map(|&z| depth_pixel(z, max_depth_mm)).collect();
    Some(ColorImage::new([width, height], pixels))
}

fn content_hash(width: usize, height: usize, z16: &[u16], max_depth_mm: f32) -> u64 {
    let mut h = std::hash::DefaultHasher::new();
    (width, height, max_depth_mm.to_bits()).hash(&mut h);
    z16.hash(&mut h);
    h.finish()
}

/// Shows a `width x height` depth image (row-major Z16 counts in millimetres, 0 = no depth)
/// scaled to the available width with its aspect ratio kept (never larger than 2x). A buffer of
/// the wrong size shows a one-line notice instead.
pub fn depth_inset_ui(ui: &mut egui::Ui, width: usize, height: usize, z16: &[u16], max_depth_mm: f32) -> egui::Response {
    let id = ui.scope_id().with("dorsal_depth_inset");
    let hash = content_hash(width, height, z16, max_depth_mm);
    let cached: Option<(u64, TextureHandle)> = ui.data(|d| d.get_temp(id));
    let texture = match cached {
        Some((h, tex)) if h == hash => tex,
        other => {
            let Some(image) = depth_image(width, height, z16, max_depth_mm) else {
                return ui.label(format!("depth image: {} counts for {width} x {height} px", z16.len()));
            };
            let tex = match other {
                Some((_, mut tex)) => {
                    tex.set(image, TextureOptions::NEAREST);
                    tex
                }
                None => ui.ctx().load_texture("dorsal_depth_inset", image, TextureOptions::NEAREST),
            };
            ui.data_mut(|d| d.insert_temp(id, (hash, tex.clone())));
            tex
        }
    };
    let aspect = height as f32 / width as f32;
    let w = ui.available_width().min(width as f32 * 2.0).max(1.0);
    ui.image((texture.id(), egui::vec2(w, w * aspect)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_checks_size_and_colours_zero_black() {
        assert!(depth_image(3, 2, &[0; 5], 1000.0).is_none());
        assert!(depth_image(0, 0, &[], 1000.0).is_none());
        let img = depth_image(2, 1, &[0, 500], 1000.0).unwrap();
        assert_eq!(img.size, [2, 1]);
        assert_eq!(img.pixels[0], Color32::BLACK);
        assert_ne!(img.pixels[1], Color32::BLACK);
        assert_eq!(depth_pixel(2000, 1000.0), depth_pixel(1000, 1000.0), "clamped at the far end");
    }
}
