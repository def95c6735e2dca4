//! Isosurface extraction: topologically consistent marching cubes and marching tetrahedra,
//! one sweep over the volume in z-slabs, parallel and deterministic.
//!
//! References: Lorensen & Cline, "Marching cubes: a high resolution 3D surface construction
//! algorithm", SIGGRAPH 1987; Nielson & Hamann, "The asymptotic decider", IEEE Vis 1991;
//! Chernyaev, "Marching cubes 33", 1995 / Lewiner et al., JGT 2003 (interior cases, see
//! [`super::mc_table`] for what is and is not resolved); Schroeder, Maynard & Geveci, "Flying
//! edges: a high-performance scalable isocontouring algorithm", IEEE LDAV 2015 (the
//! edge-based, cache-friendly organisation and the deterministic parallel output).
//!
//! ## Conventions
//! - A voxel is *above* when `v ≥ iso` (iso rounded to f32, the precision of the comparison).
//!   An edge is crossed when exactly one end is above; its vertex sits at
//!   `t = (iso − fa)/(fb − fa)` and is shared by every cell using that edge (welded).
//! - Normals point along `+∇f` (toward larger values), triangles are counter-clockwise seen
//!   from that side. For a signed distance field (negative inside) they point outward.
//! - Positions and normals are in world coordinates (origin + index·spacing, anisotropic
//!   spacing honoured; the gradient is taken per world unit).
//! - Voxels equal to the isovalue: the vertex lands exactly on the voxel; all such vertices of
//!   one voxel are welded into one, triangles that become degenerate are dropped and pairs of
//!   coincident opposite triangles (a zero-thickness sheet) cancel. No NaN, no zero-area and
//!   no duplicate triangles come out, but the mesh can be non-manifold at such voxels.
//!   `f → −f` is exact for fields with no voxel equal to the isovalue (same vertices, reversed
//!   winding); with such voxels "above" becomes "below" there and the result may differ.
//! - Non-finite voxels (f32 NaN/±Inf): cells touching them are skipped (no triangles) and
//!   counted in [`IsoStats::cells_nonfinite`]; edges with a non-finite end carry no vertex.
//!
//! ## Organisation (for speed)
//! The z range is split into slabs (one per thread chunk). A slab sweeps its cell layers:
//! each voxel plane is classified once into bit rows (64 voxels per word); edge crossings and
//! active cells are found with word operations (xor/and of bit rows) so empty space costs a
//! few instructions per 64 voxels; vertices are created once per crossed edge, in scanline
//! order, into dense per-plane id maps; cells emit triangles through the case table. Slabs
//! work into their own buffers and are concatenated in slab order, the duplicated vertices of
//! their shared planes removed: the result is the same mesh for any thread or slab count.

use std::sync::atomic::{AtomicBool, Ordering};

use voxflow::data::{Mesh, ScalarField, Voxel, VoxelType};
use voxflow::with_voxels;

use super::mc_table::{face_corners, mc_edges, mc_tables, mt_edges, mt_table, LocalEdge};
use super::span::SpanIndex;

/// Which extraction algorithm to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
pub enum Method {
    /// Marching cubes with asymptotic-decider face consistency.
    #[default]
    MarchingCubes,
    /// Marching tetrahedra, 6 Kuhn tetrahedra per cube (no ambiguity, ~2–3× more triangles).
    MarchingTetrahedra,
}

/// How vertex normals are made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
pub enum Normals {
    /// Central-difference gradient at both edge ends, interpolated along the edge.
    #[default]
    Gradient,
    /// Area-weighted average of the face normals.
    Faces,
    /// No normals (`Mesh::normals` left empty).
    None,
}

/// Options of [`extract`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct IsoOptions {
    pub method: Method,
    pub normals: Normals,
    /// Worker threads; `None` uses the current rayon pool. The output does not depend on it.
    pub threads: Option<usize>,
}

/// Counters of one extraction (tests assert on them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IsoStats {
    /// Cells of the grid.
    pub cells_total: u64,
    /// Cells with a non-trivial configuration.
    pub cells_active: u64,
    /// Cells skipped because a corner is NaN or ±Inf.
    pub cells_nonfinite: u64,
    /// Ambiguous faces evaluated with the asymptotic decider (counted per cell).
    pub ambiguous_faces: u64,
    /// Vertices that landed exactly on a voxel (value equal to the isovalue).
    pub tie_vertices: u64,
    /// Triangles dropped by the tie clean-up (degenerate or cancelling pairs).
    pub dropped_triangles: u64,
    /// Voxels classified (read) — word granularity, slab-boundary planes counted twice.
    pub voxels_read: u64,
    /// Span-index blocks, total and visited (both 0 without an index).
    pub blocks_total: u64,
    pub blocks_visited: u64,
    /// Slabs and threads used.
    pub slabs: usize,
    pub threads: usize,
}

/// Result of [`extract`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IsoOutput {
    pub mesh: Mesh,
    pub stats: IsoStats,
}

/// Why an extraction did not produce a mesh.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum IsoError {
    #[error("isosurface extraction cancelled")]
    Cancelled,
    #[error("isovalue must be finite, got {0}")]
    NonFiniteIso(f64),
    #[error("span index was built for dims {index:?} but the field has dims {field:?}")]
    IndexMismatch { index: [usize; 3], field: [usize; 3] },
    #[error("mesh too large: {0} vertices do not fit 32-bit indices")]
    TooLarge(u64),
    #[error("could not start a thread pool: {0}")]
    ThreadPool(String),
    #[error("internal error: {0}")]
    Internal(String),
}

/// Extracts the isosurface `f = iso` of `field`.
///
/// `index`, when given, must have been built from this field ([`SpanIndex::build`]); only its
/// blocks straddling `iso` are read, with the same result as the full scan. `cancel` is polled
/// between cell layers; when it returns `true` the call returns [`IsoError::Cancelled`].
pub fn extract(
    field: &ScalarField,
    iso: f64,
    opts: &IsoOptions,
    index: Option<&SpanIndex>,
    cancel: &(dyn Fn() -> bool + Sync),
) -> Result<IsoOutput, IsoError> {
    if !iso.is_finite() {
        return Err(IsoError::NonFiniteIso(iso));
    }
    if let Some(ix) = index {
        if ix.dims() != field.dims() {
            return Err(IsoError::IndexMismatch { index: ix.dims(), field: field.dims() });
        }
    }
    match opts.threads {
        Some(n) if n != rayon::current_num_threads() => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| IsoError::ThreadPool(e.to_string()))?;
            pool.install(|| extract_in_pool(field, iso, opts, index, cancel))
        }
        _ => extract_in_pool(field, iso, opts, index, cancel),
    }
}

fn extract_in_pool(
    field: &ScalarField,
    iso: f64,
    opts: &IsoOptions,
    index: Option<&SpanIndex>,
    cancel: &(dyn Fn() -> bool + Sync),
) -> Result<IsoOutput, IsoError> {
    let d = field.dims();
    let threads = rayon::current_num_threads();
    let mut stats = IsoStats { threads, ..Default::default() };
    if d.iter().any(|&n| n < 2) {
        return Ok(IsoOutput { mesh: Mesh::default(), stats });
    }
    stats.cells_total = ((d[0] - 1) * (d[1] - 1) * (d[2] - 1)) as u64;
    let iso32 = iso as f32;
    let geo = Geo::new(field);
    let scheme = Scheme::new(opts.method);
    let gradient = opts.normals == Normals::Gradient;
    let ncz = d[2] - 1;
    // Slabs: one per thread when single-threaded (no merge copy), else a few per thread for
    // load balance. The output does not depend on this choice.
    let nslabs = if threads <= 1 { 1 } else { (threads * 4).min(ncz) };
    let ranges: Vec<(usize, usize)> =
        (0..nslabs).map(|s| (s * ncz / nslabs, (s + 1) * ncz / nslabs)).collect();
    stats.slabs = nslabs;
    if let Some(ix) = index {
        stats.blocks_total = ix.block_count() as u64;
        stats.blocks_visited = ix.active_count(iso) as u64;
    }
    let stop = AtomicBool::new(false);
    let slabs: Vec<Result<SlabOut, IsoError>> = with_voxels!(field.voxels(), v => {
        let ctx = Ctx {
            vox: v.as_slice(),
            geo: &geo,
            iso32,
            iso64: iso32 as f64,
            scheme: &scheme,
            gradient,
            index,
            cancel,
            stop: &stop,
        };
        run_slabs(&ctx, &ranges)
    });
    let mut outs = Vec::with_capacity(slabs.len());
    for s in slabs {
        outs.push(s?);
    }
    // PASS 4: concatenate slabs (prefix sums of their counts, parallel copy).
    let (mut mesh, ties) = merge(outs, &mut stats, gradient)?;
    // PASS 5 (rare): welding at voxels equal to the isovalue, removing unused vertices.
    if !ties.is_empty() || stats.cells_nonfinite > 0 {
        stats.dropped_triangles = weld_ties(&mut mesh, ties);
        compact(&mut mesh);
    }
    if opts.normals == Normals::Faces {
        mesh.compute_face_normals();
    }
    Ok(IsoOutput { mesh, stats })
}

fn run_slabs<T: Voxel>(ctx: &Ctx<'_, T>, ranges: &[(usize, usize)]) -> Vec<Result<SlabOut, IsoError>> {
    use rayon::prelude::*;
    if ranges.len() == 1 {
        return vec![run_slab(ctx, ranges[0].0, ranges[0].1)];
    }
    ranges.par_iter().map(|&(k0, k1)| run_slab(ctx, k0, k1)).collect()
}

/// Grid geometry.
struct Geo {
    nx: usize,
    ny: usize,
    nz: usize,
    /// u64 words per bit row, including one zero padding word.
    nw: usize,
    plane: usize,
    origin: [f64; 3],
    spacing: [f64; 3],
}

impl Geo {
    fn new(f: &ScalarField) -> Geo {
        let d = f.dims();
        Geo {
            nx: d[0],
            ny: d[1],
            nz: d[2],
            nw: d[0].div_ceil(64) + 1,
            plane: d[0] * d[1],
            origin: f.origin(),
            spacing: f.spacing(),
        }
    }
}

/// What distinguishes MC from MT: the edge directions in use and the case table.
struct Scheme {
    mt: bool,
    /// Local edges of a cell.
    edges: Vec<LocalEdge>,
    /// In-plane edge directions (vertex id maps per plane) and inter-plane ones (per layer).
    plane_dirs: Vec<u8>,
    layer_dirs: Vec<u8>,
}

impl Scheme {
    fn new(m: Method) -> Scheme {
        match m {
            Method::MarchingCubes => Scheme {
                mt: false,
                edges: mc_edges().to_vec(),
                plane_dirs: vec![1, 2],
                layer_dirs: vec![4],
            },
            Method::MarchingTetrahedra => Scheme {
                mt: true,
                edges: mt_edges().to_vec(),
                plane_dirs: vec![1, 2, 3],
                layer_dirs: vec![4, 5, 6, 7],
            },
        }
    }
}

struct Ctx<'a, T> {
    vox: &'a [T],
    geo: &'a Geo,
    iso32: f32,
    iso64: f64,
    scheme: &'a Scheme,
    gradient: bool,
    index: Option<&'a SpanIndex>,
    cancel: &'a (dyn Fn() -> bool + Sync),
    stop: &'a AtomicBool,
}

/// What a slab produced, with local vertex ids.
struct SlabOut {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    indices: Vec<u32>,
    /// Vertices `0..first_plane` lie on the slab's first plane (shared with the slab before).
    first_plane: u32,
    /// Vertices `last_start..` lie on the slab's last plane (shared with the slab after).
    last_start: u32,
    /// (voxel index, local vertex) of vertices exactly on a voxel.
    ties: Vec<(u64, u32)>,
    cells_active: u64,
    cells_nonfinite: u64,
    ambiguous_faces: u64,
    voxels_read: u64,
}

/// Bit `i` and `i+1` of a bit row, as bits 0 and 1.
#[inline(always)]
fn bits2(row: &[u64], i: usize) -> u64 {
    let w = i >> 6;
    let b = i & 63;
    let lo = row[w] >> b;
    let hi = if b == 63 { row[w + 1] << 1 } else { 0 };
    (lo | hi) & 3
}

/// Word `w` of `row` shifted right by one bit (bit i ← bit i+1).
#[inline(always)]
fn shr1(row: &[u64], w: usize) -> u64 {
    (row[w] >> 1) | (row[w + 1] << 63)
}

fn set_range(row: &mut [u64], lo: usize, hi: usize) {
    for i in lo..hi {
        row[i >> 6] |= 1 << (i & 63);
    }
}

/// Per-slab sweep state.
struct Sweep {
    /// Bit rows of the two current planes (`ny · nw` words each) and their non-finite bits.
    bits: [Vec<u64>; 2],
    bad: [Vec<u64>; 2],
    has_bad: [bool; 2],
    /// Vertex ids: per plane `plane_dirs.len()` maps, then `layer_dirs.len()` layer maps.
    ids: Vec<u32>,
    /// Masks per row: voxels to classify (`v`), y-edge voxels (`u`), cells (`c`).
    mv: Vec<u64>,
    mu: Vec<u64>,
    mc: Vec<u64>,
    mask_kb: usize,
    out: SlabOut,
}

fn run_slab<T: Voxel>(ctx: &Ctx<'_, T>, k0: usize, k1: usize) -> Result<SlabOut, IsoError> {
    let g = ctx.geo;
    let rows = g.ny * g.nw;
    let np = ctx.scheme.plane_dirs.len();
    let nl = ctx.scheme.layer_dirs.len();
    let mut s = Sweep {
        bits: [vec![0; rows], vec![0; rows]],
        bad: [vec![0; rows], vec![0; rows]],
        has_bad: [false; 2],
        ids: vec![0; (2 * np + nl) * g.plane],
        mv: vec![0; rows],
        mu: vec![0; rows],
        mc: vec![0; rows],
        mask_kb: usize::MAX,
        out: SlabOut {
            positions: Vec::new(),
            normals: Vec::new(),
            indices: Vec::new(),
            first_plane: 0,
            last_start: 0,
            ties: Vec::new(),
            cells_active: 0,
            cells_nonfinite: 0,
            ambiguous_faces: 0,
            voxels_read: 0,
        },
    };
    // PASS 1 (per slab start): masks, classification and vertices of the first plane.
    build_masks(ctx, &mut s, k0 / SpanIndex::BLOCK);
    let mut cur = 0usize; // slot of plane k
    classify_plane(ctx, &mut s, k0, cur);
    plane_vertices(ctx, &mut s, k0, cur);
    s.out.first_plane = s.out.positions.len() as u32;
    for k in k0..k1 {
        if ctx.stop.load(Ordering::Relaxed) || (ctx.cancel)() {
            ctx.stop.store(true, Ordering::Relaxed);
            return Err(IsoError::Cancelled);
        }
        let kb = k / SpanIndex::BLOCK;
        if kb != s.mask_kb {
            build_masks(ctx, &mut s, kb);
            if ctx.index.is_some() {
                // The new block row may need voxels of plane k the previous one skipped.
                classify_plane(ctx, &mut s, k, cur);
            }
        }
        let nxt = 1 - cur;
        // PASS 1: classify plane k+1 into bit rows.
        classify_plane(ctx, &mut s, k + 1, nxt);
        // PASS 2: vertices on the edges between planes k and k+1, then on plane k+1.
        layer_vertices(ctx, &mut s, k, cur);
        if k + 1 == k1 {
            s.out.last_start = s.out.positions.len() as u32;
        }
        plane_vertices(ctx, &mut s, k + 1, nxt);
        // PASS 3: cells of layer k emit triangles.
        layer_cells(ctx, &mut s, k, cur);
        cur = nxt;
    }
    Ok(s.out)
}

fn build_masks<T: Voxel>(ctx: &Ctx<'_, T>, s: &mut Sweep, kb: usize) {
    let g = ctx.geo;
    let (nx, ny, nw) = (g.nx, g.ny, g.nw);
    let first = s.mask_kb == usize::MAX;
    s.mask_kb = kb;
    let Some(ix) = ctx.index else {
        if first {
            for j in 0..ny {
                set_range(&mut s.mv[j * nw..(j + 1) * nw], 0, nx);
                if j + 1 < ny {
                    set_range(&mut s.mu[j * nw..(j + 1) * nw], 0, nx);
                    set_range(&mut s.mc[j * nw..(j + 1) * nw], 0, nx - 1);
                }
            }
        }
        return;
    };
    s.mv.fill(0);
    s.mu.fill(0);
    s.mc.fill(0);
    let b = SpanIndex::BLOCK;
    let nb = ix.blocks();
    for jb in 0..nb[1] {
        for ib in 0..nb[0] {
            if !ix.is_active(ib, jb, kb, ctx.iso32) {
                continue;
            }
            let (clo, chi) = (ib * b, (ib * b + b).min(nx - 1));
            let vhi = (ib * b + b).min(nx - 1) + 1;
            for j in jb * b..(jb * b + b).min(ny - 1) {
                set_range(&mut s.mc[j * nw..(j + 1) * nw], clo, chi);
                set_range(&mut s.mu[j * nw..(j + 1) * nw], clo, vhi);
            }
            for j in jb * b..=(jb * b + b).min(ny - 1) {
                set_range(&mut s.mv[j * nw..(j + 1) * nw], clo, vhi);
            }
        }
    }
}

/// Classifies voxel plane `k` into slot `slot` (only words some mask needs).
fn classify_plane<T: Voxel>(ctx: &Ctx<'_, T>, s: &mut Sweep, k: usize, slot: usize) {
    let g = ctx.geo;
    let (nx, nw) = (g.nx, g.nw);
    let iso = ctx.iso32;
    let check_bad = T::TYPE == VoxelType::F32;
    let mut any_bad = false;
    let mut read = 0u64;
    for j in 0..g.ny {
        let row = &ctx.vox[k * g.plane + j * nx..][..nx];
        let mrow = &s.mv[j * nw..(j + 1) * nw];
        let brow = &mut s.bits[slot][j * nw..(j + 1) * nw];
        let bad = &mut s.bad[slot][j * nw..(j + 1) * nw];
        for w in 0..nw - 1 {
            if mrow[w] == 0 {
                continue;
            }
            let lo = w * 64;
            let chunk = &row[lo..(lo + 64).min(nx)];
            read += chunk.len() as u64;
            brow[w] = classify_word(chunk, iso);
            if check_bad {
                let b = nonfinite_word(chunk);
                bad[w] = b;
                any_bad |= b != 0;
            }
        }
    }
    s.has_bad[slot] = any_bad;
    s.out.voxels_read += read;
}

#[inline(always)]
fn classify_word<T: Voxel>(chunk: &[T], iso: f32) -> u64 {
    let mut bits = 0u64;
    if chunk.len() == 64 {
        // Fixed trip count: the compiler unrolls and vectorises the compares.
        for (b, x) in chunk[..64].iter().enumerate() {
            bits |= ((x.to_f32() >= iso) as u64) << b;
        }
    } else {
        for (b, x) in chunk.iter().enumerate() {
            bits |= ((x.to_f32() >= iso) as u64) << b;
        }
    }
    bits
}

#[inline(always)]
fn nonfinite_word<T: Voxel>(chunk: &[T]) -> u64 {
    let mut any = 0u32;
    for x in chunk {
        any |= ((x.to_f32().to_bits() & 0x7f80_0000) == 0x7f80_0000) as u32;
    }
    if any == 0 {
        return 0;
    }
    let mut bits = 0u64;
    for (b, x) in chunk.iter().enumerate() {
        bits |= (!x.to_f32().is_finite() as u64) << b;
    }
    bits
}

/// Index of direction `dir` in the id maps.
fn dir_slot(scheme: &Scheme, dir: u8) -> (bool, usize) {
    if let Some(p) = scheme.plane_dirs.iter().position(|&d| d == dir) {
        (true, p)
    } else {
        (false, scheme.layer_dirs.iter().position(|&d| d == dir).unwrap_or(0))
    }
}

/// Creates the vertex on the edge from voxel `(i, j, k)` along `dir`, returns its local id.
#[inline]
fn make_vertex<T: Voxel>(ctx: &Ctx<'_, T>, out: &mut SlabOut, i: usize, j: usize, k: usize, dir: u8) -> u32 {
    let g = ctx.geo;
    let (dx, dy, dz) = ((dir & 1) as usize, (dir >> 1 & 1) as usize, (dir >> 2 & 1) as usize);
    let ia = i + g.nx * (j + g.ny * k);
    let ib = ia + dx + dy * g.nx + dz * g.plane;
    let fa = ctx.vox[ia].to_f64();
    let fb = ctx.vox[ib].to_f64();
    let t = ((ctx.iso64 - fa) / (fb - fa)).clamp(0.0, 1.0);
    let id = out.positions.len() as u32;
    let idx = if t <= 0.0 {
        out.ties.push((ia as u64, id));
        [i as f64, j as f64, k as f64]
    } else if t >= 1.0 {
        out.ties.push((ib as u64, id));
        [(i + dx) as f64, (j + dy) as f64, (k + dz) as f64]
    } else {
        [i as f64 + t * dx as f64, j as f64 + t * dy as f64, k as f64 + t * dz as f64]
    };
    out.positions.push([
        (g.origin[0] + idx[0] * g.spacing[0]) as f32,
        (g.origin[1] + idx[1] * g.spacing[1]) as f32,
        (g.origin[2] + idx[2] * g.spacing[2]) as f32,
    ]);
    if ctx.gradient {
        let ga = grad(ctx, i, j, k);
        let gb = grad(ctx, i + dx, j + dy, k + dz);
        let tt = t as f32;
        let mut n = [
            ga[0] + tt * (gb[0] - ga[0]),
            ga[1] + tt * (gb[1] - ga[1]),
            ga[2] + tt * (gb[2] - ga[2]),
        ];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if l > 0.0 && l.is_finite() {
            n = [n[0] / l, n[1] / l, n[2] / l];
        } else {
            // Flat or non-finite gradient: fall back to the edge direction toward "above".
            let sgn = if fb >= fa { 1.0 } else { -1.0 };
            let e = [dx as f64 / g.spacing[0], dy as f64 / g.spacing[1], dz as f64 / g.spacing[2]];
            let le = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
            n = [(sgn * e[0] / le) as f32, (sgn * e[1] / le) as f32, (sgn * e[2] / le) as f32];
        }
        out.normals.push(n);
    }
    id
}

/// Central-difference gradient per world unit (one-sided at the border).
#[inline]
fn grad<T: Voxel>(ctx: &Ctx<'_, T>, i: usize, j: usize, k: usize) -> [f32; 3] {
    let g = ctx.geo;
    let v = |i: usize, j: usize, k: usize| ctx.vox[i + g.nx * (j + g.ny * k)].to_f32();
    let d = |lo: f32, hi: f32, steps: usize, h: f64| (hi - lo) / (steps as f64 * h) as f32;
    let (i0, i1) = (i.saturating_sub(1), (i + 1).min(g.nx - 1));
    let (j0, j1) = (j.saturating_sub(1), (j + 1).min(g.ny - 1));
    let (k0, k1) = (k.saturating_sub(1), (k + 1).min(g.nz - 1));
    [
        d(v(i0, j, k), v(i1, j, k), i1 - i0, g.spacing[0]),
        d(v(i, j0, k), v(i, j1, k), j1 - j0, g.spacing[1]),
        d(v(i, j, k0), v(i, j, k1), k1 - k0, g.spacing[2]),
    ]
}

/// Iterates the set bits of `word` (bit offset `w·64`), calling `f(i)`.
#[inline(always)]
fn for_bits(mut word: u64, w: usize, mut f: impl FnMut(usize)) {
    while word != 0 {
        let b = word.trailing_zeros() as usize;
        f(w * 64 + b);
        word &= word - 1;
    }
}

/// Vertices on the in-plane edges of plane `k` (slot `slot`), in scanline order.
fn plane_vertices<T: Voxel>(ctx: &Ctx<'_, T>, s: &mut Sweep, k: usize, slot: usize) {
    let g = ctx.geo;
    let (nx, ny, nw, plane) = (g.nx, g.ny, g.nw, g.plane);
    let np = ctx.scheme.plane_dirs.len();
    let base = slot * np * plane;
    let bits = &s.bits[slot];
    let bad = &s.bad[slot];
    let hb = s.has_bad[slot];
    for j in 0..ny {
        let r = j * nw;
        let r1 = (j + 1).min(ny - 1) * nw;
        for (p, &dir) in ctx.scheme.plane_dirs.iter().enumerate() {
            if dir != 1 && j + 1 >= ny {
                continue;
            }
            let off = base + p * plane + j * nx;
            for w in 0..nw - 1 {
                let (cross, m) = match dir {
                    1 => (bits[r + w] ^ shr1(bits, r + w), s.mv[r + w] & shr1(&s.mv, r + w)),
                    2 => (bits[r + w] ^ bits[r1 + w], s.mu[r + w]),
                    _ => (bits[r + w] ^ shr1(bits, r1 + w), s.mu[r + w] & shr1(&s.mu, r + w)),
                };
                let mut word = cross & m;
                if hb && word != 0 {
                    let bb = match dir {
                        1 => bad[r + w] | shr1(bad, r + w),
                        2 => bad[r + w] | bad[r1 + w],
                        _ => bad[r + w] | shr1(bad, r1 + w),
                    };
                    word &= !bb;
                }
                let out = &mut s.out;
                let ids = &mut s.ids;
                for_bits(word, w, |i| {
                    ids[off + i] = make_vertex(ctx, out, i, j, k, dir);
                });
            }
        }
    }
}

/// Vertices on the edges between planes `k` (slot `cur`) and `k+1`.
fn layer_vertices<T: Voxel>(ctx: &Ctx<'_, T>, s: &mut Sweep, k: usize, cur: usize) {
    let g = ctx.geo;
    let (nx, ny, nw, plane) = (g.nx, g.ny, g.nw, g.plane);
    let np = ctx.scheme.plane_dirs.len();
    let base = 2 * np * plane;
    let (b0, b1) = (&s.bits[cur], &s.bits[1 - cur]);
    let (d0, d1) = (&s.bad[cur], &s.bad[1 - cur]);
    let hb = s.has_bad[0] || s.has_bad[1];
    for j in 0..ny {
        let r = j * nw;
        let r1 = (j + 1).min(ny - 1) * nw;
        for (p, &dir) in ctx.scheme.layer_dirs.iter().enumerate() {
            if dir & 2 != 0 && j + 1 >= ny {
                continue;
            }
            let off = base + p * plane + j * nx;
            for w in 0..nw - 1 {
                let (cross, m) = match dir {
                    4 => (b0[r + w] ^ b1[r + w], s.mv[r + w]),
                    5 => (b0[r + w] ^ shr1(b1, r + w), s.mv[r + w] & shr1(&s.mv, r + w)),
                    6 => (b0[r + w] ^ b1[r1 + w], s.mu[r + w]),
                    _ => (b0[r + w] ^ shr1(b1, r1 + w), s.mu[r + w] & shr1(&s.mu, r + w)),
                };
                let mut word = cross & m;
                if hb && word != 0 {
                    let bb = match dir {
                        4 => d0[r + w] | d1[r + w],
                        5 => d0[r + w] | shr1(d1, r + w),
                        6 => d0[r + w] | d1[r1 + w],
                        _ => d0[r + w] | shr1(d1, r1 + w),
                    };
                    word &= !bb;
                }
                let out = &mut s.out;
                let ids = &mut s.ids;
                for_bits(word, w, |i| {
                    ids[off + i] = make_vertex(ctx, out, i, j, k, dir);
                });
            }
        }
    }
}

/// Cells of layer `k` (between planes in slots `cur` and `1-cur`) emit their triangles.
fn layer_cells<T: Voxel>(ctx: &Ctx<'_, T>, s: &mut Sweep, k: usize, cur: usize) {
    let g = ctx.geo;
    let (nx, ny, nw, plane) = (g.nx, g.ny, g.nw, g.plane);
    let sc = ctx.scheme;
    let np = sc.plane_dirs.len();
    // Offset of each local edge's id relative to the cell's in-plane index.
    let mut ebase = [0usize; 19];
    for (e, le) in sc.edges.iter().enumerate() {
        let (in_plane, slot) = dir_slot(sc, le.dir);
        let a = le.a as usize;
        let d = (a & 1) + ((a >> 1) & 1) * nx;
        ebase[e] = if in_plane {
            let pl = if a & 4 == 0 { cur } else { 1 - cur };
            (pl * np + slot) * plane + d
        } else {
            (2 * np + slot) * plane + d
        };
    }
    let mct = mc_tables();
    let mtt = mt_table();
    let (b0, b1) = (&s.bits[cur], &s.bits[1 - cur]);
    let (d0, d1) = (&s.bad[cur], &s.bad[1 - cur]);
    let hb = s.has_bad[0] || s.has_bad[1];
    // Corner offsets in the volume.
    let coff: [usize; 8] = std::array::from_fn(|c| (c & 1) + ((c >> 1) & 1) * nx + ((c >> 2) & 1) * plane);
    let out = &mut s.out;
    let ids = &s.ids;
    for j in 0..ny - 1 {
        let (r, r1) = (j * nw, (j + 1) * nw);
        for w in 0..nw - 1 {
            let m = s.mc[r + w];
            if m == 0 {
                continue;
            }
            let (a, b, c, d) = (b0[r + w], b0[r1 + w], b1[r + w], b1[r1 + w]);
            let (a1, bb1, c1, dd1) = (shr1(b0, r + w), shr1(b0, r1 + w), shr1(b1, r + w), shr1(b1, r1 + w));
            let or = a | b | c | d | a1 | bb1 | c1 | dd1;
            let and = a & b & c & d & a1 & bb1 & c1 & dd1;
            let mut active = or & !and & m;
            if hb {
                let bad = (d0[r + w] | d0[r1 + w] | d1[r + w] | d1[r1 + w]
                    | shr1(d0, r + w) | shr1(d0, r1 + w) | shr1(d1, r + w) | shr1(d1, r1 + w))
                    & m;
                out.cells_nonfinite += bad.count_ones() as u64;
                active &= !bad;
            }
            out.cells_active += active.count_ones() as u64;
            for_bits(active, w, |i| {
                let config = (bits2(&b0[r..], i)
                    | bits2(&b0[r1..], i) << 2
                    | bits2(&b1[r..], i) << 4
                    | bits2(&b1[r1..], i) << 6) as usize;
                let ci = j * nx + i;
                let tris = if sc.mt {
                    mtt.tris(config)
                } else {
                    let amb = mct.ambiguous[config];
                    let mut dec = 0usize;
                    if amb != 0 {
                        let v0 = k * plane + ci;
                        let gv: [f64; 8] = std::array::from_fn(|q| ctx.vox[v0 + coff[q]].to_f64() - ctx.iso64);
                        for f in 0..6 {
                            if amb >> f & 1 == 1 {
                                let fc = face_corners(f);
                                let dd = gv[fc[0] as usize] * gv[fc[3] as usize]
                                    - gv[fc[1] as usize] * gv[fc[2] as usize];
                                if dd >= 0.0 {
                                    dec |= 1 << f;
                                }
                                out.ambiguous_faces += 1;
                            }
                        }
                    }
                    mct.table.tris(config * 64 + dec)
                };
                for &e in tris {
                    out.indices.push(ids[ebase[e as usize] + ci]);
                }
            });
        }
    }
}

/// Concatenates slab outputs in slab order, mapping each slab's first-plane vertices onto the
/// previous slab's last-plane vertices.
fn merge(outs: Vec<SlabOut>, stats: &mut IsoStats, gradient: bool) -> Result<(Mesh, Vec<(u64, u32)>), IsoError> {
    use rayon::prelude::*;
    let n = outs.len();
    // Global offset of each slab's first *own* vertex, and of its last-plane vertices.
    let mut voff = vec![0u64; n + 1];
    let mut toff = vec![0usize; n + 1];
    for (s, o) in outs.iter().enumerate() {
        let skip = if s == 0 { 0 } else { o.first_plane as u64 };
        if s > 0 {
            let prev = &outs[s - 1];
            let prev_last = prev.positions.len() as u64 - prev.last_start as u64;
            if prev_last != o.first_plane as u64 {
                return Err(IsoError::Internal(format!(
                    "slab {s}: {} shared-plane vertices vs {prev_last}",
                    o.first_plane
                )));
            }
        }
        voff[s + 1] = voff[s] + o.positions.len() as u64 - skip;
        toff[s + 1] = toff[s] + o.indices.len();
        stats.cells_active += o.cells_active;
        stats.cells_nonfinite += o.cells_nonfinite;
        stats.ambiguous_faces += o.ambiguous_faces;
        stats.voxels_read += o.voxels_read;
    }
    let nv = voff[n];
    if nv > u32::MAX as u64 {
        return Err(IsoError::TooLarge(nv));
    }
    let mut ties = Vec::new();
    for (s, o) in outs.iter().enumerate() {
        let skip = if s == 0 { 0 } else { o.first_plane };
        ties.extend(o.ties.iter().filter(|t| t.1 >= skip).map(|&(key, v)| (key, (v - skip) as u32 + voff[s] as u32)));
    }
    stats.tie_vertices = ties.len() as u64;
    if n == 1 {
        let o = outs.into_iter().next().ok_or_else(|| IsoError::Internal("no slab".into()))?;
        let mesh = Mesh { positions: o.positions, normals: o.normals, indices: o.indices, scalars: None };
        return Ok((mesh, ties));
    }
    let mut positions = vec![[0f32; 3]; nv as usize];
    let mut normals = if gradient { vec![[0f32; 3]; nv as usize] } else { Vec::new() };
    let mut indices = vec![0u32; toff[n]];
    // Split the outputs into per-slab disjoint chunks.
    let mut pchunks = Vec::with_capacity(n);
    let mut nchunks = Vec::with_capacity(n);
    let mut ichunks = Vec::with_capacity(n);
    {
        let (mut pr, mut nr, mut ir) = (&mut positions[..], &mut normals[..], &mut indices[..]);
        for s in 0..n {
            let len = (voff[s + 1] - voff[s]) as usize;
            let (a, b) = pr.split_at_mut(len);
            pchunks.push(a);
            pr = b;
            if gradient {
                let (a, b) = nr.split_at_mut(len);
                nchunks.push(a);
                nr = b;
            } else {
                nchunks.push(&mut []);
            }
            let (a, b) = ir.split_at_mut(toff[s + 1] - toff[s]);
            ichunks.push(a);
            ir = b;
        }
    }
    let prev_last: Vec<u32> = (0..n)
        .map(|s| if s == 0 { 0 } else { (voff[s] - (outs[s - 1].positions.len() as u64 - outs[s - 1].last_start as u64)) as u32 })
        .collect();
    outs.par_iter()
        .zip(pchunks.into_par_iter())
        .zip(nchunks.into_par_iter())
        .zip(ichunks.into_par_iter())
        .enumerate()
        .for_each(|(s, (((o, pc), nc), ic))| {
            let skip = if s == 0 { 0 } else { o.first_plane as usize };
            pc.copy_from_slice(&o.positions[skip..]);
            if !nc.is_empty() {
                nc.copy_from_slice(&o.normals[skip..]);
            }
            let own = voff[s] as u32;
            let shared = prev_last[s];
            let skip32 = skip as u32;
            for (d, &v) in ic.iter_mut().zip(&o.indices) {
                *d = if v < skip32 { shared + v } else { own + (v - skip32) };
            }
        });
    Ok((Mesh { positions, normals, indices, scalars: None }, ties))
}

/// Welds vertices lying exactly on the same voxel, drops triangles that became degenerate and
/// cancels coincident opposite pairs. Returns the number of triangles dropped.
fn weld_ties(mesh: &mut Mesh, mut ties: Vec<(u64, u32)>) -> u64 {
    if ties.is_empty() {
        return 0;
    }
    ties.sort_unstable();
    let mut remap: Vec<u32> = (0..mesh.positions.len() as u32).collect();
    let mut is_tie = vec![false; mesh.positions.len()];
    let mut g = 0;
    while g < ties.len() {
        let mut h = g;
        while h < ties.len() && ties[h].0 == ties[g].0 {
            remap[ties[h].1 as usize] = ties[g].1;
            h += 1;
        }
        is_tie[ties[g].1 as usize] = true;
        g = h;
    }
    let before = mesh.indices.len() / 3;
    let mut kept: Vec<[u32; 3]> = Vec::with_capacity(before);
    // (sorted triple, orientation sign, position in `kept`) of triangles touching a tie vertex.
    let mut touched: Vec<([u32; 3], i8, usize)> = Vec::new();
    for t in mesh.indices.chunks_exact(3) {
        let m = [remap[t[0] as usize], remap[t[1] as usize], remap[t[2] as usize]];
        if m[0] == m[1] || m[1] == m[2] || m[0] == m[2] {
            continue;
        }
        if m.iter().any(|&v| is_tie[v as usize]) {
            let mut srt = m;
            srt.sort_unstable();
            let even = (m[0] == srt[0] && m[1] == srt[1])
                || (m[0] == srt[1] && m[1] == srt[2])
                || (m[0] == srt[2] && m[1] == srt[0]);
            touched.push((srt, if even { 1 } else { -1 }, kept.len()));
        }
        kept.push(m);
    }
    touched.sort_unstable();
    let mut drop = vec![false; kept.len()];
    let mut g = 0;
    while g < touched.len() {
        let mut h = g;
        let mut net = 0i32;
        while h < touched.len() && touched[h].0 == touched[g].0 {
            net += touched[h].1 as i32;
            h += 1;
        }
        // Keep at most one triangle of the group: the first with the net orientation.
        let want = net.signum() as i8;
        let mut kept_one = false;
        let mut grp: Vec<&([u32; 3], i8, usize)> = touched[g..h].iter().collect();
        grp.sort_by_key(|x| x.2);
        for x in grp {
            if !kept_one && want != 0 && x.1 == want {
                kept_one = true;
            } else {
                drop[x.2] = true;
            }
        }
        g = h;
    }
    mesh.indices = kept
        .iter()
        .zip(&drop)
        .filter(|(_, &d)| !d)
        .flat_map(|(t, _)| t.iter().copied())
        .collect();
    (before - mesh.indices.len() / 3) as u64
}

/// Removes unreferenced vertices, keeping the order of the rest.
fn compact(mesh: &mut Mesh) {
    let mut map = vec![u32::MAX; mesh.positions.len()];
    for &i in &mesh.indices {
        map[i as usize] = 0;
    }
    let mut n = 0u32;
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    for (v, m) in map.iter_mut().enumerate() {
        if *m == 0 {
            *m = n;
            n += 1;
            positions.push(mesh.positions[v]);
            if !mesh.normals.is_empty() {
                normals.push(mesh.normals[v]);
            }
        }
    }
    if positions.len() == mesh.positions.len() {
        return;
    }
    for i in &mut mesh.indices {
        *i = map[*i as usize];
    }
    mesh.positions = positions;
    mesh.normals = normals;
}
