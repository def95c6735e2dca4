// Shared WGSL, joined in front of every pipeline's own source (src/render/pipelines.rs):
// value normalisation, transfer-function table lookup, voxel fetch and trilinear
// reconstruction per stored type (textureLoad, exact on every adapter), and the Blinn–Phong
// headlight of the mesh shader. VOXEL_TEXTURE is replaced by texture_3d<f32>,
// texture_3d<u32> or texture_3d<i32> to match the field's stored type.

// range: x = min, y = 1 / (max − min) (0 for a degenerate range), z = max.
fn normalize_value(v: f32, range: vec3<f32>) -> f32 {
    // NaN maps to the bottom of the range, as on the CPU.
    if (v != v) {
        return 0.0;
    }
    if (range.y > 0.0) {
        return clamp((v - range.x) * range.y, 0.0, 1.0);
    }
    return select(0.0, 1.0, v > range.z);
}

// Linear interpolation between the entries of an n × 1 table at t ∈ [0, 1].
fn lut_lookup(lut: texture_2d<f32>, t: f32) -> vec4<f32> {
    let n = i32(textureDimensions(lut).x);
    let pos = clamp(t, 0.0, 1.0) * f32(n - 1);
    let i = min(i32(floor(pos)), n - 2);
    let f = pos - f32(i);
    let a = textureLoad(lut, vec2<i32>(i, 0), 0);
    let b = textureLoad(lut, vec2<i32>(i + 1, 0), 0);
    return mix(a, b, f);
}

fn voxel(vol: VOXEL_TEXTURE, i: vec3<i32>) -> f32 {
    return f32(textureLoad(vol, i, 0).r);
}

// Trilinear reconstruction at continuous index uvw (clamped to [0, max_index]); an axis of one
// voxel is constant.
fn trilinear(vol: VOXEL_TEXTURE, uvw: vec3<f32>, max_index: vec3<f32>) -> f32 {
    let maxi = vec3<i32>(max_index);
    let x = clamp(uvw, vec3<f32>(0.0), max_index);
    let b = min(vec3<i32>(floor(x)), max(maxi - vec3<i32>(1), vec3<i32>(0)));
    let f = select(x - vec3<f32>(b), vec3<f32>(0.0), maxi == vec3<i32>(0));
    let s = vec3<i32>(select(vec3<i32>(1), vec3<i32>(0), maxi == vec3<i32>(0)));
    let c000 = voxel(vol, b);
    let c100 = voxel(vol, b + vec3<i32>(s.x, 0, 0));
    let c010 = voxel(vol, b + vec3<i32>(0, s.y, 0));
    let c110 = voxel(vol, b + vec3<i32>(s.x, s.y, 0));
    let c001 = voxel(vol, b + vec3<i32>(0, 0, s.z));
    let c101 = voxel(vol, b + vec3<i32>(s.x, 0, s.z));
    let c011 = voxel(vol, b + vec3<i32>(0, s.y, s.z));
    let c111 = voxel(vol, b + s);
    let c00 = mix(c000, c100, f.x);
    let c10 = mix(c010, c110, f.x);
    let c01 = mix(c001, c101, f.x);
    let c11 = mix(c011, c111, f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

// Blinn–Phong with a headlight (view and light directions coincide, so h = l); a two-sided
// surface is lit with the normal facing the light.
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
