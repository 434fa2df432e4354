//! The head renderer's bind group layouts, shader and pipelines: the compute pass that
//! deforms the mesh once per vertex, the shaded draw and the wireframe.
//!
//! Group 0 holds what every stage reads (uniforms, the mesh and its blendshape deltas,
//! the active units, the vertex fans, the texture and its sampler); group 1 holds the
//! deformed positions, written by the compute pass and read by the draws.

use bytemuck::{Pod, Zeroable};

use super::targets::DEPTH_FORMAT;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct VertexAttrs {
    pub uv: [f32; 2],
    pub surface: [f32; 4],
    pub flat: [f32; 3],
}

const SHADER: &str = include_str!("../../shaders/head.wgsl");

/// Layouts and pipelines, built once per renderer (for its colour format and MSAA).
pub(super) struct HeadPipelines {
    pub layout0: wgpu::BindGroupLayout,
    pub write_layout: wgpu::BindGroupLayout,
    pub read_layout: wgpu::BindGroupLayout,
    pub shaded: wgpu::RenderPipeline,
    pub wire: wgpu::RenderPipeline,
    pub positions_pass: wgpu::ComputePipeline,
    /// The deformation as a test reads it back (positions and normals); only built for
    /// the tests (feature `gpu-deform-check`), the product never runs it.
    #[cfg(feature = "gpu-deform-check")]
    pub compute: wgpu::ComputePipeline,
}

impl HeadPipelines {
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, samples: u32) -> Self {
        let all =
            wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT | wgpu::ShaderStages::COMPUTE;
        let storage_entry = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: all,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout0 = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("head layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: all,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage_entry(1),
                storage_entry(2),
                storage_entry(3),
                storage_entry(4),
                storage_entry(5),
                wgpu::BindGroupLayoutEntry {
                    binding: 6,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 7,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pass_entry = |binding, read_only, visibility| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let compute_only = wgpu::ShaderStages::COMPUTE;
        let group1 = |label, entries: &[wgpu::BindGroupLayoutEntry]| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries,
            })
        };
        let write_layout = group1("positions out", &[pass_entry(0, false, compute_only)]);
        let read_layout = group1("positions in", &[pass_entry(1, true, all)]);
        #[cfg(feature = "gpu-deform-check")]
        let test_layout = group1(
            "deform test",
            &[
                pass_entry(1, true, compute_only),
                pass_entry(2, false, compute_only),
            ],
        );
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("head.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let pipeline_layout = |label, group1: &wgpu::BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(&layout0), Some(group1)],
                immediate_size: 0,
            })
        };
        let render_layout = pipeline_layout("head pipeline layout", &read_layout);
        let compute_pipeline = |label, layout: &wgpu::BindGroupLayout, entry_point| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout(label, layout)),
                module: &module,
                entry_point: Some(entry_point),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let positions_pass = compute_pipeline("positions", &write_layout, "cs_positions");
        #[cfg(feature = "gpu-deform-check")]
        let compute = compute_pipeline("deform test", &test_layout, "cs_deform");
        let attributes = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x4, 2 => Float32x3];
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<VertexAttrs>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        };
        let depth = |write: bool, compare| {
            Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(write),
                depth_compare: Some(compare),
                stencil: Default::default(),
                bias: Default::default(),
            })
        };
        let multisample = wgpu::MultisampleState {
            count: samples,
            ..Default::default()
        };
        let target = [Some(wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let shaded = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shaded head"),
            layout: Some(&render_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout)],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                front_face: wgpu::FrontFace::Ccw,
                cull_mode: Some(wgpu::Face::Back),
                ..Default::default()
            },
            depth_stencil: depth(true, wgpu::CompareFunction::Less),
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &target,
            }),
            multiview_mask: None,
            cache: None,
        });
        let wire = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("wireframe"),
            layout: Some(&render_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_wire"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::LineList,
                ..Default::default()
            },
            depth_stencil: depth(true, wgpu::CompareFunction::LessEqual),
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_wire"),
                compilation_options: Default::default(),
                targets: &target,
            }),
            multiview_mask: None,
            cache: None,
        });
        HeadPipelines {
            layout0,
            write_layout,
            read_layout,
            shaded,
            wire,
            positions_pass,
            #[cfg(feature = "gpu-deform-check")]
            compute,
        }
    }
}
