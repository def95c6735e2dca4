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
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}
