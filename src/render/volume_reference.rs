//! CPU f64 reference for direct volume rendering: the ground truth every GPU volume image
//! (raycaster, texture slicing) is measured against.
//!
//! It evaluates the models stated on [`VolumeMode`] with the field's trilinear reconstruction
//! ([`ScalarField::sample_index`]) and the transfer function's **exact control points**
//! ([`TransferFunction::eval_exact`], never the baked LUT), and shares no code with the shaders.
//!
//! - Emission–absorption (Max 1995, "Optical models for direct volume rendering"; thesis
//!   eq. 3.7): `I = ∫ T(s) κ(s) c(s) ds + T(L)·behind`. The ray is cut into pieces of a
//!   quarter voxel, each refined by bisection (up to 2⁻¹⁰ voxel) wherever the classified
//!   integrand varies by more than a small tolerance across it (sharp transfer functions,
//!   step edges); each accepted piece is integrated with Simpson's rule on the optical depth
//!   and an extinction-weighted colour, and the transmittance is updated exactly
//!   (`T ← T·e^{−τ}`). All volumes of this mode in a scene are integrated **together** along
//!   the ray (extinctions add, emissions add), which is exact for overlapping volumes too.
//! - MIP / MinIP: dense samples (⅛ voxel), then a golden-section refinement around the best.
//! - Average: Simpson's rule on ⅛-voxel pieces, NaN pieces excluded from the length.
//! - Isosurface: ⅛-voxel scan for the first sample on the other side of the isovalue than the
//!   first one (marching cubes' tie rule: a region at exactly the isovalue has no surface),
//!   then 60 bisection steps; shaded
//!   with the mesh shader's formula ([`super::shade`]) on the reference gradient.
//!
//! Layers (the joint emission–absorption group and each other volume) are composited over the
//! opaque colour from back to front by where their segments start.

use glam::{DMat4, DVec3};
use rayon::prelude::*;

use super::camera::{Camera, Projection};
use super::reference::{shade, Canvas};
use crate::data::{ScalarField, TransferFunction, VolumeMode, VolumeRenderable};

/// Accuracy settings of the emission–absorption integration.
#[derive(Clone, Copy, Debug)]
struct Quality {
    /// Length of the unrefined pieces, in voxels of the finest spacing.
    base_voxels: f64,
    /// Bisection levels at most (2⁻⁸ of a base piece).
    max_depth: u32,
    /// A piece is split when its opacity varies by more than this across its three samples…
    tol_alpha: f64,
    /// …or its colour by more than this, weighted by its opacity.
    tol_color: f64,
}

const QUALITY: Quality = Quality {
    base_voxels: 0.5,
    max_depth: 9,
    tol_alpha: 2e-4,
    tol_color: 4e-4,
};
/// Dense-scan step of MIP, MinIP, Average and Isosurface, in voxels.
const SCAN_VOXELS: f64 = 0.125;

/// The ray parameter interval `[t_in, t_out]` in which the ray `o + t·d` lies inside the
/// field's box (the voxel-centre extent in index space; an axis of one voxel spans ±½), or
/// `None` when it misses.
pub fn reference_ray_segment(f: &ScalarField, o: DVec3, d: DVec3) -> Option<(f64, f64)> {
    let u0 = DVec3::from(f.index_of_world(o.to_array()));
    let u1 = DVec3::from(f.index_of_world((o + d).to_array()));
    let du = u1 - u0;
    let dims = f.dims();
    let (mut t_in, mut t_out) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        let (lo, hi) = if dims[a] == 1 {
            (-0.5, 0.5)
        } else {
            (0.0, (dims[a] - 1) as f64)
        };
        if du[a].abs() < 1e-300 {
            if u0[a] < lo || u0[a] > hi {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((lo - u0[a]) / du[a], (hi - u0[a]) / du[a]);
        t_in = t_in.max(ta.min(tb));
        t_out = t_out.min(ta.max(tb));
    }
    (t_in <= t_out).then_some((t_in, t_out))
}

/// A field prepared for fast f64 trilinear sampling: its voxels as f32 (exact for every
/// stored type: u8, u16 and i16 are integers below 2²⁴) and the world → index map as one
/// affine transform. Same reconstruction as [`ScalarField::sample_index`].
struct Grid<'a> {
    data: std::borrow::Cow<'a, [f32]>,
    dims: [usize; 3],
    spacing: [f64; 3],
    inv_dir: [[f64; 3]; 3],
    /// Index coordinates of `p`: `m · p + c`.
    m: glam::DMat3,
    c: DVec3,
}

impl<'a> Grid<'a> {
    fn new(f: &'a ScalarField) -> Self {
        use crate::data::Voxels;
        let data = match f.voxels() {
            Voxels::F32(v) => std::borrow::Cow::Borrowed(v.as_slice()),
            Voxels::U8(v) => v.iter().map(|&x| x as f32).collect(),
            Voxels::U16(v) => v.iter().map(|&x| x as f32).collect(),
            Voxels::I16(v) => v.iter().map(|&x| x as f32).collect(),
        };
        let o = DVec3::from(f.origin());
        let cols = [0, 1, 2].map(|j| {
            let mut e = [0.0; 3];
            e[j] = 1.0;
            DVec3::from(f.index_of_world((o + DVec3::from(e)).to_array()))
        });
        let m = glam::DMat3::from_cols(cols[0], cols[1], cols[2]);
        let c = DVec3::from(f.index_of_world([0.0; 3]));
        Grid {
            data,
            dims: f.dims(),
            spacing: f.spacing(),
            inv_dir: f.inv_direction(),
            m,
            c,
        }
    }

    #[inline]
    fn index(&self, p: DVec3) -> [f64; 3] {
        (self.m * p + self.c).to_array()
    }

    /// Trilinear value at continuous index `u`, clamped onto the domain.
    #[inline]
    fn at_index(&self, u: [f64; 3]) -> f64 {
        let d = self.dims;
        let mut b = [0usize; 3];
        let mut fr = [0.0; 3];
        let mut st = [0usize; 3];
        for a in 0..3 {
            let hi = (d[a] - 1) as f64;
            let x = if u[a].is_nan() {
                0.0
            } else {
                u[a].clamp(0.0, hi)
            };
            let bi = (x.floor() as usize).min(d[a].saturating_sub(2));
            b[a] = bi;
            fr[a] = if d[a] == 1 { 0.0 } else { x - bi as f64 };
            st[a] = usize::from(d[a] > 1);
        }
        let (sx, sy, sz) = (st[0], st[1] * d[0], st[2] * d[0] * d[1]);
        let i0 = b[0] + d[0] * (b[1] + d[1] * b[2]);
        let v = |o: usize| self.data[i0 + o] as f64;
        let (fx, fy, fz) = (fr[0], fr[1], fr[2]);
        let c00 = v(0) * (1.0 - fx) + v(sx) * fx;
        let c10 = v(sy) * (1.0 - fx) + v(sx + sy) * fx;
        let c01 = v(sz) * (1.0 - fx) + v(sx + sz) * fx;
        let c11 = v(sy + sz) * (1.0 - fx) + v(sx + sy + sz) * fx;
        let c0 = c00 * (1.0 - fy) + c10 * fy;
        let c1 = c01 * (1.0 - fy) + c11 * fy;
        c0 * (1.0 - fz) + c1 * fz
    }

    /// Trilinear value at a world point known to be inside the box (clamped onto it).
    #[inline]
    fn sample(&self, p: DVec3) -> f64 {
        self.at_index(self.index(p))
    }

    fn gradient(&self, p: DVec3, span: f64) -> Option<DVec3> {
        gradient_at(
            self.dims,
            self.spacing,
            self.inv_dir,
            self.index(p),
            |u| self.at_index(u),
            span,
        )
    }
}

/// The world-space gradient used for shading: central differences of the trilinear
/// reconstruction at ±1 voxel along each index axis (positions clamped to the domain, divided
/// by the actual distance), mapped to world by `D⁻ᵀ`. `None` where it vanishes:
/// `|∇f|·min(spacing) < 1e-6 · span` (`span` = the transfer function's range width, or 1 for
/// a degenerate range), and where a difference is not finite; those points are unshaded.
pub fn reference_gradient(f: &ScalarField, p: DVec3, span: f64) -> Option<DVec3> {
    gradient_at(
        f.dims(),
        f.spacing(),
        f.inv_direction(),
        f.index_of_world(p.to_array()),
        |u| f.sample_index(u).unwrap_or(f64::NAN),
        span,
    )
}

fn gradient_at(
    dims: [usize; 3],
    sp: [f64; 3],
    inv: [[f64; 3]; 3],
    u: [f64; 3],
    sample_index: impl Fn([f64; 3]) -> f64,
    span: f64,
) -> Option<DVec3> {
    let mut g = [0.0; 3];
    for a in 0..3 {
        let hi = (dims[a] - 1) as f64;
        if hi == 0.0 {
            continue;
        }
        let c = u[a].clamp(0.0, hi);
        let (lo_u, hi_u) = ((c - 1.0).max(0.0), (c + 1.0).min(hi));
        let at = |x: f64| {
            let mut q = [0, 1, 2].map(|b| u[b].clamp(0.0, (dims[b] - 1) as f64));
            q[a] = x;
            sample_index(q)
        };
        g[a] = (at(hi_u) - at(lo_u)) / ((hi_u - lo_u) * sp[a]);
    }
    let world = DVec3::new(
        (0..3).map(|a| g[a] * inv[a][0]).sum(),
        (0..3).map(|a| g[a] * inv[a][1]).sum(),
        (0..3).map(|a| g[a] * inv[a][2]).sum(),
    );
    let min_sp = sp.iter().copied().fold(f64::INFINITY, f64::min);
    let span = if span > 0.0 { span } else { 1.0 };
    (world.is_finite() && world.length() * min_sp >= 1e-6 * span).then_some(world)
}

fn min_spacing(f: &ScalarField) -> f64 {
    f.spacing().iter().copied().fold(f64::INFINITY, f64::min)
}

fn tf_span(tf: &TransferFunction) -> f64 {
    let (lo, hi) = tf.range();
    hi - lo
}

/// Per-pixel ray, the opaque distance, and the light direction rule of the mesh shader.
struct RayCtx {
    o: DVec3,
    d: DVec3,
    eye: DVec3,
    projection: Projection,
    view_dir: DVec3,
}

impl RayCtx {
    fn light(&self, p: DVec3) -> DVec3 {
        match self.projection {
            Projection::Perspective => (self.eye - p).normalize(),
            Projection::Orthographic => -self.view_dir,
        }
    }
}

/// One volume's clipped segment on the current ray.
struct Seg<'a> {
    v: &'a VolumeRenderable,
    g: &'a Grid<'a>,
    t0: f64,
    t1: f64,
}

/// Classified sample of the emission–absorption group at `t`: extinction (∞ for opacity 1)
/// and the extinction-weighted colour.
fn classify(segs: &[Seg], ray: &RayCtx, t: f64) -> (f64, [f64; 3]) {
    let p = ray.o + ray.d * t;
    let (mut k_sum, mut c_sum) = (0.0, [0.0; 3]);
    let (mut inf_n, mut inf_c) = (0.0, [0.0; 3]);
    for s in segs {
        if t < s.t0 || t > s.t1 {
            continue;
        }
        let tf = &s.v.transfer;
        let v = s.g.sample(p);
        let rgba = tf.eval_exact(v);
        let alpha = rgba[3].clamp(0.0, 1.0);
        if alpha <= 0.0 {
            continue;
        }
        let mut c = [rgba[0], rgba[1], rgba[2]];
        if s.v.style.shading {
            if let Some(g) = s.g.gradient(p, tf_span(tf)) {
                let sh = shade(c, g.normalize(), ray.light(p), true);
                c = sh;
            }
        }
        if alpha >= 1.0 {
            inf_n += 1.0;
            for k in 0..3 {
                inf_c[k] += c[k];
            }
            continue;
        }
        let kappa = -(1.0 - alpha).ln() / tf.unit_length();
        k_sum += kappa;
        for k in 0..3 {
            c_sum[k] += kappa * c[k];
        }
    }
    if inf_n > 0.0 {
        return (f64::INFINITY, inf_c.map(|c| c / inf_n));
    }
    if k_sum > 0.0 {
        (k_sum, c_sum.map(|c| c / k_sum))
    } else {
        (0.0, [0.0; 3])
    }
}

/// Opacity of a piece of length `h` at extinction `k`.
fn piece_alpha(k: f64, h: f64) -> f64 {
    if k.is_infinite() {
        1.0
    } else {
        1.0 - (-k * h).exp()
    }
}

/// Accumulated colour and transmittance of the emission–absorption group.
struct Accum {
    rgb: [f64; 3],
    t: f64,
}

fn ea_piece(
    q: &Quality,
    segs: &[Seg],
    ray: &RayCtx,
    (a, sa): (f64, (f64, [f64; 3])),
    (b, sb): (f64, (f64, [f64; 3])),
    depth: u32,
    acc: &mut Accum,
) {
    if acc.t < 1e-7 {
        return;
    }
    let h = b - a;
    let m = 0.5 * (a + b);
    let sm = classify(segs, ray, m);
    let al = [sa.0, sm.0, sb.0].map(|k| piece_alpha(k, h));
    let spread = al.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - al.iter().copied().fold(f64::INFINITY, f64::min);
    let amax = al.iter().copied().fold(0.0, f64::max);
    let cspread = (0..3)
        .map(|k| {
            let v = [sa.1[k], sm.1[k], sb.1[k]];
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                - v.iter().copied().fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    if depth < q.max_depth && (spread > q.tol_alpha || amax * cspread > q.tol_color) {
        ea_piece(q, segs, ray, (a, sa), (m, sm), depth + 1, acc);
        ea_piece(q, segs, ray, (m, sm), (b, sb), depth + 1, acc);
        return;
    }
    // Extinction by Simpson's rule (its mean over the piece); colour linear from the front
    // to the back sample, integrated exactly against the exponential transmittance:
    // ∫₀ʰ κ e^{−κs} (ca + (cb − ca) s/h) ds = ca·α + (cb − ca)·(α − x e^{−x}) / x, x = κh.
    let w = [sa.0, 4.0 * sm.0, sb.0];
    if w.iter().any(|k| k.is_infinite()) {
        // Opacity 1 inside the piece (already refined to the finest length): the ray ends
        // with the colour where the opacity first reaches 1.
        let c = if sa.0.is_infinite() {
            sa.1
        } else if sm.0.is_infinite() {
            sm.1
        } else {
            sb.1
        };
        for (a, ck) in acc.rgb.iter_mut().zip(c) {
            *a += acc.t * ck;
        }
        acc.t = 0.0;
        return;
    }
    let x = h * (w[0] + w[1] + w[2]) / 6.0;
    if x <= 0.0 {
        return;
    }
    let alpha = -(-x).exp_m1();
    let ramp = if x < 1e-4 {
        x / 2.0 - x * x / 3.0
    } else {
        (alpha - x * (-x).exp()) / x
    };
    // The colour at each end, weighted towards where the extinction is (ca = cb = c when
    // the extinction vanishes at one end and the colour there is meaningless).
    let (ca, cb) = match (sa.0 > 0.0, sb.0 > 0.0) {
        (true, true) => (sa.1, sb.1),
        (true, false) => (sa.1, if sm.0 > 0.0 { sm.1 } else { sa.1 }),
        (false, true) => (if sm.0 > 0.0 { sm.1 } else { sb.1 }, sb.1),
        (false, false) => (sm.1, sm.1),
    };
    for k in 0..3 {
        acc.rgb[k] += acc.t * (ca[k] * alpha + (cb[k] - ca[k]) * ramp);
    }
    acc.t *= 1.0 - alpha;
}

fn integrate_ea(q: &Quality, segs: &[Seg], ray: &RayCtx) -> Accum {
    let mut acc = Accum {
        rgb: [0.0; 3],
        t: 1.0,
    };
    let t0 = segs.iter().map(|s| s.t0).fold(f64::INFINITY, f64::min);
    let t1 = segs.iter().map(|s| s.t1).fold(f64::NEG_INFINITY, f64::max);
    let h0 = segs
        .iter()
        .map(|s| min_spacing(&s.v.field))
        .fold(f64::INFINITY, f64::min)
        * q.base_voxels;
    // Also false for NaN bounds.
    if t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) || h0.is_nan() || h0 <= 0.0 {
        return acc;
    }
    // Piece boundaries also at every segment's ends, so no piece straddles a box face.
    let mut cuts: Vec<f64> = segs.iter().flat_map(|s| [s.t0, s.t1]).collect();
    cuts.sort_by(f64::total_cmp);
    cuts.dedup();
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a {
            continue;
        }
        let n = ((b - a) / h0).ceil().max(1.0) as usize;
        let h = (b - a) / n as f64;
        // Samples on a face belong to the volume inside; nudge the outer ends inwards.
        let eps = (b - a) * 1e-12;
        let mut prev = (a, classify(segs, ray, a + eps));
        for i in 1..=n {
            let t = if i == n { b } else { a + h * i as f64 };
            let ts = if i == n { b - eps } else { t };
            let cur = (t, classify(segs, ray, ts));
            ea_piece(q, segs, ray, prev, cur, 0, &mut acc);
            if acc.t < 1e-7 {
                return acc;
            }
            prev = cur;
        }
    }
    acc
}

/// Dense samples of the field over a segment: `(t, value)`, NaN included.
fn scan(s: &Seg, ray: &RayCtx) -> Vec<(f64, f64)> {
    let h = min_spacing(&s.v.field) * SCAN_VOXELS;
    let n = ((s.t1 - s.t0) / h).ceil().max(1.0) as usize;
    (0..=n)
        .map(|i| {
            let t = s.t0 + (s.t1 - s.t0) * i as f64 / n as f64;
            (t, s.g.sample(ray.o + ray.d * t))
        })
        .collect()
}

/// Extreme value over the segment (`sign` = 1 for max, −1 for min), NaN ignored.
fn extreme(s: &Seg, ray: &RayCtx, sign: f64) -> Option<f64> {
    let samples = scan(s, ray);
    let (k, &(_, best)) = samples
        .iter()
        .enumerate()
        .filter(|(_, (_, v))| !v.is_nan())
        .max_by(|a, b| (sign * a.1 .1).total_cmp(&(sign * b.1 .1)))?;
    let lo = samples[k.saturating_sub(1)].0;
    let hi = samples[(k + 1).min(samples.len() - 1)].0;
    // Golden-section search for the extreme between the neighbouring samples.
    let g = |t: f64| {
        let v = s.g.sample(ray.o + ray.d * t);
        if v.is_nan() {
            f64::NEG_INFINITY
        } else {
            sign * v
        }
    };
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (lo, hi);
    let (mut c, mut d) = (b - r * (b - a), a + r * (b - a));
    let (mut gc, mut gd) = (g(c), g(d));
    for _ in 0..40 {
        if gc > gd {
            b = d;
            d = c;
            gd = gc;
            c = b - r * (b - a);
            gc = g(c);
        } else {
            a = c;
            c = d;
            gc = gd;
            d = a + r * (b - a);
            gd = g(d);
        }
    }
    let refined = gc.max(gd);
    Some(sign * refined.max(sign * best))
}

/// Mean value over the segment by Simpson's rule, NaN pieces excluded.
fn average(s: &Seg, ray: &RayCtx) -> Option<f64> {
    let samples = scan(s, ray);
    let (mut sum, mut len) = (0.0, 0.0);
    for w in samples.windows(2) {
        let (a, fa) = w[0];
        let (b, fb) = w[1];
        let fm = s.g.sample(ray.o + ray.d * (0.5 * (a + b)));
        if fa.is_nan() || fb.is_nan() || fm.is_nan() {
            continue;
        }
        sum += (b - a) * (fa + 4.0 * fm + fb) / 6.0;
        len += b - a;
    }
    (len > 0.0).then(|| sum / len)
}

/// Whether `v` lies above the isovalue, with marching cubes' tie rule
/// (`modules/surface/mc.rs`): `v ≥ iso` for an isovalue with a clear sign bit, `v > iso` for
/// one with the sign bit set (in f64: the reference's exact crossing).
fn above(v: f64, iso: f64) -> bool {
    if iso.is_sign_negative() {
        v > iso
    } else {
        v >= iso
    }
}

/// First crossing of the isovalue: the first non-NaN sample on the other side (tie rule:
/// [`above`]) than the first non-NaN one, bisected (NaN counts as the start's side).
fn iso_hit(s: &Seg, ray: &RayCtx) -> Option<f64> {
    let iso = s.v.style.isovalue;
    let samples = scan(s, ray);
    let mut start: Option<bool> = None;
    let mut prev_t = s.t0;
    for &(t, v) in &samples {
        if v.is_nan() {
            continue;
        }
        let side = above(v, iso);
        match start {
            None => start = Some(side),
            Some(s0) if side != s0 => {
                let (mut a, mut b) = (prev_t, t);
                for _ in 0..60 {
                    let m = 0.5 * (a + b);
                    let vm = s.g.sample(ray.o + ray.d * m);
                    if vm.is_nan() || above(vm, iso) == s0 {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                return Some(0.5 * (a + b));
            }
            Some(_) => {}
        }
        prev_t = t;
    }
    None
}

/// Result of one volume on one ray, to be put over what lies behind it.
enum Layer {
    Ea(Accum),
    Weighted([f64; 3], f64),
    Opaque([f64; 3]),
}

impl Layer {
    fn over(&self, behind: [f64; 3]) -> [f64; 3] {
        match self {
            Layer::Ea(a) => [0, 1, 2].map(|k| a.rgb[k] + a.t * behind[k]),
            Layer::Weighted(c, a) => [0, 1, 2].map(|k| a * c[k] + (1.0 - a) * behind[k]),
            Layer::Opaque(c) => *c,
        }
    }
}

fn weighted(tf: &TransferFunction, v: f64) -> Layer {
    let c = tf.eval_exact(v);
    Layer::Weighted([c[0], c[1], c[2]], c[3].clamp(0.0, 1.0))
}

fn shade_pixel(
    q: &Quality,
    vols: &[(&VolumeRenderable, Grid)],
    ray: &RayCtx,
    t_opaque: f64,
    behind: [f64; 3],
) -> [f64; 3] {
    let mut segs = Vec::new();
    for (v, g) in vols {
        if let Some((a, b)) = reference_ray_segment(&v.field, ray.o, ray.d) {
            let (t0, t1) = (a.max(0.0), b.min(t_opaque));
            if t1 > t0 {
                segs.push(Seg { v, g, t0, t1 });
            }
        }
    }
    let mut layers: Vec<(f64, Layer)> = Vec::new();
    let (ea, other): (Vec<Seg>, Vec<Seg>) = segs
        .into_iter()
        .partition(|s| s.v.style.mode == VolumeMode::Emission);
    if !ea.is_empty() {
        let start = ea.iter().map(|s| s.t0).fold(f64::INFINITY, f64::min);
        layers.push((start, Layer::Ea(integrate_ea(q, &ea, ray))));
    }
    for s in &other {
        let tf = &s.v.transfer;
        let layer = match s.v.style.mode {
            VolumeMode::Mip => extreme(s, ray, 1.0).map(|v| weighted(tf, v)),
            VolumeMode::MinIp => extreme(s, ray, -1.0).map(|v| weighted(tf, v)),
            VolumeMode::Average => average(s, ray).map(|v| weighted(tf, v)),
            VolumeMode::Isosurface => iso_hit(s, ray).map(|t| {
                let p = ray.o + ray.d * t;
                let c = tf.eval_exact(s.v.style.isovalue);
                let base = [c[0], c[1], c[2]];
                let rgb = match s.g.gradient(p, tf_span(tf)) {
                    Some(g) if s.v.style.shading => shade(base, g.normalize(), ray.light(p), true),
                    _ => base,
                };
                Layer::Opaque(rgb)
            }),
            VolumeMode::Emission => None,
        };
        if let Some(l) = layer {
            layers.push((s.t0, l));
        }
    }
    // Far layers first.
    layers.sort_by(|a, b| b.0.total_cmp(&a.0));
    layers.iter().fold(behind, |acc, (_, l)| l.over(acc))
}

/// Composites every volume over the canvas's opaque colour, stopping rays at its depth.
pub(crate) fn composite_volumes(vols: &[&VolumeRenderable], cam: &Camera, canvas: &mut Canvas) {
    composite_with(&QUALITY, vols, cam, canvas)
}

fn composite_with(q: &Quality, vols: &[&VolumeRenderable], cam: &Camera, canvas: &mut Canvas) {
    let (w, h) = (canvas.width, canvas.height);
    let inv_vp: DMat4 = cam.view_proj().inverse();
    let vols: Vec<(&VolumeRenderable, Grid)> =
        vols.iter().map(|&v| (v, Grid::new(&v.field))).collect();
    let view_dir = cam
        .view
        .inverse()
        .transform_vector3(DVec3::NEG_Z)
        .normalize();
    let depth = &canvas.depth;
    canvas
        .color
        .par_chunks_mut(w as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, px) in row.iter_mut().enumerate() {
                let (o, d) = cam.pixel_ray(x as f64, y as f64, w, h);
                let z = depth[y * w as usize + x];
                let t_opaque = if z.is_finite() {
                    let ndc_x = 2.0 * (x as f64 + 0.5) / w as f64 - 1.0;
                    let ndc_y = 1.0 - 2.0 * (y as f64 + 0.5) / h as f64;
                    let p = inv_vp.project_point3(DVec3::new(ndc_x, ndc_y, z));
                    (p - o).dot(d)
                } else {
                    f64::INFINITY
                };
                let ray = RayCtx {
                    o,
                    d,
                    eye: cam.eye,
                    projection: cam.projection,
                    view_dir,
                };
                let c = shade_pixel(q, &vols, &ray, t_opaque, *px);
                *px = c.map(|v| {
                    if v.is_finite() {
                        v.clamp(0.0, 1.0)
                    } else {
                        0.0
                    }
                });
            }
        });
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::data::{ControlPoint, Renderable, VolumeStyle};
    use crate::render::{render_reference_rgb, CameraParams};

    /// An orthographic camera looking along +Y through the box.
    fn along_y() -> CameraParams {
        CameraParams {
            azimuth: 0.0,
            elevation: 0.0,
            zoom: 1.0,
            projection: Projection::Orthographic,
            ..CameraParams::default()
        }
    }

    fn field(
        dims: [usize; 3],
        spacing: [f64; 3],
        f: impl Fn(f64, f64, f64) -> f32 + Sync,
    ) -> Arc<ScalarField> {
        Arc::new(
            ScalarField::from_fn::<f32>(dims, spacing, [0.0; 3], |p| {
                let i = [0, 1, 2].map(|a| (p[a] / spacing[a]).round());
                f(i[0], i[1], i[2]) as f64
            })
            .unwrap(),
        )
    }

    fn tf(points: &[(f64, [f32; 3], f32)], range: (f64, f64), unit: f64) -> Arc<TransferFunction> {
        let pts = points
            .iter()
            .map(|&(x, rgb, opacity)| ControlPoint { x, rgb, opacity })
            .collect();
        Arc::new(TransferFunction::new(range, pts, unit).unwrap())
    }

    fn volume(
        f: Arc<ScalarField>,
        t: Arc<TransferFunction>,
        style: VolumeStyle,
    ) -> Vec<Arc<Renderable>> {
        vec![Arc::new(Renderable::Volume(VolumeRenderable {
            field: f,
            transfer: t,
            style,
        }))]
    }

    fn centre(img: &[[f64; 3]], w: u32, h: u32) -> [f64; 3] {
        img[(h / 2 * w + w / 2) as usize]
    }

    #[test]
    fn constant_field_matches_beer_lambert() {
        // 9 voxels along y with spacing 0.5: L = 4 world units.
        let f = field([5, 9, 5], [0.5; 3], |_, _, _| 1.0);
        let t = tf(&[(0.0, [0.8, 0.4, 0.2], 0.3)], (0.0, 2.0), 1.0);
        let bg = [0.1, 0.2, 0.3];
        let img = render_reference_rgb(
            &volume(f, t, VolumeStyle::default()),
            &along_y(),
            33,
            33,
            bg,
        );
        let kappa = -(1.0 - 0.3f32 as f64).ln();
        let a = 1.0 - (-kappa * 4.0).exp();
        let c = centre(&img, 33, 33);
        let want = [0.8f32, 0.4, 0.2].map(|v| v as f64 * a);
        for k in 0..3 {
            let w = want[k] + (1.0 - a) * bg[k] as f64;
            assert!((c[k] - w).abs() < 1e-9, "{k}: {} vs {w}", c[k]);
        }
    }

    #[test]
    fn linear_colour_ramp_matches_the_closed_form() {
        // f = j (0 … 16) along the ray; colour ramps in red, constant opacity.
        let f = field([3, 17, 3], [1.0; 3], |_, j, _| j as f32);
        let t = tf(
            &[(0.0, [0.0; 3], 0.1), (1.0, [1.0, 0.0, 0.0], 0.1)],
            (0.0, 16.0),
            1.0,
        );
        let img = render_reference_rgb(
            &volume(f, t, VolumeStyle::default()),
            &along_y(),
            21,
            21,
            [0.0; 3],
        );
        // c(s) = s / 16 from the entry (the eye sits at −y, so s grows with j).
        let (k, l, g) = (-(1.0 - 0.1f32 as f64).ln(), 16.0, 1.0 / 16.0);
        let want = g * (1.0 - (-k * l).exp() * (1.0 + k * l)) / k;
        let c = centre(&img, 21, 21);
        assert!((c[0] - want).abs() < 1e-7, "{} vs {want}", c[0]);
    }

    #[test]
    fn mip_finds_a_known_maximum_between_voxels() {
        // A peak of height 1 at j = 7.5 between voxels: trilinear max along the ray is the
        // larger of the two neighbouring voxel values, 0.9.
        let f = field([3, 16, 3], [1.0; 3], |_, j, _| {
            (1.0 - 0.2 * (j - 7.5).abs()) as f32
        });
        let t = tf(
            &[(0.0, [0.0; 3], 1.0), (1.0, [1.0; 3], 1.0)],
            (0.0, 1.0),
            1.0,
        );
        let style = VolumeStyle {
            mode: VolumeMode::Mip,
            ..VolumeStyle::default()
        };
        let img = render_reference_rgb(&volume(f, t, style), &along_y(), 21, 21, [0.0; 3]);
        let c = centre(&img, 21, 21);
        assert!((c[0] - 0.9f32 as f64).abs() < 1e-9, "{c:?}");
        let style = VolumeStyle {
            mode: VolumeMode::MinIp,
            ..VolumeStyle::default()
        };
        let f = field([3, 16, 3], [1.0; 3], |_, j, _| {
            (1.0 - 0.2 * (j - 7.5).abs()) as f32
        });
        let t = tf(
            &[(0.0, [1.0; 3], 1.0), (1.0, [1.0; 3], 1.0)],
            (-2.0, 1.0),
            1.0,
        );
        let img = render_reference_rgb(&volume(f, t, style), &along_y(), 21, 21, [0.0; 3]);
        // min = 1 − 0.2·7.5 = −0.5 → x = 0.5 of the range; white at full weight.
        assert!((centre(&img, 21, 21)[0] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn average_of_a_ramp_is_its_midpoint() {
        let f = field([3, 11, 3], [1.0; 3], |_, j, _| j as f32);
        let t = tf(
            &[(0.0, [0.0; 3], 1.0), (1.0, [1.0; 3], 1.0)],
            (0.0, 10.0),
            1.0,
        );
        let style = VolumeStyle {
            mode: VolumeMode::Average,
            ..VolumeStyle::default()
        };
        let img = render_reference_rgb(&volume(f, t, style), &along_y(), 21, 21, [0.0; 3]);
        // mean 5 → x = 0.5: colour 0.5 at weight 1.
        assert!((centre(&img, 21, 21)[0] - 0.5).abs() < 1e-9);
    }

    #[test]
    fn isosurface_hit_is_exact_on_a_ramp() {
        let f = field([3, 11, 3], [1.0; 3], |_, j, _| j as f32);
        let t = tf(&[(0.0, [0.2, 0.6, 1.0], 1.0)], (0.0, 10.0), 1.0);
        let style = VolumeStyle {
            mode: VolumeMode::Isosurface,
            isovalue: 3.3,
            shading: false,
            ..VolumeStyle::default()
        };
        let v = VolumeRenderable {
            field: f.clone(),
            transfer: t,
            style,
        };
        let ray = RayCtx {
            o: DVec3::new(1.0, -5.0, 1.0),
            d: DVec3::Y,
            eye: DVec3::new(1.0, -5.0, 1.0),
            projection: Projection::Orthographic,
            view_dir: DVec3::Y,
        };
        let grid = Grid::new(&f);
        let seg = Seg {
            v: &v,
            g: &grid,
            t0: 5.0,
            t1: 15.0,
        };
        let t = iso_hit(&seg, &ray).unwrap();
        assert!((t - 8.3).abs() < 1e-9, "{t}");
    }

    #[test]
    fn opacity_one_and_step_edges_stay_finite_and_converge() {
        // A step-edge transfer function (opacity 1 above 0.5) on a ramp: the ray ends where
        // the ramp crosses 0.5, with that colour.
        let f = field([3, 21, 3], [1.0; 3], |_, j, _| j as f32 / 20.0);
        let t = tf(
            &[
                (0.0, [1.0, 0.0, 0.0], 0.0),
                (0.5, [1.0, 0.0, 0.0], 0.0),
                (0.500001, [0.0, 1.0, 0.0], 1.0),
                (1.0, [0.0, 1.0, 0.0], 1.0),
            ],
            (0.0, 1.0),
            1.0,
        );
        let img = render_reference_rgb(
            &volume(f, t, VolumeStyle::default()),
            &along_y(),
            21,
            21,
            [0.5; 3],
        );
        let c = centre(&img, 21, 21);
        assert!(c.iter().all(|v| v.is_finite()));
        assert!((c[1] - 1.0).abs() < 1e-3 && c[0] < 1e-3, "{c:?}");
    }

    #[test]
    fn overlapping_volumes_add_their_extinction() {
        // Two identical constant volumes on the same grid integrate as one with twice the κ.
        let f = field([5, 9, 5], [0.5; 3], |_, _, _| 1.0);
        let t = tf(&[(0.0, [0.8, 0.4, 0.2], 0.3)], (0.0, 2.0), 1.0);
        let one = VolumeRenderable {
            field: f.clone(),
            transfer: t.clone(),
            style: VolumeStyle::default(),
        };
        let items = vec![
            Arc::new(Renderable::Volume(one.clone())),
            Arc::new(Renderable::Volume(one)),
        ];
        let img = render_reference_rgb(&items, &along_y(), 33, 33, [0.0; 3]);
        let kappa = -2.0 * (1.0 - 0.3f32 as f64).ln();
        let a = 1.0 - (-kappa * 4.0).exp();
        assert!((centre(&img, 33, 33)[0] - 0.8f32 as f64 * a).abs() < 1e-9);
    }

    #[test]
    fn one_voxel_thick_volume_is_one_spacing_thick() {
        let f = field([5, 1, 5], [1.0, 2.0, 1.0], |_, _, _| 1.0);
        let t = tf(&[(0.0, [1.0; 3], 0.5)], (0.0, 2.0), 1.0);
        let img = render_reference_rgb(
            &volume(f, t, VolumeStyle::default()),
            &along_y(),
            21,
            21,
            [0.0; 3],
        );
        // Thickness = one spacing (2): α = 1 − 0.5².
        assert!((centre(&img, 21, 21)[0] - 0.75).abs() < 1e-9);
    }

    #[test]
    fn gradient_is_exact_on_linear_fields_and_vanishes_on_constants() {
        let f = field([6, 6, 6], [0.5, 1.0, 2.0], |i, j, k| {
            (2.0 * i + 3.0 * j - k) as f32
        });
        let p = DVec3::from(f.world_of_index([2.3, 2.7, 3.1]));
        let g = reference_gradient(&f, p, 1.0).unwrap();
        assert!((g - DVec3::new(4.0, 3.0, -0.5)).length() < 1e-9, "{g}");
        let c = field([4, 4, 4], [1.0; 3], |_, _, _| 3.0);
        assert!(reference_gradient(&c, DVec3::splat(1.5), 1.0).is_none());
    }

    #[test]
    fn nan_voxels_never_reach_the_image() {
        let f = field(
            [6, 6, 6],
            [1.0; 3],
            |i, _, _| if i < 3.0 { f32::NAN } else { 1.0 },
        );
        let t = tf(&[(0.0, [1.0; 3], 0.5)], (0.0, 1.0), 1.0);
        for mode in [
            VolumeMode::Emission,
            VolumeMode::Mip,
            VolumeMode::MinIp,
            VolumeMode::Average,
            VolumeMode::Isosurface,
        ] {
            let style = VolumeStyle {
                mode,
                shading: true,
                ..VolumeStyle::default()
            };
            let img = render_reference_rgb(
                &volume(f.clone(), t.clone(), style),
                &along_y(),
                16,
                16,
                [0.0; 3],
            );
            assert!(img.iter().flatten().all(|v| v.is_finite()), "{mode:?}");
        }
    }

    #[test]
    fn emission_absorption_has_converged() {
        // A smooth blob through a sharp, shaded transfer function, in perspective: the
        // reference with 4× finer pieces and 10× tighter tolerances moves no pixel by more
        // than 2e-4 (the accuracy the GPU is measured against is 100× coarser).
        let f = field([24, 24, 24], [1.0, 1.0, 1.5], |i, j, k| {
            let r2 = (i - 11.5).powi(2) + (j - 11.5).powi(2) + ((k - 11.5) * 1.5).powi(2);
            (-r2 / 40.0).exp() as f32
        });
        let t = tf(
            &[
                (0.0, [0.0, 0.0, 1.0], 0.0),
                (0.3, [0.0, 1.0, 0.0], 0.05),
                (0.32, [1.0, 0.5, 0.0], 0.6),
                (1.0, [1.0, 1.0, 1.0], 0.9),
            ],
            (0.0, 1.0),
            2.0,
        );
        let style = VolumeStyle {
            shading: true,
            ..VolumeStyle::default()
        };
        let items = volume(f, t, style);
        let cam = CameraParams::default();
        let (w, h) = (48, 48);
        let resolved = cam.resolve(crate::render::scene_bounds(&items), 1.0);
        let vols: Vec<&VolumeRenderable> = items
            .iter()
            .filter_map(|r| match r.as_ref() {
                Renderable::Volume(v) => Some(v),
                _ => None,
            })
            .collect();
        let run = |q: &Quality| {
            let mut c = Canvas {
                width: w,
                height: h,
                color: vec![[0.0; 3]; (w * h) as usize],
                depth: vec![f64::INFINITY; (w * h) as usize],
            };
            composite_with(q, &vols, &resolved, &mut c);
            c.color
        };
        let coarse = run(&QUALITY);
        let fine = run(&Quality {
            base_voxels: QUALITY.base_voxels / 4.0,
            max_depth: QUALITY.max_depth + 2,
            tol_alpha: QUALITY.tol_alpha / 10.0,
            tol_color: QUALITY.tol_color / 10.0,
        });
        let max = coarse
            .iter()
            .zip(&fine)
            .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs()))
            .fold(0.0, f64::max);
        let lit = coarse.iter().filter(|c| c[0] > 0.05).count();
        assert!(lit > 100, "the blob is visible ({lit} pixels)");
        assert!(max < 2e-4, "max difference {max}");
    }
}
