//! The viewport's wgpu side, run through egui's paint callback (`egui_wgpu::CallbackTrait`).
//!
//! `prepare` (before egui's render pass) uploads what changed and draws the 3D scene into an
//! offscreen colour + depth texture of the viewport's size; `paint` (inside egui's pass) copies
//! that texture onto the screen with one full-viewport triangle. The offscreen pass brings its
//! own depth buffer, so egui's pass needs none and no MSAA (eframe's defaults), and when nothing
//! changed since the last frame (same data generations, camera, size and settings) the 3D pass
//! is skipped and only the copy runs.
//!
//! Points are instanced screen-space quads: one 16-byte instance per point (the
//! [`ScenePoint`] bytes as they are), a four-vertex triangle strip made up in the vertex shader
//! from `vertex_index`, offset in clip space by the point size in pixels. WebGPU's point-list
//! primitive is always exactly one pixel wide, so it cannot honour an adjustable point size;
//! quads cost four vertex-shader runs per point (400 k tiny invocations for 100 k points) and
//! need no index or corner buffer. Round points discard the quad's corners in the fragment
//! shader. (Pulling six vertices per point from a storage buffer instead, with no instancing,
//! was measured slower on lavapipe: 275 against 174 ms of CPU per 100 k-point frame.)
//!
//! Draw order: opaque meshes, points, lines (all depth-tested and depth-writing), then the
//! translucent meshes one shape at a time from back to front, depth-tested without depth
//! writes, with alpha blending.
//!
//! Colours stay in sRGB (gamma) bytes end to end, as egui's own rendering does; if egui's
//! target is an sRGB format the copy converts to linear first.

use std::num::NonZeroU64;
use std::ops::Range;
use std::sync::Arc;

use egui_wgpu::wgpu;
use egui_wgpu::{CallbackResources, CallbackTrait, ScreenDescriptor};
use glam::Vec3;

use super::meshes::{LineVertex, MeshVertex, TriangleMesh};
use super::scene::ScenePoint;

/// Offscreen colour format (gamma-space bytes, like egui's own target).
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Offscreen depth format.
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The uniforms of the 3D pass (96 bytes, matches `Uniforms` in the shader).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Uniforms {
    /// Clip from world, column-major.
    pub clip_from_world: [[f32; 4]; 4],
    /// Eye position (xyz, metres; w unused), for the headlight.
    pub eye_m: [f32; 4],
    /// Viewport size in physical pixels.
    pub viewport_px: [f32; 2],
    /// Point size in physical pixels.
    pub point_size_px: f32,
    /// 1 = round points, 0 = square.
    pub round_points: f32,
}

/// The points as uploaded: their change counter and the finite points.
#[derive(Debug, Default)]
pub struct PointsUpload {
    /// The scene's `generation` they come from.
    pub generation: u64,
    /// Finite points only.
    pub points: Vec<ScenePoint>,
}

/// Lines and meshes as uploaded.
#[derive(Debug, Default)]
pub struct OverlayUpload {
    /// Change counter (the viewport's own, bumped whenever the scene's overlay generation or
    /// the mesh settings change).
    pub generation: u64,
    /// Line list.
    pub lines: Vec<LineVertex>,
    /// All opaque triangles.
    pub opaque: TriangleMesh,
    /// All translucent triangles.
    pub translucent: TriangleMesh,
    /// Per translucent shape: its index range in `translucent.indices` and its centre (for
    /// sorting back to front).
    pub translucent_shapes: Vec<(Range<u32>, Vec3)>,
}

/// Everything one frame of one viewport needs on the GPU side.
#[derive(Debug, Clone)]
pub struct FrameRequest {
    /// Which viewport (several may share the resources).
    pub target_id: u64,
    /// Offscreen size, physical pixels.
    pub size_px: [u32; 2],
    /// Camera and point settings.
    pub uniforms: Uniforms,
    /// Background colour, sRGB 0..1.
    pub clear_rgb: [f32; 3],
    /// The points.
    pub points: Arc<PointsUpload>,
    /// Lines and meshes.
    pub overlay: Arc<OverlayUpload>,
    /// Translucent shapes (indices into `overlay.translucent_shapes`), back to front.
    pub translucent_order: Arc<Vec<u32>>,
}

impl FrameRequest {
    fn render_key(&self) -> RenderKey {
        RenderKey {
            size_px: self.size_px,
            uniforms: self.uniforms,
            clear_rgb: self.clear_rgb,
            points_generation: self.points.generation,
            overlay_generation: self.overlay.generation,
            translucent_order: self.translucent_order.clone(),
        }
    }
}

/// What the last offscreen picture was drawn from.
#[derive(Debug, Clone, PartialEq)]
struct RenderKey {
    size_px: [u32; 2],
    uniforms: Uniforms,
    clear_rgb: [f32; 3],
    points_generation: u64,
    overlay_generation: u64,
    translucent_order: Arc<Vec<u32>>,
}

/// A GPU buffer that grows (to the next power of two) and is rewritten in place otherwise.
#[derive(Debug, Default)]
struct GrowBuffer {
    buffer: Option<wgpu::Buffer>,
    /// Elements (not bytes) currently valid.
    len: u32,
}

impl GrowBuffer {
    fn write<T: bytemuck::Pod>(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        usage: wgpu::BufferUsages,
        label: &str,
        data: &[T],
    ) {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        self.len = data.len() as u32;
        if bytes.is_empty() {
            return;
        }
        let needed = bytes.len() as u64;
        let fits = self.buffer.as_ref().is_some_and(|b| b.size() >= needed);
        if !fits {
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: needed.next_power_of_two().max(256),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        if let Some(buffer) = &self.buffer {
            queue.write_buffer(buffer, 0, bytes);
        }
    }

    fn slice(&self) -> Option<(wgpu::BufferSlice<'_>, u32)> {
        let buffer = self.buffer.as_ref()?;
        (self.len > 0).then(|| (buffer.slice(..), self.len))
    }
}

/// One viewport's offscreen target and buffers.
#[derive(Debug)]
struct Target {
    size_px: [u32; 2],
    color: wgpu::TextureView,
    depth: wgpu::TextureView,
    blit_bind_group: wgpu::BindGroup,
    uniform_buffer: wgpu::Buffer,
    uniform_bind_group: wgpu::BindGroup,
    points: GrowBuffer,
    points_generation: Option<u64>,
    lines: GrowBuffer,
    opaque_vertices: GrowBuffer,
    opaque_indices: GrowBuffer,
    translucent_vertices: GrowBuffer,
    translucent_indices: GrowBuffer,
    translucent_ranges: Vec<Range<u32>>,
    overlay_generation: Option<u64>,
    last_key: Option<RenderKey>,
}

/// Pipelines shared by all viewports, plus the per-viewport targets. Lives in egui-wgpu's
/// callback resources.
#[derive(Debug)]
pub struct ViewportResources {
    uniform_layout: wgpu::BindGroupLayout,
    blit_layout: wgpu::BindGroupLayout,
    points: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    opaque: wgpu::RenderPipeline,
    translucent: wgpu::RenderPipeline,
    blit: wgpu::RenderPipeline,
    targets: std::collections::HashMap<u64, Target>,
    max_texture_px: u32,
    /// How many times the 3D pass actually ran (for tests of the skip logic).
    pub passes_rendered: u64,
}

const SHADER: &str = r#"
struct Uniforms {
    clip_from_world: mat4x4<f32>,
    eye_m: vec4<f32>,
    viewport_px: vec2<f32>,
    point_size_px: f32,
    round_points: f32,
};
@group(0) @binding(0) var<uniform> u: Uniforms;

struct PointOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) corner: vec2<f32>,
};

@vertex
fn vs_point(@builtin(vertex_index) vi: u32, @location(0) pos: vec3<f32>, @location(1) color: vec4<f32>) -> PointOut {
    // A triangle strip of four corners.
    var corners = array<vec2<f32>, 4>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(-1.0, 1.0), vec2<f32>(1.0, 1.0));
    let c = corners[vi];
    let clip = u.clip_from_world * vec4<f32>(pos, 1.0);
    var out: PointOut;
    out.clip = vec4<f32>(clip.xy + c * (u.point_size_px / u.viewport_px) * clip.w, clip.zw);
    out.color = color;
    out.corner = c;
    return out;
}

@fragment
fn fs_point(in: PointOut) -> @location(0) vec4<f32> {
    if (u.round_points > 0.5 && dot(in.corner, in.corner) > 1.0) {
        discard;
    }
    return vec4<f32>(in.color.rgb, 1.0);
}

struct LineOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_line(@location(0) pos: vec3<f32>, @location(1) color: vec4<f32>) -> LineOut {
    var out: LineOut;
    out.clip = u.clip_from_world * vec4<f32>(pos, 1.0);
    out.color = color;
    return out;
}

@fragment
fn fs_line(in: LineOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color.rgb, 1.0);
}

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

@vertex
fn vs_mesh(@location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>, @location(2) color: vec4<f32>) -> MeshOut {
    var out: MeshOut;
    out.clip = u.clip_from_world * vec4<f32>(pos, 1.0);
    out.world = pos;
    out.normal = normal;
    out.color = color;
    return out;
}

// Headlight: light from the eye, both sides lit; 35 % ambient.
@fragment
fn fs_mesh(in: MeshOut) -> @location(0) vec4<f32> {
    let to_eye = normalize(u.eye_m.xyz - in.world);
    let n = normalize(in.normal);
    let shade = 0.35 + 0.65 * abs(dot(n, to_eye));
    return vec4<f32>(in.color.rgb * shade, in.color.a);
}

struct BlitOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@group(0) @binding(0) var offscreen: texture_2d<f32>;

@vertex
fn vs_blit(@builtin(vertex_index) vi: u32) -> BlitOut {
    // One triangle covering the viewport: uv (0,0) top-left .. (1,1) bottom-right.
    let uv = vec2<f32>(f32((vi << 1u) & 2u), f32(vi & 2u));
    var out: BlitOut;
    out.clip = vec4<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    out.uv = uv;
    return out;
}

fn load(uv: vec2<f32>) -> vec4<f32> {
    let dims = vec2<f32>(textureDimensions(offscreen));
    let px = clamp(vec2<i32>(uv * dims), vec2<i32>(0, 0), vec2<i32>(dims) - vec2<i32>(1, 1));
    return textureLoad(offscreen, px, 0);
}

@fragment
fn fs_blit(in: BlitOut) -> @location(0) vec4<f32> {
    return vec4<f32>(load(in.uv).rgb, 1.0);
}

fn to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

@fragment
fn fs_blit_srgb(in: BlitOut) -> @location(0) vec4<f32> {
    return vec4<f32>(to_linear(load(in.uv).rgb), 1.0);
}
"#;

fn depth_state(write: bool) -> Option<wgpu::DepthStencilState> {
    Some(wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(wgpu::CompareFunction::LessEqual),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
    })
}

struct PipelineSpec<'a> {
    label: &'a str,
    vs: &'a str,
    fs: &'a str,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    topology: wgpu::PrimitiveTopology,
    depth: Option<wgpu::DepthStencilState>,
    blend: Option<wgpu::BlendState>,
    format: wgpu::TextureFormat,
}

fn pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    spec: PipelineSpec<'_>,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(spec.label),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(spec.vs),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            buffers: spec.buffers,
        },
        primitive: wgpu::PrimitiveState { topology: spec.topology, cull_mode: None, ..Default::default() },
        depth_stencil: spec.depth,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(spec.fs),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: spec.format,
                blend: spec.blend,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

impl ViewportResources {
    /// Builds the pipelines; `target_format` is egui's output format (the copy writes it).
    pub fn new(device: &wgpu::Device, target_format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("dorsal_viewport"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let uniform_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dorsal_viewport_uniforms"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: NonZeroU64::new(size_of::<Uniforms>() as u64),
                },
                count: None,
            }],
        });
        let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dorsal_viewport_blit"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let scene_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("dorsal_viewport_scene"),
            bind_group_layouts: &[Some(&uniform_layout)],
            immediate_size: 0,
        });
        let blit_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("dorsal_viewport_blit"),
            bind_group_layouts: &[Some(&blit_layout)],
            immediate_size: 0,
        });
        let point_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4];
        let point_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: size_of::<ScenePoint>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &point_attrs,
        })];
        let line_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: size_of::<LineVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &point_attrs,
        })];
        let mesh_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Unorm8x4];
        let mesh_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: size_of::<MeshVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &mesh_attrs,
        })];
        let tri = wgpu::PrimitiveTopology::TriangleList;
        let spec = |label, vs, fs, buffers, topology, depth, blend| PipelineSpec {
            label,
            vs,
            fs,
            buffers,
            topology,
            depth,
            blend,
            format: COLOR_FORMAT,
        };
        let points = pipeline(
            device,
            &module,
            &scene_layout,
            spec(
                "dorsal_points",
                "vs_point",
                "fs_point",
                &point_buffers,
                wgpu::PrimitiveTopology::TriangleStrip,
                depth_state(true),
                None,
            ),
        );
        let lines = pipeline(
            device,
            &module,
            &scene_layout,
            spec(
                "dorsal_lines",
                "vs_line",
                "fs_line",
                &line_buffers,
                wgpu::PrimitiveTopology::LineList,
                depth_state(true),
                None,
            ),
        );
        let opaque = pipeline(
            device,
            &module,
            &scene_layout,
            spec("dorsal_opaque", "vs_mesh", "fs_mesh", &mesh_buffers, tri, depth_state(true), None),
        );
        let translucent = pipeline(
            device,
            &module,
            &scene_layout,
            spec(
                "dorsal_translucent",
                "vs_mesh",
                "fs_mesh",
                &mesh_buffers,
                tri,
                depth_state(false),
                Some(wgpu::BlendState::ALPHA_BLENDING),
            ),
        );
        let blit = pipeline(
            device,
            &module,
            &blit_pipeline_layout,
            PipelineSpec {
                label: "dorsal_blit",
                vs: "vs_blit",
                fs: if target_format.is_srgb() { "fs_blit_srgb" } else { "fs_blit" },
                buffers: &[],
                topology: tri,
                depth: None,
                blend: None,
                format: target_format,
            },
        );
        Self {
            uniform_layout,
            blit_layout,
            points,
            lines,
            opaque,
            translucent,
            blit,
            targets: std::collections::HashMap::new(),
            max_texture_px: device.limits().max_texture_dimension_2d,
            passes_rendered: 0,
        }
    }

    /// Installs the resources into an egui-wgpu render state (once; later calls keep the
    /// existing ones).
    pub fn install(render_state: &egui_wgpu::RenderState) {
        let mut renderer = render_state.renderer.write();
        if renderer.callback_resources.get::<Self>().is_none() {
            let resources = Self::new(&render_state.device, render_state.target_format);
            renderer.callback_resources.insert(resources);
        }
    }

    /// Forgets a viewport's target (its textures and buffers).
    pub fn remove_target(&mut self, target_id: u64) {
        self.targets.remove(&target_id);
    }

    fn make_target(&self, device: &wgpu::Device, size_px: [u32; 2]) -> Target {
        let size = wgpu::Extent3d { width: size_px[0], height: size_px[1], depth_or_array_layers: 1 };
        let texture = |label, format, usage| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size,
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
                .create_view(&wgpu::TextureViewDescriptor::default())
        };
        let color = texture(
            "dorsal_viewport_color",
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let depth = texture("dorsal_viewport_depth", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let blit_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dorsal_viewport_blit"),
            layout: &self.blit_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&color) }],
        });
        let uniform_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("dorsal_viewport_uniforms"),
            size: size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dorsal_viewport_uniforms"),
            layout: &self.uniform_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniform_buffer.as_entire_binding() }],
        });
        Target {
            size_px,
            color,
            depth,
            blit_bind_group,
            uniform_buffer,
            uniform_bind_group,
            points: GrowBuffer::default(),
            points_generation: None,
            lines: GrowBuffer::default(),
            opaque_vertices: GrowBuffer::default(),
            opaque_indices: GrowBuffer::default(),
            translucent_vertices: GrowBuffer::default(),
            translucent_indices: GrowBuffer::default(),
            translucent_ranges: Vec::new(),
            overlay_generation: None,
            last_key: None,
        }
    }

    fn prepare_frame(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        req: &FrameRequest,
    ) {
        let max = self.max_texture_px.max(1);
        let size_px = [req.size_px[0].clamp(1, max), req.size_px[1].clamp(1, max)];
        let resized = self.targets.get(&req.target_id).is_none_or(|t| t.size_px != size_px);
        if resized {
            // Keep the buffers (the data did not change), replace the textures.
            let mut fresh = self.make_target(device, size_px);
            if let Some(old) = self.targets.remove(&req.target_id) {
                fresh.points = old.points;
                fresh.points_generation = old.points_generation;
                fresh.lines = old.lines;
                fresh.opaque_vertices = old.opaque_vertices;
                fresh.opaque_indices = old.opaque_indices;
                fresh.translucent_vertices = old.translucent_vertices;
                fresh.translucent_indices = old.translucent_indices;
                fresh.translucent_ranges = old.translucent_ranges;
                fresh.overlay_generation = old.overlay_generation;
            }
            self.targets.insert(req.target_id, fresh);
        }
        let Some(target) = self.targets.get_mut(&req.target_id) else { return };
        let key = req.render_key();
        if target.last_key.as_ref() == Some(&key) {
            return;
        }
        let vertex = wgpu::BufferUsages::VERTEX;
        let index = wgpu::BufferUsages::INDEX;
        if target.points_generation != Some(req.points.generation) {
            target.points.write(device, queue, vertex, "dorsal_points", &req.points.points);
            target.points_generation = Some(req.points.generation);
        }
        if target.overlay_generation != Some(req.overlay.generation) {
            let o = &req.overlay;
            target.lines.write(device, queue, vertex, "dorsal_lines", &o.lines);
            target.opaque_vertices.write(device, queue, vertex, "dorsal_opaque_v", &o.opaque.vertices);
            target.opaque_indices.write(device, queue, index, "dorsal_opaque_i", &o.opaque.indices);
            target.translucent_vertices.write(device, queue, vertex, "dorsal_translucent_v", &o.translucent.vertices);
            target.translucent_indices.write(device, queue, index, "dorsal_translucent_i", &o.translucent.indices);
            target.translucent_ranges = o.translucent_shapes.iter().map(|(r, _)| r.clone()).collect();
            target.overlay_generation = Some(o.generation);
        }
        let mut uniforms = req.uniforms;
        uniforms.viewport_px = [size_px[0] as f32, size_px[1] as f32];
        queue.write_buffer(&target.uniform_buffer, 0, bytemuck::bytes_of(&uniforms));

        let [r, g, b] = req.clear_rgb.map(f64::from);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("dorsal_viewport_3d"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target.color,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &target.uniform_bind_group, &[]);
        if let (Some((v, _)), Some((i, n))) = (target.opaque_vertices.slice(), target.opaque_indices.slice()) {
            pass.set_pipeline(&self.opaque);
            pass.set_vertex_buffer(0, v);
            pass.set_index_buffer(i, wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..n, 0, 0..1);
        }
        if let Some((v, n)) = target.points.slice() {
            pass.set_pipeline(&self.points);
            pass.set_vertex_buffer(0, v);
            pass.draw(0..4, 0..n);
        }
        if let Some((v, n)) = target.lines.slice() {
            pass.set_pipeline(&self.lines);
            pass.set_vertex_buffer(0, v);
            pass.draw(0..n, 0..1);
        }
        if let (Some((v, _)), Some((i, n))) =
            (target.translucent_vertices.slice(), target.translucent_indices.slice())
        {
            pass.set_pipeline(&self.translucent);
            pass.set_vertex_buffer(0, v);
            pass.set_index_buffer(i, wgpu::IndexFormat::Uint32);
            for &s in req.translucent_order.iter() {
                if let Some(range) = target.translucent_ranges.get(s as usize)
                    && range.end <= n
                {
                    pass.draw_indexed(range.clone(), 0, 0..1);
                }
            }
        }
        drop(pass);
        target.last_key = Some(key);
        self.passes_rendered += 1;
    }
}

/// The paint callback of one viewport frame.
#[derive(Debug)]
pub struct ViewportCallback {
    /// What to draw.
    pub request: FrameRequest,
}

impl CallbackTrait for ViewportCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen_descriptor: &ScreenDescriptor,
        egui_encoder: &mut wgpu::CommandEncoder,
        callback_resources: &mut CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(resources) = callback_resources.get_mut::<ViewportResources>() {
            resources.prepare_frame(device, queue, egui_encoder, &self.request);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        callback_resources: &CallbackResources,
    ) {
        let Some(resources) = callback_resources.get::<ViewportResources>() else { return };
        let Some(target) = resources.targets.get(&self.request.target_id) else { return };
        render_pass.set_pipeline(&resources.blit);
        render_pass.set_bind_group(0, &target.blit_bind_group, &[]);
        render_pass.draw(0..3, 0..1);
    }
}
