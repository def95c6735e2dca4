//! The raycast pass of `render_scene` (`shaders/volume.wgsl`): per volume, the uniforms (with
//! explicit padding), the tables it reads (4096-entry transfer function, pre-integration table
//! per step, classified skip grid) and the bind group over the opaque pass's depth.
//!
//! Algorithms: emission–absorption ray casting with front-to-back compositing and early ray
//! termination (Levoy 1990; Max 1995; thesis eq. 3.7), opacity correction, pre-integrated
//! classification (Engel et al. 2001, [`super::preintegrate`]), empty-space skipping on a
//! classified min–max grid (Krüger & Westermann 2003, [`super::skipping`]).

use bytemuck::{Pod, Zeroable};
use glam::DVec3;
use wgpu::util::DeviceExt;

use super::camera::{mat4_f32, Camera, Projection};
use super::context::RenderContext;
use crate::data::{Classification, Filtering, Sampling, VolumeMode, VolumeRenderable};

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct VolumeUniforms {
    inv_view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    view_dir: [f32; 4],
    origin: [f32; 4],
    w2i: [[f32; 4]; 3],
    g: [[f32; 4]; 3],
    spacing: [f32; 4],
    box_lo: [f32; 4],
    box_hi: [f32; 4],
    max_index: [f32; 4],
    range: [f32; 4],
    steps: [f32; 4],
    mode: [u32; 4],
    blocks: [u32; 4],
    inv_dims: [f32; 4],
    tab: [f32; 4],
}

/// A prepared raycast draw.
pub(crate) struct VolumeDraw {
    pub bind: wgpu::BindGroup,
    pub pipeline: std::sync::Arc<super::pipelines::Pipeline>,
    /// The middle of the box's depth range along the view (volumes are drawn far to near).
    pub distance: f64,
    /// With empty-space skipping: the skip grid's blocks and how many of them are empty.
    pub blocks: Option<(usize, usize)>,
}

/// The middle of the depth range, along the view axis, of the box `lo … hi`: drawn far to
/// near by it, volumes whose depth ranges do not overlap composite exactly, in perspective
/// too (depth grows along every ray from the eye, so a plane of constant depth between two
/// boxes has one before the other on every ray). The eye's distance to each box centre,
/// used before, put a wide slab behind a small box in front of it.
pub(crate) fn view_depth_middle(cam: &Camera, lo: [f64; 3], hi: [f64; 3]) -> f64 {
    let (mut near, mut far) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..8 {
        let c = DVec3::new(
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        );
        // View space looks down −z.
        let d = -cam.view.transform_point3(c).z;
        near = near.min(d);
        far = far.max(d);
    }
    0.5 * (near + far)
}

/// The most samples a ray takes (`MAX_STEPS` in `shaders/volume.wgsl`): `volume.render`
/// refuses a step that would need more along the field's diagonal.
pub const MAX_RAY_SAMPLES: u32 = 1 << 20;

/// The world step of a volume: `step` voxels of the finest spacing.
pub fn world_step(v: &VolumeRenderable) -> f64 {
    let sp = v.field.spacing();
    v.style.step * sp[0].min(sp[1]).min(sp[2])
}

/// Index-space box of a field: `[0, d − 1]` per axis, `[−½, ½]` for an axis of one voxel.
pub fn index_box(dims: [usize; 3]) -> ([f64; 3], [f64; 3]) {
    let lo = dims.map(|d| if d == 1 { -0.5 } else { 0.0 });
    let hi = dims.map(|d| if d == 1 { 0.5 } else { (d - 1) as f64 });
    (lo, hi)
}

pub(crate) fn prepare_volume(
    ctx: &RenderContext,
    v: &VolumeRenderable,
    cam: &Camera,
    size: (u32, u32),
    depth: &wgpu::TextureView,
    counting: bool,
) -> Result<VolumeDraw, String> {
    let st = &v.style;
    st.validate()
        .map_err(|(f, m)| format!("volume `{f}`: {m}"))?;
    let f = &v.field;
    // Hardware filtering where the device filters f32 textures and every voxel is finite
    // (else the shader's trilinear, the same reconstruction, with its NaN/Inf rules).
    let hw = st.filtering == Filtering::Hardware && ctx.filters_f32() && f.stats().non_finite == 0;
    let vol = if hw {
        ctx.volume_texture_f32(f)?
    } else {
        ctx.volume_texture(f)?
    };
    let h = world_step(v);
    // Fixed-step post-classified emission–absorption reads its opacities already corrected
    // for the step (the shader's CORRECTED variant); everything else the plain table.
    let corrected = st.mode == VolumeMode::Emission
        && st.classification == Classification::Post
        && st.sampling == Sampling::Fixed;
    let tf_tex = if corrected {
        ctx.corrected_tf_texture(&v.transfer, h)?
    } else {
        ctx.volume_tf_texture(&v.transfer)?
    };
    let dummies = ctx.dummy_tables();
    let preint = if st.mode == VolumeMode::Emission
        && st.classification == Classification::PreIntegrated
        && st.sampling == Sampling::Fixed
    {
        Some(ctx.preint_texture(&v.transfer, h)?)
    } else {
        None
    };
    let skipping = st.skipping && st.mode == VolumeMode::Emission && st.sampling == Sampling::Fixed;
    let skip = if skipping {
        Some(ctx.skip_texture(f, &v.transfer)?)
    } else {
        None
    };
    let grid = if skipping {
        ctx.min_max_grid(f)?.blocks
    } else {
        [1, 1, 1]
    };

    let sp = f.spacing();
    let dims = f.dims();
    let inv = f.inv_direction();
    let (lo, hi) = index_box(dims);
    let (tlo, thi) = v.transfer.range();
    let inv_span = if thi > tlo { 1.0 / (thi - tlo) } else { 0.0 };
    let view_dir = cam
        .view
        .inverse()
        .transform_vector3(DVec3::NEG_Z)
        .normalize();
    let min_sp = sp[0].min(sp[1]).min(sp[2]);
    let mode = match st.mode {
        VolumeMode::Emission => 0,
        VolumeMode::Mip => 1,
        VolumeMode::MinIp => 2,
        VolumeMode::Average => 3,
        VolumeMode::Isosurface => 4,
    };
    let classification = match st.classification {
        Classification::Post => 0,
        Classification::Pre => 1,
        Classification::PreIntegrated => 2,
    };
    let (adaptive, tolerance) = match st.sampling {
        Sampling::Fixed => (false, 0.0),
        Sampling::Adaptive { tolerance } => (true, tolerance),
    };
    let flags = u32::from(st.shading)
        | (u32::from(st.jitter) << 1)
        | (u32::from(skipping) << 2)
        | (u32::from(adaptive && st.mode == VolumeMode::Emission) << 3);
    let et = if st.early_termination >= 1.0 {
        2.0
    } else {
        st.early_termination as f32
    };
    let v4 = |a: [f64; 3], w: f32| [a[0] as f32, a[1] as f32, a[2] as f32, w];
    // The shader works in a frame with its origin at the field's (f64 → f32 after the shift):
    // in absolute world coordinates a field at 10⁶ mm left f32 a 0.06 mm grain and scrambled
    // the image's edges (144/255); shading and the opaque depth are the same in both frames.
    let origin = DVec3::from(f.origin());
    let local = glam::DMat4::from_translation(-origin);
    let u = VolumeUniforms {
        inv_view_proj: mat4_f32(local * cam.view_proj().inverse()),
        eye: v4(
            (cam.eye - origin).to_array(),
            if cam.projection == Projection::Perspective {
                1.0
            } else {
                0.0
            },
        ),
        view_dir: v4(view_dir.to_array(), 0.0),
        origin: v4([0.0; 3], min_sp as f32),
        w2i: [0, 1, 2].map(|a| v4(inv[a].map(|x| x / sp[a]), 0.0)),
        g: [0, 1, 2].map(|i| v4([inv[0][i], inv[1][i], inv[2][i]], 0.0)),
        spacing: v4(sp, (1.0 / v.transfer.unit_length()) as f32),
        box_lo: v4(lo, super::skipping::BLOCK as f32),
        box_hi: v4(hi, et),
        max_index: v4(dims.map(|d| (d - 1) as f64), st.isovalue as f32),
        // w: the gradient-vanishing rule's scale (1 for a degenerate range, as the reference).
        range: [
            tlo as f32,
            inv_span as f32,
            thi as f32,
            if thi > tlo { (thi - tlo) as f32 } else { 1.0 },
        ],
        steps: [h as f32, tolerance as f32, size.0 as f32, size.1 as f32],
        mode: [mode, classification, flags, st.blend_bits],
        blocks: [grid[0] as u32, grid[1] as u32, grid[2] as u32, 0],
        inv_dims: v4(dims.map(|d| 1.0 / d as f64), 0.0),
        tab: {
            let n = tf_tex.texture.width() as f64;
            let m = preint.as_ref().map_or(2, |t| t.texture.width()) as f64;
            [
                ((n - 1.0) / n) as f32,
                (0.5 / n) as f32,
                ((m - 1.0) / m) as f32,
                (0.5 / m) as f32,
            ]
        },
    };
    let variant = super::pipelines::VolumeVariant {
        voxel_type: vol.voxel_type,
        counting,
        mode,
        classification: if st.mode == VolumeMode::Emission && !adaptive {
            classification
        } else {
            0
        },
        shading: st.shading && matches!(st.mode, VolumeMode::Emission | VolumeMode::Isosurface),
        jitter: st.jitter && st.mode != VolumeMode::Isosurface && !adaptive,
        skipping,
        adaptive: adaptive && st.mode == VolumeMode::Emission,
        blend_bits: st.blend_bits,
        hardware_filter: hw,
    };
    let pipe = ctx.pipelines.volume(&ctx.device, variant);
    let buf = ctx
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("volume uniforms"),
            contents: bytemuck::bytes_of(&u),
            usage: wgpu::BufferUsages::UNIFORM,
        });
    fn view(b: u32, v: &wgpu::TextureView) -> wgpu::BindGroupEntry<'_> {
        wgpu::BindGroupEntry {
            binding: b,
            resource: wgpu::BindingResource::TextureView(v),
        }
    }
    let preint_view = preint.as_ref().map_or(&dummies.0.view, |t| &t.view);
    let skip_view = skip.as_ref().map_or(&dummies.1.view, |t| &t.table.view);
    let mut entries = vec![
        wgpu::BindGroupEntry {
            binding: 0,
            resource: buf.as_entire_binding(),
        },
        view(1, &vol.view),
        view(2, &tf_tex.view),
        view(3, depth),
        view(4, preint_view),
        view(5, skip_view),
    ];
    if hw {
        entries.push(wgpu::BindGroupEntry {
            binding: 6,
            resource: wgpu::BindingResource::Sampler(ctx.linear_sampler()),
        });
    }
    let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("volume"),
        layout: &pipe.layout,
        entries: &entries,
    });
    let (wlo, whi) = f.bounds();
    Ok(VolumeDraw {
        bind,
        pipeline: pipe.clone(),
        distance: view_depth_middle(cam, wlo, whi),
        blocks: skip.as_ref().map(|g| (g.blocks, g.empty)),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_shader_takes_as_many_samples_as_the_node_allows() {
        let src = include_str!("../../shaders/volume.wgsl");
        let line = format!("const MAX_STEPS: u32 = {}u;", super::MAX_RAY_SAMPLES);
        assert!(src.contains(&line), "shaders/volume.wgsl lacks `{line}`");
    }
}
