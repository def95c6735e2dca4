//! Accuracy of an extracted mesh against the true (analytic) surface: distance of every vertex
//! and every triangle centroid to the surface, and the area error where the area is known.
//!
//! Sphere and torus distances are exact closed forms. For implicit surfaces without one
//! (Marschner–Lobb), a point is walked onto `{f = iso}` by damped Newton steps along the
//! gradient (central differences in f64; steps at most ¼ voxel, kept only where `|f − iso|`
//! falls), then slid along the surface to the closest point ([`newton_distance`]): every
//! point found lies on the surface, so the distance is an upper bound, exact at the closest
//! point; a brute-force search checks it in the tests.
//!
//! Marschner & Lobb, "An evaluation of reconstruction filters for volume rendering", IEEE Vis
//! 1994: `ρ(x,y,z) = (1 − sin(πz/2) + α(1 + cos(2π f_M cos(π r/2))))/(2(1 + α))`,
//! `r = √(x² + y²)`, on `[−1, 1]³`, with `f_M = 6`, `α = 0.25`.

use voxflow::data::Mesh;

/// An analytic reference surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Surface {
    /// `|p − c| = r`.
    Sphere { center: [f64; 3], radius: f64 },
    /// Ring torus around the z axis through `center`: major radius `big`, tube radius `small`.
    Torus {
        center: [f64; 3],
        big: f64,
        small: f64,
    },
    /// `{ρ_ML = iso}` of the Marschner–Lobb function.
    MarschnerLobb { fm: f64, alpha: f64, iso: f64 },
}

/// Signed distance to a sphere.
pub fn sphere_sdf(p: [f64; 3], c: [f64; 3], r: f64) -> f64 {
    ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt() - r
}

/// Signed distance to a torus around the z axis.
pub fn torus_sdf(p: [f64; 3], c: [f64; 3], big: f64, small: f64) -> f64 {
    let (x, y, z) = (p[0] - c[0], p[1] - c[1], p[2] - c[2]);
    let q = (x * x + y * y).sqrt() - big;
    (q * q + z * z).sqrt() - small
}

/// The Marschner–Lobb test function.
pub fn marschner_lobb(p: [f64; 3], fm: f64, alpha: f64) -> f64 {
    use std::f64::consts::PI;
    let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
    let rho_r = (2.0 * PI * fm * (PI * r / 2.0).cos()).cos();
    (1.0 - (PI * p[2] / 2.0).sin() + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))
}

impl Surface {
    /// Distance of `p` to the surface (world units); `voxel`, the grid spacing, bounds the
    /// steps of the search where there is no closed form (see [`newton_distance`]).
    pub fn distance(&self, p: [f64; 3], voxel: f64) -> f64 {
        match *self {
            Surface::Sphere { center, radius } => sphere_sdf(p, center, radius).abs(),
            Surface::Torus { center, big, small } => torus_sdf(p, center, big, small).abs(),
            Surface::MarschnerLobb { fm, alpha, iso } => {
                newton_distance(|q| marschner_lobb(q, fm, alpha) - iso, p, 0.25 * voxel)
            }
        }
    }
    /// Exact area where known.
    pub fn area(&self) -> Option<f64> {
        use std::f64::consts::PI;
        match *self {
            Surface::Sphere { radius, .. } => Some(4.0 * PI * radius * radius),
            Surface::Torus { big, small, .. } => Some(4.0 * PI * PI * big * small),
            Surface::MarschnerLobb { .. } => None,
        }
    }
}

/// Distance from `p` to `{g = 0}` near `p`: a surface point is found by Newton steps along the
/// gradient, each at most `max_step` long and kept only where `|g|` falls (halved until it
/// does), so that the walk follows `|g|` down to the nearest sheet; from there, the closest
/// point is sought by moving along the surface toward `p` (its offset's tangential part,
/// projected back) while that brings the point nearer. Every point found is on the surface,
/// so the result is an upper bound of the true distance, and exact at a local closest point.
/// Where no surface point is reached, the first-order estimate `|g|/|∇g|`; NaN for a
/// `max_step` that is not a positive number.
///
/// Unbounded Newton steps (`p − g·∇g/|∇g|²`) had jumped, where `|∇g|` is small, onto a far
/// ripple of the Marschner–Lobb surface: a vertex half a voxel from the surface was reported
/// 2–9 voxels away (review31).
pub fn newton_distance(g: impl Fn([f64; 3]) -> f64, p: [f64; 3], max_step: f64) -> f64 {
    if !(max_step.is_finite() && max_step > 0.0) {
        return f64::NAN;
    }
    let h = (max_step * 1e-4).max(1e-9);
    let grad = |q: [f64; 3]| {
        [
            (g([q[0] + h, q[1], q[2]]) - g([q[0] - h, q[1], q[2]])) / (2.0 * h),
            (g([q[0], q[1] + h, q[2]]) - g([q[0], q[1] - h, q[2]])) / (2.0 * h),
            (g([q[0], q[1], q[2] + h]) - g([q[0], q[1], q[2] - h])) / (2.0 * h),
        ]
    };
    let dist = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let tol = max_step * 1e-10;
    // A point of {g = 0} reached from `start` by damped Newton steps, if one is.
    let project = |start: [f64; 3]| -> Option<[f64; 3]> {
        let mut q = start;
        let mut v = g(q);
        for _ in 0..200 {
            let gr = grad(q);
            let l2 = gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2];
            if l2 == 0.0 || !l2.is_finite() || !v.is_finite() {
                return None;
            }
            if v.abs() / l2.sqrt() < tol {
                return Some(q);
            }
            let mut s = v / l2;
            let len = s.abs() * l2.sqrt();
            if len > max_step {
                s *= max_step / len;
            }
            loop {
                let next = [q[0] - s * gr[0], q[1] - s * gr[1], q[2] - s * gr[2]];
                let w = g(next);
                if w.abs() < v.abs() {
                    q = next;
                    v = w;
                    break;
                }
                s *= 0.5;
                if s.abs() * l2.sqrt() < tol {
                    return (v.abs() / l2.sqrt() < max_step * 1e-6).then_some(q);
                }
            }
        }
        None
    };
    let Some(mut q) = project(p) else {
        // No surface point reached (a flat stretch of g): the first-order estimate, which a
        // bench row then shows rather than an infinity.
        let gr = grad(p);
        let l = (gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]).sqrt();
        return g(p).abs() / l;
    };
    let mut best = dist(p, q);
    // Slide along the surface toward p: the offset's part in the tangent plane.
    let mut step = 1.0;
    for _ in 0..50 {
        let gr = grad(q);
        let l = (gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]).sqrt();
        if l == 0.0 || !l.is_finite() {
            break;
        }
        let n = gr.map(|c| c / l);
        let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        let along = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
        let t = [0, 1, 2].map(|i| (d[i] - along * n[i]) * step);
        let tl = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
        if tl < tol {
            break;
        }
        match project([q[0] + t[0], q[1] + t[1], q[2] + t[2]]) {
            Some(q2) if dist(p, q2) < best => {
                best = dist(p, q2);
                q = q2;
            }
            _ => {
                step *= 0.5;
                if step < 1e-6 {
                    break;
                }
            }
        }
    }
    best
}

/// Distances of a mesh to a surface, in voxel units (divided by `voxel`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Accuracy {
    /// Mean and max over vertices.
    pub mean_dist: f64,
    pub max_dist: f64,
    /// Mean and max over triangle centroids (the error between vertices).
    pub mean_centroid_dist: f64,
    pub max_centroid_dist: f64,
    /// Mesh area and relative area error `(A_mesh − A)/A` where the area is known.
    pub area: f64,
    pub area_rel_error: Option<f64>,
}

/// Measures `mesh` against `surface`; `voxel` is the grid spacing (world units per voxel).
/// Evaluated in parallel; `stride > 1` measures every `stride`-th vertex/triangle only.
pub fn measure(mesh: &Mesh, surface: &Surface, voxel: f64, stride: usize) -> Accuracy {
    use rayon::prelude::*;
    let stride = stride.max(1);
    let f64p = |v: [f32; 3]| [v[0] as f64, v[1] as f64, v[2] as f64];
    let fold = |it: Vec<f64>| -> (f64, f64) {
        if it.is_empty() {
            return (0.0, 0.0);
        }
        let max = it.iter().cloned().fold(0.0, f64::max);
        (it.iter().sum::<f64>() / it.len() as f64, max)
    };
    let dv: Vec<f64> = mesh
        .positions
        .par_iter()
        .step_by(stride)
        .map(|&p| surface.distance(f64p(p), voxel) / voxel)
        .collect();
    let dc: Vec<f64> = mesh
        .indices
        .par_chunks_exact(3)
        .step_by(stride)
        .map(|t| {
            let (a, b, c) = (
                f64p(mesh.positions[t[0] as usize]),
                f64p(mesh.positions[t[1] as usize]),
                f64p(mesh.positions[t[2] as usize]),
            );
            let m = [
                (a[0] + b[0] + c[0]) / 3.0,
                (a[1] + b[1] + c[1]) / 3.0,
                (a[2] + b[2] + c[2]) / 3.0,
            ];
            surface.distance(m, voxel) / voxel
        })
        .collect();
    let (mean_dist, max_dist) = fold(dv);
    let (mean_centroid_dist, max_centroid_dist) = fold(dc);
    let area = super::topology::area(mesh);
    Accuracy {
        mean_dist,
        max_dist,
        mean_centroid_dist,
        max_centroid_dist,
        area,
        area_rel_error: surface.area().map(|a| (area - a) / a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modules::surface::mc::test_util::*;
    use crate::modules::surface::mc::Method;

    /// Bounds, in voxels (h = spacing), for SDFs of curvature radius `R` voxels:
    /// a vertex interpolated linearly on an edge of length h between samples of a smooth
    /// field errs by ≈ |f''|·t(1−t)·h²/(2|∇f|) ≤ h²/(8R) (O(h²)); a triangle centroid adds the
    /// chord sagitta, ≈ ℓ²/(8R) for triangle edges ℓ ≤ √3·h. With R ≥ 7 voxels below, vertex
    /// errors stay under 0.05 voxel max (0.01 mean) and centroids under 0.1 voxel; the f32
    /// rounding of positions (1e-7) is negligible.
    #[test]
    fn distance_to_analytic_sphere_and_torus_is_second_order() {
        for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
            let mut prev_mean = f64::INFINITY;
            for n in [24, 48, 96] {
                let (f, c) = sphere(n, 0.7);
                let h = f.spacing()[0];
                let m = run(&f, 0.0, method).mesh;
                let a = measure(
                    &m,
                    &Surface::Sphere {
                        center: c,
                        radius: 0.7,
                    },
                    h,
                    1,
                );
                let r_vox = 0.7 / h;
                eprintln!("{method:?} sphere n={n} R={r_vox:.1}vox {a:?}");
                // MT vertices also lie on face and body diagonals (ℓ² up to 3h²).
                let l2 = if method == Method::MarchingCubes {
                    1.0
                } else {
                    3.0
                };
                assert!(
                    a.max_dist < l2 / (8.0 * r_vox) * 1.5 + 1e-4,
                    "{method:?} n={n}: {a:?}"
                );
                assert!(
                    a.mean_dist < 0.01 * l2 && a.max_centroid_dist < 0.1,
                    "{method:?} n={n}: {a:?}"
                );
                assert!(a.area_rel_error.unwrap_or(1.0).abs() < 0.02);
                // Second order: doubling n divides the mean error (in world units) by ~4,
                // i.e. by ~2 in voxel units.
                assert!(a.mean_dist < prev_mean * 0.75, "{method:?} n={n}");
                prev_mean = a.mean_dist;
            }
            let (f, c) = torus(64, 0.55, 0.25);
            let h = f.spacing()[0];
            let m = run(&f, 0.0, method).mesh;
            let a = measure(
                &m,
                &Surface::Torus {
                    center: c,
                    big: 0.55,
                    small: 0.25,
                },
                h,
                1,
            );
            eprintln!("{method:?} torus n=64 {a:?}");
            assert!(
                a.max_dist < 0.05 && a.mean_dist < 0.01 && a.max_centroid_dist < 0.1,
                "{a:?}"
            );
            assert!(a.area_rel_error.unwrap_or(1.0).abs() < 0.02);
        }
    }

    /// The distance from `p` to `{g = 0}` by brute force: sign changes of `g` along the lines
    /// of a fine grid (step `h`) filling a cube of half-width `r` around `p`, each crossing
    /// placed by linear interpolation; the nearest crossing's distance.
    fn brute_distance(g: impl Fn([f64; 3]) -> f64, p: [f64; 3], r: f64, h: f64) -> f64 {
        let n = (2.0 * r / h).ceil() as usize + 1;
        let at = |i: usize, j: usize, k: usize| {
            [
                p[0] - r + i as f64 * h,
                p[1] - r + j as f64 * h,
                p[2] - r + k as f64 * h,
            ]
        };
        let vals: Vec<f64> = (0..n * n * n)
            .map(|i| g(at(i % n, (i / n) % n, i / (n * n))))
            .collect();
        let v = |i: usize, j: usize, k: usize| vals[i + n * (j + n * k)];
        let mut best = f64::INFINITY;
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let a = v(i, j, k);
                    for (di, dj, dk) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                        let (i2, j2, k2) = (i + di, j + dj, k + dk);
                        if i2 >= n || j2 >= n || k2 >= n {
                            continue;
                        }
                        let b = v(i2, j2, k2);
                        if (a < 0.0) == (b < 0.0) {
                            continue;
                        }
                        let t = a / (a - b);
                        let (qa, qb) = (at(i, j, k), at(i2, j2, k2));
                        let q = [0, 1, 2].map(|c| qa[c] + t * (qb[c] - qa[c]));
                        let d =
                            ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2))
                                .sqrt();
                        best = best.min(d);
                    }
                }
            }
        }
        best
    }

    /// On Marschner–Lobb at 64³ (under-sampled: f_M = 6 ripples over 32 voxels) the search
    /// agrees with brute force at the vertices it finds farthest, where unbounded Newton steps
    /// had jumped to far ripples (2–9 voxels reported, ≤ 0.65 true; review31); every marching
    /// cubes vertex lies on a grid edge the surface crosses, so within a voxel of it; and a
    /// mesh moved by ¼ voxel reads farther by about that (the old bound, max < 2.5, let it by).
    /// Marschner–Lobb (f_M 6, α 0.25) sampled 64³ over [−1, 1]³ in f32: the field, its
    /// spacing, and its isosurface f = 0.5.
    fn ml64() -> (voxflow::data::ScalarField, f64, Surface) {
        let n = 64;
        let h = 2.0 / (n - 1) as f64;
        let f = voxflow::data::ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
            marschner_lobb(p, 6.0, 0.25)
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let s = Surface::MarschnerLobb {
            fm: 6.0,
            alpha: 0.25,
            iso: 0.5,
        };
        (f, h, s)
    }

    #[test]
    fn marschner_lobb_distance_matches_brute_force() {
        let g = |p: [f64; 3]| marschner_lobb(p, 6.0, 0.25) - 0.5;
        let (f, h, s) = ml64();
        // A point pushed off the surface along the normal by d is found at distance d.
        let on = {
            let p = [0.3, 0.1, 0.0];
            let gr = 1e-6;
            let d = [
                (g([p[0] + gr, p[1], p[2]]) - g([p[0] - gr, p[1], p[2]])) / (2.0 * gr),
                (g([p[0], p[1] + gr, p[2]]) - g([p[0], p[1] - gr, p[2]])) / (2.0 * gr),
                (g([p[0], p[1], p[2] + gr]) - g([p[0], p[1], p[2] - gr])) / (2.0 * gr),
            ];
            let l2 = d.iter().map(|x| x * x).sum::<f64>();
            // Walk onto the surface by small plain Newton steps first.
            let mut q = p;
            for _ in 0..50 {
                let v = g(q);
                q = [0, 1, 2].map(|c| q[c] - v * d[c] / l2);
            }
            q
        };
        assert!(g(on).abs() < 1e-9, "{}", g(on));
        assert!(s.distance(on, h) < 1e-6 * h);
        let m = run(&f, 0.5, Method::MarchingCubes).mesh;
        let a = measure(&m, &s, h, 1);
        eprintln!("ML n=64 {a:?}");
        assert!(a.max_dist <= 1.0 && a.mean_dist < 0.2, "{a:?}");
        // The farthest vertices, against brute force (grid of h/16; its crossings err by
        // far less than a 16th of a voxel on a field this smooth at that scale).
        let mut far: Vec<(f64, [f64; 3])> = m
            .positions
            .iter()
            .map(|v| v.map(f64::from))
            .map(|p| (s.distance(p, h) / h, p))
            .collect();
        far.sort_by(|x, y| y.0.total_cmp(&x.0));
        for &(d, p) in far.iter().take(12) {
            let b = brute_distance(g, p, (d + 0.3) * h, h / 16.0) / h;
            assert!(
                d >= b - 0.01 && d <= b + 0.02,
                "{p:?}: search {d}, brute {b}"
            );
        }
        // A quarter voxel off across the rings (their normals are mostly radial), the whole
        // mesh reads farther.
        let mut moved = m.clone();
        for v in &mut moved.positions {
            v[0] += (0.25 * h) as f32;
        }
        let b = measure(&moved, &s, h, 3);
        assert!(b.mean_dist > a.mean_dist + 0.08, "{a:?} vs moved {b:?}");
    }

    /// The fan centres of MC's octagon loops (vertices on no grid line) lie on their cell's
    /// trilinear surface, and nearer the true surface than the mean of their loop (their
    /// neighbours in the mesh), where they were before.
    #[test]
    fn centroid_vertices_lie_on_the_trilinear_surface() {
        let (f, h, s) = ml64();
        let n = f.dims()[0];
        let voxflow::data::Voxels::F32(vox) = f.voxels() else {
            unreachable!()
        };
        let m = run(&f, 0.5, Method::MarchingCubes).mesh;
        let mut nbrs = vec![Vec::new(); m.positions.len()];
        for t in m.indices.chunks_exact(3) {
            for q in 0..3 {
                nbrs[t[q] as usize].push(t[(q + 1) % 3]);
            }
        }
        let (mut count, mut sum, mut sum_mean, mut max, mut max_mean) =
            (0, 0.0, 0.0, 0.0f64, 0.0f64);
        for (v, p) in m.positions.iter().enumerate() {
            let x: [f64; 3] = std::array::from_fn(|a| (p[a] as f64 + 1.0) / h);
            if x.iter().filter(|c| (*c - c.round()).abs() > 1e-4).count() < 2 {
                continue; // on a grid edge
            }
            count += 1;
            // The trilinear interpolant of the cell, and its gradient, at the vertex.
            let c: [usize; 3] = std::array::from_fn(|a| x[a].floor() as usize);
            let u: [f64; 3] = std::array::from_fn(|a| x[a] - c[a] as f64);
            let (mut tv, mut tg) = (0.0f64, [0.0f64; 3]);
            for q in 0..8usize {
                let b = |a: usize| q >> a & 1;
                let fq = vox[c[0] + b(0) + n * (c[1] + b(1) + n * (c[2] + b(2)))] as f64 - 0.5;
                let w = |a: usize| if b(a) == 1 { u[a] } else { 1.0 - u[a] };
                let dw = |a: usize| if b(a) == 1 { 1.0 } else { -1.0 };
                tv += fq * w(0) * w(1) * w(2);
                tg[0] += fq * dw(0) * w(1) * w(2);
                tg[1] += fq * w(0) * dw(1) * w(2);
                tg[2] += fq * w(0) * w(1) * dw(2);
            }
            let off = tv.abs() / tg.iter().map(|g| g * g).sum::<f64>().sqrt();
            assert!(
                off < 1e-4,
                "vertex {v} at {x:?}: {off} voxel off the trilinear surface"
            );
            let ring = &nbrs[v];
            let mean: [f64; 3] = std::array::from_fn(|a| {
                ring.iter()
                    .map(|&w| m.positions[w as usize][a] as f64)
                    .sum::<f64>()
                    / ring.len() as f64
            });
            let (d, d0) = (s.distance(p.map(f64::from), h) / h, s.distance(mean, h) / h);
            (sum, sum_mean, max, max_mean) = (sum + d, sum_mean + d0, max.max(d), max_mean.max(d0));
        }
        let (mean, mean0) = (sum / count as f64, sum_mean / count as f64);
        eprintln!(
            "ML 64³: {count} centre vertices, distance mean {mean:.3} max {max:.3} voxel; \
             their loops' means: {mean0:.3}, {max_mean:.3}"
        );
        assert!(count > 100, "{count}");
        assert!(
            mean < mean0 - 0.02 && max < max_mean,
            "{mean} {max} vs {mean0} {max_mean}"
        );
    }
}
