//! Texture-based volume rendering (thesis §3.5), for the run-time-against-error comparison
//! with the raycaster: view-aligned proxy slices through the 3D texture (§3.5.2) or three
//! object-aligned stacks of 2D slices (§3.5.1), blended back to front by the GPU's blending
//! units into a colour target of the chosen precision. Reference: K. Engel, M. Hadwiger,
//! J. Kniss, C. Rezk-Salama, D. Weiskopf, *Real-Time Volume Graphics* (2006), ch. 3.
//!
//! Both methods approximate the emission–absorption model of [`VolumeMode::Emission`]
//! (`pixel = I + T·behind`) with post-classification and opacity correction
//! `α = 1 − (1 − α_u)^(Δ / unit_length)` (α_u: opacity per unit length).
//!
//! # 3D-texture slicing (`SlicingMethod::Slicing3d`)
//! PASS 1: opaque geometry (slices, surfaces) into colour + depth, with the viewer's own
//! pipelines. PASS 2: the proxy polygons, planes ⟂ the camera's view axis spaced
//! `Δ = step · min(spacing)` and intersected on the CPU with the box of voxel centres
//! (`[0, dims − 1]` in index space, `−½ … ½` for an axis of one voxel, mapped to world by
//! origin, spacing and orientation), drawn back to front, depth-tested against the opaque
//! depth without writing it, each fragment trilinear → LUT → opacity-corrected →
//! premultiplied, composited by the blend state `src·1 + dst·(1 − src.a)`. PASS 3: the blend
//! target converted to the 8-bit image and read back.
//!
//! Plane `k` lies at view depth `d_far − (k + ½)·Δ` (the far box corner's depth): each plane
//! stands for the slab of thickness Δ around it (midpoint rule), so a ray along the view
//! axis through a box whose depth is a multiple of Δ integrates exactly its length.
//! Known errors, kept so that the benchmark shows them:
//! - every fragment uses the exponent `Δ / unit_length`, while an off-axis ray of a
//!   perspective camera crosses the planes `Δ / cos θ` apart (θ: angle to the view axis):
//!   opacity is underestimated towards the image corners (orthographic rays are exact);
//! - at the box's entry and exit the last slab is counted whole or not at all, an error of
//!   up to `Δ/2` of path length at each end for rays not along the view axis, and the same at
//!   opaque geometry;
//! - blending in the target's precision: an Rgba8Unorm target rounds the composite to
//!   8 bits after every slice, so contributions below ½/255 vanish (the banding of thesis
//!   Fig. 3.13); Rgba16Float rounds to an 11-bit mantissa.
//!
//! # 2D-texture slicing (`SlicingMethod::Slicing2d`)
//! The field is uploaded once as three 2D-array textures, one stack per grid axis
//! ([`RenderContext::stack_textures`], counted in `GpuStats::stack_uploads`). Per frame the
//! stack whose slice normal is most parallel to the view axis is chosen and its grid slices
//! are drawn back to front (ordered by the index distance from the eye, right for every ray
//! of a perspective camera too), with bilinear interpolation inside each slice and none
//! between slices. Opacity is corrected for the **actual distance between slices along each
//! fragment's ray**, `spacing_k / |n_k · r|`; the first and last slice stand for half a slab,
//! so a ray through both end slices integrates exactly its length inside the box. Artefacts
//! expected: jumps where the chosen stack switches, visible slice structure at oblique views.
//!
//! Accumulation runs in the chosen [`BlendTarget`]; opaque geometry is drawn into an 8-bit
//! target first (the viewer's format) and copied into the blend target. On a device without
//! `FLOAT32_BLENDABLE` (requested by [`RenderContext::from_adapter`] where the adapter has
//! it) an Rgba32Float target is composited in the shader instead, one pass per slice reading
//! the composite so far from a second target (same image, one pass per slice slower). The GL
//! backend cannot render to Rgba32Float at all: that target is an `Err` there (use
//! Rgba16Float).

use std::collections::HashMap;
use std::ops::Range;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};

use bytemuck::{Pod, Zeroable};
use glam::DVec3;
use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::camera::{mat4_f32, Camera, CameraParams, Projection};
use super::context::RenderContext;
use super::pipelines::{Pipeline, COLOR_FORMAT, COMMON_WGSL, DEPTH_FORMAT, TRILINEAR_WGSL};
use super::viewer::{draw_opaque, range_uniform, read_back, scene_bounds};
use crate::data::{
    Classification, Image, Renderable, ScalarField, VolumeMode, VolumeRenderable, VoxelType,
};

pub const SLICING3D_WGSL: &str = include_str!("../../shaders/slicing3d.wgsl");
pub const SLICING2D_WGSL: &str = include_str!("../../shaders/slicing2d.wgsl");
pub const SLICING_BLIT_WGSL: &str = include_str!("../../shaders/slicing_blit.wgsl");

/// Most proxy slices one frame may draw (a guard against a vanishing `step`).
pub const MAX_SLICES: usize = 1 << 16;

/// Precision of the colour target the slices are blended into.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum BlendTarget {
    Rgba8Unorm,
    Rgba16Float,
    Rgba32Float,
}

impl BlendTarget {
    pub const ALL: [BlendTarget; 3] = [
        BlendTarget::Rgba8Unorm,
        BlendTarget::Rgba16Float,
        BlendTarget::Rgba32Float,
    ];

    /// The wgpu format of the target.
    pub fn format(self) -> wgpu::TextureFormat {
        match self {
            BlendTarget::Rgba8Unorm => wgpu::TextureFormat::Rgba8Unorm,
            BlendTarget::Rgba16Float => wgpu::TextureFormat::Rgba16Float,
            BlendTarget::Rgba32Float => wgpu::TextureFormat::Rgba32Float,
        }
    }

    fn slot(self) -> usize {
        match self {
            BlendTarget::Rgba8Unorm => 0,
            BlendTarget::Rgba16Float => 1,
            BlendTarget::Rgba32Float => 2,
        }
    }
}

/// Which texture-slicing method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum SlicingMethod {
    /// View-aligned planes through the 3D texture, trilinear.
    Slicing3d,
    /// Three object-aligned stacks of 2D slices, bilinear, the stack most facing the viewer.
    Slicing2d,
}

/// Options of [`render_volume_slicing`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SlicingOptions {
    pub method: SlicingMethod,
    pub target: BlendTarget,
    /// Distance between proxy slices in voxels of the finest spacing (3D); the 2D variant
    /// uses the grid's own slices and ignores it.
    pub step: f64,
}

impl Default for SlicingOptions {
    fn default() -> Self {
        SlicingOptions {
            method: SlicingMethod::Slicing3d,
            target: BlendTarget::Rgba32Float,
            step: 1.0,
        }
    }
}

// ---------------------------------------------------------------------------------------
// Shader sources and pipelines
// ---------------------------------------------------------------------------------------

fn voxel_slot(vt: VoxelType) -> (usize, wgpu::TextureSampleType, &'static str) {
    match vt {
        VoxelType::U8 | VoxelType::U16 => (0, wgpu::TextureSampleType::Uint, "u32"),
        VoxelType::I16 => (1, wgpu::TextureSampleType::Sint, "i32"),
        VoxelType::F32 => (
            2,
            wgpu::TextureSampleType::Float { filterable: false },
            "f32",
        ),
    }
}

/// The 3D-slicing shader's source for a stored voxel type (shared functions joined).
pub fn slicing3d_source(vt: VoxelType) -> String {
    let tex = format!("texture_3d<{}>", voxel_slot(vt).2);
    format!("{COMMON_WGSL}\n{TRILINEAR_WGSL}\n{SLICING3D_WGSL}").replace("VOXEL_TEXTURE", &tex)
}

/// The 2D-slicing shader's source for a stored voxel type (shared functions joined).
pub fn slicing2d_source(vt: VoxelType) -> String {
    let tex = format!("texture_2d_array<{}>", voxel_slot(vt).2);
    format!("{COMMON_WGSL}\n{SLICING2D_WGSL}").replace("VOXEL_TEXTURE", &tex)
}

/// This renderer's WGSL sources, for the naga validation test.
pub(crate) fn sources() -> Vec<(String, String)> {
    let mut v = Vec::new();
    for vt in [VoxelType::U8, VoxelType::I16, VoxelType::F32] {
        v.push((
            format!("slicing3d.wgsl[{}]", vt.name()),
            slicing3d_source(vt),
        ));
        v.push((
            format!("slicing2d.wgsl[{}]", vt.name()),
            slicing2d_source(vt),
        ));
    }
    v.push(("slicing_blit.wgsl".into(), SLICING_BLIT_WGSL.into()));
    v
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum PipelineKey {
    Slices {
        method: SlicingMethod,
        voxel_slot: usize,
        target_slot: usize,
        /// Composite in the shader, one pass per slice (no blending of the target format).
        manual: bool,
    },
    Blit(wgpu::TextureFormat),
}

/// The slicing pipelines of one device, created on first use.
#[derive(Default)]
pub(crate) struct SlicingPipelines {
    map: Mutex<HashMap<PipelineKey, Arc<Pipeline>>>,
}

impl SlicingPipelines {
    fn get(&self, device: &wgpu::Device, key: PipelineKey) -> Arc<Pipeline> {
        let mut map = self.map.lock().unwrap_or_else(|e| e.into_inner());
        map.entry(key)
            .or_insert_with(|| Arc::new(build_pipeline(device, key)))
            .clone()
    }

    fn slices(
        &self,
        device: &wgpu::Device,
        method: SlicingMethod,
        vt: VoxelType,
        target: BlendTarget,
        manual: bool,
    ) -> Arc<Pipeline> {
        let key = PipelineKey::Slices {
            method,
            voxel_slot: voxel_slot(vt).0,
            target_slot: target.slot(),
            manual,
        };
        self.get(device, key)
    }
}

fn texture_entry(
    binding: u32,
    sample_type: wgpu::TextureSampleType,
    view_dimension: wgpu::TextureViewDimension,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension,
            multisampled: false,
        },
        count: None,
    }
}

fn build_pipeline(device: &wgpu::Device, key: PipelineKey) -> Pipeline {
    const LUT: wgpu::TextureSampleType = wgpu::TextureSampleType::Float { filterable: false };
    const POS: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![0 => Float32x3];
    const SLICE: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![0 => Float32x2];
    let uniform = wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let over = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
        operation: wgpu::BlendOperation::Add,
    };
    let mut fragment_entry = "fs_main";
    let (label, source, mut entries, buffers, topology, format, blend, depth) = match key {
        PipelineKey::Slices {
            method,
            voxel_slot,
            target_slot,
            manual,
        } => {
            let vt = [VoxelType::U8, VoxelType::I16, VoxelType::F32][voxel_slot];
            let sample = self::voxel_slot(vt).1;
            let format = BlendTarget::ALL[target_slot].format();
            let blend = (!manual).then_some(wgpu::BlendState {
                color: over,
                alpha: over,
            });
            if manual {
                fragment_entry = "fs_manual";
            }
            match method {
                SlicingMethod::Slicing3d => (
                    "slicing3d",
                    slicing3d_source(vt),
                    vec![
                        uniform,
                        texture_entry(1, sample, wgpu::TextureViewDimension::D3),
                        texture_entry(2, LUT, wgpu::TextureViewDimension::D2),
                    ],
                    vec![Some(wgpu::VertexBufferLayout {
                        array_stride: 12,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &POS,
                    })],
                    wgpu::PrimitiveTopology::TriangleList,
                    format,
                    blend,
                    true,
                ),
                SlicingMethod::Slicing2d => (
                    "slicing2d",
                    slicing2d_source(vt),
                    vec![
                        uniform,
                        texture_entry(1, sample, wgpu::TextureViewDimension::D2Array),
                        texture_entry(2, LUT, wgpu::TextureViewDimension::D2),
                    ],
                    vec![Some(wgpu::VertexBufferLayout {
                        array_stride: 8,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &SLICE,
                    })],
                    wgpu::PrimitiveTopology::TriangleStrip,
                    format,
                    blend,
                    true,
                ),
            }
        }
        PipelineKey::Blit(format) => (
            "slicing blit",
            SLICING_BLIT_WGSL.to_string(),
            vec![texture_entry(0, LUT, wgpu::TextureViewDimension::D2)],
            vec![],
            wgpu::PrimitiveTopology::TriangleList,
            format,
            None,
            false,
        ),
    };
    if fragment_entry == "fs_manual" {
        entries.push(texture_entry(3, LUT, wgpu::TextureViewDimension::D2));
    }
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &entries,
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
            buffers: &buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology,
            cull_mode: None,
            ..Default::default()
        },
        // Proxy slices are tested against the opaque depth but never write it.
        depth_stencil: depth.then(|| wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        }),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(fragment_entry),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    Pipeline { layout, pipeline }
}

// ---------------------------------------------------------------------------------------
// Uniforms (every member a vec4 or mat4: no implicit padding)
// ---------------------------------------------------------------------------------------

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Slicing3dUniforms {
    view_proj: [[f32; 4]; 4],
    origin: [f32; 4],
    inv_dir: [[f32; 4]; 3],
    inv_spacing: [f32; 4],
    max_index: [f32; 4],
    range: [f32; 4],
    /// x: Δ / unit_length; yzw: padding.
    slab: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Slicing2dUniforms {
    view_proj: [[f32; 4]; 4],
    origin: [f32; 4],
    axis_s: [f32; 4],
    axis_t: [f32; 4],
    axis_k: [f32; 4],
    extent: [f32; 4],
    max_index: [f32; 4],
    grad_k: [f32; 4],
    eye: [f32; 4],
    view_dir: [f32; 4],
    range: [f32; 4],
}

fn v4(v: DVec3, w: f32) -> [f32; 4] {
    [v.x as f32, v.y as f32, v.z as f32, w]
}

// ---------------------------------------------------------------------------------------
// 2D slice stacks
// ---------------------------------------------------------------------------------------

/// A field as three stacks of 2D slices: `views[a]` is a 2D-array texture with one layer per
/// grid index along axis `a`, each layer spanning the other two axes in increasing order.
pub struct StackTextures {
    pub views: [wgpu::TextureView; 3],
    pub voxel_type: VoxelType,
    /// Kept alive with their views.
    _textures: [wgpu::Texture; 3],
}

/// The two in-plane axes of the slices across axis `a`, in increasing order.
fn in_plane_axes(a: usize) -> (usize, usize) {
    match a {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

/// The field's voxels rearranged into layers across axis `a` (pure; `es` bytes a voxel):
/// layer k, row t, column s holds voxel (index[a] = k, index[s] = column, index[t] = row).
pub fn stack_bytes(bytes: &[u8], dims: [usize; 3], es: usize, a: usize) -> Vec<u8> {
    let (s, t) = in_plane_axes(a);
    let layer = dims[s] * dims[t] * es;
    let mut out = vec![0u8; layer * dims[a]];
    let stride = [es, es * dims[0], es * dims[0] * dims[1]];
    out.par_chunks_mut(layer.max(1))
        .enumerate()
        .for_each(|(k, dst)| {
            for it in 0..dims[t] {
                for is in 0..dims[s] {
                    let src = k * stride[a] + is * stride[s] + it * stride[t];
                    let d = (it * dims[s] + is) * es;
                    dst[d..d + es].copy_from_slice(&bytes[src..src + es]);
                }
            }
        });
    out
}

/// Uploads the three stacks (called through [`RenderContext::stack_textures`], which caches
/// them by the field's identity).
pub(crate) fn upload_stacks(
    ctx: &RenderContext,
    field: &Arc<ScalarField>,
) -> Result<StackTextures, String> {
    let dims = field.dims();
    let vt = field.voxel_type();
    let max2 = ctx.limits.max_texture_dimension_2d as usize;
    let max_layers = ctx.limits.max_texture_array_layers as usize;
    let format = match vt {
        VoxelType::U8 => wgpu::TextureFormat::R8Uint,
        VoxelType::U16 => wgpu::TextureFormat::R16Uint,
        VoxelType::I16 => wgpu::TextureFormat::R16Sint,
        VoxelType::F32 => wgpu::TextureFormat::R32Float,
    };
    let bytes = field.voxels().as_bytes();
    let mut textures = Vec::with_capacity(3);
    for a in 0..3 {
        let (s, t) = in_plane_axes(a);
        if dims[s] > max2 || dims[t] > max2 || dims[a] > max_layers {
            return Err(format!(
                "2D-texture slicing: a field of {}×{}×{} voxels needs slices of up to \
                 {max2}² texels and up to {max_layers} layers on this GPU ({})",
                dims[0],
                dims[1],
                dims[2],
                ctx.describe()
            ));
        }
        let size = wgpu::Extent3d {
            width: dims[s] as u32,
            height: dims[t] as u32,
            depth_or_array_layers: dims[a] as u32,
        };
        let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("slice stack"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        // The stack across z is the field's own memory order.
        let owned;
        let data = if a == 2 {
            bytes
        } else {
            owned = stack_bytes(bytes, dims, vt.size(), a);
            &owned[..]
        };
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some((dims[s] * vt.size()) as u32),
                rows_per_image: Some(dims[t] as u32),
            },
            size,
        );
        textures.push(texture);
    }
    let view = |t: &wgpu::Texture| {
        t.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        })
    };
    let views = [view(&textures[0]), view(&textures[1]), view(&textures[2])];
    let textures: [wgpu::Texture; 3] = textures
        .try_into()
        .map_err(|_| "internal: three stack textures expected".to_string())?;
    Ok(StackTextures {
        views,
        voxel_type: vt,
        _textures: textures,
    })
}

// ---------------------------------------------------------------------------------------
// Proxy geometry (pure, CPU)
// ---------------------------------------------------------------------------------------

/// Index-space extent of the box of one axis: voxel centres `0 … n − 1`, or `−½ … ½` for an
/// axis of one voxel (so a single layer is visible).
fn index_extent(n: usize) -> (f64, f64) {
    if n <= 1 {
        (-0.5, 0.5)
    } else {
        (0.0, (n - 1) as f64)
    }
}

/// The eight world corners of the field's box; corner `c` takes the high end on axis `a`
/// where bit `a` of `c` is set.
pub fn box_corners(field: &ScalarField) -> [DVec3; 8] {
    let ext = field.dims().map(index_extent);
    std::array::from_fn(|c| {
        let ijk = [0, 1, 2].map(|a| {
            if c & (1 << a) != 0 {
                ext[a].1
            } else {
                ext[a].0
            }
        });
        DVec3::from(field.world_of_index(ijk))
    })
}

/// The proxy polygons of one frame as a triangle list.
pub struct ProxySlices {
    pub vertices: Vec<[f32; 3]>,
    /// Each plane's range of `vertices`, back to front.
    pub planes: Vec<Range<u32>>,
}

/// View-aligned proxy polygons of 3D-texture slicing as a triangle list, back to front:
/// planes `dot(p − eye, forward) = d_far − (k + ½)·delta` cut with the box (`corners` as
/// [`box_corners`] orders them), each polygon fanned from its first vertex, vertices sorted
/// by angle in the plane (`right`, `up` span it); planes that miss the box are left out.
pub fn view_aligned_slices(
    corners: &[DVec3; 8],
    eye: DVec3,
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    delta: f64,
) -> Result<ProxySlices, String> {
    if !(delta.is_finite() && delta > 0.0) {
        return Err(format!("slice distance must be > 0, got {delta}"));
    }
    let depth = corners.map(|c| (c - eye).dot(forward));
    let d_near = depth.iter().copied().fold(f64::INFINITY, f64::min);
    let d_far = depth.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let thickness = d_far - d_near;
    if !thickness.is_finite() {
        return Err("the volume's box is not finite".into());
    }
    let planes = ((thickness / delta - 0.5).ceil().max(0.0)) as usize;
    if planes > MAX_SLICES {
        return Err(format!(
            "step too small: {planes} slices through the volume (at most {MAX_SLICES})"
        ));
    }
    // A box thinner than half a slab still gets one plane, through its middle.
    let depths: Vec<f64> = if planes == 0 {
        vec![0.5 * (d_near + d_far)]
    } else {
        (0..planes)
            .map(|k| d_far - (k as f64 + 0.5) * delta)
            .collect()
    };
    let mut verts = Vec::with_capacity(depths.len() * 12);
    let mut ranges = Vec::with_capacity(depths.len());
    let mut poly: Vec<DVec3> = Vec::with_capacity(6);
    for &d in &depths {
        poly.clear();
        for c in 0..8usize {
            for a in 0..3 {
                let n = c | (1 << a);
                if n == c {
                    continue;
                }
                let (s0, s1) = (depth[c] - d, depth[n] - d);
                if (s0 < 0.0) != (s1 < 0.0) {
                    poly.push(corners[c] + (corners[n] - corners[c]) * (s0 / (s0 - s1)));
                }
            }
        }
        if poly.len() < 3 {
            continue;
        }
        let centre = poly.iter().copied().sum::<DVec3>() / poly.len() as f64;
        let angle = |p: &DVec3| (*p - centre).dot(up).atan2((*p - centre).dot(right));
        poly.sort_by(|p, q| angle(p).total_cmp(&angle(q)));
        let f = |p: DVec3| [p.x as f32, p.y as f32, p.z as f32];
        let start = verts.len() as u32;
        for i in 1..poly.len() - 1 {
            verts.extend_from_slice(&[f(poly[0]), f(poly[i]), f(poly[i + 1])]);
        }
        ranges.push(start..verts.len() as u32);
    }
    Ok(ProxySlices {
        vertices: verts,
        planes: ranges,
    })
}

/// The slices of 2D-texture slicing across axis `a` in back-to-front order, as
/// `(k, weight)`: weight is the slab `[k − ½, k + ½] ∩ box` in voxels (½ at the ends, 1 for a
/// single slice). `eye_k` is the eye's continuous index along `a`.
pub fn stack_order(n: usize, eye_k: f64) -> Vec<[f32; 2]> {
    let (lo, hi) = index_extent(n);
    let mut ks: Vec<usize> = (0..n).collect();
    ks.sort_by(|&p, &q| {
        (q as f64 - eye_k)
            .abs()
            .total_cmp(&(p as f64 - eye_k).abs())
    });
    ks.into_iter()
        .map(|k| {
            let w = (k as f64 + 0.5).min(hi) - (k as f64 - 0.5).max(lo);
            [k as f32, w as f32]
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// The renderer
// ---------------------------------------------------------------------------------------

fn validate(
    ctx: &RenderContext,
    volume: &VolumeRenderable,
    width: u32,
    height: u32,
    options: &SlicingOptions,
) -> Result<(), String> {
    let style = &volume.style;
    if style.mode != VolumeMode::Emission {
        return Err(format!(
            "texture slicing renders the emission–absorption mode only, not {:?}",
            style.mode
        ));
    }
    if style.classification != Classification::Post {
        return Err(format!(
            "texture slicing classifies after interpolation only (Post), not {:?}",
            style.classification
        ));
    }
    if style.shading {
        return Err("texture slicing does not shade (set shading to false)".into());
    }
    if !(options.step.is_finite() && options.step > 0.0) {
        return Err(format!("slicing step must be > 0, got {}", options.step));
    }
    let max = ctx.limits.max_texture_dimension_2d;
    if width == 0 || height == 0 || width > max || height > max {
        return Err(format!(
            "image size {width}×{height} is outside 1 – {max} (this GPU's 2D-texture limit)"
        ));
    }
    Ok(())
}

/// Renders `volume` (and any opaque `geometry`, drawn first with depth) by texture slicing
/// with the same camera conventions as [`super::render_scene`] (the camera frames the
/// volume and the geometry together); the result is read back as an 8-bit image. Modes
/// other than emission–absorption, pre-classification and shading are refused with `Err`,
/// as are GPU errors.
#[allow(clippy::too_many_arguments)] // the interface the benchmarks call
pub fn render_volume_slicing(
    ctx: &RenderContext,
    volume: &VolumeRenderable,
    geometry: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
    options: &SlicingOptions,
) -> Result<Image, String> {
    validate(ctx, volume, width, height, options)?;
    camera.validate()?;
    ctx.guarded("texture slicing", || {
        let image = render_unguarded(
            ctx, volume, geometry, camera, width, height, background, options,
        )?;
        ctx.stats.frames.fetch_add(1, Ordering::Relaxed);
        Ok(image)
    })
}

/// What the slice pass draws: triangle ranges (3D, one per plane) or instanced quads (2D).
enum SliceDraw {
    Triangles {
        vertices: wgpu::Buffer,
        planes: Vec<Range<u32>>,
    },
    Quads {
        instances: wgpu::Buffer,
        count: u32,
    },
}

impl SliceDraw {
    fn slices(&self) -> usize {
        match self {
            SliceDraw::Triangles { planes, .. } => planes.len(),
            SliceDraw::Quads { count, .. } => *count as usize,
        }
    }

    /// Records slices `range` (in back-to-front order).
    fn draw(&self, pass: &mut wgpu::RenderPass<'_>, range: Range<usize>) {
        if range.is_empty() {
            return;
        }
        match self {
            SliceDraw::Triangles { vertices, planes } => {
                pass.set_vertex_buffer(0, vertices.slice(..));
                if let (Some(first), Some(last)) = (
                    planes.get(range.start),
                    planes.get(range.end.wrapping_sub(1)),
                ) {
                    pass.draw(first.start..last.end, 0..1);
                }
            }
            SliceDraw::Quads { instances, .. } => {
                pass.set_vertex_buffer(0, instances.slice(..));
                pass.draw(0..4, range.start as u32..range.end as u32);
            }
        }
    }
}

/// A frame's slices, ready to draw: the uniforms, the field's texture (3D volume or the
/// chosen 2D stack) and the geometry.
struct Prepared {
    uniforms: wgpu::Buffer,
    data: wgpu::TextureView,
    voxel_type: VoxelType,
    draw: Option<SliceDraw>,
}

#[allow(clippy::too_many_arguments)]
fn render_unguarded(
    ctx: &RenderContext,
    volume: &VolumeRenderable,
    geometry: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
    options: &SlicingOptions,
) -> Result<Image, String> {
    let field = &volume.field;
    let device = &ctx.device;
    let (mut lo, mut hi) = field.bounds();
    if !geometry.is_empty() {
        let (glo, ghi) = scene_bounds(geometry);
        for c in 0..3 {
            lo[c] = lo[c].min(glo[c]);
            hi[c] = hi[c].max(ghi[c]);
        }
    }
    let cam = camera.resolve((lo, hi), width as f64 / height as f64);
    let lut = ctx.lut_texture(&volume.transfer)?;
    let r = range_uniform(&volume.transfer);
    let range = [r[0], r[1], r[2], 0.0];
    let prepared = match options.method {
        SlicingMethod::Slicing3d => prepare_3d(ctx, volume, &cam, range, options)?,
        SlicingMethod::Slicing2d => prepare_2d(ctx, volume, &cam, range)?,
    };
    // Devices without FLOAT32_BLENDABLE (GL, some mobile GPUs) composite an Rgba32Float
    // target in the shader instead: one pass per slice, ping-ponging two targets.
    let manual = options.target == BlendTarget::Rgba32Float
        && !device
            .features()
            .contains(wgpu::Features::FLOAT32_BLENDABLE);
    let pipe = ctx.pipelines.slicing.slices(
        device,
        options.method,
        prepared.voxel_type,
        options.target,
        manual,
    );

    // Targets: the blend target (two for the manual composite), the shared depth, and (for
    // float targets) one 8-bit image that first holds the opaque pass and at the end the
    // converted result.
    let size = wgpu::Extent3d {
        width,
        height,
        depth_or_array_layers: 1,
    };
    let texture = |label, format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let usage = wgpu::TextureUsages::RENDER_ATTACHMENT
        | wgpu::TextureUsages::TEXTURE_BINDING
        | wgpu::TextureUsages::COPY_SRC
        | wgpu::TextureUsages::COPY_DST;
    let format = options.target.format();
    let mut blend = texture("slicing blend target", format, usage);
    let mut spare = manual.then(|| texture("slicing blend target 2", format, usage));
    let depth = texture(
        "slicing depth",
        DEPTH_FORMAT,
        wgpu::TextureUsages::RENDER_ATTACHMENT,
    );
    let float_target = options.target != BlendTarget::Rgba8Unorm;
    let image8 = float_target.then(|| texture("slicing image", COLOR_FORMAT, usage));
    let depth_view = depth.create_view(&Default::default());
    let image8_view = image8.as_ref().map(|t| t.create_view(&Default::default()));
    let clear = wgpu::Color {
        r: background[0] as f64,
        g: background[1] as f64,
        b: background[2] as f64,
        a: 1.0,
    };
    let mut enc = device.create_command_encoder(&Default::default());

    // PASS 1: opaque geometry into 8-bit colour + depth (the viewer's pipelines), copied
    // into a float blend target.
    let has_geometry = !geometry.is_empty();
    {
        let blend_view = blend.create_view(&Default::default());
        if has_geometry {
            let view = image8_view.as_ref().unwrap_or(&blend_view);
            let mut pass = begin_pass(
                &mut enc,
                "slicing opaque",
                view,
                wgpu::LoadOp::Clear(clear),
                Some((&depth_view, wgpu::LoadOp::Clear(1.0))),
            );
            draw_opaque(ctx, geometry, &cam, &mut pass)?;
        } else {
            begin_pass(
                &mut enc,
                "slicing clear",
                &blend_view,
                wgpu::LoadOp::Clear(clear),
                Some((&depth_view, wgpu::LoadOp::Clear(1.0))),
            );
        }
        if let (true, Some(src)) = (has_geometry, image8_view.as_ref()) {
            blit(ctx, &mut enc, src, &blend_view, format);
        }
    }

    // PASS 2: proxy slices, back to front, depth-tested, composited "over": all in one pass
    // by the blending units, or one pass per slice in the shader.
    if let Some(draw) = &prepared.draw {
        let n = draw.slices();
        let steps: Vec<Range<usize>> = if manual {
            (0..n).map(|i| i..i + 1).collect()
        } else {
            std::iter::once(0..n).collect()
        };
        for slices in steps {
            let target = match &spare {
                Some(dst) => {
                    // The composite so far is read from `blend`; pixels this slice does not
                    // cover keep it through the copy.
                    enc.copy_texture_to_texture(blend.as_image_copy(), dst.as_image_copy(), size);
                    dst
                }
                None => &blend,
            };
            let behind = spare
                .as_ref()
                .map(|_| blend.create_view(&Default::default()));
            let bind = bind_group(ctx, &pipe, &prepared, &lut.view, behind.as_ref());
            let view = target.create_view(&Default::default());
            let mut pass = begin_pass(
                &mut enc,
                "slicing slices",
                &view,
                wgpu::LoadOp::Load,
                Some((&depth_view, wgpu::LoadOp::Load)),
            );
            pass.set_pipeline(&pipe.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            draw.draw(&mut pass, slices);
            drop(pass);
            if let Some(dst) = spare.as_mut() {
                std::mem::swap(&mut blend, dst);
            }
        }
    }

    // PASS 3: the blend target into the 8-bit image, read back.
    match (&image8, &image8_view) {
        (Some(out), Some(out_view)) => {
            let blend_view = blend.create_view(&Default::default());
            blit(ctx, &mut enc, &blend_view, out_view, COLOR_FORMAT);
            read_back(ctx, enc, out, width, height)
        }
        _ => read_back(ctx, enc, &blend, width, height),
    }
}

fn begin_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    color: &wgpu::TextureView,
    load: wgpu::LoadOp<wgpu::Color>,
    depth: Option<(&wgpu::TextureView, wgpu::LoadOp<f32>)>,
) -> wgpu::RenderPass<'e> {
    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: color,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load,
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: depth.map(|(view, load)| {
            wgpu::RenderPassDepthStencilAttachment {
                view,
                depth_ops: Some(wgpu::Operations {
                    load,
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// Copies `src` into `dst` (of `format`) pixel for pixel.
fn blit(
    ctx: &RenderContext,
    enc: &mut wgpu::CommandEncoder,
    src: &wgpu::TextureView,
    dst: &wgpu::TextureView,
    format: wgpu::TextureFormat,
) {
    let pipe = ctx
        .pipelines
        .slicing
        .get(&ctx.device, PipelineKey::Blit(format));
    let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("slicing blit"),
        layout: &pipe.layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::TextureView(src),
        }],
    });
    let mut pass = begin_pass(
        enc,
        "slicing blit",
        dst,
        wgpu::LoadOp::Clear(wgpu::Color::BLACK),
        None,
    );
    pass.set_pipeline(&pipe.pipeline);
    pass.set_bind_group(0, &bind, &[]);
    pass.draw(0..3, 0..1);
}

fn camera_axes(cam: &Camera) -> (DVec3, DVec3, DVec3) {
    let inv = cam.view.inverse();
    let forward = inv.transform_vector3(DVec3::NEG_Z).normalize();
    let right = inv.transform_vector3(DVec3::X).normalize();
    let up = inv.transform_vector3(DVec3::Y).normalize();
    (forward, right, up)
}

fn bind_group(
    ctx: &RenderContext,
    pipe: &Pipeline,
    prepared: &Prepared,
    lut: &wgpu::TextureView,
    behind: Option<&wgpu::TextureView>,
) -> wgpu::BindGroup {
    let mut entries = vec![
        wgpu::BindGroupEntry {
            binding: 0,
            resource: prepared.uniforms.as_entire_binding(),
        },
        wgpu::BindGroupEntry {
            binding: 1,
            resource: wgpu::BindingResource::TextureView(&prepared.data),
        },
        wgpu::BindGroupEntry {
            binding: 2,
            resource: wgpu::BindingResource::TextureView(lut),
        },
    ];
    if let Some(b) = behind {
        entries.push(wgpu::BindGroupEntry {
            binding: 3,
            resource: wgpu::BindingResource::TextureView(b),
        });
    }
    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("slicing"),
        layout: &pipe.layout,
        entries: &entries,
    })
}

fn uniform_buffer(ctx: &RenderContext, bytes: &[u8]) -> wgpu::Buffer {
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("slicing uniforms"),
            contents: bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        })
}

fn prepare_3d(
    ctx: &RenderContext,
    volume: &VolumeRenderable,
    cam: &Camera,
    range: [f32; 4],
    options: &SlicingOptions,
) -> Result<Prepared, String> {
    let field = &volume.field;
    let tex = ctx.volume_texture(field)?;
    let sp = field.spacing();
    let delta = options.step * sp[0].min(sp[1]).min(sp[2]);
    let (forward, right, up) = camera_axes(cam);
    let ProxySlices {
        vertices: verts,
        planes,
    } = view_aligned_slices(&box_corners(field), cam.eye, forward, right, up, delta)?;
    let dims = field.dims();
    let u = Slicing3dUniforms {
        view_proj: mat4_f32(cam.view_proj()),
        origin: v4(DVec3::from(field.origin()), 0.0),
        inv_dir: field.inv_direction().map(|row| v4(DVec3::from(row), 0.0)),
        inv_spacing: v4(DVec3::new(1.0 / sp[0], 1.0 / sp[1], 1.0 / sp[2]), 0.0),
        max_index: v4(DVec3::from(dims.map(|d| (d - 1) as f64)), 0.0),
        range,
        slab: [
            (delta / volume.transfer.unit_length()) as f32,
            0.0,
            0.0,
            0.0,
        ],
    };
    let draw = (!verts.is_empty()).then(|| SliceDraw::Triangles {
        vertices: ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("proxy slices"),
                contents: bytemuck::cast_slice(&verts),
                usage: wgpu::BufferUsages::VERTEX,
            }),
        planes,
    });
    Ok(Prepared {
        uniforms: uniform_buffer(ctx, bytemuck::bytes_of(&u)),
        data: tex.view.clone(),
        voxel_type: tex.voxel_type,
        draw,
    })
}

fn prepare_2d(
    ctx: &RenderContext,
    volume: &VolumeRenderable,
    cam: &Camera,
    range: [f32; 4],
) -> Result<Prepared, String> {
    let field = &volume.field;
    let stacks = ctx.stack_textures(field)?;
    let dims = field.dims();
    let sp = field.spacing();
    let dir = field.direction();
    let inv = field.inv_direction();
    let (forward, _, _) = camera_axes(cam);
    // World gradient of index coordinate a: row a of D⁻¹ over the spacing; its direction is
    // the normal of the slices across a.
    let grad = |a: usize| DVec3::from(inv[a]) / sp[a];
    let a = (0..3)
        .max_by(|&p, &q| {
            let c = |a: usize| grad(a).normalize().dot(forward).abs();
            c(p).total_cmp(&c(q))
        })
        .unwrap_or(2);
    let (s, t) = in_plane_axes(a);
    let axis = |b: usize| DVec3::new(dir[0][b], dir[1][b], dir[2][b]) * sp[b];
    let (es, et) = (index_extent(dims[s]), index_extent(dims[t]));
    let eye_k = field.index_of_world(cam.eye.to_array())[a];
    let order = stack_order(dims[a], eye_k);
    let perspective = cam.projection == Projection::Perspective;
    let u = Slicing2dUniforms {
        view_proj: mat4_f32(cam.view_proj()),
        origin: v4(DVec3::from(field.origin()), 0.0),
        axis_s: v4(axis(s), 0.0),
        axis_t: v4(axis(t), 0.0),
        axis_k: v4(axis(a), 0.0),
        extent: [es.0 as f32, et.0 as f32, es.1 as f32, et.1 as f32],
        max_index: [(dims[s] - 1) as f32, (dims[t] - 1) as f32, 0.0, 0.0],
        grad_k: v4(grad(a), (1.0 / volume.transfer.unit_length()) as f32),
        eye: v4(cam.eye, if perspective { 1.0 } else { 0.0 }),
        view_dir: v4(forward, 0.0),
        range,
    };
    let instances = ctx
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("stack slices"),
            contents: bytemuck::cast_slice(&order),
            usage: wgpu::BufferUsages::VERTEX,
        });
    Ok(Prepared {
        uniforms: uniform_buffer(ctx, bytemuck::bytes_of(&u)),
        data: stacks.views[a].clone(),
        voxel_type: stacks.voxel_type,
        draw: Some(SliceDraw::Quads {
            instances,
            count: order.len() as u32,
        }),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_view_of_a_box_gives_full_slabs() {
        // A 2 × 3 × 4 box seen along +y, Δ = 0.5: 6 planes, each a 2 × 4 rectangle.
        let corners: [DVec3; 8] = std::array::from_fn(|c| {
            DVec3::new(
                if c & 1 != 0 { 2.0 } else { 0.0 },
                if c & 2 != 0 { 3.0 } else { 0.0 },
                if c & 4 != 0 { 4.0 } else { 0.0 },
            )
        });
        let eye = DVec3::new(1.0, -10.0, 2.0);
        let ProxySlices {
            vertices: v,
            planes,
        } = view_aligned_slices(&corners, eye, DVec3::Y, DVec3::X, DVec3::Z, 0.5).unwrap();
        assert_eq!(planes.len(), 6);
        assert_eq!(planes[5], 30..36);
        assert_eq!(v.len(), 6 * 6);
        let area: f64 = v
            .chunks_exact(3)
            .map(|t| {
                let p: [DVec3; 3] = std::array::from_fn(|i| {
                    DVec3::new(t[i][0] as f64, t[i][1] as f64, t[i][2] as f64)
                });
                0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
            })
            .sum();
        assert!((area - 6.0 * 8.0).abs() < 1e-4, "area {area}");
        // Back to front: the first plane is the farthest (y = 2.75).
        assert!((v[0][1] - 2.75).abs() < 1e-6);
    }

    #[test]
    fn stack_order_is_back_to_front_with_half_end_slabs() {
        let o = stack_order(4, -5.0);
        assert_eq!(o, vec![[3.0, 0.5], [2.0, 1.0], [1.0, 1.0], [0.0, 0.5]]);
        assert_eq!(stack_order(1, 3.0), vec![[0.0, 1.0]]);
    }

    #[test]
    fn stack_bytes_transposes() {
        // dims 2 × 3 × 1, values = linear index.
        let bytes: Vec<u8> = (0..6).collect();
        // Across x: layers x, rows z (1), columns y (3).
        assert_eq!(stack_bytes(&bytes, [2, 3, 1], 1, 0), vec![0, 2, 4, 1, 3, 5]);
        // Across y: layers y, rows z, columns x.
        assert_eq!(stack_bytes(&bytes, [2, 3, 1], 1, 1), vec![0, 1, 2, 3, 4, 5]);
    }
}
