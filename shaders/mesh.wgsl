// Lit triangle meshes (height fields, isosurfaces): Blinn–Phong with a headlight, optional
// two-sided lighting, colour either solid or the per-vertex scalar through the colour map
// looked up per fragment (post-classification).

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

fn normalize_value(v: f32) -> f32 {
    // NaN maps to the bottom of the range, as on the CPU.
    if (v != v) {
        return 0.0;
    }
    if (u.range.y > 0.0) {
        return clamp((v - u.range.x) * u.range.y, 0.0, 1.0);
    }
    return select(0.0, 1.0, v > u.range.z);
}

fn lut_lookup(t: f32) -> vec4<f32> {
    let n = i32(textureDimensions(lut).x);
    let pos = clamp(t, 0.0, 1.0) * f32(n - 1);
    let i = min(i32(floor(pos)), n - 2);
    let f = pos - f32(i);
    let a = textureLoad(lut, vec2<i32>(i, 0), 0);
    let b = textureLoad(lut, vec2<i32>(i + 1, 0), 0);
    return mix(a, b, f);
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    var base = u.color.rgb;
    if (u.color.w > 0.5) {
        base = lut_lookup(normalize_value(in.scalar)).rgb;
    }
    // Face normal from screen-space derivatives (computed in uniform control flow), used
    // when the mesh has no vertex normals.
    let face = normalize(cross(dpdx(in.world), dpdy(in.world)));
    var n = face;
    let len = length(in.normal);
    if (len > 0.0) {
        n = in.normal / len;
    }
    // Headlight: light comes from the eye.
    var l = normalize(u.eye.xyz - in.world);
    if (u.eye.w < 0.5) {
        l = -u.view_dir.xyz;
    }
    if (dot(n, l) < 0.0 && u.range.w > 0.5) {
        n = -n;
    }
    let diffuse = max(dot(n, l), 0.0);
    let h = l; // view and light directions coincide for a headlight
    let spec = pow(max(dot(n, h), 0.0), 32.0);
    let rgb = base * (0.25 + 0.65 * diffuse) + vec3<f32>(0.25 * spec);
    return vec4<f32>(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}
