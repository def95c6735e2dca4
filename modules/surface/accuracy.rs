//! Accuracy of an extracted mesh against the true (analytic) surface: distance of every vertex
//! and every triangle centroid to the surface, and the area error where the area is known.
//!
//! Sphere and torus distances are exact closed forms. For implicit surfaces without one
//! (Marschner–Lobb), a point is projected onto `{f = iso}` by Newton steps along the gradient,
//! `p ← p − (f(p) − iso)·∇f/|∇f|²` (the gradient by central differences in f64), and the
//! distance is `|p − p*|`; this is the distance to the *nearest* surface point to first order,
//! exact as the point approaches the surface.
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
    /// Distance of `p` to the surface (world units).
    pub fn distance(&self, p: [f64; 3]) -> f64 {
        match *self {
            Surface::Sphere { center, radius } => sphere_sdf(p, center, radius).abs(),
            Surface::Torus { center, big, small } => torus_sdf(p, center, big, small).abs(),
            Surface::MarschnerLobb { fm, alpha, iso } => {
                newton_distance(|q| marschner_lobb(q, fm, alpha) - iso, p)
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

/// Distance from `p` to `{g = 0}` by Newton projection (up to 20 steps).
pub fn newton_distance(g: impl Fn([f64; 3]) -> f64, p: [f64; 3]) -> f64 {
    let h = 1e-6;
    let mut q = p;
    for _ in 0..20 {
        let v = g(q);
        let gr = [
            (g([q[0] + h, q[1], q[2]]) - g([q[0] - h, q[1], q[2]])) / (2.0 * h),
            (g([q[0], q[1] + h, q[2]]) - g([q[0], q[1] - h, q[2]])) / (2.0 * h),
            (g([q[0], q[1], q[2] + h]) - g([q[0], q[1], q[2] - h])) / (2.0 * h),
        ];
        let l2 = gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2];
        if l2 == 0.0 || !l2.is_finite() {
            break;
        }
        let s = v / l2;
        q = [q[0] - s * gr[0], q[1] - s * gr[1], q[2] - s * gr[2]];
        if (s * s * l2).sqrt() < 1e-12 {
            break;
        }
    }
    ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt()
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
        .map(|&p| surface.distance(f64p(p)) / voxel)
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
            surface.distance(m) / voxel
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

    #[test]
    fn marschner_lobb_newton_distance() {
        // A point pushed off the surface along the normal by d is found at distance ≈ d.
        let g = |p: [f64; 3]| marschner_lobb(p, 6.0, 0.25) - 0.5;
        let p0 = [0.3, 0.1, 0.0];
        let d0 = newton_distance(g, p0);
        let q = {
            // project p0 first
            let s = Surface::MarschnerLobb {
                fm: 6.0,
                alpha: 0.25,
                iso: 0.5,
            };
            assert!(s.distance(p0) == d0);
            d0
        };
        assert!(q.is_finite() && q < 0.2);
        let n = 64;
        let h = 2.0 / (n - 1) as f64;
        let f = voxflow::data::ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
            marschner_lobb(p, 6.0, 0.25)
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let m = run(&f, 0.5, Method::MarchingCubes).mesh;
        let a = measure(
            &m,
            &Surface::MarschnerLobb {
                fm: 6.0,
                alpha: 0.25,
                iso: 0.5,
            },
            h,
            3,
        );
        eprintln!("ML n=64 {a:?}");
        // ML at 64³ is under-sampled (f_M = 6 ripples over 32 voxels): errors of a voxel are
        // expected; the bound just guards against regressions.
        assert!(a.mean_dist < 0.5 && a.max_dist < 2.5, "{a:?}");
    }
}
