// Shader functions shared by every pipeline (slice, mesh, volume raycaster, texture slicing):
// joined in front of each pipeline's source at creation (src/render/pipelines.rs,
// src/render/slicing.rs) and in the naga test, not copied. Voxel fetch and trilinear
// reconstruction live beside it in trilinear.wgsl (they need the pipeline's 3D texture). They read the same LUT the CPU reference reads and agree with
// `TransferFunction::normalize` / `lut_lookup` to f32 rounding.

// NaN and finiteness tests on the bits: WGSL lets an implementation assume that no NaN or
// infinity occurs, and `v != v` was folded to false (lavapipe: NaN voxels turned average
// projections black and stopped isosurface rays as if hit).
fn is_nan_f(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7fffffffu) > 0x7f800000u;
}

fn is_finite_f(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7fffffffu) < 0x7f800000u;
}

// `v / |v|` whatever its magnitude: scaled by its largest component first, so that the
// squares do not overflow f32 beyond ~1.8e19 (`normalize` of an eye-to-point vector of a
// field at spacing 1e18 had given NaN: unlit surfaces, review 34) nor underflow below ~1e-19.
fn unit_vec(v: vec3<f32>) -> vec3<f32> {
    let m = max(abs(v.x), max(abs(v.y), abs(v.z)));
    return normalize(v / m);
}

// A range of no width is a step at its value, taken a few f32 ulps (relative 5e-7, about 4)
// above it: a constant field's trilinear samples and interpolated mesh scalars land an ulp or
// two off the value, and had speckled its slices and height fields with the top colour
// (review 34). `TransferFunction::normalize` applies the same.
const DEGENERATE_STEP_TOL: f32 = 5e-7;

// Normalised position of `v` in the transfer function's range; `range` is
// (min, 1 / (max − min) or 0 for a degenerate range, max, unused). NaN maps to 0, as on the CPU.
fn normalize_value(v: f32, range: vec4<f32>) -> f32 {
    if (is_nan_f(v)) {
        return 0.0;
    }
    if (range.y > 0.0) {
        return clamp((v - range.x) * range.y, 0.0, 1.0);
    }
    return select(0.0, 1.0, v > range.z + abs(range.z) * DEGENERATE_STEP_TOL);
}

// Linear interpolation between the LUT's entries at normalised position `t`.
fn lut_lookup(table: texture_2d<f32>, t: f32) -> vec4<f32> {
    let n = i32(textureDimensions(table).x);
    let pos = clamp(t, 0.0, 1.0) * f32(n - 1);
    let i = min(i32(floor(pos)), n - 2);
    let f = pos - f32(i);
    let a = textureLoad(table, vec2<i32>(i, 0), 0);
    let b = textureLoad(table, vec2<i32>(i + 1, 0), 0);
    return mix(a, b, f);
}

// Opacity correction (Engel et al., Real-Time Volume Graphics, eq. 1.12): the opacity of a
// segment of `exponent` unit lengths, from the opacity `alpha_u` per unit length.
fn corrected_opacity(alpha_u: f32, exponent: f32) -> f32 {
    let a = clamp(alpha_u, 0.0, 1.0);
    if (a >= 1.0) {
        return 1.0;
    }
    return 1.0 - pow(1.0 - a, max(exponent, 0.0));
}

// Blinn–Phong with a headlight (view and light directions coincide, so h = l), the mesh
// shader's lighting; a two-sided surface is lit with the normal facing the light. The CPU
// reference's `shade` is the same formula in f64.
fn shade(base: vec3<f32>, normal: vec3<f32>, l: vec3<f32>, two_sided: bool) -> vec3<f32> {
    var n = normal;
    if (two_sided && dot(n, l) < 0.0) {
        n = -n;
    }
    let diffuse = max(dot(n, l), 0.0);
    let spec = pow(max(dot(n, l), 0.0), 32.0);
    let rgb = base * (0.25 + 0.65 * diffuse) + vec3<f32>(0.25 * spec);
    return clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0));
}
