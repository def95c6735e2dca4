//! Render pipelines, one per `.wgsl`, created lazily and cached on the `RenderContext`.

use std::sync::OnceLock;

use crate::data::VoxelType;

/// Colour target of every viewer (8-bit, display values written as is).
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

pub const SLICE_WGSL: &str = include_str!("../../shaders/slice.wgsl");
pub const MESH_WGSL: &str = include_str!("../../shaders/mesh.wgsl");
pub const VOLUME_WGSL: &str = include_str!("../../shaders/volume.wgsl");
/// Value normalisation, LUT lookup, opacity correction, lighting: joined in front of every
/// pipeline's source.
pub const COMMON_WGSL: &str = include_str!("../../shaders/common.wgsl");
/// Voxel fetch and trilinear reconstruction from a 3D texture named `volume`.
pub const TRILINEAR_WGSL: &str = include_str!("../../shaders/trilinear.wgsl");
/// The raycaster's reconstruction and table reads: in the shader, or by the texture unit.
pub const FILTER_SHADER_WGSL: &str = include_str!("../../shaders/filter_shader.wgsl");
pub const FILTER_HARDWARE_WGSL: &str = include_str!("../../shaders/filter_hardware.wgsl");

fn voxel_texture(vt: VoxelType) -> &'static str {
    match vt {
        VoxelType::U8 | VoxelType::U16 => "texture_3d<u32>",
        VoxelType::I16 => "texture_3d<i32>",
        VoxelType::F32 => "texture_3d<f32>",
    }
}

/// `common.wgsl` and `trilinear.wgsl` joined in front of a pipeline's own source, for a
/// stored voxel type.
fn with_common(source: &str, vt: VoxelType) -> String {
    format!("{COMMON_WGSL}\n{TRILINEAR_WGSL}\n{source}").replace("VOXEL_TEXTURE", voxel_texture(vt))
}

/// The slice shader's source for a stored voxel type.
pub fn slice_source(vt: VoxelType) -> String {
    with_common(SLICE_WGSL, vt)
}

/// The mesh shader's source (`common.wgsl` joined; it samples no volume).
pub fn mesh_source() -> String {
    format!("{COMMON_WGSL}\n{MESH_WGSL}")
}

/// The raycaster's source for a stored voxel type; `counting` adds a second target holding
/// the samples each ray took; `hardware` reads the field (then R32Float) and the tables
/// through a linear sampler.
pub fn volume_source(vt: VoxelType, counting: bool, hardware: bool) -> String {
    let (field, write) = if counting {
        ("@location(1) count: u32,", "out.count = res.samples;")
    } else {
        ("", "")
    };
    let filtering = if hardware {
        FILTER_HARDWARE_WGSL
    } else {
        FILTER_SHADER_WGSL
    };
    with_common(VOLUME_WGSL, vt)
        .replace("FILTERING", filtering)
        .replace("COUNT_FIELD", field)
        .replace("COUNT_WRITE", write)
}

/// Every WGSL source the renderers compile (for the naga validation test).
pub fn all_sources() -> Vec<(String, String)> {
    let mut v = vec![("mesh.wgsl".to_string(), mesh_source())];
    for vt in [VoxelType::U8, VoxelType::I16, VoxelType::F32] {
        v.push((format!("slice.wgsl[{}]", vt.name()), slice_source(vt)));
        for counting in [false, true] {
            v.push((
                format!("volume.wgsl[{}, counting {counting}]", vt.name()),
                volume_source(vt, counting, false),
            ));
        }
    }
    v.push((
        "volume.wgsl[hardware filtering]".to_string(),
        volume_source(VoxelType::F32, true, true),
    ));
    v.extend(super::slicing::sources());
    v
}

/// Format of the per-pixel sample-count target of a counting raycast pass.
pub const COUNT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;

pub struct Pipeline {
    pub layout: wgpu::BindGroupLayout,
    pub pipeline: wgpu::RenderPipeline,
}

#[derive(Default)]
pub struct Pipelines {
    slice: [OnceLock<Pipeline>; 3],
    mesh: OnceLock<Pipeline>,
    pub(crate) slicing: super::slicing::SlicingPipelines,
    volume: std::sync::Mutex<std::collections::HashMap<VolumeVariant, std::sync::Arc<Pipeline>>>,
}

/// Which raycast pipeline: the stored type, the sample-count target, and the options that
/// are compiled in as override constants (see `shaders/volume.wgsl`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct VolumeVariant {
    pub voxel_type: VoxelType,
    pub counting: bool,
    /// 0 emission, 1 MIP, 2 MinIP, 3 average, 4 isosurface.
    pub mode: u32,
    /// 0 post, 1 pre, 2 pre-integrated.
    pub classification: u32,
    pub shading: bool,
    pub jitter: bool,
    pub skipping: bool,
    pub adaptive: bool,
    pub blend_bits: u32,
    /// `Filtering::Hardware`: the field (R32Float) and tables through a linear sampler.
    pub hardware_filter: bool,
}

fn voxel_slot(vt: VoxelType) -> (usize, wgpu::TextureSampleType) {
    match vt {
        VoxelType::U8 | VoxelType::U16 => (0, wgpu::TextureSampleType::Uint),
        VoxelType::I16 => (1, wgpu::TextureSampleType::Sint),
        VoxelType::F32 => (2, wgpu::TextureSampleType::Float { filterable: false }),
    }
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
        let (slot, sample) = voxel_slot(vt);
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
                &mesh_source(),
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

    /// Raycast pipeline: a fullscreen triangle, no depth attachment (the opaque depth is a
    /// texture), premultiplied "under" blending onto the opaque colour. Created once per
    /// variant in use.
    pub fn volume(&self, device: &wgpu::Device, key: VolumeVariant) -> std::sync::Arc<Pipeline> {
        let mut map = self.volume.lock().unwrap_or_else(|e| e.into_inner());
        map.entry(key)
            .or_insert_with(|| std::sync::Arc::new(build_volume(device, key)))
            .clone()
    }
}

fn build_volume(device: &wgpu::Device, key: VolumeVariant) -> Pipeline {
    let hw = key.hardware_filter;
    let (_, mut sample) = voxel_slot(key.voxel_type);
    if hw {
        sample = wgpu::TextureSampleType::Float { filterable: true };
    }
    let counting = key.counting;
    let source = volume_source(key.voxel_type, counting, hw);
    let desc = wgpu::ShaderModuleDescriptor {
        label: Some("volume"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    };
    // SAFETY: the raycaster is our own shader, not user code. Every textureLoad
    // coordinate is clamped in the shader (voxels to [0, dims − 1], table entries to
    // [0, n − 1], skip blocks to the grid, depth at the fragment's own pixel), and
    // every loop has an explicit bound (MAX_STEPS or a fixed count), so wgpu's
    // injected bounds checks and loop counters only cost time (≈ a third of it on
    // llvmpipe, where each check runs per lane).
    let module = unsafe {
        device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked())
    };
    let b = |v: bool| if v { 1.0 } else { 0.0 };
    let constants = [
        ("MODE", key.mode as f64),
        ("CLASSIFICATION", key.classification as f64),
        ("SHADING", b(key.shading)),
        ("JITTER", b(key.jitter)),
        ("SKIPPING", b(key.skipping)),
        ("ADAPTIVE", b(key.adaptive)),
        ("BLEND_BITS", key.blend_bits as f64),
    ];
    let options = wgpu::PipelineCompilationOptions {
        constants: &constants,
        zero_initialize_workgroup_memory: false,
    };
    let float = wgpu::TextureSampleType::Float { filterable: hw };
    let mut uniform = uniform_entry(0);
    uniform.visibility = wgpu::ShaderStages::FRAGMENT;
    let mut entries = vec![
        uniform,
        texture_entry(1, sample, wgpu::TextureViewDimension::D3),
        texture_entry(2, float, wgpu::TextureViewDimension::D2),
        texture_entry(
            3,
            wgpu::TextureSampleType::Depth,
            wgpu::TextureViewDimension::D2,
        ),
        texture_entry(4, float, wgpu::TextureViewDimension::D2),
        texture_entry(
            5,
            wgpu::TextureSampleType::Uint,
            wgpu::TextureViewDimension::D3,
        ),
    ];
    if hw {
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: 6,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            count: None,
        });
    }
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("volume"),
        entries: &entries,
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("volume"),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let under = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
        operation: wgpu::BlendOperation::Add,
    };
    let mut targets = vec![Some(wgpu::ColorTargetState {
        format: COLOR_FORMAT,
        blend: Some(wgpu::BlendState {
            color: under,
            alpha: under,
        }),
        write_mask: wgpu::ColorWrites::ALL,
    })];
    if counting {
        targets.push(Some(wgpu::ColorTargetState {
            format: COUNT_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        }));
    }
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("volume"),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: options.clone(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: options,
            targets: &targets,
        }),
        multiview_mask: None,
        cache: None,
    });
    Pipeline { layout, pipeline }
}
