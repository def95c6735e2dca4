//! CPU reference renderer: the ground truth GPU images are compared with.
//!
//! It draws the same scene as [`super::render_scene`] with the same camera, in f64: slices by
//! casting one ray per pixel centre and intersecting the plane exactly (trilinear sampling
//! in f64 via [`ScalarField::sample_trilinear`], then the same LUT lookup); meshes with a
//! z-buffered rasteriser using perspective-correct barycentrics and the shader's lighting
//! formula. Differences to the GPU are f32 rounding (≤ 1/255 per channel inside surfaces)
//! and the rasterisation rule at silhouettes.

use std::sync::Arc;

use glam::{DVec3, DVec4};

use super::camera::{CameraParams, Projection};
use super::viewer::scene_bounds;
use crate::data::{
    Image, Interpolation, Renderable, ScalarField, SliceRenderable, SurfaceColoring,
    SurfaceRenderable,
};

fn to_u8(c: f64) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Renders the scene on the CPU, quantised to 8 bits per channel as the GPU's target is.
pub fn render_reference(
    items: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
) -> Image {
    let rgb = render_reference_rgb(items, camera, width, height, background);
    Image {
        width,
        height,
        pixels: rgb
            .iter()
            .map(|c| [to_u8(c[0]), to_u8(c[1]), to_u8(c[2]), 255])
            .collect(),
    }
}

/// Renders the scene on the CPU in f64: linear RGB 0 – 1 per pixel, rows top to bottom (the
/// image is opaque). Opaque items first with a depth buffer, then every volume composited
/// over them ([`super::volume_reference`]).
pub fn render_reference_rgb(
    items: &[Arc<Renderable>],
    camera: &CameraParams,
    width: u32,
    height: u32,
    background: [f32; 3],
) -> Vec<[f64; 3]> {
    let cam = camera.resolve(scene_bounds(items), width as f64 / height as f64);
    let bg = background.map(|c| c as f64);
    let mut canvas = Canvas {
        width,
        height,
        color: vec![bg; (width * height) as usize],
        depth: vec![f64::INFINITY; (width * height) as usize],
    };
    let vp = cam.view_proj();
    let mut volumes = Vec::new();
    let layers = super::viewer::coplanar_layers(items);
    for (item, &layer) in items.iter().zip(&layers) {
        match item.as_ref() {
            Renderable::Slice(s) => {
                // The renderer's offset toward the eye of a later slice in an earlier one's
                // plane (coplanar overlays).
                let bias = layer as f64 * super::viewer::SLICE_LAYER_DEPTH as f64;
                for y in 0..height {
                    for x in 0..width {
                        let (o, d) = cam.pixel_ray(x as f64, y as f64, width, height);
                        if let Some((z, rgb)) = slice_hit(s, o, d, &vp) {
                            let z = z - bias;
                            let i = (y * width + x) as usize;
                            if z < canvas.depth[i] {
                                canvas.depth[i] = z;
                                canvas.color[i] = rgb;
                            }
                        }
                    }
                }
            }
            Renderable::Surface(s) => raster_surface(s, &cam, &mut canvas),
            Renderable::Volume(v) => volumes.push(v),
        }
    }
    if !volumes.is_empty() {
        super::volume_reference::composite_volumes(&volumes, &cam, &mut canvas);
    }
    canvas.color
}

/// The reference's frame: f64 colour and NDC depth (∞ where nothing opaque was drawn).
pub(crate) struct Canvas {
    pub width: u32,
    pub height: u32,
    pub color: Vec<[f64; 3]>,
    pub depth: Vec<f64>,
}

fn slice_hit(s: &SliceRenderable, o: DVec3, d: DVec3, vp: &glam::DMat4) -> Option<(f64, [f64; 3])> {
    let a = DVec3::from(s.a);
    let (v1, v2) = (DVec3::from(s.v1), DVec3::from(s.v2));
    let n = v1.cross(v2);
    let denom = n.dot(d);
    if denom.abs() < 1e-12 {
        return None;
    }
    let t = n.dot(a - o) / denom;
    let p = o + d * t;
    // Solve p − a = λ v1 + μ v2 in the plane.
    let r = p - a;
    let (g11, g12, g22) = (v1.dot(v1), v1.dot(v2), v2.dot(v2));
    let det = g11 * g22 - g12 * g12;
    let (r1, r2) = (r.dot(v1), r.dot(v2));
    let lam = (r1 * g22 - r2 * g12) / det;
    let mu = (r2 * g11 - r1 * g12) / det;
    if !(0.0..=1.0).contains(&lam) || !(0.0..=1.0).contains(&mu) {
        return None;
    }
    let v = sample_domain(&s.field, p, s.interpolation)?;
    // The shader compares in f32; NaN is not drawn where a threshold is set.
    if s.transparent_below
        .is_some_and(|t| v.is_nan() || (v as f32) < t as f32)
    {
        return None;
    }
    let c = s.colormap.sample(v);
    let clip = *vp * DVec4::new(p.x, p.y, p.z, 1.0);
    let z = clip.z / clip.w;
    if !(0.0..=1.0).contains(&z) {
        return None;
    }
    Some((z, [c[0] as f64, c[1] as f64, c[2] as f64]))
}

/// Trilinear (or nearest) sample with the shader's domain tolerance (1e-3 voxel).
fn sample_domain(f: &ScalarField, p: DVec3, interpolation: Interpolation) -> Option<f64> {
    let u = f.index_of_world(p.to_array());
    let dims = f.dims();
    for a in 0..3 {
        if u[a] < -1e-3 || u[a] > (dims[a] - 1) as f64 + 1e-3 {
            return None;
        }
    }
    let clamped = [0, 1, 2].map(|a| u[a].clamp(0.0, (dims[a] - 1) as f64));
    match interpolation {
        Interpolation::Linear => f.sample_index(clamped),
        Interpolation::Nearest => {
            // As the shader: within 1e-4 voxel of halfway goes to the higher index.
            let i = clamped.map(|x| (x + 0.5 + 1e-4).floor() as usize);
            let i = [0, 1, 2].map(|a| i[a].min(dims[a] - 1));
            Some(f.value(i[0], i[1], i[2]))
        }
    }
}

/// The mesh shader's lighting, in f64.
pub fn shade(base: [f64; 3], n: DVec3, l: DVec3, two_sided: bool) -> [f64; 3] {
    let mut n = n;
    if two_sided && n.dot(l) < 0.0 {
        n = -n;
    }
    let diffuse = n.dot(l).max(0.0);
    let spec = n.dot(l).max(0.0).powf(32.0);
    base.map(|b| (b * (0.25 + 0.65 * diffuse) + 0.25 * spec).clamp(0.0, 1.0))
}

fn raster_surface(s: &SurfaceRenderable, cam: &super::camera::Camera, img: &mut Canvas) {
    let (w, h) = (img.width as f64, img.height as f64);
    let vp = cam.view_proj();
    let mesh = &s.mesh;
    let view_dir = cam
        .view
        .inverse()
        .transform_vector3(DVec3::NEG_Z)
        .normalize();
    // Project every vertex once: screen x, y (pixels), NDC z, 1/w.
    let proj: Vec<(f64, f64, f64, f64)> = mesh
        .positions
        .iter()
        .map(|p| {
            let c = vp * DVec4::new(p[0] as f64, p[1] as f64, p[2] as f64, 1.0);
            let iw = 1.0 / c.w;
            (
                (c.x * iw + 1.0) * 0.5 * w,
                (1.0 - c.y * iw) * 0.5 * h,
                c.z * iw,
                iw,
            )
        })
        .collect();
    let pos = |i: u32| {
        let p = mesh.positions[i as usize];
        DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    };
    for t in mesh.triangles() {
        let [a, b, c] = t.map(|i| proj[i as usize]);
        if [a, b, c].iter().any(|v| v.3 <= 0.0) {
            continue; // behind the eye (the GPU clips; scenes here never straddle the eye)
        }
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        if area.abs() < 1e-12 {
            continue;
        }
        let face = (pos(t[1]) - pos(t[0]))
            .cross(pos(t[2]) - pos(t[0]))
            .normalize_or_zero();
        let x0 = a.0.min(b.0).min(c.0).floor().max(0.0) as u32;
        let x1 = (a.0.max(b.0).max(c.0).ceil().min(w) as u32).min(img.width);
        let y0 = a.1.min(b.1).min(c.1).floor().max(0.0) as u32;
        let y1 = (a.1.max(b.1).max(c.1).ceil().min(h) as u32).min(img.height);
        for y in y0..y1 {
            for x in x0..x1 {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let e = |p: (f64, f64, f64, f64), q: (f64, f64, f64, f64)| {
                    (q.0 - p.0) * (py - p.1) - (q.1 - p.1) * (px - p.0)
                };
                let (w0, w1, w2) = (e(b, c) / area, e(c, a) / area, e(a, b) / area);
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * a.2 + w1 * b.2 + w2 * c.2;
                let i = (y * img.width + x) as usize;
                if !(0.0..=1.0).contains(&z) || z >= img.depth[i] {
                    continue;
                }
                // Perspective-correct attribute weights.
                let (p0, p1, p2) = (w0 * a.3, w1 * b.3, w2 * c.3);
                let sum = p0 + p1 + p2;
                let (p0, p1, p2) = (p0 / sum, p1 / sum, p2 / sum);
                let world = pos(t[0]) * p0 + pos(t[1]) * p1 + pos(t[2]) * p2;
                let attr_n = |k: u32| {
                    mesh.normals.get(k as usize).map_or(DVec3::ZERO, |n| {
                        DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64)
                    })
                };
                let n = attr_n(t[0]) * p0 + attr_n(t[1]) * p1 + attr_n(t[2]) * p2;
                let n = if n.length() > 0.0 {
                    n.normalize()
                } else {
                    face
                };
                let l = match cam.projection {
                    Projection::Perspective => (cam.eye - world).normalize(),
                    Projection::Orthographic => -view_dir,
                };
                let base = match &s.coloring {
                    SurfaceColoring::Solid(c) => c.map(|v| v as f64),
                    SurfaceColoring::Mapped(tf) => {
                        let sc = mesh.scalars.as_ref().map_or(0.0, |sc| {
                            sc[t[0] as usize] as f64 * p0
                                + sc[t[1] as usize] as f64 * p1
                                + sc[t[2] as usize] as f64 * p2
                        });
                        let c = tf.sample(sc);
                        [c[0] as f64, c[1] as f64, c[2] as f64]
                    }
                };
                let rgb = shade(base, n, l, s.two_sided);
                img.depth[i] = z;
                img.color[i] = rgb;
            }
        }
    }
}
