// Voxel fetch and trilinear reconstruction from the 3D texture `volume` (declared by the
// pipeline that joins this file, as VOXEL_TEXTURE: texture_3d<f32 | u32 | i32> in the field's
// stored type). textureLoad of the 8 neighbours and interpolation in f32: exact for every
// stored type on every adapter (no filtering of integer textures needed). Coordinates are
// continuous voxel indices, clamped to [0, max_index]; an axis of one voxel is constant.

fn voxel(i: vec3<i32>) -> f32 {
    return f32(textureLoad(volume, i, 0).r);
}

fn trilinear(uvw: vec3<f32>, max_index: vec3<f32>) -> f32 {
    let maxi = vec3<i32>(max_index);
    let x = clamp(uvw, vec3<f32>(0.0), max_index);
    let b = min(vec3<i32>(floor(x)), max(maxi - vec3<i32>(1), vec3<i32>(0)));
    let f = select(x - vec3<f32>(b), vec3<f32>(0.0), maxi == vec3<i32>(0));
    let s = vec3<i32>(select(vec3<i32>(1), vec3<i32>(0), maxi == vec3<i32>(0)));
    let c000 = voxel(b);
    let c100 = voxel(b + vec3<i32>(s.x, 0, 0));
    let c010 = voxel(b + vec3<i32>(0, s.y, 0));
    let c110 = voxel(b + vec3<i32>(s.x, s.y, 0));
    let c001 = voxel(b + vec3<i32>(0, 0, s.z));
    let c101 = voxel(b + vec3<i32>(s.x, 0, s.z));
    let c011 = voxel(b + vec3<i32>(0, s.y, s.z));
    let c111 = voxel(b + s);
    let c00 = mix(c000, c100, f.x);
    let c10 = mix(c010, c110, f.x);
    let c01 = mix(c001, c101, f.x);
    let c11 = mix(c011, c111, f.x);
    let v = mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
    if (is_finite_f(v)) {
        return v;
    }
    // A non-finite voxel among the eight (mix of ±Inf with anything is NaN, even at weight
    // 0). The rule of `ScalarField::sample_index`: a neighbour of weight exactly 0 drops
    // out; among the others any NaN, or +Inf with −Inf, gives NaN, else ±Inf reads ±Inf.
    // Decided on the bits (the compiler may assume no Inf/NaN in arithmetic).
    let w0 = f < vec3<f32>(1.0); // the low neighbour along the axis has a weight
    let w1 = f > vec3<f32>(0.0); // the high one has a weight
    var flags = 0u;
    flags |= inf_flags(c000, w0.x && w0.y && w0.z);
    flags |= inf_flags(c100, w1.x && w0.y && w0.z);
    flags |= inf_flags(c010, w0.x && w1.y && w0.z);
    flags |= inf_flags(c110, w1.x && w1.y && w0.z);
    flags |= inf_flags(c001, w0.x && w0.y && w1.z);
    flags |= inf_flags(c101, w1.x && w0.y && w1.z);
    flags |= inf_flags(c011, w0.x && w1.y && w1.z);
    flags |= inf_flags(c111, w1.x && w1.y && w1.z);
    if ((flags & 1u) != 0u || flags == 6u) {
        return bitcast<f32>(0x7fc00000u);
    }
    if (flags == 2u) {
        return bitcast<f32>(0x7f800000u);
    }
    if (flags == 4u) {
        return bitcast<f32>(0xff800000u);
    }
    // Only zero-weight neighbours are non-finite: interpolate without them (an overflow of
    // finite values, all with weights, stays what it was).
    let d00 = lerp0(c000, c100, f.x);
    let d10 = lerp0(c010, c110, f.x);
    let d01 = lerp0(c001, c101, f.x);
    let d11 = lerp0(c011, c111, f.x);
    return lerp0(lerp0(d00, d10, f.y), lerp0(d01, d11, f.y), f.z);
}

// 1: NaN, 2: +Inf, 4: −Inf, 0: finite or no weight.
fn inf_flags(v: f32, weighted: bool) -> u32 {
    if (!weighted || is_finite_f(v)) {
        return 0u;
    }
    let b = bitcast<u32>(v);
    if ((b & 0x7fffffffu) > 0x7f800000u) {
        return 1u;
    }
    return select(2u, 4u, (b & 0x80000000u) != 0u);
}

// mix(a, b, t) where a weight of exactly 0 drops its term.
fn lerp0(a: f32, b: f32, t: f32) -> f32 {
    if (t <= 0.0) {
        return a;
    }
    if (t >= 1.0) {
        return b;
    }
    return mix(a, b, t);
}
