//! CPU mesh generators for the viewport's shapes (box, cylinder, sphere, quad), their wireframe
//! variants as line lists, and a schematic model of the prosthetic hand.
//!
//! Triangle meshes carry one normal per vertex (flat faces on boxes, quads and cylinder caps;
//! smooth on cylinder sides and spheres). Winding is not relied on: the viewport draws without
//! back-face culling and lights both sides.

use dorsal_core::Isometry3;
use dorsal_core::frames::WristRange;
use dorsal_core::hand::GraspType;
use glam::{Quat, Vec3};

use super::scene::{SceneShape, ShapeKind};

/// A mesh vertex as the GPU takes it (28 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MeshVertex {
    /// Position, world metres.
    pub position_m: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// sRGB colour with opacity.
    pub color: [u8; 4],
}

/// A line-list vertex as the GPU takes it (16 bytes); consecutive pairs are segments.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LineVertex {
    /// Position, world metres.
    pub position_m: [f32; 3],
    /// sRGB colour.
    pub color: [u8; 4],
}

/// An indexed triangle list.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    /// Vertices.
    pub vertices: Vec<MeshVertex>,
    /// Three indices per triangle.
    pub indices: Vec<u32>,
}

impl TriangleMesh {
    fn push(&mut self, p: Vec3, n: Vec3, color: [u8; 4]) -> u32 {
        let index = self.vertices.len() as u32;
        self.vertices.push(MeshVertex { position_m: p.to_array(), normal: n.to_array(), color });
        index
    }

    /// Appends another mesh (indices shifted).
    pub fn append(&mut self, other: &TriangleMesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.indices.extend(other.indices.iter().map(|i| i + base));
    }
}

/// Tessellation of the round shapes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshParams {
    /// Segments around a cylinder. Default 32: the silhouette of a 5 cm can is within 0.1 mm of
    /// a circle (r (1 - cos(pi / 32)) = 0.12 mm at r = 25 mm).
    pub cylinder_segments: u32,
    /// Latitude bands of a sphere. Default 16.
    pub sphere_rings: u32,
    /// Longitude segments of a sphere. Default 32 (as the cylinder).
    pub sphere_segments: u32,
    /// Latitude bands of a marker ball. Default 6: markers are a few pixels wide.
    pub marker_rings: u32,
    /// Longitude segments of a marker ball. Default 10.
    pub marker_segments: u32,
    /// Lines along the side of a wireframe cylinder. Default 8.
    pub cylinder_wire_sides: u32,
}

impl Default for MeshParams {
    fn default() -> Self {
        Self {
            cylinder_segments: 32,
            sphere_rings: 16,
            sphere_segments: 32,
            marker_rings: 6,
            marker_segments: 10,
            cylinder_wire_sides: 8,
        }
    }
}

/// Right-handed orthonormal axes from possibly unnormalised, non-orthogonal ones
/// (Gram-Schmidt on the first two; world axes stand in for degenerate input).
fn orthonormal_axes(axes: [Vec3; 3]) -> [Vec3; 3] {
    let a0 = axes[0].try_normalize().unwrap_or(Vec3::X);
    let a1 = (axes[1] - a0 * axes[1].dot(a0)).try_normalize().unwrap_or_else(|| a0.any_orthonormal_vector());
    let a2 = a0.cross(a1);
    // Keep the caller's third direction if it was given the other way round.
    let a2 = if axes[2].dot(a2) < 0.0 { -a2 } else { a2 };
    [a0, a1, a2]
}

/// A box: 6 faces x 4 vertices (flat normals), 36 indices.
pub fn box_mesh(center_m: Vec3, axes: [Vec3; 3], dims_m: Vec3, color: [u8; 4]) -> TriangleMesh {
    let ax = orthonormal_axes(axes);
    let half = dims_m.abs() * 0.5;
    let mut mesh = TriangleMesh::default();
    for k in 0..3 {
        for sign in [1.0f32, -1.0] {
            let n = ax[k] * sign;
            let (u, v) = (ax[(k + 1) % 3] * half[(k + 1) % 3], ax[(k + 2) % 3] * half[(k + 2) % 3]);
            let c = center_m + n * half[k];
            let i0 = mesh.push(c - u - v, n, color);
            let i1 = mesh.push(c + u - v, n, color);
            let i2 = mesh.push(c + u + v, n, color);
            let i3 = mesh.push(c - u + v, n, color);
            mesh.indices.extend([i0, i1, i2, i0, i2, i3]);
        }
    }
    mesh
}

/// A closed cylinder with `segments` sides: `4 * segments + 2` vertices (a smooth side ring at
/// each end, and each cap's ring plus its centre), `12 * segments` indices.
pub fn cylinder_mesh(
    center_m: Vec3,
    axis: Vec3,
    radius_m: f32,
    length_m: f32,
    segments: u32,
    color: [u8; 4],
) -> TriangleMesh {
    let n = segments.max(3);
    let a = axis.try_normalize().unwrap_or(Vec3::Z);
    let (u, v) = a.any_orthonormal_pair();
    let half = a * (length_m.abs() * 0.5);
    let r = radius_m.abs();
    let dir = |i: u32| {
        let t = i as f32 / n as f32 * std::f32::consts::TAU;
        u * t.cos() + v * t.sin()
    };
    let mut mesh = TriangleMesh::default();
    // Side: vertices 2i (bottom) and 2i + 1 (top).
    for i in 0..n {
        let d = dir(i);
        mesh.push(center_m - half + d * r, d, color);
        mesh.push(center_m + half + d * r, d, color);
    }
    for i in 0..n {
        let j = (i + 1) % n;
        let (b0, t0, b1, t1) = (2 * i, 2 * i + 1, 2 * j, 2 * j + 1);
        mesh.indices.extend([b0, b1, t1, b0, t1, t0]);
    }
    // Caps.
    for (end, normal) in [(center_m - half, -a), (center_m + half, a)] {
        let centre = mesh.push(end, normal, color);
        let first = mesh.vertices.len() as u32;
        for i in 0..n {
            mesh.push(end + dir(i) * r, normal, color);
        }
        for i in 0..n {
            mesh.indices.extend([centre, first + i, first + (i + 1) % n]);
        }
    }
    mesh
}

/// A UV sphere: `(rings + 1) * (segments + 1)` vertices, `6 * rings * segments` indices
/// (the pole triangles are degenerate, which costs nothing visible).
pub fn sphere_mesh(center_m: Vec3, radius_m: f32, rings: u32, segments: u32, color: [u8; 4]) -> TriangleMesh {
    let (rings, segments) = (rings.max(2), segments.max(3));
    let r = radius_m.abs();
    let mut mesh = TriangleMesh::default();
    for i in 0..=rings {
        let polar = i as f32 / rings as f32 * std::f32::consts::PI;
        let (sp, cp) = polar.sin_cos();
        for j in 0..=segments {
            let az = j as f32 / segments as f32 * std::f32::consts::TAU;
            let (sa, ca) = az.sin_cos();
            let n = Vec3::new(sp * ca, sp * sa, cp);
            mesh.push(center_m + n * r, n, color);
        }
    }
    let row = segments + 1;
    for i in 0..rings {
        for j in 0..segments {
            let (a, b) = (i * row + j, (i + 1) * row + j);
            mesh.indices.extend([a, b, b + 1, a, b + 1, a + 1]);
        }
    }
    mesh
}

/// A planar quad: 4 vertices, 6 indices, the normal from its diagonals (`+z` if degenerate).
pub fn quad_mesh(corners_m: [Vec3; 4], color: [u8; 4]) -> TriangleMesh {
    let n = (corners_m[2] - corners_m[0]).cross(corners_m[3] - corners_m[1]).try_normalize().unwrap_or(Vec3::Z);
    let mut mesh = TriangleMesh::default();
    for c in corners_m {
        mesh.push(c, n, color);
    }
    mesh.indices.extend([0, 1, 2, 0, 2, 3]);
    mesh
}

fn segment(out: &mut Vec<LineVertex>, a: Vec3, b: Vec3, color: [u8; 4]) {
    out.push(LineVertex { position_m: a.to_array(), color });
    out.push(LineVertex { position_m: b.to_array(), color });
}

fn circle(out: &mut Vec<LineVertex>, centre: Vec3, u: Vec3, v: Vec3, r: f32, n: u32, color: [u8; 4]) {
    let at = |i: u32| {
        let t = i as f32 / n as f32 * std::f32::consts::TAU;
        centre + (u * t.cos() + v * t.sin()) * r
    };
    for i in 0..n {
        segment(out, at(i), at(i + 1), color);
    }
}

/// The 12 edges of a box (24 vertices).
pub fn box_edges(center_m: Vec3, axes: [Vec3; 3], dims_m: Vec3, color: [u8; 4]) -> Vec<LineVertex> {
    let ax = orthonormal_axes(axes);
    let half = dims_m.abs() * 0.5;
    let corner = |sx: f32, sy: f32, sz: f32| {
        center_m + ax[0] * (half.x * sx) + ax[1] * (half.y * sy) + ax[2] * (half.z * sz)
    };
    let mut out = Vec::with_capacity(24);
    for s in [-1.0f32, 1.0] {
        for t in [-1.0f32, 1.0] {
            segment(&mut out, corner(-1.0, s, t), corner(1.0, s, t), color);
            segment(&mut out, corner(s, -1.0, t), corner(s, 1.0, t), color);
            segment(&mut out, corner(s, t, -1.0), corner(s, t, 1.0), color);
        }
    }
    out
}

/// A wireframe cylinder: both end circles (`segments` each) and `sides` lines along it.
pub fn cylinder_edges(
    center_m: Vec3,
    axis: Vec3,
    radius_m: f32,
    length_m: f32,
    segments: u32,
    sides: u32,
    color: [u8; 4],
) -> Vec<LineVertex> {
    let n = segments.max(3);
    let a = axis.try_normalize().unwrap_or(Vec3::Z);
    let (u, v) = a.any_orthonormal_pair();
    let half = a * (length_m.abs() * 0.5);
    let r = radius_m.abs();
    let mut out = Vec::new();
    circle(&mut out, center_m - half, u, v, r, n, color);
    circle(&mut out, center_m + half, u, v, r, n, color);
    for i in 0..sides {
        let t = i as f32 / sides.max(1) as f32 * std::f32::consts::TAU;
        let d = (u * t.cos() + v * t.sin()) * r;
        segment(&mut out, center_m - half + d, center_m + half + d, color);
    }
    out
}

/// A wireframe sphere: three orthogonal great circles of `segments` each.
pub fn sphere_edges(center_m: Vec3, radius_m: f32, segments: u32, color: [u8; 4]) -> Vec<LineVertex> {
    let n = segments.max(3);
    let r = radius_m.abs();
    let mut out = Vec::new();
    circle(&mut out, center_m, Vec3::X, Vec3::Y, r, n, color);
    circle(&mut out, center_m, Vec3::Y, Vec3::Z, r, n, color);
    circle(&mut out, center_m, Vec3::Z, Vec3::X, r, n, color);
    out
}

/// The 4 edges of a quad.
pub fn quad_edges(corners_m: [Vec3; 4], color: [u8; 4]) -> Vec<LineVertex> {
    let mut out = Vec::with_capacity(8);
    for i in 0..4 {
        segment(&mut out, corners_m[i], corners_m[(i + 1) % 4], color);
    }
    out
}

/// The filled mesh of a shape (its wireframe flag is not looked at).
pub fn shape_triangles(shape: &SceneShape, params: &MeshParams) -> TriangleMesh {
    match shape.kind {
        ShapeKind::Box { center_m, axes, dims_m } => box_mesh(center_m, axes, dims_m, shape.color),
        ShapeKind::Cylinder { center_m, axis, radius_m, length_m } => {
            cylinder_mesh(center_m, axis, radius_m, length_m, params.cylinder_segments, shape.color)
        }
        ShapeKind::Sphere { center_m, radius_m } => {
            sphere_mesh(center_m, radius_m, params.sphere_rings, params.sphere_segments, shape.color)
        }
        ShapeKind::Quad { corners_m } => quad_mesh(corners_m, shape.color),
    }
}

/// The wireframe of a shape (its wireframe flag is not looked at).
pub fn shape_lines(shape: &SceneShape, params: &MeshParams) -> Vec<LineVertex> {
    match shape.kind {
        ShapeKind::Box { center_m, axes, dims_m } => box_edges(center_m, axes, dims_m, shape.color),
        ShapeKind::Cylinder { center_m, axis, radius_m, length_m } => cylinder_edges(
            center_m,
            axis,
            radius_m,
            length_m,
            params.cylinder_segments,
            params.cylinder_wire_sides,
            shape.color,
        ),
        ShapeKind::Sphere { center_m, radius_m } => {
            sphere_edges(center_m, radius_m, params.sphere_segments, shape.color)
        }
        ShapeKind::Quad { corners_m } => quad_edges(corners_m, shape.color),
    }
}

/// Whether a shape's vertices are all finite (non-finite shapes are skipped by the viewport).
pub fn shape_is_finite(shape: &SceneShape) -> bool {
    match shape.kind {
        ShapeKind::Box { center_m, axes, dims_m } => {
            center_m.is_finite() && dims_m.is_finite() && axes.iter().all(|a| a.is_finite())
        }
        ShapeKind::Cylinder { center_m, axis, radius_m, length_m } => {
            center_m.is_finite() && axis.is_finite() && radius_m.is_finite() && length_m.is_finite()
        }
        ShapeKind::Sphere { center_m, radius_m } => center_m.is_finite() && radius_m.is_finite(),
        ShapeKind::Quad { corners_m } => corners_m.iter().all(|c| c.is_finite()),
    }
}

/// Sizes and colours of the schematic hand. The paper gives no dimensions of the Michelangelo
/// hand; these are rounded estimates of an adult hand of that size (own measurements of a
/// medium adult hand), good enough to see the wrist angle and the aperture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandModelParams {
    /// Palm (metacarpus) length along the forearm. Default 90 mm.
    pub palm_length_m: f32,
    /// Palm width (across the knuckles). Default 85 mm.
    pub palm_width_m: f32,
    /// Palm thickness (dorsum to palm). Default 30 mm.
    pub palm_thickness_m: f32,
    /// Length of the finger block (the fingers move together on the Michelangelo). Default
    /// 80 mm.
    pub finger_length_m: f32,
    /// Width of the finger block. Default 75 mm.
    pub finger_width_m: f32,
    /// Thickness of the finger block. Default 20 mm.
    pub finger_thickness_m: f32,
    /// Thumb length. Default 60 mm.
    pub thumb_length_m: f32,
    /// Thumb width and thickness. Default 22 mm.
    pub thumb_width_m: f32,
    /// Forearm (socket) radius. Default 38 mm.
    pub forearm_radius_m: f32,
    /// Forearm length drawn behind the wrist. Default 150 mm.
    pub forearm_length_m: f32,
    /// Wrist range (turns the hand as `dorsal_core::frames::socket_from_camera` turns the
    /// camera).
    pub wrist_range: WristRange,
    /// Palm and finger colour (light grey, opaque).
    pub hand_color: [u8; 4],
    /// Thumb colour (orange, so the wrist angle reads at a glance).
    pub thumb_color: [u8; 4],
    /// Forearm colour (translucent grey).
    pub forearm_color: [u8; 4],
}

impl Default for HandModelParams {
    fn default() -> Self {
        Self {
            palm_length_m: 0.090,
            palm_width_m: 0.085,
            palm_thickness_m: 0.030,
            finger_length_m: 0.080,
            finger_width_m: 0.075,
            finger_thickness_m: 0.020,
            thumb_length_m: 0.060,
            thumb_width_m: 0.022,
            forearm_radius_m: 0.038,
            forearm_length_m: 0.150,
            wrist_range: WristRange::default(),
            hand_color: [205, 200, 195, 255],
            thumb_color: [235, 140, 50, 255],
            forearm_color: [160, 160, 170, 110],
        }
    }
}

/// A schematic hand on the forearm: the forearm (static, translucent), the palm, the finger
/// block and the thumb, turned by the wrist and opened to `aperture_mm` in the given grasp.
///
/// Frames: the socket frame (x right, y down, z forward along the forearm, origin at the wrist;
/// `dorsal_core::frames`). The hand turns about socket z by `wrist_rad - pronation_max` (as the
/// camera does in `socket_from_camera`), so at full pronation the hand frame equals the socket
/// frame: dorsum up (-y), palm down (+y), thumb on the +x side (which puts the thumb up at
/// neutral, as `dorsal_core::frames` describes). Palmar: the thumb lies under the finger block,
/// opposed across y, `aperture` between their facing sides. Lateral: the fingers are curled
/// under the palm and the thumb sits beside the index side (+x), `aperture` between them across
/// x. The aperture is clamped to `[0, grasp.max_aperture_mm()]` and the wrist to its range.
/// Non-finite input gives no shapes.
pub fn hand_model(
    world_from_socket: &Isometry3,
    wrist_rad: f32,
    aperture_mm: f32,
    grasp: GraspType,
    params: &HandModelParams,
) -> Vec<SceneShape> {
    if !(wrist_rad.is_finite() && aperture_mm.is_finite()) {
        return Vec::new();
    }
    let p = params;
    let aperture_m = aperture_mm.clamp(0.0, grasp.max_aperture_mm()) * 1e-3;
    let wrist = p.wrist_range.clamp(wrist_rad);
    let socket_from_hand = Isometry3::from_rotation(Quat::from_rotation_z(wrist - p.wrist_range.pronation_max_rad));
    let world_from_hand = *world_from_socket * socket_from_hand;
    let hand_box = |centre: Vec3, dims: Vec3, color: [u8; 4]| SceneShape {
        kind: ShapeKind::Box {
            center_m: world_from_hand.transform_point(centre),
            axes: [Vec3::X, Vec3::Y, Vec3::Z].map(|a| world_from_hand.transform_vector(a)),
            dims_m: dims,
        },
        color,
        wireframe: false,
    };
    let mut shapes = vec![SceneShape {
        kind: ShapeKind::Cylinder {
            center_m: world_from_socket.transform_point(Vec3::new(0.0, 0.0, -p.forearm_length_m * 0.5)),
            axis: world_from_socket.transform_vector(Vec3::Z),
            radius_m: p.forearm_radius_m,
            length_m: p.forearm_length_m,
        },
        color: p.forearm_color,
        wireframe: false,
    }];
    shapes.push(hand_box(
        Vec3::new(0.0, 0.0, p.palm_length_m * 0.5),
        Vec3::new(p.palm_width_m, p.palm_thickness_m, p.palm_length_m),
        p.hand_color,
    ));
    let thumb_dims = Vec3::new(p.thumb_width_m, p.thumb_width_m, p.thumb_length_m);
    match grasp {
        GraspType::Palmar => {
            // Fingers straight ahead, level with the palm; the thumb under them, opposed.
            let finger_centre = Vec3::new(0.0, 0.0, p.palm_length_m + p.finger_length_m * 0.5);
            shapes.push(hand_box(
                finger_centre,
                Vec3::new(p.finger_width_m, p.finger_thickness_m, p.finger_length_m),
                p.hand_color,
            ));
            let thumb_y = p.finger_thickness_m * 0.5 + aperture_m + p.thumb_width_m * 0.5;
            let thumb_z = p.palm_length_m + p.finger_length_m - p.thumb_length_m * 0.5;
            shapes.push(hand_box(Vec3::new(0.0, thumb_y, thumb_z), thumb_dims, p.thumb_color));
        }
        GraspType::Lateral => {
            // Fingers curled under the front of the palm (lying across x); the thumb beside the
            // index side (+x), pointing forward.
            let finger_y = p.palm_thickness_m * 0.5 + p.finger_thickness_m * 0.5;
            let finger_z = p.palm_length_m - p.finger_thickness_m * 0.5;
            shapes.push(hand_box(
                Vec3::new(0.0, finger_y, finger_z),
                Vec3::new(p.finger_width_m, p.finger_thickness_m, p.finger_thickness_m * 2.0),
                p.hand_color,
            ));
            let thumb_x = p.finger_width_m * 0.5 + aperture_m + p.thumb_width_m * 0.5;
            let thumb_z = p.palm_length_m - p.thumb_length_m * 0.5 + p.finger_thickness_m;
            shapes.push(hand_box(Vec3::new(thumb_x, finger_y, thumb_z), thumb_dims, p.thumb_color));
        }
    }
    shapes
}

#[cfg(test)]
mod tests {
    use super::*;

    const WHITE: [u8; 4] = [255; 4];

    fn assert_unit_normals(mesh: &TriangleMesh) {
        for v in &mesh.vertices {
            let n = Vec3::from_array(v.normal).length();
            assert!((n - 1.0).abs() < 1e-5, "normal length {n}");
        }
        assert!(mesh.indices.iter().all(|&i| (i as usize) < mesh.vertices.len()));
        assert_eq!(mesh.indices.len() % 3, 0);
    }

    #[test]
    fn box_counts_normals_and_extent() {
        let axes = [Vec3::X * 3.0, Vec3::new(0.1, 1.0, 0.0), Vec3::Z];
        let m = box_mesh(Vec3::ONE, axes, Vec3::new(2.0, 4.0, 6.0), WHITE);
        assert_eq!((m.vertices.len(), m.indices.len()), (24, 36));
        assert_unit_normals(&m);
        let max_x = m.vertices.iter().map(|v| v.position_m[0]).fold(f32::MIN, f32::max);
        assert!((max_x - 2.0).abs() < 0.5, "{max_x}");
        // Each face's normal points away from the centre.
        for v in &m.vertices {
            let out = Vec3::from_array(v.position_m) - Vec3::ONE;
            assert!(out.dot(Vec3::from_array(v.normal)) > 0.0);
        }
        assert_eq!(box_edges(Vec3::ZERO, axes, Vec3::ONE, WHITE).len(), 24);
    }

    #[test]
    fn cylinder_counts_and_radius() {
        let n = 16;
        let m = cylinder_mesh(Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), 0.5, 2.0, n, WHITE);
        assert_eq!(m.vertices.len() as u32, 4 * n + 2);
        assert_eq!(m.indices.len() as u32, 12 * n);
        assert_unit_normals(&m);
        for v in &m.vertices[..(2 * n as usize)] {
            let p = Vec3::from_array(v.position_m);
            assert!((p.truncate().length() - 0.5).abs() < 1e-5);
            assert!((p.z.abs() - 1.0).abs() < 1e-5);
        }
        let e = cylinder_edges(Vec3::ZERO, Vec3::Z, 0.5, 2.0, n, 4, WHITE);
        assert_eq!(e.len() as u32, 2 * (2 * n + 4));
    }

    #[test]
    fn sphere_counts_and_normals_point_out() {
        let m = sphere_mesh(Vec3::new(1.0, 2.0, 3.0), 0.25, 8, 12, WHITE);
        assert_eq!(m.vertices.len(), 9 * 13);
        assert_eq!(m.indices.len(), 6 * 8 * 12);
        assert_unit_normals(&m);
        for v in &m.vertices {
            let d = Vec3::from_array(v.position_m) - Vec3::new(1.0, 2.0, 3.0);
            assert!((d.length() - 0.25).abs() < 1e-5);
            assert!((d / 0.25 - Vec3::from_array(v.normal)).length() < 1e-4);
        }
        assert_eq!(sphere_edges(Vec3::ZERO, 1.0, 10, WHITE).len(), 60);
    }

    #[test]
    fn quad_normal_and_degenerate() {
        let c = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let m = quad_mesh(c, WHITE);
        assert_eq!((m.vertices.len(), m.indices.len()), (4, 6));
        assert!((Vec3::from_array(m.vertices[0].normal) - Vec3::Z).length() < 1e-6);
        let flat = quad_mesh([Vec3::ZERO; 4], WHITE);
        assert_unit_normals(&flat);
        assert_eq!(quad_edges(c, WHITE).len(), 8);
    }

    fn thumb_centre(shapes: &[SceneShape]) -> Vec3 {
        match shapes.last().unwrap().kind {
            ShapeKind::Box { center_m, .. } => center_m,
            _ => panic!("thumb is a box"),
        }
    }

    #[test]
    fn hand_model_opens_and_turns() {
        let params = HandModelParams::default();
        let range = params.wrist_range;
        let socket = Isometry3::IDENTITY;
        let closed = hand_model(&socket, range.pronation_max_rad, 0.0, GraspType::Palmar, &params);
        let open = hand_model(&socket, range.pronation_max_rad, 80.0, GraspType::Palmar, &params);
        assert_eq!(closed.len(), 4);
        // Palmar: the thumb moves down (+y) by the aperture.
        let d = thumb_centre(&open) - thumb_centre(&closed);
        assert!((d - Vec3::new(0.0, 0.080, 0.0)).length() < 1e-5, "{d}");
        // Clamped to the grasp's largest aperture.
        let wide = hand_model(&socket, range.pronation_max_rad, 500.0, GraspType::Lateral, &params);
        let shut = hand_model(&socket, range.pronation_max_rad, 0.0, GraspType::Lateral, &params);
        let d = thumb_centre(&wide) - thumb_centre(&shut);
        assert!((d.x - GraspType::Lateral.max_aperture_mm() * 1e-3).abs() < 1e-5, "{d}");
        // At neutral the hand is turned a quarter: the thumb is above the wrist axis (-y).
        let neutral = hand_model(&socket, 0.0, 50.0, GraspType::Lateral, &params);
        assert!(thumb_centre(&neutral).y < -0.04, "{}", thumb_centre(&neutral));
        assert!(hand_model(&socket, f32::NAN, 10.0, GraspType::Palmar, &params).is_empty());
    }
}
