//! Render pipelines, one per `.wgsl`, created lazily and cached on the `RenderContext`.

use std::sync::OnceLock;

use crate::data::VoxelType;

/// Colour target of every viewer (8-bit, display values written as is).
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

pub const SLICE_WGSL: &str = include_str!("../../shaders/slice.wgsl");
pub const MESH_WGSL: &str = include_str!("../../shaders/mesh.wgsl");
/// Value normalisation, LUT lookup, opacity correction: joined in front of the sources that
/// use them.
pub const COMMON_WGSL: &str = include_str!("../../shaders/common.wgsl");
/// Voxel fetch and trilinear reconstruction from a 3D texture named `volume`.
pub const TRILINEAR_WGSL: &str = include_str!("../../shaders/trilinear.wgsl");

/// The slice shader's source for a stored voxel type.
pub fn slice_source(vt: VoxelType) -> String {
    let tex = match vt {
        VoxelType::U8 | VoxelType::U16 => "texture_3d<u32>",
        VoxelType::I16 => "texture_3d<i32>",
        VoxelType::F32 => "texture_3d<f32>",
    };
    SLICE_WGSL.replace("VOXEL_TEXTURE", tex)
}

/// Every WGSL source the renderers compile (for the naga validation test).
pub fn all_sources() -> Vec<(String, String)> {
    let mut v = vec![("mesh.wgsl".to_string(), MESH_WGSL.to_string())];
    for vt in [VoxelType::U8, VoxelType::I16, VoxelType::F32] {
        v.push((format!("slice.wgsl[{}]", vt.name()), slice_source(vt)));
    }
    v.extend(super::slicing::sources());
    v
}

pub struct Pipeline {
    pub layout: wgpu::BindGroupLayout,
    pub pipeline: wgpu::RenderPipeline,
}

#[derive(Default)]
pub struct Pipelines {
    slice: [OnceLock<Pipeline>; 3],
    mesh: OnceLock<Pipeline>,
    pub(crate) slicing: super::slicing::SlicingPipelines,
}

fn depth_state(write: bool) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(wgpu::CompareFunction::Less),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
    }
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn texture_entry(
    binding: u32,
    sample_type: wgpu::TextureSampleType,
    dim: wgpu::TextureViewDimension,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension: dim,
            multisampled: false,
        },
        count: None,
    }
}

const LUT_SAMPLE: wgpu::TextureSampleType = wgpu::TextureSampleType::Float { filterable: false };

fn build(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    entries: &[wgpu::BindGroupLayoutEntry],
    buffers: &[Option<wgpu::VertexBufferLayout>],
    topology: wgpu::PrimitiveTopology,
) -> Pipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries,
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology,
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(depth_state(true)),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: COLOR_FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    Pipeline { layout, pipeline }
}

impl Pipelines {
    pub fn slice(&self, device: &wgpu::Device, vt: VoxelType) -> &Pipeline {
        let (slot, sample) = match vt {
            VoxelType::U8 | VoxelType::U16 => (0, wgpu::TextureSampleType::Uint),
            VoxelType::I16 => (1, wgpu::TextureSampleType::Sint),
            VoxelType::F32 => (2, wgpu::TextureSampleType::Float { filterable: false }),
        };
        self.slice[slot].get_or_init(|| {
            build(
                device,
                "slice",
                &slice_source(vt),
                &[
                    uniform_entry(0),
                    texture_entry(1, sample, wgpu::TextureViewDimension::D3),
                    texture_entry(2, LUT_SAMPLE, wgpu::TextureViewDimension::D2),
                ],
                &[],
                wgpu::PrimitiveTopology::TriangleStrip,
            )
        })
    }

    /// Lit-mesh pipeline (culling is off: one-sided meshes are shaded dark from behind).
    pub fn mesh(&self, device: &wgpu::Device) -> &Pipeline {
        self.mesh.get_or_init(|| {
            const ATTRS: [wgpu::VertexAttribute; 3] = wgpu::vertex_attr_array![
                0 => Float32x3, 1 => Float32x3, 2 => Float32
            ];
            build(
                device,
                "mesh",
                MESH_WGSL,
                &[
                    uniform_entry(0),
                    texture_entry(1, LUT_SAMPLE, wgpu::TextureViewDimension::D2),
                ],
                &[Some(wgpu::VertexBufferLayout {
                    array_stride: 32,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &ATTRS,
                })],
                wgpu::PrimitiveTopology::TriangleList,
            )
        })
    }
}
