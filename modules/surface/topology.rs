//! Mesh topology checks: watertightness, edge and vertex manifoldness, orientation
//! consistency, Euler characteristic, connected components, degenerate, zero-area and
//! duplicate triangles. Used by the isosurface tests and the benchmark; independent of how the
//! mesh was made.

use std::collections::HashMap;

use voxflow::data::Mesh;

/// What [`check`] found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TopologyReport {
    pub vertices: usize,
    pub triangles: usize,
    /// Undirected edges.
    pub edges: usize,
    /// Edges used by exactly one triangle.
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Two-triangle edges traversed in the same direction by both (inconsistent winding).
    pub misoriented_edges: usize,
    /// Vertices whose triangles do not form a single fan.
    pub non_manifold_vertices: usize,
    /// Triangles with a repeated index.
    pub degenerate: usize,
    /// Triangles with zero area (f64 cross product of the f32 positions).
    pub zero_area: usize,
    /// Triangles with the same vertex set as an earlier one.
    pub duplicates: usize,
    /// Vertices no triangle uses.
    pub unreferenced: usize,
    /// Positions or normals that are not finite.
    pub non_finite: usize,
    /// Connected components (over triangles).
    pub components: usize,
    /// V − E + F over referenced vertices.
    pub euler: i64,
}

impl TopologyReport {
    /// No boundary, every edge shared by exactly two consistently oriented triangles.
    pub fn is_watertight(&self) -> bool {
        self.boundary_edges == 0 && self.non_manifold_edges == 0 && self.misoriented_edges == 0
    }
    /// Watertight, vertex-manifold, and free of degenerate/duplicate/zero-area triangles.
    pub fn is_closed_manifold(&self) -> bool {
        self.is_watertight() && self.is_clean() && self.non_manifold_vertices == 0
    }
    /// A (possibly open) manifold: each edge used by ≤ 2 triangles, consistently oriented,
    /// vertex-manifold.
    pub fn is_manifold_with_boundary(&self) -> bool {
        self.non_manifold_edges == 0
            && self.misoriented_edges == 0
            && self.non_manifold_vertices == 0
    }
    /// No degenerate, zero-area or duplicate triangles, no non-finite values.
    pub fn is_clean(&self) -> bool {
        self.degenerate == 0 && self.zero_area == 0 && self.duplicates == 0 && self.non_finite == 0
    }
}

/// Checks `mesh` (indices must be in range; see `Mesh::validate`).
pub fn check(mesh: &Mesh) -> TopologyReport {
    let nv = mesh.positions.len();
    let mut r = TopologyReport {
        vertices: nv,
        triangles: mesh.triangle_count(),
        ..Default::default()
    };
    r.non_finite = mesh
        .positions
        .iter()
        .chain(&mesh.normals)
        .filter(|p| p.iter().any(|x| !x.is_finite()))
        .count();
    // Directed edge → count; undirected edge → (count, directed count a<b minus b<a).
    let mut und: HashMap<(u32, u32), (u32, i32)> = HashMap::new();
    let mut seen: HashMap<[u32; 3], ()> = HashMap::new();
    let mut used = vec![false; nv];
    let mut uf: Vec<u32> = (0..nv as u32).collect();
    fn find(uf: &mut [u32], mut x: u32) -> u32 {
        while uf[x as usize] != x {
            uf[x as usize] = uf[uf[x as usize] as usize];
            x = uf[x as usize];
        }
        x
    }
    // For vertex manifoldness: per vertex, the link edges (next → prev around it).
    let mut link: Vec<(u32, u32, u32)> = Vec::with_capacity(mesh.indices.len());
    for t in mesh.triangles() {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            r.degenerate += 1;
            continue;
        }
        let p = |i: u32| {
            let v = mesh.positions[i as usize];
            [v[0] as f64, v[1] as f64, v[2] as f64]
        };
        let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        if n == [0.0; 3] {
            r.zero_area += 1;
        }
        let mut s = t;
        s.sort_unstable();
        if seen.insert(s, ()).is_some() {
            r.duplicates += 1;
        }
        for q in 0..3 {
            let (x, y) = (t[q], t[(q + 1) % 3]);
            let key = (x.min(y), x.max(y));
            let e = und.entry(key).or_insert((0, 0));
            e.0 += 1;
            e.1 += if x < y { 1 } else { -1 };
            used[x as usize] = true;
            link.push((t[q], t[(q + 1) % 3], t[(q + 2) % 3]));
        }
        let (ra, rb, rc) = (
            find(&mut uf, t[0]),
            find(&mut uf, t[1]),
            find(&mut uf, t[2]),
        );
        uf[rb as usize] = ra;
        let rc = find(&mut uf, rc);
        let ra = find(&mut uf, ra);
        uf[rc as usize] = ra;
    }
    r.edges = und.len();
    for &(cnt, dir) in und.values() {
        match cnt {
            1 => r.boundary_edges += 1,
            2 => {
                if dir != 0 {
                    r.misoriented_edges += 1
                }
            }
            _ => r.non_manifold_edges += 1,
        }
    }
    r.unreferenced = used.iter().filter(|&&u| !u).count();
    let mut roots = std::collections::HashSet::new();
    for v in 0..nv as u32 {
        if used[v as usize] {
            roots.insert(find(&mut uf, v));
        }
    }
    r.components = roots.len();
    // Vertex manifoldness: around vertex v, map next→prev of each triangle; the fan must be a
    // single chain (open at a boundary) or a single cycle.
    link.sort_unstable();
    let mut g = 0;
    while g < link.len() {
        let mut h = g;
        while h < link.len() && link[h].0 == link[g].0 {
            h += 1;
        }
        let fan = &link[g..h];
        let mut next: HashMap<u32, u32> = HashMap::new();
        let mut has_prev: HashMap<u32, u32> = HashMap::new();
        let mut bad = false;
        for &(_, a, b) in fan {
            if next.insert(a, b).is_some() {
                bad = true;
            }
            *has_prev.entry(b).or_insert(0) += 1;
        }
        if !bad {
            // Start at a vertex with no predecessor (boundary) or anywhere (closed fan).
            let start = fan
                .iter()
                .map(|x| x.1)
                .find(|a| !has_prev.contains_key(a))
                .unwrap_or(fan[0].1);
            let mut cur = start;
            let mut steps = 0;
            while let Some(&nx) = next.get(&cur) {
                steps += 1;
                cur = nx;
                if cur == start || steps > fan.len() {
                    break;
                }
            }
            if steps != fan.len() {
                bad = true;
            }
        }
        if bad {
            r.non_manifold_vertices += 1;
        }
        g = h;
    }
    let used_v = nv - r.unreferenced;
    r.euler = used_v as i64 - r.edges as i64 + (r.triangles - r.degenerate) as i64;
    r
}

/// Splits every vertex whose triangles form more than one fan (triangles around it joined
/// through the edges they share) into one vertex per fan, at the same position: two sheets
/// that touch at a single vertex (a pinch) become two boundaries. The first fan, in index
/// order, keeps the vertex; each other gets a copy (position, normal, scalar) appended.
/// Deterministic. Returns the number of vertices added.
pub fn split_pinched_vertices(mesh: &mut Mesh) -> usize {
    let nv = mesh.positions.len();
    // Corners (positions in `indices`) of each vertex, grouped by vertex.
    let mut start = vec![0usize; nv + 1];
    for &v in &mesh.indices {
        start[v as usize + 1] += 1;
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut corners = vec![0usize; mesh.indices.len()];
    for (c, &v) in mesh.indices.iter().enumerate() {
        corners[fill[v as usize]] = c;
        fill[v as usize] += 1;
    }
    let mut added = 0;
    let (mut uf, mut seen) = (Vec::new(), Vec::new());
    for v in 0..nv {
        let cs = &corners[start[v]..start[v + 1]];
        if cs.len() < 2 {
            continue;
        }
        // Union–find over the corners: two triangles at v are in one fan when they share
        // another vertex w (the edge v–w).
        uf.clear();
        uf.extend(0..cs.len());
        fn root(uf: &mut [usize], mut k: usize) -> usize {
            while uf[k] != k {
                uf[k] = uf[uf[k]];
                k = uf[k];
            }
            k
        }
        seen.clear();
        for (k, &c) in cs.iter().enumerate() {
            let t = c / 3 * 3;
            for w in [t, t + 1, t + 2].map(|q| mesh.indices[q]) {
                if w as usize == v {
                    continue;
                }
                match seen.iter().find(|&&(x, _)| x == w) {
                    Some(&(_, k2)) => {
                        let (a, b) = (root(&mut uf, k), root(&mut uf, k2));
                        uf[a.max(b)] = a.min(b);
                    }
                    None => seen.push((w, k)),
                }
            }
        }
        let first = root(&mut uf, 0);
        // A new vertex per other fan, in the order of the fans' first corners.
        let mut copies: Vec<(usize, u32)> = Vec::new();
        for (k, &c) in cs.iter().enumerate() {
            let r = root(&mut uf, k);
            if r == first {
                continue;
            }
            let id = match copies.iter().find(|&&(x, _)| x == r) {
                Some(&(_, id)) => id,
                None => {
                    let id = mesh.positions.len() as u32;
                    mesh.positions.push(mesh.positions[v]);
                    if mesh.normals.len() == nv + added {
                        mesh.normals.push(mesh.normals[v]);
                    }
                    if let Some(s) = mesh.scalars.as_mut() {
                        s.push(s[v]);
                    }
                    added += 1;
                    copies.push((r, id));
                    id
                }
            };
            mesh.indices[c] = id;
        }
    }
    added
}

/// Total area of the mesh (f64 accumulation).
pub fn area(mesh: &Mesh) -> f64 {
    mesh.triangles()
        .map(|t| {
            let p = |i: u32| {
                let v = mesh.positions[i as usize];
                [v[0] as f64, v[1] as f64, v[2] as f64]
            };
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
        })
        .sum()
}

/// Signed volume enclosed (divergence theorem); positive when triangles are counter-clockwise
/// seen from outside a closed surface.
pub fn signed_volume(mesh: &Mesh) -> f64 {
    mesh.triangles()
        .map(|t| {
            let p = |i: u32| {
                let v = mesh.positions[i as usize];
                [v[0] as f64, v[1] as f64, v[2] as f64]
            };
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]))
                / 6.0
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinched_vertices_split_into_one_per_fan() {
        // Two triangles touching only at vertex 0, and a third sharing an edge with the first.
        let mut m = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [-1.0, 0.0, 0.5],
                [0.0, -1.0, 0.5],
                [1.0, 1.0, 0.0],
            ],
            normals: vec![[0.0, 0.0, 1.0]; 6],
            indices: vec![0, 1, 2, 0, 3, 4, 1, 5, 2],
            scalars: Some(vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]),
        };
        assert_eq!(check(&m).non_manifold_vertices, 1);
        assert_eq!(split_pinched_vertices(&mut m), 1);
        assert_eq!(m.indices, vec![0, 1, 2, 6, 3, 4, 1, 5, 2]);
        assert_eq!(m.positions[6], m.positions[0]);
        assert_eq!(
            (m.normals.len(), m.scalars.as_ref().map(|s| s[6])),
            (7, Some(0.0))
        );
        let r = check(&m);
        assert!(r.is_manifold_with_boundary(), "{r:?}");
        // Nothing to split: unchanged.
        let mut t = tetra();
        let before = t.clone();
        assert_eq!(split_pinched_vertices(&mut t), 0);
        assert_eq!(t, before);
    }

    fn tetra() -> Mesh {
        Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            normals: vec![],
            indices: vec![0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3],
            scalars: None,
        }
    }

    #[test]
    fn closed_tetrahedron() {
        let r = check(&tetra());
        assert!(r.is_closed_manifold(), "{r:?}");
        assert_eq!(r.euler, 2);
        assert_eq!(r.components, 1);
        assert!((signed_volume(&tetra()) - 1.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn detects_defects() {
        let mut m = tetra();
        m.indices.truncate(9);
        let r = check(&m);
        assert_eq!(r.boundary_edges, 3);
        assert!(!r.is_watertight() && r.is_manifold_with_boundary());
        let mut m = tetra();
        m.indices[0..3].copy_from_slice(&[0, 1, 2]); // flipped face
        assert!(check(&m).misoriented_edges > 0);
        let mut m = tetra();
        m.indices.extend_from_slice(&[0, 2, 1]);
        assert_eq!(check(&m).duplicates, 1);
        let mut m = tetra();
        m.indices.extend_from_slice(&[0, 0, 1]);
        assert_eq!(check(&m).degenerate, 1);
    }
}
