//! The 3D viewport: a wgpu paint callback that renders triangles, lines and points with a
//! depth test into its own offscreen colour + depth textures, then blits the colour into
//! egui's pass (egui's pass, and egui_kittest's, have no depth attachment). An orbit
//! camera in the export frame (z up, metres).

use eframe::egui;
use eframe::egui_wgpu::{self, CallbackResources, CallbackTrait, ScreenDescriptor, wgpu};
use nalgebra::{Matrix4, Point3, Vector3, Vector4};
use wgpu::util::DeviceExt;

/// One vertex: position, normal (zero: unlit, for lines and points), colour (linear RGBA).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
    pub color: [f32; 4],
}

/// What the viewport draws this frame.
#[derive(Clone, Debug, Default)]
pub struct Geometry {
    pub triangles: Vec<Vertex>,
    pub lines: Vec<Vertex>,
    pub points: Vec<Vertex>,
}

impl Geometry {
    /// Appends an indexed triangle mesh with flat normals per triangle.
    pub fn add_mesh(&mut self, vertices: &[[f32; 3]], faces: &[[u32; 3]], color: [f32; 4]) {
        for f in faces {
            let [a, b, c] = f.map(|i| vertices.get(i as usize).copied().unwrap_or_default());
            let n = normal(a, b, c);
            for p in [a, b, c] {
                self.triangles.push(Vertex {
                    pos: p,
                    normal: n,
                    color,
                });
            }
        }
    }

    /// Appends a mesh with one colour per vertex (flat normals).
    pub fn add_mesh_colored(
        &mut self,
        vertices: &[[f32; 3]],
        faces: &[[u32; 3]],
        colors: &[[f32; 4]],
    ) {
        for f in faces {
            let idx = f.map(|i| i as usize);
            let [a, b, c] = idx.map(|i| vertices.get(i).copied().unwrap_or_default());
            let n = normal(a, b, c);
            for (p, i) in [a, b, c].into_iter().zip(idx) {
                self.triangles.push(Vertex {
                    pos: p,
                    normal: n,
                    color: colors.get(i).copied().unwrap_or([1.0; 4]),
                });
            }
        }
    }

    pub fn add_line(&mut self, a: [f32; 3], b: [f32; 3], color: [f32; 4]) {
        for p in [a, b] {
            self.lines.push(Vertex {
                pos: p,
                normal: [0.0; 3],
                color,
            });
        }
    }

    pub fn add_point(&mut self, p: [f32; 3], color: [f32; 4]) {
        self.points.push(Vertex {
            pos: p,
            normal: [0.0; 3],
            color,
        });
    }

    /// A marker: a small octahedron (points are one pixel on most backends).
    pub fn add_marker(&mut self, c: [f32; 3], r: f32, color: [f32; 4]) {
        let v = [
            [c[0] + r, c[1], c[2]],
            [c[0] - r, c[1], c[2]],
            [c[0], c[1] + r, c[2]],
            [c[0], c[1] - r, c[2]],
            [c[0], c[1], c[2] + r],
            [c[0], c[1], c[2] - r],
        ];
        let f = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        self.add_mesh(&v, &f, color);
    }

    /// A capsule between `a` and `b` of radius `r` (a sphere when a == b), low-poly.
    pub fn add_capsule(&mut self, a: Vector3<f64>, b: Vector3<f64>, r: f64, color: [f32; 4]) {
        let axis = b - a;
        let len = axis.norm();
        let z = if len > 1e-9 { axis / len } else { Vector3::z() };
        let x = if z.x.abs() < 0.9 {
            z.cross(&Vector3::x()).normalize()
        } else {
            z.cross(&Vector3::y()).normalize()
        };
        let y = z.cross(&x);
        const SEG: usize = 10;
        const RINGS: usize = 4;
        // Rings: bottom hemisphere (around a), top hemisphere (around b).
        let mut verts: Vec<[f32; 3]> = Vec::new();
        let mut ring_count = 0;
        for half in 0..2 {
            for k in 0..=RINGS {
                let phi = if half == 0 {
                    -std::f64::consts::FRAC_PI_2
                        + std::f64::consts::FRAC_PI_2 * k as f64 / RINGS as f64
                } else {
                    std::f64::consts::FRAC_PI_2 * k as f64 / RINGS as f64
                };
                let centre = if half == 0 { a } else { b };
                for s in 0..SEG {
                    let th = std::f64::consts::TAU * s as f64 / SEG as f64;
                    let d = x * (th.cos() * phi.cos()) + y * (th.sin() * phi.cos()) + z * phi.sin();
                    let p = centre + d * r;
                    verts.push([p.x as f32, p.y as f32, p.z as f32]);
                }
                ring_count += 1;
            }
        }
        let mut faces = Vec::new();
        for ring in 0..ring_count - 1 {
            for s in 0..SEG {
                let i0 = (ring * SEG + s) as u32;
                let i1 = (ring * SEG + (s + 1) % SEG) as u32;
                let j0 = i0 + SEG as u32;
                let j1 = i1 + SEG as u32;
                faces.push([i0, i1, j1]);
                faces.push([i0, j1, j0]);
            }
        }
        self.add_mesh(&verts, &faces, color);
    }

    /// Bounding box of everything (None when empty).
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let mut it = self
            .triangles
            .iter()
            .chain(&self.lines)
            .chain(&self.points)
            .map(|v| v.pos);
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])],
                [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])],
            )
        }))
    }
}

fn normal(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> [f32; 3] {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if l > 0.0 {
        [n[0] / l, n[1] / l, n[2] / l]
    } else {
        [0.0, 0.0, 1.0]
    }
}

/// Orbit camera about a target, z up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    pub target: Vector3<f64>,
    /// Radians about z, from +x.
    pub yaw: f64,
    /// Radians above the horizontal.
    pub pitch: f64,
    pub distance: f64,
    pub fov_y: f64,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target: Vector3::new(1.0, 0.0, 0.6),
            yaw: -1.9,
            pitch: 0.45,
            distance: 5.0,
            fov_y: 45f64.to_radians(),
        }
    }
}

impl OrbitCamera {
    pub fn eye(&self) -> Vector3<f64> {
        let d = Vector3::new(
            self.pitch.cos() * self.yaw.cos(),
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
        );
        self.target + d * self.distance
    }

    /// View-projection for wgpu clip space (depth 0..1), `aspect` = width / height.
    pub fn view_proj(&self, aspect: f64) -> Matrix4<f64> {
        let eye = Point3::from(self.eye());
        let view = Matrix4::look_at_rh(&eye, &Point3::from(self.target), &Vector3::z());
        let near = (self.distance * 0.01).max(0.01);
        let far = self.distance * 20.0 + 50.0;
        let proj =
            *nalgebra::Perspective3::new(aspect.max(1e-3), self.fov_y, near, far).as_matrix();
        // OpenGL's z ∈ [-1, 1] → wgpu's [0, 1].
        let gl_to_wgpu = Matrix4::new(
            1.0, 0.0, 0.0, 0.0, //
            0.0, 1.0, 0.0, 0.0, //
            0.0, 0.0, 0.5, 0.5, //
            0.0, 0.0, 0.0, 1.0,
        );
        gl_to_wgpu * proj * view
    }

    /// Screen position (in `rect`) of a world point; None behind the camera.
    pub fn project(&self, rect: egui::Rect, p: &Vector3<f64>) -> Option<egui::Pos2> {
        let m = self.view_proj(f64::from(rect.width() / rect.height().max(1.0)));
        let c = m * Vector4::new(p.x, p.y, p.z, 1.0);
        if c.w <= 1e-9 {
            return None;
        }
        let (x, y) = (c.x / c.w, c.y / c.w);
        Some(egui::pos2(
            rect.left() + ((x + 1.0) * 0.5) as f32 * rect.width(),
            rect.top() + ((1.0 - y) * 0.5) as f32 * rect.height(),
        ))
    }

    /// The world ray through a screen position: (origin, unit direction).
    pub fn ray(&self, rect: egui::Rect, pos: egui::Pos2) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let m = self.view_proj(f64::from(rect.width() / rect.height().max(1.0)));
        let inv = m.try_inverse()?;
        let x = f64::from((pos.x - rect.left()) / rect.width()) * 2.0 - 1.0;
        let y = 1.0 - f64::from((pos.y - rect.top()) / rect.height()) * 2.0;
        let a = inv * Vector4::new(x, y, 0.0, 1.0);
        let b = inv * Vector4::new(x, y, 1.0, 1.0);
        let a = a.xyz() / a.w;
        let b = b.xyz() / b.w;
        let d = (b - a).try_normalize(1e-12)?;
        Some((a, d))
    }

    /// Orbit/pan/zoom from a drag and scroll on the viewport.
    pub fn handle_input(&mut self, ui: &egui::Ui, resp: &egui::Response, orbit_button: bool) {
        let delta = resp.drag_delta();
        let pan = resp.dragged_by(egui::PointerButton::Secondary)
            || resp.dragged_by(egui::PointerButton::Middle)
            || (orbit_button && ui.input(|i| i.modifiers.shift));
        if orbit_button && !pan && resp.dragged_by(egui::PointerButton::Primary) {
            self.yaw -= f64::from(delta.x) * 0.01;
            self.pitch = (self.pitch + f64::from(delta.y) * 0.01).clamp(-1.5, 1.5);
        } else if pan && resp.dragged() {
            let fwd = (self.target - self.eye()).normalize();
            let right = fwd
                .cross(&Vector3::z())
                .try_normalize(1e-9)
                .unwrap_or(Vector3::x());
            let up = right.cross(&fwd);
            let k = self.distance * 0.0015;
            self.target += (-right * f64::from(delta.x) + up * f64::from(delta.y)) * k;
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.distance =
                    (self.distance * (-f64::from(scroll) * 0.002).exp()).clamp(0.2, 200.0);
            }
        }
    }

    /// Points the camera at a bounding box seen in a view of `aspect` = width / height.
    pub fn frame_bounds(&mut self, lo: [f32; 3], hi: [f32; 3], aspect: f64) {
        let c = Vector3::new(
            f64::from(lo[0] + hi[0]) * 0.5,
            f64::from(lo[1] + hi[1]) * 0.5,
            f64::from(lo[2] + hi[2]) * 0.5,
        );
        let r = Vector3::new(
            f64::from(hi[0] - lo[0]),
            f64::from(hi[1] - lo[1]),
            f64::from(hi[2] - lo[2]),
        )
        .norm()
            * 0.5;
        self.target = c;
        // The narrower of the two fields of view decides.
        let half_y = self.fov_y * 0.5;
        let half_x = (half_y.tan() * aspect.max(1e-3)).atan();
        let half = half_x.min(half_y);
        self.distance = (r.max(0.5) / half.tan() * 1.05).clamp(0.5, 200.0);
    }
}

const SHADER: &str = r#"
struct Uniforms { view_proj: mat4x4<f32>, light: vec4<f32> };
@group(0) @binding(0) var<uniform> u: Uniforms;
struct VOut { @builtin(position) pos: vec4<f32>, @location(0) color: vec4<f32> };
@vertex fn vs(@location(0) p: vec3<f32>, @location(1) n: vec3<f32>, @location(2) c: vec4<f32>) -> VOut {
    var o: VOut;
    o.pos = u.view_proj * vec4<f32>(p, 1.0);
    let l = length(n);
    var shade = 1.0;
    if (l > 0.5) {
        let d = abs(dot(n, normalize(u.light.xyz)));
        shade = 0.35 + 0.65 * d;
    }
    o.color = vec4<f32>(c.rgb * shade, c.a);
    return o;
}
@fragment fn fs(i: VOut) -> @location(0) vec4<f32> { return i.color; }
"#;

const BLIT: &str = r#"
@group(0) @binding(0) var t: texture_2d<f32>;
@group(0) @binding(1) var s: sampler;
@group(0) @binding(2) var<uniform> flags: vec4<f32>;
struct VOut { @builtin(position) pos: vec4<f32>, @location(0) uv: vec2<f32> };
@vertex fn vs(@builtin(vertex_index) i: u32) -> VOut {
    var o: VOut;
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    o.pos = vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, 0.0, 1.0);
    o.uv = vec2<f32>(x, y);
    return o;
}
@fragment fn fs(i: VOut) -> @location(0) vec4<f32> {
    let c = textureSample(t, s, i.uv);
    if (flags.x > 0.5) {
        // The target is not sRGB: encode gamma here.
        return vec4<f32>(pow(c.rgb, vec3<f32>(1.0 / 2.2)), c.a);
    }
    return c;
}
"#;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

struct Buffers {
    triangles: Option<(wgpu::Buffer, u32)>,
    lines: Option<(wgpu::Buffer, u32)>,
    points: Option<(wgpu::Buffer, u32)>,
}

struct Target {
    size: [u32; 2],
    blit_bind: wgpu::BindGroup,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
}

/// GPU state, kept in egui_wgpu's callback resources.
pub struct SceneRenderer {
    tri_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    point_pipeline: wgpu::RenderPipeline,
    blit_pipeline: wgpu::RenderPipeline,
    uniforms: wgpu::Buffer,
    uniform_bind: wgpu::BindGroup,
    blit_layout: wgpu::BindGroupLayout,
    blit_flags: wgpu::Buffer,
    sampler: wgpu::Sampler,
    buffers: Buffers,
    geometry_version: u64,
    target: Option<Target>,
}

impl SceneRenderer {
    /// Registers the renderer with eframe's wgpu state.
    pub fn install(rs: &egui_wgpu::RenderState) {
        let r = Self::new(&rs.device, rs.target_format);
        rs.renderer.write().callback_resources.insert(r);
    }

    fn new(device: &wgpu::Device, target_format: wgpu::TextureFormat) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let uniform_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene uniforms"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("scene uniforms"),
            size: 80,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene uniforms"),
            layout: &uniform_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniforms.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&uniform_layout)],
            immediate_size: 0,
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
        let make = |topology: wgpu::PrimitiveTopology, label: &str| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attrs,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: Some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let tri_pipeline = make(wgpu::PrimitiveTopology::TriangleList, "scene triangles");
        let line_pipeline = make(wgpu::PrimitiveTopology::LineList, "scene lines");
        let point_pipeline = make(wgpu::PrimitiveTopology::PointList, "scene points");

        let blit_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("blit"),
            source: wgpu::ShaderSource::Wgsl(BLIT.into()),
        });
        let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("blit"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let blit_pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("blit"),
            bind_group_layouts: &[Some(&blit_layout)],
            immediate_size: 0,
        });
        let blit_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("blit"),
            layout: Some(&blit_pl),
            vertex: wgpu::VertexState {
                module: &blit_shader,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &blit_shader,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: target_format,
                    blend: Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let flag = if target_format.is_srgb() { 0.0f32 } else { 1.0 };
        let blit_flags = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("blit flags"),
            contents: bytemuck::cast_slice(&[flag, 0.0, 0.0, 0.0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("blit"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        Self {
            tri_pipeline,
            line_pipeline,
            point_pipeline,
            blit_pipeline,
            uniforms,
            uniform_bind,
            blit_layout,
            blit_flags,
            sampler,
            buffers: Buffers {
                triangles: None,
                lines: None,
                points: None,
            },
            geometry_version: u64::MAX,
            target: None,
        }
    }

    fn ensure_target(&mut self, device: &wgpu::Device, size: [u32; 2]) {
        if self.target.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        let extent = wgpu::Extent3d {
            width: size[0].max(1),
            height: size[1].max(1),
            depth_or_array_layers: 1,
        };
        let color = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("scene colour"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: COLOR_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("scene depth"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let color_view = color.create_view(&Default::default());
        let depth_view = depth.create_view(&Default::default());
        let blit_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("blit"),
            layout: &self.blit_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&color_view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: self.blit_flags.as_entire_binding(),
                },
            ],
        });
        self.target = Some(Target {
            size,
            blit_bind,
            color_view,
            depth_view,
        });
    }

    fn upload(&mut self, device: &wgpu::Device, version: u64, g: &Geometry) {
        if version == self.geometry_version {
            return;
        }
        let make = |v: &[Vertex], label: &str| {
            (!v.is_empty()).then(|| {
                (
                    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some(label),
                        contents: bytemuck::cast_slice(v),
                        usage: wgpu::BufferUsages::VERTEX,
                    }),
                    v.len() as u32,
                )
            })
        };
        self.buffers = Buffers {
            triangles: make(&g.triangles, "triangles"),
            lines: make(&g.lines, "lines"),
            points: make(&g.points, "points"),
        };
        self.geometry_version = version;
    }
}

/// One frame's draw: the geometry (shared, versioned so it uploads only on change), the
/// camera matrix and the pixel size.
pub struct SceneCallback {
    pub geometry: std::sync::Arc<Geometry>,
    pub version: u64,
    pub view_proj: Matrix4<f64>,
    pub size_px: [u32; 2],
    pub background: [f64; 4],
}

impl CallbackTrait for SceneCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(r) = resources.get_mut::<SceneRenderer>() else {
            return Vec::new();
        };
        r.ensure_target(device, self.size_px);
        r.upload(device, self.version, &self.geometry);
        let m: Vec<f32> = self
            .view_proj
            .as_slice()
            .iter()
            .map(|&x| x as f32)
            .collect();
        let mut u = [0f32; 20];
        u[..16].copy_from_slice(&m);
        u[16..].copy_from_slice(&[0.3, -0.5, 0.8, 0.0]);
        queue.write_buffer(&r.uniforms, 0, bytemuck::cast_slice(&u));
        let Some(t) = &r.target else {
            return Vec::new();
        };
        let [cr, cg, cb, ca] = self.background;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &t.color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: cr,
                        g: cg,
                        b: cb,
                        a: ca,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &t.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &r.uniform_bind, &[]);
        for (pipeline, buf) in [
            (&r.tri_pipeline, &r.buffers.triangles),
            (&r.line_pipeline, &r.buffers.lines),
            (&r.point_pipeline, &r.buffers.points),
        ] {
            if let Some((b, n)) = buf {
                pass.set_pipeline(pipeline);
                pass.set_vertex_buffer(0, b.slice(..));
                pass.draw(0..*n, 0..1);
            }
        }
        drop(pass);
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &CallbackResources,
    ) {
        if let Some(r) = resources.get::<SceneRenderer>()
            && let Some(t) = &r.target
        {
            pass.set_pipeline(&r.blit_pipeline);
            pass.set_bind_group(0, &t.blit_bind, &[]);
            pass.draw(0..3, 0..1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_ray_agree() {
        let cam = OrbitCamera::default();
        let rect = egui::Rect::from_min_size(egui::pos2(10.0, 20.0), egui::vec2(640.0, 400.0));
        let p = Vector3::new(0.7, -0.3, 0.4);
        let s = cam.project(rect, &p).expect("in front");
        let (o, d) = cam.ray(rect, s).expect("ray");
        // The point lies on the ray through its own projection.
        let along = (p - o).dot(&d);
        let off = (p - o - d * along).norm();
        assert!(off < 1e-4, "point is {off} m off its ray");
        // The target projects to the rect's centre.
        let c = cam.project(rect, &cam.target).expect("target");
        assert!((c - rect.center()).length() < 1e-3);
    }

    #[test]
    fn capsule_mesh_spans_its_segment_and_radius() {
        let mut g = Geometry::default();
        let a = Vector3::new(0.0, 0.0, 0.0);
        let b = Vector3::new(0.0, 0.0, 1.0);
        g.add_capsule(a, b, 0.1, [1.0; 4]);
        let (lo, hi) = g.bounds().expect("bounds");
        assert!((lo[2] + 0.1).abs() < 1e-5 && (hi[2] - 1.1).abs() < 1e-5);
        assert!(hi[0] <= 0.1 + 1e-5 && lo[0] >= -0.1 - 1e-5);
    }
}
