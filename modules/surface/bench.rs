//! Run time against error for the isosurface kernels (`voxflow bench isosurface`).
//!
//! For each analytic field (sphere SDF, torus SDF, Marschner–Lobb) sampled on `n³` voxels over
//! `[−1, 1]³`, each method and thread count: the median wall time of the extraction alone
//! (field generation and accuracy measurement excluded), triangles, vertices, Mvoxels/s and
//! the distance of the mesh to the true surface in voxel units (see [`super::accuracy`]).
//! One `read_floor` row per field size gives the memory-bandwidth floor: the time to read the
//! whole volume once (a sum over all voxels, one thread). Writes `isosurface.csv`.
//!
//! The MNI152 T1 template (uint8, 197×233×189, from `VOXFLOW_DATA`, skipped with a message
//! when absent or with `--quick`) is timed at isovalues 120 and 170 as `mc` (extraction alone,
//! gradient normals, no index: what `benches/compare_vtk.py` times vtkFlyingEdges3D on) and
//! `mc+index` (span-index build plus extraction with it: the node's second run on a field; its
//! first runs as `mc`, without building the index); its distance
//! columns are NaN (no analytic surface). `VOXFLOW_BENCH_FIELDS` (comma-separated field names,
//! e.g. `mni152,marschner_lobb`), `VOXFLOW_BENCH_SIZES` (e.g. `512`) and
//! `VOXFLOW_BENCH_METHODS` (`mc`, `mt`) and `VOXFLOW_BENCH_THREADS` (e.g. `1,2`) restrict the run.
//! `VOXFLOW_BENCH_VOLUME=FILE` with `VOXFLOW_BENCH_VOLUME_ISO=A,B` adds any volume voxflow
//! reads, timed as the MNI scene is (rows named after the file). The thread counts take turns
//! repeat by repeat, so that their ratio compares runs of the same minutes.
//! `VOXFLOW_BENCH_SERVE=1` turns the command into a server for `benches/compare_vtk.py` (see
//! [`serve`]).
//!
//! Memory: for the largest Marschner–Lobb volume (n ≥ 256), one more extraction per thread
//! count is measured by the process's resident set (Linux: peak reset through
//! `/proc/self/clear_refs`, then `VmHWM` against `VmRSS` before the call): the field, the
//! output mesh (its buffers' lengths) and what the kernel adds at its peak beyond the mesh.
//! Written to `isosurface_memory.csv`.
//!
//! The extraction follows Schroeder et al. 2015 (Flying Edges) in organisation; the table is
//! consistent marching cubes (Lorensen & Cline 1987; Nielson & Hamann 1991; interior cases as
//! documented in [`super::mc_table`], after Chernyaev 1995 / Lewiner et al. 2003).
#![allow(clippy::type_complexity)]

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use voxflow::data::{ScalarField, Voxels};

use super::accuracy::{self, Surface};
use super::mc::{extract, IsoOptions, Method, Normals};
use super::span::SpanIndex;

/// One row of `isosurface.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchRow {
    pub method: String,
    pub field: String,
    pub n: usize,
    pub isovalue: f64,
    pub threads: usize,
    /// Median over `repeats` runs, milliseconds.
    pub ms: f64,
    pub triangles: usize,
    pub vertices: usize,
    /// Vertex distance to the true surface, voxel units (NaN where not measured).
    pub mean_dist: f64,
    pub max_dist: f64,
    pub mvoxels_per_s: f64,
    /// Relative area error `(A_mesh − A)/A` (NaN where the exact area is unknown).
    pub area_rel_error: f64,
    pub repeats: usize,
    /// Median CPU time of the process per run (all threads), milliseconds; NaN where the
    /// system does not report it. On a loaded machine it stays close to the work done while
    /// the wall time grows.
    pub cpu_ms: f64,
}

/// CSV header (the first 10 columns are the contract of the issue).
pub const HEADER: &str =
    "method,field,n,isovalue,threads,ms,triangles,vertices,mean_dist,max_dist,mvoxels_per_s,area_rel_error,repeats,cpu_ms";

impl BenchRow {
    pub fn csv(&self) -> String {
        format!(
            "{},{},{},{},{},{:.3},{},{},{:.6},{:.6},{:.1},{:.6},{},{:.3}",
            self.method,
            self.field,
            self.n,
            self.isovalue,
            self.threads,
            self.ms,
            self.triangles,
            self.vertices,
            self.mean_dist,
            self.max_dist,
            self.mvoxels_per_s,
            self.area_rel_error,
            self.repeats,
            self.cpu_ms
        )
    }
}

const C: [f64; 3] = [0.0123, -0.0311, 0.0217];

fn make_field(name: &str, n: usize) -> Result<(ScalarField, Surface, f64), String> {
    let h = 2.0 / (n - 1) as f64;
    let (f, s, iso): (Box<dyn Fn([f64; 3]) -> f64 + Sync>, Surface, f64) = match name {
        "sphere" => (
            Box::new(|p| accuracy::sphere_sdf(p, C, 0.7)),
            Surface::Sphere {
                center: C,
                radius: 0.7,
            },
            0.0,
        ),
        "torus" => (
            Box::new(|p| accuracy::torus_sdf(p, C, 0.55, 0.25)),
            Surface::Torus {
                center: C,
                big: 0.55,
                small: 0.25,
            },
            0.0,
        ),
        _ => (
            Box::new(|p| accuracy::marschner_lobb(p, 6.0, 0.25)),
            Surface::MarschnerLobb {
                fm: 6.0,
                alpha: 0.25,
                iso: 0.5,
            },
            0.5,
        ),
    };
    let field =
        ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], f).map_err(|e| e.to_string())?;
    Ok((field, s, iso))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// Time to read the whole volume once (one thread): the memory-bandwidth floor.
pub fn read_floor_ms(field: &ScalarField, repeats: usize) -> f64 {
    let Voxels::F32(v) = field.voxels() else {
        return f64::NAN;
    };
    let mut t = Vec::new();
    for _ in 0..repeats {
        let t0 = Instant::now();
        // 8 independent accumulators so the adds are not the bottleneck.
        let mut acc = [0f32; 8];
        for c in v.chunks_exact(8) {
            for i in 0..8 {
                acc[i] += c[i];
            }
        }
        std::hint::black_box(acc);
        t.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    median(t)
}

/// Runs the benchmark and writes `out_dir/isosurface.csv`. `quick` (n ≤ 128) takes well under
/// a minute on 2 cores; the full run adds 256³ and 512³.
pub fn run_bench(quick: bool, out_dir: &Path) -> Result<Vec<BenchRow>, String> {
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let sizes: &[usize] = if quick {
        &[64, 128]
    } else {
        &[64, 128, 256, 512]
    };
    let max_threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let mut thread_counts = vec![1];
    if max_threads > 1 {
        thread_counts.push(max_threads);
    }
    // `VOXFLOW_BENCH_THREADS` (comma-separated, e.g. `1` or `1,2`) replaces the thread counts.
    if let Some(l) = env_list("VOXFLOW_BENCH_THREADS") {
        thread_counts = l
            .iter()
            .filter_map(|s| s.parse().ok())
            .filter(|&t| t > 0)
            .collect();
    }
    let mut rows = Vec::new();
    let never = || false;
    let mut mem_lines = Vec::new();
    let fields = env_list("VOXFLOW_BENCH_FIELDS");
    let methods = env_list("VOXFLOW_BENCH_METHODS");
    let wanted = |name: &str| fields.as_ref().is_none_or(|l| l.iter().any(|f| f == name));
    let only_sizes: Option<Vec<usize>> =
        env_list("VOXFLOW_BENCH_SIZES").map(|l| l.iter().filter_map(|s| s.parse().ok()).collect());
    for &n in sizes {
        if only_sizes.as_ref().is_some_and(|l| !l.contains(&n)) {
            continue;
        }
        for field_name in ["sphere", "torus", "marschner_lobb"] {
            if !wanted(field_name) {
                continue;
            }
            let (field, surface, iso) = make_field(field_name, n)?;
            let h = field.spacing()[0];
            let repeats = if n >= 512 {
                3
            } else if n >= 256 {
                5
            } else {
                7
            };
            let floor = read_floor_ms(&field, repeats);
            rows.push(BenchRow {
                method: "read_floor".into(),
                field: field_name.into(),
                n,
                isovalue: iso,
                threads: 1,
                ms: floor,
                triangles: 0,
                vertices: 0,
                mean_dist: f64::NAN,
                max_dist: f64::NAN,
                mvoxels_per_s: (n * n * n) as f64 / floor / 1e3,
                area_rel_error: f64::NAN,
                repeats,
                cpu_ms: f64::NAN,
            });
            for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
                let mname = match method {
                    Method::MarchingCubes => "mc",
                    Method::MarchingTetrahedra => "mt",
                };
                if methods
                    .as_ref()
                    .is_some_and(|l| !l.iter().any(|m| m == mname))
                {
                    continue;
                }
                // Accuracy from an untimed extraction first (the mesh is the same for any
                // thread count), so that measuring it never sits between two timed runs.
                let a = {
                    let t = thread_counts.first().copied().ok_or("no thread count")?;
                    let opts = IsoOptions {
                        method,
                        normals: Normals::Gradient,
                        threads: Some(t),
                    };
                    let out =
                        extract(&field, iso, &opts, None, &never).map_err(|e| e.to_string())?;
                    let stride = (out.mesh.vertex_count() / 400_000).max(1);
                    accuracy::measure(&out.mesh, &surface, h, stride)
                };
                // The thread counts take turns, repeat by repeat (see `volume_rows`).
                let mut times = vec![Vec::new(); thread_counts.len()];
                let mut cpu = vec![Vec::new(); thread_counts.len()];
                let mut last = vec![None; thread_counts.len()];
                for _ in 0..repeats {
                    for (q, &threads) in thread_counts.iter().enumerate() {
                        let opts = IsoOptions {
                            method,
                            normals: Normals::Gradient,
                            threads: Some(threads),
                        };
                        let c0 = crate::util::process_cpu_ns();
                        let t0 = Instant::now();
                        let out =
                            extract(&field, iso, &opts, None, &never).map_err(|e| e.to_string())?;
                        times[q].push(t0.elapsed().as_secs_f64() * 1e3);
                        cpu[q].push(cpu_ms_since(c0));
                        last[q] = Some((out.mesh.triangle_count(), out.mesh.vertex_count()));
                    }
                }
                for (q, &threads) in thread_counts.iter().enumerate() {
                    let (triangles, vertices) = last[q].ok_or("no run")?;
                    let ms = median(std::mem::take(&mut times[q]));
                    let row = BenchRow {
                        method: mname.into(),
                        field: field_name.into(),
                        n,
                        isovalue: iso,
                        threads,
                        ms,
                        triangles,
                        vertices,
                        mean_dist: a.mean_dist,
                        max_dist: a.max_dist,
                        mvoxels_per_s: (n * n * n) as f64 / ms / 1e3,
                        area_rel_error: a.area_rel_error.unwrap_or(f64::NAN),
                        repeats,
                        cpu_ms: median(std::mem::take(&mut cpu[q])),
                    };
                    println!("{}", row.csv());
                    rows.push(row);
                }
                // Peak memory of one extraction of the largest Marschner–Lobb volume.
                if method == Method::MarchingCubes
                    && field_name == "marschner_lobb"
                    && Some(&n) == sizes.last()
                    && n >= 256
                {
                    for &threads in &thread_counts {
                        if let Some(m) = memory_of_extraction(&field, iso, threads)? {
                            println!("{}", m.line(field_name, n));
                            mem_lines.push(m.line(field_name, n));
                        }
                    }
                }
            }
        }
    }
    if wanted("mni152") {
        match std::env::var_os("VOXFLOW_DATA") {
            Some(dir) if !quick => {
                let path = Path::new(&dir).join("mni152_t1_1mm.nii.gz");
                // `VOXFLOW_BENCH_MNI_ISO` (comma-separated) replaces the isovalues 120 and 170.
                let isos = env_isos("VOXFLOW_BENCH_MNI_ISO")?.unwrap_or_else(|| vec![120.0, 170.0]);
                volume_rows(&path, "mni152", &isos, &thread_counts, &mut rows)?;
            }
            Some(_) => eprintln!("--quick: the MNI scene is left out"),
            None => eprintln!("VOXFLOW_DATA is not set: the MNI scene is left out"),
        }
    }
    // Any volume voxflow reads, at the isovalues given (the scene a user brings).
    if let Some(path) = std::env::var_os("VOXFLOW_BENCH_VOLUME") {
        let path = Path::new(&path);
        let isos = env_isos("VOXFLOW_BENCH_VOLUME_ISO")?.ok_or(
            "VOXFLOW_BENCH_VOLUME needs VOXFLOW_BENCH_VOLUME_ISO (isovalues, comma-separated)",
        )?;
        let name = path
            .file_name()
            .and_then(|s| s.to_str())
            .map(|s| s.split('.').next().unwrap_or(s).replace(',', "_"))
            .unwrap_or_else(|| "volume".into());
        volume_rows(path, &name, &isos, &thread_counts, &mut rows)?;
    }
    let path = out_dir.join("isosurface.csv");
    let mut f = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    writeln!(f, "{HEADER}").map_err(|e| e.to_string())?;
    for r in &rows {
        writeln!(f, "{}", r.csv()).map_err(|e| e.to_string())?;
    }
    if !mem_lines.is_empty() {
        let path = out_dir.join("isosurface_memory.csv");
        let mut f = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        writeln!(f, "{MEMORY_HEADER}").map_err(|e| e.to_string())?;
        for l in &mem_lines {
            writeln!(f, "{l}").map_err(|e| e.to_string())?;
        }
    }
    Ok(rows)
}

/// A comma-separated list from the environment (`None` when unset or empty).
fn env_list(var: &str) -> Option<Vec<String>> {
    let v = std::env::var(var).ok()?;
    let l: Vec<String> = v
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    (!l.is_empty()).then_some(l)
}

/// Marching cubes with gradient normals on `threads` threads (the node's defaults).
fn mc_gradient(threads: usize) -> IsoOptions {
    IsoOptions {
        method: Method::MarchingCubes,
        normals: Normals::Gradient,
        threads: Some(threads),
    }
}

/// Isovalues from a comma-separated variable: `None` when unset, an error naming the variable
/// when an entry is not a finite number.
fn env_isos(var: &str) -> Result<Option<Vec<f64>>, String> {
    let Some(l) = env_list(var) else {
        return Ok(None);
    };
    l.iter()
        .map(|s| match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!("{var}: '{s}' is not a finite number")),
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

/// A volume from a file (the MNI152 T1 template, or `VOXFLOW_BENCH_VOLUME`) at the given
/// isovalues: extraction alone (`mc`) and span-index build + extraction (`mc+index`, the
/// node's second run on a field: its first skips the index), gradient normals.
fn volume_rows(
    path: &Path,
    name: &str,
    isos: &[f64],
    thread_counts: &[usize],
    rows: &mut Vec<BenchRow>,
) -> Result<(), String> {
    let field = load_field(path)?;
    let d = field.dims();
    let voxels = (d[0] * d[1] * d[2]) as f64;
    let never = || false;
    let repeats = 15;
    let pool1 = rayon::ThreadPoolBuilder::new().num_threads(1).build().ok();
    for &iso in isos {
        for with_index in [false, true] {
            // The thread counts take turns, repeat by repeat, so that the two-over-one ratio
            // compares runs from the same minutes of a noisy machine.
            let mut times = vec![Vec::new(); thread_counts.len()];
            let mut cpu = vec![Vec::new(); thread_counts.len()];
            let mut last = vec![None; thread_counts.len()];
            for _ in 0..repeats {
                for (q, &threads) in thread_counts.iter().enumerate() {
                    let opts = mc_gradient(threads);
                    let c0 = crate::util::process_cpu_ns();
                    let t0 = Instant::now();
                    // The index build runs in the current pool: one thread on the 1-thread row.
                    let index = with_index.then(|| match (&pool1, threads) {
                        (Some(p), 1) => p.install(|| SpanIndex::build(&field)),
                        _ => SpanIndex::build(&field),
                    });
                    let out = extract(&field, iso, &opts, index.as_ref(), &never)
                        .map_err(|e| e.to_string())?;
                    times[q].push(t0.elapsed().as_secs_f64() * 1e3);
                    cpu[q].push(cpu_ms_since(c0));
                    // Counts only: the previous mesh is dropped before the next run.
                    last[q] = Some((out.mesh.triangle_count(), out.mesh.vertex_count()));
                }
            }
            for (q, &threads) in thread_counts.iter().enumerate() {
                let (triangles, vertices) = last[q].ok_or("no run")?;
                let ms = median(std::mem::take(&mut times[q]));
                let row = BenchRow {
                    method: if with_index { "mc+index" } else { "mc" }.into(),
                    field: name.into(),
                    n: d[0],
                    isovalue: iso,
                    threads,
                    ms,
                    triangles,
                    vertices,
                    mean_dist: f64::NAN,
                    max_dist: f64::NAN,
                    mvoxels_per_s: voxels / ms / 1e3,
                    area_rel_error: f64::NAN,
                    repeats,
                    cpu_ms: median(std::mem::take(&mut cpu[q])),
                };
                println!("{}", row.csv());
                rows.push(row);
            }
        }
    }
    Ok(())
}

/// A volume file's field (frame 0), as `io.load` reads it.
fn load_field(path: &Path) -> Result<ScalarField, String> {
    let opts = crate::modules::io::formats::LoadOptions::default();
    crate::modules::io::formats::load(path, &opts)
        .map(|l| l.field)
        .map_err(|e| e.to_string())
}

/// The field of `VOXFLOW_BENCH_SERVE` mode: the file `VOXFLOW_BENCH_VOLUME`, else the first
/// of `VOXFLOW_BENCH_FIELDS` (an analytic field) at the first of `VOXFLOW_BENCH_SIZES`.
fn serve_field() -> Result<ScalarField, String> {
    if let Some(path) = std::env::var_os("VOXFLOW_BENCH_VOLUME") {
        return load_field(Path::new(&path));
    }
    let name = env_list("VOXFLOW_BENCH_FIELDS")
        .and_then(|l| l.into_iter().next())
        .ok_or("VOXFLOW_BENCH_SERVE needs VOXFLOW_BENCH_VOLUME or VOXFLOW_BENCH_FIELDS")?;
    let n = env_list("VOXFLOW_BENCH_SIZES")
        .and_then(|l| l.first().and_then(|s| s.parse::<usize>().ok()))
        .filter(|&n| n >= 2)
        .ok_or("VOXFLOW_BENCH_SERVE with a field needs VOXFLOW_BENCH_SIZES (n ≥ 2)")?;
    make_field(&name, n).map(|(f, _, _)| f)
}

/// `VOXFLOW_BENCH_SERVE=1 voxflow bench isosurface`: loads one field ([`serve_field`]), then
/// answers each line `ISO THREADS` of standard input with one extraction (marching cubes,
/// gradient normals, no index: the node's first run) and one line `ms cpu_ms triangles
/// vertices` on standard output, until the input ends. `benches/compare_vtk.py` drives it so
/// that every voxflow run sits right beside a Flying Edges run of the same isovalue and thread
/// count, and their ratio is taken pair by pair (the machines here change speed by 1.5–3×
/// from one minute to the next).
///
/// `ISO pair` runs two one-thread extractions at once, one on each of two threads, and
/// answers with the wall time of both: two over one at its best, for this work on this
/// machine (no split, no join; what two busy cores cost each other).
pub fn serve() -> Result<(), String> {
    use std::io::BufRead;
    let field = serve_field()?;
    let never = || false;
    let mut pair_pool: Option<rayon::ThreadPool> = None;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    writeln!(out, "ready {:?}", field.dims()).map_err(|e| e.to_string())?;
    out.flush().map_err(|e| e.to_string())?;
    for (no, line) in std::io::stdin().lock().lines().enumerate() {
        let line = line.map_err(|e| format!("stdin: {e}"))?;
        let mut it = line.split_whitespace();
        let (Some(iso), Some(threads), None) = (it.next(), it.next(), it.next()) else {
            return Err(format!(
                "stdin line {}: expected 'ISO THREADS', got '{line}'",
                no + 1
            ));
        };
        let iso: f64 = iso
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("stdin line {}: '{iso}' is not a finite isovalue", no + 1))?;
        let pair = threads == "pair";
        let threads: usize = if pair {
            1
        } else {
            threads.parse().ok().filter(|&t| t > 0).ok_or_else(|| {
                format!(
                    "stdin line {}: '{threads}' is not a thread count or 'pair'",
                    no + 1
                )
            })?
        };
        let opts = mc_gradient(threads);
        let run = || extract(&field, iso, &opts, None, &never).map_err(|e| e.to_string());
        if pair && pair_pool.is_none() {
            let p = rayon::ThreadPoolBuilder::new().num_threads(2).build();
            pair_pool = Some(p.map_err(|e| format!("thread pool: {e}"))?);
        }
        let c0 = crate::util::process_cpu_ns();
        let t0 = Instant::now();
        let r = match &pair_pool {
            Some(p) if pair => {
                let (a, b) = p.install(|| rayon::join(run, run));
                b?;
                a?
            }
            _ => run()?,
        };
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let cpu = cpu_ms_since(c0);
        let (t, v) = (r.mesh.triangle_count(), r.mesh.vertex_count());
        drop(r);
        writeln!(out, "{ms:.4} {cpu:.4} {t} {v}").map_err(|e| e.to_string())?;
        out.flush().map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// CPU time of this process so far (all its threads), nanoseconds: the sum of the run times in
/// `/proc/self/task/*/schedstat` (Linux). `None` elsewhere.
fn cpu_ms_since(c0: Option<u64>) -> f64 {
    match (c0, crate::util::process_cpu_ns()) {
        (Some(a), Some(b)) => b.saturating_sub(a) as f64 / 1e6,
        _ => f64::NAN,
    }
}

/// Header of `isosurface_memory.csv` (MiB = 2²⁰ bytes).
pub const MEMORY_HEADER: &str =
    "memory,field,n,threads,field_mib,mesh_mib,peak_above_start_mib,kernel_adds_mib,triangles,scratch_kept_mib";

/// Memory of one extraction (see the module doc).
#[derive(Clone, Copy, Debug)]
pub struct MemoryRow {
    pub threads: usize,
    pub field_mib: f64,
    pub mesh_mib: f64,
    /// Peak resident memory during the call above the resident memory before it.
    pub peak_above_start_mib: f64,
    /// `peak_above_start − mesh`: what the kernel holds at its peak besides the output.
    pub kernel_adds_mib: f64,
    pub triangles: usize,
    /// Slab buffers kept after the call for the next one (measured from none kept before).
    pub scratch_kept_mib: f64,
}

impl MemoryRow {
    pub fn line(&self, field: &str, n: usize) -> String {
        format!(
            "memory,{field},{n},{},{:.1},{:.1},{:.1},{:.1},{},{:.1}",
            self.threads,
            self.field_mib,
            self.mesh_mib,
            self.peak_above_start_mib,
            self.kernel_adds_mib,
            self.triangles,
            self.scratch_kept_mib
        )
    }
}

/// A `kB` line of `/proc/self/status`, bytes.
fn status_bytes(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let l = s.lines().find(|l| l.starts_with(key))?;
    let kb: u64 = l[key.len()..]
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb * 1024)
}

/// Measures one extraction's peak resident memory; `None` where the system does not tell.
fn memory_of_extraction(
    field: &ScalarField,
    iso: f64,
    threads: usize,
) -> Result<Option<MemoryRow>, String> {
    const MIB: f64 = (1u64 << 20) as f64;
    // Measured cold: slab buffers kept from earlier calls would be counted before the call.
    super::mc::release_scratch();
    // "5" resets the peak resident set size to the current one (Linux ≥ 4.0).
    if std::fs::write("/proc/self/clear_refs", "5").is_err() {
        return Ok(None);
    }
    let (Some(start), Some(_)) = (status_bytes("VmRSS:"), status_bytes("VmHWM:")) else {
        return Ok(None);
    };
    let out =
        extract(field, iso, &mc_gradient(threads), None, &|| false).map_err(|e| e.to_string())?;
    let Some(peak) = status_bytes("VmHWM:") else {
        return Ok(None);
    };
    let m = &out.mesh;
    let mesh = (m.positions.len() * 12 + m.normals.len() * 12 + m.indices.len() * 4) as f64;
    let above = peak.saturating_sub(start) as f64;
    Ok(Some(MemoryRow {
        threads,
        field_mib: (field.len() * field.voxel_type().size()) as f64 / MIB,
        mesh_mib: mesh / MIB,
        peak_above_start_mib: above / MIB,
        kernel_adds_mib: (above - mesh) / MIB,
        triangles: m.triangle_count(),
        scratch_kept_mib: super::mc::scratch_bytes() as f64 / MIB,
    }))
}
