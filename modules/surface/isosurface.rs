//! `surface.isosurface`: the node wrapper of the isosurface kernels — validates params, uses
//! the field's span-space index (built on the second extraction from a field, then cached: a
//! one-off extraction does not pay for it), dispatches to consistent
//! marching cubes or marching tetrahedra, maps the mesh through the field's orientation, and
//! hands out the mesh and a lit surface for viewers.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use voxflow::data::{Mesh, Renderable, ScalarField, SurfaceColoring, SurfaceRenderable};
use voxflow::graph::{
    DerivedCache, Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError,
    ParamMeta, ParamRules, PortSpec, PortType, RunContext, Value,
};

use super::{extract, IsoError, IsoOptions, Method, Normals, SpanIndex};

/// Span-space indexes, one per field (dropped with the field).
pub static SPAN_INDEXES: DerivedCache<ScalarField, SpanIndex> = DerivedCache::new();

/// Params of `surface.isosurface`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IsosurfaceParams {
    /// Isovalue in data units (not a 0–1 fraction).
    pub isovalue: f64,
    pub method: Method,
    pub normals: Normals,
    /// Surface colour when no colour map is connected (RGB 0 – 1); with a colour map the
    /// surface takes the map's colour at the isovalue.
    pub color: [f32; 3],
    /// Light back faces too.
    pub two_sided: bool,
    /// Use the min–max block index so isovalue changes read only straddling blocks (built when
    /// a field is extracted a second time, e.g. on the first isovalue change).
    pub use_index: bool,
}

impl Default for IsosurfaceParams {
    fn default() -> Self {
        IsosurfaceParams {
            isovalue: 0.5,
            method: Method::MarchingCubes,
            normals: Normals::Gradient,
            color: [0.85, 0.75, 0.55],
            two_sided: true,
            use_index: true,
        }
    }
}

impl ParamRules for IsosurfaceParams {
    fn validate(&self) -> Result<(), ParamError> {
        if !self.isovalue.is_finite() {
            return Err(ParamError::new("isovalue", "must be finite"));
        }
        if self.color.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(ParamError::new("color", "components must lie in 0 – 1"));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "isovalue",
                doc: "finite, in data units",
            },
            ParamDoc {
                name: "method",
                doc: "MarchingCubes (consistent, asymptotic decider) | MarchingTetrahedra",
            },
            ParamDoc {
                name: "normals",
                doc: "Gradient | Faces | None",
            },
            ParamDoc {
                name: "color",
                doc: "(r, g, b) 0 – 1, used without a colour map",
            },
            ParamDoc {
                name: "two_sided",
                doc: "true | false",
            },
            ParamDoc {
                name: "use_index",
                doc: "true | false (min–max block index, built on a field's second extraction)",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new("isovalue", "Isovalue", number(-inf, inf, 0.01, ""))
                .doc("in data units (not a 0–1 fraction)"),
            ParamMeta::new(
                "method",
                "Method",
                choice(&["MarchingCubes", "MarchingTetrahedra"]),
            )
            .doc("consistent marching cubes (asymptotic decider) or marching tetrahedra"),
            ParamMeta::new("normals", "Normals", choice(&["Gradient", "Faces", "None"])),
            ParamMeta::new("color", "Colour", ParamKind::Color)
                .doc("used when no colour map is connected"),
            ParamMeta::new("two_sided", "Two-sided", ParamKind::Bool).doc("light back faces too"),
            ParamMeta::new("use_index", "Min–max index", ParamKind::Bool)
                .doc("isovalue changes read only the blocks that straddle it"),
        ]
    }
}

/// Maps a mesh extracted in the grid frame (`origin + ijk·spacing`) through the field's
/// orientation: `p' = origin + D·(p − origin)`, normals by `D⁻ᵀ`, and winding reversed when
/// `D` reflects, so triangles stay counter-clockwise seen from the normals' side.
pub fn orient_mesh(mesh: &mut Mesh, field: &ScalarField) {
    if field.is_axis_aligned() {
        return;
    }
    let d = field.direction();
    let inv = field.inv_direction();
    let o = field.origin();
    for p in &mut mesh.positions {
        let v = [0, 1, 2].map(|a| p[a] as f64 - o[a]);
        *p = [0, 1, 2].map(|r| (o[r] + d[r][0] * v[0] + d[r][1] * v[1] + d[r][2] * v[2]) as f32);
    }
    for n in &mut mesh.normals {
        // (D⁻¹)ᵀ·n: column r of D⁻¹ dotted with n.
        let m = [0, 1, 2]
            .map(|r| inv[0][r] * n[0] as f64 + inv[1][r] * n[1] as f64 + inv[2][r] * n[2] as f64);
        let l = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
        if l > 0.0 {
            *n = m.map(|v| (v / l) as f32);
        }
    }
    let det = d[0][0] * (d[1][1] * d[2][2] - d[1][2] * d[2][1])
        - d[0][1] * (d[1][0] * d[2][2] - d[1][2] * d[2][0])
        + d[0][2] * (d[1][0] * d[2][1] - d[1][1] * d[2][0]);
    if det < 0.0 {
        for t in mesh.indices.chunks_exact_mut(3) {
            t.swap(1, 2);
        }
    }
}

/// The `surface.isosurface` module.
pub struct Isosurface;

impl NodeModule for Isosurface {
    type Params = IsosurfaceParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "surface.isosurface",
            name: "Isosurface",
            type_version: 1,
            doc: "Crack-free, topologically consistent marching cubes (or marching tetrahedra) with a span-space index.",
            inputs: vec![
                PortSpec::input("field", PortType::Field, "the field"),
                PortSpec::input("colormap", PortType::Colormap, "colours the surface by the isovalue").optional(),
            ],
            outputs: vec![
                PortSpec::output("mesh", PortType::Mesh, "welded triangles with normals"),
                PortSpec::output("surface", PortType::Scene, "the lit surface, for a viewer"),
            ],
            sink: false,
        }
    }
    fn run(p: &IsosurfaceParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        let field = inputs.field("field")?;
        // The index pays off from the second extraction on: the first (and a headless run's
        // only) extraction scans the field without building it.
        let index = p
            .use_index
            .then(|| SPAN_INDEXES.get_on_reuse(field, || SpanIndex::build(field)))
            .flatten();
        let opts = IsoOptions {
            method: p.method,
            normals: p.normals,
            threads: None,
        };
        // The kernel polls `cancel` once per cell layer; counting the polls gives progress.
        let layers = field.dims()[2].saturating_sub(1).max(1) as f32;
        let polls = std::sync::atomic::AtomicUsize::new(0);
        let cancel = || {
            let n = polls.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            (ctx.progress)((n as f32 / layers).min(1.0));
            ctx.cancelled()
        };
        let out =
            extract(field, p.isovalue, &opts, index.as_deref(), &cancel).map_err(|e| match e {
                IsoError::Cancelled => NodeError::Cancelled,
                e => NodeError::Failed(e.to_string()),
            })?;
        let st = out.stats;
        let mut mesh = out.mesh;
        orient_mesh(&mut mesh, field);
        let mesh = Arc::new(mesh);
        let coloring = match inputs.opt_colormap("colormap") {
            Some(tf) => {
                let c = tf.sample(p.isovalue);
                SurfaceColoring::Solid([c[0], c[1], c[2]])
            }
            None => SurfaceColoring::Solid(p.color),
        };
        let r = Renderable::Surface(SurfaceRenderable {
            mesh: mesh.clone(),
            coloring,
            two_sided: p.two_sided,
        });
        let (tris, verts) = (mesh.triangle_count(), mesh.positions.len());
        Ok(Outputs::new()
            .with("mesh", Value::Mesh(mesh))
            .with("surface", Value::Scene(Arc::new(r)))
            .with_info("triangles", tris)
            .with_info("vertices", verts)
            .with_info("cells_active", st.cells_active)
            .with_info("tie_vertices", st.tie_vertices)
            .with_info("nonfinite_cells", st.cells_nonfinite)
            .with_info("index_blocks_visited", st.blocks_visited)
            .with_info("index_blocks_total", st.blocks_total))
    }
}
