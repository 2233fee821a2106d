//! Picking points on the CPU, and the two-point measure tool.
//!
//! All points are projected to the screen once per view change and binned into a uniform grid
//! of square cells (a counting sort into one flat array, no per-cell allocation). A query looks
//! only at the cells the pick circle touches. Building is one matrix-vector product per point
//! (about a millisecond for 100 k points); the viewport rebuilds only when the points, the view
//! or the viewport size change and the pointer is over the viewport, and never during a drag.
//!
//! Which point is "under the cursor": among the points whose drawn disc covers the cursor, the
//! nearest to the eye (it is the one you see); if no disc covers it, the point nearest on the
//! screen within the pick radius.

use glam::{Mat4, Vec2, Vec3};

use super::camera::project_with;
use super::scene::ScenePoint;

/// Picking constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PickParams {
    /// Largest cursor distance that still picks a point, screen points. Default 8: about a
    /// fingertip-free mouse tolerance used by common viewers (own choice).
    pub radius_px: f32,
    /// Grid cell size, screen points. Default 16: twice the pick radius, so a query touches at
    /// most 2 x 2 cells.
    pub cell_px: f32,
}

impl Default for PickParams {
    fn default() -> Self {
        Self { radius_px: 8.0, cell_px: 16.0 }
    }
}

/// A picked point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pick {
    /// Index into the scene's points.
    pub index: usize,
    /// Its world position, metres.
    pub position_m: Vec3,
    /// Its screen position.
    pub screen: Vec2,
    /// Its clip depth (0 near, 1 far).
    pub depth: f32,
}

#[derive(Clone, Copy, Debug)]
struct Entry {
    index: u32,
    screen: Vec2,
    depth: f32,
}

/// The points of one view binned by screen cell.
#[derive(Clone, Debug, Default)]
pub struct PickGrid {
    size: Vec2,
    cell_px: f32,
    cols: usize,
    rows: usize,
    /// `cell_start[c]..cell_start[c + 1]` are cell `c`'s entries.
    cell_start: Vec<u32>,
    entries: Vec<Entry>,
}

impl PickGrid {
    /// Projects `points` with `clip_from_world` into a viewport of `size` and bins those that
    /// land inside it. Non-finite points and points outside the view are left out.
    pub fn build(points: &[ScenePoint], clip_from_world: &Mat4, size: Vec2, params: &PickParams) -> Self {
        let cell_px = if params.cell_px.is_finite() && params.cell_px >= 1.0 { params.cell_px } else { 16.0 };
        if !(size.x >= 1.0 && size.y >= 1.0 && size.is_finite()) {
            return Self::default();
        }
        let cols = (size.x / cell_px).ceil() as usize;
        let rows = (size.y / cell_px).ceil() as usize;
        let mut projected: Vec<(u32, Entry)> = Vec::with_capacity(points.len());
        let mut counts = vec![0u32; cols * rows + 1];
        for (i, p) in points.iter().enumerate() {
            let Some(s) = project_with(clip_from_world, p.position(), size) else { continue };
            if !(s.pos.x >= 0.0 && s.pos.y >= 0.0 && s.pos.x < size.x && s.pos.y < size.y) {
                continue;
            }
            let cell = Self::cell_of(s.pos, cell_px, cols, rows);
            counts[cell + 1] += 1;
            projected.push((cell as u32, Entry { index: i as u32, screen: s.pos, depth: s.depth }));
        }
        for c in 1..counts.len() {
            counts[c] += counts[c - 1];
        }
        let cell_start = counts.clone();
        let mut fill = counts;
        let mut entries = vec![Entry { index: 0, screen: Vec2::ZERO, depth: 0.0 }; projected.len()];
        for (cell, e) in projected {
            let slot = &mut fill[cell as usize];
            entries[*slot as usize] = e;
            *slot += 1;
        }
        Self { size, cell_px, cols, rows, cell_start, entries }
    }

    fn cell_of(pos: Vec2, cell_px: f32, cols: usize, rows: usize) -> usize {
        let cx = ((pos.x / cell_px) as usize).min(cols.saturating_sub(1));
        let cy = ((pos.y / cell_px) as usize).min(rows.saturating_sub(1));
        cy * cols + cx
    }

    /// Number of points binned (those inside the view).
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no point is in view.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The point under `cursor` (see the module docs), with discs of `disc_radius_px` (half the
    /// drawn point size) and a pick radius of `params.radius_px`.
    pub fn pick(&self, points: &[ScenePoint], cursor: Vec2, disc_radius_px: f32, params: &PickParams) -> Option<Pick> {
        if self.entries.is_empty() || !cursor.is_finite() {
            return None;
        }
        let radius = params.radius_px.max(disc_radius_px).max(0.0);
        let lo = ((cursor - radius) / self.cell_px).floor();
        let hi = ((cursor + radius) / self.cell_px).floor();
        if hi.x < 0.0 || hi.y < 0.0 || lo.x >= self.cols as f32 || lo.y >= self.rows as f32 {
            return None;
        }
        let (x0, y0) = (lo.x.max(0.0) as usize, lo.y.max(0.0) as usize);
        let (x1, y1) = ((hi.x as usize).min(self.cols - 1), (hi.y as usize).min(self.rows - 1));
        // Best covering disc (by depth) and best nearby point (by screen distance, then depth).
        let mut covering: Option<&Entry> = None;
        let mut nearest: Option<(f32, &Entry)> = None;
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                let c = cy * self.cols + cx;
                let range = self.cell_start[c] as usize..self.cell_start[c + 1] as usize;
                for e in &self.entries[range] {
                    let d2 = e.screen.distance_squared(cursor);
                    if d2 <= disc_radius_px * disc_radius_px && covering.is_none_or(|b| e.depth < b.depth) {
                        covering = Some(e);
                    }
                    if d2 <= radius * radius
                        && nearest.is_none_or(|(bd, b)| d2.total_cmp(&bd).then(e.depth.total_cmp(&b.depth)).is_lt())
                    {
                        nearest = Some((d2, e));
                    }
                }
            }
        }
        let e = covering.or(nearest.map(|(_, e)| e))?;
        let p = points.get(e.index as usize)?;
        Some(Pick { index: e.index as usize, position_m: p.position(), screen: e.screen, depth: e.depth })
    }

    /// The viewport size the grid was built for.
    pub fn size(&self) -> Vec2 {
        self.size
    }
}

/// A measured segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    /// First point, world metres.
    pub a_m: Vec3,
    /// Second point, world metres.
    pub b_m: Vec3,
}

impl Measurement {
    /// Length in millimetres.
    pub fn distance_mm(&self) -> f32 {
        self.a_m.distance(self.b_m) * 1e3
    }
}

/// The measure tool: when on, the first click picks one end, the second the other; a third
/// click starts a new measurement.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeasureTool {
    /// Whether clicks measure (instead of doing nothing).
    pub enabled: bool,
    /// The first end, once picked.
    pub first_m: Option<Vec3>,
    /// The last complete measurement.
    pub result: Option<Measurement>,
}

impl MeasureTool {
    /// Handles a click on `point_m`.
    pub fn click(&mut self, point_m: Vec3) {
        if !self.enabled || !point_m.is_finite() {
            return;
        }
        match self.first_m.take() {
            None => {
                self.first_m = Some(point_m);
                self.result = None;
            }
            Some(a_m) => self.result = Some(Measurement { a_m, b_m: point_m }),
        }
    }

    /// Forgets the points picked so far.
    pub fn clear(&mut self) {
        self.first_m = None;
        self.result = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gui::viewport::camera::{CameraParams, OrbitCamera};

    fn pt(x: f32, y: f32, z: f32) -> ScenePoint {
        ScenePoint { position_m: [x, y, z], color: [255; 4] }
    }

    fn view() -> (Mat4, Vec2) {
        let cam = OrbitCamera { target_m: Vec3::ZERO, yaw_rad: 0.0, pitch_rad: 0.0, distance_m: 1.0 };
        let size = Vec2::new(400.0, 300.0);
        (cam.render_view(size.x / size.y, &CameraParams::default()).view_proj(), size)
    }

    #[test]
    fn picks_the_nearest_point_on_screen() {
        let (m, size) = view();
        // Looking from +x: world +y is screen right. Points 1 cm apart along y.
        let points: Vec<_> = (-5..=5).map(|i| pt(0.0, i as f32 * 0.01, 0.0)).collect();
        let params = PickParams::default();
        let grid = PickGrid::build(&points, &m, size, &params);
        assert_eq!(grid.len(), points.len());
        for (i, p) in points.iter().enumerate() {
            let s = project_with(&m, p.position(), size).unwrap();
            let pick = grid.pick(&points, s.pos + Vec2::new(1.5, -1.0), 0.5, &params).unwrap();
            assert_eq!(pick.index, i);
        }
        // Far from every point: nothing.
        assert!(grid.pick(&points, Vec2::new(10.0, 10.0), 0.5, &params).is_none());
    }

    #[test]
    fn a_covering_disc_prefers_the_front_point() {
        let (m, size) = view();
        // Two points on the same ray from the eye at (1, 0, 0): the nearer one wins even if
        // the farther one is a hair closer on screen.
        let points = vec![pt(-0.5, 0.0, 0.0), pt(0.5, 0.0005, 0.0)];
        let params = PickParams::default();
        let grid = PickGrid::build(&points, &m, size, &params);
        let s_far = project_with(&m, points[0].position(), size).unwrap();
        let pick = grid.pick(&points, s_far.pos, 3.0, &params).unwrap();
        assert_eq!(pick.index, 1);
    }

    #[test]
    fn hidden_and_bad_points_are_skipped() {
        let (m, size) = view();
        let points = vec![pt(f32::NAN, 0.0, 0.0), pt(5.0, 0.0, 0.0), pt(0.0, 100.0, 0.0)];
        let grid = PickGrid::build(&points, &m, size, &PickParams::default());
        assert!(grid.is_empty());
        assert!(PickGrid::build(&points, &m, Vec2::ZERO, &PickParams::default()).is_empty());
    }

    #[test]
    fn measure_two_clicks() {
        let mut tool = MeasureTool::default();
        tool.click(Vec3::ZERO);
        assert_eq!(tool.first_m, None, "disabled tool ignores clicks");
        tool.enabled = true;
        tool.click(Vec3::new(0.0, 0.0, 0.1));
        tool.click(Vec3::new(0.03, 0.0, 0.14));
        let r = tool.result.unwrap();
        assert!((r.distance_mm() - 50.0).abs() < 1e-3, "{}", r.distance_mm());
        tool.click(Vec3::ONE);
        assert!(tool.result.is_none() && tool.first_m == Some(Vec3::ONE));
    }
}
