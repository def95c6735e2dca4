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
    /// Which side the normals and front faces (counter-clockwise winding) point to.
    pub facing: Facing,
}

/// The side of an isosurface its normals and front faces point to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Facing {
    /// Toward larger values (along `+∇f`): a signed distance field's surface faces outward.
    /// The default, and what projects saved before this param was added get.
    #[default]
    Higher,
    /// Toward smaller values, as VTK's contour filters do: a bright object in a dark volume
    /// (bone in CT, tissue in MRI) faces outward, with a positive enclosed volume, as an STL
    /// for a printer or CAD tool expects.
    Lower,
}

/// Why an extraction came out empty, when the isovalue lies outside what the field's voxels
/// straddle (under the tie rule: voxels equal to an isovalue ≥ 0 count as above it, to a
/// negative one as below it); `None` when the field does straddle it.
/// What f32 positions resolve on a grid far from the origin (see [`f32_resolution`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct F32Resolution {
    /// Distance between neighbouring f32 values at the grid's largest world coordinate.
    pub ulp: f64,
    /// The same in voxels (of the finest spacing).
    pub voxels: f64,
    /// Triangles whose corners f32 rounding put at one position or on one line.
    pub zero_area: usize,
    /// Vertices at the position of another (welded vertices are distinct, so each is one
    /// that rounding merged), counted beyond the first at each position.
    pub coincident_vertices: usize,
    /// Triangles whose corner positions (as a set) are another's: two sides of a tie sheet
    /// rounded onto each other.
    pub duplicate_triangles: usize,
}

impl F32Resolution {
    fn note(&self) -> Option<String> {
        (self.zero_area + self.coincident_vertices + self.duplicate_triangles > 0).then(|| {
            format!(
                "f32 world coordinates merged vertices: {} triangle(s) have zero area, {} \
                 vertex(es) sit on another, {} triangle(s) repeat another's corners by position; \
                 this far from the origin f32 values are {:.3e} apart ({:.2e} voxel), coarser \
                 than the 2⁻¹⁰-voxel gap that keeps vertices apart; a grid origin nearer 0 \
                 keeps them apart",
                self.zero_area,
                self.coincident_vertices,
                self.duplicate_triangles,
                self.ulp,
                self.voxels
            )
        })
    }
}

/// Mesh positions are f32 world coordinates. Up to about 2¹² voxels from the origin, f32
/// resolves the 2⁻¹⁰-voxel gap the kernel keeps between a vertex and a voxel (ties), and
/// vertices stay apart; farther out (microscopy at µm voxels and mm stage positions, a CT
/// volume placed at 10⁵ mm) neighbouring vertices can round to one position. Only there are
/// the triangles checked for zero area (one pass over them); `None` where f32 suffices.
pub fn f32_resolution(field: &ScalarField, mesh: &Mesh) -> Option<F32Resolution> {
    let (lo, hi) = field.bounds();
    let m = lo.iter().chain(&hi).fold(0f64, |a, &v| a.max(v.abs()));
    let h = field
        .spacing()
        .iter()
        .fold(f64::INFINITY, |a, &v| a.min(v.abs()));
    if !(m > 0.0 && m.is_finite() && h > 0.0) {
        return None;
    }
    let ulp = 2f64.powi(m.log2().floor() as i32 - 23);
    if ulp < h * 2f64.powi(-11) {
        return None;
    }
    let p = |i: u32| {
        let v = mesh.positions[i as usize];
        glam::DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
    };
    let zero_area = mesh
        .triangles()
        .filter(|t| {
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            (b - a).cross(c - a) == glam::DVec3::ZERO
        })
        .count();
    let key = |v: [f32; 3]| v.map(f32::to_bits);
    let mut at: Vec<[u32; 3]> = mesh.positions.iter().map(|&v| key(v)).collect();
    at.sort_unstable();
    let coincident_vertices = at.windows(2).filter(|w| w[0] == w[1]).count();
    let mut sets: Vec<[[u32; 3]; 3]> = mesh
        .triangles()
        .map(|t| {
            let mut c = t.map(|i| key(mesh.positions[i as usize]));
            c.sort_unstable();
            c
        })
        .collect();
    sets.sort_unstable();
    let duplicate_triangles = sets.windows(2).filter(|w| w[0] == w[1]).count();
    Some(F32Resolution {
        ulp,
        voxels: ulp / h,
        zero_area,
        coincident_vertices,
        duplicate_triangles,
    })
}

/// The error for a mesh with a non-finite position: the field's spacing and origin put its
/// world coordinates beyond f32's range (≈ 3.4 × 10³⁸: a spacing of 10³⁸ or an origin of
/// 10³⁰⁰ in a header), where a position is infinite; exported, such a mesh is unusable.
pub fn non_finite_error(field: &ScalarField, mesh: &Mesh) -> Option<String> {
    let (lo, hi) = field.bounds();
    // Every vertex lies in the field's bounds: where those are finite in f32 so are the
    // positions, and the mesh is not scanned (a pass over every vertex of every extraction).
    if lo.iter().chain(&hi).all(|&x| (x as f32).is_finite()) {
        return None;
    }
    let i = mesh.first_non_finite()?;
    Some(format!(
        "vertex {i} lies at {:?}: the field's world coordinates (spacing {:?}, origin {:?}, \
         bounds {lo:?} .. {hi:?}) go beyond the range of f32 positions (±3.4e38); check the \
         file's spacing and origin",
        mesh.positions[i],
        field.spacing(),
        field.origin()
    ))
}

/// The note for an empty surface of a field one sample thick along an axis: it has no cell
/// (a cell is 2 × 2 × 2 samples), so no isovalue gives triangles.
pub fn thin_note(dims: [usize; 3]) -> Option<String> {
    let axes: Vec<&str> = (0..3)
        .filter(|&a| dims[a] < 2)
        .map(|a| ["x", "y", "z"][a])
        .collect();
    (!axes.is_empty()).then(|| {
        format!(
            "no triangles: the field ({} × {} × {} samples) is one sample thick along {}, so it \
             has no cells (marching cubes and tetrahedra need 2 × 2 × 2 samples); a single \
             slice has a contour, not a surface",
            dims[0],
            dims[1],
            dims[2],
            axes.join(" and ")
        )
    })
}

/// [`empty_note`] for `field`, or that the field has no finite value (its stats then read
/// 0 … 0, which the note must not present as values: review 34).
pub fn empty_note_of(iso: f64, field: &ScalarField) -> Option<String> {
    if field.finite_range().is_none() {
        return Some(format!(
            "no surface: every voxel is NaN or ±Inf, so no isovalue ({iso}) is crossed"
        ));
    }
    empty_note(iso, field.stats())
}

pub fn empty_note(iso: f64, st: voxflow::data::FieldStats) -> Option<String> {
    // The kernels' tie rule goes by the sign bit: −0.0 counts as negative.
    let above = |v: f64| {
        if iso.is_sign_positive() {
            v >= iso
        } else {
            v > iso
        }
    };
    let num = |v: f64| {
        if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
            format!("{v:e}")
        } else {
            format!("{v}")
        }
    };
    let side = if above(st.min) {
        "at or above"
    } else if !above(st.max) {
        "below"
    } else {
        return None;
    };
    Some(format!(
        "no surface: every voxel is {side} the isovalue {} (finite values {} … {}; voxels \
         equal to the isovalue count as above it when it is 0.0 or positive, below it when it \
         is −0.0 or negative)",
        num(iso),
        num(st.min),
        num(st.max)
    ))
}

/// Turns a mesh to face the other way: normals negated, every triangle's winding reversed.
/// For the kernels' output this is the extraction of `−f` at `−iso`: the same vertices and
/// normals, the same triangles (the tie rule and the vertex parameters are symmetric under
/// `f → −f`).
pub fn flip_facing(mesh: &mut Mesh) {
    for n in &mut mesh.normals {
        *n = [-n[0], -n[1], -n[2]];
    }
    for t in mesh.indices.chunks_exact_mut(3) {
        t.swap(1, 2);
    }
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
            facing: Facing::Higher,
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
            ParamDoc {
                name: "facing",
                doc: "Higher (normals toward larger values, default) | Lower (toward smaller: a bright object faces outward, as in VTK)",
            },
        ]
    }

    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        let inf = f64::INFINITY;
        vec![
            ParamMeta::new("isovalue", "Isovalue", number(-inf, inf, 0.01, ""))
                .doc("in data units (not a 0–1 fraction)")
                .range_from_info("value_range"),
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
            ParamMeta::new("facing", "Normals face", choice(&["Higher", "Lower"])).doc(
                "toward larger or smaller values; Lower: a bright object (CT bone, MRI tissue) faces outward",
            ),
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
    if voxflow::data::det3(&d) < 0.0 {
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
        if p.facing == Facing::Lower {
            flip_facing(&mut mesh);
        }
        orient_mesh(&mut mesh, field);
        if let Some(e) = non_finite_error(field, &mesh) {
            return Err(NodeError::Failed(e));
        }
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
        let precision = f32_resolution(field, &mesh);
        let note = if tris == 0 {
            thin_note(field.dims()).or_else(|| empty_note_of(p.isovalue, field))
        } else {
            precision.and_then(|r| r.note())
        };
        let inward = if tris > 0 {
            inward_note(field, p.isovalue, p.facing)
        } else {
            None
        };
        let out = Outputs::new()
            .with("mesh", Value::Mesh(mesh))
            .with("surface", Value::Scene(Arc::new(r)))
            .with_info("triangles", tris)
            .with_info("vertices", verts)
            .with_info("cells_active", st.cells_active)
            .with_info("tie_vertices", st.tie_vertices)
            .with_info("nonfinite_cells", st.cells_nonfinite)
            .with_info("nonfinite_cells_cut", st.cells_nonfinite_cut)
            .with_info("pinch_splits", st.pinch_splits)
            .with_info("index_blocks_visited", st.blocks_visited)
            .with_info("index_blocks_total", st.blocks_total);
        // The field's finite values, for the editor's isovalue slider.
        let out = if let Some((lo, hi)) = field.finite_range() {
            out.with_info("value_range", vec![lo, hi])
        } else {
            out
        };
        let out = match precision {
            Some(r) => out
                .with_info("zero_area_triangles", r.zero_area)
                .with_info("coincident_vertices", r.coincident_vertices)
                .with_info("duplicate_triangles", r.duplicate_triangles),
            None => out,
        };
        Ok(note
            .into_iter()
            .chain(inward)
            .chain(nonfinite_note(
                st.cells_nonfinite,
                st.cells_nonfinite_cut,
                st.pinch_splits,
            ))
            .fold(out, |o, n| o.with_note(n)))
    }
}

/// Cells with a NaN or ±Inf corner are left out; where the surface crosses them (their finite
/// corners on both sides of the isovalue) it has a hole: says so, and how many vertices were
/// split where two holes met at a grid edge (which would have pinched the surface there).
fn nonfinite_note(cells: u64, cut: u64, splits: u64) -> Option<String> {
    (cut > 0).then(|| {
        let split = if splits > 0 {
            format!(
                "; {splits} {} where two holes met at a grid edge split in two, one per sheet, \
                 so it stays manifold",
                if splits == 1 { "vertex" } else { "vertices" }
            )
        } else {
            String::new()
        };
        format!(
            "{cut} of the {cells} cells left out for NaN/±Inf corners are crossed by the \
             surface: it has holes there (boundary edges inside the volume){split}; replace \
             those voxels before extraction to close it (filter.median leaves NaN out of its \
             windows and fills isolated ones)"
        )
    })
}

/// Which side of `iso` every voxel on the field's six faces lies: `Some(true)` all above,
/// `Some(false)` all below, `None` mixed, equal to it or NaN.
fn border_side(field: &ScalarField, iso: f64) -> Option<bool> {
    let [nx, ny, nz] = field.dims();
    let mut side = None;
    let mut see = |x: f64| -> bool {
        let s = if x > iso {
            true
        } else if x < iso {
            false
        } else {
            return false; // equal or NaN: undecided, stop
        };
        match side {
            None => {
                side = Some(s);
                true
            }
            Some(t) => t == s,
        }
    };
    let faces = [
        (nx, ny, [0, 1, 2], [0, nz - 1]),
        (nx, nz, [0, 2, 1], [0, ny - 1]),
        (ny, nz, [1, 2, 0], [0, nx - 1]),
    ];
    for (n0, n1, axes, ends) in faces {
        for end in ends {
            for b in 0..n1 {
                for a in 0..n0 {
                    let mut ijk = [0; 3];
                    ijk[axes[0]] = a;
                    ijk[axes[1]] = b;
                    ijk[axes[2]] = end;
                    if !see(field.value(ijk[0], ijk[1], ijk[2])) {
                        return None;
                    }
                }
            }
        }
    }
    side
}

/// Where every face voxel lies on one side of the isovalue, each surface is closed around the
/// other side's values; facing toward them is facing inward (an inside-out STL, a negative
/// signed volume), which is said (review25 #2: the default `Higher` on a bright bone mask).
fn inward_note(field: &ScalarField, iso: f64, facing: Facing) -> Option<String> {
    let outside_above = border_side(field, iso)?;
    let (inside, outside, this, other) = if outside_above {
        ("below", "above", "Lower", "Higher")
    } else {
        ("above", "below", "Higher", "Lower")
    };
    let faces_in = match facing {
        Facing::Higher => !outside_above,
        Facing::Lower => outside_above,
    };
    faces_in.then(|| {
        format!(
            "every surface here is closed around values {inside} the isovalue (the volume's faces are all {outside} it) and facing: {this} turns it toward them, inward: an STL of it is inside out, its signed volume negative; facing: {other} turns it outward, as printers and CAD tools expect"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modules::surface::mc::test_util::{canon_tris, never};
    use crate::modules::surface::topology;
    use voxflow::data::Voxels;

    /// A surface closed around the bright side with `facing: Higher` faces inward, and is said;
    /// the outward choice, a surface reaching the faces and an SDF's default are not.
    #[test]
    fn facing_inward_around_a_closed_surface_is_said() {
        let ball = bright_ball(false);
        let note = inward_note(&ball, 0.5, Facing::Higher).unwrap();
        assert!(
            note.contains("closed around values above the isovalue"),
            "{note}"
        );
        assert!(note.ends_with("facing: Lower turns it outward, as printers and CAD tools expect"));
        assert_eq!(inward_note(&ball, 0.5, Facing::Lower), None);
        // The negated ball (an SDF's sign): Higher faces out.
        let sdf = bright_ball(true);
        assert_eq!(inward_note(&sdf, -0.5, Facing::Higher), None);
        assert!(inward_note(&sdf, -0.5, Facing::Lower).is_some());
        // Isovalue 0.1: the surface is still inside (faces ≤ 0); at −0.2 the corners are
        // above it and the faces' centres below: no claim.
        assert!(inward_note(&ball, 0.1, Facing::Higher).is_some());
        assert_eq!(inward_note(&ball, -0.2, Facing::Higher), None);
        // Face voxels equal to the isovalue: undecided.
        let tie = ScalarField::from_fn::<u8>([3; 3], [1.0; 3], [0.0; 3], |p| {
            if p == [1.0; 3] {
                2.0
            } else {
                0.0
            }
        })
        .unwrap();
        assert_eq!(border_side(&tie, 0.0), None);
        assert_eq!(border_side(&tie, 1.0), Some(false));
    }

    /// A bright ball (1 at the centre, falling off with the distance) in a dark volume.
    fn bright_ball(negate: bool) -> ScalarField {
        let n = 24;
        let h = 2.0 / (n - 1) as f64;
        let s = if negate { -1.0 } else { 1.0 };
        ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
            s * (1.0 - (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
        })
        .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn facing_lower_turns_a_bright_ball_outward_as_the_extraction_of_minus_f() {
        let opts = IsoOptions::default();
        let f = bright_ball(false);
        let mut lower = extract(&f, 0.3, &opts, None, &never).unwrap().mesh;
        // Facing higher values (the default): the ball's surface faces inward.
        assert!(topology::signed_volume(&lower) < 0.0);
        flip_facing(&mut lower);
        let v = topology::signed_volume(&lower);
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.7f64.powi(3);
        assert!((v - exact).abs() < 0.02 * exact, "{v} vs {exact}");
        // Every normal points away from the centre (the gradient of 1 − r points inward).
        for (p, n) in lower.positions.iter().zip(&lower.normals) {
            assert!(p[0] * n[0] + p[1] * n[1] + p[2] * n[2] > 0.0, "{p:?} {n:?}");
        }
        // The same mesh as the extraction of −f at −iso.
        let neg = extract(&bright_ball(true), -0.3, &opts, None, &never)
            .unwrap()
            .mesh;
        assert_eq!(lower.positions, neg.positions);
        assert_eq!(lower.normals, neg.normals);
        assert_eq!(canon_tris(&lower, false), canon_tris(&neg, false));
    }

    /// A ball of whole-numbered values at an isovalue its voxels take (ties: vertices 2⁻¹⁰
    /// voxel from them), near the origin and at 10⁵: only there does f32 merge vertices, and
    /// only there is it checked and said.
    #[test]
    fn a_grid_far_from_the_origin_reports_its_zero_area_triangles() {
        let opts = IsoOptions::default();
        let ball = |x0: f64| {
            ScalarField::from_fn::<f32>([24; 3], [1.0; 3], [x0 - 11.5; 3], |p| {
                let d = [0, 1, 2].map(|a| p[a] - x0);
                (10.0 - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()).round()
            })
            .unwrap()
        };
        let near = ball(0.0);
        let m = extract(&near, 3.0, &opts, None, &never).unwrap();
        assert!(m.stats.tie_vertices > 0);
        assert_eq!(f32_resolution(&near, &m.mesh), None);
        let far = ball(1e5);
        let m = extract(&far, 3.0, &opts, None, &never).unwrap().mesh;
        let r = f32_resolution(&far, &m).expect("checked");
        assert_eq!(r.ulp, 2f64.powi(16 - 23));
        let counted = crate::modules::surface::measure::measure(&m)
            .total
            .zero_area;
        assert!(
            r.zero_area > 0 && r.zero_area == counted,
            "{r:?} vs {counted}"
        );
        assert!(r.note().unwrap().contains("zero area"));
        // Merged vertices are counted too (as `surface.measure` counts them), and the note
        // says how coarse f32 is there in voxels.
        let mm = crate::modules::surface::measure::measure(&m).total;
        assert!(
            r.coincident_vertices > 0 && r.coincident_vertices == mm.coincident_vertices,
            "{r:?} vs {mm:?}"
        );
        assert!(
            r.note().unwrap().contains("7.81e-3 voxel"),
            "{:?}",
            r.note()
        );
    }

    #[test]
    fn world_coordinates_beyond_f32_are_an_error_not_an_infinite_mesh() {
        // A spacing of 10³⁸ (a broken header): the ball's vertices lie beyond f32's range.
        let f = ScalarField::from_fn::<f32>([8; 3], [1e38; 3], [0.0; 3], |p| {
            let d = [0, 1, 2].map(|a| p[a] / 1e38 - 3.5);
            2.0 - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .unwrap();
        let m = extract(&f, 0.0, &IsoOptions::default(), None, &never)
            .unwrap()
            .mesh;
        assert!(m.triangle_count() > 0 && m.first_non_finite().is_some());
        let e = non_finite_error(&f, &m).expect("an error");
        assert!(e.contains("range of f32") && e.contains("spacing"), "{e}");
        // At a sane spacing, none.
        let g = ScalarField::from_fn::<f32>([8; 3], [1.0; 3], [0.0; 3], |p| {
            let d = [0, 1, 2].map(|a| p[a] - 3.5);
            2.0 - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .unwrap();
        let m = extract(&g, 0.0, &IsoOptions::default(), None, &never)
            .unwrap()
            .mesh;
        assert_eq!(non_finite_error(&g, &m), None);
    }

    #[test]
    fn a_field_one_sample_thick_says_it_has_no_cells() {
        let f = ScalarField::from_fn::<f32>([1, 6, 5], [1.0; 3], [0.0; 3], |p| p[1] - 2.5).unwrap();
        let m = extract(&f, 0.0, &IsoOptions::default(), None, &never).unwrap();
        assert_eq!(m.mesh.triangle_count(), 0);
        // The field straddles the isovalue: the isovalue note has nothing to say.
        assert_eq!(empty_note(0.0, f.stats()), None);
        let n = thin_note(f.dims()).expect("a note");
        assert!(n.contains("1 × 6 × 5") && n.contains("along x"), "{n}");
        assert!(thin_note([2, 1, 1]).unwrap().contains("along y and z"));
        assert_eq!(thin_note([2, 2, 2]), None);
    }

    #[test]
    fn a_field_with_no_finite_value_says_so_not_a_range_of_zero() {
        let f = ScalarField::new(
            [2, 2, 2],
            [1.0; 3],
            [0.0; 3],
            Voxels::F32(vec![f32::NAN; 8]),
        )
        .unwrap();
        let n = empty_note_of(0.5, &f).expect("a note");
        assert!(
            n.contains("every voxel is NaN or ±Inf") && !n.contains("0 … 0"),
            "{n}"
        );
        let g = ScalarField::new([2, 2, 2], [1.0; 3], [0.0; 3], Voxels::F32(vec![1.0; 8])).unwrap();
        assert!(empty_note_of(0.5, &g)
            .unwrap()
            .contains("finite values 1 … 1"));
    }

    #[test]
    fn an_empty_surface_says_which_side_every_voxel_is_on() {
        let st = |min, max| voxflow::data::FieldStats {
            min,
            max,
            mean: 0.0,
            non_finite: 0,
        };
        // A mask of 0 and 1 at isovalue 0: every voxel ≥ 0 counts as above.
        let n = empty_note(0.0, st(0.0, 1.0)).expect("a note");
        assert!(n.contains("at or above the isovalue 0"), "{n}");
        assert!(empty_note(2.0, st(0.0, 1.0)).unwrap().contains("below"));
        // Negative isovalues: voxels equal to it count as below.
        assert!(empty_note(-3.0, st(-3.0, -3.0)).unwrap().contains("below"));
        assert!(empty_note(-3.0, st(-2.0, 5.0)).unwrap().contains("above"));
        // Straddled: no note (an empty mesh there has other causes, e.g. non-finite voxels).
        assert_eq!(empty_note(0.5, st(0.0, 1.0)), None);
        assert_eq!(empty_note(1.0, st(0.0, 1.0)), None);
        assert_eq!(empty_note(-3.0, st(-4.0, -2.0)), None);
        assert!(empty_note(-3.0, st(-4.0, -3.0)).unwrap().contains("below"));
        // −0.0 is negative for the tie rule: a field of −1 and 0 is all below it (the note
        // had said nothing), and one of 0 and 1 straddles it.
        assert!(empty_note(-0.0, st(-1.0, 0.0)).unwrap().contains("below"));
        assert_eq!(empty_note(-0.0, st(0.0, 1.0)), None);
        assert_eq!(empty_note(0.0, st(-1.0, 0.0)), None);
        // Far from 1, numbers in exponent form.
        let n = empty_note(1e40, st(0.0, 2.5e-7)).unwrap();
        assert!(n.contains("isovalue 1e40") && n.contains("… 2.5e-7"), "{n}");
    }

    #[test]
    fn projects_without_facing_keep_the_old_orientation() {
        let p: IsosurfaceParams = ron::from_str("(isovalue: 2.0)").unwrap();
        assert_eq!(p.facing, Facing::Higher);
        let p: IsosurfaceParams = ron::from_str("(isovalue: 2.0, facing: Lower)").unwrap();
        assert_eq!(p.facing, Facing::Lower);
    }
}
