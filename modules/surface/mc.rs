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
//! - The isovalue is rounded to f32 (the precision of the comparison) and then moved by an
//!   infinitesimal toward zero (simulation of simplicity, Edelsbrunner & Mücke 1990): a voxel
//!   is *above* when `v ≥ iso` for an isovalue with a clear sign bit (`+0.0` and positive ones,
//!   i.e. `iso − ε`) and when `v > iso` for one with the sign bit set (`−0.0` and negative
//!   ones, `iso + ε`). Voxels equal to the isovalue thus lie consistently on one side, every
//!   cell sees the same perturbed field, and the case tables give a manifold surface at any
//!   isovalue. The rule is odd in `iso`, so `f → −f` with `iso → −iso` complements the
//!   classification exactly, ties included. An edge is crossed when exactly one end is
//!   above; its vertex sits at `t = (iso − fa)/(fb − fa)` and is shared by every cell using
//!   that edge (welded).
//! - Vertex parameters are clamped to `[δ, 1 − δ]` with [`EDGE_MARGIN`] `δ = 2⁻¹⁰ ≈ 9.8·10⁻⁴`:
//!   a vertex whose end voxel equals the isovalue (`t = 0` or `1`, the limit of the perturbed
//!   field's crossing) or lies within `δ` of it is kept `δ` of its edge away from the voxel,
//!   so no two vertices coincide and no triangle has zero area. The displacement along the
//!   edge is at most `δ` edge lengths (`< 10⁻³` voxel), and is the same for `f` and `−f`.
//! - Normals point along `+∇f` (toward larger values), triangles are counter-clockwise seen
//!   from that side. For a signed distance field (negative inside) they point outward.
//! - Positions and normals are in world coordinates (origin + index·spacing, anisotropic
//!   spacing honoured; the gradient is taken per world unit).
//! - Non-finite voxels (f32 NaN/±Inf): cells touching them are skipped (no triangles) and
//!   counted in [`IsoStats::cells_nonfinite`]; edges with a non-finite end carry no vertex.
//!
//! ## Organisation (for speed)
//! The z range is split into slabs (one per thread). A slab sweeps its cell layers:
//! each voxel plane is classified once into bit rows (64 voxels per word); edge crossings and
//! active cells are found with word operations (xor/and of bit rows) so empty space costs a
//! few instructions per 64 voxels; vertices are created once per crossed edge, in scanline
//! order, into dense per-plane id maps; cells emit triangles through the case table.
//! - One thread: one slab writes into its own buffers (reserved from a sample of layers, the
//!   one that balances several threads).
//! - Several threads: slab 0 starts at once while another thread samples rows and cuts what
//!   slab 0 has not yet taken into slabs of about equal estimated work (the sample also sizes
//!   each slab's buffers), each sweeping into its own buffers with local ids. A thread
//!   done with its slab while another still has layers enough left takes the upper half of
//!   them as a slab of its own (work stealing: an estimate that was off, a core the machine
//!   took away for a while, fresh memory paid by one slab only). A slab's
//!   first plane is the previous slab's last: it creates those vertices too, in the same
//!   order, and the join maps them onto the previous slab's. Slab 0's buffers become the
//!   output: what follows slab 0 is copied behind it, remapping the indices, by a thread done
//!   with its slab while another still sweeps, and the rest by all threads in the join: the
//!   kernel adds less than the output mesh. The other slabs' buffers are kept
//!   for the next extraction's (their pages already resident; at most 96 MiB).
//!
//! The result is the same mesh, vertex for vertex, for any thread or slab count.

use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use voxflow::data::{Mesh, ScalarField, Voxel, VoxelType};
use voxflow::with_voxels;

use super::mc_table::{
    face_corners, mc_edges, mc_tables, mt_edges, mt_table, LocalEdge, CENTROID, SIMPLE_NONE,
};
use super::span::SpanIndex;

/// Which extraction algorithm to run.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum Method {
    /// Marching cubes with asymptotic-decider face consistency.
    #[default]
    MarchingCubes,
    /// Marching tetrahedra, 6 Kuhn tetrahedra per cube (no ambiguity, ~2–3× more triangles).
    MarchingTetrahedra,
}

/// How vertex normals are made.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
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
    /// Of those, cells whose finite corners lie on both sides of the isovalue: the surface
    /// certainly crosses them, and has a hole there.
    pub cells_nonfinite_cut: u64,
    /// Vertices added where two such holes met at a grid edge and pinched the surface to a
    /// vertex: one vertex per fan there ([`super::topology::split_pinched_vertices`]).
    pub pinch_splits: u64,
    /// Ambiguous faces evaluated with the asymptotic decider (counted per cell).
    pub ambiguous_faces: u64,
    /// Vertices whose edge ends at a voxel equal to the isovalue (kept [`EDGE_MARGIN`] of
    /// their edge away from it).
    pub tie_vertices: u64,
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
    IndexMismatch {
        index: [usize; 3],
        field: [usize; 3],
    },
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
            return Err(IsoError::IndexMismatch {
                index: ix.dims(),
                field: field.dims(),
            });
        }
    }
    let n = opts.threads.unwrap_or_else(rayon::current_num_threads);
    let here = || extract_in_pool(field, iso, opts, index, cancel, n);
    if n <= 1 {
        // One thread: run on the caller's thread, no pool (one slab, nothing parallel).
        return extract_in_pool(field, iso, opts, index, cancel, 1);
    }
    if n == rayon::current_num_threads()
        && (rayon::current_thread_index().is_some() || join_pool(n))
    {
        // A worker of a pool of `n` threads (the caller's own pool, made by [`join_pool`]
        // on its first call, or a rayon pool it runs in).
        return here();
    }
    cached_pool(n)?.install(here)
}

/// Makes the calling thread, which is in no rayon pool, worker 0 of a pool of `n` threads
/// of its own (rayon's `use_current_thread`), kept until the thread ends; true if it now is.
///
/// An extraction on a thread outside rayon had been handed to a pool's worker while the
/// caller slept: one wake-up at the start (about 60 µs here) and one for the caller at the
/// end (30–100 µs), on MNI iso 170 at two threads (5.6 ms) 3 % of the time. Now the caller
/// sweeps slab 0 itself and only the other threads are woken (alternated pairs, MNI two
/// threads: iso 170 0.962, iso 120 0.942; see the README). Only for `n` equal to the size of
/// the pool the thread would use anyway (rayon's global pool): the thread's later rayon work
/// runs on this pool, with as many threads as before.
fn join_pool(n: usize) -> bool {
    use std::cell::RefCell;
    thread_local! {
        static OWN: RefCell<Option<rayon::ThreadPool>> = const { RefCell::new(None) };
    }
    // (On a thread already in a pool, rayon refuses: `CurrentThreadAlreadyInPool`.)
    let built = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .use_current_thread()
        .build();
    match built {
        Ok(pool) => {
            OWN.with(|c| *c.borrow_mut() = Some(pool));
            rayon::current_thread_index().is_some()
        }
        Err(_) => false,
    }
}

/// A rayon pool of `n` threads, built on first use and kept for later calls (starting threads
/// on every call costs more than a small extraction).
fn cached_pool(n: usize) -> Result<Arc<rayon::ThreadPool>, IsoError> {
    type Pools = Mutex<Vec<(usize, Arc<rayon::ThreadPool>)>>;
    static POOLS: OnceLock<Pools> = OnceLock::new();
    let mut pools = POOLS
        .get_or_init(|| Mutex::new(Vec::new()))
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = pools.iter().find(|(m, _)| *m == n) {
        return Ok(p.clone());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| IsoError::ThreadPool(e.to_string()))?;
    let pool = Arc::new(pool);
    if pools.len() >= 8 {
        pools.remove(0);
    }
    pools.push((n, pool.clone()));
    Ok(pool)
}

fn extract_in_pool(
    field: &ScalarField,
    iso: f64,
    opts: &IsoOptions,
    index: Option<&SpanIndex>,
    cancel: &(dyn Fn() -> bool + Sync),
    threads: usize,
) -> Result<IsoOutput, IsoError> {
    let d = field.dims();
    let mut stats = IsoStats {
        threads,
        ..Default::default()
    };
    if d.iter().any(|&n| n < 2) {
        return Ok(IsoOutput {
            mesh: Mesh::default(),
            stats,
        });
    }
    stats.cells_total = ((d[0] - 1) * (d[1] - 1) * (d[2] - 1)) as u64;
    let iso32 = iso as f32;
    // Tie rule (see the module docs): `v > iso` is `v ≥ next_up(iso)` for every voxel type
    // (u8/u16/i16 are exact in f32), so the classification keeps its `≥` compare and is
    // given this threshold; interpolation and the face decider use the isovalue itself.
    // (`f32::next_up` is newer than the crate's MSRV: for a sign-negative float it is the
    // bit pattern minus one, and the smallest positive subnormal for −0.0.)
    let threshold = if !iso32.is_sign_negative() {
        iso32
    } else if iso32 == 0.0 {
        f32::from_bits(1)
    } else {
        f32::from_bits(iso32.to_bits() - 1)
    };
    let geo = Geo::new(field);
    let scheme = Scheme::new(opts.method);
    let gradient = opts.normals == Normals::Gradient;
    let ncz = d[2] - 1;
    // Slabs: one per thread, split by the estimated work. Two per thread (rayon evening out
    // the rest) copied three quarters of the mesh in the join instead of half: on MNI at
    // two threads, eight alternated rounds, medians 12.5 against 14.2 ms at iso 120 and
    // 20.6 against 24.4 at iso 170, Marschner–Lobb 512³ 253–311 against 320–392 ms. The
    // output does not depend on this.
    let nslabs = threads.min(ncz);
    if let Some(ix) = index {
        stats.blocks_total = ix.block_count() as u64;
        stats.blocks_visited = ix.active_count(threshold as f64) as u64;
    }
    let stop = AtomicBool::new(false);
    let mesh: Result<Mesh, IsoError> = with_voxels!(field.voxels(), v => {
        let ctx = Ctx {
            vox: v.as_slice(),
            geo: &geo,
            iso32: threshold,
            iso64: iso32 as f64,
            scheme: &scheme,
            gradient,
            index,
            cancel,
            stop: &stop,
        };
        if nslabs == 1 {
            stats.slabs = 1;
            let all = Claim::new(0, ncz);
            // Sized from the same sample as the slabs of several threads (it had been 8
            // sampled plane pairs: Marschner–Lobb 512³ reserved for 3.1 M vertices, not 2.0,
            // which put its buffers above glibc's mmap threshold, fresh pages every call).
            let est = OnceLock::from(sample_layers(&ctx, false));
            let o = with_id_planes(|ids| {
                run_slab(&ctx, 0, &all, Hint::Whole, &est, ids, Bufs::default())
            })?;
            add_slab_stats(&mut stats, &o, true);
            Ok(Mesh {
                positions: o.positions,
                normals: o.normals,
                indices: o.indices,
                scalars: None,
            })
        } else {
            run_slabs(
                &ctx,
                nslabs,
                &|| sample_layers(&ctx, true),
                cfg!(test),
                &mut stats,
            )
        }
    });
    let mut mesh = mesh?;
    // PASS 5 (rare): vertices of cells skipped for non-finite corners are unused.
    if stats.cells_nonfinite > 0 {
        compact(&mut mesh, threads > 1);
    }
    // PASS 6 (rarer): only holes left by those cells can meet at a vertex; split it so that
    // the surface stays manifold (with boundary).
    if stats.cells_nonfinite_cut > 0 {
        stats.pinch_splits = super::topology::split_pinched_vertices(&mut mesh) as u64;
    }
    if opts.normals == Normals::Faces {
        mesh.compute_face_normals();
    }
    Ok(IsoOutput { mesh, stats })
}

/// An unwritten element of a position or normal buffer.
type Uninit3 = MaybeUninit<[f32; 3]>;

/// Runs several slabs in parallel, each into its own buffers with local ids, then joins them
/// in z order.
///
/// Slab 0 starts at once, on the calling thread, with the whole volume as its claim
/// ([`Claim`]); meanwhile another thread takes the sample (`sample`, [`sample_layers`]) and
/// cuts the layers slab 0 has not yet taken into `nslabs` ranges of about equal estimated
/// work ([`LayerEstimate::first_cut`]): slab 0 keeps the first, the others are swept in
/// parallel, each in two parts one after the other ([`FIRST_PART`]). (The sample had been
/// taken first, by both threads: on MNI iso 170 at two threads it took 0.17–0.30 ms of wall
/// time, more than the one-thread sample's 0.15–0.20 ms of CPU, both threads then missing
/// the cache on far-apart rows.) Were no other thread free, slab 0 sweeps everything.
///
/// A thread done with its slab splits the slab with the most layers left (at least
/// [`MIN_STEAL`]) and sweeps its upper half, again until none is left: the slabs may end up
/// more than the threads. A slab's first plane is shared with the slab before, which owns
/// its vertices: the slab creates them too (its first layer's cells and centroids read them),
/// in the same order, and the join maps them onto the previous slab's last-plane vertices.
///
/// Slab 0's buffers become the output (reserved for the estimated whole mesh once the
/// estimate is there, so usually no reallocation). A thread that hands in a slab while
/// another still sweeps copies whatever follows slab 0 without a gap behind it ([`hand_in`]):
/// at two threads, slab 0's thread copies the first part of the other slab while that
/// thread sweeps the second (slab 0 was cut short of its share by that copy). The join then
/// copies the slabs left behind the output in parallel, remapping their indices, each then
/// kept for the next call's slabs ([`SCRATCH`]). So the kernel adds at most the other slabs'
/// buffers, less than the mesh. (A count pass sizing windows of the final buffers avoided the
/// copy but swept every slab twice: on MNI iso 170 with 2 threads it cost more CPU than this
/// copy; see the README.)
///
/// With `wait_for_plan` slab 0 waits for the cut before it starts: the unit tests' small
/// volumes are then still split, where slab 0 would sweep them whole before another thread
/// woke up.
fn run_slabs<T: Voxel>(
    ctx: &Ctx<'_, T>,
    nslabs: usize,
    sample: &(dyn Fn() -> LayerEstimate + Sync),
    wait_for_plan: bool,
    stats: &mut IsoStats,
) -> Result<Mesh, IsoError> {
    use rayon::prelude::*;
    use std::sync::atomic::AtomicUsize;
    let ncz = ctx.geo.nz - 1;
    let est: OnceLock<LayerEstimate> = OnceLock::new();
    let first = Arc::new(Claim::new(0, ncz));
    // Every slab's claim: the layers it has still to sweep, which a thread done with its own
    // slab may split (work stealing).
    let registry = Mutex::new(vec![first.clone()]);
    let done = Mutex::new(Done::default());
    let sweeping = AtomicUsize::new(0);
    // Sweeps a slab and hands it in; while another thread still sweeps, this one may then
    // copy it (or what it completes) behind slab 0 ([`hand_in`]).
    let sweep = |k0: usize, claim: &Claim, hint: Hint, bufs: Bufs| -> Result<(), IsoError> {
        sweeping.fetch_add(1, Ordering::AcqRel);
        let o = with_id_planes(|ids| run_slab(ctx, k0, claim, hint, &est, ids, bufs));
        sweeping.fetch_sub(1, Ordering::AcqRel);
        let others = || sweeping.load(Ordering::Acquire) > 0 && !ctx.stop.load(Ordering::Relaxed);
        hand_in(&done, k0, claim.end(), o?, &others, ctx.gradient);
        Ok(())
    };
    // While some slab has layers enough left, take the upper half of the largest rest as a
    // slab of its own.
    let steal = || -> Result<(), IsoError> {
        while !ctx.stop.load(Ordering::Relaxed) {
            let stolen = {
                let mut reg = registry.lock().unwrap_or_else(|e| e.into_inner());
                let victim = reg.iter().max_by_key(|c| c.left()).cloned();
                let part = victim.as_ref().and_then(|c| {
                    let (mid, end) = c.split(MIN_STEAL)?;
                    Some((mid, Arc::new(Claim::new(mid, end))))
                });
                if let Some((_, c)) = &part {
                    reg.push(c.clone());
                }
                part
            };
            let Some((mid, c)) = stolen else { break };
            // Sized from the sampled layers it holds (a uniform share of its parent's
            // estimate over-reserved the empty top of a volume many times over).
            let hint = est.get().map_or(0, |e| e.verts(mid, c.end()) as usize);
            sweep(mid, &c, Hint::Verts(hint), scratch_take(hint))?;
        }
        Ok(())
    };
    let planned = AtomicBool::new(false);
    let (zero, rest) = rayon::join(
        || -> Result<(), IsoError> {
            // (Another thread is given 20 ms to take the cut; then this one runs it, should
            // it still be in this thread's queue: every pool thread may be waiting so.)
            let t0 = std::time::Instant::now();
            while wait_for_plan && !planned.load(Ordering::Acquire) {
                if t0.elapsed().as_millis() < 20
                    || rayon::yield_local() != Some(rayon::Yield::Executed)
                {
                    std::thread::yield_now();
                }
            }
            // Slab 0's buffers become the output: reserved (address space only, until
            // written) for the whole mesh once the estimate is there, so that the join
            // rarely reallocates them.
            sweep(0, &first, Hint::Whole, Bufs::default())?;
            steal()
        },
        || -> Result<(), IsoError> {
            let plan = (|| {
                if first.left() == 0 {
                    return None; // slab 0 took every layer before this thread began
                }
                let e = est.get_or_init(sample);
                let (_, mid, end) = first.cut(|next, end| e.first_cut(next, end, nslabs))?;
                Some((e, mid, end))
            })();
            planned.store(true, Ordering::Release);
            let Some((e, mid, end)) = plan else {
                return Ok(());
            };
            // The other slabs, each in two parts swept one after the other: the first
            // (most of it) can be copied behind slab 0 while the second is swept.
            let ranges: Vec<Vec<(usize, usize)>> = e
                .split(mid, end, nslabs - 1)
                .into_iter()
                .map(
                    |(k0, k1)| match e.cut_at(k0, k1, FIRST_PART * e.work(k0, k1)) {
                        Some(c) => vec![(k0, c), (c, k1)],
                        None => vec![(k0, k1)],
                    },
                )
                .collect();
            let claims: Vec<Vec<Arc<Claim>>> = ranges
                .iter()
                .map(|r| {
                    r.iter()
                        .map(|&(k0, k1)| Arc::new(Claim::new(k0, k1)))
                        .collect()
                })
                .collect();
            registry
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .extend(claims.iter().flatten().cloned());
            // Later slabs sweep into buffers kept from an earlier call's join (resident
            // pages).
            ranges
                .par_iter()
                .zip(claims)
                .try_for_each(|(parts, claims)| -> Result<(), IsoError> {
                    for (&(k0, k1), claim) in parts.iter().zip(claims) {
                        let hint = e.verts(k0, k1) as usize;
                        sweep(k0, &claim, Hint::Verts(hint), scratch_take(hint))?;
                    }
                    steal()
                })
        },
    );
    zero?;
    rest?;
    let done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    if let Some(e) = done.err {
        return Err(e);
    }
    let mut outs = done.slabs;
    outs.sort_by_key(|&(k0, _, _)| k0);
    let outs: Vec<SlabOut> = outs.into_iter().map(|(_, _, o)| o).collect();
    let n = outs.len();
    stats.slabs = done.swept;
    // Global offsets of each slab's own vertices and indices, and of the vertices of the
    // previous slab's last plane.
    let mut voff = vec![0u64; n + 1];
    let mut toff = vec![0usize; n + 1];
    let mut shared = vec![0u64; n];
    for (s, c) in outs.iter().enumerate() {
        let skip = if s == 0 { 0 } else { c.first_plane as u64 };
        if s > 0 {
            let p = &outs[s - 1];
            if p.last_count != c.first_plane {
                return Err(IsoError::Internal(format!(
                    "slab {s}: {} shared-plane vertices vs {}",
                    c.first_plane, p.last_count
                )));
            }
            let pskip = if s == 1 { 0 } else { p.first_plane as u64 };
            shared[s] = voff[s - 1] + p.last_start as u64 - pskip;
        }
        if ctx.gradient && c.normals.len() != c.positions.len() {
            return Err(IsoError::Internal(format!(
                "slab {s}: {} normals for {} vertices",
                c.normals.len(),
                c.positions.len()
            )));
        }
        voff[s + 1] = voff[s] + c.positions.len() as u64 - skip;
        toff[s + 1] = toff[s] + c.indices.len();
        add_slab_stats(stats, c, s == 0);
    }
    let nv = voff[n];
    if nv > u32::MAX as u64 {
        return Err(IsoError::TooLarge(nv));
    }
    let nvu = nv as usize;
    let gradient = ctx.gradient;
    let mut outs = outs.into_iter();
    let Some(first) = outs.next() else {
        return Err(IsoError::Internal("no slab".into()));
    };
    let rest: Vec<SlabOut> = outs.collect();
    let (mut positions, mut normals, mut indices) = (first.positions, first.normals, first.indices);
    let grow = |len: usize, want: usize| want.saturating_sub(len);
    let (p0, i0) = (positions.len(), indices.len());
    positions.reserve_exact(grow(p0, nvu));
    if gradient {
        normals.reserve_exact(grow(p0, nvu));
    }
    indices.reserve_exact(grow(i0, toff[n]));
    advise_huge(&mut positions);
    advise_huge(&mut normals);
    advise_huge(&mut indices);
    {
        // Windows of the spare capacity, one per later slab.
        let (mut pr, mut nr, mut ir) = (
            &mut positions.spare_capacity_mut()[..nvu - p0],
            &mut normals.spare_capacity_mut()[..if gradient { nvu - p0 } else { 0 }],
            &mut indices.spare_capacity_mut()[..toff[n] - i0],
        );
        // One slab after another, each in pieces of about equal size shared by the threads,
        // and freed once copied: at its peak the join holds the mesh and the slabs not yet
        // copied, less than the mesh beyond it.
        const PIECE: usize = 1 << 16;
        for (q, o) in rest.into_iter().enumerate() {
            let s = q + 1;
            let fp = o.first_plane as usize;
            let len = (voff[s + 1] - voff[s]) as usize;
            let (pc, r) = std::mem::take(&mut pr).split_at_mut(len);
            pr = r;
            let nc: &mut [Uninit3] = if gradient {
                let (a, r) = std::mem::take(&mut nr).split_at_mut(len);
                nr = r;
                a
            } else {
                &mut []
            };
            let (ic, r) = std::mem::take(&mut ir).split_at_mut(toff[s + 1] - toff[s]);
            ir = r;
            let mut vjobs: Vec<(&mut [Uninit3], &[[f32; 3]])> = Vec::new();
            vjobs.extend(pc.chunks_mut(PIECE).zip(o.positions[fp..].chunks(PIECE)));
            if gradient {
                vjobs.extend(nc.chunks_mut(PIECE).zip(o.normals[fp..].chunks(PIECE)));
            }
            // Local id v → v < fp: the previous slab's last plane; else this slab's own.
            let (fp32, sh, own) = (
                fp as u32,
                shared[s] as u32,
                (voff[s] as u32).wrapping_sub(fp as u32),
            );
            rayon::join(
                || vjobs.into_par_iter().for_each(|(d, src)| copy_into(d, src)),
                || {
                    ic.par_chunks_mut(PIECE)
                        .zip(o.indices.par_chunks(PIECE))
                        .for_each(|(d, src)| remap_into(d, src, fp32, sh, own))
                },
            );
            scratch_give(Bufs {
                positions: o.positions,
                normals: o.normals,
                indices: o.indices,
            });
        }
    }
    // SAFETY: the windows tile the spare capacity `p0..nv` (positions, and normals with
    // gradient normals) and `i0..toff[n]` (indices): each window is exactly as long as the
    // part of its slab copied into it (its own vertices `first_plane..`, all its indices:
    // the lengths `voff`/`toff` were taken from those same buffers), so every element was
    // written by the copies above.
    unsafe {
        positions.set_len(nvu);
        if gradient {
            normals.set_len(nvu);
        }
        indices.set_len(toff[n]);
    }
    Ok(Mesh {
        positions,
        normals,
        indices,
        scalars: None,
    })
}

/// Slabs swept and handed in ([`hand_in`]), with the layers `k0..end` each holds.
#[derive(Default)]
struct Done {
    slabs: Vec<(usize, usize, SlabOut)>,
    /// A thread is copying a slab behind slab 0 (both then out of `slabs`).
    merging: bool,
    /// Slabs swept (a merged pair counts two).
    swept: usize,
    err: Option<IsoError>,
}

/// Hands in the slab `o` of the layers `k0..end`. Then, while `others()` (another thread still
/// sweeps) and no other thread is at it, as long as the slab from layer 0 and the slab right
/// after it are both in, copies the latter behind the former ([`absorb`]): the join's copy,
/// on this thread while the others sweep, instead of on all threads after them. (Two threads
/// copying at once run at about 1.25 times one thread's speed here, memory bound.)
fn hand_in(
    done: &Mutex<Done>,
    k0: usize,
    end: usize,
    o: SlabOut,
    others: &dyn Fn() -> bool,
    gradient: bool,
) {
    let lock = || done.lock().unwrap_or_else(|e| e.into_inner());
    let mut d = lock();
    d.slabs.push((k0, end, o));
    d.swept += 1;
    if d.merging {
        return;
    }
    while others() {
        let Some(i) = d.slabs.iter().position(|s| s.0 == 0) else {
            return;
        };
        let e0 = d.slabs[i].1;
        let Some(j) = d.slabs.iter().position(|s| s.0 == e0) else {
            return;
        };
        let (x, y) = (d.slabs.swap_remove(i.max(j)), d.slabs.swap_remove(i.min(j)));
        let ((_, _, mut a), (_, b_end, b)) = if x.0 == 0 { (x, y) } else { (y, x) };
        d.merging = true;
        drop(d);
        let r = absorb(&mut a, b, gradient);
        d = lock();
        d.merging = false;
        d.slabs.push((0, b_end, a));
        match r {
            Ok(bufs) => {
                drop(d);
                scratch_give(bufs);
                d = lock();
            }
            Err(e) => {
                d.err = Some(e);
                return;
            }
        }
    }
}

/// Copies slab `b`, the one right after `a` in z, behind `a`, as the join does but on this
/// thread: `b`'s own vertices (after its first plane, which is `a`'s last) and its indices,
/// its local ids made `a`'s; `a` then ends where `b` did and holds its counters. Returns
/// `b`'s buffers.
fn absorb(a: &mut SlabOut, b: SlabOut, gradient: bool) -> Result<Bufs, IsoError> {
    if b.first_plane != a.last_count {
        return Err(IsoError::Internal(format!(
            "slab after {} vertices: {} shared-plane vertices vs {}",
            a.positions.len(),
            b.first_plane,
            a.last_count
        )));
    }
    if gradient && (b.normals.len() != b.positions.len() || a.normals.len() != a.positions.len()) {
        return Err(IsoError::Internal(format!(
            "{} normals for {} vertices",
            b.normals.len(),
            b.positions.len()
        )));
    }
    let fp = b.first_plane as usize;
    let own = b.positions.len() - fp;
    let v0 = a.positions.len();
    if (v0 + own) as u64 > u32::MAX as u64 {
        return Err(IsoError::TooLarge((v0 + own) as u64));
    }
    let append = |dst: &mut Vec<[f32; 3]>, src: &[[f32; 3]]| {
        dst.reserve(src.len());
        let n = dst.len();
        copy_into(&mut dst.spare_capacity_mut()[..src.len()], src);
        // SAFETY: `copy_into` wrote the `src.len()` elements after `n`.
        unsafe { dst.set_len(n + src.len()) };
    };
    append(&mut a.positions, &b.positions[fp..]);
    if gradient {
        append(&mut a.normals, &b.normals[fp..]);
    }
    let (i0, ni) = (a.indices.len(), b.indices.len());
    a.indices.reserve(ni);
    let own_base = (v0 as u32).wrapping_sub(fp as u32);
    remap_into(
        &mut a.indices.spare_capacity_mut()[..ni],
        &b.indices,
        fp as u32,
        a.last_start,
        own_base,
    );
    // SAFETY: `remap_into` wrote the `ni` elements after `i0`.
    unsafe { a.indices.set_len(i0 + ni) };
    a.last_start = (v0 + (b.last_start as usize).saturating_sub(fp)) as u32;
    a.last_count = b.last_count;
    a.ties += b.ties - b.ties_first;
    a.cells_active += b.cells_active;
    a.cells_nonfinite += b.cells_nonfinite;
    a.cells_nonfinite_cut += b.cells_nonfinite_cut;
    a.ambiguous_faces += b.ambiguous_faces;
    a.voxels_read += b.voxels_read;
    Ok(Bufs {
        positions: b.positions,
        normals: b.normals,
        indices: b.indices,
    })
}

/// Copies `src` into the start of `dst` (`memcpy`: an element-wise loop over the 12-byte
/// elements compiled to two scalar moves each, and the join's copy ran at half the speed).
fn copy_into(dst: &mut [Uninit3], src: &[[f32; 3]]) {
    let n = src.len().min(dst.len());
    // SAFETY: `n` elements fit both slices; `MaybeUninit<[f32; 3]>` has the layout of
    // `[f32; 3]`; a `&mut` and a `&` slice never overlap.
    unsafe {
        std::ptr::copy_nonoverlapping(src.as_ptr(), dst.as_mut_ptr() as *mut [f32; 3], n);
    }
}

/// The join's index remap: a local id `v < fp` (the previous slab's last plane) becomes
/// `sh + v`, any other `v + own` (wrapping). Branch-free so that it vectorises, with AVX2
/// where the CPU has it (the select had compiled to a scalar load through a chosen pointer).
fn remap_into(dst: &mut [MaybeUninit<u32>], src: &[u32], fp: u32, sh: u32, own: u32) {
    #[inline(always)]
    fn body(dst: &mut [MaybeUninit<u32>], src: &[u32], fp: u32, sh: u32, own: u32) {
        for (d, &v) in dst.iter_mut().zip(src) {
            let m = ((v < fp) as u32).wrapping_neg();
            d.write(v.wrapping_add((sh & m) | (own & !m)));
        }
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(dst: &mut [MaybeUninit<u32>], src: &[u32], fp: u32, sh: u32, own: u32) {
            body(dst, src, fp, sh, own)
        }
        // SAFETY: AVX2 was detected at run time.
        return unsafe { avx2(dst, src, fp, sh, own) };
    }
    body(dst, src, fp, sh, own)
}

/// A slab's output buffers (empty; their capacity is what counts).
#[derive(Default)]
struct Bufs {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    indices: Vec<u32>,
}

impl Bufs {
    fn bytes(&self) -> usize {
        self.positions.capacity() * 12 + self.normals.capacity() * 12 + self.indices.capacity() * 4
    }
}

/// A slab splits off its upper half to an idle thread only with at least this many layers left
/// (a new slab costs its first plane's vertices again and a copy in the join). Two, not more:
/// in this VM one thread at times runs several times slower than the other, and with a floor
/// of 8 the fast thread then sat idle while the slow one finished its last 7 layers (traces
/// on Marschner–Lobb 512³, two threads: 30 ms of a 166 ms extraction; see the README).
const MIN_STEAL: usize = 2;

/// The layers `next..end` a slab has still to sweep. The slab claims them one by one; a thread
/// done with its own slab may take the upper half of what is left ([`Claim::split`]). Both
/// bounds live in one atomic word, so every layer goes to exactly one slab.
struct Claim {
    word: AtomicU64,
}

impl Claim {
    /// A slab of the layers `k0..end`; it owns `k0` from the start.
    fn new(k0: usize, end: usize) -> Claim {
        Claim {
            word: AtomicU64::new(Self::pack(k0 + 1, end.max(k0 + 1))),
        }
    }

    fn pack(next: usize, end: usize) -> u64 {
        (next as u64) << 32 | end as u64
    }

    fn unpack(w: u64) -> (usize, usize) {
        ((w >> 32) as usize, (w & 0xffff_ffff) as usize)
    }

    /// The next layer, or `None` once the range (perhaps shortened by a split) is done.
    fn take(&self) -> Option<usize> {
        let mut w = self.word.load(Ordering::Acquire);
        loop {
            let (next, end) = Self::unpack(w);
            if next >= end {
                return None;
            }
            let new = Self::pack(next + 1, end);
            match self
                .word
                .compare_exchange_weak(w, new, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => return Some(next),
                Err(cur) => w = cur,
            }
        }
    }

    /// Takes `mid..end`, the upper half of the layers not yet claimed, when at least `min`
    /// are left; the slab then ends at `mid`.
    fn split(&self, min: usize) -> Option<(usize, usize)> {
        self.cut(|next, end| (end - next >= min.max(2)).then(|| next + (end - next) / 2))
            .map(|(_, mid, end)| (mid, end))
    }

    /// Ends the slab at `mid = at(next, end)`, a layer of `next + 1..end` (`next..end` being
    /// the layers not yet claimed, as they stand when the cut is made), and returns
    /// `(next, mid, end)`: the layers `mid..end` are no longer this slab's. `None` when `at`
    /// gives no such layer.
    fn cut(&self, at: impl Fn(usize, usize) -> Option<usize>) -> Option<(usize, usize, usize)> {
        let mut w = self.word.load(Ordering::Acquire);
        loop {
            let (next, end) = Self::unpack(w);
            if next >= end {
                return None;
            }
            let mid = at(next, end).filter(|&m| next < m && m < end)?;
            let new = Self::pack(next, mid);
            match self
                .word
                .compare_exchange_weak(w, new, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => return Some((next, mid, end)),
                Err(cur) => w = cur,
            }
        }
    }

    /// The end of the range as it stands.
    fn end(&self) -> usize {
        Self::unpack(self.word.load(Ordering::Acquire)).1
    }

    /// Layers not yet claimed.
    fn left(&self) -> usize {
        let (next, end) = Self::unpack(self.word.load(Ordering::Acquire));
        end - next
    }
}

/// Most bytes of slab buffers kept between calls.
const SCRATCH_MAX: usize = 96 << 20;

/// Buffers of slabs already copied into an output mesh, kept for the later slabs of the next
/// extraction. A fresh buffer's pages are zeroed by the kernel as they are first written: on
/// MNI iso 170 with two threads (then two slabs per thread: three of four swept into their own
/// buffers, then copied), that zeroing was 11 % of the profile, twice the one-thread share (the
/// output's own pages); with the buffers kept it fell by half. Kept buffers stay resident (at
/// most [`SCRATCH_MAX`] bytes, given back by [`release_scratch`]); one-thread extractions never
/// use them.
static SCRATCH: std::sync::Mutex<Vec<Bufs>> = std::sync::Mutex::new(Vec::new());

/// The kept buffers that best fit a slab of about `verts` vertices: the smallest holding
/// them, else the largest (grown from there). A slab of a few layers given the buffers of a
/// whole slab would leave the next big slab a small one to grow (a copy into fresh memory).
fn scratch_take(verts: usize) -> Bufs {
    let mut pool = SCRATCH.lock().unwrap_or_else(|e| e.into_inner());
    let cap = |b: &Bufs| b.positions.capacity();
    let fit = (0..pool.len())
        .filter(|&i| cap(&pool[i]) >= verts)
        .min_by_key(|&i| cap(&pool[i]))
        .or_else(|| (0..pool.len()).max_by_key(|&i| cap(&pool[i])));
    fit.map(|i| pool.swap_remove(i)).unwrap_or_default()
}

fn scratch_give(mut b: Bufs) {
    b.positions.clear();
    b.normals.clear();
    b.indices.clear();
    let mut pool = SCRATCH.lock().unwrap_or_else(|e| e.into_inner());
    let kept: usize = pool.iter().map(Bufs::bytes).sum();
    if kept + b.bytes() <= SCRATCH_MAX {
        pool.push(b);
    }
}

/// Frees the slab buffers kept between extractions; returns how many bytes they held.
pub fn release_scratch() -> usize {
    let mut pool = SCRATCH.lock().unwrap_or_else(|e| e.into_inner());
    let kept = pool.iter().map(Bufs::bytes).sum();
    pool.clear();
    kept
}

/// Bytes of slab buffers kept between extractions now.
pub fn scratch_bytes() -> usize {
    let pool = SCRATCH.lock().unwrap_or_else(|e| e.into_inner());
    pool.iter().map(Bufs::bytes).sum()
}

/// Asks Linux to back the unused capacity of `v` (when it spans whole 2 MiB pages) with
/// transparent huge pages: the output is written once, front to back, and one fault per 2 MiB
/// instead of 512 (THP in `madvise` mode, this machine's and a common default; on MNI
/// iso 170, 22.4–22.9 ms against 24.2–26.0 without, one thread, same binary, alternated).
/// Only advice: contents and results do not change, and where it is refused nothing happens.
fn advise_huge<T>(v: &mut Vec<T>) {
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = v.as_mut_ptr() as usize + v.len() * std::mem::size_of::<T>();
        let end = v.as_mut_ptr() as usize + v.capacity() * std::mem::size_of::<T>();
        let (lo, hi) = (start.next_multiple_of(HUGE), end / HUGE * HUGE);
        if hi > lo {
            // SAFETY: `lo..hi` lies inside this Vec's allocation, past its initialised part;
            // MADV_HUGEPAGE changes how those pages are backed, never what they hold.
            unsafe {
                libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = v;
}

/// Adds a slab's counters to `stats` (tie vertices of a later slab's first plane are the
/// previous slab's).
fn add_slab_stats(stats: &mut IsoStats, o: &SlabOut, first: bool) {
    stats.cells_active += o.cells_active;
    stats.cells_nonfinite += o.cells_nonfinite;
    stats.cells_nonfinite_cut += o.cells_nonfinite_cut;
    stats.ambiguous_faces += o.ambiguous_faces;
    stats.voxels_read += o.voxels_read;
    stats.tie_vertices += o.ties - if first { 0 } else { o.ties_first };
}

/// Runs `f` with this thread's id-plane buffer (a few MiB, reused by the slabs and calls a
/// thread runs one after another: allocating and zeroing it per slab cost more than small
/// slabs' work). Buffers above 16 MiB are not kept after the call.
fn with_id_planes<R>(f: impl FnOnce(&mut Vec<u32>) -> R) -> R {
    use std::cell::RefCell;
    thread_local! {
        static IDS: RefCell<Vec<u32>> = const { RefCell::new(Vec::new()) };
    }
    let mut ids = IDS.with(|c| std::mem::take(&mut *c.borrow_mut()));
    let r = f(&mut ids);
    if ids.len() <= 4 << 20 {
        IDS.with(|c| *c.borrow_mut() = ids);
    }
    r
}

/// Estimates the work and the vertices of every cell layer from a sample of voxel rows
/// (every `ny/16`-th row, at most every 16th, classified with the sweep's own row
/// classifier, in parallel when `parallel`): the crossings along x in those rows, along y to
/// the next row and along z to plane `k+1`, scaled to the whole plane, plus a base cost per
/// layer (its classification). In a volume of at least `16 ·` [`SAMPLE_LAYER_STEP`] layers
/// only the middle layer of every group of that many (more in large volumes,
/// [`SAMPLE_BUDGET`]) is sampled and stands for its group: the sample then reads half the
/// planes (or fewer), and its cost is mostly first touches of cold memory, one per sampled row (on MNI, two threads, medians of 60 calls: 0.28–0.32 ms with every
/// layer sampled, 0.11–0.14 ms so). A surface thinner than a group may be missed; it then only
/// costs balance, never output.
///
/// The estimate splits the layers into slabs ([`LayerEstimate::split`]), sizes their buffers
/// (the sampled crossings scaled up), and sizes the parts split off later and how far a slab's
/// buffers grow ([`LayerEstimate::expect_more`]). Counting the y edges too, rather than
/// assuming them half the others, brought the estimate of a slab of Marschner–Lobb 512³ from
/// 18 % under its count to within a few percent (a short slab split off had been 2.6 times
/// under).
fn sample_layers<T: Voxel>(ctx: &Ctx<'_, T>, parallel: bool) -> LayerEstimate {
    use rayon::prelude::*;
    let g = ctx.geo;
    let ncz = g.nz - 1;
    // At least ~16 sampled rows per plane (small surfaces are not missed), at most every 16th.
    let row_step = (g.ny / 16).clamp(1, 16);
    let rows: Vec<usize> = (0..g.ny).step_by(row_step).collect();
    let nw = g.nw;
    let mut mask = vec![0u64; nw];
    set_range(&mut mask, 0, g.nx);
    let valid_x = {
        let mut m = vec![0u64; nw];
        set_range(&mut m, 0, g.nx - 1);
        m
    };
    let path = RowPath::detect::<T>();
    // The layers in groups of `lstep`, each group's middle layer sampled (its two planes).
    let lstep = if ncz >= 16 * SAMPLE_LAYER_STEP {
        let per_layer = 3 * rows.len() * g.nx * std::mem::size_of::<T>();
        SAMPLE_LAYER_STEP.max((ncz * per_layer).div_ceil(SAMPLE_BUDGET))
    } else {
        1
    };
    let sample = |q: usize| {
        let k = (q * lstep + lstep / 2).min(ncz - 1);
        // Row j of planes k and k+1, and row j+1 of plane k (its y edges).
        let mut a = vec![0u64; rows.len() * nw];
        let mut b = vec![0u64; rows.len() * nw];
        let mut up = vec![0u64; rows.len() * nw];
        let mut bad = vec![0u64; nw];
        // The sampled rows lie far apart: all are asked for at once, so that their cache
        // misses overlap instead of coming one after another (MNI iso 170, two threads,
        // medians of 30 samples in three rounds: 0.26–0.28 → 0.12–0.19 ms), when they fit
        // in a quarter of a typical L2 cache.
        if 2 * rows.len() * g.nx * std::mem::size_of::<T>() <= 256 << 10 {
            for &j in &rows {
                for p in [k, k + 1] {
                    prefetch_row(&ctx.vox[p * g.plane + j * g.nx..][..g.nx]);
                }
            }
        }
        for (q, &j) in rows.iter().enumerate() {
            let j1 = (j + 1).min(g.ny - 1);
            for (p, jj, out) in [(k, j, &mut a), (k + 1, j, &mut b), (k, j1, &mut up)] {
                let row = &ctx.vox[p * g.plane + jj * g.nx..][..g.nx];
                let o = &mut out[q * nw..(q + 1) * nw];
                classify_row(path, row, &mask, o, &mut bad, ctx.iso32);
            }
        }
        let mut c = 0u64;
        for q in 0..rows.len() {
            for w in 0..nw - 1 {
                let i = q * nw + w;
                let x = (a[i] ^ shr1(&a, i)) & valid_x[w];
                let y = (a[i] ^ up[i]) & mask[w];
                let z = (a[i] ^ b[i]) & mask[w];
                c += (x.count_ones() + y.count_ones() + z.count_ones()) as u64;
            }
        }
        c
    };
    // Not parallel for one thread: on the caller's thread, outside any pool.
    let groups = ncz.div_ceil(lstep);
    let sampled: Vec<u64> = if parallel {
        (0..groups).into_par_iter().map(sample).collect()
    } else {
        (0..groups).map(sample).collect()
    };
    // The sample counts the crossings of the x, y and z edges (marching cubes' vertices);
    // marching tetrahedra's diagonals add about twice as many again.
    let per_crossing = if ctx.scheme.mt {
        MT_VERTS_PER_CROSSING
    } else {
        1.0
    };
    let scale = (g.ny as f64 / rows.len() as f64).max(1.0) * per_crossing;
    let crossings: Vec<f64> = (0..ncz)
        .map(|k| sampled[k / lstep] as f64 * scale)
        .collect();
    LayerEstimate::new(&crossings).with_base((g.plane as f64 / 256.0).max(1.0))
}

/// Of each slab after slab 0, the share of its estimated work swept as its first part, which
/// the thread of slab 0 may copy behind slab 0 while the second part is swept.
const FIRST_PART: f64 = 0.85;

/// The copy of a vertex (its position, normal and about six indices) in the join, against its
/// sweep: 0.9 ms for 236 k vertices against 19 ms for 472 k on MNI iso 170, one thread.
const COPY_COST: f64 = 0.1;

/// Layers per sampled layer in [`sample_layers`] (volumes of at least 16 groups), or more
/// where the sampled rows would hold more than [`SAMPLE_BUDGET`] bytes.
const SAMPLE_LAYER_STEP: usize = 4;

/// Marching tetrahedra's vertices per crossing of an x, y or z edge (the ones
/// [`sample_layers`] counts): 3.01–3.09 on MNI iso 120 / 170 and Marschner–Lobb 512³, 2.4 on
/// the tests' blob (the diagonals' crossings depend on the surface's orientation). The
/// estimate had sized tetrahedra's buffers for a third of their vertices: they grew by copies
/// into fresh memory, and at two threads the other slab's outgrew what is kept between calls.
/// Marschner–Lobb 512³ (`voxflow bench isosurface`, three runs each, alternated): one thread
/// 219–229 → 135–136 ms, two 208–251 → 84–114 ms. The meshes do not change.
const MT_VERTS_PER_CROSSING: f64 = 3.0;

/// Most bytes of voxels [`sample_layers`] reads (more layers per sampled layer beyond it).
/// Its rows lie far apart, each a cache and TLB miss: on Marschner–Lobb 512³ (f32) every
/// fourth layer was 25 MB of rows, 4.4–4.9 ms of the second thread's time at two threads
/// (traced; the sample sizes the one-thread output too). With 4 MB (every 25th layer):
/// one thread 0.980, two 0.976 (alternated pairs, six pairs of servers started in turn; the
/// same meshes); 1 and 8 MB gave the same within the noise. MNI (0.4 MB) and the tests'
/// volumes keep every fourth layer; the 2× int16 MNI (27 MB, every 7th) 0.99 / 0.97–1.00.
const SAMPLE_BUDGET: usize = 4 << 20;

#[cfg(test)]
#[path = "mc_speed_tests.rs"]
mod speed_tests;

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
    /// `1 / (2·spacing)` for central differences.
    inv2h: [f32; 3],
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
            inv2h: f.spacing().map(|h| (0.5 / h) as f32),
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
    /// Classification threshold (`v ≥ iso32` is above): the isovalue with the tie rule applied.
    iso32: f32,
    /// The isovalue (rounded to f32) for interpolation and the face decider.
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
    /// Vertices `last_start..last_start + last_count` lie on the slab's last plane (shared
    /// with the slab after).
    last_start: u32,
    last_count: u32,
    /// Vertices whose edge ends at a voxel equal to the isovalue, and how many of them lie
    /// on the slab's first plane.
    ties: u64,
    ties_first: u64,
    cells_active: u64,
    cells_nonfinite: u64,
    cells_nonfinite_cut: u64,
    ambiguous_faces: u64,
    voxels_read: u64,
}

impl SlabOut {
    /// Nothing swept yet, into the given buffers (their capacity kept).
    fn new(b: Bufs) -> SlabOut {
        SlabOut {
            positions: b.positions,
            normals: b.normals,
            indices: b.indices,
            first_plane: 0,
            last_start: 0,
            last_count: 0,
            ties: 0,
            ties_first: 0,
            cells_active: 0,
            cells_nonfinite: 0,
            cells_nonfinite_cut: 0,
            ambiguous_faces: 0,
            voxels_read: 0,
        }
    }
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
    let mut i = lo;
    while i < hi {
        // Bits i..min(hi, end of i's word) in one word operation.
        let b = i & 63;
        let n = (64 - b).min(hi - i);
        let m = if n == 64 {
            !0u64
        } else {
            ((1u64 << n) - 1) << b
        };
        row[i >> 6] |= m;
        i += n;
    }
}

/// Per-slab sweep state.
struct Sweep {
    /// Bit rows of the two current planes (`ny · nw` words each) and their non-finite bits.
    bits: [Vec<u64>; 2],
    bad: [Vec<u64>; 2],
    has_bad: [bool; 2],
    /// Per plane slot and bit row: [`BELOW`] (no bit set), [`ABOVE`] (all `nx` bits set) or
    /// [`MIXED`]. Rows of uniform, equal kind have no crossing between them: the sweeps skip
    /// them without looking at their words (empty space costs a byte test per row).
    kind: [Vec<u8>; 2],
    /// Vertex ids: per plane `plane_dirs.len()` maps, then `layer_dirs.len()` layer maps.
    ids: Vec<u32>,
    /// Masks per row: voxels to classify (`v`), y-edge voxels (`u`), cells (`c`).
    mv: Vec<u64>,
    mu: Vec<u64>,
    mc: Vec<u64>,
    mask_kb: usize,
    out: SlabOut,
}

/// How many vertices a slab's buffers are first reserved for.
#[derive(Clone, Copy)]
enum Hint {
    Verts(usize),
    /// The estimate of the whole volume, once it is there (the slab whose buffers become the
    /// output mesh; it may start before the sample is taken).
    Whole,
}

/// Sweeps the cell layers from `k0` on, one by one as `claim` gives them (up to its end, which
/// a split may move down while the slab runs), into the slab's own buffers, reserved as `hint`
/// says. `est`, the sampled estimate (perhaps set only while the slab runs), sizes how far
/// the buffers grow.
fn run_slab<T: Voxel>(
    ctx: &Ctx<'_, T>,
    k0: usize,
    claim: &Claim,
    hint: Hint,
    est: &OnceLock<LayerEstimate>,
    ids: &mut Vec<u32>,
    bufs: Bufs,
) -> Result<SlabOut, IsoError> {
    let g = ctx.geo;
    let rows = g.ny * g.nw;
    let np = ctx.scheme.plane_dirs.len();
    let nl = ctx.scheme.layer_dirs.len();
    let mut s = Sweep {
        bits: [vec![0; rows], vec![0; rows]],
        bad: [vec![0; rows], vec![0; rows]],
        has_bad: [false; 2],
        kind: [vec![MIXED; g.ny], vec![MIXED; g.ny]],
        // Every id read was written in this slab first: a reused buffer needs no clearing.
        ids: {
            let n = (2 * np + nl) * g.plane;
            if ids.len() != n {
                ids.clear();
                ids.resize(n, 0);
            }
            std::mem::take(ids)
        },
        mv: vec![0; rows],
        mu: vec![0; rows],
        mc: vec![0; rows],
        mask_kb: usize::MAX,
        out: SlabOut::new(bufs),
    };
    // PASS 1 (per slab start): masks, classification and vertices of the first plane.
    build_masks(ctx, &mut s, k0 / SpanIndex::BLOCK);
    // Reserves for `verts` vertices and a quarter more.
    let reserve = |out: &mut SlabOut, verts: f64| {
        reserve_verts(out, verts as usize * 5 / 4 + 1024, ctx.gradient)
    };
    // With `Hint::Whole`, once the estimate is there (at the start, or at a later layer).
    let mut whole_pending = matches!(hint, Hint::Whole);
    let mut reserve_whole = |out: &mut SlabOut| {
        if let (true, Some(e)) = (whole_pending, est.get()) {
            reserve(out, e.total());
            whole_pending = false;
        }
    };
    match hint {
        Hint::Verts(v) => reserve(&mut s.out, v as f64),
        Hint::Whole => reserve_whole(&mut s.out),
    }
    let mut cur = 0usize; // slot of plane k
    classify_plane(ctx, &mut s, k0, cur);
    plane_vertices(ctx, &mut s, k0, cur);
    s.out.first_plane = s.out.positions.len() as u32;
    s.out.ties_first = s.out.ties;
    let mut k = k0;
    loop {
        if ctx.stop.load(Ordering::Relaxed) || (ctx.cancel)() {
            ctx.stop.store(true, Ordering::Relaxed);
            *ids = s.ids;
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
        reserve_whole(&mut s.out);
        let nxt = 1 - cur;
        let (v_before, i_before) = (s.out.positions.len(), s.out.indices.len());
        // PASS 1: classify plane k+1 into bit rows.
        classify_plane(ctx, &mut s, k + 1, nxt);
        // PASS 2: vertices on the edges between planes k and k+1, then on plane k+1 (the
        // slab's last plane if no layer follows: the range may end early, by a split).
        layer_vertices(ctx, &mut s, k, cur);
        s.out.last_start = s.out.positions.len() as u32;
        plane_vertices(ctx, &mut s, k + 1, nxt);
        s.out.last_count = s.out.positions.len() as u32 - s.out.last_start;
        // PASS 3: cells of layer k emit triangles.
        layer_cells(ctx, &mut s, k, cur);
        let last = (
            s.out.positions.len() - v_before,
            s.out.indices.len() - i_before,
        );
        let end = claim.end();
        let left = end.saturating_sub(k + 1);
        // The vertices expected in the layers left: the sampled estimate of those layers,
        // scaled by how the layers done compared with theirs; else the layers done
        // extrapolated.
        let expect = est
            .get()
            .and_then(|e| e.expect_more(k0, k + 1, end, s.out.positions.len()));
        reserve_ahead(&mut s.out, k + 1 - k0, left, expect, last.0, last.1);
        cur = nxt;
        match claim.take() {
            Some(n) => k = n,
            None => break,
        }
    }
    *ids = s.ids;
    Ok(s.out)
}

/// Reserves room for `verts` vertices and `2·verts` triangles (Euler), as a hint: where memory
/// is short, the buffers grow on demand instead. Reserved but unwritten pages cost no memory.
fn reserve_verts(out: &mut SlabOut, verts: usize, gradient: bool) {
    if verts > u32::MAX as usize {
        return; // too large for 32-bit ids anyway: the merge reports it
    }
    // An empty buffer too small is replaced, not grown: growing copies its old capacity.
    fn room<T>(v: &mut Vec<T>, n: usize) {
        if v.is_empty() && v.capacity() < n {
            *v = Vec::new();
        }
        let _ = v.try_reserve(n);
    }
    room(&mut out.positions, verts);
    if gradient {
        room(&mut out.normals, verts);
    }
    room(&mut out.indices, 6 * verts);
    advise_huge(&mut out.positions);
    advise_huge(&mut out.normals);
    advise_huge(&mut out.indices);
}

/// Grows the output buffers when the room left would not hold two more layers like the last
/// one (`last_v` vertices, `last_i` indices). To what: the vertices `expect`ed in the layers
/// left (from the sampled estimate, see [`LayerEstimate::expect_more`]), else the layers done
/// extrapolated over the `left` ones; +25%, and at least an eighth more than now (so that a
/// low estimate costs a few reallocations, never one per layer). A surface that ends before
/// the slab does (the empty top of a volume) extrapolated to twice or seven times the slab's
/// size, each growth a copy into fresh memory. A buffer reserved from an estimate is left
/// alone until it is nearly full.
fn reserve_ahead(
    out: &mut SlabOut,
    done: usize,
    left: usize,
    expect: Option<f64>,
    last_v: usize,
    last_i: usize,
) {
    if left == 0 || done == 0 {
        return;
    }
    let (vp, vi) = (out.positions.len(), out.indices.len());
    let more_v = match expect {
        Some(e) => e.max(0.0) as usize,
        None => vp * left / done,
    };
    let extra =
        |len: usize, more: usize, last: usize| (more * 5 / 4).max(len / 8).max(2 * last) + 1024;
    // (`try_reserve_exact`: only a hint; where memory is short the buffers grow on demand.
    // Exact: the amortised `try_reserve` would at least double them.)
    if out.positions.capacity() - vp < 2 * last_v {
        let add = extra(vp, more_v, last_v);
        let _ = out.positions.try_reserve_exact(add);
        if out.normals.len() == vp {
            let _ = out.normals.try_reserve_exact(add);
        }
    }
    if out.indices.capacity() - vi < 2 * last_i {
        // Indices grow with the vertices (about six per vertex on a closed surface).
        let more_i = if vp > 0 {
            (more_v as f64 * vi as f64 / vp as f64) as usize
        } else {
            0
        };
        let _ = out.indices.try_reserve_exact(extra(vi, more_i, last_i));
    }
}

/// Sampled vertex estimates of the cell layers (from [`sample_layers`]), as prefix sums:
/// `prefix[k]` is the estimate for the layers `0..k`; and the base cost of a layer (its
/// classification) in the same unit, for balancing work.
struct LayerEstimate {
    prefix: Vec<f64>,
    base: f64,
}

impl LayerEstimate {
    fn new(per_layer: &[f64]) -> LayerEstimate {
        let mut prefix = Vec::with_capacity(per_layer.len() + 1);
        let mut acc = 0.0;
        prefix.push(acc);
        for &v in per_layer {
            acc += v;
            prefix.push(acc);
        }
        LayerEstimate { prefix, base: 0.0 }
    }

    fn with_base(self, base: f64) -> LayerEstimate {
        LayerEstimate { base, ..self }
    }

    /// Estimated work of the layers `k0..k1`: their vertices and the base cost per layer.
    fn work(&self, k0: usize, k1: usize) -> f64 {
        let n = self.prefix.len() - 1;
        self.base * (k1.min(n).saturating_sub(k0)) as f64 + self.verts(k0, k1)
    }

    /// The first layer `c` of `lo + 1..hi` where the work of `lo..c` reaches `w`; `None` when
    /// `lo..hi` has fewer than two layers.
    fn cut_at(&self, lo: usize, hi: usize, w: f64) -> Option<usize> {
        let hi = hi.min(self.prefix.len() - 1);
        if hi < lo + 2 {
            return None;
        }
        let mut acc = 0.0;
        for k in lo..hi - 1 {
            acc += self.work(k, k + 1);
            if acc >= w {
                return Some(k + 1);
            }
        }
        Some(hi - 1)
    }

    /// Where slab 0 should end when the layers `next..end` it has not yet taken go to `n`
    /// slabs: at its share of their work, less the copy of the next slab's first part that
    /// its thread then does ([`hand_in`]; about [`COPY_COST`] of a vertex's sweep per vertex).
    fn first_cut(&self, next: usize, end: usize, n: usize) -> Option<usize> {
        let n = n.max(2) as f64;
        let copy = COPY_COST * FIRST_PART * self.verts(next, end) / n;
        let share = ((self.work(next, end) - copy) / n).max(0.0);
        self.cut_at(next, end, share)
    }

    /// Estimated vertices of the whole volume.
    fn total(&self) -> f64 {
        self.prefix.last().copied().unwrap_or(0.0)
    }

    /// Splits the layers `lo..hi` into `n` ranges (fewer only when there are fewer layers) of
    /// about equal estimated work, each a layer at least: boundaries at equal shares of the
    /// cumulative estimate (vertices plus the base cost per layer).
    fn split(&self, lo: usize, hi: usize, n: usize) -> Vec<(usize, usize)> {
        let hi = hi.min(self.prefix.len() - 1);
        if hi <= lo {
            return Vec::new();
        }
        let n = n.clamp(1, hi - lo);
        let total = self.work(lo, hi);
        let mut ranges = Vec::with_capacity(n);
        let (mut start, mut acc) = (lo, 0.0f64);
        for k in lo..hi {
            acc += self.work(k, k + 1);
            let s = ranges.len();
            let left_slabs = n - s - 1;
            // Close range s at its share of the total, leaving a layer for each range after it.
            if s + 1 < n
                && hi - (k + 1) >= left_slabs
                && (acc >= total * (s + 1) as f64 / n as f64 || hi - (k + 1) == left_slabs)
            {
                ranges.push((start, k + 1));
                start = k + 1;
            }
        }
        ranges.push((start, hi));
        ranges
    }

    /// Estimated vertices of the layers `k0..k1` (clamped to the volume).
    fn verts(&self, k0: usize, k1: usize) -> f64 {
        let n = self.prefix.len() - 1;
        let (a, b) = (k0.min(n), k1.min(n));
        if b > a {
            self.prefix[b] - self.prefix[a]
        } else {
            0.0
        }
    }

    /// Vertices to expect in the layers `done..end` of a slab that began at `k0` and has made
    /// `made` vertices so far: their estimate times the ratio made / estimated of the layers
    /// `k0..done` (at most 4). `None` when too little was estimated there to trust the ratio.
    fn expect_more(&self, k0: usize, done: usize, end: usize, made: usize) -> Option<f64> {
        let so_far = self.verts(k0, done);
        (so_far >= 1024.0).then(|| (made as f64 / so_far).min(4.0) * self.verts(done, end))
    }
}

/// Masks that keep every voxel, y edge and cell (no span index).
fn full_masks(g: &Geo, s: &mut Sweep) {
    let (nx, ny, nw) = (g.nx, g.ny, g.nw);
    for j in 0..ny {
        set_range(&mut s.mv[j * nw..(j + 1) * nw], 0, nx);
        if j + 1 < ny {
            set_range(&mut s.mu[j * nw..(j + 1) * nw], 0, nx);
            set_range(&mut s.mc[j * nw..(j + 1) * nw], 0, nx - 1);
        }
    }
}

fn build_masks<T: Voxel>(ctx: &Ctx<'_, T>, s: &mut Sweep, kb: usize) {
    let g = ctx.geo;
    let (nx, ny, nw) = (g.nx, g.ny, g.nw);
    let first = s.mask_kb == usize::MAX;
    s.mask_kb = kb;
    let Some(ix) = ctx.index else {
        if first {
            full_masks(g, s);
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
    // The gradient of plane k's vertices reads plane k+1 (classified next); pull it toward
    // the cache while this plane streams through.
    let prefetch = PREFETCH && ctx.gradient && k + 1 < g.nz;
    classify_plane_voxels(ctx, s, k, slot, prefetch);
}

fn classify_plane_voxels<T: Voxel>(
    ctx: &Ctx<'_, T>,
    s: &mut Sweep,
    k: usize,
    slot: usize,
    prefetch: bool,
) {
    let g = ctx.geo;
    let (nx, nw) = (g.nx, g.nw);
    let iso = ctx.iso32;
    let mut any_bad = false;
    let mut read = 0u64;
    let path = RowPath::detect::<T>();
    for j in 0..g.ny {
        let row = &ctx.vox[k * g.plane + j * nx..][..nx];
        if prefetch {
            prefetch_row(&ctx.vox[(k + 1) * g.plane + j * nx..][..nx]);
        }
        let mrow = &s.mv[j * nw..(j + 1) * nw];
        let brow = &mut s.bits[slot][j * nw..(j + 1) * nw];
        let bad = &mut s.bad[slot][j * nw..(j + 1) * nw];
        let (r, b) = classify_row(path, row, mrow, brow, bad, iso);
        read += r;
        any_bad |= b;
    }
    s.has_bad[slot] = any_bad;
    // Row kinds (over the whole row, stale words included: a uniform verdict then also holds
    // for the words the masks use, and a wrong "mixed" only costs the skip).
    for j in 0..g.ny {
        let brow = &s.bits[slot][j * nw..(j + 1) * nw - 1];
        let (mut any, mut all) = (0u64, true);
        for (w, &x) in brow.iter().enumerate() {
            let valid = (nx - 64 * w).min(64);
            let full = if valid == 64 {
                !0u64
            } else {
                (1u64 << valid) - 1
            };
            any |= x;
            all &= x == full;
        }
        s.kind[slot][j] = if any == 0 {
            BELOW
        } else if all {
            ABOVE
        } else {
            MIXED
        };
    }
    s.out.voxels_read += read;
}

/// Which row classifier runs (chosen once per plane: feature detection is not free).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
enum RowPath {
    /// Word by word, [`classify_word`] (SSE2 for f32 on x86_64, else scalar).
    Generic,
    /// f32 with AVX2.
    F32Avx2,
    /// u8, u16, i16 with AVX2: integer compares against `ceil(iso)`.
    IntAvx2,
}

impl RowPath {
    #[inline]
    fn detect<T: Voxel>() -> RowPath {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return if T::TYPE == VoxelType::F32 {
                RowPath::F32Avx2
            } else {
                RowPath::IntAvx2
            };
        }
        RowPath::Generic
    }
}

/// Classifies one voxel row (`v ≥ iso`) into the bit row `brow`, only the words `mrow` needs
/// (others are left as they are); for f32, non-finite voxels are flagged in `bad`.
/// Returns (voxels read, any non-finite). Every path gives the same bits on the words it
/// writes (a word may get more valid bits than the mask asks for: they are the true ones).
fn classify_row<T: Voxel>(
    path: RowPath,
    row: &[T],
    mrow: &[u64],
    brow: &mut [u64],
    bad: &mut [u64],
    iso: f32,
) -> (u64, bool) {
    match path {
        #[cfg(target_arch = "x86_64")]
        RowPath::F32Avx2 if T::TYPE == VoxelType::F32 => {
            // SAFETY: `T::TYPE == F32` and exactly one type (f32) has that tag, so the slice is
            // a `[f32]` of the same length; AVX2 was detected at run time (`RowPath::detect`).
            unsafe {
                let f: &[f32] = std::slice::from_raw_parts(row.as_ptr() as *const f32, row.len());
                classify_row_f32_avx2(f, mrow, brow, bad, iso)
            }
        }
        #[cfg(target_arch = "x86_64")]
        RowPath::IntAvx2 if T::TYPE != VoxelType::F32 => {
            // SAFETY: AVX2 was detected at run time (`RowPath::detect`); the kernel casts the
            // slice to the integer type named by `T::TYPE` (one type per tag).
            (
                unsafe { classify_row_int_avx2(row, mrow, brow, int_threshold::<T>(iso)) },
                false,
            )
        }
        _ => classify_row_generic(row, mrow, brow, bad, iso),
    }
}

/// The portable row classifier (the reference the SIMD paths are tested against).
fn classify_row_generic<T: Voxel>(
    row: &[T],
    mrow: &[u64],
    brow: &mut [u64],
    bad: &mut [u64],
    iso: f32,
) -> (u64, bool) {
    let nx = row.len();
    let nw = mrow.len();
    let check_bad = T::TYPE == VoxelType::F32;
    let (mut read, mut any_bad) = (0u64, false);
    for w in 0..nw - 1 {
        if mrow[w] == 0 {
            continue;
        }
        // Only the span of bits the masks need (the rest of the word is never used).
        let m = mrow[w];
        let (blo, bhi) = (m.trailing_zeros() as usize, 64 - m.leading_zeros() as usize);
        let lo = w * 64 + blo;
        let chunk = &row[lo..(w * 64 + bhi).min(nx)];
        read += chunk.len() as u64;
        let (bits, maybe_bad) = classify_word(chunk, iso);
        brow[w] = bits << blo;
        if check_bad {
            let b = if maybe_bad {
                nonfinite_word(chunk) << blo
            } else {
                0
            };
            bad[w] = b;
            any_bad |= b != 0;
        }
    }
    (read, any_bad)
}

/// For an integer voxel type: `v ≥ iso` (compared in f32, exact for u8/u16/i16) is
/// `v ≥ ceil(iso)`; `None` when no value of the type reaches `iso`, else the threshold clamped
/// to the type's range (a threshold at the minimum makes every voxel above).
fn int_threshold<T: Voxel>(iso: f32) -> Option<i32> {
    let (lo, hi) = match T::TYPE {
        VoxelType::U8 => (0.0, 255.0),
        VoxelType::U16 => (0.0, 65535.0),
        VoxelType::I16 => (-32768.0, 32767.0),
        VoxelType::F32 => return None,
    };
    let c = (iso as f64).ceil();
    // NaN never reaches here (the isovalue is checked finite); ±Inf clamps.
    if c > hi {
        None
    } else {
        Some(c.max(lo) as i32)
    }
}

/// [`classify_row`] for u8/u16/i16 with AVX2: 64 voxels per word by integer compares against
/// the threshold of [`int_threshold`] (`None`: nothing above). Whole words are classified (a
/// cache line or two per word); the last, partial word voxel by voxel. Returns voxels read.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn classify_row_int_avx2<T: Voxel>(
    row: &[T],
    mrow: &[u64],
    brow: &mut [u64],
    thr: Option<i32>,
) -> u64 {
    use std::arch::x86_64::*;
    let nx = row.len();
    let nw = mrow.len();
    let mut read = 0u64;
    let Some(t) = thr else {
        for w in 0..nw - 1 {
            if mrow[w] != 0 {
                brow[w] = 0;
            }
        }
        return 0;
    };
    let p0 = row.as_ptr() as *const u8;
    let full = nx / 64;
    let t8 = _mm256_set1_epi8(t as u8 as i8);
    let t16 = _mm256_set1_epi16(t as u16 as i16);
    for w in 0..nw - 1 {
        if mrow[w] == 0 {
            continue;
        }
        if w < full {
            read += 64;
            brow[w] = match T::TYPE {
                VoxelType::U8 => {
                    let p = p0.add(w * 64) as *const __m256i;
                    let (a, b) = (_mm256_loadu_si256(p), _mm256_loadu_si256(p.add(1)));
                    // a ≥ t ⇔ max(a, t) = a (unsigned bytes).
                    let ga = _mm256_cmpeq_epi8(_mm256_max_epu8(a, t8), a);
                    let gb = _mm256_cmpeq_epi8(_mm256_max_epu8(b, t8), b);
                    (_mm256_movemask_epi8(ga) as u32 as u64)
                        | (_mm256_movemask_epi8(gb) as u32 as u64) << 32
                }
                _ => {
                    let p = p0.add(w * 128) as *const __m256i;
                    let signed = T::TYPE == VoxelType::I16;
                    let mut bits = 0u64;
                    for h in 0..2 {
                        let a = _mm256_loadu_si256(p.add(2 * h));
                        let b = _mm256_loadu_si256(p.add(2 * h + 1));
                        let (ga, gb) = if signed {
                            (
                                _mm256_cmpeq_epi16(_mm256_max_epi16(a, t16), a),
                                _mm256_cmpeq_epi16(_mm256_max_epi16(b, t16), b),
                            )
                        } else {
                            (
                                _mm256_cmpeq_epi16(_mm256_max_epu16(a, t16), a),
                                _mm256_cmpeq_epi16(_mm256_max_epu16(b, t16), b),
                            )
                        };
                        // 0 / −1 words to bytes; packs interleaves 128-bit lanes: undo it.
                        let pk =
                            _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packs_epi16(ga, gb));
                        bits |= (_mm256_movemask_epi8(pk) as u32 as u64) << (32 * h);
                    }
                    bits
                }
            };
        } else {
            let chunk = &row[w * 64..nx];
            read += chunk.len() as u64;
            let mut bits = 0u64;
            for (b, x) in chunk.iter().enumerate() {
                bits |= ((x.to_f64() >= t as f64) as u64) << b;
            }
            brow[w] = bits;
        }
    }
    read
}

/// [`classify_plane`]'s row loop for f32 voxels with AVX2 (same bits as the SSE2/scalar
/// path: `v >= iso` ordered, NaN below; non-finite voxels flagged in `bad`).
/// Returns (voxels read, any non-finite).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn classify_row_f32_avx2(
    row: &[f32],
    mrow: &[u64],
    brow: &mut [u64],
    bad: &mut [u64],
    iso: f32,
) -> (u64, bool) {
    use std::arch::x86_64::*;
    let nx = row.len();
    let nw = mrow.len();
    let mut read = 0u64;
    let mut any_bad = false;
    let t = _mm256_set1_ps(iso);
    let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
    let inf = _mm256_set1_ps(f32::INFINITY);
    for w in 0..nw - 1 {
        let m = mrow[w];
        if m == 0 {
            continue;
        }
        let (blo, bhi) = (m.trailing_zeros() as usize, 64 - m.leading_zeros() as usize);
        let lo = w * 64 + blo;
        let chunk = &row[lo..(w * 64 + bhi).min(nx)];
        read += chunk.len() as u64;
        let (bits, maybe_bad) = if chunk.len() == 64 {
            let p = chunk.as_ptr();
            let mut bits = 0u64;
            let mut nf = _mm256_setzero_ps();
            for q in 0..8 {
                let v = _mm256_loadu_ps(p.add(8 * q));
                bits |= (_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(v, t)) as u32 as u64)
                    << (8 * q);
                // !(|v| < inf): NaN or ±Inf.
                nf = _mm256_or_ps(nf, _mm256_cmp_ps::<_CMP_NLT_UQ>(_mm256_and_ps(v, abs), inf));
            }
            (bits, _mm256_movemask_ps(nf) != 0)
        } else {
            let mut bits = 0u64;
            for (b, x) in chunk.iter().enumerate() {
                bits |= ((*x >= iso) as u64) << b;
            }
            (bits, true)
        };
        brow[w] = bits << blo;
        let b = if maybe_bad {
            nonfinite_word(chunk) << blo
        } else {
            0
        };
        bad[w] = b;
        any_bad |= b != 0;
    }
    (read, any_bad)
}

/// Row kinds of [`Sweep::kind`].
const BELOW: u8 = 0;
const ABOVE: u8 = 1;
const MIXED: u8 = 2;

/// Whether two bit rows of the given kinds cannot have a crossing between them.
#[inline(always)]
fn same_uniform(a: u8, b: u8) -> bool {
    a == b && a != MIXED
}

/// Prefetching the next plane while classifying this one: the gradients of this layer's
/// vertices read it before it is classified. Measured ~5–7% faster on the 2-core test VM.
const PREFETCH: bool = true;

/// Software prefetch of a row into L2 (a hint; no effect on results).
#[inline(always)]
fn prefetch_row<T>(row: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T1};
        let bytes = std::mem::size_of_val(row);
        let p = row.as_ptr() as *const i8;
        let mut off = 0;
        while off < bytes {
            // SAFETY: prefetch is a hint and never faults; the address is inside `row`.
            unsafe { _mm_prefetch::<_MM_HINT_T1>(p.add(off)) };
            off += 64;
        }
    }
}

/// Above-bits of up to 64 voxels, and whether any of them may be non-finite (always `true`
/// on the generic path for f32, which then checks exactly).
#[inline(always)]
fn classify_word<T: Voxel>(chunk: &[T], iso: f32) -> (u64, bool) {
    #[cfg(target_arch = "x86_64")]
    if T::TYPE == VoxelType::F32 && chunk.len() == 64 {
        // SAFETY: `T::TYPE == F32` and exactly one type (f32) has that tag, so the slice is a
        // `[f32]` of the same length.
        let f: &[f32] = unsafe { std::slice::from_raw_parts(chunk.as_ptr() as *const f32, 64) };
        return classify64_sse2(f, iso);
    }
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
    (bits, T::TYPE == VoxelType::F32)
}

/// 64 compares `v >= iso` packed into a word, 4 lanes at a time (SSE2 is baseline on x86_64).
/// NaN compares false (below), as in the scalar path.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn classify64_sse2(f: &[f32], iso: f32) -> (u64, bool) {
    use std::arch::x86_64::*;
    let f = &f[..64];
    let mut bits = 0u64;
    // SAFETY: SSE2 is part of the x86_64 baseline; loads are unaligned and within `f[..64]`.
    unsafe {
        let t = _mm_set1_ps(iso);
        let abs = _mm_castsi128_ps(_mm_set1_epi32(0x7fff_ffff));
        let inf = _mm_set1_ps(f32::INFINITY);
        let mut bad = _mm_setzero_ps();
        for q in 0..16 {
            let v = _mm_loadu_ps(f.as_ptr().add(4 * q));
            let m = _mm_movemask_ps(_mm_cmpge_ps(v, t)) as u64;
            bits |= m << (4 * q);
            // !(|v| < inf): NaN or ±Inf.
            bad = _mm_or_ps(bad, _mm_cmpnlt_ps(_mm_and_ps(v, abs), inf));
        }
        (bits, _mm_movemask_ps(bad) != 0)
    }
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
        (
            false,
            scheme
                .layer_dirs
                .iter()
                .position(|&d| d == dir)
                .unwrap_or(0),
        )
    }
}

/// How far (in edge lengths) a vertex is kept from the ends of its edge: `2⁻¹⁰`, exact in
/// binary, `< 10⁻³`. Vertices of an end voxel equal to the isovalue would all land on that
/// voxel (and those of one within `δ` of it would round onto it in f32); kept this far along
/// their own edges they stay distinct and their triangles keep an area of order `δ²`.
pub const EDGE_MARGIN: f64 = 1.0 / 1024.0;

/// Creates the vertices on the edges along `dir` from the voxels `(w·64 + b, j, k)` for the
/// set bits `b` of `word`, storing their local ids at `ids[off + i]`. Dispatches once per word
/// to a copy of the loop compiled for that direction (its offsets and the one coordinate that
/// moves along the edge known at compile time).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn word_vertices<T: Voxel>(
    ctx: &Ctx<'_, T>,
    out: &mut SlabOut,
    ids: &mut [u32],
    off: usize,
    word: u64,
    w: usize,
    j: usize,
    k: usize,
    dir: u8,
) {
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn each<T: Voxel, const DIR: u8>(
        ctx: &Ctx<'_, T>,
        out: &mut SlabOut,
        ids: &mut [u32],
        off: usize,
        word: u64,
        w: usize,
        j: usize,
        k: usize,
    ) {
        // A plain loop: through `for_bits` the body was at times left out of line, a call per
        // vertex.
        let mut bits = word;
        while bits != 0 {
            let i = w * 64 + bits.trailing_zeros() as usize;
            bits &= bits - 1;
            ids[off + i] = make_vertex::<T, DIR>(ctx, out, i, j, k);
        }
    }
    match dir {
        1 => each::<T, 1>(ctx, out, ids, off, word, w, j, k),
        2 => each::<T, 2>(ctx, out, ids, off, word, w, j, k),
        3 => each::<T, 3>(ctx, out, ids, off, word, w, j, k),
        4 => each::<T, 4>(ctx, out, ids, off, word, w, j, k),
        5 => each::<T, 5>(ctx, out, ids, off, word, w, j, k),
        6 => each::<T, 6>(ctx, out, ids, off, word, w, j, k),
        _ => each::<T, 7>(ctx, out, ids, off, word, w, j, k),
    }
}

/// Creates the vertex on the edge from voxel `(i, j, k)` along `DIR` (bit 0: +x, bit 1: +y,
/// bit 2: +z), returns its local id.
#[inline(always)]
fn make_vertex<T: Voxel, const DIR: u8>(
    ctx: &Ctx<'_, T>,
    out: &mut SlabOut,
    i: usize,
    j: usize,
    k: usize,
) -> u32 {
    let g = ctx.geo;
    let (dx, dy, dz) = (
        (DIR & 1) as usize,
        (DIR >> 1 & 1) as usize,
        (DIR >> 2 & 1) as usize,
    );
    let step = dx + dy * g.nx + dz * g.plane;
    let ia = i + g.nx * (j + g.ny * k);
    // Interior edge (both ends have all six neighbours): one slice, one bounds check, for the
    // two values and the twelve gradient reads; no call, so nothing is spilled.
    if ctx.gradient
        && i > 0
        && j > 0
        && k > 0
        && i + dx + 1 < g.nx
        && j + dy + 1 < g.ny
        && k + dz + 1 < g.nz
    {
        let (sy, sz) = (g.nx, g.plane);
        let v = &ctx.vox[ia - sz..=ia + step + sz];
        let (a, b) = (sz, sz + step);
        let fa = v[a].to_f64();
        let fb = v[b].to_f64();
        let t = vertex_t(ctx, out, fa, fb);
        let id = push_position(ctx, out, i, j, k, dx, dy, dz, t);
        let tt = t as f32;
        let d = |p: usize, o: usize| v[p + o].diff_f32(v[p - o]);
        // Central differences at both ends, interpolated, then scaled per axis.
        let lerp = |o: usize| {
            let ga = d(a, o);
            ga + tt * (d(b, o) - ga)
        };
        let n = [
            lerp(1) * g.inv2h[0],
            lerp(sy) * g.inv2h[1],
            lerp(sz) * g.inv2h[2],
        ];
        let l2 = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
        if l2 > 0.0 && l2.is_finite() {
            let r = inv_sqrt(l2);
            out.normals.push([n[0] * r, n[1] * r, n[2] * r]);
        } else {
            out.normals.push(edge_normal(g, fa, fb, dx, dy, dz));
        }
        return id;
    }
    if !ctx.gradient {
        let fa = ctx.vox[ia].to_f64();
        let fb = ctx.vox[ia + step].to_f64();
        let t = vertex_t(ctx, out, fa, fb);
        return push_position(ctx, out, i, j, k, dx, dy, dz, t);
    }
    make_vertex_border(ctx, out, i, j, k, dx, dy, dz, ia, ia + step)
}

/// `1/√x` for `x > 0`: on x86_64 the SSE estimate (relative error ≤ 1.5·2⁻¹²) and one Newton
/// step (≤ 2·10⁻⁷, about two f32 ulps), 4 + 12 cycles of latency instead of a square root and a
/// division in series (about 25), on the critical path of every vertex; exact elsewhere and
/// outside `[10⁻³⁰, 10³⁰]`.
#[inline(always)]
fn inv_sqrt(x: f32) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if x > 1e-30 && x < 1e30 {
        use std::arch::x86_64::{_mm_cvtss_f32, _mm_rsqrt_ss, _mm_set_ss};
        // SAFETY: SSE is part of the x86_64 baseline; the intrinsics only touch registers.
        let y = unsafe { _mm_cvtss_f32(_mm_rsqrt_ss(_mm_set_ss(x))) };
        return y * (1.5 - 0.5 * x * y * y);
    }
    1.0 / x.sqrt()
}

/// The edge parameter of the crossing, kept [`EDGE_MARGIN`] from the ends; counts ties.
#[inline(always)]
fn vertex_t<T: Voxel>(ctx: &Ctx<'_, T>, out: &mut SlabOut, fa: f64, fb: f64) -> f64 {
    // Same value for `f` and `−f` (numerator and denominator both change sign).
    let t = (ctx.iso64 - fa) / (fb - fa);
    out.ties += (fa == ctx.iso64 || fb == ctx.iso64) as u64;
    t.clamp(EDGE_MARGIN, 1.0 - EDGE_MARGIN)
}

/// Pushes the position at parameter `t` along the edge; returns its local id.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn push_position<T: Voxel>(
    ctx: &Ctx<'_, T>,
    out: &mut SlabOut,
    i: usize,
    j: usize,
    k: usize,
    dx: usize,
    dy: usize,
    dz: usize,
    t: f64,
) -> u32 {
    let g = ctx.geo;
    let id = out.positions.len() as u32;
    // `t` is finite, so `c + t·0` would be `c`: the branches, constant per direction, say so.
    let at = |c: usize, d: usize| if d == 1 { c as f64 + t } else { c as f64 };
    let idx = [at(i, dx), at(j, dy), at(k, dz)];
    out.positions.push([
        (g.origin[0] + idx[0] * g.spacing[0]) as f32,
        (g.origin[1] + idx[1] * g.spacing[1]) as f32,
        (g.origin[2] + idx[2] * g.spacing[2]) as f32,
    ]);
    id
}

/// Normal where the gradient is flat or non-finite: the edge direction toward "above".
#[cold]
fn edge_normal(g: &Geo, fa: f64, fb: f64, dx: usize, dy: usize, dz: usize) -> [f32; 3] {
    let sgn = if fb >= fa { 1.0 } else { -1.0 };
    let e = [
        dx as f64 / g.spacing[0],
        dy as f64 / g.spacing[1],
        dz as f64 / g.spacing[2],
    ];
    let le = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    [
        (sgn * e[0] / le) as f32,
        (sgn * e[1] / le) as f32,
        (sgn * e[2] / le) as f32,
    ]
}

/// [`make_vertex`] with gradient normals for edges at the volume's border.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn make_vertex_border<T: Voxel>(
    ctx: &Ctx<'_, T>,
    out: &mut SlabOut,
    i: usize,
    j: usize,
    k: usize,
    dx: usize,
    dy: usize,
    dz: usize,
    ia: usize,
    ib: usize,
) -> u32 {
    let g = ctx.geo;
    let fa = ctx.vox[ia].to_f64();
    let fb = ctx.vox[ib].to_f64();
    let t = vertex_t(ctx, out, fa, fb);
    let id = push_position(ctx, out, i, j, k, dx, dy, dz, t);
    if ctx.gradient {
        let ga = grad(ctx, i, j, k);
        let gb = grad(ctx, i + dx, j + dy, k + dz);
        let tt = t as f32;
        let n = [
            ga[0] + tt * (gb[0] - ga[0]),
            ga[1] + tt * (gb[1] - ga[1]),
            ga[2] + tt * (gb[2] - ga[2]),
        ];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if l > 0.0 && l.is_finite() {
            out.normals.push([n[0] / l, n[1] / l, n[2] / l]);
        } else {
            out.normals.push(edge_normal(g, fa, fb, dx, dy, dz));
        }
    }
    id
}

/// Central-difference gradient per world unit (one-sided at the border).
#[inline(always)]
fn grad<T: Voxel>(ctx: &Ctx<'_, T>, i: usize, j: usize, k: usize) -> [f32; 3] {
    let g = ctx.geo;
    if i > 0 && j > 0 && k > 0 && i + 1 < g.nx && j + 1 < g.ny && k + 1 < g.nz {
        let q = i + g.nx * (j + g.ny * k);
        let (sy, sz) = (g.nx, g.plane);
        // One bounds check for the 6 reads (all lie in `q − sz ..= q + sz`).
        let v = &ctx.vox[q - sz..=q + sz];
        let c = sz;
        return [
            (v[c + 1].to_f32() - v[c - 1].to_f32()) * g.inv2h[0],
            (v[c + sy].to_f32() - v[c - sy].to_f32()) * g.inv2h[1],
            (v[c + sz].to_f32() - v[c - sz].to_f32()) * g.inv2h[2],
        ];
    }
    grad_border(ctx, i, j, k)
}

#[inline(never)]
fn grad_border<T: Voxel>(ctx: &Ctx<'_, T>, i: usize, j: usize, k: usize) -> [f32; 3] {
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

/// Vertices on the in-plane edges of plane `k` (slot `slot`), in scanline order.
fn plane_vertices<T: Voxel>(ctx: &Ctx<'_, T>, s: &mut Sweep, k: usize, slot: usize) {
    let g = ctx.geo;
    let (nx, ny, nw, plane) = (g.nx, g.ny, g.nw, g.plane);
    let np = ctx.scheme.plane_dirs.len();
    let base = slot * np * plane;
    let bits = &s.bits[slot];
    let bad = &s.bad[slot];
    let hb = s.has_bad[slot];
    let kind = &s.kind[slot];
    for j in 0..ny {
        let r = j * nw;
        let r1 = (j + 1).min(ny - 1) * nw;
        for (p, &dir) in ctx.scheme.plane_dirs.iter().enumerate() {
            if dir != 1 && j + 1 >= ny {
                continue;
            }
            // Uniform rows: no crossing along x, nor toward an equal uniform next row.
            if same_uniform(kind[j], kind[if dir == 1 { j } else { j + 1 }]) {
                continue;
            }
            let off = base + p * plane + j * nx;
            for w in 0..nw - 1 {
                let (cross, m) = match dir {
                    1 => (
                        bits[r + w] ^ shr1(bits, r + w),
                        s.mv[r + w] & shr1(&s.mv, r + w),
                    ),
                    2 => (bits[r + w] ^ bits[r1 + w], s.mu[r + w]),
                    _ => (
                        bits[r + w] ^ shr1(bits, r1 + w),
                        s.mu[r + w] & shr1(&s.mu, r + w),
                    ),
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
                word_vertices(ctx, &mut s.out, &mut s.ids, off, word, w, j, k, dir);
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
            if same_uniform(
                s.kind[cur][j],
                s.kind[1 - cur][if dir & 2 != 0 { j + 1 } else { j }],
            ) {
                continue;
            }
            let off = base + p * plane + j * nx;
            for w in 0..nw - 1 {
                let (cross, m) = match dir {
                    4 => (b0[r + w] ^ b1[r + w], s.mv[r + w]),
                    5 => (
                        b0[r + w] ^ shr1(b1, r + w),
                        s.mv[r + w] & shr1(&s.mv, r + w),
                    ),
                    6 => (b0[r + w] ^ b1[r1 + w], s.mu[r + w]),
                    _ => (
                        b0[r + w] ^ shr1(b1, r1 + w),
                        s.mu[r + w] & shr1(&s.mu, r + w),
                    ),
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
                word_vertices(ctx, &mut s.out, &mut s.ids, off, word, w, j, k, dir);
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
    let coff: [usize; 8] =
        std::array::from_fn(|c| (c & 1) + ((c >> 1) & 1) * nx + ((c >> 2) & 1) * plane);
    let out = &mut s.out;
    let ids = &s.ids;
    let (k0, k1) = (&s.kind[cur], &s.kind[1 - cur]);
    for j in 0..ny - 1 {
        let (r, r1) = (j * nw, (j + 1) * nw);
        // Four equal uniform rows: no active cell (with non-finite voxels, still visit them so
        // that their cells are counted).
        if !hb
            && same_uniform(k0[j], k0[j + 1])
            && same_uniform(k0[j], k1[j])
            && same_uniform(k0[j], k1[j + 1])
        {
            continue;
        }
        for w in 0..nw - 1 {
            let m = s.mc[r + w];
            if m == 0 {
                continue;
            }
            let (a, b, c, d) = (b0[r + w], b0[r1 + w], b1[r + w], b1[r1 + w]);
            let (a1, bb1, c1, dd1) = (
                shr1(b0, r + w),
                shr1(b0, r1 + w),
                shr1(b1, r + w),
                shr1(b1, r1 + w),
            );
            let or = a | b | c | d | a1 | bb1 | c1 | dd1;
            let and = a & b & c & d & a1 & bb1 & c1 & dd1;
            let mut active = or & !and & m;
            if hb {
                // The corners' non-finite bits, in the order of their classification bits.
                let nf = [
                    d0[r + w],
                    d0[r1 + w],
                    d1[r + w],
                    d1[r1 + w],
                    shr1(d0, r + w),
                    shr1(d0, r1 + w),
                    shr1(d1, r + w),
                    shr1(d1, r1 + w),
                ];
                let bad = nf.iter().fold(0, |x, y| x | y) & m;
                out.cells_nonfinite += bad.count_ones() as u64;
                if bad != 0 {
                    // Skipped cells whose finite corners are on both sides: the surface
                    // passes through them, so it has a hole there.
                    let cls = [a, b, c, d, a1, bb1, c1, dd1];
                    let (mut above, mut below) = (0u64, 0u64);
                    for (k, n) in cls.iter().zip(nf) {
                        above |= k & !n;
                        below |= !k & !n;
                    }
                    out.cells_nonfinite_cut += (above & below & bad).count_ones() as u64;
                }
                active &= !bad;
            }
            out.cells_active += active.count_ones() as u64;
            if active == 0 {
                continue;
            }
            // The word's triangles are written into reserved room, then the length set once:
            // no capacity check per index.
            let (positions, normals, indices, ambiguous) = (
                &mut out.positions,
                &mut out.normals,
                &mut out.indices,
                &mut out.ambiguous_faces,
            );
            let len0 = indices.len();
            indices.reserve(active.count_ones() as usize * MAX_CELL_INDICES);
            let dst = &mut indices.spare_capacity_mut()[..];
            let mut n = 0usize;
            // A plain loop (not `for_bits`' closure): the body stays inline.
            let mut bits = active;
            while bits != 0 {
                let i = w * 64 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                // Corner c = x + 2y + 4z: bit i of the rows and of their shifted copies.
                let sh = i & 63;
                let config = ((a >> sh & 1)
                    | (a1 >> sh & 1) << 1
                    | (b >> sh & 1) << 2
                    | (bb1 >> sh & 1) << 3
                    | (c >> sh & 1) << 4
                    | (c1 >> sh & 1) << 5
                    | (d >> sh & 1) << 6
                    | (dd1 >> sh & 1) << 7) as usize;
                debug_assert_eq!(
                    config as u64,
                    bits2(&b0[r..], i)
                        | bits2(&b0[r1..], i) << 2
                        | bits2(&b1[r..], i) << 4
                        | bits2(&b1[r1..], i) << 6
                );
                let ci = j * nx + i;
                if !sc.mt {
                    let e = &mct.simple[config];
                    let len = e[0] as usize;
                    if len != SIMPLE_NONE as usize {
                        // Unambiguous, no centroid: the common case, from one cache line.
                        // Six ids (two triangles, most cells' count) are written whatever
                        // the count, all fifteen only for cells of more: no loop to leave
                        // at a count that changes from cell to cell, a branch mispredicted
                        // at many cells (MNI, one thread, alternated: 0.963 of the time at
                        // iso 170, 0.978 at 120; nine first instead of six: the same). The
                        // padding's edge 0 is a real edge of the cell; what lies past the
                        // count is overwritten by the next cell, or left past the length set
                        // below, in room reserved (`MAX_CELL_INDICES` per cell).
                        let at = |q: usize| ids[ebase[e[1 + q] as usize] + ci];
                        let (first, rest) = dst[n..n + SIMPLE_MAX_IDS].split_at_mut(6);
                        for (q, d) in first.iter_mut().enumerate() {
                            d.write(at(q));
                        }
                        if len > 6 {
                            for (q, d) in rest.iter_mut().enumerate() {
                                d.write(at(6 + q));
                            }
                        }
                        n += len;
                        continue;
                    }
                }
                let mut cid = 0u32;
                let tris = if sc.mt {
                    mtt.tris(config)
                } else {
                    let amb = mct.ambiguous[config];
                    let mut dec = 0usize;
                    if amb != 0 {
                        let v0 = k * plane + ci;
                        let gv: [f64; 8] =
                            std::array::from_fn(|q| ctx.vox[v0 + coff[q]].to_f64() - ctx.iso64);
                        for f in 0..6 {
                            if amb >> f & 1 == 1 {
                                let fc = face_corners(f);
                                let dd = gv[fc[0] as usize] * gv[fc[3] as usize]
                                    - gv[fc[1] as usize] * gv[fc[2] as usize];
                                if dd >= 0.0 {
                                    dec |= 1 << f;
                                }
                                *ambiguous += 1;
                            }
                        }
                    }
                    let entry = config * 64 + dec;
                    let cm = mct.centroid[entry];
                    let tris = mct.table.tris(entry);
                    if cm != 0 {
                        let v0 = k * plane + ci;
                        let gv: [f64; 8] =
                            std::array::from_fn(|q| ctx.vox[v0 + coff[q]].to_f64() - ctx.iso64);
                        let cell = CentroidCell {
                            lo: std::array::from_fn(|a| {
                                g.origin[a] + [i, j, k][a] as f64 * g.spacing[a]
                            }),
                            h: g.spacing,
                            f: gv,
                        };
                        cid = centroid_vertex(
                            positions,
                            normals,
                            ids,
                            &ebase,
                            ci,
                            cm,
                            ctx.gradient,
                            &cell,
                            tris,
                        );
                    }
                    tris
                };
                for &e in tris {
                    dst[n].write(if e == CENTROID {
                        cid
                    } else {
                        ids[ebase[e as usize] + ci]
                    });
                    n += 1;
                }
            }
            // SAFETY: `dst[0..n]`, the first `n` elements of the spare capacity, were written:
            // one per step of `n` for a table cell, and by a simple cell all of the `len` it
            // adds to `n` (six, or `SIMPLE_MAX_IDS` when `len > 6`; a simple entry holds at
            // most that many ids, `McTables::simple`). A write past the end would have panicked on the bounds
            // check.
            unsafe { indices.set_len(len0 + n) };
        }
    }
}

/// Most indices one cell emits (MC with a centroid: 12 triangles; MT: 6 tetrahedra of 2).
const MAX_CELL_INDICES: usize = 36;
/// Most ids a simple cell writes (`McTables::simple` holds at most this many; see
/// `layer_cells`), into its cell's room.
const SIMPLE_MAX_IDS: usize = 15;
const _: () = assert!(SIMPLE_MAX_IDS <= MAX_CELL_INDICES);

/// A cell whose loop gets a centroid vertex: its low corner and spacing (world units) and
/// its corner values minus the isovalue (corner `c = x + 2y + 4z`).
struct CentroidCell {
    lo: [f64; 3],
    h: [f64; 3],
    f: [f64; 8],
}

impl CentroidCell {
    /// The trilinear interpolant at cell coordinates `u` (in `[0, 1]³`) and its gradient per
    /// world unit.
    fn eval(&self, u: [f64; 3]) -> (f64, [f64; 3]) {
        let (mut v, mut d) = (0.0, [0.0; 3]);
        for (c, &fc) in self.f.iter().enumerate() {
            let bit = |a: usize| (c >> a) & 1 == 1;
            let w: [f64; 3] = std::array::from_fn(|a| if bit(a) { u[a] } else { 1.0 - u[a] });
            let dw: [f64; 3] = std::array::from_fn(|a| if bit(a) { 1.0 } else { -1.0 });
            v += fc * w[0] * w[1] * w[2];
            d[0] += fc * dw[0] * w[1] * w[2];
            d[1] += fc * w[0] * dw[1] * w[2];
            d[2] += fc * w[0] * w[1] * dw[2];
        }
        (v, std::array::from_fn(|a| d[a] / self.h[a]))
    }

    /// From `p` (world, inside the cell): Newton steps along the gradient onto the cell's
    /// trilinear surface, each at most half a cell and kept inside the cell, taken only while
    /// `|f|` falls. The result is `p` itself when no step helps (a flat gradient, a saddle).
    fn onto_surface(&self, p: [f64; 3]) -> [f64; 3] {
        let mut u: [f64; 3] =
            std::array::from_fn(|a| ((p[a] - self.lo[a]) / self.h[a]).clamp(0.0, 1.0));
        let (mut v, mut g) = self.eval(u);
        for _ in 0..8 {
            let gg = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
            if gg.is_nan() || gg <= 0.0 || v == 0.0 {
                break;
            }
            // The step in cell units, scaled to at most half a cell on every axis.
            let mut du: [f64; 3] = std::array::from_fn(|a| -v * g[a] / gg / self.h[a]);
            let big = du.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            if big > 0.5 {
                du = du.map(|x| x * 0.5 / big);
            }
            let un: [f64; 3] = std::array::from_fn(|a| (u[a] + du[a]).clamp(0.0, 1.0));
            let (vn, gn) = self.eval(un);
            if vn.is_nan() || vn.abs() >= v.abs() {
                break;
            }
            (u, v, g) = (un, vn, gn);
        }
        std::array::from_fn(|a| self.lo[a] + u[a] * self.h[a])
    }
}

/// Adds the centroid vertex of the crossings in `mask` (MC cells whose loop winds around the
/// cube); returns its local id. The mean of the crossings is moved onto the cell's trilinear
/// surface ([`CentroidCell::onto_surface`]), as far along the way as leaves every fan triangle
/// of `tris` facing as it did from the mean and of at least a tenth of its area: the crossings
/// lie on that surface, the mean of a loop that bends round the cube lies off it (on
/// Marschner–Lobb 64³ the mean's distance to the true surface was up to 0.53 voxel). The
/// result depends only on the cell, the same for `f` and `−f`.
#[allow(clippy::too_many_arguments)]
fn centroid_vertex(
    positions: &mut Vec<[f32; 3]>,
    normals: &mut Vec<[f32; 3]>,
    ids: &[u32],
    ebase: &[usize; 19],
    ci: usize,
    mask: u16,
    gradient: bool,
    cell: &CentroidCell,
    tris: &[u8],
) -> u32 {
    let id = positions.len() as u32;
    let at = |e: usize| -> [f64; 3] {
        let v = ids[ebase[e] + ci] as usize;
        positions.get(v).map_or([0.0; 3], |q| q.map(f64::from))
    };
    let (mut p, mut nrm, mut n) = ([0f64; 3], [0f32; 3], 0.0);
    for e in 0..12 {
        if mask >> e & 1 == 1 {
            let pv = at(e);
            for a in 0..3 {
                p[a] += pv[a];
                if gradient {
                    let nv = normals.get(ids[ebase[e] + ci] as usize);
                    nrm[a] += nv.map_or(0.0, |q| q[a]);
                }
            }
            n += 1.0;
        }
    }
    let mean = p.map(|x| x / n);
    // The fan triangles' other corners: (CENTROID, a, b) in the table.
    let fan: Vec<([f64; 3], [f64; 3])> = tris
        .chunks_exact(3)
        .filter(|t| t[0] == CENTROID)
        .map(|t| (at(t[1] as usize), at(t[2] as usize)))
        .collect();
    let normal = |c: [f64; 3], a: [f64; 3], b: [f64; 3]| {
        let (x, y): ([f64; 3], [f64; 3]) = (
            std::array::from_fn(|q| a[q] - c[q]),
            std::array::from_fn(|q| b[q] - c[q]),
        );
        [
            x[1] * y[2] - x[2] * y[1],
            x[2] * y[0] - x[0] * y[2],
            x[0] * y[1] - x[1] * y[0],
        ]
    };
    let dot = |x: [f64; 3], y: [f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    let before: Vec<[f64; 3]> = fan.iter().map(|&(a, b)| normal(mean, a, b)).collect();
    let keeps_fan = |c: [f64; 3]| {
        fan.iter().zip(&before).all(|(&(a, b), &n0)| {
            let n1 = normal(c, a, b);
            dot(n1, n0) > 0.0 && dot(n1, n1) >= 0.01 * dot(n0, n0)
        })
    };
    let target = cell.onto_surface(mean);
    let mut pos = mean;
    for s in [1.0, 0.5, 0.25] {
        let c: [f64; 3] = std::array::from_fn(|a| mean[a] + s * (target[a] - mean[a]));
        if keeps_fan(c) {
            pos = c;
            break;
        }
    }
    positions.push(pos.map(|x| x as f32));
    if gradient {
        let l = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
        normals.push(if l > 0.0 {
            [nrm[0] / l, nrm[1] / l, nrm[2] / l]
        } else {
            [0.0, 0.0, 1.0]
        });
    }
    id
}

/// Removes unreferenced vertices, keeping the order of the rest. The marking and the index
/// remap run in parallel (chunks of the index list) when `parallel`, the gather into buffers of
/// the final size.
fn compact(mesh: &mut Mesh, parallel: bool) {
    use rayon::prelude::*;
    use std::sync::atomic::AtomicU8;
    const CHUNK: usize = 1 << 16;
    let nv = mesh.positions.len();
    let used: Vec<AtomicU8> = (0..nv).map(|_| AtomicU8::new(0)).collect();
    let mark = |c: &[u32]| {
        for &i in c {
            used[i as usize].store(1, Ordering::Relaxed);
        }
    };
    if parallel {
        mesh.indices.par_chunks(CHUNK).for_each(mark);
    } else {
        mesh.indices.chunks(CHUNK).for_each(mark);
    }
    let mut map = vec![u32::MAX; nv];
    let mut n = 0u32;
    for (m, u) in map.iter_mut().zip(&used) {
        if u.load(Ordering::Relaxed) != 0 {
            *m = n;
            n += 1;
        }
    }
    drop(used);
    if n as usize == nv {
        return;
    }
    let keep = |v: &Vec<[f32; 3]>| -> Vec<[f32; 3]> {
        let mut out = Vec::with_capacity(n as usize);
        out.extend(
            v.iter()
                .zip(&map)
                .filter(|(_, &m)| m != u32::MAX)
                .map(|(p, _)| *p),
        );
        out
    };
    mesh.positions = keep(&mesh.positions);
    if !mesh.normals.is_empty() {
        mesh.normals = keep(&mesh.normals);
    }
    let remap = |c: &mut [u32]| {
        for i in c {
            *i = map[*i as usize];
        }
    };
    if parallel {
        mesh.indices.par_chunks_mut(CHUNK).for_each(remap);
    } else {
        mesh.indices.chunks_mut(CHUNK).for_each(remap);
    }
}

/// Helpers shared by the kernel tests of this family.
#[cfg(test)]
pub(crate) mod test_util {
    use super::*;
    use crate::modules::surface::topology;
    use voxflow::data::Voxels;

    pub fn never() -> bool {
        false
    }

    pub fn opts(method: Method, threads: Option<usize>) -> IsoOptions {
        IsoOptions {
            method,
            normals: Normals::Gradient,
            threads,
        }
    }

    pub fn run(field: &ScalarField, iso: f64, method: Method) -> IsoOutput {
        match extract(field, iso, &opts(method, Some(1)), None, &never) {
            Ok(o) => o,
            Err(e) => panic!("extract failed: {e}"),
        }
    }

    /// Deterministic pseudo-random numbers in [0, 1).
    pub struct Lcg(pub u64);
    impl Lcg {
        pub fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Sphere SDF on `n³` voxels over [−1, 1]³, centre slightly off-grid.
    pub fn sphere(n: usize, r: f64) -> (ScalarField, [f64; 3]) {
        let c = [0.0123, -0.0311, 0.0217];
        let h = 2.0 / (n - 1) as f64;
        let f = ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
            crate::modules::surface::accuracy::sphere_sdf(p, c, r)
        });
        (f.unwrap_or_else(|e| panic!("{e}")), c)
    }

    pub fn torus(n: usize, big: f64, small: f64) -> (ScalarField, [f64; 3]) {
        let c = [0.0123, -0.0311, 0.0217];
        let h = 2.0 / (n - 1) as f64;
        let f = ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
            crate::modules::surface::accuracy::torus_sdf(p, c, big, small)
        });
        (f.unwrap_or_else(|e| panic!("{e}")), c)
    }

    pub fn field_f32(dims: [usize; 3], v: Vec<f32>) -> ScalarField {
        ScalarField::new(dims, [1.0; 3], [0.0; 3], Voxels::F32(v)).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Triangles canonicalised up to rotation, sorted (order-insensitive comparison).
    pub fn canon_tris(m: &Mesh, flip: bool) -> Vec<[u32; 3]> {
        let mut v: Vec<[u32; 3]> = m
            .triangles()
            .map(|t| {
                let t = if flip { [t[0], t[2], t[1]] } else { t };
                let r = (0..3).min_by_key(|&i| t[i]).unwrap_or(0);
                [t[r], t[(r + 1) % 3], t[(r + 2) % 3]]
            })
            .collect();
        v.sort_unstable();
        v
    }

    /// Every edge inside the box `[0, n−1]³` (index space) is shared by exactly two triangles
    /// with opposite directions; edges with one triangle lie on the box's boundary.
    pub fn assert_crack_free(m: &Mesh, dims: [usize; 3], what: &str) {
        let r = topology::check(m);
        assert!(
            r.is_manifold_with_boundary() && r.is_clean(),
            "{what}: {r:?}"
        );
        let mut count = std::collections::HashMap::new();
        for t in m.triangles() {
            for q in 0..3 {
                let (a, b) = (t[q], t[(q + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        let on_face = |p: [f32; 3], a: usize, side: f32| (p[a] - side).abs() < 1e-6;
        for (&(a, b), &c) in &count {
            if c == 1 {
                let (pa, pb) = (m.positions[a as usize], m.positions[b as usize]);
                let ok = (0..3).any(|ax| {
                    let hi = (dims[ax] - 1) as f32;
                    (on_face(pa, ax, 0.0) && on_face(pb, ax, 0.0))
                        || (on_face(pa, ax, hi) && on_face(pb, ax, hi))
                });
                assert!(
                    ok,
                    "{what}: interior edge {pa:?}–{pb:?} has one triangle (crack)"
                );
            }
        }
    }

    /// Per connected component, the area-weighted triangle normals agree with the gradient
    /// normals of their vertices (winding is consistent inside a component, which
    /// `topology::check` verifies, so one aggregate test per component decides its side).
    /// Returns (components against the gradient, components).
    pub fn orientation_agrees(m: &Mesh) -> (usize, usize) {
        let nv = m.positions.len();
        let mut uf: Vec<usize> = (0..nv).collect();
        fn find(uf: &mut [usize], mut x: usize) -> usize {
            while uf[x] != x {
                uf[x] = uf[uf[x]];
                x = uf[x];
            }
            x
        }
        for t in m.triangles() {
            let a = find(&mut uf, t[0] as usize);
            for &v in &t[1..] {
                let b = find(&mut uf, v as usize);
                uf[b] = a;
            }
        }
        let mut score = std::collections::HashMap::new();
        for t in m.triangles() {
            let p = |i: u32| m.positions[i as usize].map(|x| x as f64);
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            let g: f64 = t
                .iter()
                .map(|&i| {
                    let q = m.normals[i as usize];
                    q[0] as f64 * n[0] + q[1] as f64 * n[1] + q[2] as f64 * n[2]
                })
                .sum();
            *score.entry(find(&mut uf, t[0] as usize)).or_insert(0.0) += g;
        }
        (score.values().filter(|&&g| g <= 0.0).count(), score.len())
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop, clippy::type_complexity)]
mod tests {
    use super::test_util::*;
    use super::*;
    use crate::modules::surface::topology;
    use voxflow::data::Voxels;

    /// Corner values for configuration `cfg`, magnitudes perturbed by `rng`.
    fn cube_values(cfg: usize, rng: &mut Lcg) -> Vec<f32> {
        let mut v = vec![0f32; 8];
        for c in 0..8 {
            let mag = 0.05 + rng.next() as f32;
            v[c] = if cfg >> c & 1 == 1 { mag } else { -mag };
        }
        v
    }

    #[test]
    fn no_table_entry_emits_more_than_the_room_reserved_per_cell() {
        let longest = |t: &crate::modules::surface::mc_table::Table| {
            (0..t.offsets.len() - 1)
                .map(|k| t.tris(k).len())
                .max()
                .unwrap_or(0)
        };
        let (mc, mt) = (longest(&mc_tables().table), longest(mt_table()));
        assert!(
            mc <= MAX_CELL_INDICES && mt <= MAX_CELL_INDICES,
            "{mc} {mt}"
        );
        assert!(mc_tables()
            .simple
            .iter()
            .all(|e| e[0] == SIMPLE_NONE || e[0] as usize <= SIMPLE_MAX_IDS));
    }

    #[test]
    fn all_256_single_cube_configurations() {
        let mut rng = Lcg(7);
        let mut seen = std::collections::HashSet::new();
        for cfg in 0..256usize {
            for rep in 0..24 {
                let v = cube_values(cfg, &mut rng);
                let f = field_f32([2, 2, 2], v.clone());
                let o = run(&f, 0.0, Method::MarchingCubes);
                let m = &o.mesh;
                assert!(m.validate().is_ok());
                let r = topology::check(m);
                assert!(
                    r.is_manifold_with_boundary() && r.is_clean(),
                    "cfg {cfg} rep {rep}: {r:?}"
                );
                assert_eq!(r.unreferenced, 0, "cfg {cfg}");
                assert_eq!(m.triangle_count() == 0, cfg == 0 || cfg == 255);
                // The boundary of the patch lies on the cube's faces.
                assert_crack_free(m, [2, 2, 2], &format!("cfg {cfg}"));
                // Winding agrees with the gradient (normals toward larger values).
                let (bad, n) = orientation_agrees(m);
                assert_eq!(
                    bad, 0,
                    "cfg {cfg} rep {rep}: {bad}/{n} triangles against the gradient"
                );
                // Record which (config, decisions) entries were exercised.
                let amb = mc_tables().ambiguous[cfg];
                let mut dec = 0;
                for fc in 0..6 {
                    if amb >> fc & 1 == 1 {
                        let q = face_corners(fc);
                        let d = v[q[0] as usize] as f64 * v[q[3] as usize] as f64
                            - v[q[1] as usize] as f64 * v[q[2] as usize] as f64;
                        if d >= 0.0 {
                            dec |= 1 << fc;
                        }
                    }
                }
                seen.insert((cfg, dec));
            }
        }
        // Configurations with one ambiguous face must have met both decisions.
        for cfg in 0..256 {
            if mc_tables().ambiguous[cfg].count_ones() == 1 {
                assert!(seen.contains(&(cfg, 0)), "cfg {cfg}");
            }
        }
    }

    /// Every configuration (and so every ambiguous class 3, 6, 7, 10, 12, 13) in the centre of a
    /// random 2×2×2-cell block: no cracks across the faces shared with its neighbours.
    #[test]
    fn ambiguous_cases_are_crack_free_in_a_block() {
        let mut rng = Lcg(11);
        for cfg in 0..256usize {
            for rep in 0..12 {
                let mut v: Vec<f32> = (0..27).map(|_| (rng.next() as f32 - 0.5) * 2.0).collect();
                // Force the configuration onto cell (0,0,0)…(1,1,1) and keep all values ≠ 0.
                for c in 0..8 {
                    let idx = (c & 1) + 3 * ((c >> 1) & 1) + 9 * ((c >> 2) & 1);
                    let mag = 0.05 + rng.next() as f32;
                    v[idx] = if cfg >> c & 1 == 1 { mag } else { -mag };
                }
                for x in &mut v {
                    if *x == 0.0 {
                        *x = 0.25;
                    }
                }
                let f = field_f32([3, 3, 3], v);
                let o = run(&f, 0.0, Method::MarchingCubes);
                assert_crack_free(&o.mesh, [3, 3, 3], &format!("cfg {cfg} rep {rep}"));
                let (bad, _) = orientation_agrees(&o.mesh);
                assert_eq!(bad, 0, "cfg {cfg} rep {rep}");
            }
        }
    }

    #[test]
    fn sphere_is_closed_oriented_and_genus_0() {
        let (f, c) = sphere(40, 0.7);
        let o = run(&f, 0.0, Method::MarchingCubes);
        let r = topology::check(&o.mesh);
        assert!(r.is_closed_manifold(), "{r:?}");
        assert_eq!((r.euler, r.components, r.unreferenced), (2, 1, 0));
        // Outward normals, counter-clockwise from outside (positive enclosed volume).
        for (p, n) in o.mesh.positions.iter().zip(&o.mesh.normals) {
            let d: f64 = (0..3).map(|a| (p[a] as f64 - c[a]) * n[a] as f64).sum();
            assert!(d > 0.0);
        }
        let vol = topology::signed_volume(&o.mesh);
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.7f64.powi(3);
        assert!((vol - exact).abs() / exact < 0.01, "{vol} vs {exact}");
    }

    #[test]
    fn torus_is_closed_with_euler_0() {
        let (f, _) = torus(48, 0.55, 0.25);
        let o = run(&f, 0.0, Method::MarchingCubes);
        let r = topology::check(&o.mesh);
        assert!(r.is_closed_manifold(), "{r:?}");
        assert_eq!((r.euler, r.components), (0, 1));
        assert!(topology::signed_volume(&o.mesh) > 0.0);
    }

    #[test]
    fn sign_inversion_gives_same_vertices_and_reversed_winding() {
        for (f, iso) in [(sphere(33, 0.6).0, 0.0), (torus(30, 0.5, 0.3).0, 0.05)] {
            let neg = match f.voxels() {
                Voxels::F32(v) => field_like(&f, v.iter().map(|x| -x).collect()),
                _ => unreachable!(),
            };
            for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
                let a = run(&f, iso, method);
                let b = run(&neg, -iso, method);
                assert_eq!(a.mesh.positions, b.mesh.positions);
                assert_eq!(canon_tris(&a.mesh, false), canon_tris(&b.mesh, true));
                for (x, y) in a.mesh.normals.iter().zip(&b.mesh.normals) {
                    assert_eq!(*x, y.map(|q| -q));
                }
            }
        }
    }

    fn field_like(f: &ScalarField, v: Vec<f32>) -> ScalarField {
        ScalarField::new(f.dims(), f.spacing(), f.origin(), Voxels::F32(v))
            .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn checkerboard_sign_inversion_with_saddle_ties() {
        // Ambiguous faces whose saddle equals the isovalue exactly (D = 0): the decision is by
        // position, so f → −f still gives the same surface reversed.
        let mut rng = Lcg(5);
        let dims = [6, 5, 4];
        let n = dims[0] * dims[1] * dims[2];
        let v: Vec<f32> = (0..n)
            .map(|q| {
                let (i, j, k) = (q % 6, q / 6 % 5, q / 30);
                let s = if (i + j + k) % 2 == 0 { 1.0 } else { -1.0 };
                s * if rng.next() < 0.5 { 1.0 } else { 2.0 }
            })
            .collect();
        let f = field_f32(dims, v.clone());
        let g = field_f32(dims, v.iter().map(|x| -x).collect());
        for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
            let a = run(&f, 0.0, method);
            let b = run(&g, 0.0, method);
            assert_eq!(a.mesh.positions, b.mesh.positions);
            assert_eq!(canon_tris(&a.mesh, false), canon_tris(&b.mesh, true));
            assert_crack_free(&a.mesh, dims, "checkerboard");
        }
    }

    #[test]
    fn plateaus_equal_to_iso_give_no_nan_zero_area_or_duplicates() {
        let dims = [9, 8, 7];
        let cases: Vec<(&str, Box<dyn Fn(usize, usize, usize) -> u8>)> = vec![
            (
                "plane below",
                Box::new(|_i, _j, k| {
                    if k < 3 {
                        2
                    } else if k == 3 {
                        1
                    } else {
                        0
                    }
                }),
            ),
            (
                "single plane",
                Box::new(|_i, _j, k| if k == 3 { 1 } else { 0 }),
            ),
            (
                "slab",
                Box::new(|i, _j, _k| if (3..=5).contains(&i) { 1 } else { 0 }),
            ),
            (
                "box of iso",
                Box::new(|i, j, k| {
                    if (2..6).contains(&i) && (2..6).contains(&j) && (2..5).contains(&k) {
                        1
                    } else {
                        0
                    }
                }),
            ),
            ("step", Box::new(|i, j, k| ((i + j + k) / 4).min(2) as u8)),
            (
                "point",
                Box::new(|i, j, k| if (i, j, k) == (4, 4, 3) { 1 } else { 0 }),
            ),
        ];
        let mut rng = Lcg(3);
        let mut all = cases;
        for s in 0..20 {
            let vals: Vec<u8> = (0..dims[0] * dims[1] * dims[2])
                .map(|_| (rng.next() * 3.0) as u8)
                .collect();
            let _ = s;
            all.push((
                "random 0/1/2",
                Box::new(move |i, j, k| vals[i + 9 * (j + 8 * k)]),
            ));
        }
        for (name, fun) in &all {
            let mut v = Vec::new();
            for k in 0..dims[2] {
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        v.push(fun(i, j, k));
                    }
                }
            }
            let f = ScalarField::new(dims, [1.0, 0.5, 2.0], [1.0, -2.0, 0.5], Voxels::U8(v))
                .unwrap_or_else(|e| panic!("{e}"));
            for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
                for normals in [Normals::Gradient, Normals::Faces] {
                    let o = extract(
                        &f,
                        1.0,
                        &IsoOptions {
                            method,
                            normals,
                            threads: Some(2),
                        },
                        None,
                        &never,
                    )
                    .unwrap_or_else(|e| panic!("{e}"));
                    let r = topology::check(&o.mesh);
                    assert!(o.mesh.validate().is_ok());
                    assert!(r.is_clean(), "{name} {method:?}: {r:?}");
                    assert!(r.is_manifold_with_boundary(), "{name} {method:?}: {r:?}");
                    assert_eq!(r.unreferenced, 0, "{name}");
                    let single = run(&f, 1.0, method);
                    if normals == Normals::Gradient {
                        assert_eq!(single.mesh, o.mesh, "{name}: thread count changed the mesh");
                    }
                }
            }
        }
    }

    #[test]
    fn thread_count_does_not_change_the_mesh() {
        let (f, _) = torus(45, 0.5, 0.3);
        for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
            let a = extract(&f, 0.01, &opts(method, Some(1)), None, &never).unwrap_or_default();
            for t in [2, 3, 5] {
                let b = extract(&f, 0.01, &opts(method, Some(t)), None, &never).unwrap_or_default();
                assert!(b.stats.slabs > 1);
                assert_eq!(a.mesh, b.mesh, "{method:?} threads {t}");
            }
        }
    }

    /// Several slabs sweep into their own buffers and are joined; noise puts ambiguous faces, centroid vertices and non-finite voxels on the planes two
    /// slabs share. Every mode must give the one-slab mesh and counters exactly.
    #[test]
    fn joined_slabs_give_the_one_slab_mesh_with_noise_nonfinite_and_index() {
        let d = [23, 19, 31];
        let mut rng = Lcg(7);
        let mut v: Vec<f32> = (0..d[0] * d[1] * d[2]).map(|_| rng.next() as f32).collect();
        for q in (5..v.len()).step_by(97) {
            v[q] = f32::NAN;
        }
        let f = field_f32(d, v);
        let ix = SpanIndex::build(&f);
        for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
            for normals in [Normals::Gradient, Normals::Faces] {
                for index in [None, Some(&ix)] {
                    let o = |t| IsoOptions {
                        method,
                        normals,
                        threads: Some(t),
                    };
                    let a = extract(&f, 0.5, &o(1), index, &never).unwrap_or_default();
                    assert!(a.mesh.triangle_count() > 1000);
                    assert!(a.stats.cells_nonfinite > 0);
                    for t in [2, 3, 7] {
                        let b = extract(&f, 0.5, &o(t), index, &never).unwrap_or_default();
                        let what = format!(
                            "{method:?} {normals:?} index {} threads {t}",
                            index.is_some()
                        );
                        assert!(b.stats.slabs > 1, "{what}");
                        assert_eq!(a.mesh, b.mesh, "{what}");
                        assert_eq!(
                            (
                                a.stats.cells_active,
                                a.stats.ambiguous_faces,
                                a.stats.tie_vertices
                            ),
                            (
                                b.stats.cells_active,
                                b.stats.ambiguous_faces,
                                b.stats.tie_vertices
                            ),
                            "{what}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn inv_sqrt_is_within_a_few_ulps() {
        let mut rng = Lcg(3);
        for _ in 0..100_000 {
            // Magnitudes over the whole f32 range (gradients of any data scale).
            let x = (rng.next() * 2.0 - 1.0) * 80.0;
            let v = 10f64.powf(x) as f32;
            if v == 0.0 || !v.is_finite() {
                continue;
            }
            let exact = 1.0 / (v as f64).sqrt();
            let rel = ((inv_sqrt(v) as f64 - exact) / exact).abs();
            assert!(rel < 4e-7, "1/sqrt({v}): relative error {rel}");
        }
    }

    #[test]
    fn span_index_gives_the_full_scan_result_and_reads_less() {
        let (f, _) = sphere(80, 0.4);
        let ix = SpanIndex::build(&f);
        for iso in [-0.3, -0.1, 0.0, 0.1, 0.35] {
            for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
                for t in [1, 2] {
                    let full =
                        extract(&f, iso, &opts(method, Some(t)), None, &never).unwrap_or_default();
                    let fast = extract(&f, iso, &opts(method, Some(t)), Some(&ix), &never)
                        .unwrap_or_default();
                    assert_eq!(full.mesh, fast.mesh, "iso {iso}");
                    assert!(fast.stats.blocks_visited < fast.stats.blocks_total / 2);
                    assert!(
                        fast.stats.voxels_read * 2 < full.stats.voxels_read,
                        "{:?}",
                        fast.stats
                    );
                }
            }
        }
        // An isovalue outside the range visits nothing.
        let o = extract(&f, 10.0, &IsoOptions::default(), Some(&ix), &never).unwrap_or_default();
        assert_eq!(
            (
                o.stats.blocks_visited,
                o.stats.voxels_read,
                o.mesh.triangle_count()
            ),
            (0, 0, 0)
        );
        // Wrong index.
        let (g, _) = sphere(20, 0.4);
        assert!(matches!(
            extract(&g, 0.0, &IsoOptions::default(), Some(&ix), &never),
            Err(IsoError::IndexMismatch { .. })
        ));
    }

    #[test]
    fn span_index_handles_ties_with_block_minimum() {
        // Blocks whose minimum equals the isovalue are entirely "above": no crossing.
        let dims = [20, 19, 18];
        let mut rng = Lcg(9);
        let v: Vec<u16> = (0..dims[0] * dims[1] * dims[2])
            .map(|q| {
                if q % 7 == 0 {
                    (rng.next() * 4.0) as u16
                } else {
                    2
                }
            })
            .collect();
        let f = ScalarField::new(dims, [1.0; 3], [0.0; 3], Voxels::U16(v))
            .unwrap_or_else(|e| panic!("{e}"));
        let ix = SpanIndex::build(&f);
        for iso in [0.5, 1.0, 2.0, 2.5, 3.0] {
            let a = extract(&f, iso, &IsoOptions::default(), None, &never).unwrap_or_default();
            let b = extract(&f, iso, &IsoOptions::default(), Some(&ix), &never).unwrap_or_default();
            assert_eq!(a.mesh, b.mesh, "iso {iso}");
        }
    }

    #[test]
    fn cancellation_stops_the_extraction() {
        let (f, _) = sphere(30, 0.5);
        let calls = std::sync::atomic::AtomicUsize::new(0);
        let cancel = || calls.fetch_add(1, Ordering::Relaxed) >= 3;
        let r = extract(&f, 0.0, &IsoOptions::default(), None, &cancel);
        assert_eq!(r, Err(IsoError::Cancelled));
        assert!(matches!(
            extract(&f, f64::NAN, &IsoOptions::default(), None, &never),
            Err(IsoError::NonFiniteIso(_))
        ));
    }

    /// Two NaN voxels whose blocks of left-out cells touch along one grid edge that the
    /// surface crosses (review 27): the two holes would meet at that edge's vertex; it is
    /// split, and the surface is manifold with boundary, for either method and thread count.
    #[test]
    fn holes_of_nan_cells_meeting_at_an_edge_do_not_pinch() {
        let n = 10;
        let mut v: Vec<f32> = (0..n * n * n).map(|q| (q / (n * n)) as f32 - 4.5).collect();
        for (i, j, k) in [(3, 5, 4), (5, 3, 5)] {
            v[i + j * n + k * n * n] = f32::NAN;
        }
        let f = field_f32([n; 3], v);
        for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
            let o = run(&f, 0.0, method);
            assert_eq!(o.stats.cells_nonfinite, 16);
            assert!(o.stats.cells_nonfinite_cut > 0);
            let r = topology::check(&o.mesh);
            assert!(
                r.is_manifold_with_boundary() && r.unreferenced == 0,
                "{method:?} {r:?}"
            );
            assert!(r.boundary_edges > 0);
            if method == Method::MarchingCubes {
                assert_eq!(o.stats.pinch_splits, 1);
            }
            let two = extract(&f, 0.0, &opts(method, Some(2)), None, &never).unwrap_or_default();
            assert_eq!(two.mesh, o.mesh);
        }
    }

    #[test]
    fn non_finite_voxels_skip_their_cells() {
        let (f, _) = sphere(24, 0.6);
        let Voxels::F32(mut v) = f.voxels().clone() else {
            unreachable!()
        };
        let d = f.dims();
        // A NaN in the middle of the sphere surface region and an Inf far away.
        let mut nan_at = 0;
        for (q, x) in v.iter().enumerate() {
            let (i, j, k) = (q % d[0], q / d[0] % d[1], q / (d[0] * d[1]));
            if x.abs() < 0.05 && i > 2 && j > 2 && k > 2 && i < 20 && j < 20 && k < 20 {
                nan_at = q;
                break;
            }
        }
        v[nan_at] = f32::NAN;
        v[d[0] * d[1] * 2 + d[0] * 2 + 2] = f32::INFINITY;
        // Skipped cells whose finite corners straddle 0, counted by brute force.
        let mut cut = 0;
        for k in 0..d[2] - 1 {
            for j in 0..d[1] - 1 {
                for i in 0..d[0] - 1 {
                    let c: Vec<f32> = (0..8)
                        .map(|q| {
                            v[(i + (q & 1))
                                + (j + (q >> 1 & 1)) * d[0]
                                + (k + (q >> 2)) * d[0] * d[1]]
                        })
                        .collect();
                    let fin = || c.iter().filter(|x| x.is_finite());
                    if c.iter().any(|x| !x.is_finite())
                        && fin().any(|&x| x >= 0.0)
                        && fin().any(|&x| x < 0.0)
                    {
                        cut += 1;
                    }
                }
            }
        }
        assert!(cut > 0 && cut <= 8, "{cut}");
        let g = field_like(&f, v);
        for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
            let o = run(&g, 0.0, method);
            assert_eq!(
                o.stats.cells_nonfinite, 16,
                "8 cells around each non-finite voxel"
            );
            assert_eq!(o.stats.cells_nonfinite_cut, cut);
            assert_eq!(o.stats.pinch_splits, 0);
            let r = topology::check(&o.mesh);
            assert!(r.is_clean() && r.unreferenced == 0, "{r:?}");
            assert!(r.boundary_edges > 0); // the hole around the NaN
            let two = extract(&g, 0.0, &opts(method, Some(2)), None, &never).unwrap_or_default();
            assert_eq!(two.mesh, o.mesh);
            let ix = SpanIndex::build(&g);
            let three =
                extract(&g, 0.0, &opts(method, Some(1)), Some(&ix), &never).unwrap_or_default();
            assert_eq!(three.mesh, o.mesh);
        }
    }

    #[test]
    fn integer_types_and_anisotropic_geometry() {
        let c = [3.0, -1.0, 10.0];
        let r = 5.0;
        let dims = [30, 22, 14];
        let (sp, org) = ([0.5, 0.7, 1.1], [-4.0, -8.5, 3.0]);
        let fun =
            |p: [f64; 3]| 1000.0 + 100.0 * crate::modules::surface::accuracy::sphere_sdf(p, c, r);
        let f16 = ScalarField::from_fn::<u16>(dims, sp, org, fun).unwrap_or_else(|e| panic!("{e}"));
        let fi = ScalarField::from_fn::<i16>(dims, sp, org, |p| fun(p) - 1000.0)
            .unwrap_or_else(|e| panic!("{e}"));
        let ff = ScalarField::from_fn::<f32>(dims, sp, org, fun).unwrap_or_else(|e| panic!("{e}"));
        let a = run(&f16, 1000.5, Method::MarchingCubes);
        let b = run(&fi, 0.5, Method::MarchingCubes);
        let cc = run(&ff, 1000.5, Method::MarchingCubes);
        assert_eq!(a.mesh.positions, b.mesh.positions);
        assert!(topology::check(&a.mesh).is_closed_manifold());
        assert_eq!(topology::check(&cc.mesh).euler, 2);
        // Vertices within 0.1 world units of the sphere (u16 rounding of 100·sdf: ±0.005).
        for p in &a.mesh.positions {
            let d =
                crate::modules::surface::accuracy::sphere_sdf(p.map(|x| x as f64), c, r - 0.005);
            assert!(d.abs() < 0.1, "{d}");
        }
    }

    #[test]
    fn degenerate_dims_give_empty_meshes() {
        let f = field_f32([5, 1, 3], vec![0.5; 15]);
        let o = run(&f, 0.0, Method::MarchingCubes);
        assert_eq!(o.mesh.triangle_count(), 0);
        let f = field_f32([2, 2, 2], vec![0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0]);
        let o = run(&f, 0.5, Method::MarchingCubes);
        assert_eq!((o.mesh.vertex_count(), o.mesh.triangle_count()), (4, 2));
    }
}
