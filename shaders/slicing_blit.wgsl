// Copies one colour target into another of a different format, pixel for pixel (a
// fullscreen triangle with textureLoad): the opaque pass's 8-bit image into the slicing
// blend target, and the blend target into the 8-bit image that is read back. Alpha is
// written as 1 (the composite over an opaque background is opaque).

@group(0) @binding(0) var src: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> @builtin(position) vec4<f32> {
    let x = f32(i32(vi & 1u) * 4 - 1);
    let y = f32(i32((vi >> 1u) & 1u) * 4 - 1);
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let c = textureLoad(src, vec2<i32>(floor(pos.xy)), 0);
    return vec4<f32>(c.rgb, 1.0);
}
