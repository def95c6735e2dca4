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
//! (vertices, centroids and, in the result's larger triangles, a grid as fine as the input,
//! to the other mesh's triangles, both directions, through a uniform grid; the mean weighted
//! by area).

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
    /// Collapse as long as meshoptimizer's error stays below this (world units): the distance
    /// of each collapsed vertex to the planes of the input triangles it stands for, a quadric
    /// estimate. It is not a bound on the distance to the input surface, which can be larger
    /// (Hausdorff 0.88 at `Error(0.5)` on a CT surface): `report_distance` measures that.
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
    /// Keep the components: none splits or vanishes (handles can still close). Where a result
    /// splits one, the vertices there are locked and meshoptimizer runs again, as for the
    /// other defects.
    pub keep_components: bool,
}

impl Default for SimplifyParams {
    fn default() -> Self {
        SimplifyParams {
            target: Target::Ratio(0.25),
            lock_border: true,
            report_distance: true,
            keep_components: true,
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
                doc: "Ratio(0 < r ≤ 1) | Triangles(n ≥ 1) | Error(e > 0, world units: meshoptimizer's quadric distance estimate, not a Hausdorff bound)",
            },
            ParamDoc {
                name: "lock_border",
                doc: "true | false: boundary vertices never move",
            },
            ParamDoc {
                name: "report_distance",
                doc: "true | false: Hausdorff and mean distance to the input in the info",
            },
            ParamDoc {
                name: "keep_components",
                doc: "true | false: no component splits or vanishes",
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
            .doc("fraction of the triangles, a triangle count, or an error target"),
            ParamMeta::new("target.Ratio", "Ratio", log_number(1e-4, 1.0, ""))
                .doc("fraction of the input's triangles to keep"),
            ParamMeta::new("target.Triangles", "Triangles", integer(1.0, 1e9)),
            ParamMeta::new(
                "target.Error",
                "Max error",
                log_number(1e-6, 1e6, units::WORLD),
            )
            .doc("meshoptimizer's quadric error (a distance estimate to the input's planes, world units); the Hausdorff distance to the input can be larger: see report_distance"),
            ParamMeta::new("lock_border", "Lock border", ParamKind::Bool)
                .doc("boundary vertices stay (open surfaces keep their rim)"),
            ParamMeta::new("report_distance", "Report distance", ParamKind::Bool)
                .doc("Hausdorff and mean distance to the input, in the node's info"),
            ParamMeta::new("keep_components", "Keep components", ParamKind::Bool)
                .doc("no component splits or vanishes (handles can still close)"),
        ]
    }
}

/// What [`simplify`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct SimplifyResult {
    pub mesh: Mesh,
    /// The count aimed at: the one asked for, raised to the components' floor (0 for an
    /// error target on a mesh whose components may vanish).
    pub target_triangles: usize,
    /// The count asked for (the ratio or the count; 0 for an error target).
    pub requested_triangles: usize,
    /// meshoptimizer's own error estimate (world units).
    pub quadric_error: f64,
    /// meshoptimizer runs (1 when the first result was clean).
    pub rounds: usize,
    /// Simplifications of a clean result (1 unless locks kept the count target out of reach).
    pub passes: usize,
    /// Input vertices locked in the last run.
    pub locked_vertices: usize,
    /// No run came out clean within [`MAX_ROUNDS`]: the input is returned unsimplified.
    pub fallback: bool,
}

/// Error bound for count targets: effectively unlimited (its square stays finite in f32).
const UNBOUNDED: f32 = 1e18;

/// meshoptimizer runs before [`simplify`] gives up and returns the input.
pub const MAX_ROUNDS: usize = 12;

/// Runs after this one collapse no further than its error ([`clean_pass`]).
const CAP_AFTER_ROUND: usize = 4;

/// Simplifies `mesh` (indices must be in range). Unreferenced vertices are dropped; kept
/// vertices keep their positions, normals and scalars (normals are computed from the faces
/// when the input has none).
///
/// meshoptimizer does not test the link condition (an edge may collapse when its two ends
/// share a neighbour other than the two opposite vertices), so a collapse can join two
/// surface parts that lie close together, such as the two sides of the zero-thickness sheets
/// that marching cubes leaves at an integer isovalue of integer data (2δ = 2⁻⁹ voxel apart):
/// the result then has an edge with four triangles or a pinched vertex. So each result is
/// checked ([`defect_vertices`], less those the input has itself: non-manifold edges and
/// vertices, new boundary edges, misoriented edges, repeated-index, zero-area and duplicate
/// triangles), and where it has one, the input vertices that went into the offending vertices
/// (the nearest kept vertex in edge hops) are locked, one ring wider each time a defect comes
/// back at a locked vertex ([`lock_around`]), and meshoptimizer runs again on the whole input
/// ([`clean_pass`]); after [`MAX_ROUNDS`] runs without a clean result the input is returned
/// unsimplified. Locks only forbid collapses, and meshoptimizer still works toward the same
/// target elsewhere; after [`CAP_AFTER_ROUND`] runs it may collapse no further than the error
/// that run reached, so that the locks are not made up for by new folds elsewhere. Where locks
/// keep a count target out of reach (the result above it by more than [`count_slack`]), the clean result is simplified
/// again the same way, each time halfway to the target, up to [`MAX_PASSES`] passes in all.
/// The output of a clean (closed or open) manifold input is therefore always a manifold with
/// no new boundary, no repeated-index, zero-area or duplicate triangle. With
/// `keep_components` (the default) the components are kept too ([`Components::changes`]: the
/// same vertices are locked where a component split or vanished). Topology may still change
/// where meshoptimizer closes a tunnel (handles close: on the MNI brain at iso 120, ratio
/// 0.1, χ went from −290 to −268), and without `keep_components` where [`repair`] cancels a
/// collapsed part (small components vanish, a component splits), as a decimation does.
///
/// With `keep_components`, no component can go below a tetrahedron: the count target is raised
/// to at least [`MIN_COMPONENT_TRIANGLES`] per component (an error target stops there too), so
/// that `Triangles(1)` on one closed object gives four triangles, not the input back (where a
/// component would vanish, all its vertices are locked).
pub fn simplify(mesh: &Mesh, p: &SimplifyParams) -> Result<SimplifyResult, String> {
    simplify_with(mesh, p, &|| false)?.ok_or_else(|| "cancelled".to_string())
}

/// Fewest triangles a component keeps with `keep_components` (a tetrahedron).
pub const MIN_COMPONENT_TRIANGLES: usize = 4;

/// [`simplify`], looking at `cancel` before every meshoptimizer run: `Ok(None)` once it says so.
pub fn simplify_with(
    mesh: &Mesh,
    p: &SimplifyParams,
    cancel: &dyn Fn() -> bool,
) -> Result<Option<SimplifyResult>, String> {
    use meshopt::{SimplifyOptions, VertexDataAdapter};
    // meshoptimizer's quadrics are meaningless on NaN or infinite positions (and it may then
    // run for minutes).
    mesh.check_finite()
        .map_err(|e| format!("input mesh: {e}"))?;
    let n = mesh.triangle_count();
    let floor = if p.keep_components && n > 0 {
        (MIN_COMPONENT_TRIANGLES * connectivity::components(mesh).count).min(n)
    } else {
        0
    };
    let (target, error) = match p.target {
        Target::Ratio(r) => (((n as f64 * r).round() as usize).max(1), UNBOUNDED),
        Target::Triangles(t) => ((t as usize).min(n), UNBOUNDED),
        Target::Error(e) => (0, e as f32),
    };
    let requested = target;
    let target = target.max(floor);
    let bytes: &[u8] = bytemuck::cast_slice(&mesh.positions);
    let adapter = VertexDataAdapter::new(bytes, 12, 0).map_err(|e| e.to_string())?;
    let mut options = SimplifyOptions::ErrorAbsolute;
    if p.lock_border {
        options |= SimplifyOptions::LockBorder;
    }
    let keep = p.keep_components;
    // Volumes are held to the input's over all passes (a pass's own input has lost some).
    let original = Volumes::of(&mesh.positions, &mesh.indices);
    let pass = |indices: &[u32], target: usize| {
        clean_pass(
            &mesh.positions,
            indices,
            &original,
            keep,
            cancel,
            |idx, locks, cap, err| {
                let (count, limit) = (3 * target, error.min(cap));
                match locks {
                    None => meshopt::simplify(idx, &adapter, count, limit, options, Some(err)),
                    Some(l) => meshopt::simplify_with_locks(
                        idx,
                        &adapter,
                        l,
                        count,
                        limit,
                        options,
                        Some(err),
                    ),
                }
            },
        )
    };
    let first = if n > 0 {
        pass(&mesh.indices, target)
    } else {
        None
    };
    if cancel() {
        return Ok(None);
    }
    let fallback = n > 0 && first.is_none();
    let mut p0 = first.unwrap_or(Pass {
        indices: mesh.indices.clone(),
        error: 0.0,
        // (An empty mesh runs nothing.)
        rounds: if n > 0 { MAX_ROUNDS } else { 0 },
        locked: 0,
    });
    let mut passes = 1;
    // Where locks kept a count target out of reach, simplify the clean result again (its
    // quadrics start afresh; the error reported is the sum over the passes).
    while !fallback
        && !matches!(p.target, Target::Error(_))
        && passes < MAX_PASSES
        && p0.indices.len() / 3 > target + count_slack(target)
    {
        // Halfway each time: where locks held the first pass back, a milder step folds less,
        // so fewer vertices are locked and more collapse (the foam-like CT surface at ratio 0.1
        // ended at 412 560 triangles in one more step to the target).
        let cur = p0.indices.len() / 3;
        let Some(next) = pass(&p0.indices, target.max(cur / 2)) else {
            break;
        };
        if cancel() {
            return Ok(None);
        }
        passes += 1;
        if next.indices.len() >= p0.indices.len() {
            break;
        }
        p0 = Pass {
            indices: next.indices,
            error: p0.error + next.error,
            rounds: p0.rounds + next.rounds,
            locked: p0.locked.max(next.locked),
        };
    }
    let mut out = connectivity::reindex(mesh, &p0.indices);
    if out.normals.is_empty() {
        out.compute_face_normals();
    }
    Ok(Some(SimplifyResult {
        mesh: out,
        target_triangles: target,
        requested_triangles: requested,
        quadric_error: p0.error,
        rounds: p0.rounds,
        passes,
        locked_vertices: p0.locked,
        fallback,
    }))
}

/// Triangles a count target may be missed by before another pass runs: a thousandth of it. A
/// pass re-runs meshoptimizer on the whole mesh for as many rounds as the first, however few
/// triangles it has left to remove (on a noisy 256³ sphere, 12 rounds and 4 s for the last 378
/// of 527 734, and then no clean result).
pub fn count_slack(target: usize) -> usize {
    target / 1000
}

/// Simplifications of one clean input ([`clean_pass`]) when locks keep a count target out of
/// reach (each later one halfway from its input to the target).
pub const MAX_PASSES: usize = 6;

/// A clean result of [`clean_pass`].
struct Pass {
    indices: Vec<u32>,
    error: f64,
    rounds: usize,
    locked: usize,
}

/// Handles of the closed components of a mesh measured `m` ([`measure::Measures::genus`]), and
/// the fewest triangles a closed mesh with as many can have
/// ([`measure::min_triangles_for_genus`], summed over the components).
pub fn handles(m: &measure::MeshMeasures) -> (u64, u64) {
    let genera = m.components.iter().filter_map(|c| c.genus());
    genera.fold((0, 0), |(h, f), g| {
        (h + g, f + measure::min_triangles_for_genus(g))
    })
}

/// What the node tells the user about simplification `r` of a mesh measured `input`: a target
/// raised for `keep_components`, the input passed on, or a count target missed by more than
/// 5 %. A missed target of a surface with handles also says how many triangles they need at
/// least (a noisy CT surface at its tissue level: 15 484 handles, so at least 62 802 triangles,
/// where the 10 % target was 62 374), and how to be rid of them.
///
/// `border_locked` is the number of border vertices `lock_border` held (0 when it is off):
/// a target missed on an open mesh is often theirs, not the folds' (a 2×2×2 cube corner,
/// 12 of 13 vertices on the border, had blamed "0 vertices locked around folds").
pub fn result_notes(
    r: &SimplifyResult,
    input: &measure::MeshMeasures,
    target: &Target,
    border_locked: usize,
) -> Vec<String> {
    let mut notes = Vec::new();
    let got = r.mesh.triangle_count();
    if r.target_triangles > r.requested_triangles && r.requested_triangles > 0 {
        notes.push(format!(
            "target raised from {} to {} triangles: keep_components keeps each of the {} \
             components, at least {MIN_COMPONENT_TRIANGLES} triangles each (all it has, if \
             fewer)",
            r.requested_triangles, r.target_triangles, input.total.components
        ));
    }
    if r.fallback {
        notes.push(format!(
            "no meshoptimizer result without new folds in {MAX_ROUNDS} runs: the input is \
             passed on unsimplified"
        ));
    } else if let Some(mut note) = match target {
        Target::Error(e) => error_target_held_back(r, input).then(|| {
            format!(
                "the error target {e} left {got} of {} triangles: {} of {} vertices stayed \
                 locked around folds that collapses made where surface parts lie close \
                 together (thin sheets, ties at an integer isovalue, noise), or on closed \
                 parts that would have lost much of their volume, so the rest could not \
                 collapse",
                input.total.triangles, r.locked_vertices, input.total.vertices
            )
        }),
        _ => (got > r.target_triangles + r.target_triangles / 20).then(|| {
            let mut why = Vec::new();
            if border_locked > 0 {
                why.push(format!(
                    "the {border_locked} vertices on the mesh's border are locked (lock_border: \
                     true; false lets the border simplify too)"
                ));
            }
            if r.locked_vertices > 0 {
                why.push(format!(
                    "{} vertices stayed locked around folds that collapses made where surface \
                     parts lie close together (thin sheets, noise), or on closed parts that \
                     would have lost much of their volume, so the rest could not collapse",
                    r.locked_vertices
                ));
            }
            if why.is_empty() {
                why.push("no collapse was left that keeps the mesh clean".into());
            }
            format!(
                "reached {got} triangles, not the target {}: {}",
                r.target_triangles,
                why.join("; and ")
            )
        }),
    } {
        let (handles, floor) = handles(input);
        if handles > 0 {
            // (An error target has no count: its target_triangles is only the floor.)
            let below = if floor > r.target_triangles as u64 && !matches!(target, Target::Error(_))
            {
                ", more than the target"
            } else {
                ""
            };
            // The handles are the closed components' (an open one has no genus): their χ.
            let closed_euler: i64 = input
                .components
                .iter()
                .filter(|c| c.genus().is_some())
                .map(|c| c.euler)
                .sum();
            let of = if input.components.iter().all(|c| c.genus().is_some()) {
                format!("from χ = {closed_euler}")
            } else {
                format!("from the closed components' χ = {closed_euler}")
            };
            note.push_str(&format!(
                ". The input has {handles} handles (genus, {of}): a closed surface with \
                 as many needs at least {floor} triangles{below}, and fewer come only from \
                 collapses that happen to close handles. To get further, remove the handles \
                 before extraction: smooth the volume (filter.smooth) or choose an isovalue \
                 away from the noise"
            ));
        }
        notes.push(note);
    }
    notes
}

/// Whether locks held an error target back: an error target has no count to miss, so this is
/// judged from the locks themselves, where more than a tenth of the input's vertices stayed
/// locked (a checkerboard mask at iso 0.5 came back whole, all its 10 429 vertices locked,
/// with no note). A few locks around a thin sheet are normal and said nothing.
fn error_target_held_back(r: &SimplifyResult, input: &measure::MeshMeasures) -> bool {
    r.locked_vertices * 10 > input.total.vertices
}

/// Runs `simplify(indices, locks, &mut error)` (meshoptimizer; no locks the first time) until
/// a result has no new defect, locking more input vertices after each one that has
/// ([`lock_around`]); `None` after [`MAX_ROUNDS`] runs.
fn clean_pass(
    positions: &[[f32; 3]],
    indices: &[u32],
    original: &Volumes,
    keep_components: bool,
    cancel: &dyn Fn() -> bool,
    mut simplify: impl FnMut(&[u32], Option<&[bool]>, f32, &mut f32) -> Vec<u32>,
) -> Option<Pass> {
    let nv = positions.len();
    let mut locks = vec![false; nv];
    let mut strikes = vec![0u8; nv];
    let mut border: Option<Vec<bool>> = None;
    let mut inherited: Option<Vec<bool>> = None;
    let mut adjacency: Option<Adjacency> = None;
    let input_components = keep_components.then(|| Components::of_input(positions, indices));
    let volumes = Volumes::of(positions, indices);
    let mut cap = f32::INFINITY;
    // The run without locks: its error and the original components' volumes after it.
    let mut natural: Option<(f32, Vec<f64>)> = None;
    for round in 1..=MAX_ROUNDS {
        if cancel() {
            return None;
        }
        let mut err = 0f32;
        let raw = simplify(indices, (round > 1).then_some(&locks[..]), cap, &mut err);
        if round == CAP_AFTER_ROUND {
            // Later runs collapse no further than this one did: with a count target and more
            // and more vertices locked, meshoptimizer pushes collapses into the rest of the
            // mesh to make up the count, and folds it there (on a foam-like CT surface the
            // defects never ran out that way). What the locks hold back is left to the next
            // pass. (Earlier runs are not capped: they reach the count target exactly where
            // a few locks suffice, as on the MNI crops of the tests.)
            cap = err;
        }
        let (out, cancelled) = repair(positions, raw);
        // A closed input needs no border; boundary edges are looked at again with it (and
        // with it from then on).
        let mut bad = defect_vertices(positions, &out, border.as_deref());
        if !bad.is_empty() && border.is_none() {
            let border = border.insert(border_vertices(indices, nv));
            bad = defect_vertices(positions, &out, Some(border));
        }
        if !bad.is_empty() {
            let border = border.as_deref();
            // A defect the input already has is not the simplifier's.
            let inherited = inherited.get_or_insert_with(|| {
                let mut m = vec![false; nv];
                for v in defect_vertices(positions, indices, border) {
                    m[v as usize] = true;
                }
                m
            });
            bad.retain(|&v| !inherited[v as usize]);
        }
        if let Some(t) = &input_components {
            bad.extend(t.changes(&out, &cancelled));
        }
        let turned = volumes.turned(positions, &out);
        if !turned.is_empty() {
            let border = border.get_or_insert_with(|| border_vertices(indices, nv));
            bad.extend(volumes.closed_vertices(&turned, border));
        }
        // A closed component that lost much more of its (original) volume than the run without
        // locks made it lose: the locks pushed collapses onto it. A small part of the mesh is
        // locked. Most of it (a hollow bone beside a rod, a brain that is the whole mesh) would
        // then not simplify at all: the runs are capped at the unlocked run's error instead, so
        // that nothing costlier collapses, and it is locked only if that is not enough.
        // (Capping for a small part held the whole mesh back: a noisy sphere ended 52 % above
        // its target after one pass, for two small components.)
        let mut again = false;
        match &natural {
            None => natural = Some((err, original.volumes(positions, &out))),
            Some((e1, vols)) => {
                let shrunk = original.shrunk(positions, &out, vols);
                if !shrunk.is_empty() {
                    let border = border.get_or_insert_with(|| border_vertices(indices, nv));
                    let vertices = original.closed_vertices(&shrunk, border);
                    if vertices.len() * 10 > nv && cap > *e1 {
                        cap = *e1;
                        again = true;
                    } else {
                        bad.extend(vertices);
                    }
                }
            }
        }
        bad.sort_unstable();
        bad.dedup();
        if bad.is_empty() && !again {
            return Some(Pass {
                indices: out,
                error: err as f64,
                rounds: round,
                locked: locks.iter().filter(|&&l| l).count(),
            });
        }
        if !bad.is_empty() {
            let adj = adjacency.get_or_insert_with(|| Adjacency::new(indices, nv));
            lock_around(adj, &out, &bad, &mut locks, &mut strikes);
        }
    }
    None
}

/// The input's components with their signed volumes (each about its first vertex), to catch a
/// result that turns a closed component inside out or flat: meshoptimizer's collapses can
/// fold a small component (a 240-triangle bone shard of a CT became a tetrahedron of the
/// opposite volume; a cavity, four coplanar vertices) without any edge or triangle defect.
struct Volumes {
    /// Component of each vertex (`u32::MAX`: in no triangle).
    label: Vec<u32>,
    /// Reference point and signed volume per component.
    origin: Vec<[f64; 3]>,
    volume: Vec<f64>,
}

/// How much a closed component that keeps `triangles` in a result may change its volume,
/// relative to its own: 20 / `triangles`, and no less than [`MAX_VOLUME_CHANGE`]. A hollow CT
/// bone of 3 684 triangles, simplified with a thin rod whose locked border held the count
/// back, lost 61 % of its volume at ratio 0.1 (its cavity closed, the tube fell flat), 8.9 % at
/// 0.15 and 0.1 % at 0.12 and 0.05 (review36). A coarse component may legitimately lose more:
/// a ball drawn with its own vertices keeps 75 % of its volume in 48 triangles, 86 % in 96,
/// 94 % in 240, 96 % in 448 (VTK's sphere source, measured), a tetrahedron an eighth.
pub fn allowed_volume_change(triangles: usize) -> f64 {
    (20.0 / triangles.max(1) as f64).max(MAX_VOLUME_CHANGE)
}

/// Least volume change [`allowed_volume_change`] allows (from 400 triangles on).
pub const MAX_VOLUME_CHANGE: f64 = 0.05;

impl Volumes {
    fn of(positions: &[[f32; 3]], indices: &[u32]) -> Volumes {
        let nv = positions.len();
        let c = connectivity::components_of(indices, nv);
        let mut label = vec![u32::MAX; nv];
        let mut origin = vec![[f64::NAN; 3]; c.count];
        for (t, &l) in indices.chunks_exact(3).zip(&c.triangle_label) {
            if origin[l as usize][0].is_nan() {
                origin[l as usize] = positions[t[0] as usize].map(f64::from);
            }
            for &v in t {
                label[v as usize] = l;
            }
        }
        let mut v = Volumes {
            label,
            origin,
            volume: Vec::new(),
        };
        v.volume = v.volumes(positions, indices);
        v
    }

    /// Signed volume per input component of the triangles `indices` (over the same vertices).
    fn volumes(&self, positions: &[[f32; 3]], indices: &[u32]) -> Vec<f64> {
        let mut vol = vec![0f64; self.origin.len()];
        for t in indices.chunks_exact(3) {
            let l = self.label[t[0] as usize];
            if l == u32::MAX {
                continue;
            }
            let o = glam::DVec3::from_array(self.origin[l as usize]);
            let p = |i: u32| glam::DVec3::from_array(positions[i as usize].map(f64::from)) - o;
            vol[l as usize] += p(t[0]).dot(p(t[1]).cross(p(t[2]))) / 6.0;
        }
        vol
    }

    /// Components whose volume in `out` has the other sign than in the input, or less than
    /// 10⁻³ of it (flat); an inscribed tetrahedron keeps an eighth of a ball's volume.
    fn turned(&self, positions: &[[f32; 3]], out: &[u32]) -> Vec<u32> {
        let after = self.volumes(positions, out);
        (0..self.volume.len() as u32)
            .filter(|&c| {
                let (a, b) = (self.volume[c as usize], after[c as usize]);
                a != 0.0 && (a * b <= 0.0 || b.abs() < 1e-3 * a.abs())
            })
            .collect()
    }

    /// Components whose volume in `out` changed from the input's by more than
    /// [`allowed_volume_change`] for the triangles they keep in `out`, and by more than twice
    /// as much as in `natural` (their volumes in the run without locks, meshoptimizer's own
    /// choice for the target: a coarse target legitimately costs a thin torus 4–6 %, as it
    /// costs it in VTK's decimation; what locks elsewhere push further is the fault).
    fn shrunk(&self, positions: &[[f32; 3]], out: &[u32], natural: &[f64]) -> Vec<u32> {
        let after = self.volumes(positions, out);
        let mut kept = vec![0usize; self.volume.len()];
        for t in out.chunks_exact(3) {
            if let Some(k) = kept.get_mut(self.label[t[0] as usize] as usize) {
                *k += 1;
            }
        }
        (0..self.volume.len() as u32)
            .filter(|&c| {
                let c = c as usize;
                let (a, b) = (self.volume[c], after[c]);
                let change = (b - a).abs();
                a != 0.0
                    && change > allowed_volume_change(kept[c]) * a.abs()
                    && change > 2.0 * (natural[c] - a).abs()
            })
            .collect()
    }

    /// The vertices of those of `comps` that are closed in the input (no vertex on `border`):
    /// an open component's volume depends on its reference point and says nothing.
    fn closed_vertices(&self, comps: &[u32], border: &[bool]) -> Vec<u32> {
        let mut take = vec![false; self.volume.len()];
        for &c in comps {
            take[c as usize] = true;
        }
        for (v, &l) in self.label.iter().enumerate() {
            if l != u32::MAX && border[v] {
                take[l as usize] = false;
            }
        }
        (0..self.label.len() as u32)
            .filter(|&v| {
                let l = self.label[v as usize];
                l != u32::MAX && take[l as usize]
            })
            .collect()
    }
}

/// Vertices on a boundary edge (an edge of one triangle).
fn border_vertices(indices: &[u32], nv: usize) -> Vec<bool> {
    let mut border = vec![false; nv];
    for ((a, b), _) in edge_uses(indices).into_iter().filter(|e| e.1 .0 == 1) {
        border[a as usize] = true;
        border[b as usize] = true;
    }
    border
}

/// Undirected edges with (uses, balance of directions), sorted by edge.
fn edge_uses(indices: &[u32]) -> Vec<((u32, u32), (u32, i32))> {
    use rayon::prelude::*;
    let mut e: Vec<(u64, i32)> = indices
        .par_chunks_exact(3)
        .flat_map_iter(|t| {
            (0..3).map(move |k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                (
                    (a.min(b) as u64) << 32 | a.max(b) as u64,
                    if a < b { 1 } else { -1 },
                )
            })
        })
        .collect();
    // (Sorting is most of the cost of checking a run: the whole result is checked after each.)
    e.par_sort_unstable();
    let mut out: Vec<((u32, u32), (u32, i32))> = Vec::with_capacity(e.len() / 2);
    for (key, d) in e {
        let edge = ((key >> 32) as u32, key as u32);
        match out.last_mut() {
            Some(last) if last.0 == edge => {
                last.1 .0 += 1;
                last.1 .1 += d;
            }
            _ => out.push((edge, (1, d))),
        }
    }
    out
}

/// Each triangle's vertex set (sorted) with its index, in triangle order.
fn triangle_sets(indices: &[u32]) -> Vec<([u32; 3], u32)> {
    use rayon::prelude::*;
    indices
        .par_chunks_exact(3)
        .enumerate()
        .map(|(i, t)| {
            let mut k = [t[0], t[1], t[2]];
            k.sort_unstable();
            (k, i as u32)
        })
        .collect()
}

/// Vertices of every defect of `indices` (sorted, unique): edges with more than two triangles,
/// boundary edges not between two `border` vertices (any boundary edge without `border`), two-triangle edges traversed the same way by
/// both, triangles with a repeated index, zero area (f64 cross product) or the vertex set of
/// another, and vertices whose triangles do not form one fan.
pub fn defect_vertices(
    positions: &[[f32; 3]],
    indices: &[u32],
    border: Option<&[bool]>,
) -> Vec<u32> {
    use rayon::prelude::*;
    let mut bad: Vec<u32> = Vec::new();
    for ((a, b), (uses, dir)) in edge_uses(indices) {
        let boundary = uses == 1 && !border.is_some_and(|m| m[a as usize] && m[b as usize]);
        if uses > 2 || boundary || (uses == 2 && dir != 0) {
            bad.extend([a, b]);
        }
    }
    let p = |i: u32| glam::DVec3::from_array(positions[i as usize].map(|x| x as f64));
    let mut sets = triangle_sets(indices);
    for (t, s) in indices.chunks_exact(3).zip(&sets) {
        let repeated = s.0[0] == s.0[1] || s.0[1] == s.0[2];
        let zero = (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])) == glam::DVec3::ZERO;
        if repeated || zero {
            bad.extend(s.0);
        }
    }
    sets.par_sort_unstable();
    for w in sets.windows(2).filter(|w| w[0].0 == w[1].0) {
        bad.extend(w[0].0);
    }
    // One fan per vertex: the corners (v, next, prev) around v chain next → prev into a single
    // cycle, or a single path at a border.
    let mut corners: Vec<(u32, u32, u32)> = indices
        .par_chunks_exact(3)
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .flat_map_iter(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3], t[(k + 2) % 3])))
        .collect();
    corners.par_sort_unstable();
    for fan in corners.chunk_by(|x, y| x.0 == y.0) {
        if !single_fan(fan) {
            bad.push(fan[0].0);
        }
    }
    bad.sort_unstable();
    bad.dedup();
    bad
}

/// Whether the corners of one vertex (sorted by `next`) form one cycle or one path.
fn single_fan(fan: &[(u32, u32, u32)]) -> bool {
    if fan.windows(2).any(|w| w[0].1 == w[1].1) {
        return false; // two triangles leave v along the same edge
    }
    let next = |a: u32| fan.binary_search_by_key(&a, |c| c.1).ok().map(|i| fan[i].2);
    // Start where no corner leads in (a border), else anywhere.
    let mut targets: Vec<u32> = fan.iter().map(|c| c.2).collect();
    targets.sort_unstable();
    let start = fan
        .iter()
        .map(|c| c.1)
        .find(|a| targets.binary_search(a).is_err())
        .unwrap_or(fan[0].1);
    let (mut cur, mut steps) = (start, 0);
    while let Some(nx) = next(cur) {
        steps += 1;
        cur = nx;
        if cur == start || steps > fan.len() {
            break;
        }
    }
    steps == fan.len()
}

/// The vertex-connected components of a triangle list over `nv` vertices: a label per vertex
/// (`u32::MAX`: in no triangle) and each component's triangle count.
pub struct Components {
    label: Vec<u32>,
    triangles: Vec<usize>,
    /// Components with no triangle of nonzero area (only where built with positions,
    /// [`Components::of_input`]).
    flat: Vec<bool>,
}

impl Components {
    pub fn of(indices: &[u32], nv: usize) -> Components {
        let c = connectivity::components_of(indices, nv);
        let mut label = vec![u32::MAX; nv];
        let mut triangles = vec![0usize; c.count];
        for (t, &l) in indices.chunks_exact(3).zip(&c.triangle_label) {
            triangles[l as usize] += 1;
            for &v in t {
                label[v as usize] = l;
            }
        }
        Components {
            label,
            triangles,
            flat: vec![false; c.count],
        }
    }

    /// [`Components::of`] an input, marking the components whose triangles all have zero
    /// area (f64 cross product, as [`defect_vertices`]): such a component has no surface to
    /// keep, and meshoptimizer drops it whatever is locked (its corners are one position, or
    /// on one line), so its going is a defect of the input, not of the simplification (a lone
    /// boundary triangle that `surface.smooth` had shrunk to a point made every run count as
    /// failed, and the whole mesh came back unsimplified).
    pub fn of_input(positions: &[[f32; 3]], indices: &[u32]) -> Components {
        let mut c = Components::of(indices, positions.len());
        c.flat = vec![true; c.triangles.len()];
        let p = |i: u32| glam::DVec3::from_array(positions[i as usize].map(|x| x as f64));
        for t in indices.chunks_exact(3) {
            if (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])) != glam::DVec3::ZERO {
                c.flat[c.label[t[0] as usize] as usize] = false;
            }
        }
        c
    }

    /// Vertices to lock where `out` (a result over the same vertices) splits a component of
    /// `self` (the input) — the vertices of every piece but the largest, and the `cancelled`
    /// vertices in it, where [`repair`] cut a collapsed tube — or loses one (all its
    /// vertices). Empty when every component came out as one piece.
    pub fn changes(&self, out: &[u32], cancelled: &[u32]) -> Vec<u32> {
        let t = Components::of(out, self.label.len());
        let n = self.triangles.len();
        // The result's pieces of each input component (a piece lies in one component:
        // collapses and flips stay within a component).
        let mut pieces: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut seen = vec![false; t.triangles.len()];
        for &v in out {
            let r = t.label[v as usize] as usize;
            if !seen[r] {
                seen[r] = true;
                pieces[self.label[v as usize] as usize].push(r as u32);
            }
        }
        // (A flat input component may vanish: see [`Components::of_input`].)
        let changed: Vec<bool> = pieces
            .iter()
            .zip(&self.flat)
            .map(|(p, &flat)| p.len() > 1 || (p.is_empty() && !flat))
            .collect();
        if !changed.iter().any(|&c| c) {
            return Vec::new();
        }
        // Pieces that are not the largest of their input component.
        let mut minor = vec![false; t.triangles.len()];
        for p in pieces.iter().filter(|p| p.len() > 1) {
            let big = p
                .iter()
                .copied()
                .max_by_key(|&r| (t.triangles[r as usize], std::cmp::Reverse(r)))
                .unwrap_or(0);
            for &r in p.iter().filter(|&&r| r != big) {
                minor[r as usize] = true;
            }
        }
        let mut bad: Vec<u32> = cancelled
            .iter()
            .copied()
            .filter(|&v| {
                let c = self.label[v as usize];
                c != u32::MAX && changed[c as usize]
            })
            .collect();
        for v in 0..self.label.len() {
            let c = self.label[v];
            if c == u32::MAX || !changed[c as usize] {
                continue;
            }
            let r = t.label[v];
            if (r != u32::MAX && minor[r as usize]) || pieces[c as usize].is_empty() {
                bad.push(v as u32);
            }
        }
        bad.sort_unstable();
        bad.dedup();
        bad
    }
}

/// Undirected vertex adjacency of the input (compressed rows; a neighbour may repeat).
pub struct Adjacency {
    offsets: Vec<u32>,
    neighbours: Vec<u32>,
}

impl Adjacency {
    pub fn new(indices: &[u32], nv: usize) -> Self {
        let mut offsets = vec![0u32; nv + 1];
        for &v in indices {
            offsets[v as usize + 1] += 2;
        }
        for i in 0..nv {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut neighbours = vec![0u32; indices.len() * 2];
        for t in indices.chunks_exact(3) {
            for k in 0..3 {
                let v = t[k] as usize;
                let f = fill[v] as usize;
                neighbours[f] = t[(k + 1) % 3];
                neighbours[f + 1] = t[(k + 2) % 3];
                fill[v] += 2;
            }
        }
        Adjacency {
            offsets,
            neighbours,
        }
    }
    fn of(&self, v: u32) -> &[u32] {
        &self.neighbours[self.offsets[v as usize] as usize..self.offsets[v as usize + 1] as usize]
    }
}

/// Locks the input vertices that `indices` (a result) represents by the vertices `bad`: each
/// input vertex belongs to the kept vertex nearest in edge hops (a breadth-first search from
/// all kept vertices at once, in increasing index), and the region of a bad vertex grows by as
/// many rings of the input as the times that vertex was locked before (`strikes`, counted
/// per input vertex), so a defect that comes back gets a wider lock each round while a new
/// one locks only its own cell. A bad vertex that the result does not keep is locked itself
/// (with its rings).
pub fn lock_around(
    adj: &Adjacency,
    indices: &[u32],
    bad: &[u32],
    locks: &mut [bool],
    strikes: &mut [u8],
) {
    let nv = locks.len();
    let mut owner = vec![u32::MAX; nv];
    let mut queue: Vec<u32> = Vec::new();
    for &v in indices {
        if owner[v as usize] == u32::MAX {
            owner[v as usize] = v;
            queue.push(v);
        }
    }
    queue.sort_unstable();
    let mut head = 0;
    while head < queue.len() {
        let u = queue[head];
        head += 1;
        for &w in adj.of(u) {
            if owner[w as usize] == u32::MAX {
                owner[w as usize] = owner[u as usize];
                queue.push(w);
            }
        }
    }
    // Rings still to grow from each vertex of the region (−1: outside).
    let mut rings = vec![-1i32; nv];
    let mut bad_rings = vec![-1i32; nv];
    for &v in bad {
        bad_rings[v as usize] = strikes[v as usize] as i32;
    }
    let top = bad
        .iter()
        .map(|&v| strikes[v as usize] as usize)
        .max()
        .unwrap_or(0);
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); top + 1];
    for v in 0..nv {
        let o = owner[v];
        // A bad vertex the result does not keep (a vanished component, a cancelled triangle's
        // corner) is locked itself.
        let r = if o != u32::MAX && bad_rings[o as usize] >= 0 {
            bad_rings[o as usize]
        } else {
            -1
        }
        .max(if o != v as u32 { bad_rings[v] } else { -1 });
        if r >= 0 {
            rings[v] = r;
            buckets[r as usize].push(v as u32);
        }
    }
    for k in (1..=top).rev() {
        let level = std::mem::take(&mut buckets[k]);
        for u in level {
            if rings[u as usize] != k as i32 {
                continue;
            }
            for &w in adj.of(u) {
                if rings[w as usize] < k as i32 - 1 {
                    rings[w as usize] = k as i32 - 1;
                    buckets[k - 1].push(w);
                }
            }
        }
    }
    for v in 0..nv {
        if rings[v] >= 0 {
            locks[v] = true;
            strikes[v] = strikes[v].saturating_add(1);
        }
    }
}

/// Cleans up what edge collapses leave on exactly flat parts of a mesh (the stair steps of a
/// binary mask), where meshoptimizer's flip test cannot see a fold: (1) "fins", a triangle and
/// its reverse on the same three vertices, glued to the surface along one edge (that edge then
/// has four triangles): every set of triangles on the same three vertices loses an even number
/// of them (pairs of opposite triangles cancel; an odd one is kept); (2) triangles of exactly
/// zero area (one vertex on the opposite edge): the edge opposite the middle vertex is flipped
/// with the neighbour across it, which splits that neighbour at the middle vertex and changes
/// no geometry. A flip that would duplicate an existing edge is skipped. Also returns the
/// vertices of the cancelled triangles (where a collapse may have cut a tube or a handle).
pub fn repair(positions: &[[f32; 3]], mut indices: Vec<u32>) -> (Vec<u32>, Vec<u32>) {
    use rayon::prelude::*;
    use std::collections::HashSet;
    // PASS 1: cancel coincident triangles in pairs (the later ones of each set go).
    let mut sets = triangle_sets(&indices);
    sets.par_sort_unstable();
    let mut drop = vec![false; indices.len() / 3];
    let mut cancelled = Vec::new();
    for same in sets.chunk_by(|a, b| a.0 == b.0).filter(|g| g.len() > 1) {
        let n = same.len() - same.len() % 2;
        for &(_, i) in &same[same.len() - n..] {
            drop[i as usize] = true;
        }
        if n > 0 {
            cancelled.extend(same[0].0);
        }
    }
    std::mem::drop(sets);
    cancelled.sort_unstable();
    cancelled.dedup();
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
        // Directed edge → triangle (the last one where a directed edge repeats), and the
        // undirected edges with those the flips below add and remove.
        let key = |a: u32, b: u32| (a as u64) << 32 | b as u64;
        let mut edge: Vec<(u64, u32)> = indices
            .par_chunks_exact(3)
            .enumerate()
            .flat_map_iter(|(i, t)| (0..3).map(move |k| (key(t[k], t[(k + 1) % 3]), i as u32)))
            .collect();
        edge.par_sort_unstable();
        let edge_to = |a: u32, b: u32| {
            let k = key(a, b);
            let end = edge.partition_point(|e| e.0 <= k);
            (end > 0 && edge[end - 1].0 == k).then(|| edge[end - 1].1 as usize)
        };
        let mut base: Vec<u64> = edge
            .iter()
            .map(|e| {
                let (a, b) = ((e.0 >> 32) as u32, e.0 as u32);
                key(a.min(b), a.max(b))
            })
            .collect();
        base.par_sort_unstable();
        base.dedup();
        let (mut added, mut removed) = (HashSet::new(), HashSet::new());
        let has = |added: &HashSet<u64>, removed: &HashSet<u64>, a: u32, b: u32| {
            let k = key(a.min(b), a.max(b));
            added.contains(&k) || (base.binary_search(&k).is_ok() && !removed.contains(&k))
        };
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
            let Some(j) = edge_to(b, a) else {
                continue;
            };
            if touched[j] || j == i {
                continue;
            }
            let u = [indices[3 * j], indices[3 * j + 1], indices[3 * j + 2]];
            let m = (0..3).find(|&m| u[m] == b && u[(m + 1) % 3] == a);
            let Some(m) = m else { continue };
            let d = u[(m + 2) % 3];
            if d == c || has(&added, &removed, c, d) {
                continue;
            }
            // (a, b, c) + (b, a, d) → (c, a, d) + (c, d, b).
            indices[3 * i..3 * i + 3].copy_from_slice(&[c, a, d]);
            indices[3 * j..3 * j + 3].copy_from_slice(&[c, d, b]);
            let (ab, cd) = (key(a.min(b), a.max(b)), key(c.min(d), c.max(d)));
            added.remove(&ab);
            removed.insert(ab);
            removed.remove(&cd);
            added.insert(cd);
            touched[i] = true;
            touched[j] = true;
        }
    }
    (indices, cancelled)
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
        let Some(r) = simplify_with(mesh, p, &|| ctx.cancelled())? else {
            return Err(NodeError::Cancelled);
        };
        let input = measure::measure(mesh);
        let before = &input.total;
        let after = measure::measure(&r.mesh).total;
        let closed = |m: &measure::Measures| m.boundary_edges == 0 && m.non_manifold_edges == 0;
        if closed(before) && !closed(&after) {
            return Err(NodeError::Failed(format!(
                "internal: simplification opened a closed manifold ({} boundary, {} non-manifold edges)",
                after.boundary_edges, after.non_manifold_edges
            )));
        }
        let (handles, handle_floor) = handles(&input);
        let mut o = Outputs::new();
        let border_locked = if p.lock_border {
            border_vertices(&mesh.indices, mesh.positions.len())
                .iter()
                .filter(|&&b| b)
                .count()
        } else {
            0
        };
        for note in result_notes(&r, &input, &p.target, border_locked) {
            o = o.with_note(note);
        }
        let mut o = o
            .with_info("input_triangles", mesh.triangle_count())
            .with_info("requested_triangles", r.requested_triangles)
            .with_info("target_triangles", r.target_triangles)
            .with_info("triangles", r.mesh.triangle_count())
            .with_info("quadric_error", r.quadric_error)
            .with_info("rounds", r.rounds)
            .with_info("passes", r.passes)
            .with_info("locked_vertices", r.locked_vertices)
            .with_info("unsimplified_fallback", r.fallback)
            .with_info("boundary_edges", after.boundary_edges)
            .with_info("non_manifold_edges", after.non_manifold_edges)
            .with_info("input_boundary_edges", before.boundary_edges)
            .with_info("input_non_manifold_edges", before.non_manifold_edges)
            .with_info("components", after.components)
            .with_info("input_components", before.components)
            .with_info("euler", after.euler)
            .with_info("input_euler", before.euler)
            .with_info("input_handles", handles)
            .with_info("handle_floor_triangles", handle_floor);
        if p.report_distance {
            let d = distance::mesh_distance(mesh, &r.mesh);
            o = o
                .with_info("hausdorff", d.hausdorff)
                .with_info("mean_distance", d.mean)
                .with_info("distance_method", "vertices, triangle centroids and a barycentric grid in triangles larger than the other mesh's, to the nearest triangle, both directions; mean weighted by area (Metro)");
        }
        Ok(o.with("mesh", Value::Mesh(Arc::new(r.mesh))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modules::surface::accuracy::{self, Surface};
    use crate::modules::surface::mc::{extract, IsoOptions, Method, Normals};
    use voxflow::data::{ScalarField, Voxels};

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
                    t <= r.target_triangles + count_slack(r.target_triangles)
                        && t * 100 >= r.target_triangles * 95,
                    "{name} {ratio}: {t}"
                );
                // No unreferenced vertices.
                assert_eq!(topo.unreferenced, 0);
            }
        }
    }

    #[test]
    fn targets_below_a_tetrahedron_per_component_give_tetrahedra_not_the_input() {
        // Two spheres: `Triangles(1)` and an error bound larger than the objects ask for less
        // than a closed component can be; with keep_components each comes out a closed
        // manifold of four triangles (an outside check found the input passed back unchanged).
        let (a, _) = mc(32, |p| accuracy::sphere_sdf(p, [-0.45, 0.0, 0.0], 0.35));
        let (b, _) = mc(32, |p| accuracy::sphere_sdf(p, [0.45, 0.0, 0.0], 0.35));
        let mut m = a.clone();
        let off = m.positions.len() as u32;
        m.positions.extend(&b.positions);
        m.normals.extend(&b.normals);
        m.indices.extend(b.indices.iter().map(|&i| i + off));
        for target in [Target::Triangles(1), Target::Error(100.0)] {
            let p = SimplifyParams {
                target: target.clone(),
                ..Default::default()
            };
            let r = simplify(&m, &p).unwrap();
            let (_, boundary, nm, mis) = edge_census(&r.mesh);
            eprintln!(
                "{target:?}: {} → {} triangles, target {} (asked {}), rounds {}, fallback {}",
                m.triangle_count(),
                r.mesh.triangle_count(),
                r.target_triangles,
                r.requested_triangles,
                r.rounds,
                r.fallback
            );
            assert_eq!(
                r.target_triangles,
                2 * MIN_COMPONENT_TRIANGLES,
                "{target:?}"
            );
            assert!(!r.fallback, "{target:?}");
            assert_eq!((boundary, nm, mis), (0, 0, 0), "{target:?}");
            assert_eq!(connectivity::components(&r.mesh).count, 2, "{target:?}");
            // A tetrahedron each.
            assert_eq!(
                r.mesh.triangle_count(),
                2 * MIN_COMPONENT_TRIANGLES,
                "{target:?}"
            );
        }
    }

    /// A plate with 3 × 3 holes (genus 9): a closed surface of genus 9 has at least 60
    /// triangles, so `Triangles(12)` is missed, and the note says why and what to do.
    #[test]
    fn a_missed_target_names_the_handles_and_the_fewest_triangles_they_need() {
        let plate = |p: [f64; 3]| {
            let b = [p[0].abs() - 0.8, p[1].abs() - 0.8, p[2].abs() - 0.15];
            let mut d = b[0].max(b[1]).max(b[2]);
            for cx in [-0.5, 0.0, 0.5] {
                for cy in [-0.5, 0.0, 0.5] {
                    let r = ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt();
                    d = d.max(0.15 - r);
                }
            }
            d
        };
        let (m, _) = mc(48, plate);
        let input = measure::measure(&m);
        assert_eq!(input.components.len(), 1);
        assert_eq!(input.components[0].genus(), Some(9));
        assert_eq!(handles(&input), (9, 60));
        let target = Target::Triangles(12);
        let p = SimplifyParams {
            target: target.clone(),
            ..Default::default()
        };
        let r = simplify(&m, &p).unwrap();
        let after = measure::measure(&r.mesh);
        eprintln!(
            "{} → {} triangles, χ {} → {}",
            m.triangle_count(),
            r.mesh.triangle_count(),
            input.total.euler,
            after.total.euler
        );
        assert!(
            r.mesh.triangle_count() as u64
                >= measure::min_triangles_for_genus(after.components[0].genus().expect("closed"))
        );
        let notes = result_notes(&r, &input, &target, 0);
        assert_eq!(notes.len(), 1, "{notes:?}");
        let n = &notes[0];
        assert!(
            n.starts_with(&format!(
                "reached {} triangles, not the target 12",
                r.mesh.triangle_count()
            )),
            "{n}"
        );
        assert!(n.contains("9 handles (genus, from χ = -16)"), "{n}");
        assert!(
            n.contains("at least 60 triangles, more than the target"),
            "{n}"
        );
        assert!(n.contains("filter.smooth"), "{n}");
        // A sphere has no handles: a missed target says nothing of them.
        let (ball, _) = mc(24, |p| accuracy::sphere_sdf(p, C, 0.7));
        let bm = measure::measure(&ball);
        assert_eq!(handles(&bm), (0, 4));
        let mut missed = simplify(&ball, &SimplifyParams::default()).unwrap();
        missed.target_triangles = 4;
        let notes = result_notes(&missed, &bm, &Target::Triangles(4), 0);
        assert!(
            notes.len() == 1 && !notes[0].contains("handles"),
            "{notes:?}"
        );
        // A target missed with no fold locks but a locked border names the border, not
        // "0 vertices stayed locked".
        missed.locked_vertices = 0;
        let notes = result_notes(&missed, &bm, &Target::Triangles(4), 12);
        assert!(
            notes.len() == 1
                && notes[0].contains("the 12 vertices on the mesh's border are locked")
                && !notes[0].contains("stayed locked"),
            "{notes:?}"
        );
        // The handles of a mesh with an open part come from its closed components' χ.
        let open = Mesh {
            positions: vec![[5.0, 5.0, 5.0], [6.0, 5.0, 5.0], [5.0, 6.0, 5.0]],
            normals: vec![[0.0, 0.0, 1.0]; 3],
            indices: vec![0, 1, 2],
            scalars: None,
        };
        let mixed = crate::modules::surface::connectivity::tests::concat(&[m.clone(), open]);
        let mm = measure::measure(&mixed);
        let mut r = simplify(&mixed, &SimplifyParams::default()).unwrap();
        r.target_triangles = 12;
        let notes = result_notes(&r, &mm, &Target::Triangles(12), 0);
        assert!(
            notes
                .iter()
                .any(|n| n.contains("9 handles (genus, from the closed components' χ = -16)")),
            "{notes:?} (whole mesh χ {})",
            mm.total.euler
        );
    }

    #[test]
    fn non_finite_positions_are_refused() {
        let (mut m, _) = mc(16, |p| accuracy::sphere_sdf(p, C, 0.7));
        m.positions[3][1] = f32::NAN;
        let e = simplify(&m, &SimplifyParams::default()).unwrap_err();
        assert!(e.contains("vertex 3") && e.contains("non-finite"), "{e}");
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
            assert!(
                r.mesh.triangle_count() <= r.target_triangles + count_slack(r.target_triangles)
            );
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
        let (out, _) = repair(&pos, idx);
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

    /// `f` inside a border of zeros: every positive isovalue gives closed surfaces.
    fn pad_u8(f: &ScalarField) -> ScalarField {
        let (d, h, o) = (f.dims(), f.spacing(), f.origin());
        let Voxels::U8(v) = f.voxels() else {
            panic!("u8 expected")
        };
        let e = d.map(|x| x + 2);
        let mut w = vec![0u8; e[0] * e[1] * e[2]];
        for k in 0..d[2] {
            for j in 0..d[1] {
                let r = e[0] * (j + 1 + e[1] * (k + 1)) + 1;
                let s = d[0] * (j + d[1] * k);
                w[r..r + d[0]].copy_from_slice(&v[s..s + d[0]]);
            }
        }
        let org = std::array::from_fn(|a| o[a] - h[a]);
        ScalarField::new(e, h, org, Voxels::U8(w)).unwrap()
    }

    /// meshoptimizer alone (and [`repair`]), as `simplify` was before it checked its results.
    fn plain_meshopt(m: &Mesh, target: usize) -> Mesh {
        let bytes: &[u8] = bytemuck::cast_slice(&m.positions);
        let adapter = meshopt::VertexDataAdapter::new(bytes, 12, 0).unwrap();
        let options =
            meshopt::SimplifyOptions::ErrorAbsolute | meshopt::SimplifyOptions::LockBorder;
        let raw = meshopt::simplify(&m.indices, &adapter, 3 * target, UNBOUNDED, options, None);
        connectivity::reindex(m, &repair(&m.positions, raw).0)
    }

    /// Marching cubes of `f` at each `iso` (closed by construction), simplified at ratios 0.5,
    /// 0.25 and 0.1: every output must be a clean closed manifold (by `topology::check`: no
    /// boundary, non-manifold or misoriented edge, no pinched vertex, no repeated-index,
    /// zero-area or duplicate triangle, no unreferenced vertex) and, when `near_target`, within
    /// 10 % below the target count. Returns (cases, cases where meshoptimizer alone gives a
    /// mesh that is not a clean closed manifold).
    fn assert_clean_at_integer_isovalues(
        f: &ScalarField,
        isos: &[f64],
        near_target: bool,
        what: &str,
    ) -> (usize, usize) {
        let o = IsoOptions {
            method: Method::MarchingCubes,
            normals: Normals::Gradient,
            threads: Some(1),
        };
        let mut bad = Vec::new();
        let (mut cases, mut plain_bad) = (0, 0);
        for &iso in isos {
            let m = extract(f, iso, &o, None, &|| false).unwrap().mesh;
            let t0 = crate::modules::surface::topology::check(&m);
            assert!(t0.is_closed_manifold(), "{what} iso {iso}: input {t0:?}");
            if m.triangle_count() < 100 {
                continue;
            }
            for ratio in [0.5, 0.25, 0.1] {
                cases += 1;
                let p = SimplifyParams {
                    target: Target::Ratio(ratio),
                    ..Default::default()
                };
                let r = simplify(&m, &p).unwrap();
                let plain = plain_meshopt(&m, r.target_triangles);
                plain_bad +=
                    !crate::modules::surface::topology::check(&plain).is_closed_manifold() as usize;
                let t = crate::modules::surface::topology::check(&r.mesh);
                let n = r.mesh.triangle_count();
                eprintln!("{what} iso {iso} ratio {ratio}: {} → {n} (target {}), rounds {}, passes {}, locked {}, fallback {}", m.triangle_count(), r.target_triangles, r.rounds, r.passes, r.locked_vertices, r.fallback);
                if t.euler != t0.euler {
                    eprintln!(
                        "  euler {} → {}, components {} → {}",
                        t0.euler, t.euler, t0.components, t.components
                    );
                }
                if !t.is_closed_manifold() || t.unreferenced != 0 {
                    bad.push(format!(
                        "{what} iso {iso} ratio {ratio}: {} → {n} triangles: {t:?}",
                        m.triangle_count()
                    ));
                }
                // `keep_components` (the default): no component splits or vanishes.
                if t.components != t0.components {
                    bad.push(format!(
                        "{what} iso {iso} ratio {ratio}: {} → {} components",
                        t0.components, t.components
                    ));
                }
                // Close to the target: at most a thousandth above it, and within 10 % of it (plus the four
                // triangles each component needs at the very least).
                let floor = r.target_triangles * 9 / 10;
                let most = r.target_triangles + count_slack(r.target_triangles);
                let reached = n <= most && n + 4 * t0.components >= floor;
                if near_target && !reached {
                    bad.push(format!(
                        "TARGET {what} iso {iso} ratio {ratio}: {n} triangles for target {}, {} components",
                        r.target_triangles, t0.components
                    ));
                }
            }
        }
        assert!(
            bad.is_empty(),
            "{} of {cases} cases:\n{}",
            bad.len(),
            bad.join("\n")
        );
        eprintln!("{what}: {cases} cases, {plain_bad} not clean from meshoptimizer alone");
        (cases, plain_bad)
    }

    /// Integer volumes at integer isovalues (issue 9 §3): the tie rule leaves zero-thickness
    /// sheets whose two sides lie 2δ = 2⁻⁹ voxel apart; meshoptimizer's collapses do not test
    /// the link condition and could join them at an edge (non-manifold). Random few-valued u8
    /// volumes (plateaus and one-voxel valleys equal to the isovalue) and a quantized ball.
    #[test]
    fn integer_volumes_at_integer_isovalues_simplify_to_closed_manifolds() {
        let mut rng = crate::modules::surface::mc::test_util::Lcg(9);
        let mut plain_bad = 0;
        for case in 0..12 {
            let dims = [14 + case % 5, 16, 12 + case % 3 * 3];
            let levels = 3 + (case % 3) as u8;
            let v = crate::modules::surface::ties::few_valued(
                &mut rng,
                dims,
                levels,
                case % 2 == 1,
                true,
            );
            let f =
                ScalarField::new(dims, [1.0, 0.75, 1.5], [-3.0, 2.0, 0.5], Voxels::U8(v)).unwrap();
            let isos: Vec<f64> = (1..levels).map(|l| l as f64).collect();
            // Surfaces of genus up to ~100 in a few thousand triangles, all of it tubes one or
            // two voxels wide: there locks can keep the target out of reach (not asserted).
            let what = format!("random case {case}");
            plain_bad += assert_clean_at_integer_isovalues(&f, &isos, false, &what).1;
        }
        // A ball quantized to 8 terraces (every isovalue lies on a terrace).
        let n = 40;
        let f = ScalarField::from_fn::<u8>([n; 3], [1.0; 3], [0.0; 3], |p| {
            let r = ((p[0] - 19.3).powi(2) + (p[1] - 20.1).powi(2) + (p[2] - 19.7).powi(2)).sqrt();
            (8.0 * (1.0 - r / 16.0)).round().clamp(0.0, 8.0)
        })
        .unwrap();
        let isos: Vec<f64> = (1..8).map(|l| l as f64).collect();
        assert_clean_at_integer_isovalues(&f, &isos, true, "terraced ball");
        // The random volumes do exercise the defect.
        assert!(plain_bad > 10, "{plain_bad}");
    }

    /// The 40³ crop of the MNI T1 (u8, 210 distinct values) inside a border of zeros, at
    /// integer isovalues 10, 20, …, 250.
    #[test]
    fn mni_crop_at_integer_isovalues_simplifies_to_closed_manifolds() {
        let Some(full) = crate::modules::surface::ties::mni() else {
            return;
        };
        let f = pad_u8(&crate::modules::surface::ties::mni_crop(&full));
        let isos: Vec<f64> = (1..=25).map(|l| 10.0 * l as f64).collect();
        let (cases, plain_bad) = assert_clean_at_integer_isovalues(&f, &isos, true, "MNI crop");
        // meshoptimizer alone joins the tie sheets in most of these cases.
        assert!(cases >= 60 && plain_bad >= 20, "{cases} {plain_bad}");
    }

    /// Two balls joined by thin tubes (one voxel across): quadric collapses cut such tubes
    /// (their cross-section collapses to a fin, which [`repair`] cancels). With
    /// `keep_components` (the default) the mesh stays one closed component; without, it splits
    /// here, and each piece is still a clean closed manifold.
    #[test]
    fn keep_components_keeps_thin_tubes_from_cutting_a_mesh_apart() {
        let (n, r) = (48, 9.0);
        let f = ScalarField::from_fn::<f32>([n, 28, 28], [1.0; 3], [0.0; 3], |p| {
            let ball = |cx: f64| {
                r - ((p[0] - cx).powi(2) + (p[1] - 13.7).powi(2) + (p[2] - 14.2).powi(2)).sqrt()
            };
            // Tubes of radius 0.55 along x between the balls, at a few heights.
            let tube = |y: f64, z: f64| 0.55 - ((p[1] - y).powi(2) + (p[2] - z).powi(2)).sqrt();
            let x_in = if (10.0..38.0).contains(&p[0]) {
                0.0
            } else {
                -10.0
            };
            let tubes = [(13.7, 14.2), (10.3, 12.1), (16.9, 16.4)]
                .iter()
                .map(|&(y, z)| tube(y, z) + x_in)
                .fold(f64::MIN, f64::max);
            ball(11.3).max(ball(36.6)).max(tubes)
        })
        .unwrap();
        let o = IsoOptions {
            method: Method::MarchingCubes,
            normals: Normals::Gradient,
            threads: Some(1),
        };
        let m = extract(&f, 0.0, &o, None, &|| false).unwrap().mesh;
        let t0 = crate::modules::surface::topology::check(&m);
        assert!(t0.is_closed_manifold() && t0.components == 1, "{t0:?}");
        let mut split = 0;
        for ratio in [0.1, 0.05, 0.02] {
            for keep in [true, false] {
                let p = SimplifyParams {
                    target: Target::Ratio(ratio),
                    keep_components: keep,
                    ..Default::default()
                };
                let r = simplify(&m, &p).unwrap();
                let t = crate::modules::surface::topology::check(&r.mesh);
                eprintln!(
                    "ratio {ratio} keep {keep}: {} → {} triangles, {} components, rounds {}, fallback {}",
                    m.triangle_count(),
                    r.mesh.triangle_count(),
                    t.components,
                    r.rounds,
                    r.fallback
                );
                assert!(t.is_closed_manifold(), "ratio {ratio} keep {keep}: {t:?}");
                if keep {
                    assert_eq!(t.components, 1, "ratio {ratio}");
                    assert!(!r.fallback, "ratio {ratio}");
                    assert!(
                        r.mesh.triangle_count() < m.triangle_count() / 4,
                        "ratio {ratio}"
                    );
                } else {
                    split += (t.components > 1) as usize;
                }
            }
        }
        // The tubes do get cut without the guard.
        assert!(split > 0);
    }

    #[test]
    fn defect_vertices_finds_each_defect_and_lock_around_grows_with_strikes() {
        // Two tetrahedra (0–3 and 3–6) sharing vertex 3: closed, but 3 is pinched.
        let pos: Vec<[f32; 3]> = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 1.0, 1.0],
            [0.0, 1.0, 2.0],
            [0.0, 0.0, 2.0],
        ];
        let tet = |a: u32, b: u32, c: u32, d: u32| vec![a, c, b, a, b, d, a, d, c, b, c, d];
        let one = tet(0, 1, 2, 3);
        assert!(defect_vertices(&pos, &one, None).is_empty());
        let mut two = one.clone();
        two.extend(tet(3, 4, 5, 6));
        assert_eq!(defect_vertices(&pos, &two, None), vec![3]);
        // A third triangle on edge 1–2 (non-manifold), then a repeated index.
        let mut fin = one.clone();
        fin.extend([1, 2, 4]);
        assert_eq!(defect_vertices(&pos, &fin, None), vec![1, 2, 4]);
        let mut rep = one.clone();
        rep.extend([4, 4, 5]);
        assert!(defect_vertices(&pos, &rep, None).contains(&4));
        // A duplicate (same vertex set), and a zero-area triangle (0, 3, 6 on the z axis).
        let mut dup = one.clone();
        dup.extend([0, 1, 2]);
        assert!(defect_vertices(&pos, &dup, None).contains(&0));
        let mut flat = one.clone();
        flat.extend([0, 3, 6]);
        assert!(defect_vertices(&pos, &flat, None).contains(&6));
        // An open triangle: boundary edges are defects unless both ends are on the border.
        let open = vec![0, 1, 2];
        assert_eq!(defect_vertices(&pos, &open, None), vec![0, 1, 2]);
        let border = vec![true, true, true, false, false, false, false];
        assert!(defect_vertices(&pos, &open, Some(&border)).is_empty());

        // A strip of 8 vertices 0–1–…–7 (triangles (i, i+1, i+2)); kept vertices 0 and 7.
        let strip: Vec<u32> = (0..6).flat_map(|i| [i, i + 1, i + 2]).collect();
        let adj = Adjacency::new(&strip, 8);
        let kept = [0, 7, 7];
        let mut locks = vec![false; 8];
        let mut strikes = vec![0u8; 8];
        lock_around(&adj, &kept, &[0], &mut locks, &mut strikes);
        // Breadth-first from 0 and 7 (each vertex touches i ± 1, i ± 2): 0 owns 0–4, 7 owns 5–7.
        let first: Vec<usize> = (0..8).filter(|&v| locks[v]).collect();
        assert_eq!(first, vec![0, 1, 2, 3, 4]);
        // The same defect again: one ring wider.
        lock_around(&adj, &kept, &[0], &mut locks, &mut strikes);
        let second: Vec<usize> = (0..8).filter(|&v| locks[v]).collect();
        assert_eq!(second, vec![0, 1, 2, 3, 4, 5, 6]);
        assert_eq!(strikes[0], 2);
    }

    /// A closed component that keeps many triangles may not lose much of its volume (review36:
    /// a hollow CT bone fell flat, −61 %, with no defect), a coarse one may (a ball drawn with
    /// few triangles legitimately loses a quarter). The result is stood in for by the input's
    /// triangles over shrunk positions.
    #[test]
    fn a_fine_component_that_loses_its_volume_is_caught_a_coarse_one_is_not() {
        use super::super::connectivity::tests::{concat, uv_sphere};
        let fine = uv_sphere([0.0; 3], 2.0, 20, 30); // 1 140 triangles
        let coarse = uv_sphere([5.0, 0.0, 0.0], 0.3, 4, 6); // 36 triangles
        assert!(fine.triangle_count() >= 400 && coarse.triangle_count() < 40);
        let nf = fine.positions.len();
        let m = concat(&[fine, coarse]);
        let v = Volumes::of(&m.positions, &m.indices);
        // (The run without locks changed nothing.)
        let natural = v.volume.clone();
        // Shrink each sphere about its centre by `k` (volume × k³).
        let shrunk = |kf: f32, kc: f32| -> Vec<[f32; 3]> {
            m.positions
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let (k, cx) = if i < nf { (kf, 0.0) } else { (kc, 5.0) };
                    [cx + (p[0] - cx) * k, p[1] * k, p[2] * k]
                })
                .collect()
        };
        // −8.7 % of a fine component: caught; −3 %: kept.
        let shrunk_comps = |p: &[[f32; 3]], nat: &[f64]| v.shrunk(p, &m.indices, nat);
        assert_eq!(shrunk_comps(&shrunk(0.97, 1.0), &natural), vec![0]);
        assert!(shrunk_comps(&shrunk(0.99, 1.0), &natural).is_empty());
        // −27 % of a 36-triangle ball: within 20 / 36.
        assert!(shrunk_comps(&shrunk(1.0, 0.9), &natural).is_empty());
        // Where the run without locks lost 5 % already, −8.7 % is within twice that.
        let natural_loss = v.volumes(&shrunk(0.983, 1.0), &m.indices);
        assert!(shrunk_comps(&shrunk(0.97, 1.0), &natural_loss).is_empty());
        assert!((allowed_volume_change(36) - 20.0 / 36.0).abs() < 1e-12);
        assert_eq!(allowed_volume_change(4000), MAX_VOLUME_CHANGE);
    }

    /// A simplification that turns a small closed component inside out or flat, with no edge
    /// or triangle defect, is caught: that component's vertices are locked and the next run
    /// keeps it (a stand-in for meshoptimizer that inverts the small sphere unless it is
    /// locked).
    #[test]
    fn a_component_turned_inside_out_or_flat_is_locked_and_kept() {
        use super::super::connectivity::tests::{concat, uv_sphere};
        let big = uv_sphere([0.0; 3], 2.0, 8, 12);
        let small = uv_sphere([5.0, 0.0, 0.0], 0.3, 4, 6);
        let nb = big.positions.len();
        let m = concat(&[big.clone(), small.clone()]);
        let split = big.indices.len();
        let runs = std::cell::Cell::new(0);
        let pass = clean_pass(
            &m.positions,
            &m.indices,
            &Volumes::of(&m.positions, &m.indices),
            true,
            &|| false,
            |idx, locks, _, _| {
                runs.set(runs.get() + 1);
                let mut out = idx.to_vec();
                if !locks.is_some_and(|l| l[nb..].iter().all(|&x| x)) {
                    for t in out[split..].chunks_mut(3) {
                        t.swap(1, 2);
                    }
                }
                out
            },
        )
        .expect("a clean result");
        assert_eq!(runs.get(), 2, "one run inverted it, the next kept it");
        assert_eq!(pass.indices, m.indices);
        assert_eq!(pass.locked, small.positions.len());
        // Flat: the small sphere pressed into the plane z = 0 (as the result's positions).
        let v = Volumes::of(&m.positions, &m.indices);
        let mut flat = m.positions.clone();
        for p in &mut flat[nb..] {
            p[2] *= 1e-6;
        }
        assert_eq!(v.turned(&flat, &m.indices), vec![1]);
        assert!(v.turned(&m.positions, &m.indices).is_empty());
        // Open components are left out: their volume means nothing.
        let mut border = vec![false; m.positions.len()];
        border[nb] = true;
        let closed = v.closed_vertices(&[0, 1], &border);
        assert_eq!(closed, (0..nb as u32).collect::<Vec<_>>());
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
    fn a_degenerate_input_triangle_does_not_block_the_rest() {
        // A closed ball and, apart from it, one open triangle whose corners are one point (as
        // `surface.smooth` with `boundary: Smooth` had left a lone boundary triangle): the
        // defect checks had counted that triangle in every run, and after 12 runs the whole
        // input came back unsimplified.
        let (ball, _) = mc(32, |p| accuracy::sphere_sdf(p, C, 0.7));
        let q = [0.9f32; 3];
        let speck = Mesh {
            positions: vec![q, q, q],
            normals: Vec::new(),
            indices: vec![0, 1, 2],
            scalars: None,
        };
        let mut ball = ball;
        ball.normals.clear();
        let m = connectivity::tests::concat(&[ball.clone(), speck]);
        let p = SimplifyParams {
            target: Target::Ratio(0.1),
            ..Default::default()
        };
        let r = simplify(&m, &p).unwrap();
        eprintln!(
            "{} → {} triangles, {} runs, fallback {}",
            m.triangle_count(),
            r.mesh.triangle_count(),
            r.rounds,
            r.fallback
        );
        assert!(!r.fallback);
        assert!(r.mesh.triangle_count() < m.triangle_count() / 5);
    }

    #[test]
    fn an_error_target_held_back_by_locks_says_so() {
        // The note is judged from the locks (an error target has no count to miss): none
        // where few vertices were locked, one naming the locked vertices where many were.
        let (m, _) = mc(24, |p| accuracy::sphere_sdf(p, C, 0.7));
        let input = measure::measure(&m);
        let target = Target::Error(5.0);
        let mut r = simplify(
            &m,
            &SimplifyParams {
                target: target.clone(),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(result_notes(&r, &input, &target, 0).is_empty());
        r.locked_vertices = input.total.vertices;
        let notes = result_notes(&r, &input, &target, 0);
        let n = format!(
            "{} of {} vertices stayed locked",
            r.locked_vertices, input.total.vertices
        );
        assert!(notes.len() == 1 && notes[0].contains(&n), "{notes:?}");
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
