//! Run time against error for the isosurface kernels (`voxflow bench isosurface`).
//!
//! For each analytic field (sphere SDF, torus SDF, Marschner–Lobb) sampled on `n³` voxels over
//! `[−1, 1]³`, each method and thread count: the median wall time of the extraction alone
//! (field generation and accuracy measurement excluded), triangles, vertices, Mvoxels/s and
//! the distance of the mesh to the true surface in voxel units (see [`super::accuracy`]).
//! One `read_floor` row per field size gives the memory-bandwidth floor: the time to read the
//! whole volume once (a sum over all voxels, one thread). Writes `isosurface.csv`.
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
}

/// CSV header (the first 10 columns are the contract of the issue).
pub const HEADER: &str =
    "method,field,n,isovalue,threads,ms,triangles,vertices,mean_dist,max_dist,mvoxels_per_s,area_rel_error,repeats";

impl BenchRow {
    pub fn csv(&self) -> String {
        format!(
            "{},{},{},{},{},{:.3},{},{},{:.6},{:.6},{:.1},{:.6},{}",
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
            self.repeats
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
    let mut rows = Vec::new();
    let never = || false;
    for &n in sizes {
        for field_name in ["sphere", "torus", "marschner_lobb"] {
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
            });
            for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
                let mname = match method {
                    Method::MarchingCubes => "mc",
                    Method::MarchingTetrahedra => "mt",
                };
                let mut acc: Option<accuracy::Accuracy> = None;
                for &threads in &thread_counts {
                    let opts = IsoOptions {
                        method,
                        normals: Normals::Gradient,
                        threads: Some(threads),
                    };
                    let mut times = Vec::new();
                    let mut last = None;
                    for _ in 0..repeats {
                        let t0 = Instant::now();
                        let out =
                            extract(&field, iso, &opts, None, &never).map_err(|e| e.to_string())?;
                        times.push(t0.elapsed().as_secs_f64() * 1e3);
                        last = Some(out);
                    }
                    let out = last.ok_or("no run")?;
                    let a = match acc {
                        Some(a) => a,
                        None => {
                            let stride = (out.mesh.vertex_count() / 400_000).max(1);
                            let a = accuracy::measure(&out.mesh, &surface, h, stride);
                            acc = Some(a);
                            a
                        }
                    };
                    let ms = median(times);
                    let row = BenchRow {
                        method: mname.into(),
                        field: field_name.into(),
                        n,
                        isovalue: iso,
                        threads,
                        ms,
                        triangles: out.mesh.triangle_count(),
                        vertices: out.mesh.vertex_count(),
                        mean_dist: a.mean_dist,
                        max_dist: a.max_dist,
                        mvoxels_per_s: (n * n * n) as f64 / ms / 1e3,
                        area_rel_error: a.area_rel_error.unwrap_or(f64::NAN),
                        repeats,
                    };
                    println!("{}", row.csv());
                    rows.push(row);
                }
            }
        }
    }
    let path = out_dir.join("isosurface.csv");
    let mut f = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    writeln!(f, "{HEADER}").map_err(|e| e.to_string())?;
    for r in &rows {
        writeln!(f, "{}", r.csv()).map_err(|e| e.to_string())?;
    }
    Ok(rows)
}
