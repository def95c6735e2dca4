//! `surface.simplify`: quadric-error edge-collapse simplification (Garland & Heckbert,
//! "Surface simplification using quadric error metrics", SIGGRAPH 1997) through meshoptimizer
//! (`meshopt` crate 0.7, `meshopt_simplify`), to a triangle ratio, a triangle count, or an
//! error bound.
//!
//! meshoptimizer collapses an edge onto one of its endpoints (vertices never move, so the
//! input's gradient normals stay valid for the kept vertices and are carried along), refuses
//! collapses that flip a triangle, and classifies vertices topologically: a vertex on a
//! border may collapse only along the border, and with `LockBorder` not at all. The error
//! is absolute (`ErrorAbsolute`: world units, the square root of the quadric error).
//!
//! Topology is re-checked after every run by an independent edge count
//! ([`super::measure`]): the boundary- and non-manifold-edge counts of input and output are in
//! the node's info, and the node fails when a closed manifold input would come out otherwise.
//! The Hausdorff and mean distances to the input are measured by [`super::distance`]
//! (vertices and triangle centroids of each mesh to the other's triangles, both directions,
//! through a uniform grid).

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::data::Mesh;
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

use super::{connectivity, distance, measure};

/// How far to simplify.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Target {
    /// Keep this fraction of the triangles (0 – 1).
    Ratio(f64),
    /// Keep at most this many triangles.
    Triangles(u64),
    /// Collapse as long as the quadric error stays below this (world units).
    Error(f64),
}

/// Params of `surface.simplify`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimplifyParams {
    pub target: Target,
    /// Vertices on a boundary never move (open meshes keep their rim exactly).
    pub lock_border: bool,
    /// Measure the Hausdorff and mean distance to the input (a second pass over both meshes).
    pub report_distance: bool,
}

impl Default for SimplifyParams {
    fn default() -> Self {
        SimplifyParams {
            target: Target::Ratio(0.25),
            lock_border: true,
            report_distance: true,
        }
    }
}

impl ParamRules for SimplifyParams {
    fn validate(&self) -> Result<(), ParamError> {
        match self.target {
            Target::Ratio(r) if !(r > 0.0 && r <= 1.0) => Err(ParamError::new(
                "target",
                format!("Ratio must lie in (0, 1], got {r}"),
            )),
            Target::Triangles(0) => Err(ParamError::new("target", "Triangles must be at least 1")),
            Target::Error(e) if !(e.is_finite() && e > 0.0) => Err(ParamError::new(
                "target",
                format!("Error must be a finite distance > 0 (world units), got {e}"),
            )),
            _ => Ok(()),
        }
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "target",
                doc: "Ratio(0 < r ≤ 1) | Triangles(n ≥ 1) | Error(e > 0, world units)",
            },
            ParamDoc {
                name: "lock_border",
                doc: "true | false: boundary vertices never move",
            },
            ParamDoc {
                name: "report_distance",
                doc: "true | false: Hausdorff and mean distance to the input in the info",
            },
        ]
    }
    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![
            ParamMeta::new(
                "target",
                "Target",
                variant(
                    &["Ratio", "Triangles", "Error"],
                    &[
                        r#"{"Ratio": 0.25}"#,
                        r#"{"Triangles": 10000}"#,
                        r#"{"Error": 0.1}"#,
                    ],
                ),
            )
            .doc("fraction of the triangles, a triangle count, or an error bound"),
            ParamMeta::new("target.Ratio", "Ratio", log_number(1e-4, 1.0, ""))
                .doc("fraction of the input's triangles to keep"),
            ParamMeta::new("target.Triangles", "Triangles", integer(1.0, 1e9)),
            ParamMeta::new(
                "target.Error",
                "Max error",
                log_number(1e-6, 1e6, units::WORLD),
            )
            .doc("quadric error bound (distance), world units"),
            ParamMeta::new("lock_border", "Lock border", ParamKind::Bool)
                .doc("boundary vertices stay (open surfaces keep their rim)"),
            ParamMeta::new("report_distance", "Report distance", ParamKind::Bool)
                .doc("Hausdorff and mean distance to the input, in the node's info"),
        ]
    }
}

/// What [`simplify`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct SimplifyResult {
    pub mesh: Mesh,
    pub target_triangles: usize,
    /// meshoptimizer's own error estimate (world units).
    pub quadric_error: f64,
}

/// Error bound for count targets: effectively unlimited (its square stays finite in f32).
const UNBOUNDED: f32 = 1e18;

/// Simplifies `mesh` (indices must be in range). Unreferenced vertices are dropped; kept
/// vertices keep their positions, normals and scalars (normals are computed from the faces
/// when the input has none).
pub fn simplify(mesh: &Mesh, p: &SimplifyParams) -> Result<SimplifyResult, String> {
    use meshopt::{SimplifyOptions, VertexDataAdapter};
    let n = mesh.triangle_count();
    let (target, error) = match p.target {
        Target::Ratio(r) => (((n as f64 * r).round() as usize).max(1), UNBOUNDED),
        Target::Triangles(t) => ((t as usize).min(n), UNBOUNDED),
        Target::Error(e) => (0, e as f32),
    };
    let bytes: &[u8] = bytemuck::cast_slice(&mesh.positions);
    let adapter = VertexDataAdapter::new(bytes, 12, 0).map_err(|e| e.to_string())?;
    let mut options = SimplifyOptions::ErrorAbsolute;
    if p.lock_border {
        options |= SimplifyOptions::LockBorder;
    }
    let mut err = 0f32;
    let indices = if n == 0 {
        Vec::new()
    } else {
        meshopt::simplify(
            &mesh.indices,
            &adapter,
            3 * target,
            error,
            options,
            Some(&mut err),
        )
    };
    let indices = repair(&mesh.positions, indices);
    let mut out = connectivity::reindex(mesh, &indices);
    if out.normals.is_empty() {
        out.compute_face_normals();
    }
    Ok(SimplifyResult {
        mesh: out,
        target_triangles: target,
        quadric_error: err as f64,
    })
}

/// Cleans up what edge collapses leave on exactly flat parts of a mesh (the stair steps of a
/// binary mask), where meshoptimizer's flip test cannot see a fold: (1) "fins", a triangle and
/// its reverse on the same three vertices, glued to the surface along one edge (that edge then
/// has four triangles): every set of triangles on the same three vertices loses an even number
/// of them (pairs of opposite triangles cancel; an odd one is kept); (2) triangles of exactly
/// zero area (one vertex on the opposite edge): the edge opposite the middle vertex is flipped
/// with the neighbour across it, which splits that neighbour at the middle vertex and changes
/// no geometry. A flip that would duplicate an existing edge is skipped.
pub fn repair(positions: &[[f32; 3]], mut indices: Vec<u32>) -> Vec<u32> {
    use std::collections::HashMap;
    // PASS 1: cancel coincident triangles in pairs.
    let mut by_set: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (i, t) in indices.chunks_exact(3).enumerate() {
        let mut k = [t[0], t[1], t[2]];
        k.sort_unstable();
        by_set.entry(k).or_default().push(i);
    }
    let mut drop = vec![false; indices.len() / 3];
    for v in by_set.values().filter(|v| v.len() > 1) {
        let n = v.len() - v.len() % 2;
        for &i in &v[v.len() - n..] {
            drop[i] = true;
        }
    }
    if drop.iter().any(|&d| d) {
        indices = indices
            .chunks_exact(3)
            .zip(&drop)
            .filter(|(_, &d)| !d)
            .flat_map(|(t, _)| t.iter().copied())
            .collect();
    }
    // PASS 2: flip the long edge of zero-area triangles.
    let p = |i: u32| glam::DVec3::from_array(positions[i as usize].map(|x| x as f64));
    let zero = |t: &[u32]| (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])) == glam::DVec3::ZERO;
    for _round in 0..4 {
        let bad: Vec<usize> = (0..indices.len() / 3)
            .filter(|&i| zero(&indices[3 * i..3 * i + 3]))
            .collect();
        if bad.is_empty() {
            break;
        }
        // Directed edge → triangle.
        let mut edge: HashMap<(u32, u32), usize> = HashMap::new();
        for (i, t) in indices.chunks_exact(3).enumerate() {
            for k in 0..3 {
                edge.insert((t[k], t[(k + 1) % 3]), i);
            }
        }
        let mut undirected: std::collections::HashSet<(u32, u32)> =
            edge.keys().map(|&(a, b)| (a.min(b), a.max(b))).collect();
        let mut touched = vec![false; indices.len() / 3];
        for i in bad {
            if touched[i] {
                continue;
            }
            let t = [indices[3 * i], indices[3 * i + 1], indices[3 * i + 2]];
            // The longest edge (a → b, in the triangle's order) is opposite the middle vertex c.
            let k = (0..3)
                .max_by(|&x, &y| {
                    let l = |k: usize| p(t[k]).distance_squared(p(t[(k + 1) % 3]));
                    l(x).total_cmp(&l(y))
                })
                .unwrap_or(0);
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let Some(&j) = edge.get(&(b, a)) else {
                continue;
            };
            if touched[j] || j == i {
                continue;
            }
            let u = [indices[3 * j], indices[3 * j + 1], indices[3 * j + 2]];
            let m = (0..3).find(|&m| u[m] == b && u[(m + 1) % 3] == a);
            let Some(m) = m else { continue };
            let d = u[(m + 2) % 3];
            if d == c || undirected.contains(&(c.min(d), c.max(d))) {
                continue;
            }
            // (a, b, c) + (b, a, d) → (c, a, d) + (c, d, b).
            indices[3 * i..3 * i + 3].copy_from_slice(&[c, a, d]);
            indices[3 * j..3 * j + 3].copy_from_slice(&[c, d, b]);
            undirected.remove(&(a.min(b), a.max(b)));
            undirected.insert((c.min(d), c.max(d)));
            touched[i] = true;
            touched[j] = true;
        }
    }
    indices
}

/// The `surface.simplify` module.
pub struct Simplify;

impl NodeModule for Simplify {
    type Params = SimplifyParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "surface.simplify",
            name: "Simplify surface",
            type_version: 1,
            doc: "Quadric-error simplification (meshoptimizer) to a ratio, a triangle count or an error; keeps closed manifolds closed; reports the Hausdorff and mean distance to the input.",
            inputs: vec![PortSpec::input("mesh", PortType::Mesh, "the mesh")],
            outputs: vec![PortSpec::output(
                "mesh",
                PortType::Mesh,
                "the simplified mesh",
            )],
            sink: false,
        }
    }
    fn run(p: &SimplifyParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        p.validate().map_err(|e| e.to_string())?;
        let mesh = inputs.mesh("mesh")?;
        mesh.validate().map_err(|e| format!("input mesh: {e}"))?;
        let r = simplify(mesh, p)?;
        if ctx.cancelled() {
            return Err(NodeError::Cancelled);
        }
        let before = measure::measure(mesh).total;
        let after = measure::measure(&r.mesh).total;
        let closed = |m: &measure::Measures| m.boundary_edges == 0 && m.non_manifold_edges == 0;
        if closed(&before) && !closed(&after) {
            return Err(NodeError::Failed(format!(
                "internal: simplification opened a closed manifold ({} boundary, {} non-manifold edges)",
                after.boundary_edges, after.non_manifold_edges
            )));
        }
        let mut o = Outputs::new()
            .with_info("input_triangles", mesh.triangle_count())
            .with_info("target_triangles", r.target_triangles)
            .with_info("triangles", r.mesh.triangle_count())
            .with_info("quadric_error", r.quadric_error)
            .with_info("boundary_edges", after.boundary_edges)
            .with_info("non_manifold_edges", after.non_manifold_edges)
            .with_info("input_boundary_edges", before.boundary_edges)
            .with_info("input_non_manifold_edges", before.non_manifold_edges);
        if p.report_distance {
            let d = distance::mesh_distance(mesh, &r.mesh);
            o = o
                .with_info("hausdorff", d.hausdorff)
                .with_info("mean_distance", d.mean)
                .with_info("distance_method", "vertices and triangle centroids to the nearest triangle, both directions, uniform grid");
        }
        Ok(o.with("mesh", Value::Mesh(Arc::new(r.mesh))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modules::surface::accuracy::{self, Surface};
    use crate::modules::surface::mc::{extract, IsoOptions, Method, Normals};
    use voxflow::data::ScalarField;

    const C: [f64; 3] = [0.0123, -0.0311, 0.0217];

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

    /// Edges counted independently of meshopt and of `measure`: a map from undirected edge to
    /// (uses, directed balance); closed and manifold means every edge has two uses, traversed
    /// once in each direction.
    fn edge_census(m: &Mesh) -> (usize, usize, usize, usize) {
        let mut e: std::collections::HashMap<(u32, u32), (i32, i32)> = Default::default();
        for t in m.triangles() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let x = e.entry((a.min(b), a.max(b))).or_default();
                x.0 += 1;
                x.1 += if a < b { 1 } else { -1 };
            }
        }
        let boundary = e.values().filter(|x| x.0 == 1).count();
        let non_manifold = e.values().filter(|x| x.0 > 2).count();
        let misoriented = e.values().filter(|x| x.0 == 2 && x.1 != 0).count();
        (e.len(), boundary, non_manifold, misoriented)
    }

    #[test]
    fn sphere_and_torus_stay_closed_manifolds_at_every_ratio() {
        let sphere = mc(64, |p| accuracy::sphere_sdf(p, C, 0.7));
        let torus = mc(64, |p| accuracy::torus_sdf(p, C, 0.55, 0.25));
        for (name, (m, h), chi, surf) in [
            (
                "sphere",
                sphere,
                2,
                Surface::Sphere {
                    center: C,
                    radius: 0.7,
                },
            ),
            (
                "torus",
                torus,
                0,
                Surface::Torus {
                    center: C,
                    big: 0.55,
                    small: 0.25,
                },
            ),
        ] {
            let n = m.triangle_count();
            for ratio in [0.5, 0.25, 0.1, 0.05, 0.02] {
                let p = SimplifyParams {
                    target: Target::Ratio(ratio),
                    ..Default::default()
                };
                let r = simplify(&m, &p).unwrap();
                let out = &r.mesh;
                out.validate().unwrap();
                let (edges, boundary, nm, mis) = edge_census(out);
                let v = out.vertex_count() as i64;
                let euler = v - edges as i64 + out.triangle_count() as i64;
                let topo = crate::modules::surface::topology::check(out);
                let a = accuracy::measure(out, &surf, h, 1);
                eprintln!(
                    "{name} ratio {ratio}: {} → {} triangles (target {}), χ {euler}, {a:?}",
                    n,
                    out.triangle_count(),
                    r.target_triangles
                );
                assert_eq!((boundary, nm, mis), (0, 0, 0), "{name} {ratio}");
                assert!(topo.is_closed_manifold(), "{name} {ratio}: {topo:?}");
                assert_eq!(euler, chi, "{name} {ratio}");
                // The target count is reached (meshopt stops at or just below it).
                let t = out.triangle_count();
                assert!(
                    t <= r.target_triangles && t * 100 >= r.target_triangles * 95,
                    "{name} {ratio}: {t}"
                );
                // No unreferenced vertices.
                assert_eq!(topo.unreferenced, 0);
            }
        }
    }

    /// Marching cubes of a binary ball (u8 0/255, iso 127.5): large exactly flat stair steps,
    /// where raw edge collapses leave fins (a triangle and its reverse) and zero-area triangles.
    #[test]
    fn binary_mask_stays_a_clean_closed_manifold() {
        let n = 96;
        let h = 2.0 / (n - 1) as f64;
        let f = ScalarField::from_fn::<u8>([n; 3], [h; 3], [-1.0; 3], |p| {
            if accuracy::sphere_sdf(p, C, 0.7) < 0.0 {
                255.0
            } else {
                0.0
            }
        })
        .unwrap();
        let o = IsoOptions {
            method: Method::MarchingCubes,
            normals: Normals::Gradient,
            threads: Some(1),
        };
        let m = extract(&f, 127.5, &o, None, &|| false).unwrap().mesh;
        for ratio in [0.5, 0.25, 0.1, 0.05] {
            let p = SimplifyParams {
                target: Target::Ratio(ratio),
                ..Default::default()
            };
            let r = simplify(&m, &p).unwrap();
            let topo = crate::modules::surface::topology::check(&r.mesh);
            eprintln!("mask ratio {ratio}: {topo:?}");
            assert!(topo.is_closed_manifold(), "ratio {ratio}: {topo:?}");
            assert_eq!(topo.euler, 2);
            assert!(r.mesh.triangle_count() <= r.target_triangles);
        }
    }

    #[test]
    fn repair_cancels_fins_and_flips_zero_area_triangles() {
        // The square (0,0)–(2,2) as three triangles above its bottom edge, which is split at
        // vertex 4 = (1, 0) by a zero-area sliver (0, 1, 4); below it the triangle (1, 0, 5).
        // A fin (0, 4, 6) + (0, 6, 4) hangs on edge 0–4.
        let pos = [
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [2.0, 2.0, 0.0],
            [0.0, 2.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, -1.0, 0.0],
            [0.5, 1.0, 1.0],
        ];
        let idx = vec![
            0, 1, 4, 1, 0, 5, 0, 4, 3, 4, 1, 2, 4, 2, 3, 0, 4, 6, 0, 6, 4,
        ];
        let before = Mesh {
            positions: pos.to_vec(),
            indices: idx.clone(),
            ..Default::default()
        };
        let t0 = crate::modules::surface::topology::check(&before);
        assert_eq!((t0.zero_area, t0.non_manifold_edges), (1, 1), "{t0:?}");
        let out = repair(&pos, idx);
        assert_eq!(
            out.len(),
            5 * 3,
            "the fin pair is gone, the flip keeps the count"
        );
        let m = Mesh {
            positions: pos.to_vec(),
            indices: out,
            ..Default::default()
        };
        let t = crate::modules::surface::topology::check(&m);
        assert_eq!(
            (
                t.zero_area,
                t.duplicates,
                t.non_manifold_edges,
                t.misoriented_edges
            ),
            (0, 0, 0, 0),
            "{t:?}"
        );
        // The flip splits the lower triangle at vertex 4: the area (4 + 1) is unchanged.
        let area: f64 = m
            .triangles()
            .map(|t| connectivity::triangle_area(&m, t))
            .sum();
        assert!((area - 5.0).abs() < 1e-12, "{area}");
    }

    #[test]
    fn error_target_and_distance_report() {
        let (m, h) = mc(64, |p| accuracy::sphere_sdf(p, C, 0.7));
        // Allow a quarter voxel of quadric error.
        let p = SimplifyParams {
            target: Target::Error(0.25 * h),
            ..Default::default()
        };
        let r = simplify(&m, &p).unwrap();
        assert!(
            r.mesh.triangle_count() < m.triangle_count() / 4,
            "{}",
            r.mesh.triangle_count()
        );
        assert!(r.quadric_error <= 0.25 * h * 1.0001, "{}", r.quadric_error);
        let d = distance::mesh_distance(&m, &r.mesh);
        eprintln!(
            "error 0.25 voxel: {} triangles, {d:?}",
            r.mesh.triangle_count()
        );
        // The true deviation is of the order of the quadric bound, and not zero.
        assert!(d.hausdorff > 0.0 && d.hausdorff < 1.0 * h, "{d:?}");
        assert!(d.mean < d.hausdorff);
    }

    #[test]
    fn open_mesh_keeps_its_border_locked() {
        let (m, _) = mc(48, |p| accuracy::sphere_sdf(p, C, 0.7));
        let keep: Vec<bool> = m
            .triangles()
            .map(|t| t.iter().all(|&i| m.positions[i as usize][2] as f64 > C[2]))
            .collect();
        let cap = connectivity::compact(&m, |i| keep[i]);
        let (_, b0, _, _) = edge_census(&cap);
        let r = simplify(&cap, &SimplifyParams::default()).unwrap();
        let (_, b1, nm, _) = edge_census(&r.mesh);
        // Locked border vertices stay, so the rim keeps every edge.
        assert_eq!((b1, nm), (b0, 0));
        assert!(r.mesh.triangle_count() < cap.triangle_count() / 2);
    }

    #[test]
    fn bad_params_are_rejected_clearly() {
        let bad = |t: Target| {
            SimplifyParams {
                target: t,
                ..Default::default()
            }
            .validate()
            .unwrap_err()
            .to_string()
        };
        assert!(bad(Target::Ratio(0.0)).contains("Ratio must lie in (0, 1]"));
        assert!(bad(Target::Ratio(1.5)).contains("Ratio"));
        assert!(bad(Target::Triangles(0)).contains("at least 1"));
        assert!(bad(Target::Error(-1.0)).contains("Error"));
        // An empty mesh simplifies to an empty mesh.
        let r = simplify(&Mesh::default(), &SimplifyParams::default()).unwrap();
        assert_eq!(r.mesh.triangle_count(), 0);
    }
}
