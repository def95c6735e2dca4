//! `surface.measure`: area, enclosed volume, components, boundary and non-manifold edges and
//! the Euler characteristic of a mesh, per connected component and in total; into the node's
//! info (`report.json`) and a CSV file.
//!
//! Kernel: components as in [`super::connectivity`]; undirected edges as sorted 64-bit keys
//! (`min << 32 | max`), counted by runs after one sort: an edge used once is a boundary edge,
//! more than twice a non-manifold edge. Area is the f64 sum of `|e₁ × e₂|/2`; the enclosed
//! volume of a component is the divergence-theorem sum `Σ a·(b × c)/6` about the mesh's
//! bounding-box centre (any origin gives the same value on a closed surface; a near one keeps
//! the f64 sum well conditioned), reported for closed components only (no boundary and no
//! non-manifold edge: otherwise "enclosed" means nothing), as a magnitude and signed (the
//! sign tells the orientation). The total volume is that of the region all closed components
//! bound together, `|Σ signed|`: a cavity's surface faces the other way and subtracts (an
//! isosurface's components are oriented alike). Euler characteristic `V − E + F`
//! counts referenced vertices; triangles with a repeated index are counted apart as degenerate
//! and take no part in E or F. Also counted: zero-area triangles (distinct indices, corners
//! at one position or on one line: f32 positions far from the origin can merge vertices a
//! fraction of a voxel apart) and coincident vertices (a referenced vertex at the position
//! of another: cracks and zero-area triangles come from them).

use glam::DVec3;
use serde::{Deserialize, Serialize};
use voxflow::data::Mesh;
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext,
};

use super::connectivity;

/// Measures of one connected component (or of the whole mesh).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Measures {
    pub triangles: usize,
    /// Referenced vertices.
    pub vertices: usize,
    /// Undirected edges.
    pub edges: usize,
    pub area: f64,
    /// Enclosed volume of the closed components (≥ 0); `None` for an open component. In the
    /// total, `|Σ signed_volume|`: cavities subtract.
    pub volume: Option<f64>,
    /// The same, signed: positive when the triangles are counter-clockwise seen from outside
    /// (normals outward), negative when they face inward (marching cubes orients toward
    /// higher values, so a bright object in a dark volume comes out inward).
    pub signed_volume: Option<f64>,
    pub boundary_edges: usize,
    pub non_manifold_edges: usize,
    /// Triangles with a repeated vertex index (not in E, F).
    pub degenerate: usize,
    /// Triangles with three distinct indices and zero area (in E, F).
    pub zero_area: usize,
    /// Referenced vertices at exactly the position of another referenced vertex (each after
    /// the first at a position counts).
    pub coincident_vertices: usize,
    /// `V − E + F`.
    pub euler: i64,
    pub components: usize,
    /// Components without boundary or non-manifold edges.
    pub closed_components: usize,
}

impl Measures {
    /// Handles of a closed component, `(2 − χ) / 2` (it is orientable: a closed surface in
    /// space is); `None` for an open or non-manifold one, or several components.
    pub fn genus(&self) -> Option<u64> {
        let closed = self.components == 1
            && self.triangles > 0
            && self.boundary_edges == 0
            && self.non_manifold_edges == 0;
        let twice = 2 - self.euler;
        (closed && twice >= 0 && twice % 2 == 0).then_some(twice as u64 / 2)
    }
}

/// Fewest triangles a closed orientable triangle mesh of genus `g` can have. A closed triangle
/// mesh has `F = 2V − 2χ = 2V + 4g − 4` triangles, so the fewest vertices give the fewest
/// triangles: 4 for a sphere (a tetrahedron), else Heawood's bound ⌈(7 + √(1 + 48g)) / 2⌉,
/// which Ringel and Jungerman showed to be reached for every genus but 2 (10 vertices). So
/// every handle costs at least 4 triangles: a simplification that keeps the handles of a
/// noisy surface cannot go below about 4 per handle, whatever it does.
pub fn min_triangles_for_genus(g: u64) -> u64 {
    let v = match g {
        0 => 4,
        2 => 10,
        _ => {
            // The least v ≥ 4 with (2v − 7)² ≥ 1 + 48g, from the float estimate.
            let need = 1 + 48 * g;
            let mut v = (((7.0 + (need as f64).sqrt()) / 2.0).ceil() as u64).max(4);
            while v > 4 && (2 * v - 9).pow(2) >= need {
                v -= 1;
            }
            while (2 * v - 7).pow(2) < need {
                v += 1;
            }
            v
        }
    };
    2 * v + 4 * g - 4
}

/// Per-component measures (largest area first) and the totals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshMeasures {
    pub components: Vec<Measures>,
    /// Sums over components; `signed_volume` sums the closed ones and `volume` is its
    /// magnitude (`None` when none is closed).
    pub total: Measures,
}

/// Measures `mesh` (indices must be in range: `Mesh::validate`).
pub fn measure(mesh: &Mesh) -> MeshMeasures {
    let c = connectivity::components(mesh);
    let nc = c.count;
    let mut per = vec![
        Measures {
            components: 1,
            ..Default::default()
        };
        nc
    ];
    let centre = mesh
        .bounds()
        .map(|(l, h)| {
            (DVec3::from_array(l.map(|v| v as f64)) + DVec3::from_array(h.map(|v| v as f64))) * 0.5
        })
        .unwrap_or(DVec3::ZERO);
    let p = |i: u32| {
        let v = mesh.positions[i as usize];
        DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64) - centre
    };
    let mut vlabel = vec![u32::MAX; mesh.positions.len()];
    let mut vol = vec![0f64; nc];
    let mut edges: Vec<u64> = Vec::with_capacity(mesh.indices.len());
    for (t, &l) in mesh.triangles().zip(&c.triangle_label) {
        let m = &mut per[l as usize];
        for v in t {
            vlabel[v as usize] = l;
        }
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            m.degenerate += 1;
            continue;
        }
        m.triangles += 1;
        let (a, b, cc) = (p(t[0]), p(t[1]), p(t[2]));
        let twice = (b - a).cross(cc - a).length();
        m.area += 0.5 * twice;
        // Zero only for corners on one line up to rounding; exactly so for coincident ones.
        if twice == 0.0 {
            m.zero_area += 1;
        }
        vol[l as usize] += a.dot(b.cross(cc)) / 6.0;
        for k in 0..3 {
            let (x, y) = (t[k], t[(k + 1) % 3]);
            edges.push(((x.min(y) as u64) << 32) | x.max(y) as u64);
        }
    }
    for &l in vlabel.iter().filter(|&&l| l != u32::MAX) {
        per[l as usize].vertices += 1;
    }
    // Coincident vertices: referenced vertices sorted by their coordinates' bits (−0 and +0
    // apart, which no mesh here writes).
    let mut at: Vec<([u32; 3], u32)> = vlabel
        .iter()
        .enumerate()
        .filter(|&(_, &l)| l != u32::MAX)
        .map(|(i, _)| (mesh.positions[i].map(f32::to_bits), i as u32))
        .collect();
    at.sort_unstable();
    for w in at.windows(2) {
        if w[0].0 == w[1].0 {
            per[vlabel[w[1].1 as usize] as usize].coincident_vertices += 1;
        }
    }
    edges.sort_unstable();
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j] == edges[i] {
            j += 1;
        }
        let m = &mut per[vlabel[(edges[i] >> 32) as usize] as usize];
        m.edges += 1;
        match j - i {
            1 => m.boundary_edges += 1,
            2 => {}
            _ => m.non_manifold_edges += 1,
        }
        i = j;
    }
    let mut total = Measures::default();
    for (m, v) in per.iter_mut().zip(&vol) {
        m.euler = m.vertices as i64 - m.edges as i64 + m.triangles as i64;
        if m.boundary_edges == 0 && m.non_manifold_edges == 0 && m.triangles > 0 {
            m.volume = Some(v.abs());
            m.signed_volume = Some(*v);
            m.closed_components = 1;
        }
        total.triangles += m.triangles;
        total.vertices += m.vertices;
        total.edges += m.edges;
        total.area += m.area;
        total.boundary_edges += m.boundary_edges;
        total.non_manifold_edges += m.non_manifold_edges;
        total.degenerate += m.degenerate;
        total.zero_area += m.zero_area;
        total.coincident_vertices += m.coincident_vertices;
        total.euler += m.euler;
        total.components += 1;
        total.closed_components += m.closed_components;
        if let Some(s) = m.signed_volume {
            total.signed_volume = Some(total.signed_volume.unwrap_or(0.0) + s);
        }
    }
    total.volume = total.signed_volume.map(f64::abs);
    per.sort_by(|a, b| {
        b.area
            .total_cmp(&a.area)
            .then(b.triangles.cmp(&a.triangles))
    });
    MeshMeasures {
        components: per,
        total,
    }
}

/// CSV header of [`to_csv`].
pub const CSV_HEADER: &str = "component,triangles,vertices,edges,area,volume,signed_volume,closed,boundary_edges,non_manifold_edges,degenerate,euler,zero_area,coincident_vertices";

/// A row of [`CSV_HEADER`]. Areas and volumes keep every digit that reads back as the same
/// f64 ([`voxflow::util::num`]): `{:.6}` had written a 2.4 µm particle measured in mm as
/// volume `0.000000` (review 34). An empty mesh is not `closed`.
fn csv_row(name: &str, m: &Measures) -> String {
    use voxflow::util::num;
    format!(
        "{name},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        m.triangles,
        m.vertices,
        m.edges,
        num(m.area),
        m.volume.map_or(String::new(), num),
        m.signed_volume.map_or(String::new(), num),
        m.components > 0 && m.closed_components == m.components,
        m.boundary_edges,
        m.non_manifold_edges,
        m.degenerate,
        m.euler,
        m.zero_area,
        m.coincident_vertices
    )
}

/// One row per component (largest area first, numbered from 1) and a `total` row.
pub fn to_csv(m: &MeshMeasures) -> String {
    let mut s = format!("{CSV_HEADER}\n");
    for (i, c) in m.components.iter().enumerate() {
        s.push_str(&csv_row(&(i + 1).to_string(), c));
        s.push('\n');
    }
    s.push_str(&csv_row("total", &m.total));
    s.push('\n');
    s
}

/// Params of `surface.measure`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasureParams {
    /// CSV file; a relative path goes to the run's output folder (`voxflow run --out`).
    pub path: String,
}

impl Default for MeasureParams {
    fn default() -> Self {
        MeasureParams {
            path: "measure.csv".into(),
        }
    }
}

impl ParamRules for MeasureParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.path.trim().is_empty() {
            return Err(ParamError::new("path", "must not be empty"));
        }
        if !self.path.to_ascii_lowercase().ends_with(".csv") {
            return Err(ParamError::new(
                "path",
                format!("`{}` must end in .csv", self.path),
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![ParamDoc {
            name: "path",
            doc: "CSV file (.csv), relative to the output folder",
        }]
    }
    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![ParamMeta::new("path", "CSV file", save_path(&["csv"]))
            .doc("one row per component and a total; relative paths go to the run's output folder")]
    }
}

/// The `surface.measure` module (a sink: it writes the CSV).
pub struct Measure;

impl NodeModule for Measure {
    type Params = MeasureParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "surface.measure",
            name: "Measure surface",
            type_version: 1,
            doc: "Area, enclosed volume (closed components), components, boundary and non-manifold edges, non-manifold vertices, Euler characteristic: into report.json and a CSV.",
            inputs: vec![PortSpec::input("mesh", PortType::Mesh, "the mesh to measure")],
            outputs: vec![],
            sink: true,
        }
    }
    fn run(p: &MeasureParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        p.validate().map_err(|e| e.to_string())?;
        let mesh = inputs.mesh("mesh")?;
        mesh.validate().map_err(|e| format!("input mesh: {e}"))?;
        let m = measure(mesh);
        let path = ctx.resolve_output(&p.path)?;
        voxflow::util::write_atomic(&path, to_csv(&m).as_bytes())
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        let t = &m.total;
        // A vertex where two fans of triangles meet (two holes around NaN cells touching
        // there) is non-manifold though every edge is: counted apart, as checkers do.
        let fans = super::topology::check(mesh).non_manifold_vertices;
        // Vertices merged by f32 (a surface far from the origin at a fine spacing): the
        // measures are the stored mesh's, which is coarser than the surface (review 34: area
        // 2.4× that of the same data at the origin, with only info counts to say so).
        let merged = (t.zero_area > 0 || t.coincident_vertices > 0).then(|| {
            format!(
                "{} zero-area triangle(s) and {} coincident vertices: where vertices coincide \
                 (f32 coordinates merge them far from the origin at a fine spacing, as \
                 surface.isosurface's note then says), area and volume are those of the stored, \
                 coarser mesh; a field moved nearer the origin keeps them apart",
                t.zero_area, t.coincident_vertices
            )
        });
        let out = Outputs::new()
            .with_info("area", t.area)
            .with_info("volume", t.volume)
            .with_info("signed_volume", t.signed_volume)
            .with_info("components", t.components)
            .with_info("closed_components", t.closed_components)
            .with_info("boundary_edges", t.boundary_edges)
            .with_info("non_manifold_edges", t.non_manifold_edges)
            .with_info("non_manifold_vertices", fans)
            .with_info("degenerate", t.degenerate)
            .with_info("zero_area", t.zero_area)
            .with_info("coincident_vertices", t.coincident_vertices)
            .with_info("euler", t.euler)
            .with_info("triangles", t.triangles)
            .with_info("vertices", t.vertices)
            // As `files` in report.json lists it: the path given, relative to `--out`.
            .with_info("csv", p.path.clone());
        Ok(match merged {
            Some(n) => out.with_note(n),
            None => out,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modules::surface::connectivity::tests::{concat, uv_sphere};
    use crate::modules::surface::mc::{extract, IsoOptions, Method, Normals};
    use crate::modules::surface::topology;
    use voxflow::data::ScalarField;

    fn mc(n: usize, sdf: impl Fn([f64; 3]) -> f64 + Sync) -> (Mesh, f64) {
        let h = 2.0 / (n - 1) as f64;
        let f = ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], sdf).unwrap();
        let o = IsoOptions {
            method: Method::MarchingCubes,
            normals: Normals::Gradient,
            threads: Some(1),
        };
        (extract(&f, 0.0, &o, None, &|| false).unwrap().mesh, h)
    }

    /// The minimal triangulations known in closed form: tetrahedron (g 0), Császár's torus (7
    /// vertices, 14 triangles), genus 2 (10 vertices: Heawood's 9 is not reached), genus 3 (10
    /// vertices, Dyck's map), genus 6 (12 vertices: K₁₂ embeds); and marching-cubes meshes of a
    /// sphere and a torus give genus 0 and 1.
    #[test]
    fn genus_and_fewest_triangles_of_a_genus() {
        let f = min_triangles_for_genus;
        assert_eq!(
            [f(0), f(1), f(2), f(3), f(6)],
            [4, 14, 2 * 10 + 4, 2 * 10 + 8, 2 * 12 + 20]
        );
        for g in 1..5000u64 {
            // F = 2V + 4g − 4 with V the least integer ≥ (7 + √(1 + 48g)) / 2 (but for g = 2).
            let v = (f(g) + 4 - 4 * g) / 2;
            let h = (7.0 + (1.0 + 48.0 * g as f64).sqrt()) / 2.0;
            if g != 2 {
                assert!(
                    v as f64 >= h - 1e-9 && (v as f64) < h + 1.0 - 1e-9,
                    "g {g}: v {v}, {h}"
                );
            }
            assert!(f(g) > f(g - 1) && f(g) >= 4 * g, "g {g}");
        }
        let (sphere, _) = mc(32, |p| super::super::accuracy::sphere_sdf(p, [0.0; 3], 0.7));
        let (torus, _) = mc(48, |p| {
            super::super::accuracy::torus_sdf(p, [0.0; 3], 0.55, 0.2)
        });
        assert_eq!(measure(&sphere).components[0].genus(), Some(0));
        assert_eq!(measure(&torus).components[0].genus(), Some(1));
        // Open: no genus.
        let mut open = sphere.clone();
        open.indices.truncate(open.indices.len() - 3);
        assert_eq!(measure(&open).components[0].genus(), None);
    }

    /// Sphere of radius R = 0.7 by marching cubes, h = 2/95 (R ≈ 33 voxels). Vertices lie on
    /// the sphere to O(h²/(8R)) (the isosurface tests bound it by ≈ 0.004 voxel); the chordal
    /// mesh is inscribed, so its area and volume fall short of 4πR², 4πR³/3 by the sagitta of
    /// triangles of edge ℓ ≲ h: relative ≈ ℓ²/(4R²)·c, c ≲ 1 → ≲ 2.3e-4·(ℓ/h)². Tolerances
    /// 0.5 % (area) and 0.5 % (volume) leave room for MC's uneven triangles while catching a
    /// wrong formula (a factor, a missing 1/2 or 1/6, a sign).
    #[test]
    fn sphere_area_volume_and_euler_characteristic() {
        let c = [0.0123, -0.0311, 0.0217];
        let r = 0.7;
        let (m, _) = mc(96, |p| super::super::accuracy::sphere_sdf(p, c, r));
        let x = measure(&m);
        let t = &x.total;
        use std::f64::consts::PI;
        let (a, v) = (4.0 * PI * r * r, 4.0 / 3.0 * PI * r * r * r);
        eprintln!("sphere: {t:?}, exact area {a}, volume {v}");
        assert!((t.area - a).abs() < 0.005 * a, "area {} vs {a}", t.area);
        let vol = t.volume.expect("closed");
        assert!((vol - v).abs() < 0.005 * v, "volume {vol} vs {v}");
        assert!(vol < v, "an inscribed mesh encloses less");
        assert_eq!((t.components, t.closed_components), (1, 1));
        assert_eq!((t.boundary_edges, t.non_manifold_edges), (0, 0));
        assert_eq!(t.euler, 2);
        // Independent check of V, E and F.
        let topo = topology::check(&m);
        assert_eq!((topo.edges, topo.euler), (t.edges, t.euler));
        assert!((topology::signed_volume(&m) - t.signed_volume.unwrap()).abs() < 1e-9 * v);
        assert!(
            t.signed_volume.unwrap() > 0.0,
            "an SDF sphere (negative inside) faces out"
        );
    }

    #[test]
    fn torus_has_euler_characteristic_zero() {
        let c = [0.0123, -0.0311, 0.0217];
        let (m, _) = mc(64, |p| super::super::accuracy::torus_sdf(p, c, 0.55, 0.25));
        let t = measure(&m).total;
        assert_eq!(t.euler, 0);
        assert_eq!(
            (t.components, t.closed_components, t.boundary_edges),
            (1, 1, 0)
        );
        use std::f64::consts::PI;
        let v = 2.0 * PI * PI * 0.55 * 0.25 * 0.25;
        let vol = t.volume.unwrap();
        assert!((vol - v).abs() < 0.01 * v, "{vol} vs {v}");
    }

    #[test]
    fn open_and_non_manifold_components() {
        // Two spheres; from the second, remove one triangle (3 boundary edges, no volume).
        let a = uv_sphere([0.0; 3], 1.0, 8, 12);
        let mut b = uv_sphere([3.0, 0.0, 0.0], 1.0, 8, 12);
        b.indices.truncate(b.indices.len() - 3);
        let mut m = concat(&[a.clone(), b]);
        let x = measure(&m);
        assert_eq!(x.total.components, 2);
        assert_eq!(x.total.closed_components, 1);
        assert_eq!(x.total.boundary_edges, 3);
        // The open sphere is a disc: χ = 1; the closed one χ = 2.
        assert_eq!(x.total.euler, 3);
        let vs = x.components.iter().filter_map(|c| c.volume).count();
        assert_eq!(vs, 1);
        // A third triangle on an existing edge makes that edge non-manifold.
        let far = m.positions.len() as u32;
        m.positions.push([0.0, 0.0, 5.0]);
        m.indices
            .extend_from_slice(&[a.indices[0], a.indices[1], far]);
        let y = measure(&m);
        assert_eq!(y.total.non_manifold_edges, 1);
        assert_eq!(y.total.closed_components, 0);
        assert!(y.total.volume.is_none());
        let csv = to_csv(&y);
        assert!(csv.starts_with(CSV_HEADER));
        assert_eq!(csv.lines().count(), 1 + 2 + 1);
        assert!(csv.lines().last().unwrap().starts_with("total,"));
    }

    /// A hollow ball: the cavity's surface faces inward, so the total volume is the shell's
    /// (outer minus cavity), not their sum; per component each is its own enclosed volume.
    #[test]
    fn a_cavity_subtracts_from_the_total_volume() {
        let outer = uv_sphere([0.0; 3], 2.0, 16, 24);
        let mut inner = uv_sphere([0.2, 0.0, 0.0], 1.0, 16, 24);
        for t in inner.indices.chunks_mut(3) {
            t.swap(1, 2);
        }
        let (vo, vi) = (
            measure(&outer).total.volume.unwrap(),
            measure(&inner).total.volume.unwrap(),
        );
        assert!(measure(&inner).total.signed_volume.unwrap() < 0.0);
        let x = measure(&concat(&[outer, inner]));
        assert_eq!(x.total.closed_components, 2);
        let v = x.total.volume.unwrap();
        assert!((v - (vo - vi)).abs() < 1e-9 * vo, "{v} vs {vo} − {vi}");
        assert_eq!(x.components[0].volume, Some(vo));
        assert!((x.components[1].volume.unwrap() - vi).abs() < 1e-12 * vi);
    }

    /// Zero-area triangles and coincident vertices are counted, apart from the repeated-index
    /// degenerate ones; a clean sphere has none.
    #[test]
    fn zero_area_triangles_and_coincident_vertices() {
        let mut m = uv_sphere([0.0; 3], 1.0, 8, 12);
        let t = measure(&m).total;
        assert_eq!(
            (t.zero_area, t.coincident_vertices, t.degenerate),
            (0, 0, 0)
        );
        // Two vertices of one triangle moved onto a third vertex's position: the triangles
        // around them that keep three distinct indices lose their area.
        let tri = [m.indices[0], m.indices[1], m.indices[2]];
        let p = m.positions[tri[0] as usize];
        m.positions[tri[1] as usize] = p;
        let t = measure(&m).total;
        assert_eq!(t.coincident_vertices, 1);
        assert!(t.zero_area >= 1, "{t:?}");
        // A collinear triangle on its own.
        let n = m.positions.len() as u32;
        m.positions
            .extend_from_slice(&[[5.0, 0.0, 0.0], [6.0, 0.0, 0.0], [7.0, 0.0, 0.0]]);
        m.indices.extend_from_slice(&[n, n + 1, n + 2]);
        let t2 = measure(&m).total;
        assert_eq!(t2.zero_area, t.zero_area + 1);
        assert!(to_csv(&measure(&m))
            .lines()
            .all(|l| l.split(',').count() == 14));
    }

    #[test]
    fn a_bow_tie_vertex_is_counted_in_the_info() {
        use std::sync::Arc;
        use voxflow::graph::{Inputs, Value};
        // Two triangles that share only vertex 0: every edge is manifold (a boundary edge),
        // the vertex is not.
        let mesh = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [-1.0, 0.0, 0.0],
                [0.0, -1.0, 0.0],
            ],
            normals: vec![[0.0, 0.0, 1.0]; 5],
            indices: vec![0, 1, 2, 0, 3, 4],
            scalars: None,
        };
        let dir = std::env::temp_dir().join(format!("voxflow-bowtie-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = MeasureParams {
            path: dir.join("m.csv").display().to_string(),
        };
        let inputs = Inputs::from_values(vec![("mesh", vec![Value::Mesh(Arc::new(mesh))])]);
        let out = voxflow::graph::run_alone::<Measure>(&p, &inputs).unwrap();
        assert_eq!(out.info()["non_manifold_edges"], 0);
        assert_eq!(out.info()["non_manifold_vertices"], 1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_path_is_rejected() {
        let e = MeasureParams {
            path: "m.txt".into(),
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains(".csv"), "{e}");
        assert!(MeasureParams { path: " ".into() }.validate().is_err());
    }
}
