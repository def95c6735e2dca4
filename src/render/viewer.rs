//! Composes a scene offscreen and reads it back: opaque pass (slices, surfaces) into colour +
//! depth, then one raycast pass per volume (far to near) that reads that depth as a texture
//! and blends front to back over the colour (see `volume.rs`). The same code serves the GUI
//! and headless runs.

use std::sync::atomic::Ordering;
use std::sync::{Arc, OnceLock};

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::camera::{mat4_f32, Camera, CameraParams, Projection};
use super::context::RenderContext;
use super::pipelines::{COLOR_FORMAT, COUNT_FORMAT, DEPTH_FORMAT};
use crate::data::{
    ControlPoint, Image, Interpolation, Renderable, SliceRenderable, SurfaceColoring,
    SurfaceRenderable, TransferFunction,
};

/// World bounds a scene's camera frames ([`Renderable::frame_bounds`]; a box of ±1 around the
/// origin for an empty scene).
pub fn scene_bounds(items: &[Arc<Renderable>]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    // An item with non-finite bounds (a mesh with an Inf position) is left out of the
    // framing, so the rest of the scene stays in view; nothing finite at all frames [-1, 1]³.
    let finite = |b: &([f64; 3], [f64; 3])| b.0.iter().chain(b.1.iter()).all(|v| v.is_finite());
    for b in items.iter().filter_map(|r| r.frame_bounds()).filter(finite) {
        for c in 0..3 {
            lo[c] = lo[c].min(b.0[c]);
            hi[c] = hi[c].max(b.1[c]);
        }
    }
    if lo.iter().chain(hi.iter()).any(|v| !v.is_finite()) {
        return ([-1.0; 3], [1.0; 3]);
    }
    (lo, hi)
}

/// `(min, 1/(max − min) or 0, max)` as the shaders expect.
pub(crate) fn range_uniform(tf: &TransferFunction) -> [f32; 3] {
    let (lo, hi) = tf.range();
    let inv = if hi > lo { 1.0 / (hi - lo) } else { 0.0 };
    [lo as f32, inv as f32, hi as f32]
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SliceUniforms {
    view_proj: [[f32; 4]; 4],
    a: [f32; 4],
    v1: [f32; 4],
    v2: [f32; 4],
    origin: [f32; 4],
    inv_dir: [[f32; 4]; 3],
    inv_spacing: [f32; 4],
    max_index: [f32; 4],
    range: [f32; 4],
    clip: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct MeshUniforms {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    view_dir: [f32; 4],
    color: [f32; 4],
    range: [f32; 4],
}

fn v4(v: [f64; 3], w: f32) -> [f32; 4] {
    [v[0] as f32, v[1] as f32, v[2] as f32, w]
}

/// The LUT bound for solid-coloured surfaces (never read by the shader then).
fn dummy_tf() -> &'static Arc<TransferFunction> {
    static TF: OnceLock<Arc<TransferFunction>> = OnceLock::new();
    TF.get_or_init(|| {
        let p = ControlPoint {
            x: 0.0,
            rgb: [1.0; 3],
            opacity: 1.0,
        };
        // A single finite point with a valid range cannot fail.
        Arc::new(TransferFunction::new((0.0, 1.0), vec![p], 1.0).unwrap_or_else(|e| panic!("{e}")))
    })
}

/// A recorded scene: encoder, colour target, sample-count targets, skip-grid blocks.
type Encoded = (
    wgpu::CommandEncoder,
    wgpu::Texture,
    Vec<wgpu::Texture>,
    Vec<Option<(usize, usize)>>,
);

enum Draw {
    Slice {
        bind: wgpu::BindGroup,
        vt: crate::data::VoxelType,
    },
    Mesh {
        bind: wgpu::BindGroup,
        buffers: Arc<super::context::MeshBuffers>,
    },
}

/// Renders `items` with the camera into a `width × height` RGBA8 image; GPU errors
/// (out of memory, validation) come back as `Err`.
pub fn render_scene(
    ctx: &RenderContext,
    items: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
) -> Result<Image, String> {
    ctx.guarded("rendering", || {
        render_scene_unguarded(ctx, items, camera, width, height, background)
    })
}

/// Renders `items` into a new `width × height` [`COLOR_FORMAT`] texture that stays on the GPU
/// (usable as `TEXTURE_BINDING` and `COPY_SRC`): the GUI shows it directly, headless runs read
/// it back with [`render_scene`]. GPU errors come back as `Err`.
pub fn render_scene_texture(
    ctx: &RenderContext,
    items: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
) -> Result<wgpu::Texture, String> {
    ctx.guarded("rendering", || {
        let (enc, color, ..) = encode_scene(ctx, items, camera, width, height, background, false)?;
        ctx.queue.submit([enc.finish()]);
        ctx.stats.frames.fetch_add(1, Ordering::Relaxed);
        Ok(color)
    })
}

fn render_scene_unguarded(
    ctx: &RenderContext,
    items: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
) -> Result<Image, String> {
    let (enc, color, ..) = encode_scene(ctx, items, camera, width, height, background, false)?;
    let image = read_back(ctx, enc, &color, width, height)?;
    ctx.stats.frames.fetch_add(1, Ordering::Relaxed);
    Ok(image)
}

/// What the raycaster did in one frame ([`render_scene_counted`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameCounts {
    /// Volumes drawn.
    pub volumes: usize,
    /// Field samples (trilinear reconstructions or classified voxel stencils) over all rays.
    pub samples: u64,
    /// Rays that took at least one sample (a pixel counts once per volume; a ray that crosses
    /// only skipped blocks takes none).
    pub rays: u64,
    /// Skip-grid blocks of the volumes drawn with empty-space skipping, and how many of them
    /// every ray skips (fully transparent under the transfer function).
    pub blocks: u64,
    pub blocks_empty: u64,
}

/// As [`render_scene`], and also what the raycaster did ([`FrameCounts`]): the samples are
/// read from a second render target each ray writes its count into (no atomics, works on
/// every backend).
pub fn render_scene_counted(
    ctx: &RenderContext,
    items: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
) -> Result<(Image, FrameCounts), String> {
    ctx.guarded("rendering", || {
        let (enc, color, counts, blocks) =
            encode_scene(ctx, items, camera, width, height, background, true)?;
        let image = read_back(ctx, enc, &color, width, height)?;
        let mut fc = FrameCounts {
            volumes: blocks.len(),
            ..FrameCounts::default()
        };
        for c in &counts {
            let enc = ctx.device.create_command_encoder(&Default::default());
            let img = read_back(ctx, enc, c, width, height)?;
            for p in &img.pixels {
                let n = u64::from(u32::from_le_bytes(*p));
                fc.samples += n;
                fc.rays += u64::from(n > 0);
            }
        }
        for (b, e) in blocks.into_iter().flatten() {
            fc.blocks += b as u64;
            fc.blocks_empty += e as u64;
        }
        ctx.stats.frames.fetch_add(1, Ordering::Relaxed);
        Ok((image, fc))
    })
}

/// Records the scene's passes into a new colour target; the caller submits. With `counting`,
/// each raycast pass also writes its per-pixel sample counts into a texture of its own. Also
/// gives each volume's skip-grid blocks and empty blocks (`None` without skipping).
fn encode_scene(
    ctx: &RenderContext,
    items: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
    counting: bool,
) -> Result<Encoded, String> {
    let max = ctx.limits.max_texture_dimension_2d;
    if width == 0 || height == 0 || width > max || height > max {
        return Err(format!(
            "image size {width}×{height} is outside 1 – {max} (this GPU's 2D-texture limit)"
        ));
    }
    let cam = camera.resolve(scene_bounds(items), width as f64 / height as f64);
    let device = &ctx.device;
    let size = wgpu::Extent3d {
        width,
        height,
        depth_or_array_layers: 1,
    };
    let target = |format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some("viewer target"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let color = target(
        COLOR_FORMAT,
        wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::COPY_SRC
            | wgpu::TextureUsages::TEXTURE_BINDING,
    );
    let depth = target(
        DEPTH_FORMAT,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
    );
    let color_view = color.create_view(&Default::default());
    let depth_view = depth.create_view(&Default::default());
    let mut draws = Vec::with_capacity(items.len());
    let mut volumes = Vec::new();
    let layers = coplanar_layers(items);
    for (item, &layer) in items.iter().zip(&layers) {
        match item.as_ref() {
            Renderable::Slice(s) => draws.push(prepare_slice(ctx, s, &cam, layer)?),
            Renderable::Surface(s) => draws.push(prepare_surface(ctx, s, &cam)?),
            Renderable::Volume(v) => volumes.push(super::volume::prepare_volume(
                ctx,
                v,
                &cam,
                (width, height),
                &depth_view,
                counting,
            )?),
        }
    }
    // Non-overlapping volumes composite correctly far to near; overlapping ones are drawn in
    // the same order, one pass each (an approximation: see `Renderable::Volume`).
    volumes.sort_by(|a, b| b.distance.total_cmp(&a.distance));
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("opaque"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: background[0] as f64,
                        g: background[1] as f64,
                        b: background[2] as f64,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth_view,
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
        for d in &draws {
            match d {
                Draw::Slice { bind, vt } => {
                    pass.set_pipeline(&ctx.pipelines.slice(device, *vt).pipeline);
                    pass.set_bind_group(0, bind, &[]);
                    pass.draw(0..4, 0..1);
                }
                Draw::Mesh { bind, buffers } => {
                    if buffers.index_count == 0 {
                        continue;
                    }
                    pass.set_pipeline(&ctx.pipelines.mesh(device).pipeline);
                    pass.set_bind_group(0, bind, &[]);
                    pass.set_vertex_buffer(0, buffers.vertices.slice(..));
                    pass.set_index_buffer(buffers.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..buffers.index_count, 0, 0..1);
                }
            }
        }
    }
    let mut counts = Vec::new();
    for v in &volumes {
        let count = counting.then(|| {
            target(
                COUNT_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            )
        });
        let count_view = count.as_ref().map(|c| c.create_view(&Default::default()));
        let mut attachments = vec![Some(wgpu::RenderPassColorAttachment {
            view: &color_view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Load,
                store: wgpu::StoreOp::Store,
            },
        })];
        if let Some(cv) = &count_view {
            attachments.push(Some(wgpu::RenderPassColorAttachment {
                view: cv,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            }));
        }
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("raycast"),
            color_attachments: &attachments,
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&v.pipeline.pipeline);
        pass.set_bind_group(0, &v.bind, &[]);
        pass.draw(0..3, 0..1);
        drop(pass);
        counts.extend(count);
    }
    let blocks = volumes.iter().map(|v| v.blocks).collect();
    Ok((enc, color, counts, blocks))
}

/// Depth offset (NDC, toward the eye) per slice before it in the scene *in its plane*: of
/// coplanar slices the later one is drawn, as an overlay over its anatomy (review 33: the one
/// drawn first had hidden it, whichever the order). About 16 ulps of the depth buffer near the
/// far plane, above the rounding of two quads' interpolated depths; at the default camera
/// about 2·10⁻⁶ of the scene's radius per layer. Slices in no other slice's plane (three
/// orthogonal ones) get none (review 35: counting every earlier slice had moved the tenth
/// enough to hide a surface 0.1 voxel in front of it when zoomed in). The CPU reference
/// ([`super::reference`]) applies the same.
pub(crate) const SLICE_LAYER_DEPTH: f32 = 1e-6;

/// Per item of a scene, the number of slices before it that lie in its plane (0 for other
/// items and for a slice alone in its plane): its [`SLICE_LAYER_DEPTH`] multiple.
pub(crate) fn coplanar_layers(items: &[Arc<Renderable>]) -> Vec<u32> {
    let planes: Vec<Option<(glam::DVec3, glam::DVec3, f64)>> = items
        .iter()
        .map(|it| match it.as_ref() {
            Renderable::Slice(s) => {
                let (v1, v2) = (glam::DVec3::from(s.v1), glam::DVec3::from(s.v2));
                let n = v1.cross(v2).normalize_or_zero();
                Some((n, glam::DVec3::from(s.a), v1.length().max(v2.length())))
            }
            _ => None,
        })
        .collect();
    (0..items.len())
        .map(|i| {
            let Some((n, a, size)) = planes[i] else {
                return 0;
            };
            planes[..i]
                .iter()
                .flatten()
                .filter(|(m, b, _)| {
                    n.cross(*m).length() < 1e-6 && n.dot(*b - a).abs() <= 1e-6 * size
                })
                .count() as u32
        })
        .collect()
}

fn prepare_slice(
    ctx: &RenderContext,
    s: &SliceRenderable,
    cam: &Camera,
    layer: u32,
) -> Result<Draw, String> {
    let vol = ctx.volume_texture(&s.field)?;
    let lut = ctx.lut_texture(&s.colormap)?;
    let f = &s.field;
    let sp = f.spacing();
    let dims = f.dims();
    let r = range_uniform(&s.colormap);
    // The shader works in a frame with its origin at the field's, as the raycaster does
    // (`prepare_volume`): the plane's corner and the view-projection are shifted in f64
    // before they become f32. In absolute world coordinates a field at 10⁶ left f32 a 0.06
    // grain: ragged slice edges and a quad off by up to ¾ voxel (spacing 0.1).
    let origin = f.origin();
    let shift = glam::DMat4::from_translation(glam::DVec3::from(origin));
    let a_local = [0, 1, 2].map(|c| s.a[c] - origin[c]);
    let u = SliceUniforms {
        view_proj: mat4_f32(cam.view_proj() * shift),
        a: v4(a_local, 1.0),
        v1: v4(s.v1, 0.0),
        v2: v4(s.v2, 0.0),
        origin: v4([0.0; 3], 0.0),
        inv_dir: f.inv_direction().map(|row| v4(row, 0.0)),
        inv_spacing: v4([1.0 / sp[0], 1.0 / sp[1], 1.0 / sp[2]], 0.0),
        max_index: v4(dims.map(|d| (d - 1) as f64), 0.0),
        range: [r[0], r[1], r[2], 0.0],
        clip: [
            s.transparent_below.unwrap_or(0.0) as f32,
            s.transparent_below.map_or(0.0, |_| 1.0),
            layer as f32 * SLICE_LAYER_DEPTH,
            (s.interpolation == Interpolation::Nearest) as u32 as f32,
        ],
    };
    let pipe = ctx.pipelines.slice(&ctx.device, vol.voxel_type);
    let buf = ctx
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("slice uniforms"),
            contents: bytemuck::bytes_of(&u),
            usage: wgpu::BufferUsages::UNIFORM,
        });
    let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("slice"),
        layout: &pipe.layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&vol.view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::TextureView(&lut.view),
            },
        ],
    });
    Ok(Draw::Slice {
        bind,
        vt: vol.voxel_type,
    })
}

fn prepare_surface(
    ctx: &RenderContext,
    s: &SurfaceRenderable,
    cam: &Camera,
) -> Result<Draw, String> {
    let buffers = ctx.mesh_buffers(&s.mesh)?;
    let (tf, color, mapped) = match &s.coloring {
        SurfaceColoring::Solid(c) => (dummy_tf(), *c, 0.0),
        SurfaceColoring::Mapped(tf) => (tf, [1.0; 3], 1.0),
    };
    let lut = ctx.lut_texture(tf)?;
    let r = range_uniform(tf);
    let view_dir = (cam.view.inverse().transform_vector3(glam::DVec3::NEG_Z)).normalize();
    let u = MeshUniforms {
        view_proj: mat4_f32(cam.view_proj()),
        eye: v4(
            cam.eye.to_array(),
            if cam.projection == Projection::Perspective {
                1.0
            } else {
                0.0
            },
        ),
        view_dir: v4(view_dir.to_array(), 0.0),
        color: [color[0], color[1], color[2], mapped],
        range: [r[0], r[1], r[2], if s.two_sided { 1.0 } else { 0.0 }],
    };
    let pipe = ctx.pipelines.mesh(&ctx.device);
    let buf = ctx
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mesh uniforms"),
            contents: bytemuck::bytes_of(&u),
            usage: wgpu::BufferUsages::UNIFORM,
        });
    let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("mesh"),
        layout: &pipe.layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&lut.view),
            },
        ],
    });
    Ok(Draw::Mesh { bind, buffers })
}

/// Copies the colour target into an `Image` (rows padded to 256 bytes on the GPU side).
pub(crate) fn read_back(
    ctx: &RenderContext,
    mut enc: wgpu::CommandEncoder,
    color: &wgpu::Texture,
    width: u32,
    height: u32,
) -> Result<Image, String> {
    let row = width * 4;
    let padded = row.div_ceil(256) * 256;
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: padded as u64 * height as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    enc.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: color,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
    ctx.queue.submit([enc.finish()]);
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| format!("GPU wait failed: {e}"))?;
    rx.recv()
        .map_err(|_| "GPU readback was dropped".to_string())?
        .map_err(|e| format!("GPU readback failed: {e}"))?;
    let data = slice
        .get_mapped_range()
        .map_err(|e| format!("GPU readback failed: {e}"))?;
    let mut pixels = Vec::with_capacity((width * height) as usize);
    for y in 0..height as usize {
        let start = y * padded as usize;
        for px in data[start..start + row as usize].chunks_exact(4) {
            pixels.push([px[0], px[1], px[2], px[3]]);
        }
    }
    drop(data);
    buffer.unmap();
    Ok(Image {
        width,
        height,
        pixels,
    })
}

/// Records the opaque draws of `items` (slices and surfaces; volumes are left to the caller)
/// into `pass`, whose targets are a [`COLOR_FORMAT`] colour and a [`DEPTH_FORMAT`] depth, for
/// renderers that compose their own passes around the opaque one (texture slicing).
pub(crate) fn draw_opaque(
    ctx: &RenderContext,
    items: &[Arc<Renderable>],
    cam: &Camera,
    pass: &mut wgpu::RenderPass<'_>,
) -> Result<(), String> {
    let layers = coplanar_layers(items);
    for (item, &layer) in items.iter().zip(&layers) {
        match prepare_opaque(ctx, item, cam, layer)? {
            Some(Draw::Slice { bind, vt }) => {
                pass.set_pipeline(&ctx.pipelines.slice(&ctx.device, vt).pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.draw(0..4, 0..1);
            }
            Some(Draw::Mesh { bind, buffers }) if buffers.index_count > 0 => {
                pass.set_pipeline(&ctx.pipelines.mesh(&ctx.device).pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.set_vertex_buffer(0, buffers.vertices.slice(..));
                pass.set_index_buffer(buffers.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..buffers.index_count, 0, 0..1);
            }
            _ => {}
        }
    }
    Ok(())
}

fn prepare_opaque(
    ctx: &RenderContext,
    item: &Renderable,
    cam: &Camera,
    layer: u32,
) -> Result<Option<Draw>, String> {
    Ok(match item {
        Renderable::Slice(s) => Some(prepare_slice(ctx, s, cam, layer)?),
        Renderable::Surface(s) => Some(prepare_surface(ctx, s, cam)?),
        Renderable::Volume(_) => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Mesh, ScalarField, Voxels};

    /// Only a slice in an earlier slice's plane is moved toward the eye, by one layer per such
    /// slice; orthogonal slices, parallel ones elsewhere and other items are not.
    #[test]
    fn only_coplanar_slices_are_layered() {
        let field = Arc::new(
            ScalarField::new([3, 3, 3], [1.0; 3], [0.0; 3], Voxels::U8(vec![0; 27])).unwrap(),
        );
        let slice = |a: [f64; 3], v1: [f64; 3], v2: [f64; 3]| {
            Arc::new(Renderable::Slice(SliceRenderable {
                field: field.clone(),
                colormap: dummy_tf().clone(),
                a,
                v1,
                v2,
                transparent_below: None,
                interpolation: Interpolation::Linear,
            }))
        };
        let z1 = slice([0.0, 0.0, 1.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]);
        let x1 = slice([1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]);
        let z2 = slice([0.0, 0.0, 2.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]);
        // In z1's plane, smaller and turned (v1, v2 swapped: the normal flips).
        let z1b = slice([0.5, 0.5, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]);
        let z1c = slice([0.2, 0.1, 1.0], [1.5, 0.0, 0.0], [0.0, 1.5, 0.0]);
        assert_eq!(
            coplanar_layers(&[z1.clone(), x1.clone(), z2.clone()]),
            vec![0, 0, 0]
        );
        assert_eq!(
            coplanar_layers(&[z1, x1, z1b, z2, z1c]),
            vec![0, 0, 1, 0, 2]
        );
    }

    /// A mesh with an infinite vertex is left out of the framing; the rest of the scene keeps
    /// its bounds (the whole scene had been framed as [-1, 1]³).
    #[test]
    fn scene_bounds_skip_an_item_with_non_finite_bounds() {
        let field =
            ScalarField::new([3, 3, 3], [1.0; 3], [10.0; 3], Voxels::U8(vec![0; 27])).unwrap();
        let tf = dummy_tf().clone();
        let slice = Arc::new(Renderable::Slice(SliceRenderable {
            field: Arc::new(field),
            colormap: tf,
            a: [10.0, 10.0, 11.0],
            v1: [2.0, 0.0, 0.0],
            v2: [0.0, 2.0, 0.0],
            transparent_below: None,
            interpolation: Interpolation::Linear,
        }));
        let mesh = Mesh {
            positions: vec![[0.0; 3], [f32::INFINITY, 0.0, 0.0], [0.0, 1.0, f32::NAN]],
            normals: vec![[0.0, 0.0, 1.0]; 3],
            indices: vec![0, 1, 2],
            scalars: None,
        };
        let bad = Arc::new(Renderable::Surface(SurfaceRenderable {
            mesh: Arc::new(mesh),
            coloring: SurfaceColoring::Solid([1.0; 3]),
            two_sided: true,
        }));
        // A slice frames its whole field.
        let want = ([10.0; 3], [12.0; 3]);
        assert_eq!(scene_bounds(std::slice::from_ref(&slice)), want);
        assert_eq!(scene_bounds(&[slice.clone(), bad.clone()]), want);
        assert_eq!(scene_bounds(&[bad]), ([-1.0; 3], [1.0; 3]));
        // Moved through its field, it frames the same: the view stays, the slice moves.
        let Renderable::Slice(s) = slice.as_ref() else {
            unreachable!()
        };
        let moved = Arc::new(Renderable::Slice(SliceRenderable {
            a: [10.0, 10.0, 10.5],
            ..s.clone()
        }));
        assert_eq!(moved.bounds().map(|b| b.0[2]), Some(10.5));
        assert_eq!(scene_bounds(&[moved]), want);
    }
}
