// 2D-texture slicing (thesis §3.5.1; Engel et al., Real-Time Volume Graphics, ch. 3.4): the
// field is kept as three object-aligned stacks of 2D slices (one 2D-array texture per grid
// axis); the stack whose axis is most parallel to the view direction is drawn, one quad per
// grid slice k (instanced, back to front), with bilinear interpolation inside the slice and
// none between slices. Post-classification through the transfer function, premultiplied
// output, "over" blending by the blending units.
//
// Opacity is corrected for the actual distance between neighbouring slices along this
// fragment's ray: slices are the planes of constant index k, so along the unit ray r they lie
// 1 / |∇k · r| apart (∇k: world gradient of the index coordinate). Each slice stands for the
// slab [k − ½, k + ½] ∩ the box (weight ½ for the first and last slice), so a ray from the
// first to the last slice integrates exactly the box's length along the stack axis.
// Expected artefacts: the image jumps where the chosen stack switches, and the slice
// structure shows at grazing angles (no interpolation between slices).
//
// VOXEL_TEXTURE is replaced by texture_2d_array<f32 | u32 | i32>; common.wgsl is joined.

struct Uniforms {
    view_proj: mat4x4<f32>,
    // World position of index (0, 0, 0) of the field.
    origin: vec4<f32>,
    // World vectors of one voxel step along the slice's in-plane axes s, t and the stack
    // axis k (direction · spacing).
    axis_s: vec4<f32>,
    axis_t: vec4<f32>,
    axis_k: vec4<f32>,
    // Index-space extent of the quad: x, y = lowest (s, t); z, w = highest (s, t).
    extent: vec4<f32>,
    // x, y: highest texel index along s and t (dims − 1); z, w: unused.
    max_index: vec4<f32>,
    // xyz: world gradient of the index coordinate k; w: 1 / unit_length.
    grad_k: vec4<f32>,
    // xyz: eye position; w: 1 for perspective, 0 for orthographic.
    eye: vec4<f32>,
    // xyz: unit view direction (the ray direction of an orthographic camera); w: unused.
    view_dir: vec4<f32>,
    // x: range min, y: 1 / (max − min) (0 for a degenerate range), z: range max.
    range: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var stack: VOXEL_TEXTURE;
@group(0) @binding(2) var lut: texture_2d<f32>;
// The composite behind this slice (fs_manual only).
@group(0) @binding(3) var behind: texture_2d<f32>;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) st: vec2<f32>,
    @location(2) @interpolate(flat) layer: i32,
    @location(3) @interpolate(flat) weight: f32,
};

@vertex
fn vs_main(
    @builtin(vertex_index) vi: u32,
    @location(0) slice: vec2<f32>,
) -> VsOut {
    // Triangle strip over the slice's quad; slice.x = k, slice.y = slab weight in voxels.
    let lm = vec2<f32>(f32(vi & 1u), f32((vi >> 1u) & 1u));
    let st = mix(u.extent.xy, u.extent.zw, lm);
    let p = u.origin.xyz + st.x * u.axis_s.xyz + st.y * u.axis_t.xyz + slice.x * u.axis_k.xyz;
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(p, 1.0);
    out.world = p;
    out.st = st;
    out.layer = i32(round(slice.x));
    out.weight = slice.y;
    return out;
}

fn texel(i: vec2<i32>, layer: i32) -> f32 {
    return f32(textureLoad(stack, i, layer, 0).r);
}

fn bilinear(st: vec2<f32>, layer: i32) -> f32 {
    let maxi = vec2<i32>(u.max_index.xy);
    let x = clamp(st, vec2<f32>(0.0), u.max_index.xy);
    let b = min(vec2<i32>(floor(x)), max(maxi - vec2<i32>(1), vec2<i32>(0)));
    let f = select(x - vec2<f32>(b), vec2<f32>(0.0), maxi == vec2<i32>(0));
    let s = vec2<i32>(select(vec2<i32>(1), vec2<i32>(0), maxi == vec2<i32>(0)));
    let c00 = texel(b, layer);
    let c10 = texel(b + vec2<i32>(s.x, 0), layer);
    let c01 = texel(b + vec2<i32>(0, s.y), layer);
    let c11 = texel(b + s, layer);
    return mix(mix(c00, c10, f.x), mix(c01, c11, f.x), f.y);
}

// The premultiplied colour and opacity of this fragment's slab.
fn slab(in: VsOut) -> vec4<f32> {
    let v = bilinear(in.st, in.layer);
    let c = lut_lookup(lut, normalize_value(v, u.range));
    var ray = u.view_dir.xyz;
    if (u.eye.w > 0.5) {
        ray = normalize(in.world - u.eye.xyz);
    }
    // World distance between neighbouring slices along this ray (bounded for grazing rays,
    // which the stack choice keeps rare: |cos| ≥ 1/√3 on the central ray of a rectilinear grid).
    let spacing_along_ray = 1.0 / max(abs(dot(u.grad_k.xyz, ray)), 1e-6 * length(u.grad_k.xyz));
    let a = corrected_opacity(c.a, in.weight * spacing_along_ray * u.grad_k.w);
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
