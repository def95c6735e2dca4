//! Run time against error for the mesh tools (`voxflow bench mesh`): marching cubes of an
//! analytic field, then Taubin smoothing and quadric simplification at several ratios, each
//! timed (median of `repeats`, the tool alone) and measured against the true surface.
//!
//! Fields on `n³` voxels over `[−1, 1]³` (as in `voxflow bench isosurface`): the sphere SDF
//! (R = 0.7), the torus SDF (R = 0.55, r = 0.25), and `sphere_mask`, the same sphere as a
//! binary u8 mask (0/255, iso 127.5): the stair-stepped mesh of a segmentation, which is what
//! smoothing is for. Distances are in voxels: to the analytic surface at vertices (`mean_dist`,
//! `max_dist`) and triangle centroids (`max_centroid_dist`: the error between the vertices,
//! which is what simplification adds, since its vertices stay on the input), and to the input
//! mesh (`hausdorff_to_input`, `mean_to_input`: see [`super::distance`]). `volume_rel_change`
//! is the enclosed volume relative to the extracted mesh's. Writes `mesh.csv`.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use voxflow::data::{Mesh, ScalarField};

use super::accuracy::{self, Surface};
use super::mc::{extract, IsoOptions, Method, Normals};
use super::simplify::{simplify, SimplifyParams, Target};
use super::smooth::{taubin, SmoothParams};
use super::{distance, topology};

/// One row of `mesh.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshBenchRow {
    /// `mc`, `smooth`, `simplify` or `smooth+simplify`.
    pub method: String,
    pub field: String,
    pub n: usize,
    /// Simplification ratio (1 where nothing was simplified).
    pub ratio: f64,
    /// Smoothing iterations (0 where none).
    pub iterations: u32,
    pub triangles: usize,
    /// Median milliseconds of the step alone.
    pub ms: f64,
    pub mean_dist: f64,
    pub max_dist: f64,
    pub max_centroid_dist: f64,
    pub hausdorff_to_input: f64,
    pub mean_to_input: f64,
    pub volume_rel_change: f64,
    pub closed_manifold: bool,
    pub repeats: usize,
}

/// CSV header.
pub const HEADER: &str = "method,field,n,ratio,iterations,triangles,ms,mean_dist,max_dist,max_centroid_dist,hausdorff_to_input,mean_to_input,volume_rel_change,closed_manifold,repeats";

impl MeshBenchRow {
    pub fn csv(&self) -> String {
        format!(
            "{},{},{},{},{},{},{:.3},{:.5},{:.5},{:.5},{:.5},{:.5},{:.3e},{},{}",
            self.method,
            self.field,
            self.n,
            self.ratio,
            self.iterations,
            self.triangles,
            self.ms,
            self.mean_dist,
            self.max_dist,
            self.max_centroid_dist,
            self.hausdorff_to_input,
            self.mean_to_input,
            self.volume_rel_change,
            self.closed_manifold,
            self.repeats
        )
    }
}

const C: [f64; 3] = [0.0123, -0.0311, 0.0217];

fn make(name: &str, n: usize) -> Result<(ScalarField, Surface, f64), String> {
    let h = 2.0 / (n - 1) as f64;
    let sphere = Surface::Sphere {
        center: C,
        radius: 0.7,
    };
    let e = |e: voxflow::data::FieldError| e.to_string();
    Ok(match name {
        "sphere" => (
            ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
                accuracy::sphere_sdf(p, C, 0.7)
            })
            .map_err(e)?,
            sphere,
            0.0,
        ),
        "torus" => (
            ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
                accuracy::torus_sdf(p, C, 0.55, 0.25)
            })
            .map_err(e)?,
            Surface::Torus {
                center: C,
                big: 0.55,
                small: 0.25,
            },
            0.0,
        ),
        _ => (
            ScalarField::from_fn::<u8>([n; 3], [h; 3], [-1.0; 3], |p| {
                if accuracy::sphere_sdf(p, C, 0.7) < 0.0 {
                    255.0
                } else {
                    0.0
                }
            })
            .map_err(e)?,
            sphere,
            127.5,
        ),
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Times `f` `repeats` times; the median and the last result.
fn timed<T>(repeats: usize, mut f: impl FnMut() -> Result<T, String>) -> Result<(f64, T), String> {
    let mut t = Vec::new();
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let t0 = Instant::now();
        let r = f()?;
        t.push(t0.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    Ok((median(t), last.ok_or("no run")?))
}

#[allow(clippy::too_many_arguments)]
fn row(
    method: &str,
    field: &str,
    n: usize,
    ratio: f64,
    iterations: u32,
    ms: f64,
    mesh: &Mesh,
    input: Option<&Mesh>,
    reference_volume: f64,
    surface: &Surface,
    h: f64,
    repeats: usize,
) -> MeshBenchRow {
    let a = accuracy::measure(mesh, surface, h, 1);
    let d = input.map(|i| distance::mesh_distance(i, mesh));
    let topo = topology::check(mesh);
    if !topo.is_closed_manifold() {
        eprintln!("{method} {field} {n} ratio {ratio}: not a closed manifold: {topo:?}");
    }
    MeshBenchRow {
        method: method.into(),
        field: field.into(),
        n,
        ratio,
        iterations,
        triangles: mesh.triangle_count(),
        ms,
        mean_dist: a.mean_dist,
        max_dist: a.max_dist,
        max_centroid_dist: a.max_centroid_dist,
        hausdorff_to_input: d.map_or(f64::NAN, |d| d.hausdorff / h),
        mean_to_input: d.map_or(f64::NAN, |d| d.mean / h),
        volume_rel_change: topology::signed_volume(mesh) / reference_volume - 1.0,
        closed_manifold: topo.is_closed_manifold(),
        repeats,
    }
}

/// Simplification ratios measured.
pub const RATIOS: [f64; 4] = [0.5, 0.25, 0.1, 0.05];

/// Runs the benchmark and writes `out_dir/mesh.csv`. `quick`: 128³ only (well under a
/// minute here); the full run adds 256³, where the requirement is checked
/// (simplification to 10 % stays within 0.5 voxel of the true sphere).
pub fn run_bench(quick: bool, out_dir: &Path) -> Result<Vec<MeshBenchRow>, String> {
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let sizes: &[usize] = if quick { &[128] } else { &[128, 256] };
    let never = || false;
    let mut rows = Vec::new();
    let smooth = SmoothParams::default();
    for &n in sizes {
        let repeats = if n >= 256 { 3 } else { 5 };
        for field in ["sphere", "torus", "sphere_mask"] {
            let (f, surface, iso) = make(field, n)?;
            let h = f.spacing()[0];
            let opts = IsoOptions {
                method: Method::MarchingCubes,
                normals: Normals::Gradient,
                threads: None,
            };
            let (ms, out) = timed(repeats, || {
                extract(&f, iso, &opts, None, &never).map_err(|e| e.to_string())
            })?;
            let m = out.mesh;
            let v0 = topology::signed_volume(&m);
            let mut emit = |r: MeshBenchRow| {
                println!("{}", r.csv());
                rows.push(r);
            };
            emit(row(
                "mc", field, n, 1.0, 0, ms, &m, None, v0, &surface, h, repeats,
            ));
            let (ms, sm) = timed(repeats, || Ok(taubin(&m, &smooth)))?;
            emit(row(
                "smooth",
                field,
                n,
                1.0,
                smooth.iterations,
                ms,
                &sm,
                Some(&m),
                v0,
                &surface,
                h,
                repeats,
            ));
            for ratio in RATIOS {
                let p = SimplifyParams {
                    target: Target::Ratio(ratio),
                    ..Default::default()
                };
                let (ms, s) = timed(repeats, || simplify(&m, &p))?;
                emit(row(
                    "simplify",
                    field,
                    n,
                    ratio,
                    0,
                    ms,
                    &s.mesh,
                    Some(&m),
                    v0,
                    &surface,
                    h,
                    repeats,
                ));
            }
            let p = SimplifyParams {
                target: Target::Ratio(0.1),
                ..Default::default()
            };
            let (ms, s) = timed(repeats, || simplify(&sm, &p))?;
            emit(row(
                "smooth+simplify",
                field,
                n,
                0.1,
                smooth.iterations,
                ms,
                &s.mesh,
                Some(&m),
                v0,
                &surface,
                h,
                repeats,
            ));
        }
    }
    let path = out_dir.join("mesh.csv");
    let mut f = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    writeln!(f, "{HEADER}").map_err(|e| e.to_string())?;
    for r in &rows {
        writeln!(f, "{}", r.csv()).map_err(|e| e.to_string())?;
    }
    Ok(rows)
}

/// The requirement on the rows of a full run: simplified to 10 % on the 256³ sphere,
/// vertices and triangle centroids within 0.5 voxel of the true surface. `None` when the
/// rows do not include that case (a quick run).
pub fn requirement(rows: &[MeshBenchRow]) -> Option<(bool, f64)> {
    let r = rows
        .iter()
        .find(|r| r.method == "simplify" && r.field == "sphere" && r.n == 256 && r.ratio == 0.1)?;
    let d = r.max_dist.max(r.max_centroid_dist);
    Some((d < 0.5, d))
}
