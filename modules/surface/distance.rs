//! Distance between two triangle meshes (Metro-style: Cignoni, Rocchini & Scopigno, "Metro:
//! measuring error on simplified surfaces", CGF 1998), for the simplifier's report and the
//! mesh benchmark.
//!
//! How it is measured: the sample points of a mesh are its referenced vertices and its
//! triangle centroids; each sample's distance is the exact Euclidean distance to the nearest
//! point of the *other* mesh's triangles (closest point on a triangle after Ericson, "Real-Time
//! Collision Detection", 2005, §5.1.5), found through a uniform grid of the other mesh's
//! triangles searched in growing shells around the sample's cell. Both directions are
//! measured; the Hausdorff distance is the larger of the two one-sided maxima, and the mean is
//! the mean over the samples of both directions. Vertex-and-centroid sampling finds every
//! deviation of one mesh's vertices and triangle middles from the other surface; a deviation
//! strictly inside a large triangle and away from its centroid is seen only from the other
//! side (whose vertices sample it densely when the other mesh is the finer one).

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
    pub mean: f64,
    /// Number of samples (referenced vertices + triangle centroids).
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
    /// Mean over the samples of both directions.
    pub mean: f64,
}

/// Sample points of a mesh: referenced vertices, then triangle centroids.
pub fn samples(mesh: &Mesh) -> Vec<DVec3> {
    let mut used = vec![false; mesh.positions.len()];
    for &i in &mesh.indices {
        used[i as usize] = true;
    }
    let mut s: Vec<DVec3> = mesh
        .positions
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(&p, _)| p64(p))
        .collect();
    s.extend(mesh.triangles().map(|t| {
        let [a, b, c] = t.map(|i| p64(mesh.positions[i as usize]));
        (a + b + c) / 3.0
    }));
    s
}

/// Distances of `from`'s samples to the triangles of `to`.
pub fn one_sided(from: &Mesh, to: &TriangleGrid) -> OneSided {
    let s = samples(from);
    let d: Vec<f64> = s.par_iter().map(|&p| to.distance(p)).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    let mean = if d.is_empty() {
        0.0
    } else {
        d.iter().sum::<f64>() / d.len() as f64
    };
    OneSided {
        max,
        mean,
        samples: d.len(),
    }
}

/// Two-sided distance between two meshes (indices must be in range: `Mesh::validate`).
pub fn mesh_distance(a: &Mesh, b: &Mesh) -> MeshDistance {
    let (ga, gb) = (TriangleGrid::new(a), TriangleGrid::new(b));
    let a_to_b = one_sided(a, &gb);
    let b_to_a = one_sided(b, &ga);
    let n = (a_to_b.samples + b_to_a.samples).max(1) as f64;
    MeshDistance {
        a_to_b,
        b_to_a,
        hausdorff: a_to_b.max.max(b_to_a.max),
        mean: (a_to_b.mean * a_to_b.samples as f64 + b_to_a.mean * b_to_a.samples as f64) / n,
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
