// 3D-texture slicing (thesis §3.5.2; Engel et al., Real-Time Volume Graphics, ch. 3.5):
// view-aligned proxy polygons (planes ⟂ the view direction ∩ the volume's box, computed on
// the CPU per frame, src/render/slicing.rs) are drawn back to front; each fragment
// reconstructs the value trilinearly (trilinear.wgsl), classifies it afterwards through the
// transfer function (post-classification), corrects the opacity for the plane distance Δ
// and returns premultiplied colour, which the blending units composite "over" what is
// behind: dst = src + (1 − src.a)·dst.
//
// Known error kept on purpose: the exponent is Δ / unit_length for every fragment, while an
// off-axis perspective ray crosses the planes Δ / cos θ apart (θ = angle to the view axis).
//
// VOXEL_TEXTURE is replaced by texture_3d<f32>, texture_3d<u32> or texture_3d<i32> to match
// the field's stored type; common.wgsl and trilinear.wgsl are joined to this source.

struct Uniforms {
    view_proj: mat4x4<f32>,
    // World → continuous voxel index: u = D⁻¹·(p − origin) · inv_spacing, D⁻¹ given by rows.
    origin: vec4<f32>,
    inv_dir0: vec4<f32>,
    inv_dir1: vec4<f32>,
    inv_dir2: vec4<f32>,
    inv_spacing: vec4<f32>,
    // xyz: dims − 1; w: unused.
    max_index: vec4<f32>,
    // x: range min, y: 1 / (max − min) (0 for a degenerate range), z: range max.
    range: vec4<f32>,
    // x: Δ / unit_length, the opacity-correction exponent of one slab; yzw: unused.
    slab: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var volume: VOXEL_TEXTURE;
@group(0) @binding(2) var lut: texture_2d<f32>;
// The composite behind this slice (fs_manual only).
@group(0) @binding(3) var behind: texture_2d<f32>;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_main(@location(0) pos: vec3<f32>) -> VsOut {
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(pos, 1.0);
    out.world = pos;
    return out;
}

// The premultiplied colour and opacity of this fragment's slab.
fn slab(in: VsOut) -> vec4<f32> {
    let d = in.world - u.origin.xyz;
    let local = vec3<f32>(dot(u.inv_dir0.xyz, d), dot(u.inv_dir1.xyz, d), dot(u.inv_dir2.xyz, d));
    let v = trilinear(local * u.inv_spacing.xyz, u.max_index.xyz);
    let c = lut_lookup(lut, normalize_value(v, u.range));
    let a = corrected_opacity(c.a, u.slab.x);
    return vec4<f32>(clamp(c.rgb, vec3<f32>(0.0), vec3<f32>(1.0)) * a, a);
}

// With fixed-function blending ("over" in the blend state).
@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return slab(in);
}

// Without it (an Rgba32Float target on a device lacking FLOAT32_BLENDABLE): one pass per
// slice reads the composite so far from `behind` and writes `over` into the other target.
@fragment
fn fs_manual(in: VsOut) -> @location(0) vec4<f32> {
    let src = slab(in);
    let dst = textureLoad(behind, vec2<i32>(floor(in.clip.xy)), 0);
    return src + (1.0 - src.a) * dst;
}
