// Planar slice through a volume: the parallelogram a + λ·v1 + μ·v2 (λ, μ ∈ [0, 1]) is
// rasterised; each fragment reconstructs the field trilinearly (or takes the nearest voxel)
// from the voxels (textureLoad,
// exact on every adapter, any stored type) and only then applies the colour map
// (post-classification). Fragments outside the field's domain are discarded.
//
// VOXEL_TEXTURE is replaced by texture_3d<f32>, texture_3d<u32> or texture_3d<i32> to match
// the field's stored type; voxel fetch, trilinear and the LUT lookup are in common.wgsl and trilinear.wgsl.

// Positions are in the field's frame: world minus the field's origin, shifted on the CPU in
// f64 (prepare_slice), so a field far from the world origin keeps f32's precision; view_proj
// maps that frame to clip space.
struct Uniforms {
    view_proj: mat4x4<f32>,
    a: vec4<f32>,
    v1: vec4<f32>,
    v2: vec4<f32>,
    // World → continuous voxel index: u = D⁻¹·(p − origin) · inv_spacing, D⁻¹ given by rows;
    // origin is zero in the field's frame.
    origin: vec4<f32>,
    inv_dir0: vec4<f32>,
    inv_dir1: vec4<f32>,
    inv_dir2: vec4<f32>,
    inv_spacing: vec4<f32>,
    // xyz: dims − 1; w: unused.
    max_index: vec4<f32>,
    // x: range min, y: 1 / (max − min) (0 for a degenerate range), z: range max.
    range: vec4<f32>,
    // x: threshold below which nothing is drawn (nor NaN); y: 1 when the threshold is in use;
    // z: depth offset toward the eye (NDC), larger for each slice later in the scene, so that
    // of coplanar slices the later is drawn (an overlay over its anatomy); w: 1 for nearest.
    clip: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var volume: VOXEL_TEXTURE;
@group(0) @binding(2) var lut: texture_2d<f32>;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> VsOut {
    // Triangle strip over the unit square.
    let lm = vec2<f32>(f32(vi & 1u), f32((vi >> 1u) & 1u));
    let p = u.a.xyz + lm.x * u.v1.xyz + lm.y * u.v2.xyz;
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(p, 1.0);
    out.clip.z = out.clip.z - u.clip.z * out.clip.w;
    out.world = p;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let d = in.world - u.origin.xyz;
    let local = vec3<f32>(dot(u.inv_dir0.xyz, d), dot(u.inv_dir1.xyz, d), dot(u.inv_dir2.xyz, d));
    let uvw = local * u.inv_spacing.xyz;
    let eps = 1e-3;
    if (any(uvw < vec3<f32>(-eps)) || any(uvw > u.max_index.xyz + vec3<f32>(eps))) {
        discard;
    }
    var v: f32;
    if (u.clip.w > 0.5) {
        let m = u.max_index.xyz;
        // Halfway, within 1e-4 voxel (f32's error in uvw), goes to the higher index, on every
        // pixel alike (review 35: plain rounding striped a slice at index 4.5 with both layers).
        v = voxel(vec3<i32>(clamp(floor(uvw + vec3<f32>(0.5 + 1e-4)), vec3<f32>(0.0), m)));
    } else {
        v = trilinear(uvw, u.max_index.xyz);
    }
    if (u.clip.y > 0.5 && (v < u.clip.x || is_nan_f(v))) {
        discard;
    }
    let c = lut_lookup(lut, normalize_value(v, u.range));
    return vec4<f32>(c.rgb, 1.0);
}
