//! The wgpu backend: headless, many hypotheses per submission as tiles of
//! one large atlas.
//!
//! - One instanced draw per submission: instance `h · n_obj + i` is box `i`
//!   of hypothesis `h`; the vertex shader builds the 36 box vertices from the
//!   shared box geometry, transforms them with the pose (storage buffer) and
//!   projects them into the hypothesis' tile, with the projection shifted by
//!   half a pixel (GPU pixel centres sit at +0.5, ours at integers). A
//!   fragment outside its tile is discarded.
//! - Depth test on a `Depth32Float` buffer holding `Z_NEAR / z` (reversed,
//!   greater wins); clip space `z_c = Z_NEAR, w_c = z` makes the hardware
//!   clip at the same near plane as the CPU rasteriser. The colour target
//!   is `R32Uint` holding the bits of the interpolated camera z (GL can
//!   neither render to `R32Float` nor copy depth textures), cleared to the
//!   bits of [`NO_SURFACE`]. No face culling, so a camera inside a box, or a
//!   box cut by the near plane, shows the inner walls, as on the CPU.
//! - Readback copies the used part of the atlas and un-tiles it into the
//!   caller's buffer. The reduction runs a compute pass, one workgroup per
//!   hypothesis, over the atlas and the observed image and reads back one
//!   f32 per hypothesis.
//! - Batches larger than one atlas (the adapter's maximum texture side,
//!   requested in full, and a memory cap) are split automatically.
//! - Validation and out-of-memory errors are caught with error scopes and
//!   returned as [`RenderError::Gpu`]; nothing panics on them.

use std::sync::{Arc, Mutex};

use bytemuck::{Pod, Zeroable};

use crate::NO_SURFACE;
use crate::batch::{Backend, BackendInfo, BatchRenderer, check_batch};
use crate::camera::Camera;
use crate::error::RenderError;
use crate::geometry::BOX_TRIANGLES;
use crate::pose::RenderPose;
use crate::raster::Z_NEAR;
use crate::scene::Shape;

/// Most atlas pixels per submission (each pixel costs 8 bytes of targets
/// plus 4 of readback): 2²⁵ pixels ≈ 400 MB in all.
pub const MAX_ATLAS_PIXELS: u64 = 1 << 25;

/// What to install when there is no adapter.
const INSTALL_HINT: &str = "no wgpu adapter found; for software rendering install Mesa \
(Debian/Ubuntu: `apt-get install libvulkan1 mesa-vulkan-drivers` for Vulkan/lavapipe, \
`libegl1 libegl-mesa0 libgl1-mesa-dri` for GL/llvmpipe) and select it with WGPU_BACKEND=vulkan or gl";

/// Uniforms shared by the render and reduction shaders.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Params {
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    atlas_w: f32,
    atlas_h: f32,
    z_near: f32,
    _pad0: f32,
    tile_w: u32,
    tile_h: u32,
    cols: u32,
    n_obj: u32,
    n_hyp: u32,
    _pad1: [u32; 3],
}

/// The render shader; `BOX_TRIANGLES` is spliced in as `TRI`.
fn render_wgsl() -> String {
    let tri: Vec<String> = BOX_TRIANGLES
        .iter()
        .flatten()
        .map(|c| format!("{c}u"))
        .collect();
    format!(
        r#"
struct Params {{
    fx: f32, fy: f32, cx: f32, cy: f32,
    atlas_w: f32, atlas_h: f32, z_near: f32, _pad0: f32,
    tile_w: u32, tile_h: u32, cols: u32, n_obj: u32,
    n_hyp: u32, _p1: u32, _p2: u32, _p3: u32,
}};
struct Pose {{ r0: vec4<f32>, r1: vec4<f32>, r2: vec4<f32> }};

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> poses: array<Pose>;
@group(0) @binding(2) var<storage, read> halves: array<vec4<f32>>;

const TRI = array<u32, 36>({tri});

struct VOut {{
    @builtin(position) pos: vec4<f32>,
    @location(0) z: f32,
    @location(1) @interpolate(flat) tile: vec2<u32>,
}};

@vertex
fn vs(@builtin(vertex_index) vi: u32, @builtin(instance_index) ii: u32) -> VOut {{
    let hyp = ii / params.n_obj;
    let obj = ii % params.n_obj;
    let corner = TRI[vi];
    let s = vec3<f32>(
        select(-1.0, 1.0, (corner & 1u) != 0u),
        select(-1.0, 1.0, (corner & 2u) != 0u),
        select(-1.0, 1.0, (corner & 4u) != 0u));
    let q = vec4<f32>(halves[obj].xyz * s, 1.0);
    let m = poses[ii];
    let p = vec3<f32>(dot(m.r0, q), dot(m.r1, q), dot(m.r2, q));
    let tile = vec2<u32>((hyp % params.cols) * params.tile_w, (hyp / params.cols) * params.tile_h);
    // Back faces of a box wholly in front of the near plane are hidden by
    // its front faces: drop them (a clipped, degenerate triangle).
    let h = halves[obj].xyz;
    let face = vi / 6u;
    let axis = face / 2u;
    let sign = select(-1.0, 1.0, face % 2u == 0u);
    let col = vec3<f32>(m.r0[axis], m.r1[axis], m.r2[axis]) * sign;
    let t = vec3<f32>(m.r0.w, m.r1.w, m.r2.w);
    let d = dot(col, t) + h[axis];
    let min_z = t.z - dot(abs(m.r2.xyz), h);
    var out: VOut;
    if (min_z >= params.z_near && d >= 0.0) {{
        out.pos = vec4<f32>(0.0, 0.0, -1.0, 1.0);
        out.z = 0.0;
        out.tile = tile;
        return out;
    }}
    // Framebuffer position times z: (fx·x/z + cx + 0.5 + tile) · z.
    let xw = params.fx * p.x + (params.cx + f32(tile.x)) * p.z;
    let yw = params.fy * p.y + (params.cy + f32(tile.y)) * p.z;
    out.pos = vec4<f32>(2.0 * xw / params.atlas_w - p.z, p.z - 2.0 * yw / params.atlas_h, params.z_near, p.z);
    out.z = p.z;
    out.tile = tile;
    return out;
}}

@fragment
fn fs(in: VOut) -> @location(0) u32 {{
    let px = vec2<u32>(in.pos.xy);
    if (px.x < in.tile.x || px.x >= in.tile.x + params.tile_w ||
        px.y < in.tile.y || px.y >= in.tile.y + params.tile_h) {{
        discard;
    }}
    return bitcast<u32>(in.z);
}}
"#,
        tri = tri.join(", ")
    )
}

/// Atlas targets sized for one tile size and capacity.
#[derive(Debug)]
struct Atlas {
    tile_w: u32,
    tile_h: u32,
    cols: u32,
    rows: u32,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    bytes_per_row: u32,
}

impl Atlas {
    fn width(&self) -> u32 {
        self.cols * self.tile_w
    }
    fn height(&self) -> u32 {
        self.rows * self.tile_h
    }
    fn capacity(&self) -> usize {
        (self.cols * self.rows) as usize
    }
}

/// A growable storage buffer.
#[derive(Debug)]
struct StorageBuf {
    buf: wgpu::Buffer,
    size: u64,
}

/// The wgpu backend. Create it once and reuse it: pipelines, the atlas and
/// buffers are cached between calls.
#[derive(Debug)]
pub struct WgpuRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: BackendInfo,
    limits: wgpu::Limits,
    render_bgl: wgpu::BindGroupLayout,
    render_pipeline: wgpu::RenderPipeline,
    atlas: Option<Atlas>,
    params: wgpu::Buffer,
    poses: Option<StorageBuf>,
    halves: Option<StorageBuf>,
    pose_staging: Vec<[f32; 12]>,
    max_atlas_pixels: u64,
    uncaptured: Arc<Mutex<Option<String>>>,
}

/// Requests an adapter (honouring `WGPU_BACKEND` and `WGPU_ADAPTER_NAME`),
/// turning panics inside wgpu into errors.
fn request_adapter() -> Result<wgpu::Adapter, RenderError> {
    let r = std::panic::catch_unwind(|| {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env());
        if std::env::var_os("WGPU_ADAPTER_NAME").is_some() {
            return pollster::block_on(wgpu::util::initialize_adapter_from_env(&instance, None))
                .map_err(|e| e.to_string());
        }
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference:
                wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance),
            ..Default::default()
        }))
        .map_err(|e| e.to_string())
    });
    match r {
        Ok(Ok(a)) => Ok(a),
        Ok(Err(e)) => Err(RenderError::Gpu(format!("{INSTALL_HINT} ({e})"))),
        Err(_) => Err(RenderError::Gpu(format!(
            "{INSTALL_HINT} (wgpu panicked while looking for an adapter; check WGPU_ADAPTER_NAME)"
        ))),
    }
}

impl WgpuRenderer {
    /// Opens the wgpu backend on the default adapter (hardware preferred,
    /// software accepted). Honours `WGPU_BACKEND` (`vulkan`, `gl`, …) and
    /// `WGPU_ADAPTER_NAME`. An error says what to install when there is no
    /// adapter.
    pub fn new() -> Result<WgpuRenderer, RenderError> {
        Self::from_adapter(request_adapter()?)
    }

    /// Opens wgpu only on a hardware adapter: `Ok(Err(name))` if the adapter
    /// found is a software one (device type `Cpu`, e.g. llvmpipe/lavapipe).
    pub fn new_hardware_only() -> Result<Result<WgpuRenderer, String>, RenderError> {
        let adapter = request_adapter()?;
        let info = adapter.get_info();
        if info.device_type == wgpu::DeviceType::Cpu {
            return Ok(Err(format!("{} ({:?})", info.name, info.backend)));
        }
        Ok(Ok(Self::from_adapter(adapter)?))
    }

    fn from_adapter(adapter: wgpu::Adapter) -> Result<WgpuRenderer, RenderError> {
        let ainfo = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("depth-render"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Gpu(format!("cannot open the device on {}: {e}", ainfo.name)))?;
        let uncaptured = Arc::new(Mutex::new(None::<String>));
        {
            let sink = uncaptured.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut s) = sink.lock() {
                    s.get_or_insert_with(|| e.to_string());
                }
            }));
        }
        let scope = Scopes::push(&device);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("depth-render render"),
            source: wgpu::ShaderSource::Wgsl(render_wgsl().into()),
        });
        let storage =
            |binding: u32, vis: wgpu::ShaderStages, read_only: bool| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: vis,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            };
        let uniform = |vis: wgpu::ShaderStages| wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: vis,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let render_bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("depth-render render"),
            entries: &[
                uniform(wgpu::ShaderStages::VERTEX_FRAGMENT),
                storage(1, wgpu::ShaderStages::VERTEX, true),
                storage(2, wgpu::ShaderStages::VERTEX, true),
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("depth-render render"),
            bind_group_layouts: &[Some(&render_bgl)],
            immediate_size: 0,
        });
        let render_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("depth-render render"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: wgpu::TextureFormat::Depth32Float,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Greater),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: wgpu::TextureFormat::R32Uint,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let params = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("depth-render params"),
            size: std::mem::size_of::<Params>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        scope.pop("creating the render pipeline")?;
        Ok(WgpuRenderer {
            device,
            queue,
            info: BackendInfo {
                backend: Backend::Wgpu,
                adapter: ainfo.name.clone(),
                api: format!("{:?}", ainfo.backend),
                device_type: format!("{:?}", ainfo.device_type),
                note: None,
            },
            limits,
            render_bgl,
            render_pipeline,
            atlas: None,
            params,
            poses: None,
            halves: None,
            pose_staging: Vec::new(),
            max_atlas_pixels: MAX_ATLAS_PIXELS,
            uncaptured,
        })
    }

    /// The adapter's limits, as requested.
    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }

    /// Caps the atlas at `pixels` pixels (at least one tile), so smaller
    /// sub-batches are submitted; the default is [`MAX_ATLAS_PIXELS`]. Lower
    /// it to save GPU memory (or to exercise batch splitting in tests).
    pub fn set_max_atlas_pixels(&mut self, pixels: u64) {
        self.max_atlas_pixels = pixels.max(1);
        self.atlas = None;
    }

    /// How many hypotheses of `camera`'s size fit one submission.
    pub fn batch_capacity(&self, camera: &Camera) -> usize {
        let (cols, rows) = self.atlas_shape(camera.width, camera.height, usize::MAX);
        (cols * rows) as usize
    }

    /// Columns and rows of tiles for `n` hypotheses of `w × h`.
    fn atlas_shape(&self, w: u32, h: u32, n: usize) -> (u32, u32) {
        let max = self.limits.max_texture_dimension_2d;
        let tile_px = w as u64 * h as u64;
        // Memory caps: total pixels and the readback buffer size (4 bytes
        // per pixel plus row padding); at most 65535 workgroups.
        let max_tiles = (self.max_atlas_pixels / tile_px)
            .min(self.limits.max_buffer_size / (tile_px * 4 + 256 * h as u64))
            .clamp(1, 65535);
        let n = (n as u64).clamp(1, max_tiles);
        let cols = ((max / w).max(1) as u64).min(n);
        let rows = ((max / h).max(1) as u64).min(n.div_ceil(cols));
        (cols as u32, rows as u32)
    }

    fn check_size(&self, camera: &Camera) -> Result<(), RenderError> {
        camera.validate()?;
        let max = self.limits.max_texture_dimension_2d;
        for (field, v) in [
            ("camera.width", camera.width),
            ("camera.height", camera.height),
        ] {
            if v > max {
                return Err(RenderError::invalid(
                    field,
                    format!("{v} exceeds the wgpu adapter's maximum texture side {max}"),
                ));
            }
        }
        let row_bytes =
            (camera.width * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) as u64;
        if row_bytes * camera.height as u64 > self.limits.max_buffer_size {
            return Err(RenderError::invalid(
                "camera",
                format!(
                    "{}×{} exceeds the wgpu adapter's maximum buffer size",
                    camera.width, camera.height
                ),
            ));
        }
        Ok(())
    }

    /// Makes sure the atlas fits `n` tiles of `w × h` (up to its capacity).
    fn ensure_atlas(&mut self, w: u32, h: u32, n: usize) {
        let (cols, rows) = self.atlas_shape(w, h, n);
        if let Some(a) = &self.atlas
            && a.tile_w == w
            && a.tile_h == h
            && a.cols == cols
            && a.rows >= rows
        {
            return;
        }
        let size = wgpu::Extent3d {
            width: cols * w,
            height: rows * h,
            depth_or_array_layers: 1,
        };
        let color = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("depth-render atlas"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R32Uint,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let depth = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("depth-render depth"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Depth32Float,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let bytes_per_row = (size.width * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("depth-render readback"),
            size: bytes_per_row as u64 * size.height as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        self.atlas = Some(Atlas {
            tile_w: w,
            tile_h: h,
            cols,
            rows,
            color_view: color.create_view(&Default::default()),
            depth_view: depth.create_view(&Default::default()),
            color,
            readback,
            bytes_per_row,
        });
    }

    /// Grows a cached storage buffer to hold `size` bytes.
    fn ensure_buf(
        device: &wgpu::Device,
        slot: &mut Option<StorageBuf>,
        size: u64,
        usage: wgpu::BufferUsages,
        label: &str,
    ) {
        let size = size.max(16).next_multiple_of(16);
        if slot.as_ref().is_some_and(|b| b.size >= size) {
            return;
        }
        let buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage,
            mapped_at_creation: false,
        });
        *slot = Some(StorageBuf { buf, size });
    }

    /// Uploads the per-object half extents.
    fn upload_shapes(&mut self, shapes: &[Shape]) {
        let halves: Vec<[f32; 4]> = shapes
            .iter()
            .map(|s| {
                let h = s.half_extents();
                [h.x as f32, h.y as f32, h.z as f32, 0.0]
            })
            .collect();
        let bytes: &[u8] = bytemuck::cast_slice(&halves);
        Self::ensure_buf(
            &self.device,
            &mut self.halves,
            bytes.len() as u64,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            "depth-render halves",
        );
        if let Some(b) = &self.halves
            && !bytes.is_empty()
        {
            self.queue.write_buffer(&b.buf, 0, bytes);
        }
    }

    /// Uploads the poses of hypotheses `first..first + n` and the params;
    /// returns the bind group of the render pass.
    fn upload_chunk<P: RenderPose>(
        &mut self,
        camera: &Camera,
        n_obj: usize,
        poses: &[P],
        first: usize,
        n: usize,
    ) -> wgpu::BindGroup {
        self.pose_staging.clear();
        for p in &poses[first * n_obj..(first + n) * n_obj] {
            let m = p.pose_matrix();
            let (r, t) = (m.rotation, m.translation);
            let mut row = [0.0f32; 12];
            for i in 0..3 {
                row[4 * i] = r[(i, 0)] as f32;
                row[4 * i + 1] = r[(i, 1)] as f32;
                row[4 * i + 2] = r[(i, 2)] as f32;
                row[4 * i + 3] = t[i] as f32;
            }
            self.pose_staging.push(row);
        }
        let bytes: &[u8] = bytemuck::cast_slice(&self.pose_staging);
        Self::ensure_buf(
            &self.device,
            &mut self.poses,
            bytes.len() as u64,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            "depth-render poses",
        );
        let atlas = self.atlas.as_ref().expect("atlas allocated before upload");
        let params = Params {
            fx: camera.fx as f32,
            fy: camera.fy as f32,
            cx: (camera.cx + 0.5) as f32,
            cy: (camera.cy + 0.5) as f32,
            atlas_w: atlas.width() as f32,
            atlas_h: atlas.height() as f32,
            z_near: Z_NEAR as f32,
            _pad0: 0.0,
            tile_w: camera.width,
            tile_h: camera.height,
            cols: atlas.cols,
            n_obj: n_obj as u32,
            n_hyp: n as u32,
            _pad1: [0; 3],
        };
        self.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let poses_buf = &self.poses.as_ref().expect("poses buffer").buf;
        if !bytes.is_empty() {
            self.queue.write_buffer(poses_buf, 0, bytes);
        }
        let halves = &self.halves.as_ref().expect("halves buffer").buf;
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("depth-render render"),
            layout: &self.render_bgl,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: poses_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: halves.as_entire_binding(),
                },
            ],
        })
    }

    /// Records the render pass of one chunk.
    fn encode_render(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bind: &wgpu::BindGroup,
        instances: u32,
    ) {
        let atlas = self.atlas.as_ref().expect("atlas");
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("depth-render atlas"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &atlas.color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: NO_SURFACE.to_bits() as f64,
                        g: 0.0,
                        b: 0.0,
                        a: 0.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &atlas.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(0.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        if instances > 0 {
            pass.set_pipeline(&self.render_pipeline);
            pass.set_bind_group(0, bind, &[]);
            pass.draw(0..36, 0..instances);
        }
    }

    /// Maps `buf[..size]` for reading and waits.
    fn map_wait(&self, buf: &wgpu::Buffer, size: u64) -> Result<(), RenderError> {
        let done = Arc::new(Mutex::new(None));
        let d = done.clone();
        buf.slice(..size).map_async(wgpu::MapMode::Read, move |r| {
            if let Ok(mut g) = d.lock() {
                *g = Some(r);
            }
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Gpu(format!("waiting for the GPU: {e}")))?;
        let r = done.lock().ok().and_then(|mut g| g.take());
        match r {
            Some(Ok(())) => Ok(()),
            Some(Err(e)) => Err(RenderError::Gpu(format!(
                "mapping the readback buffer: {e}"
            ))),
            None => Err(RenderError::Gpu(
                "the readback buffer was never mapped".into(),
            )),
        }
    }

    fn take_uncaptured(&self) -> Result<(), RenderError> {
        if let Some(e) = self.uncaptured.lock().ok().and_then(|mut g| g.take()) {
            return Err(RenderError::Gpu(e));
        }
        Ok(())
    }
}

/// A validation + out-of-memory error scope pair.
struct Scopes {
    validation: wgpu::ErrorScopeGuard,
    oom: wgpu::ErrorScopeGuard,
}

impl Scopes {
    fn push(device: &wgpu::Device) -> Scopes {
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        Scopes { validation, oom }
    }

    /// Pops both scopes; an error caught names `what` was being done.
    fn pop(self, what: &str) -> Result<(), RenderError> {
        let oom = pollster::block_on(self.oom.pop());
        let val = pollster::block_on(self.validation.pop());
        match (val, oom) {
            (Some(e), _) | (None, Some(e)) => Err(RenderError::Gpu(format!("{what}: {e}"))),
            (None, None) => Ok(()),
        }
    }
}

impl BatchRenderer for WgpuRenderer {
    fn info(&self) -> BackendInfo {
        self.info.clone()
    }

    fn max_dimension(&self) -> u32 {
        self.limits.max_texture_dimension_2d
    }

    fn render_batch<P: RenderPose>(
        &mut self,
        camera: &Camera,
        shapes: &[Shape],
        poses: &[P],
        out: &mut [f32],
    ) -> Result<(), RenderError> {
        self.check_size(camera)?;
        let n = check_batch(camera, shapes, poses.len(), out.len())?;
        if n == 0 {
            return Ok(());
        }
        if shapes.is_empty() {
            out.fill(NO_SURFACE);
            return Ok(());
        }
        self.take_uncaptured()?;
        let (w, h) = (camera.width, camera.height);
        let tile = camera.pixel_count();
        let scope = Scopes::push(&self.device);
        self.ensure_atlas(w, h, n);
        self.upload_shapes(shapes);
        scope.pop("allocating the atlas")?;
        let cap = self.atlas.as_ref().map_or(1, |a| a.capacity());
        let mut first = 0;
        while first < n {
            let m = cap.min(n - first);
            let scope = Scopes::push(&self.device);
            let bind = self.upload_chunk(camera, shapes.len(), poses, first, m);
            let atlas = self.atlas.as_ref().expect("atlas");
            let rows_used = m.div_ceil(atlas.cols as usize) as u32;
            let mut encoder = self.device.create_command_encoder(&Default::default());
            self.encode_render(&mut encoder, &bind, (m * shapes.len()) as u32);
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: &atlas.color,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &atlas.readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(atlas.bytes_per_row),
                        rows_per_image: Some(rows_used * h),
                    },
                },
                wgpu::Extent3d {
                    width: atlas.width(),
                    height: rows_used * h,
                    depth_or_array_layers: 1,
                },
            );
            self.queue.submit([encoder.finish()]);
            let size = atlas.bytes_per_row as u64 * (rows_used * h) as u64;
            let mapped = self.map_wait(&atlas.readback, size);
            scope.pop("rendering the atlas")?;
            mapped?;
            {
                let view = atlas
                    .readback
                    .slice(..size)
                    .get_mapped_range()
                    .map_err(|e| RenderError::Gpu(format!("reading the atlas: {e}")))?;
                let bpr = atlas.bytes_per_row as usize;
                let cols = atlas.cols as usize;
                for k in 0..m {
                    let (tc, tr) = (k % cols, k / cols);
                    let dst = &mut out[(first + k) * tile..(first + k + 1) * tile];
                    for y in 0..h as usize {
                        let start = (tr * h as usize + y) * bpr + tc * w as usize * 4;
                        let src = &view[start..start + w as usize * 4];
                        let drow = &mut dst[y * w as usize..(y + 1) * w as usize];
                        for (d, b) in drow.iter_mut().zip(src.chunks_exact(4)) {
                            *d = f32::from_bits(u32::from_ne_bytes([b[0], b[1], b[2], b[3]]));
                        }
                    }
                }
            }
            atlas.readback.unmap();
            first += m;
        }
        self.take_uncaptured()
    }
}
