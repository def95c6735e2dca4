// GPU raycaster (one fullscreen pass per volume, after the opaque pass): each pixel's ray
// runs from max(near plane, box entry) to min(box exit, opaque depth) through the field's
// box in continuous voxel index space (voxel centres 0 … dims − 1; a one-voxel axis spans
// ±½), and composites front to back in f32 over the opaque colour through the blend state
// (src = (I, 1 − T), dst·(1 − src.a)), which is I + T·behind. The model of each mode is the
// one documented on VolumeMode in src/data/renderable.rs:
//   0 emission–absorption (thesis eq. 3.7; Max 1995), opacity per unit length corrected for
//     the segment length (post-classified at a fixed step: baked per step into the table); post-, pre-classified or pre-integrated (Engel et al. 2001);
//     optional Blinn–Phong on the gradient; early ray termination; empty-space skipping on a
//     transfer-function-classified min–max block grid (Krüger & Westermann 2003);
//     adaptive step doubling on the classified integrand (thesis §3.4.3);
//   1 MIP, 2 MinIP (samples at every voxel-centre plane the ray crosses, refined), 3 average:
//     v over the segment, composited α(v)·c(v) + (1 − α(v))·behind;
//   4 first-hit isosurface: bracketed between samples, refined by bisection, opaque (shaded
//     with `shading`).
// Voxel fetch, trilinear, LUT lookup and lighting come from common.wgsl and trilinear.wgsl.

struct Uniforms {
    inv_view_proj: mat4x4<f32>,
    // xyz: eye; w: 1 for perspective.
    eye: vec4<f32>,
    // xyz: view direction (orthographic headlight).
    view_dir: vec4<f32>,
    // xyz: field origin in the shader's frame (zero: positions are taken relative to the
    // field's origin on the CPU, in f64); w: min spacing.
    origin: vec4<f32>,
    // World → continuous index: u = W·(p − origin), W = diag(1/spacing)·D⁻¹ given by rows.
    w2i0: vec4<f32>,
    w2i1: vec4<f32>,
    w2i2: vec4<f32>,
    // Rows of D⁻ᵀ: world gradient from the gradient along the grid axes.
    g0: vec4<f32>,
    g1: vec4<f32>,
    g2: vec4<f32>,
    // xyz: spacing; w: 1 / unit_length.
    spacing: vec4<f32>,
    // Box in index space; lo.w: block edge in voxels, hi.w: early termination threshold.
    box_lo: vec4<f32>,
    box_hi: vec4<f32>,
    // xyz: dims − 1; w: iso value.
    max_index: vec4<f32>,
    // x: range min, y: 1 / (max − min) (0 if degenerate), z: range max, w: max − min (1 if
    // degenerate).
    range: vec4<f32>,
    // x: world step, y: adaptive tolerance, z: viewport width, w: viewport height.
    steps: vec4<f32>,
    // The variant again (x: mode, y: classification, z: flags, w: blend bits), for debugging;
    // the shader reads the override constants above.
    mode: vec4<u32>,
    // xyz: blocks per axis of the skip grid.
    blocks: vec4<u32>,
    // Hardware filtering: xyz 1 / dims (continuous index → texture coordinate), w unused.
    inv_dims: vec4<f32>,
    // Hardware filtering: table coordinate of a normalised value t is t·x + y (transfer
    // function table), t·z + w (pre-integration table), sampling texel centres 0 … n − 1.
    tab: vec4<f32>,
};

// Pipeline-overridable constants select the variant at pipeline creation, so a software
// rasteriser that runs both sides of every branch under a mask (llvmpipe) never pays for the
// options that are off (src/render/pipelines.rs: one pipeline per combination in use).
override MODE: u32 = 0u;
override CLASSIFICATION: u32 = 0u;
override SHADING: bool = false;
override JITTER: bool = false;
override SKIPPING: bool = false;
override ADAPTIVE: bool = false;
override BLEND_BITS: u32 = 32u;

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var volume: VOXEL_TEXTURE;
@group(0) @binding(2) var tf: texture_2d<f32>;
@group(0) @binding(3) var depth: texture_depth_2d;
@group(0) @binding(4) var preint: texture_2d<f32>;
@group(0) @binding(5) var skip: texture_3d<u32>;

FILTERING

const BIG: f32 = 3.0e38;
const MAX_STEPS: u32 = 1048576u;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> VsOut {
    // One triangle covering the viewport.
    let xy = vec2<f32>(f32((vi << 1u) & 2u), f32(vi & 2u)) * 2.0 - vec2<f32>(1.0);
    var out: VsOut;
    out.clip = vec4<f32>(xy, 0.0, 1.0);
    return out;
}

struct FsOut {
    @location(0) color: vec4<f32>,
    COUNT_FIELD
};

struct Ray {
    // World origin (on the near plane) and unit direction.
    p0: vec3<f32>,
    dir: vec3<f32>,
    // The same ray in index space per world unit of t.
    u0: vec3<f32>,
    du: vec3<f32>,
};

fn unproject(ndc: vec2<f32>, z: f32) -> vec3<f32> {
    let h = u.inv_view_proj * vec4<f32>(ndc, z, 1.0);
    return h.xyz / h.w;
}

fn to_index(p: vec3<f32>) -> vec3<f32> {
    let d = p - u.origin.xyz;
    return vec3<f32>(dot(u.w2i0.xyz, d), dot(u.w2i1.xyz, d), dot(u.w2i2.xyz, d));
}

fn to_index_dir(d: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(u.w2i0.xyz, d), dot(u.w2i1.xyz, d), dot(u.w2i2.xyz, d));
}

// Entry and exit t of the ray through the index-space box [lo, hi] (exit < entry: miss).
fn slab(r: Ray, lo: vec3<f32>, hi: vec3<f32>) -> vec2<f32> {
    var t_in = -BIG;
    var t_out = BIG;
    for (var a = 0; a < 3; a++) {
        let o = r.u0[a];
        let d = r.du[a];
        if (abs(d) < 1e-20) {
            if (o < lo[a] || o > hi[a]) {
                return vec2<f32>(BIG, -BIG);
            }
        } else {
            let ta = (lo[a] - o) / d;
            let tb = (hi[a] - o) / d;
            t_in = max(t_in, min(ta, tb));
            t_out = min(t_out, max(ta, tb));
        }
    }
    return vec2<f32>(t_in, t_out);
}

fn sample_at(r: Ray, t: f32) -> f32 {
    return sample3(r.u0 + t * r.du);
}

fn classify(v: f32) -> vec4<f32> {
    return tf_at(normalize_value(v, u.range));
}

// Pre-classification: classify the 8 voxels, then interpolate opacity-weighted colour
// (α·c, α) and divide by the interpolated α (Engel et al., Real-Time Volume Graphics §4.2:
// interpolating c and α apart lets a transparent voxel's colour bleed into its neighbours).
fn classify_pre(uvw: vec3<f32>) -> vec4<f32> {
    let max_index = u.max_index.xyz;
    let maxi = vec3<i32>(max_index);
    let x = clamp(uvw, vec3<f32>(0.0), max_index);
    let b = min(vec3<i32>(floor(x)), max(maxi - vec3<i32>(1), vec3<i32>(0)));
    let f = select(x - vec3<f32>(b), vec3<f32>(0.0), maxi == vec3<i32>(0));
    let s = vec3<i32>(select(vec3<i32>(1), vec3<i32>(0), maxi == vec3<i32>(0)));
    let c000 = classify_assoc(voxel(b));
    let c100 = classify_assoc(voxel(b + vec3<i32>(s.x, 0, 0)));
    let c010 = classify_assoc(voxel(b + vec3<i32>(0, s.y, 0)));
    let c110 = classify_assoc(voxel(b + vec3<i32>(s.x, s.y, 0)));
    let c001 = classify_assoc(voxel(b + vec3<i32>(0, 0, s.z)));
    let c101 = classify_assoc(voxel(b + vec3<i32>(s.x, 0, s.z)));
    let c011 = classify_assoc(voxel(b + vec3<i32>(0, s.y, s.z)));
    let c111 = classify_assoc(voxel(b + s));
    let c00 = mix(c000, c100, f.x);
    let c10 = mix(c010, c110, f.x);
    let c01 = mix(c001, c101, f.x);
    let c11 = mix(c011, c111, f.x);
    let m = mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
    if (m.a <= 0.0) {
        return vec4<f32>(0.0);
    }
    return vec4<f32>(m.rgb / m.a, m.a);
}

// A voxel's classification with its colour weighted by its opacity (α·c, α).
fn classify_assoc(v: f32) -> vec4<f32> {
    let c = classify(v);
    return vec4<f32>(c.rgb * c.a, c.a);
}

// Opacity of a segment of world length len for opacity a per unit length:
// 1 − exp(−κ·len), κ = −ln(1 − a)/unit_length; a ≥ 1 is opaque at any length.
fn seg_alpha(a: f32, len: f32) -> f32 {
    if (a >= 1.0) {
        return select(0.0, 1.0, len > 0.0);
    }
    if (a <= 0.0) {
        return 0.0;
    }
    return 1.0 - exp2(log2(1.0 - a) * len * u.spacing.w);
}

// Opacity of a fraction `frac` of a step from the step-corrected opacity a_h.
fn step_alpha(a_h: f32, frac: f32) -> f32 {
    if (a_h >= 1.0) {
        return select(0.0, 1.0, frac > 0.0);
    }
    if (a_h <= 0.0) {
        return 0.0;
    }
    return 1.0 - exp2(log2(1.0 - a_h) * frac);
}

// World gradient: central differences of the trilinear reconstruction at ±1 voxel along
// each index axis (positions clamped to the domain, divided by their world distance),
// mapped to world by D⁻ᵀ.
fn gradient(uvw: vec3<f32>) -> vec3<f32> {
    let mi = u.max_index.xyz;
    var g = vec3<f32>(0.0);
    for (var a = 0; a < 3; a++) {
        var e = vec3<f32>(0.0);
        e[a] = 1.0;
        let lo = clamp(uvw - e, vec3<f32>(0.0), mi);
        let hi = clamp(uvw + e, vec3<f32>(0.0), mi);
        let dist = (hi[a] - lo[a]) * u.spacing[a];
        if (dist > 0.0) {
            g[a] = (sample3(hi) - sample3(lo)) / dist;
        }
    }
    return vec3<f32>(dot(u.g0.xyz, g), dot(u.g1.xyz, g), dot(u.g2.xyz, g));
}

// Headlight shading of base at a world point; where |∇f|·min(spacing) < 1e-6 · (range span)
// the gradient carries no direction and the colour stays unshaded.
fn shade_at(base: vec3<f32>, uvw: vec3<f32>, p: vec3<f32>) -> vec3<f32> {
    let g = gradient(uvw);
    let len = length(g);
    if (!(len * u.origin.w >= 1e-6 * u.range.w) || !(len < BIG)) {
        return base;
    }
    var l = unit_vec(u.eye.xyz - p);
    if (u.eye.w < 0.5) {
        l = -u.view_dir.xyz;
    }
    return shade(base, g / len, l, true);
}

// Emulated low-precision accumulator (thesis Fig. 3.13).
fn quantise(x: vec4<f32>) -> vec4<f32> {
    if (BLEND_BITS == 16u) {
        return vec4<f32>(unpack2x16float(pack2x16float(x.xy)), unpack2x16float(pack2x16float(x.zw)));
    }
    if (BLEND_BITS == 8u) {
        return round(clamp(x, vec4<f32>(0.0), vec4<f32>(1.0)) * 255.0) / 255.0;
    }
    return x;
}

// Front-to-back "under" of a premultiplied segment (rgb·α, α).
fn under(acc: vec4<f32>, seg: vec4<f32>) -> vec4<f32> {
    let tr = 1.0 - acc.a;
    return quantise(vec4<f32>(acc.rgb + tr * seg.rgb, acc.a + tr * seg.a));
}

// Deterministic per-pixel offset in [0, 1).
fn hash(p: vec2<u32>) -> f32 {
    var s = p.x * 1973u + p.y * 9277u + 26699u;
    s = s ^ (s >> 16u);
    s = s * 0x7feb352du;
    s = s ^ (s >> 15u);
    s = s * 0x846ca68bu;
    s = s ^ (s >> 16u);
    return f32(s >> 8u) / 16777216.0;
}

// Skip grid: whether the block at index position uvw is fully transparent, and where the
// ray leaves it.
fn block_of(uvw: vec3<f32>) -> vec3<i32> {
    let nb = vec3<i32>(u.blocks.xyz) - vec3<i32>(1);
    return clamp(vec3<i32>(floor(uvw / u.box_lo.w)), vec3<i32>(0), nb);
}

fn block_empty(b: vec3<i32>) -> bool {
    return textureLoad(skip, b, 0).r != 0u;
}

fn block_exit(r: Ray, b: vec3<i32>) -> f32 {
    let nb = vec3<i32>(u.blocks.xyz) - vec3<i32>(1);
    let bs = u.box_lo.w;
    // The outermost blocks extend to the box (they are clamped there).
    let lo = select(vec3<f32>(b) * bs, vec3<f32>(-BIG), b == vec3<i32>(0));
    let hi = select((vec3<f32>(b) + vec3<f32>(1.0)) * bs, vec3<f32>(BIG), b == nb);
    return slab(r, lo, hi).y;
}

struct Result {
    color: vec4<f32>,
    samples: u32,
    hit: bool,
};

fn block_entry(r: Ray, b: vec3<i32>) -> f32 {
    let nb = vec3<i32>(u.blocks.xyz) - vec3<i32>(1);
    let bs = u.box_lo.w;
    let lo = select(vec3<f32>(b) * bs, vec3<f32>(-BIG), b == vec3<i32>(0));
    let hi = select((vec3<f32>(b) + vec3<f32>(1.0)) * bs, vec3<f32>(BIG), b == nb);
    return slab(r, lo, hi).x;
}

// Position (ray t) of the fixed-step sample k: segment [t0 + k·h, min(t0 + (k+1)·h, t1)]
// sampled at fraction xi of its length.
fn sample_t(t0: f32, t1: f32, h: f32, xi: f32, k: u32) -> f32 {
    let ts = t0 + f32(k) * h;
    return ts + xi * (min(ts + h, t1) - ts);
}

// Empty-space skipping as a clip of the sample range: the samples k0 … k1 − 1 that remain
// once the leading and trailing runs of samples in fully transparent blocks are dropped
// (each block's samples found from its exit / entry, as the sample positions are a fixed
// lattice). Samples in transparent blocks contribute nothing, so the image is unchanged.
// The interior of the range is then one uniform loop: a software rasteriser runs SIMD lanes
// in lockstep, and per-block inner loops left lanes idle while their neighbours finished
// a block (measured: skipping inside the loop was slower than no skipping on llvmpipe).
fn skip_clip(r: Ray, t0: f32, t1: f32, h: f32, xi: f32, n: u32) -> vec2<u32> {
    var k0 = 0u;
    for (var guard = 0u; guard < MAX_STEPS && k0 < n; guard++) {
        let b = block_of(r.u0 + sample_t(t0, t1, h, xi, k0) * r.du);
        if (!block_empty(b)) {
            break;
        }
        // Samples k0 … next − 1 lie in this block (the first one past its exit is next).
        let te = block_exit(r, b);
        let next = u32(clamp(floor((te - t0) / h - xi) + 1.0, 0.0, f32(MAX_STEPS)));
        k0 = clamp(next, k0 + 1u, n);
    }
    var k1 = n;
    for (var guard = 0u; guard < MAX_STEPS && k1 > k0; guard++) {
        let k = k1 - 1u;
        let b = block_of(r.u0 + sample_t(t0, t1, h, xi, k) * r.du);
        if (!block_empty(b)) {
            break;
        }
        // Samples j … k lie in this block (j: the first one past its entry).
        let tb = block_entry(r, b);
        let j = u32(clamp(floor((tb - t0) / h - xi) + 1.0, 0.0, f32(MAX_STEPS)));
        k1 = clamp(j, k0, k);
    }
    return vec2<u32>(k0, k1);
}

// Emission–absorption, fixed step: segments [t0 + k·h, t0 + (k+1)·h] (the last one cut at
// t1), each sampled once at fraction xi of its length (½, or the pixel's jitter). The full
// segments run in one loop without per-sample branches on the segment length; the last
// (possibly shorter) one after it.
fn ea_fixed(r: Ray, t0: f32, t1: f32, xi: f32) -> Result {
    let h = u.steps.x;
    let n = min(u32(ceil((t1 - t0) / h)), MAX_STEPS);
    let pre = CLASSIFICATION == 1u;
    let et = u.box_hi.w;
    var k0 = 0u;
    var k1 = n;
    if (SKIPPING) {
        let c = skip_clip(r, t0, t1, h, xi, n);
        k0 = c.x;
        k1 = c.y;
    }
    // Full segments k < n − 1: sample at t0 + (k + xi)·h, i.e. index position q0 + k·dq.
    let q0 = r.u0 + (t0 + xi * h) * r.du;
    let dq = h * r.du;
    let k_full = min(k1, n - 1u);
    var acc = vec4<f32>(0.0);
    var samples = 0u;
    var k = k0;
    var done = false;
    loop {
        if (k >= k_full) {
            break;
        }
        let p = q0 + f32(k) * dq;
        var c: vec4<f32>;
        var a: f32;
        if (pre) {
            c = classify_pre(p);
            a = seg_alpha(c.a, h);
        } else {
            // Post-classified: the table's opacities are already corrected for a full step
            // h (RenderContext::corrected_tf_texture).
            c = classify(sample3(p));
            a = c.a;
        }
        var rgb = c.rgb;
        if (SHADING && a > 0.0) {
            let t = t0 + (f32(k) + xi) * h;
            rgb = shade_at(rgb, p, r.p0 + t * r.dir);
        }
        acc = under(acc, vec4<f32>(rgb * a, a));
        k += 1u;
        if (acc.a >= et) {
            done = true;
            break;
        }
    }
    samples = k - k0;
    if (!done && k1 == n && k0 < n) {
        // The last segment, cut at t1: only its opacity rescales, 1 − (1 − α_h)^(len/h).
        let ts = t0 + f32(n - 1u) * h;
        let len = t1 - ts;
        let t = ts + xi * len;
        let p = r.u0 + t * r.du;
        var c: vec4<f32>;
        var a: f32;
        if (pre) {
            c = classify_pre(p);
            a = seg_alpha(c.a, len);
        } else {
            c = classify(sample3(p));
            a = c.a;
            if (len < h * 0.999999) {
                a = step_alpha(c.a, len / h);
            }
        }
        var rgb = c.rgb;
        if (SHADING && a > 0.0) {
            rgb = shade_at(rgb, p, r.p0 + t * r.dir);
        }
        acc = under(acc, vec4<f32>(rgb * a, a));
        samples += 1u;
    }
    return Result(acc, samples, true);
}

// Segments closer to the pre-integration table's diagonal than this many cells are integrated
// from the transfer function (preint_table_part).
const PREINT_NEAR: f32 = 2.0;
// Sub-steps per table cell there.
const PREINT_SUB: f32 = 4.0;

// The pre-integration table at normalised (front, back), bilinear, in the shader.
fn preint_lookup(sf: f32, sb: f32) -> vec4<f32> {
    let n = i32(textureDimensions(preint).x);
    let pf = clamp(sf, 0.0, 1.0) * f32(n - 1);
    let pb = clamp(sb, 0.0, 1.0) * f32(n - 1);
    let i = min(i32(floor(pf)), n - 2);
    let j = min(i32(floor(pb)), n - 2);
    let fx = pf - f32(i);
    let fy = pb - f32(j);
    let a = textureLoad(preint, vec2<i32>(i, j), 0);
    let b = textureLoad(preint, vec2<i32>(i + 1, j), 0);
    let c = textureLoad(preint, vec2<i32>(i, j + 1), 0);
    let d = textureLoad(preint, vec2<i32>(i + 1, j + 1), 0);
    return mix(mix(a, b, fx), mix(c, d, fx), fy);
}

// Normalised position of v in the transfer function's range, not clamped (NaN: 0; a
// degenerate range: 0 or 1, as normalize_value).
fn normalize_unclamped(v: f32, range: vec4<f32>) -> f32 {
    if (is_nan_f(v)) {
        return 0.0;
    }
    if (range.y > 0.0) {
        return (v - range.x) * range.y;
    }
    return select(0.0, 1.0, v > range.z + abs(range.z) * DEGENERATE_STEP_TOL);
}

// The table's segment for normalised values sf → sb within [0, 1], of world length len ≤ h:
// a segment shorter than the step rescales the table's opacity to its length,
// 1 − (1 − α)^(len/h), and its colour in proportion.
fn preint_table_part(sf: f32, sb: f32, len: f32) -> vec4<f32> {
    let h = u.steps.x;
    // A segment within PREINT_NEAR cells of the table's diagonal is read from the transfer
    // function itself (its 4096-entry table), in PREINT_SUB sub-steps per cell it spans
    // (post-classification over the segment, the midpoint rule in value): bilinear reads
    // between entries that miss or span an opacity peak narrower than a cell had made finer
    // steps worse (review40: a tent 0.003 of the range wide, 30 % too dark at step 1/16).
    // Longer segments are the table's: there a cell is a small part of what they integrate.
    let cells = abs(sb - sf) * f32(i32(textureDimensions(preint).x) - 1);
    if (cells < PREINT_NEAR) {
        let m = u32(clamp(ceil(cells * PREINT_SUB), 1.0, PREINT_NEAR * PREINT_SUB));
        let sl = len / f32(m);
        var acc = vec4<f32>(0.0);
        for (var k = 0u; k < m; k++) {
            let c = tf_at(mix(sf, sb, (f32(k) + 0.5) / f32(m)));
            let a = seg_alpha(c.a, sl);
            acc = compose(acc, vec4<f32>(c.rgb * a, a));
        }
        return acc;
    }
    var seg = preint_at(sf, sb);
    if (len < h * 0.999999) {
        let a = clamp(seg.a, 0.0, 1.0);
        var ar = 0.0;
        if (a >= 1.0) {
            ar = select(0.0, 1.0, len > 0.0);
        } else {
            ar = 1.0 - exp2(log2(1.0 - a) * len / h);
        }
        let scale = select(len / h, ar / max(a, 1e-30), a > 1e-7);
        seg = vec4<f32>(seg.rgb * scale, ar);
    }
    return seg;
}

// A segment along which the normalised value runs linearly from sf to sb (not clamped) over
// world length len, premultiplied: cut where it crosses the range's ends, the part inside
// from the table, the parts beyond at the transfer function's end value (constant there,
// exact: 1 − (1 − a)^(len/unit_length)), composited in ray order. Clamping both ends before
// the lookup had integrated a segment 0.8 → 2.0 as 0.8 → 1.0 and lost what lay above a
// narrow Fixed range (a CT window).
fn preint_segment(sf: f32, sb: f32, len: f32) -> vec4<f32> {
    let inside0 = sf >= 0.0 && sf <= 1.0;
    let inside1 = sb >= 0.0 && sb <= 1.0;
    if (inside0 && inside1) {
        return preint_table_part(sf, sb, len);
    }
    let d = sb - sf;
    // Fractions of the segment where it crosses 0 and 1, in ray order.
    var c0 = 2.0;
    var c1 = 2.0;
    if (d != 0.0) {
        c0 = clamp((0.0 - sf) / d, 0.0, 1.0);
        c1 = clamp((1.0 - sf) / d, 0.0, 1.0);
    }
    let fa = min(c0, c1);
    let fb = max(c0, c1);
    var cuts = array<f32, 4>(0.0, min(fa, 1.0), min(fb, 1.0), 1.0);
    var acc = vec4<f32>(0.0);
    for (var i = 0; i < 3; i++) {
        let f0 = cuts[i];
        let f1 = cuts[i + 1];
        if (f1 <= f0) {
            continue;
        }
        let va = sf + d * f0;
        let vb = sf + d * f1;
        let mid = 0.5 * (va + vb);
        let plen = len * (f1 - f0);
        var piece: vec4<f32>;
        if (mid < 0.0 || mid > 1.0) {
            let c = tf_at(select(0.0, 1.0, mid > 1.0));
            let a = seg_alpha(c.a, plen);
            piece = vec4<f32>(c.rgb * a, a);
        } else {
            piece = preint_table_part(clamp(va, 0.0, 1.0), clamp(vb, 0.0, 1.0), plen);
        }
        acc = compose(acc, piece);
    }
    return acc;
}

// Emission–absorption, pre-integrated: segments between consecutive samples (boundaries
// t0, t0 + off, t0 + off + h, …, t1 with off = h, or (1 − xi)·h with jitter); a segment
// shorter than h (the first with jitter, the last) rescales the table's opacity to its length.
fn ea_preint(r: Ray, t0: f32, t1: f32, xi: f32) -> Result {
    let h = u.steps.x;
    let off = select(h, (1.0 - xi) * h, JITTER);
    let shading = SHADING;
    let et = u.box_hi.w;
    var acc = vec4<f32>(0.0);
    // Boundary j ≥ 1 lies at t0 + off + (j − 1)·h; ts is boundary j.
    var j = 0u;
    var ts = t0;
    var t_end = t1;
    if (SKIPPING) {
        // Empty-space skipping as a clip (see skip_clip): drop the leading segments that lie
        // in the first block when it is fully transparent (up to the last boundary before
        // its exit) ... A segment that crosses into the next block is integrated as usual
        // (its values run between the two blocks' ranges, where the transfer function may
        // be opaque), so the clip stops there: it removes less than post-classification's
        // (which drops whole runs of blocks), and interior empty blocks are integrated.
        for (var guard = 0u; guard < MAX_STEPS && ts < t1; guard++) {
            let b = block_of(r.u0 + ts * r.du);
            if (!block_empty(b)) {
                break;
            }
            let te = block_exit(r, b);
            let jl = u32(clamp(floor((te - t0 - off) / h) + 1.0, 0.0, f32(MAX_STEPS)));
            if (jl <= j) {
                break;
            }
            j = jl;
            ts = min(t0 + off + f32(j - 1u) * h, t1);
        }
        // ... and the trailing ones in the last block (from the first boundary after its
        // entry).
        for (var guard = 0u; guard < MAX_STEPS && t_end > ts; guard++) {
            let b = block_of(r.u0 + t_end * r.du);
            if (!block_empty(b)) {
                break;
            }
            let tb = block_entry(r, b);
            let jb = u32(clamp(ceil((tb - t0 - off) / h) + 1.0, 0.0, f32(MAX_STEPS)));
            var e = ts;
            if (jb > j) {
                e = max(min(t0 + off + f32(jb - 1u) * h, t1), ts);
            }
            if (e >= t_end) {
                break;
            }
            t_end = e;
        }
        if (ts >= t_end) {
            return Result(acc, 0u, true);
        }
    }
    var sf = normalize_unclamped(sample_at(r, ts), u.range);
    var samples = 1u;
    for (var guard = 0u; guard < MAX_STEPS; guard++) {
        if (ts >= t_end) {
            break;
        }
        let te = min(t0 + off + f32(j) * h, t1);
        let len = te - ts;
        let sb = normalize_unclamped(sample_at(r, te), u.range);
        samples += 1u;
        let seg = preint_segment(sf, sb, len);
        if (seg.a > 0.0) {
            var rgb = seg.rgb;
            if (shading) {
                let tm = 0.5 * (ts + te);
                let base = rgb / seg.a;
                rgb = shade_at(base, r.u0 + tm * r.du, r.p0 + tm * r.dir) * seg.a;
            }
            acc = under(acc, vec4<f32>(rgb, seg.a));
            if (acc.a >= et) {
                break;
            }
        }
        sf = sb;
        ts = te;
        j += 1u;
    }
    return Result(acc, samples, true);
}

// A segment of length len between two classified samples (trapezoid on κ and κ·c). An
// opaque sample (a ≥ 1: κ = ∞) makes the segment opaque at any length, with that sample's
// colour (the front one's if both are); the clamp of 1 − a to 1e-30 had left a finite κ,
// half transparent at unit_length 100.
fn trap(ca: vec4<f32>, cb: vec4<f32>, len: f32) -> vec4<f32> {
    if ((ca.a >= 1.0 || cb.a >= 1.0) && len > 0.0) {
        return vec4<f32>(select(cb.rgb, ca.rgb, ca.a >= 1.0), 1.0);
    }
    let ka = -log2(max(1.0 - min(ca.a, 1.0), 1e-30));
    let kb = -log2(max(1.0 - min(cb.a, 1.0), 1e-30));
    let k = 0.5 * (ka + kb);
    let a = 1.0 - exp2(-k * len * u.spacing.w);
    var c = 0.5 * (ca.rgb + cb.rgb);
    if (k > 0.0) {
        c = (ka * ca.rgb + kb * cb.rgb) / (ka + kb);
    }
    return vec4<f32>(c * a, a);
}

fn compose(front: vec4<f32>, back: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(front.rgb + (1.0 - front.a) * back.rgb, front.a + (1.0 - front.a) * back.a);
}

// Emission–absorption, adaptive step doubling: each interval is integrated whole and as two
// halves; the difference (weighted by the transmittance so far) is the local error estimate.
// Intervals over tolerance·len/L are halved (down to h/16); intervals well under it are
// accepted and the next one doubled (up to 2·h: a feature thinner than the interval that
// neither its ends nor its midpoint see is missed, so the stride stays bounded).
// Post-classified (PreIntegrated and Pre fall back to it here), shaded with `shading`.
// A classified sample at ray t, shaded with `shading` (its opacity is not shaded).
fn classify_at(r: Ray, t: f32) -> vec4<f32> {
    let p = r.u0 + t * r.du;
    var c = classify(sample3(p));
    if (SHADING && c.a > 0.0) {
        c = vec4<f32>(shade_at(c.rgb, p, r.p0 + t * r.dir), c.a);
    }
    return c;
}

fn ea_adaptive(r: Ray, t0: f32, t1: f32) -> Result {
    let h0 = u.steps.x;
    let total = max(t1 - t0, 1e-30);
    let tol = u.steps.y;
    let et = u.box_hi.w;
    var h = h0;
    var acc = vec4<f32>(0.0);
    var t = t0;
    var ca = classify_at(r, t0);
    var samples = 1u;
    var have_b = false;
    var cb = vec4<f32>(0.0);
    for (var guard = 0u; guard < MAX_STEPS; guard++) {
        if (t >= t1) {
            break;
        }
        let len = min(h, t1 - t);
        if (!have_b) {
            cb = classify_at(r, t + len);
            samples += 1u;
        }
        let cm = classify_at(r, t + 0.5 * len);
        samples += 1u;
        let whole = trap(ca, cb, len);
        let halves = compose(trap(ca, cm, 0.5 * len), trap(cm, cb, 0.5 * len));
        let d = abs(whole - halves);
        let err = (1.0 - acc.a) * max(max(d.r, d.g), max(d.b, d.a));
        let budget = tol * len / total;
        if (err > budget && len > h0 / 16.0) {
            h = 0.5 * len;
            cb = cm;
            have_b = true;
            continue;
        }
        acc = under(acc, halves);
        if (acc.a >= et) {
            break;
        }
        t += len;
        ca = cb;
        have_b = false;
        if (err < 0.25 * budget) {
            h = min(2.0 * len, 2.0 * h0);
        }
    }
    return Result(acc, samples, true);
}

// MIP (1), MinIP (2): the extreme of v over the segment. Samples where the ray crosses a
// plane of voxel centres of any index axis (at those points the trilinear reconstruction is
// the bilinear one of that plane's voxels, so a ray straight through a voxel samples it
// exactly, and a feature one voxel thin is never stepped over), and never further apart than
// the step h; NaN samples ignored; the best one then refined by a pattern search halving its
// step from half the largest gap between samples. At most about 1 + √3 samples per voxel
// length; an axis-aligned ray at step 1 samples each voxel centre once.
fn extreme(r: Ray, t0: f32, t1: f32) -> Result {
    let h = u.steps.x;
    let sgn = select(-1.0, 1.0, MODE == 1u);
    // The next plane (integer index) ahead of the entry on each axis, and the t of it.
    var plane = vec3<f32>(0.0);
    var tn = vec3<f32>(BIG);
    var gap = h;
    for (var a = 0; a < 3; a++) {
        let d = r.du[a];
        if (abs(d) > 1e-20) {
            let ua = r.u0[a] + t0 * d;
            plane[a] = select(ceil(ua) - 1.0, floor(ua) + 1.0, d > 0.0);
            tn[a] = (plane[a] - r.u0[a]) / d;
            gap = min(gap, 1.0 / abs(d));
        }
    }
    var best = -BIG;
    var t_best = t0;
    var samples = 0u;
    var t = t0;
    for (var guard = 0u; guard < MAX_STEPS; guard++) {
        let w = sample_at(r, t);
        samples += 1u;
        if (!is_nan_f(w) && sgn * w > best) {
            best = sgn * w;
            t_best = t;
        }
        if (t >= t1) {
            break;
        }
        let tc = min(min(tn.x, tn.y), tn.z);
        var tnext = min(min(tc, t + h), t1);
        // Guard against a plane crossing not ahead of t (rounding): always move on.
        tnext = max(tnext, t + 1e-6 * h);
        for (var a = 0; a < 3; a++) {
            if (tn[a] <= tnext) {
                let d = r.du[a];
                plane[a] += select(-1.0, 1.0, d > 0.0);
                tn[a] = (plane[a] - r.u0[a]) / d;
            }
        }
        t = min(tnext, t1);
    }
    if (best <= -BIG) {
        return Result(vec4<f32>(0.0), samples, false);
    }
    var d = 0.5 * gap;
    for (var i = 0; i < 6; i++) {
        for (var side = -1.0; side <= 1.0; side += 2.0) {
            let ts = clamp(t_best + side * d, t0, t1);
            let w = sample_at(r, ts);
            samples += 1u;
            if (!is_nan_f(w) && sgn * w > best) {
                best = sgn * w;
                t_best = ts;
            }
        }
        d *= 0.5;
    }
    let c = classify(sgn * best);
    let a = clamp(c.a, 0.0, 1.0);
    return Result(vec4<f32>(c.rgb * a, a), samples, true);
}

// Average (3): the mean of v over the segment from fixed-step samples (midpoints, or
// jittered), NaN samples ignored, composited α(v)·c(v) + (1 − α(v))·behind. The mean is taken
// of v − (range min), not of v: a sum of values far from 0 (1e6 + [0, 1]) lost the range's
// width to f32 rounding, and a constant field at a range of no width read above it (the top
// colour, where MIP shows the bottom).
fn average(r: Ray, t0: f32, t1: f32, xi: f32) -> Result {
    let h = u.steps.x;
    let n = min(u32(ceil((t1 - t0) / h)), MAX_STEPS);
    var sum = 0.0;
    var weight = 0.0;
    var samples = 0u;
    for (var k = 0u; k < n; k++) {
        let ts = t0 + f32(k) * h;
        let len = min(ts + h, t1) - ts;
        let v = sample_at(r, ts + xi * len);
        samples += 1u;
        if (is_nan_f(v)) {
            continue;
        }
        sum += (v - u.range.x) * len;
        weight += len;
    }
    if (!(weight > 0.0)) {
        return Result(vec4<f32>(0.0), samples, false);
    }
    let m = sum / weight;
    // As normalize_value of the mean: a range of no width is one end or the other.
    let t = select(select(0.0, 1.0, m > 0.0), m * u.range.y, u.range.y > 0.0);
    let c = tf_at(clamp(t, 0.0, 1.0));
    let a = clamp(c.a, 0.0, 1.0);
    return Result(vec4<f32>(c.rgb * a, a), samples, true);
}

// The isosurface's side of a value, with marching cubes' tie rule (modules/surface/mc.rs):
// above when v ≥ iso for an isovalue with a clear sign bit (+0.0 and positive ones), v > iso
// for one with the sign bit set, so a voxel equal to the isovalue lies on one side and a
// region at exactly the isovalue has no surface (the mesh of the same field has none there).
fn above(v: f32, iso: f32) -> bool {
    return select(v >= iso, v > iso, (bitcast<u32>(iso) & 0x80000000u) != 0u);
}

// First hit of f = iso: samples at t0 + k·h (and t1); the first non-NaN sample on the other
// side of the isovalue (tie rule: `above`) than the first non-NaN one brackets the hit,
// refined by 12 bisections. NaN samples belong to neither side.
fn isosurface(r: Ray, t0: f32, t1: f32) -> Result {
    let h = u.steps.x;
    let iso = u.max_index.w;
    let n = min(u32(ceil((t1 - t0) / h)), MAX_STEPS);
    var samples = 0u;
    var started = false;
    var s0 = false;
    var ta = t0;
    var tb = t0;
    var found = false;
    for (var k = 0u; k <= n && !found; k++) {
        let t = min(t0 + f32(k) * h, t1);
        let v = sample_at(r, t);
        samples += 1u;
        if (is_nan_f(v)) {
            continue;
        }
        let s = above(v, iso);
        if (!started) {
            started = true;
            s0 = s;
            ta = t;
        } else if (s != s0) {
            tb = t;
            found = true;
        } else {
            ta = t;
        }
    }
    if (!found) {
        return Result(vec4<f32>(0.0), samples, false);
    }
    for (var i = 0; i < 12; i++) {
        let tm = 0.5 * (ta + tb);
        let v = sample_at(r, tm);
        samples += 1u;
        // A NaN between the brackets counts as the start's side: the hit is the crossing
        // nearest the bracket's far (finite, other-side) end.
        if (is_nan_f(v) || above(v, iso) == s0) {
            ta = tm;
        } else {
            tb = tm;
        }
    }
    let t = 0.5 * (ta + tb);
    var rgb = lut_lookup(tf, normalize_value(iso, u.range)).rgb;
    if (SHADING) {
        rgb = shade_at(rgb, r.u0 + t * r.du, r.p0 + t * r.dir);
    }
    return Result(vec4<f32>(rgb, 1.0), samples, true);
}

fn finite4(x: vec4<f32>) -> vec4<f32> {
    // No NaN or Inf reaches the image.
    let ok = vec4<bool>(is_finite_f(x.x), is_finite_f(x.y), is_finite_f(x.z), is_finite_f(x.w));
    return clamp(select(vec4<f32>(0.0), x, ok), vec4<f32>(0.0), vec4<f32>(1.0));
}

@fragment
fn fs_main(in: VsOut) -> FsOut {
    let px = vec2<u32>(in.clip.xy);
    let ndc = vec2<f32>(2.0 * in.clip.x / u.steps.z - 1.0, 1.0 - 2.0 * in.clip.y / u.steps.w);
    var r: Ray;
    r.p0 = unproject(ndc, 0.0);
    r.dir = unit_vec(unproject(ndc, 1.0) - r.p0);
    r.u0 = to_index(r.p0);
    r.du = to_index_dir(r.dir);
    var t_far = BIG;
    let d = textureLoad(depth, vec2<i32>(px), 0);
    if (d < 1.0) {
        t_far = dot(unproject(ndc, d) - r.p0, r.dir);
    }
    let box = slab(r, u.box_lo.xyz, u.box_hi.xyz);
    let t0 = max(box.x, 0.0);
    let t1 = min(box.y, t_far);
    var out: FsOut;
    var res = Result(vec4<f32>(0.0), 0u, false);
    if (t1 > t0) {
        var xi = 0.5;
        if (JITTER) {
            xi = hash(px);
        }
        let mode = MODE;
        if (mode == 0u) {
            if (ADAPTIVE) {
                res = ea_adaptive(r, t0, t1);
            } else if (CLASSIFICATION == 2u) {
                res = ea_preint(r, t0, t1, xi);
            } else {
                res = ea_fixed(r, t0, t1, xi);
            }
        } else if (mode == 4u) {
            res = isosurface(r, t0, t1);
        } else if (mode == 3u) {
            res = average(r, t0, t1, xi);
        } else {
            res = extreme(r, t0, t1);
        }
    }
    out.color = finite4(res.color);
    COUNT_WRITE
    return out;
}
