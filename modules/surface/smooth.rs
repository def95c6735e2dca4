//! `surface.smooth`: Taubin λ|μ smoothing (G. Taubin, "A signal processing approach to fair
//! surface design", SIGGRAPH 1995), a low-pass filter on the mesh that does not shrink it.
//!
//! Each iteration applies two umbrella-Laplacian steps, `p ← p + λ·Δp` then `p ← p + μ·Δp`
//! with `Δp = mean(neighbours) − p` (uniform weights), `λ > 0 > μ`, `μ < −λ`. The frequency
//! response per iteration is `f(k) = (1 − λk)(1 − μk)` for a Laplacian eigenvalue `k ∈ [0, 2]`:
//! ≈ 1 below the pass-band frequency `k_PB = 1/λ + 1/μ` and < 1 above, so the noise of
//! extraction (stair steps, k near 1–2) is damped while the shape (k ≈ 0) keeps its size.
//! Given `λ` and `k_PB`, `μ = 1/(k_PB − 1/λ)`. Laplacian smoothing alone (μ = 0) shrinks a
//! sphere at every step; λ|μ does not (the volume test below checks < 0.5 %).
//!
//! Stability (checked when the node runs, [`SmoothParams::check_stable`]): `f` is a
//! downward parabola with `f(0) = f(k_PB) = 1`, so on the stop band `[k_PB, 2]` it falls from
//! 1 to `f(2) = (1 − 2λ)(1 − 2μ)`: the highest frequencies stay bounded if `f(2) ≥ −1`, which
//! holds for `λ ≤ λ_max(k_PB) = (√(k_PB² + 4(2 − k_PB)) − k_PB) / (2(2 − k_PB))` (0.70 at
//! `k_PB` = 0.1, 0.62 at 1). The umbrella operator's eigenvalues lie in `[0, 2]` on any mesh,
//! so the bound holds for every mesh; a triangle mesh's largest stays below 2, so a λ a little
//! beyond may still converge on one mesh, but not one well beyond (λ 0.99 at `k_PB` 0.1 took an
//! MC mesh to an area of 10⁴⁰ in 200 iterations). In the pass band the gain peaks at
//! `G = f(k_PB/2) > 1` (1.00066 for the defaults), so over `N` iterations a shape frequency
//! there grows by up to `Gᴺ`: the params are refused where `Gᴺ > 1.1` (more growth is
//! distortion, not smoothing; at `k_PB = 1` and λ 0.5, `G = 1.125` and the mesh grows without
//! bound). The error names the most iterations allowed and a pass band that allows the ones
//! asked for.
//!
//! Boundaries (edges used by one triangle): `Fixed` keeps their vertices in place; `Smooth`
//! moves each along its boundary curve, using only its two boundary neighbours (as Taubin
//! proposes for curves, and VTK's BoundarySmoothing), so an open surface's rim is faired
//! without being pulled inward across the surface. Vertices on non-manifold edges, and
//! boundary vertices with other than two boundary neighbours, never move. With
//! `preserve_volume` (default), each closed component is then rescaled about its centroid to
//! its former volume (Desbrun et al. 1999): λ|μ's pass band has a gain slightly above 1, which
//! grows objects a few voxels across by up to ≈ 1 %. Normals are
//! recomputed from the smoothed faces (area-weighted); scalars are kept.

use std::sync::Arc;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use voxflow::data::Mesh;
use voxflow::graph::{
    Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamDoc, ParamError, ParamMeta,
    ParamRules, PortSpec, PortType, RunContext, Value,
};

/// What happens to boundary vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Boundary {
    /// Boundary vertices stay where they are.
    #[default]
    Fixed,
    /// Boundary vertices are smoothed along the boundary curve.
    Smooth,
}

/// Params of `surface.smooth` (also the kernel's options).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmoothParams {
    /// λ|μ iterations (each is two Laplacian steps).
    pub iterations: u32,
    /// Pass-band frequency `k_PB` (Laplacian eigenvalue, 0 – 2): lower smooths more.
    pub pass_band: f64,
    /// The shrinking step λ (0 < λ ≤ λ_max(k_PB) ≈ 0.62 – 0.71, see the module docs); μ
    /// follows from `1/λ + 1/μ = k_PB`.
    pub lambda: f64,
    pub boundary: Boundary,
    /// Rescale each closed component about its centroid to the volume it enclosed before
    /// smoothing (Desbrun et al. 1999): removes the slight growth of λ|μ's pass band, which
    /// reaches ≈ 1 % on objects only a few voxels across.
    pub preserve_volume: bool,
}

impl Default for SmoothParams {
    fn default() -> Self {
        SmoothParams {
            iterations: 20,
            pass_band: 0.1,
            lambda: 0.5,
            boundary: Boundary::Fixed,
            preserve_volume: true,
        }
    }
}

/// Largest growth `Gᴺ` of a pass-band frequency over all iterations that the params may ask for.
pub const MAX_PASS_BAND_GROWTH: f64 = 1.1;

/// The frequency response of λ|μ smoothing ([`SmoothParams::stability`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stability {
    /// `f(2) = (1 − 2λ)(1 − 2μ)`, the gain of the highest frequency per iteration (stable if ≥ −1).
    pub stop_band_end: f64,
    /// `G = f(k_PB/2)`, the largest gain per iteration (≥ 1, in the pass band).
    pub pass_band_peak: f64,
    /// `Gᴺ` over the iterations.
    pub growth: f64,
}

impl SmoothParams {
    /// `μ = 1/(k_PB − 1/λ)`.
    pub fn mu(&self) -> f64 {
        1.0 / (self.pass_band - 1.0 / self.lambda)
    }

    /// The response `f(k) = (1 − λk)(1 − μk)` where it matters: see the module docs.
    pub fn stability(&self) -> Stability {
        let (l, m) = (self.lambda, self.mu());
        let f = |k: f64| (1.0 - l * k) * (1.0 - m * k);
        let peak = f(self.pass_band / 2.0);
        Stability {
            stop_band_end: f(2.0),
            pass_band_peak: peak,
            growth: peak.powf(self.iterations as f64),
        }
    }

    /// Refuses params whose filter is unstable (see the module docs): the run fails with what
    /// would work. Checked when the node runs, not when a project loads, so that a saved
    /// project with such params still opens and `--set` or the inspector can mend it.
    pub fn check_stable(&self) -> Result<(), String> {
        let st = self.stability();
        // (A margin of 1e-12: λ_max itself is computed, not exact.)
        if st.stop_band_end < -1.0 - 1e-12 {
            return Err(format!(
                "param `lambda`: {} with pass_band {} gives μ = {:.4} and amplifies the highest \
                 frequencies by {:.3} per iteration (|f(2)| > 1: the mesh would blow up); at this \
                 pass band λ must be at most {:.4}",
                self.lambda,
                self.pass_band,
                self.mu(),
                -st.stop_band_end,
                Self::max_lambda(self.pass_band)
            ));
        }
        if st.growth > MAX_PASS_BAND_GROWTH {
            let most = (MAX_PASS_BAND_GROWTH.ln() / st.pass_band_peak.ln()).floor();
            let iters = if most >= 1.0 {
                format!("use at most {most} iterations")
            } else {
                "even one iteration is too many at this pass band".to_string()
            };
            // The pass-band peak grows with k_PB: bisect for one that allows these iterations.
            let (mut lo, mut hi) = (0.0f64, self.pass_band);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                let q = SmoothParams {
                    pass_band: mid,
                    ..self.clone()
                };
                if q.stability().growth > MAX_PASS_BAND_GROWTH {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            // Four significant digits, rounded down (so that the value named passes).
            let f = 10f64.powf(3.0 - lo.log10().floor());
            let band = (lo * f).floor() / f;
            return Err(format!(
                "param `iterations`: {} iterations with pass_band {} and λ {} grow the pass \
                 band's frequencies by up to {:.3e} (per iteration {:.6}; at most {} allowed): \
                 that distorts the shape instead of smoothing it; {iters}, or a pass_band of at \
                 most {} for {}",
                self.iterations,
                self.pass_band,
                self.lambda,
                st.growth,
                st.pass_band_peak,
                MAX_PASS_BAND_GROWTH,
                band,
                self.iterations
            ));
        }
        Ok(())
    }

    /// The largest λ for which the stop band stays bounded (`f(2) ≥ −1`) at this pass band.
    pub fn max_lambda(pass_band: f64) -> f64 {
        let c = 2.0 - pass_band;
        ((pass_band * pass_band + 4.0 * c).sqrt() - pass_band) / (2.0 * c)
    }
}

impl ParamRules for SmoothParams {
    fn validate(&self) -> Result<(), ParamError> {
        if self.iterations > 10_000 {
            return Err(ParamError::new(
                "iterations",
                format!("must be at most 10000, got {}", self.iterations),
            ));
        }
        if !(self.lambda > 0.0 && self.lambda < 1.0) {
            return Err(ParamError::new(
                "lambda",
                format!("must lie in (0, 1), got {}", self.lambda),
            ));
        }
        // 0 < k_PB ≤ 1 < 1/λ gives μ < −λ < 0 (Taubin's condition) and keeps the filter a
        // low-pass one (the stop band starts at k_PB).
        if !(self.pass_band > 0.0 && self.pass_band <= 1.0) {
            return Err(ParamError::new(
                "pass_band",
                format!("must lie in (0, 1], got {}", self.pass_band),
            ));
        }
        Ok(())
    }
    fn docs() -> Vec<ParamDoc> {
        vec![
            ParamDoc {
                name: "iterations",
                doc: "0 – 10000 λ|μ iterations",
            },
            ParamDoc {
                name: "pass_band",
                doc: "(0, 1], pass-band frequency k_PB (lower smooths more); runs only where λ and the iterations keep the filter stable (pass-band growth ≤ 1.1)",
            },
            ParamDoc {
                name: "lambda",
                doc: "(0, 1), step λ; μ = 1/(k_PB − 1/λ); runs only up to λ_max = 0.70 at k_PB 0.1, 0.62 at 1 (stable filter)",
            },
            ParamDoc {
                name: "boundary",
                doc: "Fixed | Smooth (along the boundary curve)",
            },
            ParamDoc {
                name: "preserve_volume",
                doc: "true | false: rescale closed components to their volume",
            },
        ]
    }
    fn meta() -> Vec<ParamMeta> {
        use voxflow::graph::meta::*;
        vec![
            ParamMeta::new("iterations", "Iterations", integer(0.0, 10_000.0))
                .doc("each is a shrinking λ step and an inflating μ step"),
            ParamMeta::new("pass_band", "Pass band", log_number(1e-3, 1.0, ""))
                .doc("Laplacian frequency below which shape is kept (lower = smoother)"),
            ParamMeta::new("lambda", "λ", number(0.01, 0.69, 0.01, "")).doc("step size; μ follows"),
            ParamMeta::new("boundary", "Boundary", choice(&["Fixed", "Smooth"]))
                .doc("keep boundary vertices, or smooth them along the boundary"),
            ParamMeta::new("preserve_volume", "Keep volume", ParamKind::Bool)
                .doc("rescale each closed component about its centroid to its former volume"),
        ]
    }
}

/// Neighbour lists (CSR) and which vertices move.
struct Neighbours {
    start: Vec<u32>,
    list: Vec<u32>,
    /// Vertices that never move.
    fixed: Vec<bool>,
}

fn neighbours(mesh: &Mesh, boundary: Boundary) -> Neighbours {
    let nv = mesh.positions.len();
    let mut edges: Vec<u64> = Vec::with_capacity(mesh.indices.len());
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a != b {
                edges.push(((a.min(b) as u64) << 32) | a.max(b) as u64);
            }
        }
    }
    edges.sort_unstable();
    // (a, b, uses)
    let mut und: Vec<(u32, u32, u32)> = Vec::new();
    for &e in &edges {
        let (a, b) = ((e >> 32) as u32, e as u32);
        match und.last_mut() {
            Some(last) if last.0 == a && last.1 == b => last.2 += 1,
            _ => und.push((a, b, 1)),
        }
    }
    let mut on_boundary = vec![0u32; nv];
    let mut fixed = vec![false; nv];
    for &(a, b, n) in &und {
        match n {
            1 => {
                on_boundary[a as usize] += 1;
                on_boundary[b as usize] += 1;
            }
            2 => {}
            _ => {
                fixed[a as usize] = true;
                fixed[b as usize] = true;
            }
        }
    }
    for v in 0..nv {
        if on_boundary[v] > 0 && (boundary == Boundary::Fixed || on_boundary[v] != 2) {
            fixed[v] = true;
        }
    }
    if boundary == Boundary::Smooth {
        // A boundary loop of three vertices (a lone open triangle, a triangular hole) has no
        // low frequency along itself: each vertex moves to the midpoint of the other two, and
        // the loop shrinks to its centroid (a lone triangle became a point). Its vertices stay.
        let mut pair = vec![[u32::MAX; 2]; nv];
        for &(a, b, _) in und.iter().filter(|e| e.2 == 1) {
            for (x, y) in [(a, b), (b, a)] {
                let slot = &mut pair[x as usize];
                slot[usize::from(slot[0] != u32::MAX)] = y;
            }
        }
        let is_boundary_edge = |a: u32, b: u32| {
            und.binary_search_by_key(&(a.min(b), a.max(b)), |e| (e.0, e.1))
                .is_ok_and(|i| und[i].2 == 1)
        };
        for v in 0..nv {
            let [a, b] = pair[v];
            if on_boundary[v] == 2 && is_boundary_edge(a, b) {
                fixed[v] = true;
            }
        }
    }
    // A boundary vertex that moves sees only its boundary neighbours.
    let uses = |a: u32, n: u32| on_boundary[a as usize] == 0 || n == 1;
    let mut count = vec![0u32; nv + 1];
    for &(a, b, n) in &und {
        if uses(a, n) {
            count[a as usize + 1] += 1;
        }
        if uses(b, n) {
            count[b as usize + 1] += 1;
        }
    }
    for i in 0..nv {
        count[i + 1] += count[i];
    }
    let mut fill = count.clone();
    let mut list = vec![0u32; count[nv] as usize];
    for &(a, b, n) in &und {
        if uses(a, n) {
            list[fill[a as usize] as usize] = b;
            fill[a as usize] += 1;
        }
        if uses(b, n) {
            list[fill[b as usize] as usize] = a;
            fill[b as usize] += 1;
        }
    }
    Neighbours {
        start: count,
        list,
        fixed,
    }
}

fn step(nb: &Neighbours, src: &[[f64; 3]], dst: &mut [[f64; 3]], f: f64) {
    dst.par_iter_mut().enumerate().for_each(|(v, out)| {
        let p = src[v];
        let s = nb.start[v] as usize..nb.start[v + 1] as usize;
        if nb.fixed[v] || s.is_empty() {
            *out = p;
            return;
        }
        let n = s.len() as f64;
        let mut m = [0f64; 3];
        for &u in &nb.list[s] {
            let q = src[u as usize];
            for a in 0..3 {
                m[a] += q[a];
            }
        }
        *out = [0, 1, 2].map(|a| p[a] + f * (m[a] / n - p[a]));
    });
}

/// Smooths `mesh` (indices must be in range); connectivity is unchanged. Positions are
/// filtered in f64; the result is deterministic for any thread count.
pub fn taubin(mesh: &Mesh, p: &SmoothParams) -> Mesh {
    // (Without a cancel flag there is no early return.)
    taubin_cancellable(mesh, p, &|| false)
        .map(|s| s.mesh)
        .unwrap_or_default()
}

/// A smoothed mesh and what the volume rescaling did to it.
#[derive(Clone, Debug, Default)]
pub struct Smoothed {
    pub mesh: Mesh,
    pub volume_fix: VolumeFix,
}

/// [`taubin`], looking at `cancel` before every iteration: `None` once it says so.
pub fn taubin_cancellable(
    mesh: &Mesh,
    p: &SmoothParams,
    cancel: &(dyn Fn() -> bool + Sync),
) -> Option<Smoothed> {
    let nb = neighbours(mesh, p.boundary);
    let mut a: Vec<[f64; 3]> = mesh.positions.iter().map(|v| v.map(|x| x as f64)).collect();
    let mut b = a.clone();
    let mu = p.mu();
    for _ in 0..p.iterations {
        if cancel() {
            return None;
        }
        step(&nb, &a, &mut b, p.lambda);
        step(&nb, &b, &mut a, mu);
    }
    let volume_fix = if p.preserve_volume {
        rescale_closed_components(mesh, &mut a)
    } else {
        VolumeFix::default()
    };
    let mut out = Mesh {
        positions: a.iter().map(|v| v.map(|x| x as f32)).collect(),
        normals: Vec::new(),
        indices: mesh.indices.clone(),
        scalars: mesh.scalars.clone(),
    };
    out.compute_face_normals();
    Some(Smoothed {
        mesh: out,
        volume_fix,
    })
}

/// How far beyond its input bounding box, on any side and as a fraction of the box's largest
/// extent, a closed component may reach once rescaled to its former volume; a component that
/// would reach farther is restored to its input positions instead.
///
/// Why a bound is needed: the rescaling is uniform, which restores the volume of a shape that
/// λ|μ shrank evenly, not of one it flattened. A component only a voxel or two across has no
/// frequencies in the pass band at all (every nonzero eigenvalue of the umbrella operator on
/// a 6- or 10-vertex mesh is ≥ 1 > k_PB), so λ|μ damps its whole shape, unevenly: a
/// 1 × 1 × 2-voxel speck became a 0.05 × 0.05 × 0.66 needle, which scaled back to its volume
/// was 0.57 × 0.57 × 7.95 (at 144 iterations a 1 × 2 × 1 one reached 10⁶ voxels), and thin
/// flakes of the MNI brain at iso 60 spread to 4 × their length. Why 0.15: smoothing
/// rightly rounds a small cube into a ball, and a ball of a cube's volume is 1.24 × as wide
/// (12 % beyond each face; a 3³-voxel block measured 10 % at 144 iterations), while the
/// stretched specks and flakes reach 19 % – 150 %.
pub const MAX_RESCALED_BOX_GROWTH: f64 = 0.15;

/// Largest scale the volume rescaling applies (a volume 10⁻³ of the input's): a component λ|μ
/// shrank further has collapsed (a lone voxel's octahedron shrinks evenly, to 1/222 of its
/// size in 20 iterations and to its centroid in 100), and scaling it back would only give
/// the input again, with rounding noise blown up.
pub const MAX_RESCALE: f64 = 10.0;

/// What the volume rescaling did ([`rescale_closed_components`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VolumeFix {
    /// Closed components rescaled to their former volume.
    pub rescaled: usize,
    /// Closed components put back at their input positions (not smoothed): λ|μ had collapsed
    /// them (a scale above [`MAX_RESCALE`] or none) or turned them inside out, or flattened
    /// them so that the scale would have stretched them beyond [`MAX_RESCALED_BOX_GROWTH`].
    pub restored: usize,
}

/// Scales every closed component of the smoothed positions `pos` about its vertex centroid
/// so that its enclosed volume equals that of `mesh` (Desbrun, Meyer, Schröder & Barr,
/// "Implicit fairing of irregular meshes", SIGGRAPH 1999, §5.3). Open components and those
/// with non-manifold edges are left as they are (their volume is not defined). A component
/// that no positive scale up to [`MAX_RESCALE`] brings back to its volume, or that the scale
/// would take more than [`MAX_RESCALED_BOX_GROWTH`] beyond its input box, is restored to its
/// input positions instead (see there).
fn rescale_closed_components(mesh: &Mesh, pos: &mut [[f64; 3]]) -> VolumeFix {
    let c = super::connectivity::components(mesh);
    let n = c.count;
    let mut open = vec![false; n];
    let mut edges: Vec<(u64, u32)> = Vec::with_capacity(mesh.indices.len());
    for (t, &l) in mesh.triangles().zip(&c.triangle_label) {
        for k in 0..3 {
            let (x, y) = (t[k], t[(k + 1) % 3]);
            edges.push((((x.min(y) as u64) << 32) | x.max(y) as u64, l));
        }
    }
    edges.sort_unstable();
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 {
            j += 1;
        }
        if j - i != 2 {
            open[edges[i].1 as usize] = true;
        }
        i = j;
    }
    let input = |i: usize| glam::DVec3::from_array(mesh.positions[i].map(|x| x as f64));
    let mut label = vec![u32::MAX; pos.len()];
    for (t, &l) in mesh.triangles().zip(&c.triangle_label) {
        for v in t {
            label[v as usize] = l;
        }
    }
    let labelled = || {
        label
            .iter()
            .enumerate()
            .filter(|(_, &l)| l != u32::MAX)
            .map(|(v, &l)| (v, l as usize))
    };
    // Per component: centroid of the smoothed vertices, input box, smoothed box.
    let empty = (
        glam::DVec3::splat(f64::INFINITY),
        glam::DVec3::splat(-f64::INFINITY),
    );
    let mut centre = vec![(glam::DVec3::ZERO, 0usize); n];
    let mut box0 = vec![empty; n];
    let mut box1 = vec![empty; n];
    for (v, l) in labelled() {
        let (p0, p1) = (input(v), glam::DVec3::from_array(pos[v]));
        centre[l].0 += p1;
        centre[l].1 += 1;
        box0[l] = (box0[l].0.min(p0), box0[l].1.max(p0));
        box1[l] = (box1[l].0.min(p1), box1[l].1.max(p1));
    }
    // Volumes about each component's box centre, not the origin: a component λ|μ shrank to
    // 10⁻¹² of its size a few units from the origin has a volume far below the rounding of
    // the origin-based triple products, which had made it up (a wrong scale, a collapsed
    // component reported as rescaled).
    let vol = |p: &dyn Fn(u32) -> glam::DVec3, boxes: &[(glam::DVec3, glam::DVec3)]| {
        let mut v = vec![0f64; n];
        for (t, &l) in mesh.triangles().zip(&c.triangle_label) {
            let o = 0.5 * (boxes[l as usize].0 + boxes[l as usize].1);
            let (a, b, cc) = (p(t[0]) - o, p(t[1]) - o, p(t[2]) - o);
            v[l as usize] += a.dot(b.cross(cc)) / 6.0;
        }
        v
    };
    let v0 = vol(&|i| input(i as usize), &box0);
    let v1 = vol(&|i| glam::DVec3::from_array(pos[i as usize]), &box1);
    // What each closed component gets: `Some(scale)`, or `None` to be restored.
    let mut fix = VolumeFix::default();
    let action: Vec<Option<Option<f64>>> = (0..n)
        .map(|l| {
            if open[l] || centre[l].1 == 0 {
                return None;
            }
            let s = (v0[l] / v1[l]).cbrt();
            // (`!(s <= MAX)`: NaN too.)
            if !(s > 0.0 && s <= MAX_RESCALE) {
                fix.restored += 1;
                return Some(None);
            }
            let m = centre[l].0 / centre[l].1 as f64;
            let (lo, hi) = box0[l];
            let margin = MAX_RESCALED_BOX_GROWTH * (hi - lo).max_element();
            let (lo1, hi1) = (m + (box1[l].0 - m) * s, m + (box1[l].1 - m) * s);
            let inside = lo1.cmpge(lo - margin).all() && hi1.cmple(hi + margin).all();
            if inside {
                fix.rescaled += 1;
                Some(Some(s))
            } else {
                fix.restored += 1;
                Some(None)
            }
        })
        .collect();
    for (v, l) in labelled() {
        match action[l] {
            None => {}
            Some(None) => pos[v] = input(v).to_array(),
            Some(Some(s)) => {
                let m = centre[l].0 / centre[l].1 as f64;
                pos[v] = (m + (glam::DVec3::from_array(pos[v]) - m) * s).to_array();
            }
        }
    }
    fix
}

/// Triangles of `out` (same indices as `input`) with zero area (f64 cross product of the f32
/// positions) that had a nonzero one in `input`: what smoothing collapsed. λ|μ takes a shape
/// with no pass-band frequency to a point or a line (a component a voxel across without
/// `preserve_volume`, a short boundary loop), and such triangles break what comes after
/// (normals, `surface.simplify`'s checks), so they are counted, not passed on silently.
pub fn new_zero_area_triangles(input: &Mesh, out: &Mesh) -> usize {
    let zero = |m: &Mesh, t: [u32; 3]| {
        let p = |i: u32| glam::DVec3::from_array(m.positions[i as usize].map(|x| x as f64));
        (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])) == glam::DVec3::ZERO
    };
    input
        .triangles()
        .filter(|&t| zero(out, t) && !zero(input, t))
        .count()
}

/// The `surface.smooth` module.
pub struct Smooth;

impl NodeModule for Smooth {
    type Params = SmoothParams;
    fn info() -> ModuleInfo {
        ModuleInfo {
            type_id: "surface.smooth",
            name: "Smooth surface",
            type_version: 1,
            doc: "Taubin λ|μ smoothing: removes extraction noise without shrinking (volume kept); normals recomputed.",
            inputs: vec![PortSpec::input("mesh", PortType::Mesh, "the mesh")],
            outputs: vec![PortSpec::output(
                "mesh",
                PortType::Mesh,
                "the smoothed mesh (same triangles)",
            )],
            sink: false,
        }
    }
    fn run(p: &SmoothParams, inputs: &Inputs, ctx: &RunContext) -> Result<Outputs, NodeError> {
        p.validate().map_err(|e| e.to_string())?;
        p.check_stable()?;
        let mesh = inputs.mesh("mesh")?;
        mesh.validate()
            .and_then(|()| mesh.check_finite())
            .map_err(|e| format!("input mesh: {e}"))?;
        let Some(Smoothed {
            mesh: out,
            volume_fix,
        }) = taubin_cancellable(mesh, p, &|| ctx.cancelled())
        else {
            return Err(NodeError::Cancelled);
        };
        // The params keep the filter stable; an input with coordinates near f32's range can
        // still leave it once rounded back to f32.
        if let Some(i) = out.first_non_finite() {
            return Err(NodeError::Failed(format!(
                "smoothing left vertex {i} at a non-finite position (input coordinates too large for f32?)"
            )));
        }
        let mut o = Outputs::new()
            .with_info("mu", p.mu())
            .with_info("triangles", out.triangle_count());
        // Only a closed mesh encloses a volume: an open one's signed sum depends on the origin
        // (it had reported changes of 10¹² on an open crop).
        if super::topology::check(mesh).is_closed_manifold() {
            let v0 = super::topology::signed_volume(mesh);
            let v1 = super::topology::signed_volume(&out);
            if v0 != 0.0 {
                o = o.with_info("volume_change", (v1 - v0) / v0);
            }
        }
        let collapsed = new_zero_area_triangles(mesh, &out);
        o = o.with_info("zero_area_triangles", collapsed);
        if collapsed > 0 {
            // The advice that applies to this run (review36: Fixed was advised to a run that
            // already had it).
            let open = match p.boundary {
                Boundary::Smooth => "fewer iterations or boundary: Fixed keep open ones",
                Boundary::Fixed => {
                    "fewer iterations keep open ones (the boundary is fixed already)"
                }
            };
            o = o.with_note(format!(
                "{collapsed} triangle(s) have zero area after smoothing (they had area before): \
                 λ|μ shrinks a part with no pass-band frequency (a component a voxel or two \
                 across, a short boundary loop) to a point or a line; `preserve_volume` keeps \
                 such closed components as they came, {open}"
            ));
        }
        if p.preserve_volume {
            o = o
                .with_info("rescaled_components", volume_fix.rescaled)
                .with_info("restored_components", volume_fix.restored);
            if volume_fix.restored > 0 {
                o = o.with_note(format!(
                    "{} of {} closed component(s) left unsmoothed (as they came in): too small \
                     for the pass band, λ|μ collapsed or flattened them, and no scale about \
                     their centroid gives their volume back without stretching them beyond their \
                     own bounding box",
                    volume_fix.restored,
                    volume_fix.restored + volume_fix.rescaled
                ));
            }
        }
        Ok(o.with("mesh", Value::Mesh(Arc::new(out))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modules::surface::accuracy::{self, Surface};
    use crate::modules::surface::mc::{extract, IsoOptions, Method, Normals};
    use crate::modules::surface::topology;
    use voxflow::data::ScalarField;

    const C: [f64; 3] = [0.0123, -0.0311, 0.0217];

    /// Marching cubes of a *binary* ball (u8 0 / 255, iso 127.5) on n³ over [−1, 1]³: the
    /// staircase of a segmentation mask, where vertices sit at edge midpoints and err from
    /// the true sphere by up to ≈ half a voxel.
    fn binary_ball(n: usize, r: f64) -> (Mesh, f64) {
        let h = 2.0 / (n - 1) as f64;
        let inside = |p: [f64; 3]| accuracy::sphere_sdf(p, C, r) < 0.0;
        (mask_mesh_at([n; 3], h, -1.0, inside), h)
    }

    #[test]
    fn taubin_keeps_volume_and_removes_staircase_noise() {
        let r = 0.7;
        let (m, h) = binary_ball(64, r);
        let s = Surface::Sphere {
            center: C,
            radius: r,
        };
        let before = accuracy::measure(&m, &s, h, 1);
        // λ|μ alone (no volume rescaling): its own volume change is what is tested.
        let p = SmoothParams {
            preserve_volume: false,
            ..Default::default()
        };
        let out = taubin(&m, &p);
        let after = accuracy::measure(&out, &s, h, 1);
        let (v0, v1) = (topology::signed_volume(&m), topology::signed_volume(&out));
        let dv = (v1 - v0) / v0;
        eprintln!("binary ball 64³: before {before:?}\n after {after:?}\n volume change {dv:e}");
        assert!(dv.abs() < 0.005, "volume changed by {dv}");
        // The staircase is smoothed: the mean distance to the true sphere drops by more than
        // half (measured 0.165 → 0.070 voxel) and the excess area of the steps (8 %) goes
        // (measured 0.5 %). The max does not drop: it sits on the flat facets around the six
        // axis poles of the mask, a low-frequency part of its shape that a low-pass filter
        // keeps by design.
        assert!(
            after.mean_dist < 0.5 * before.mean_dist,
            "{before:?} → {after:?}"
        );
        assert!(after.mean_centroid_dist < 0.7 * before.mean_centroid_dist);
        let (e0, e1) = (
            before.area_rel_error.unwrap(),
            after.area_rel_error.unwrap(),
        );
        assert!(e0 > 0.05 && e1.abs() < 0.02, "area error {e0} → {e1}");
        // Same triangles; normals recomputed, on the side the winding says. Marching cubes
        // orients toward higher values: for a mask (255 inside) that is inward, and the
        // signed volume is negative.
        assert_eq!(out.indices, m.indices);
        assert!(v0 < 0.0);
        let inward = out
            .positions
            .iter()
            .zip(&out.normals)
            .filter(|(p, n)| {
                let d = [0, 1, 2].map(|a| p[a] as f64 - C[a]);
                d[0] * n[0] as f64 + d[1] * n[1] as f64 + d[2] * (n[2] as f64) < 0.0
            })
            .count();
        assert_eq!(inward, out.positions.len());
        // Plain Laplacian smoothing (μ = 0) with as many shrinking steps loses far more.
        let mut lap = m.clone();
        let nb = neighbours(&m, Boundary::Fixed);
        let mut a: Vec<[f64; 3]> = m.positions.iter().map(|v| v.map(|x| x as f64)).collect();
        let mut b = a.clone();
        for _ in 0..p.iterations {
            step(&nb, &a, &mut b, p.lambda);
            std::mem::swap(&mut a, &mut b);
        }
        lap.positions = a.iter().map(|v| v.map(|x| x as f32)).collect();
        let dl = (topology::signed_volume(&lap) - v0) / v0;
        assert!(dl < -3.0 * dv.abs(), "Laplacian {dl} vs Taubin {dv}");
    }

    #[test]
    fn smooth_sdf_sphere_stays_within_its_accuracy() {
        // On an already accurate mesh smoothing keeps volume within 0.5 % and the surface
        // within a tenth of a voxel.
        let n = 48;
        let h = 2.0 / (n - 1) as f64;
        let f = ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
            accuracy::sphere_sdf(p, C, 0.7)
        })
        .unwrap();
        let o = IsoOptions {
            method: Method::MarchingCubes,
            normals: Normals::Gradient,
            threads: Some(1),
        };
        let m = extract(&f, 0.0, &o, None, &|| false).unwrap().mesh;
        let out = taubin(&m, &SmoothParams::default());
        let dv = topology::signed_volume(&out) / topology::signed_volume(&m) - 1.0;
        let a = accuracy::measure(
            &out,
            &Surface::Sphere {
                center: C,
                radius: 0.7,
            },
            h,
            1,
        );
        eprintln!("sdf sphere 48³: dv {dv:e} {a:?}");
        assert!(dv.abs() < 0.005 && a.max_dist < 0.1, "{dv} {a:?}");
    }

    #[test]
    fn boundary_fixed_or_smoothed() {
        // An open hemisphere-like cap: the lower half of the binary ball cut away.
        let (m, _) = binary_ball(40, 0.7);
        let keep: Vec<bool> = m
            .triangles()
            .map(|t| t.iter().all(|&i| m.positions[i as usize][2] as f64 > C[2]))
            .collect();
        let cap = crate::modules::surface::connectivity::compact(&m, |i| keep[i]);
        let topo = topology::check(&cap);
        assert!(topo.boundary_edges > 0);
        let nb = neighbours(&cap, Boundary::Fixed);
        let rim: Vec<usize> = (0..cap.positions.len()).filter(|&v| nb.fixed[v]).collect();
        assert!(!rim.is_empty());
        let fixed = taubin(&cap, &SmoothParams::default());
        for &v in &rim {
            assert_eq!(fixed.positions[v], cap.positions[v]);
        }
        let free = taubin(
            &cap,
            &SmoothParams {
                boundary: Boundary::Smooth,
                ..Default::default()
            },
        );
        let moved = rim
            .iter()
            .filter(|&&v| free.positions[v] != cap.positions[v])
            .count();
        assert!(
            moved > rim.len() / 2,
            "{moved} of {} rim vertices moved",
            rim.len()
        );
        // Smoothed along the rim, the rim stays (nearly) in its plane-ish band: it does not
        // collapse toward the cap's centre.
        let radius =
            |p: [f32; 3]| ((p[0] as f64 - C[0]).powi(2) + (p[1] as f64 - C[1]).powi(2)).sqrt();
        let mean =
            |m: &Mesh| rim.iter().map(|&v| radius(m.positions[v])).sum::<f64>() / rim.len() as f64;
        assert!((mean(&free) - mean(&cap)).abs() < 0.02 * mean(&cap));
    }

    #[test]
    fn small_closed_objects_keep_their_volume_with_rescaling() {
        // A ball of radius ≈ 7 voxels: λ|μ alone grows it by ≈ 1 % (its pass band lets the
        // sphere's low frequency through with a gain slightly above 1); the rescaling keeps
        // the volume to rounding. An open cap is not rescaled.
        let (m, _) = binary_ball(24, 0.7);
        let v0 = topology::signed_volume(&m);
        let alone = taubin(
            &m,
            &SmoothParams {
                preserve_volume: false,
                ..Default::default()
            },
        );
        let kept = taubin(&m, &SmoothParams::default());
        let da = topology::signed_volume(&alone) / v0 - 1.0;
        let dk = topology::signed_volume(&kept) / v0 - 1.0;
        eprintln!("R ≈ 8 voxels: Taubin alone {da:e}, with rescaling {dk:e}");
        assert!(dk.abs() < 1e-5, "{dk}");
        assert!(da.abs() > 10.0 * dk.abs());
        let keep: Vec<bool> = m
            .triangles()
            .map(|t| t.iter().all(|&i| m.positions[i as usize][2] as f64 > C[2]))
            .collect();
        let cap = crate::modules::surface::connectivity::compact(&m, |i| keep[i]);
        let a = taubin(
            &cap,
            &SmoothParams {
                preserve_volume: false,
                ..Default::default()
            },
        );
        let b = taubin(&cap, &SmoothParams::default());
        assert_eq!(a.positions, b.positions);
    }

    /// Marching cubes of a mask (255 inside, iso 127.5) of the voxels `inside` on a `dims` grid
    /// of unit spacing at the origin.
    fn mask_mesh(dims: [usize; 3], inside: impl Fn([usize; 3]) -> bool + Sync) -> Mesh {
        mask_mesh_at(dims, 1.0, 0.0, |p| inside(p.map(|x| x.round() as usize)))
    }

    /// Marching cubes of a mask (255 inside, iso 127.5) of the world points `inside` on a
    /// `dims` grid of spacing `h` from the origin `(o, o, o)`.
    fn mask_mesh_at(
        dims: [usize; 3],
        h: f64,
        o: f64,
        inside: impl Fn([f64; 3]) -> bool + Sync,
    ) -> Mesh {
        let f =
            ScalarField::from_fn::<u8>(
                dims,
                [h; 3],
                [o; 3],
                |p| {
                    if inside(p) {
                        255.0
                    } else {
                        0.0
                    }
                },
            )
            .unwrap();
        let o = IsoOptions {
            method: Method::MarchingCubes,
            normals: Normals::Gradient,
            threads: Some(1),
        };
        extract(&f, 127.5, &o, None, &|| false).unwrap().mesh
    }

    /// Bounding box of a mesh's positions.
    fn bbox(m: &Mesh) -> ([f64; 3], [f64; 3]) {
        m.positions.iter().fold(
            ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(lo, hi), p| {
                (
                    [0, 1, 2].map(|a| lo[a].min(p[a] as f64)),
                    [0, 1, 2].map(|a| hi[a].max(p[a] as f64)),
                )
            },
        )
    }

    /// The output's box lies within the input's grown by [`MAX_RESCALED_BOX_GROWTH`] of its
    /// largest extent on every side (to f32 rounding).
    fn within_box(input: &Mesh, out: &Mesh) -> bool {
        let ((lo0, hi0), (lo1, hi1)) = (bbox(input), bbox(out));
        let ext = (0..3).map(|a| hi0[a] - lo0[a]).fold(0f64, f64::max);
        let m = MAX_RESCALED_BOX_GROWTH * ext + 1e-5;
        (0..3).all(|a| lo1[a] >= lo0[a] - m && hi1[a] <= hi0[a] + m)
    }

    fn zero_area(m: &Mesh) -> usize {
        m.triangles()
            .filter(|&t| crate::modules::surface::connectivity::triangle_area(m, t) == 0.0)
            .count()
    }

    #[test]
    fn a_two_voxel_speck_is_not_stretched_into_a_needle() {
        // Two voxels in a 9³ volume: a closed 16-triangle mesh 1 × 1 × 2 voxels. λ|μ flattens
        // it to a 0.05 × 0.05 × 0.66 needle (it has no pass-band frequencies); the rescaling
        // had then scaled the needle back to its volume: 0.57 × 0.57 × 7.95, far outside the
        // speck. Now it is restored, and said so.
        let m = mask_mesh([9; 3], |i| {
            i[0] == 4 && i[1] == 4 && (i[2] == 4 || i[2] == 5)
        });
        assert_eq!(m.triangle_count(), 16);
        for iterations in [20, 144] {
            let p = SmoothParams {
                iterations,
                ..Default::default()
            };
            let s = taubin_cancellable(&m, &p, &|| false).unwrap();
            let out = &s.mesh;
            assert!(
                within_box(&m, out),
                "{iterations}: {:?} → {:?}",
                bbox(&m),
                bbox(out)
            );
            let dv = topology::signed_volume(out) / topology::signed_volume(&m) - 1.0;
            assert!(dv.abs() < 0.005, "{iterations}: volume change {dv}");
            assert_eq!(zero_area(out), 0);
            assert_eq!(
                s.volume_fix,
                VolumeFix {
                    rescaled: 0,
                    restored: 1
                }
            );
        }
    }

    #[test]
    fn a_component_near_collapse_is_restored_and_a_rounded_one_rescaled() {
        // One voxel (8 triangles, an octahedron): at 100 and 144 iterations λ|μ takes it to its
        // centroid (volume 0, every triangle of zero area: the rescaling had found no finite
        // scale and left it so, reported ok). Beside it in the same mesh a 3³-voxel block,
        // which smoothing rounds into a ball: rescaled to its volume within its box's bound
        // (it reaches ≈ 10 % beyond its faces, as a ball of a cube's volume must).
        let m = mask_mesh([12; 3], |i| {
            i == [2, 2, 2]
                || (6..9).contains(&i[0]) && (6..9).contains(&i[1]) && (6..9).contains(&i[2])
        });
        let comps = crate::modules::surface::connectivity::components(&m);
        assert_eq!(comps.count, 2);
        let part = |mesh: &Mesh, l: u32| {
            crate::modules::surface::connectivity::compact(mesh, |t| comps.triangle_label[t] == l)
        };
        for iterations in [20, 100, 144] {
            let p = SmoothParams {
                iterations,
                ..Default::default()
            };
            let s = taubin_cancellable(&m, &p, &|| false).unwrap();
            assert_eq!(zero_area(&s.mesh), 0, "{iterations}");
            for l in 0..2 {
                let (a, b) = (part(&m, l), part(&s.mesh, l));
                let dv = topology::signed_volume(&b) / topology::signed_volume(&a) - 1.0;
                assert!(
                    dv.abs() < 0.005,
                    "{iterations}, part {l}: volume change {dv}"
                );
                assert!(within_box(&a, &b), "{iterations}, part {l}");
            }
            // The block is smoothed (and rescaled), the voxel kept as it came.
            assert_eq!(
                s.volume_fix,
                VolumeFix {
                    rescaled: 1,
                    restored: 1
                },
                "{iterations}"
            );
        }
    }

    #[test]
    fn a_lone_boundary_triangle_is_not_shrunk_to_a_point() {
        // An open triangle beside a closed voxel: with `boundary: Smooth` each of its corners
        // had moved to the midpoint of the other two, 20 iterations taking it to its centroid
        // (zero area, which then stopped `surface.simplify`). A three-vertex boundary loop now
        // stays; a longer one still moves.
        let tri = Mesh {
            positions: vec![[10.0, 0.0, 0.0], [11.0, 0.0, 0.0], [10.0, 1.0, 0.0]],
            normals: Vec::new(),
            indices: vec![0, 1, 2],
            scalars: None,
        };
        let quad = Mesh {
            positions: vec![
                [20.0, 0.0, 0.0],
                [21.0, 0.0, 0.0],
                [21.0, 1.0, 0.0],
                [20.0, 1.0, 0.2],
            ],
            normals: Vec::new(),
            indices: vec![0, 1, 2, 0, 2, 3],
            scalars: None,
        };
        let voxel = mask_mesh([5; 3], |i| i == [2, 2, 2]);
        let m = crate::modules::surface::connectivity::tests::concat(&[voxel, tri, quad]);
        let p = SmoothParams {
            boundary: Boundary::Smooth,
            ..Default::default()
        };
        let out = taubin(&m, &p);
        let n = m.positions.len();
        assert_eq!(out.positions[n - 7..n - 4], m.positions[n - 7..n - 4]);
        assert_ne!(out.positions[n - 4..], m.positions[n - 4..]);
        assert_eq!(new_zero_area_triangles(&m, &out), 0);
    }

    #[test]
    fn collapsed_triangles_are_counted() {
        // Without `preserve_volume` a lone voxel's octahedron goes to a point (144 iterations):
        // all 8 triangles counted; with it, it is kept and none is.
        let m = mask_mesh([5; 3], |i| i == [2, 2, 2]);
        let p = |preserve_volume| SmoothParams {
            iterations: 144,
            preserve_volume,
            ..Default::default()
        };
        assert_eq!(new_zero_area_triangles(&m, &taubin(&m, &p(false))), 8);
        assert_eq!(new_zero_area_triangles(&m, &taubin(&m, &p(true))), 0);
        assert_eq!(new_zero_area_triangles(&m, &m), 0);
    }

    #[test]
    fn bad_params_are_rejected_clearly() {
        let bad = |p: SmoothParams| p.validate().unwrap_err().to_string();
        assert!(bad(SmoothParams {
            lambda: 1.5,
            ..Default::default()
        })
        .contains("lambda"));
        assert!(bad(SmoothParams {
            pass_band: 0.0,
            ..Default::default()
        })
        .contains("pass_band"));
        assert!(bad(SmoothParams {
            iterations: 20_000,
            ..Default::default()
        })
        .contains("iterations"));
        let p = SmoothParams::default();
        assert!(p.validate().is_ok() && p.mu() < -p.lambda);
    }

    #[test]
    fn unstable_params_are_refused_with_what_would_work() {
        let p = |iterations: u32, pass_band: f64, lambda: f64| SmoothParams {
            iterations,
            pass_band,
            lambda,
            ..Default::default()
        };
        // λ_max is where the stop band's end reaches −1.
        for kpb in [0.001, 0.1, 0.5, 1.0] {
            let l = SmoothParams::max_lambda(kpb);
            let f2 = |l: f64| p(1, kpb, l).stability().stop_band_end;
            assert!(
                (f2(l) + 1.0).abs() < 1e-12,
                "k_PB {kpb}: f(2) = {} at λ_max {l}",
                f2(l)
            );
            assert!(f2(l * 0.999) > -1.0 && f2(l * 1.001) < -1.0);
        }
        // The pass band's peak alone refuses k_PB near 1 (G = 1.125 at λ 0.5): one iteration
        // there already grows a frequency by 12 %.
        assert!(p(1, 1.0, 0.5).check_stable().is_err());
        assert!((SmoothParams::max_lambda(0.1) - 0.6996).abs() < 1e-4);
        // What an outside check found diverging (all inside the old documented ranges).
        for (it, kpb, l, field, hint) in [
            (
                200,
                1.0,
                0.5,
                "iterations",
                "even one iteration is too many",
            ),
            (500, 0.5, 0.5, "iterations", "at most 0."),
            (200, 0.1, 0.99, "lambda", "at most 0.6996"),
            (500, 1.0, 0.3, "iterations", "at most 0."),
            (20, 1.0, 0.99, "lambda", "at most 0.618"),
        ] {
            let q = p(it, kpb, l);
            // The ranges alone allow them (a saved project with them still loads).
            assert!(q.validate().is_ok());
            let e = q.check_stable().unwrap_err();
            assert!(e.contains(field) && e.contains(hint), "{it} {kpb} {l}: {e}");
        }
        // The suggestion itself passes: the pass band named for 200 iterations, and the
        // iterations named for the pass band asked for.
        let e = p(500, 0.5, 0.5).check_stable().unwrap_err();
        // The word after `prefix` in the message, as a number.
        fn after<T: std::str::FromStr>(e: &str, prefix: &str) -> T {
            e.split(prefix)
                .nth(1)
                .and_then(|r| r.split(' ').next())
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("no number after {prefix:?} in {e}"))
        }
        let most: u32 = after(&e, "use at most ");
        assert!(p(most, 0.5, 0.5).check_stable().is_ok());
        assert!(p(most + 1, 0.5, 0.5).check_stable().is_err());
        let band: f64 = after(&e, "pass_band of at most ");
        assert!(p(500, band, 0.5).check_stable().is_ok(), "{band}");
        assert!(p(500, band * 1.01, 0.5).check_stable().is_err(), "{band}");
        // The defaults allow well over a hundred iterations.
        assert!(p(140, 0.1, 0.5).check_stable().is_ok());
        assert!(SmoothParams::default().check_stable().is_ok());
    }

    #[test]
    fn the_refused_params_do_blow_up_and_the_allowed_ones_do_not() {
        // The criterion is the real one: run the kernel (which does not validate) on both
        // sides of each bound.
        let (m, _) = binary_ball(20, 0.7);
        let extent = |m: &Mesh| {
            m.positions
                .iter()
                .flat_map(|v| v.iter())
                .fold(0f64, |a, &x| {
                    if x.is_finite() {
                        a.max(x.abs() as f64)
                    } else {
                        f64::INFINITY
                    }
                })
        };
        let run = |iterations, pass_band, lambda| {
            let p = SmoothParams {
                iterations,
                pass_band,
                lambda,
                preserve_volume: false,
                ..Default::default()
            };
            (p.check_stable().is_ok(), extent(&taubin(&m, &p)))
        };
        let e0 = extent(&m);
        // Stop band: just below λ_max at k_PB 0.1, and well beyond (see the module docs).
        let lmax = SmoothParams::max_lambda(0.1);
        let (ok, e) = run(60, 0.1, lmax - 0.01);
        assert!(ok && e < 1.5 * e0, "{e} vs {e0}");
        let (ok, e) = run(200, 0.1, 0.99);
        assert!(!ok && e > 100.0 * e0, "{e} vs {e0}");
        // Pass band: k_PB 1, λ 0.5 (G = 1.125) over 200 iterations.
        let (ok, e) = run(200, 1.0, 0.5);
        assert!(!ok && e > 100.0 * e0, "{e} vs {e0}");
    }
}
