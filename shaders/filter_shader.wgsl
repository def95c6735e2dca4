// Filtering::Shader (joined into volume.wgsl at FILTERING): eight voxel loads and the
// trilinear interpolation in f32 (trilinear.wgsl), two table loads and a mix per lookup.

fn sample3(p: vec3<f32>) -> f32 {
    return trilinear(p, u.max_index.xyz);
}

fn tf_at(t: f32) -> vec4<f32> {
    return lut_lookup(tf, t);
}

fn preint_at(sf: f32, sb: f32) -> vec4<f32> {
    return preint_lookup(sf, sb);
}
