// Filtering::Hardware (joined into volume.wgsl at FILTERING): the texture unit's linear
// filtering through a clamp-to-edge sampler on R32Float (needs FLOAT32_FILTERABLE). Voxel
// centres sit at texture coordinates (i + ½) / dims, so continuous index p maps to
// (p + ½) · inv_dims, and clamp-to-edge holds every position beyond the outermost centres at
// their values, as trilinear.wgsl's clamp to [0, dims − 1] does (a one-voxel axis is
// constant). Table entries 0 … n − 1 sit at (k + ½) / n: normalised t ∈ [0, 1] maps to
// t·(n − 1)/n + ½/n, read bilinearly as lut_lookup / preint_lookup do.

@group(0) @binding(6) var lin: sampler;

fn sample3(p: vec3<f32>) -> f32 {
    return textureSampleLevel(volume, lin, (p + vec3<f32>(0.5)) * u.inv_dims.xyz, 0.0).r;
}

fn tf_at(t: f32) -> vec4<f32> {
    return textureSampleLevel(tf, lin, vec2<f32>(t * u.tab.x + u.tab.y, 0.5), 0.0);
}

fn preint_at(sf: f32, sb: f32) -> vec4<f32> {
    let c = vec2<f32>(sf, sb) * u.tab.z + vec2<f32>(u.tab.w);
    return textureSampleLevel(preint, lin, c, 0.0);
}
