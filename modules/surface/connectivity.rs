//! `surface.connectivity`: connected components of a triangle mesh (triangles that share a
//! vertex belong together, as in VTK's vtkPolyDataConnectivityFilter), and the selection of
//! the largest, the N largest, or those above an area. Components are ranked by area (ties:
//! more triangles first, then the one whose first triangle comes first), so the result does
//! not depend on how the mesh was ordered beyond that last tie-break.
//!
//! Kernel: union–find over vertices through each triangle (path halving), then one pass that
//! labels triangles. [`compact`] keeps a subset of triangles in their input order and the
//! vertices they use, in increasing input index.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::data::Mesh;
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

/// Connected components: a label per triangle, labels `0..count` in order of each
/// component's first triangle.
#[derive(Clone, Debug, PartialEq)]
pub struct Components {
    pub triangle_label: Vec<u32>,
    pub count: usize,
}

fn find(uf: &mut [u32], mut x: u32) -> u32 {
    while uf[x as usize] != x {
        uf[x as usize] = uf[uf[x as usize] as usize];
        x = uf[x as usize];
    }
    x
}

/// Labels the vertex-connected components of `mesh` (indices must be in range).
pub fn components(mesh: &Mesh) -> Components {
    components_of(&mesh.indices, mesh.positions.len())
}

/// [`components`] of a triangle list over `nv` vertices (indices must be below `nv`).
pub fn components_of(indices: &[u32], nv: usize) -> Components {
    let mut uf: Vec<u32> = (0..nv as u32).collect();
    for t in indices.chunks_exact(3) {
        for k in 1..3 {
            let (a, b) = (find(&mut uf, t[0]), find(&mut uf, t[k]));
            if a != b {
                // The smaller index becomes the root: deterministic.
                uf[a.max(b) as usize] = a.min(b);
            }
        }
    }
    label(indices, &mut uf)
}

fn label(indices: &[u32], uf: &mut [u32]) -> Components {
    let mut root_label = vec![u32::MAX; uf.len()];
    let mut count = 0u32;
    let triangle_label = indices
        .chunks_exact(3)
        .map(|t| {
            let r = find(uf, t[0]) as usize;
            if root_label[r] == u32::MAX {
                root_label[r] = count;
                count += 1;
            }
            root_label[r]
        })
        .collect();
    Components {
        triangle_label,
        count: count as usize,
    }
}

/// Area of triangle `t` (f64).
pub fn triangle_area(mesh: &Mesh, t: [u32; 3]) -> f64 {
    let p = |i: u32| {
        let v = mesh.positions[i as usize];
        glam::DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
    };
    let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
    0.5 * (b - a).cross(c - a).length()
}

/// Size of one component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComponentSize {
    pub label: u32,
    pub triangles: usize,
    pub area: f64,
}

/// Components by decreasing area (ties: more triangles, then lower label).
pub fn ranked(mesh: &Mesh, c: &Components) -> Vec<ComponentSize> {
    let mut s: Vec<ComponentSize> = (0..c.count as u32)
        .map(|label| ComponentSize {
            label,
            triangles: 0,
            area: 0.0,
        })
        .collect();
    for (t, &l) in mesh.triangles().zip(&c.triangle_label) {
        let e = &mut s[l as usize];
        e.triangles += 1;
        e.area += triangle_area(mesh, t);
    }
    s.sort_by(|a, b| {
        b.area
            .total_cmp(&a.area)
            .then(b.triangles.cmp(&a.triangles))
            .then(a.label.cmp(&b.label))
    });
    s
}

/// The triangles for which `keep` holds, in input order, with only the vertices they use
/// (normals and scalars carried along).
pub fn compact(mesh: &Mesh, keep: impl Fn(usize) -> bool) -> Mesh {
    let kept: Vec<u32> = mesh
        .triangles()
        .enumerate()
        .filter(|(i, _)| keep(*i))
        .flat_map(|(_, t)| t)
        .collect();
    reindex(mesh, &kept)
}

/// A mesh of the triangles `indices` (into `mesh`'s vertices) with only the vertices they use,
/// in increasing input index; normals and scalars carried along.
pub fn reindex(mesh: &Mesh, indices: &[u32]) -> Mesh {
    let mut map = vec![u32::MAX; mesh.positions.len()];
    for &v in indices {
        map[v as usize] = 0;
    }
    let mut out = Mesh::default();
    let mut scalars = mesh.scalars.as_ref().map(|_| Vec::new());
    for (v, m) in map.iter_mut().enumerate() {
        if *m == 0 {
            *m = out.positions.len() as u32;
            out.positions.push(mesh.positions[v]);
            if let Some(n) = mesh.normals.get(v) {
                out.normals.push(*n);
            }
            if let (Some(dst), Some(src)) = (&mut scalars, &mesh.scalars) {
                dst.push(src[v]);
            }
        }
    }
    if out.normals.len() != out.positions.len() {
        out.normals.clear();
    }
    out.scalars = scalars;
    out.indices = indices.iter().map(|&v| map[v as usize]).collect();
    out
}

/// Which components to keep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Keep {
    /// The one with the largest area.
    Largest,
    /// The `n` largest by area.
    LargestN(u32),
    /// Every component whose area is at least this (world units²).
    MinArea(f64),
    /// All of them (only counts).
    All,
}

/// What [`select`] kept.
#[derive(Clone, Debug, PartialEq)]
pub struct Selection {
    pub mesh: Mesh,
    pub components: usize,
    pub kept: usize,
    /// Areas of the kept components, largest first.
    pub kept_areas: Vec<f64>,
    pub largest_area: f64,
}

/// Keeps the components `keep` selects.
pub fn select(mesh: &Mesh, keep: &Keep) -> Selection {
    let c = components(mesh);
    let r = ranked(mesh, &c);
    let chosen: Vec<&ComponentSize> = match keep {
        Keep::Largest => r.iter().take(1).collect(),
        Keep::LargestN(n) => r.iter().take(*n as usize).collect(),
        Keep::MinArea(a) => r.iter().filter(|s| s.area >= *a).collect(),
        Keep::All => r.iter().collect(),
    };
    let mut on = vec![false; c.count];
    for s in &chosen {
        on[s.label as usize] = true;
    }
    let out = compact(mesh, |t| on[c.triangle_label[t] as usize]);
    Selection {
        mesh: out,
        components: c.count,
        kept: chosen.len(),
        kept_areas: chosen.iter().map(|s| s.area).collect(),
        largest_area: r.first().map_or(0.0, |s| s.area),
    }
}

/// Params of `surface.connectivity`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConnectivityParams {
    pub keep: Keep,
}

impl Default for ConnectivityParams {
    fn default() -> Self {
        ConnectivityParams {
            keep: Keep::Largest,
        }
    }
}

impl ParamRules for ConnectivityParams {
    fn validate(&self) -> Result<(), ParamError> {
        match self.keep {
            Keep::LargestN(0) => Err(ParamError::new(
                "keep",
                "LargestN needs at least 1 component (use All to keep everything)",
            )),
            Keep::MinArea(a) if !(a.is_finite() && a >= 0.0) => Err(ParamError::new(
                "keep",
                format!("MinArea must be a finite area ≥ 0 (world units²), got {a}"),
            )),
            _ => Ok(()),
        }
    }
    fn docs() -> Vec<ParamDoc> {
        vec![ParamDoc {
            name: "keep",
            doc: "Largest | LargestN(n ≥ 1) | MinArea(area ≥ 0, world units²) | All (by area)",
        }]
    }
    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![
            ParamMeta::new(
                "keep",
                "Keep",
                variant(
                    &["Largest", "LargestN", "MinArea", "All"],
                    &[
                        r#""Largest""#,
                        r#"{"LargestN": 2}"#,
                        r#"{"MinArea": 100.0}"#,
                        r#""All""#,
                    ],
                ),
            )
            .doc("components (triangles sharing vertices) ranked by area"),
            ParamMeta::new("keep.LargestN", "Count", integer(1.0, 1e6)),
            ParamMeta::new(
                "keep.MinArea",
                "Min area",
                number(0.0, f64::INFINITY, 1.0, "world units²"),
            ),
        ]
    }
}

/// The `surface.connectivity` module.
pub struct Connectivity;

impl NodeModule for Connectivity {
    type Params = ConnectivityParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "surface.connectivity",
            name: "Connectivity",
            type_version: 1,
            doc: "Connected components of a mesh (shared vertices): keeps the largest, the N largest or those above an area; counts them.",
            inputs: vec![PortSpec::input("mesh", PortType::Mesh, "the mesh")],
            outputs: vec![PortSpec::output(
                "mesh",
                PortType::Mesh,
                "the kept components",
            )],
            sink: false,
        }
    }
    fn run(
        p: &ConnectivityParams,
        inputs: &Inputs,
        _ctx: &RunContext,
    ) -> Result<Outputs, NodeError> {
        p.validate().map_err(|e| e.to_string())?;
        let mesh = inputs.mesh("mesh")?;
        mesh.validate().map_err(|e| format!("input mesh: {e}"))?;
        let s = select(mesh, &p.keep);
        let tris = s.mesh.triangle_count();
        // (+ 0.0: an empty sum of f64 is −0.0.)
        let kept_area: f64 = s.kept_areas.iter().sum::<f64>() + 0.0;
        Ok(Outputs::new()
            .with("mesh", Value::Mesh(Arc::new(s.mesh)))
            .with_info("components", s.components)
            .with_info("kept", s.kept)
            .with_info("kept_triangles", tris)
            .with_info("kept_area", kept_area)
            .with_info("largest_area", s.largest_area))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A UV sphere (closed: poles are single vertices) of `rings × segments`, offset.
    pub fn uv_sphere(c: [f64; 3], r: f64, rings: u32, segs: u32) -> Mesh {
        use std::f64::consts::PI;
        let mut m = Mesh::default();
        m.positions
            .push([c[0] as f32, c[1] as f32, (c[2] + r) as f32]);
        for i in 1..rings {
            let th = PI * i as f64 / rings as f64;
            for j in 0..segs {
                let ph = 2.0 * PI * j as f64 / segs as f64;
                m.positions.push([
                    (c[0] + r * th.sin() * ph.cos()) as f32,
                    (c[1] + r * th.sin() * ph.sin()) as f32,
                    (c[2] + r * th.cos()) as f32,
                ]);
            }
        }
        m.positions
            .push([c[0] as f32, c[1] as f32, (c[2] - r) as f32]);
        let south = m.positions.len() as u32 - 1;
        let ring = |i: u32, j: u32| 1 + (i - 1) * segs + j % segs;
        for j in 0..segs {
            m.indices
                .extend_from_slice(&[0, ring(1, j), ring(1, j + 1)]);
            m.indices
                .extend_from_slice(&[south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
        }
        for i in 1..rings - 1 {
            for j in 0..segs {
                let (a, b, cc, d) = (
                    ring(i, j),
                    ring(i, j + 1),
                    ring(i + 1, j),
                    ring(i + 1, j + 1),
                );
                m.indices.extend_from_slice(&[a, cc, d, a, d, b]);
            }
        }
        m
    }

    /// Concatenates meshes (no welding).
    pub fn concat(parts: &[Mesh]) -> Mesh {
        let mut m = Mesh::default();
        for p in parts {
            let base = m.positions.len() as u32;
            m.positions.extend_from_slice(&p.positions);
            m.indices.extend(p.indices.iter().map(|i| i + base));
        }
        m
    }

    #[test]
    fn two_spheres_and_a_speck() {
        let big = uv_sphere([0.0; 3], 1.0, 16, 32);
        let small = uv_sphere([3.0, 0.0, 0.0], 0.5, 8, 16);
        let speck = uv_sphere([0.0, 3.0, 0.0], 0.05, 4, 6);
        // Small first so the largest is not simply the first one.
        let m = concat(&[small.clone(), speck.clone(), big.clone()]);
        let c = components(&m);
        assert_eq!(c.count, 3);
        let s = select(&m, &Keep::Largest);
        assert_eq!((s.components, s.kept), (3, 1));
        assert_eq!(s.mesh.triangle_count(), big.triangle_count());
        assert_eq!(s.mesh.vertex_count(), big.vertex_count());
        // Same triangles as the big sphere, same positions (compaction keeps order).
        assert_eq!(s.mesh.positions, big.positions);
        assert_eq!(s.mesh.indices, big.indices);
        let s2 = select(&m, &Keep::LargestN(2));
        assert_eq!(s2.kept, 2);
        assert_eq!(
            s2.mesh.triangle_count(),
            big.triangle_count() + small.triangle_count()
        );
        assert!(s2.kept_areas[0] > s2.kept_areas[1]);
        // Area threshold between the small sphere (≈ π) and the speck (≈ 0.03).
        let s3 = select(&m, &Keep::MinArea(0.5));
        assert_eq!(s3.kept, 2);
        let all = select(&m, &Keep::All);
        assert_eq!(all.mesh.triangle_count(), m.triangle_count());
        assert_eq!(
            crate::modules::surface::topology::check(&s.mesh).components,
            1
        );
    }

    #[test]
    fn vertex_sharing_joins_components() {
        // Two triangles touching in one vertex are one component; a separate one is another.
        let m = Mesh {
            positions: vec![
                [0.0; 3],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [-1.0, 0.0, 0.0],
                [0.0, -1.0, 0.0],
                [5.0, 5.0, 5.0],
                [6.0, 5.0, 5.0],
                [5.0, 6.0, 5.0],
            ],
            indices: vec![5, 6, 7, 0, 1, 2, 0, 3, 4],
            ..Default::default()
        };
        let c = components(&m);
        assert_eq!(c.count, 2);
        assert_eq!(c.triangle_label, vec![0, 1, 1]);
    }

    #[test]
    fn bad_params_are_rejected_clearly() {
        let e = ConnectivityParams {
            keep: Keep::LargestN(0),
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("at least 1"), "{e}");
        let e = ConnectivityParams {
            keep: Keep::MinArea(f64::NAN),
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("MinArea"), "{e}");
    }
}
