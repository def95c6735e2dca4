//! Distance between two triangle meshes (Metro-style: Cignoni, Rocchini & Scopigno, "Metro:
//! measuring error on simplified surfaces", CGF 1998), for the simplifier's report and the
//! mesh benchmark.
//!
//! How it is measured: the sample points of a mesh are its referenced vertices, its triangle
//! centroids and, in each triangle larger than the other mesh's mean triangle, a barycentric
//! grid about as fine as the other mesh ([`samples`]); each sample's distance is the exact
//! Euclidean distance to the nearest point of the *other* mesh's triangles (closest point on a
//! triangle after Ericson, "Real-Time Collision Detection", 2005, §5.1.5), found through a
//! uniform grid of the other mesh's triangles searched in growing shells around the sample's
//! cell. Both directions are measured; the Hausdorff distance is the larger of the two
//! one-sided maxima (a lower bound of the true one, which a point between samples can exceed
//! by at most the spacing of the samples), and the mean is Metro's: the distance integrated
//! over both meshes by their triangles' samples, over their total area.

use glam::DVec3;
use rayon::prelude::*;
use voxflow::data::Mesh;

fn p64(v: [f32; 3]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

/// The point of triangle `abc` closest to `p` (Ericson 2005, §5.1.5).
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom == 0.0 {
        // Degenerate (collinear) triangle: the nearest of its three edges.
        let seg = |u: DVec3, v: DVec3| {
            let d = v - u;
            let l2 = d.length_squared();
            let t = if l2 > 0.0 {
                ((p - u).dot(d) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            u + d * t
        };
        let cands = [seg(a, b), seg(b, c), seg(c, a)];
        return cands
            .into_iter()
            .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
            .unwrap_or(a);
    }
    let v = vb / denom;
    let w = vc / denom;
    a + ab * v + ac * w
}

/// A uniform grid over a mesh's triangles (each listed in every cell its bounding box
/// overlaps) for nearest-triangle queries.
pub struct TriangleGrid<'a> {
    mesh: &'a Mesh,
    origin: DVec3,
    cell: f64,
    dims: [usize; 3],
    /// CSR: triangles of cell `c` are `tris[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    tris: Vec<u32>,
    /// A sphere around each triangle (centre, radius; f32, the radius rounded up past the
    /// centre's rounding): a triangle whose sphere is farther than the nearest one found so far
    /// is skipped, which halves the time of a query in a cell the surface crosses.
    spheres: Vec<[f32; 4]>,
}

/// Most cells a grid may have (a cell costs 4 bytes plus its triangle list).
const MAX_CELLS: f64 = 16.0e6;

impl<'a> TriangleGrid<'a> {
    /// Builds the grid; cells are about the mean triangle edge, so a cell the surface crosses
    /// holds a few triangles.
    pub fn new(mesh: &'a Mesh) -> Self {
        let nt = mesh.triangle_count();
        let (lo, hi) = mesh
            .bounds()
            .map(|(l, h)| (p64(l), p64(h)))
            .unwrap_or((DVec3::ZERO, DVec3::ZERO));
        let extent = (hi - lo).max(DVec3::splat(1e-9));
        let mut edge_sum = 0.0;
        for t in mesh.triangles() {
            edge_sum +=
                p64(mesh.positions[t[0] as usize]).distance(p64(mesh.positions[t[1] as usize]));
        }
        let mean_edge = if nt > 0 { edge_sum / nt as f64 } else { 1.0 };
        let mut cell = (1.5 * mean_edge).max(extent.max_element() * 1e-4);
        let cells = |c: f64| (extent / c).ceil().max(DVec3::ONE);
        while cells(cell).element_product() > MAX_CELLS {
            cell *= 1.25;
        }
        let d = cells(cell);
        let dims = [d.x as usize, d.y as usize, d.z as usize];
        let mut g = TriangleGrid {
            mesh,
            origin: lo,
            cell,
            dims,
            start: Vec::new(),
            tris: Vec::new(),
            spheres: Vec::new(),
        };
        g.spheres = mesh
            .indices
            .par_chunks_exact(3)
            .map(|t| {
                let [a, b, c] = [t[0], t[1], t[2]].map(|i| p64(mesh.positions[i as usize]));
                let m = (a + b + c) / 3.0;
                let r = a.distance(m).max(b.distance(m)).max(c.distance(m));
                let m32 = m.as_vec3();
                let off = m.distance(m32.as_dvec3());
                let r32 = ((r + off) * (1.0 + 1e-6)) as f32 + f32::MIN_POSITIVE;
                [m32.x, m32.y, m32.z, r32]
            })
            .collect();
        // PASS 1: count triangles per cell; PASS 2: prefix sum; PASS 3: fill.
        let ncell = dims[0] * dims[1] * dims[2];
        let mut count = vec![0u32; ncell + 1];
        let ranges: Vec<([usize; 3], [usize; 3])> = mesh
            .triangles()
            .map(|t| {
                let [a, b, c] = t.map(|i| p64(mesh.positions[i as usize]));
                (g.cell_of(a.min(b).min(c)), g.cell_of(a.max(b).max(c)))
            })
            .collect();
        for (l, h) in &ranges {
            for z in l[2]..=h[2] {
                for y in l[1]..=h[1] {
                    for x in l[0]..=h[0] {
                        count[g.index([x, y, z]) + 1] += 1;
                    }
                }
            }
        }
        for i in 0..ncell {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut tris = vec![0u32; count[ncell] as usize];
        for (ti, (l, h)) in ranges.iter().enumerate() {
            for z in l[2]..=h[2] {
                for y in l[1]..=h[1] {
                    for x in l[0]..=h[0] {
                        let c = g.index([x, y, z]);
                        tris[fill[c] as usize] = ti as u32;
                        fill[c] += 1;
                    }
                }
            }
        }
        g.start = count;
        g.tris = tris;
        g
    }

    fn cell_of(&self, p: DVec3) -> [usize; 3] {
        let q = (p - self.origin) / self.cell;
        [0, 1, 2].map(|a| (q[a].floor().max(0.0) as usize).min(self.dims[a] - 1))
    }

    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    /// Distance from `p` to the nearest triangle (infinite for a mesh without triangles).
    pub fn distance(&self, p: DVec3) -> f64 {
        if self.tris.is_empty() {
            return f64::INFINITY;
        }
        let c = self.cell_of(p);
        let q = (p - self.origin) / self.cell;
        let face = (0..3)
            .map(|a| {
                let f = q[a] - c[a] as f64;
                if (0.0..=1.0).contains(&f) {
                    f.min(1.0 - f)
                } else {
                    0.0
                }
            })
            .fold(f64::INFINITY, f64::min)
            * self.cell;
        let pos = |i: u32| p64(self.mesh.positions[i as usize]);
        let mut best2 = f64::INFINITY;
        let max_r = self.dims.iter().copied().max().unwrap_or(1);
        for r in 0..=max_r {
            let lo = c.map(|v| v.saturating_sub(r));
            let hi = [0, 1, 2].map(|a| (c[a] + r).min(self.dims[a] - 1));
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        let cheb = [x.abs_diff(c[0]), y.abs_diff(c[1]), z.abs_diff(c[2])];
                        if cheb.into_iter().max() != Some(r) {
                            continue; // an inner shell, already searched
                        }
                        let ci = self.index([x, y, z]);
                        let s = self.start[ci] as usize..self.start[ci + 1] as usize;
                        for &t in &self.tris[s] {
                            let [sx, sy, sz, sr] = self.spheres[t as usize];
                            let to_centre = p.distance(DVec3::new(sx as f64, sy as f64, sz as f64));
                            let near = to_centre * (1.0 - 1e-12) - sr as f64;
                            if near > 0.0 && near * near >= best2 {
                                continue;
                            }
                            let k = 3 * t as usize;
                            let ix = &self.mesh.indices[k..k + 3];
                            let q =
                                closest_point_on_triangle(p, pos(ix[0]), pos(ix[1]), pos(ix[2]));
                            best2 = best2.min(q.distance_squared(p));
                        }
                    }
                }
            }
            // Every cell of shell r + 1 lies outside the searched block, whose faces are at
            // least r cells plus p's distance to its own cell's nearest face away (when p is
            // outside the grid, a clamped axis only adds to the distance: count it as 0).
            let reach = r as f64 * self.cell + face;
            if best2 <= reach * reach {
                break;
            }
        }
        best2.sqrt()
    }
}

/// One-sided distances of a mesh's samples to another mesh.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OneSided {
    pub max: f64,
    /// Area-weighted mean (the distance integrated over the mesh, over its area).
    pub mean: f64,
    /// The mesh's area (the weights' sum).
    pub area: f64,
    /// Number of samples ([`samples`]).
    pub samples: usize,
}

/// Distances between meshes `a` and `b` (world units), see the module header.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeshDistance {
    /// Samples of `a` to the triangles of `b`.
    pub a_to_b: OneSided,
    /// Samples of `b` to the triangles of `a`.
    pub b_to_a: OneSided,
    /// `max(a_to_b.max, b_to_a.max)`.
    pub hausdorff: f64,
    /// The distance integrated over both meshes, over their total area (Metro's mean, both
    /// directions).
    pub mean: f64,
}

/// Sample points of a mesh with their area weights, for distances to a mesh whose triangles
/// have mean area `other_area`: the referenced vertices (weight 0: they count for the maximum,
/// not the mean), then for each triangle its centroid and, where it is larger than the other
/// mesh's triangles, the points of a barycentric grid of level n = ⌈√(area / other_area) − ½⌉
/// (at most [`MAX_LEVEL`]) but its corners, the triangle's area shared among them. So the
/// coarse mesh of a simplification is sampled as densely as the fine one: with centroids
/// alone the maximum inside its large triangles went unseen (review36: 0.613 reported where
/// dense sampling found 0.745, on a closed genus-1 mesh at ratio 0.05).
pub fn samples(mesh: &Mesh, other_area: f64) -> Vec<(DVec3, f64)> {
    let mut used = vec![false; mesh.positions.len()];
    for &i in &mesh.indices {
        used[i as usize] = true;
    }
    let mut s: Vec<(DVec3, f64)> = mesh
        .positions
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(&p, _)| (p64(p), 0.0))
        .collect();
    for t in mesh.triangles() {
        let [a, b, c] = t.map(|i| p64(mesh.positions[i as usize]));
        let area = 0.5 * (b - a).cross(c - a).length();
        let n = if other_area > 0.0 && area > other_area {
            ((area / other_area).sqrt() - 0.5)
                .ceil()
                .clamp(1.0, MAX_LEVEL as f64) as usize
        } else {
            1
        };
        let start = s.len();
        s.push(((a + b + c) / 3.0, 0.0));
        if n > 1 {
            for i in 0..=n {
                for j in 0..=n - i {
                    let k = n - i - j;
                    if i == n || j == n || k == n || 3 * i == n && 3 * j == n {
                        continue; // a corner (a vertex sample), or the centroid again
                    }
                    let (u, v, w) = (i as f64, j as f64, k as f64);
                    s.push(((a * u + b * v + c * w) / n as f64, 0.0));
                }
            }
        }
        let w = area / (s.len() - start) as f64;
        for x in &mut s[start..] {
            x.1 = w;
        }
    }
    s
}

/// Finest barycentric grid [`samples`] puts in one triangle (2 144 points).
pub const MAX_LEVEL: usize = 64;

/// Mean triangle area of a mesh (0 without triangles).
fn mean_area(mesh: &Mesh) -> f64 {
    let n = mesh.triangle_count();
    if n == 0 {
        return 0.0;
    }
    let total: f64 = mesh
        .triangles()
        .map(|t| {
            let [a, b, c] = t.map(|i| p64(mesh.positions[i as usize]));
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    total / n as f64
}

/// Distances of `from`'s samples ([`samples`], as dense as `to`'s triangles) to the
/// triangles of `to`: the maximum, and the area-weighted mean (Metro's), with the total area.
pub fn one_sided(from: &Mesh, to: &TriangleGrid) -> OneSided {
    let s = samples(from, mean_area(to.mesh));
    let d: Vec<(f64, f64)> = s.par_iter().map(|&(p, w)| (to.distance(p), w)).collect();
    let max = d.iter().map(|x| x.0).fold(0.0, f64::max);
    let area: f64 = d.iter().map(|x| x.1).sum();
    let mean = if area > 0.0 {
        d.iter().map(|x| x.0 * x.1).sum::<f64>() / area
    } else if d.is_empty() {
        0.0
    } else {
        d.iter().map(|x| x.0).sum::<f64>() / d.len() as f64
    };
    OneSided {
        max,
        mean,
        area,
        samples: d.len(),
    }
}

/// Two-sided distance between two meshes (indices must be in range: `Mesh::validate`).
pub fn mesh_distance(a: &Mesh, b: &Mesh) -> MeshDistance {
    let (ga, gb) = (TriangleGrid::new(a), TriangleGrid::new(b));
    let a_to_b = one_sided(a, &gb);
    let b_to_a = one_sided(b, &ga);
    let area = a_to_b.area + b_to_a.area;
    let mean = if area > 0.0 {
        (a_to_b.mean * a_to_b.area + b_to_a.mean * b_to_a.area) / area
    } else {
        0.5 * (a_to_b.mean + b_to_a.mean)
    };
    MeshDistance {
        a_to_b,
        b_to_a,
        hausdorff: a_to_b.max.max(b_to_a.max),
        mean,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(p: DVec3, m: &Mesh) -> f64 {
        m.triangles()
            .map(|t| {
                let [a, b, c] = t.map(|i| p64(m.positions[i as usize]));
                closest_point_on_triangle(p, a, b, c).distance(p)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// A bumpy grid surface `z = 0.1·sin(3x)·cos(2y)` of `n × n` quads.
    fn sheet(n: usize, dz: f32) -> Mesh {
        let mut m = Mesh::default();
        for j in 0..=n {
            for i in 0..=n {
                let (x, y) = (i as f32 / n as f32, j as f32 / n as f32);
                m.positions
                    .push([x, y, 0.1 * (3.0 * x).sin() * (2.0 * y).cos() + dz]);
            }
        }
        let w = n as u32 + 1;
        for j in 0..n as u32 {
            for i in 0..n as u32 {
                let v = j * w + i;
                m.indices
                    .extend_from_slice(&[v, v + 1, v + w + 1, v, v + w + 1, v + w]);
            }
        }
        m
    }

    #[test]
    fn closest_point_regions() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        // Face, edge and vertex regions.
        let q = closest_point_on_triangle(DVec3::new(0.2, 0.2, 1.0), a, b, c);
        assert!(q.distance(DVec3::new(0.2, 0.2, 0.0)) < 1e-12);
        let q = closest_point_on_triangle(DVec3::new(0.5, -1.0, 0.0), a, b, c);
        assert!(q.distance(DVec3::new(0.5, 0.0, 0.0)) < 1e-12);
        let q = closest_point_on_triangle(DVec3::new(1.0, 1.0, 0.0), a, b, c);
        assert!(q.distance(DVec3::new(0.5, 0.5, 0.0)) < 1e-12);
        let q = closest_point_on_triangle(DVec3::new(-1.0, -1.0, 3.0), a, b, c);
        assert_eq!(q, a);
        // Degenerate triangle: nearest point of the segment.
        let q = closest_point_on_triangle(DVec3::new(0.5, 1.0, 0.0), a, b, DVec3::X * 0.5);
        assert!(q.distance(DVec3::new(0.5, 0.0, 0.0)) < 1e-12);
    }

    #[test]
    fn grid_query_equals_brute_force() {
        let m = sheet(20, 0.0);
        let g = TriangleGrid::new(&m);
        let mut s = 1u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..500 {
            // Points near the sheet, and far outside its bounding box.
            let p = DVec3::new(rnd() * 3.0 - 1.0, rnd() * 3.0 - 1.0, rnd() * 2.0 - 1.0);
            let (d, e) = (g.distance(p), brute(p, &m));
            assert!((d - e).abs() < 1e-9, "{p}: grid {d}, brute force {e}");
        }
    }

    /// A deviation inside a large triangle, away from its centroid, is found: a flat square of
    /// two triangles against a fine one with a hole of radius 0.2 in the middle. The square's
    /// centroids (√2/6 ≈ 0.236 from the centre) lie on the fine mesh; its centre lies 0.2
    /// from it (less the cells' staircase). Vertices and centroids alone gave 0.
    #[test]
    fn a_coarse_triangle_is_sampled_as_densely_as_the_fine_mesh() {
        let mut fine = sheet(40, 0.0);
        fine.positions.iter_mut().for_each(|p| p[2] = 0.0);
        let keep: Vec<u32> = fine
            .indices
            .chunks_exact(3)
            .filter(|t| {
                let c = t.iter().fold([0.0f32; 2], |c, &i| {
                    let p = fine.positions[i as usize];
                    [c[0] + p[0] / 3.0, c[1] + p[1] / 3.0]
                });
                (c[0] - 0.5).hypot(c[1] - 0.5) > 0.2
            })
            .flatten()
            .copied()
            .collect();
        fine.indices = keep;
        let coarse = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            indices: vec![0, 1, 2, 0, 2, 3],
            ..Default::default()
        };
        let d = mesh_distance(&fine, &coarse);
        assert!(d.a_to_b.max < 1e-6, "{d:?}");
        assert!(d.b_to_a.max > 0.17 && d.b_to_a.max <= 0.2, "{d:?}");
        // The coarse side's grid is about as fine as the fine mesh (level 40 in each half).
        assert!(d.b_to_a.samples > 1500, "{d:?}");
        // Area-weighted means: the fine side lies on the square (0), the square's mean is its
        // hole's: ∫ over the disc of (0.2 − r) / 1 = π·0.2³/3 ≈ 0.0084 (staircase aside).
        assert!((d.b_to_a.mean - 0.0084).abs() < 0.003, "{d:?}");
        assert!((d.b_to_a.area - 1.0).abs() < 1e-9, "{d:?}");
    }

    #[test]
    fn offset_copy_is_at_its_offset() {
        // A copy lifted by 0.01 along z: every sample of either is ≈ 0.01 from the other
        // (slightly less where the sheet slopes: the normal distance is 0.01·cos θ).
        let (a, b) = (sheet(16, 0.0), sheet(16, 0.01));
        let d = mesh_distance(&a, &b);
        assert!(d.hausdorff <= 0.01 + 1e-6 && d.hausdorff > 0.0099, "{d:?}");
        assert!(d.mean > 0.009 && d.mean <= 0.01 + 1e-6, "{d:?}");
        assert_eq!(d.a_to_b.samples, 17 * 17 + 16 * 16 * 2);
        let same = mesh_distance(&a, &a);
        assert!(same.hausdorff < 1e-6, "{same:?}");
    }
}
