// Lit triangle meshes (height fields, isosurfaces): Blinn–Phong with a headlight, optional
// two-sided lighting, colour either solid or the per-vertex scalar through the colour map
// looked up per fragment (post-classification). Lighting (`shade`) is in common.wgsl.

struct Uniforms {
    view_proj: mat4x4<f32>,
    // xyz: eye position; w: 1 for perspective, 0 for orthographic.
    eye: vec4<f32>,
    // xyz: view direction (orthographic headlight).
    view_dir: vec4<f32>,
    // rgb: solid colour; w: 1 = use the colour map, 0 = solid.
    color: vec4<f32>,
    // x: range min, y: 1 / (max − min) (0 if degenerate), z: range max, w: two-sided flag.
    range: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var lut: texture_2d<f32>;

struct VsIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) scalar: f32,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) scalar: f32,
};

@vertex
fn vs_main(in: VsIn) -> VsOut {
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(in.pos, 1.0);
    out.world = in.pos;
    out.normal = in.normal;
    out.scalar = in.scalar;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    var base = u.color.rgb;
    if (u.color.w > 0.5) {
        base = lut_lookup(lut, normalize_value(in.scalar, u.range)).rgb;
    }
    // Face normal from screen-space derivatives (computed in uniform control flow), used
    // when the mesh has no vertex normals.
    let face = unit_vec(cross(unit_vec(dpdx(in.world)), unit_vec(dpdy(in.world))));
    var n = face;
    let len = length(in.normal);
    if (len > 0.0) {
        n = in.normal / len;
    }
    // Headlight: light comes from the eye.
    var l = unit_vec(u.eye.xyz - in.world);
    if (u.eye.w < 0.5) {
        l = -u.view_dir.xyz;
    }
    let rgb = shade(base, n, l, u.range.w > 0.5);
    return vec4<f32>(rgb, 1.0);
}
