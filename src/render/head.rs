//! The head renderer: mesh buffers, the blendshape storage buffers, and draws (the
//! layouts and pipelines are in `pipelines`).
//!
//! Per frame only the uniforms and the list of active unit weights are written; the mesh
//! and the deltas stay on the GPU from creation on. [`HeadRenderer::update`] also runs the
//! deformation, once per vertex, in a compute pass; the draws read its positions.

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3, Vec4};
use image::RgbaImage;
use wgpu::util::DeviceExt;

use crate::candide::{HeadMesh, Params};

use super::pipelines::{HeadPipelines, VertexAttrs};
use super::targets::COLOR_FORMAT;
use super::{Gpu, OrbitCamera, WindowSurface};
use crate::scene::HeadScene;

/// How the CANDIDE triangles are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Wireframe {
    /// Shaded head only.
    #[default]
    Off,
    /// Mask edges over the shaded head.
    Overlay,
    /// Mask edges alone.
    Only,
}

impl Wireframe {
    /// The next mode of the `W` key: off → overlay → only → off.
    pub fn next(self) -> Wireframe {
        match self {
            Wireframe::Off => Wireframe::Overlay,
            Wireframe::Overlay => Wireframe::Only,
            Wireframe::Only => Wireframe::Off,
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Uniforms {
    view_proj: [[f32; 4]; 4],
    model: [[f32; 4]; 4],
    eye: [f32; 4],
    light: [f32; 4],
    skin: [f32; 4],
    hair: [f32; 4],
    counts: [u32; 4],
    wire_colour: [f32; 4],
    /// [`crate::candide::Hairline::uniforms`].
    hairline: [[f32; 4]; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ActiveUnit {
    unit: u32,
    weight: f32,
}

/// One vertex as the GPU deformed it (see [`HeadRenderer::deform_on_gpu`]).
#[cfg(feature = "gpu-deform-check")]
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug)]
pub struct GpuVertex {
    pub world: [f32; 4],
    pub normal: [f32; 4],
    pub clip: [f32; 4],
}

/// Draws a [`HeadMesh`] deformed by [`Params`] from an [`OrbitCamera`].
pub struct HeadRenderer {
    pipelines: HeadPipelines,
    bind_group: wgpu::BindGroup,
    /// The deformed positions: written by `positions_pass` (`write_positions`), read by the
    /// draws (`read_positions`) through their bind groups, and by the agreement test.
    #[cfg_attr(not(feature = "gpu-deform-check"), allow(dead_code))]
    positions: wgpu::Buffer,
    write_positions: wgpu::BindGroup,
    read_positions: wgpu::BindGroup,
    uniforms: wgpu::Buffer,
    active: wgpu::Buffer,
    base: wgpu::Buffer,
    deltas: wgpu::Buffer,
    fan_offsets: wgpu::Buffer,
    fan_pairs: wgpu::Buffer,
    sampler: wgpu::Sampler,
    texture_view: wgpu::TextureView,
    vertex_attrs: wgpu::Buffer,
    indices: wgpu::Buffer,
    edges: wgpu::Buffer,
    n_indices: u32,
    n_edge_indices: u32,
    n_vertices: u32,
    n_units: usize,
    n_au: usize,
    /// Linear RGB of the shell and neck, matched to the texture's skin.
    pub skin: Vec3,
    pub hair: Vec3,
    pub wire_colour: Vec4,
    hairline: crate::candide::Hairline,
}

impl HeadRenderer {
    /// The renderer of `scene`'s head, texture and skin.
    pub fn for_scene(
        gpu: &Gpu,
        scene: &HeadScene,
        format: wgpu::TextureFormat,
        samples: u32,
    ) -> Self {
        Self::new(
            gpu,
            &scene.head,
            &scene.texture,
            scene.skin,
            format,
            samples,
        )
    }

    /// [`HeadRenderer::for_scene`] for a window's surface (its format and MSAA).
    pub fn for_surface(screen: &WindowSurface, scene: &HeadScene) -> Self {
        Self::for_scene(&screen.gpu, scene, screen.format(), screen.samples)
    }

    pub fn new(
        gpu: &Gpu,
        head: &HeadMesh,
        texture: &RgbaImage,
        skin: Vec3,
        format: wgpu::TextureFormat,
        samples: u32,
    ) -> Self {
        let device = &gpu.device;
        let storage = |label: &str, bytes: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            })
        };
        let basis = &head.basis;
        let base: Vec<[f32; 4]> = basis
            .base
            .iter()
            .map(|p| p.extend(1.0).to_array())
            .collect();
        let deltas: Vec<[f32; 4]> = if basis.deltas.is_empty() {
            vec![[0.0; 4]]
        } else {
            basis
                .deltas
                .iter()
                .map(|d| d.extend(0.0).to_array())
                .collect()
        };
        let base = storage("base vertices", bytemuck::cast_slice(&base));
        let deltas = storage("unit deltas", bytemuck::cast_slice(&deltas));
        let active_zero = vec![
            ActiveUnit {
                unit: 0,
                weight: 0.0
            };
            basis.n_units().max(1)
        ];
        let active = storage("active units", bytemuck::cast_slice(&active_zero));
        let fan_offsets = storage("fan offsets", bytemuck::cast_slice(&head.fans.offsets));
        let pairs: Vec<u32> = head.fans.pairs.iter().flatten().copied().collect();
        let fan_pairs = storage("fan pairs", bytemuck::cast_slice(&pairs));
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("head uniforms"),
            size: std::mem::size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let attrs: Vec<VertexAttrs> = head
            .uvs
            .iter()
            .zip(&head.surface)
            .zip(&head.flat)
            .map(|((uv, s), flat)| VertexAttrs {
                uv: uv.to_array(),
                surface: *s,
                flat: flat.to_array(),
            })
            .collect();
        let vertex_attrs = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("vertex attributes"),
            contents: bytemuck::cast_slice(&attrs),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let tri: Vec<u32> = head.triangles.iter().flatten().copied().collect();
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("triangles"),
            contents: bytemuck::cast_slice(&tri),
            usage: wgpu::BufferUsages::INDEX,
        });
        let edge_list: Vec<u32> = head.wire_edges.iter().flatten().copied().collect();
        let edges = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mask edges"),
            contents: bytemuck::cast_slice(&edge_list),
            usage: wgpu::BufferUsages::INDEX,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("face sampler"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let texture_view = upload_texture(gpu, texture);

        let pipelines = HeadPipelines::new(device, format, samples);
        let positions = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("deformed positions"),
            size: (basis.n_vertices().max(1) * 16) as u64,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let positions_group = |layout, binding| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("deformed positions"),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding,
                    resource: positions.as_entire_binding(),
                }],
            })
        };
        let write_positions = positions_group(&pipelines.write_layout, 0);
        let read_positions = positions_group(&pipelines.read_layout, 1);
        let buffers = [&uniforms, &base, &deltas, &active, &fan_offsets, &fan_pairs];
        let bind_group =
            head_bind_group(device, &pipelines.layout0, buffers, &texture_view, &sampler);
        HeadRenderer {
            pipelines,
            bind_group,
            positions,
            write_positions,
            read_positions,
            uniforms,
            active,
            base,
            deltas,
            fan_offsets,
            fan_pairs,
            sampler,
            texture_view,
            vertex_attrs,
            indices,
            edges,
            n_indices: tri.len() as u32,
            n_edge_indices: edge_list.len() as u32,
            n_vertices: basis.n_vertices() as u32,
            n_units: basis.n_units(),
            n_au: basis.n_au,
            skin,
            hair: crate::candide::HAIR_COLOUR,
            wire_colour: Vec4::new(0.02, 0.35, 0.12, 1.0),
            hairline: head.hairline,
        }
    }

    fn rebuild_bind_group(&mut self, device: &wgpu::Device) {
        let buffers = [
            &self.uniforms,
            &self.base,
            &self.deltas,
            &self.active,
            &self.fan_offsets,
            &self.fan_pairs,
        ];
        self.bind_group = head_bind_group(
            device,
            &self.pipelines.layout0,
            buffers,
            &self.texture_view,
            &self.sampler,
        );
    }

    /// Replaces the face texture (same UV layout), e.g. with the user's own face.
    pub fn set_texture(&mut self, gpu: &Gpu, texture: &RgbaImage, skin: Vec3) {
        self.texture_view = upload_texture(gpu, texture);
        self.skin = skin;
        self.rebuild_bind_group(&gpu.device);
    }

    /// Writes this frame's uniforms and active unit weights and records the deformation
    /// pass into `encoder` (one submission with the draws: a second one costs lavapipe
    /// more than the head itself); draws recorded after it see this frame's shape. The 3-D view applies the
    /// pose's rotation only: translation and scale place the face in a camera image,
    /// while the orbit camera frames the head itself.
    pub fn update(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        params: &Params,
        camera: &OrbitCamera,
        aspect: f32,
    ) {
        let model = params.pose.rotation_only().matrix();
        self.write(
            gpu,
            encoder,
            params,
            camera.view_proj(aspect),
            model,
            camera.eye(),
            camera.light_direction(),
        );
    }

    #[allow(clippy::too_many_arguments)]
    fn write(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        params: &Params,
        view_proj: Mat4,
        model: Mat4,
        eye: Vec3,
        light: Vec3,
    ) {
        let au = params.au.iter().take(self.n_au).enumerate();
        let su = params.su.iter().take(self.n_units - self.n_au).enumerate();
        let active: Vec<ActiveUnit> = au
            .map(|(i, w)| (i, *w))
            .chain(su.map(|(i, w)| (self.n_au + i, *w)))
            .filter(|(_, w)| *w != 0.0 && w.is_finite())
            .map(|(unit, weight)| ActiveUnit {
                unit: unit as u32,
                weight,
            })
            .collect();
        let u = Uniforms {
            view_proj: view_proj.to_cols_array_2d(),
            model: model.to_cols_array_2d(),
            eye: eye.extend(1.0).to_array(),
            light: light.extend(0.0).to_array(),
            skin: self.skin.extend(1.0).to_array(),
            hair: self.hair.extend(1.0).to_array(),
            counts: [self.n_vertices, active.len() as u32, 0, 0],
            wire_colour: self.wire_colour.to_array(),
            hairline: self.hairline.uniforms(),
        };
        gpu.queue
            .write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&u));
        if !active.is_empty() {
            gpu.queue
                .write_buffer(&self.active, 0, bytemuck::cast_slice(&active));
        }
        self.encode_positions(encoder);
    }

    /// Records the deformation pass: every vertex's blended position, once.
    fn encode_positions(&self, encoder: &mut wgpu::CommandEncoder) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("deform positions"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipelines.positions_pass);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_bind_group(1, &self.write_positions, &[]);
        pass.dispatch_workgroups(self.n_vertices.div_ceil(64), 1, 1);
    }

    /// Records the draws of the head into `pass`.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, wireframe: Wireframe) {
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_bind_group(1, &self.read_positions, &[]);
        if wireframe != Wireframe::Only {
            pass.set_pipeline(&self.pipelines.shaded);
            pass.set_vertex_buffer(0, self.vertex_attrs.slice(..));
            pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.n_indices, 0, 0..1);
        }
        if wireframe != Wireframe::Off {
            pass.set_pipeline(&self.pipelines.wire);
            pass.set_index_buffer(self.edges.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.n_edge_indices, 0, 0..1);
        }
    }

    /// Runs the vertex shader's deformation in a compute pass and reads back every
    /// vertex's world position, normal and clip position: the test of the GPU against
    /// the CPU reference (built for the tests only, feature `gpu-deform-check`).
    #[cfg(feature = "gpu-deform-check")]
    pub fn deform_on_gpu(
        &self,
        gpu: &Gpu,
        params: &Params,
        view_proj: Mat4,
        model: Mat4,
    ) -> Result<Vec<GpuVertex>, super::RenderError> {
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        self.write(
            gpu,
            &mut encoder,
            params,
            view_proj,
            model,
            Vec3::Z,
            Vec3::Z,
        );
        gpu.queue.submit([encoder.finish()]);
        let size = (self.n_vertices as usize * std::mem::size_of::<GpuVertex>()) as u64;
        let out = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("deformed"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("deformed readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group1 = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.pipelines.compute.get_bind_group_layout(1),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: self.positions.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: out.as_entire_binding(),
                },
            ],
        });
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.pipelines.compute);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_bind_group(1, &group1, &[]);
            pass.dispatch_workgroups(self.n_vertices.div_ceil(64), 1, 1);
        }
        encoder.copy_buffer_to_buffer(&out, 0, &readback, 0, size);
        gpu.queue.submit([encoder.finish()]);
        let bytes = super::offscreen::map_read(gpu, &readback)?;
        Ok(bytemuck::cast_slice(&bytes).to_vec())
    }
}

fn head_bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    buffers: [&wgpu::Buffer; 6],
    texture: &wgpu::TextureView,
    sampler: &wgpu::Sampler,
) -> wgpu::BindGroup {
    let mut entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .enumerate()
        .map(|(i, b)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource: b.as_entire_binding(),
        })
        .collect();
    entries.push(wgpu::BindGroupEntry {
        binding: 6,
        resource: wgpu::BindingResource::TextureView(texture),
    });
    entries.push(wgpu::BindGroupEntry {
        binding: 7,
        resource: wgpu::BindingResource::Sampler(sampler),
    });
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("head bind group"),
        layout,
        entries: &entries,
    })
}

/// Uploads an sRGB texture with a full mip chain.
fn upload_texture(gpu: &Gpu, image: &RgbaImage) -> wgpu::TextureView {
    let (w, h) = image.dimensions();
    let levels = 32 - w.max(h).max(1).leading_zeros();
    let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("face texture"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: levels,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: COLOR_FORMAT,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    let mut level_image = image.clone();
    for level in 0..levels {
        let (lw, lh) = level_image.dimensions();
        gpu.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: level,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            level_image.as_raw(),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * lw),
                rows_per_image: Some(lh),
            },
            wgpu::Extent3d {
                width: lw,
                height: lh,
                depth_or_array_layers: 1,
            },
        );
        if level + 1 < levels {
            level_image = image::imageops::resize(
                &level_image,
                (lw / 2).max(1),
                (lh / 2).max(1),
                image::imageops::FilterType::Triangle,
            );
        }
    }
    texture.create_view(&Default::default())
}
