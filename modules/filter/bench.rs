//! Run-time benchmark of the filter kernels (the data behind `voxflow bench filters`).
//!
//! Each filter runs on a CT-like u16 field of N³ voxels (spacing 1 × 1 × 1.5, a smooth
//! function plus hash noise), N = 128 and 256 (quick: 64 and 128). Each case runs once to warm
//! up, then repeatedly until it has at least 3 runs and 0.3 s (quick: 0.1 s) of samples, at most
//! 15 runs; the row reports the median wall time and the throughput in output voxels per second
//! (for every filter but resample and crop, output = input voxels). Threads: rayon's global pool.

use std::fmt;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use voxflow::data::{ScalarField, VoxelType};

use super::*;

/// One benchmark measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct FilterBenchRow {
    /// Filter type id, e.g. `filter.smooth`.
    pub filter: String,
    /// The params, in words (e.g. `sigma 1.5 (world), Clamp`).
    pub case: String,
    pub input_type: VoxelType,
    pub input_dims: [usize; 3],
    pub output_dims: [usize; 3],
    pub threads: usize,
    pub runs: usize,
    pub median_ms: f64,
    /// Output voxels per second, in millions.
    pub mvoxels_per_s: f64,
}

fn dims_str(d: [usize; 3]) -> String {
    format!("{}x{}x{}", d[0], d[1], d[2])
}

impl fmt::Display for FilterBenchRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<26} {:<40} {} {:>12} -> {:<12} {:>9.2} ms {:>9.1} Mvox/s ({} runs, {} threads)",
            self.filter,
            self.case,
            self.input_type.name(),
            dims_str(self.input_dims),
            dims_str(self.output_dims),
            self.median_ms,
            self.mvoxels_per_s,
            self.runs,
            self.threads
        )
    }
}

/// The benchmark field: N³ u16 voxels, values in 0..4095.
pub fn bench_field(n: usize) -> ScalarField {
    let c = 0.5 * (n as f64 - 1.0);
    let f = move |p: [f64; 3]| {
        let (x, y, z) = (p[0] - c, p[1] - c, p[2] / 1.5 - c);
        let r = (x * x + y * y + z * z).sqrt() / c;
        let smooth = 1500.0 + 1200.0 * (6.0 * r).cos() * (-r).exp();
        // Deterministic noise from the position.
        let h = ((p[0] * 73856093.0 + p[1] * 19349663.0 + p[2] * 83492791.0) as i64 as u64)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
        smooth + ((h >> 40) % 200) as f64
    };
    // A fixed, valid geometry: this cannot fail.
    ScalarField::from_fn::<u16>([n; 3], [1.0, 1.0, 1.5], [0.0; 3], f).expect("bench field")
}

fn time<R>(min_s: f64, mut op: impl FnMut() -> R) -> (usize, f64) {
    drop(op());
    let mut samples = Vec::new();
    let start = Instant::now();
    while samples.len() < 3 || (start.elapsed().as_secs_f64() < min_s && samples.len() < 15) {
        let t = Instant::now();
        let r = op();
        samples.push(t.elapsed().as_secs_f64() * 1e3);
        drop(r);
    }
    samples.sort_by(|a, b| a.total_cmp(b));
    let m = samples.len();
    let median = if m % 2 == 1 {
        samples[m / 2]
    } else {
        0.5 * (samples[m / 2 - 1] + samples[m / 2])
    };
    (m, median)
}

/// Runs every filter on each size; `min_s` is the minimum sampling time per case.
pub fn run_bench_sizes(sizes: &[usize], min_s: f64) -> Vec<FilterBenchRow> {
    let mut rows = Vec::new();
    let threads = rayon::current_num_threads();
    for &n in sizes {
        let f = bench_field(n);
        let g = window(
            &f,
            &WindowParams {
                mode: WindowMode::Cast,
                output_type: OutputType::F32,
            },
        )
        .expect("bench cast");
        let mut push = |filter: &str, case: String, out: &ScalarField, runs: usize, ms: f64| {
            rows.push(FilterBenchRow {
                filter: filter.to_string(),
                case,
                input_type: f.voxel_type(),
                input_dims: f.dims(),
                output_dims: out.dims(),
                threads,
                runs,
                median_ms: ms,
                mvoxels_per_s: out.len() as f64 / (ms * 1e-3) / 1e6,
            });
        };
        type Op<'a> = Box<dyn Fn() -> Result<ScalarField, FilterError> + 'a>;
        let iso = ResampleTarget::Spacing([1.0; 3]);
        let q = n as f64;
        let fref = &f;
        let cases: Vec<(&str, String, Op)> = vec![
            (
                "filter.resample",
                "Linear, to isotropic spacing 1".into(),
                Box::new(|| {
                    resample(
                        &f,
                        &ResampleParams {
                            target: iso,
                            interpolation: Interpolation::Linear,
                            output_type: OutputType::F32,
                        },
                    )
                }),
            ),
            (
                "filter.resample",
                "Cubic, to isotropic spacing 1".into(),
                Box::new(|| {
                    resample(
                        &f,
                        &ResampleParams {
                            target: iso,
                            interpolation: Interpolation::Cubic,
                            output_type: OutputType::F32,
                        },
                    )
                }),
            ),
            (
                "filter.smooth",
                "sigma 1.5 (world), Clamp".into(),
                Box::new(|| {
                    smooth(
                        &f,
                        &SmoothParams {
                            sigma: [1.5; 3],
                            ..Default::default()
                        },
                    )
                }),
            ),
            (
                "filter.smooth",
                "sigma 4 (world), Clamp".into(),
                Box::new(|| {
                    smooth(
                        &f,
                        &SmoothParams {
                            sigma: [4.0; 3],
                            ..Default::default()
                        },
                    )
                }),
            ),
            (
                "filter.gradient_magnitude",
                "central differences, f32 out".into(),
                Box::new(|| gradient_magnitude(&f, &GradientParams::default())),
            ),
            (
                "filter.crop",
                "central half box (index)".into(),
                Box::new(move || {
                    crop(
                        fref,
                        &CropParams {
                            units: Units::Index,
                            min: [q / 4.0; 3],
                            max: [3.0 * q / 4.0 - 1.0; 3],
                        },
                    )
                }),
            ),
            (
                "filter.window",
                "WindowLevel 2000/1500 to u8".into(),
                Box::new(|| {
                    window(
                        &f,
                        &WindowParams {
                            mode: WindowMode::WindowLevel {
                                window: 2000.0,
                                level: 1500.0,
                                to: OutputRange::TypeRange,
                            },
                            output_type: OutputType::U8,
                        },
                    )
                }),
            ),
            (
                "filter.combine",
                "0.5 u16 + 0.5 f32, f32 out".into(),
                Box::new(|| {
                    combine(
                        &f,
                        &g,
                        &CombineParams {
                            a: 0.5,
                            b: 0.5,
                            ..Default::default()
                        },
                    )
                }),
            ),
        ];
        for (filter, case, op) in cases {
            // A filter that fails here would make its row meaningless: skip it, keep the rest.
            let Ok(out) = op() else { continue };
            let (runs, ms) = time(min_s, &op);
            push(filter, case, &out, runs, ms);
        }
    }
    rows
}

/// The benchmark: N = 128, 256 (quick: 64, 128; under 30 s on two cores).
pub fn run_bench(quick: bool) -> Vec<FilterBenchRow> {
    if quick {
        run_bench_sizes(&[64, 128], 0.1)
    } else {
        run_bench_sizes(&[128, 256], 0.3)
    }
}

/// Writes the rows as CSV (one header line, `.` decimal separator).
pub fn write_csv(rows: &[FilterBenchRow], path: &Path) -> std::io::Result<()> {
    let mut s = String::from(
        "filter,case,input_type,input_dims,output_dims,threads,runs,median_ms,mvoxels_per_s\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{},\"{}\",{},{},{},{},{},{:.4},{:.3}\n",
            r.filter,
            r.case.replace('"', "'"),
            r.input_type.name(),
            dims_str(r.input_dims),
            dims_str(r.output_dims),
            r.threads,
            r.runs,
            r.median_ms,
            r.mvoxels_per_s
        ));
    }
    let mut file = std::fs::File::create(path)?;
    file.write_all(s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_runs_every_filter_and_writes_csv() {
        let rows = run_bench_sizes(&[12], 0.0);
        assert_eq!(rows.len(), 8);
        assert!(rows
            .iter()
            .all(|r| r.median_ms >= 0.0 && r.runs >= 3 && r.mvoxels_per_s > 0.0));
        let path =
            std::env::temp_dir().join(format!("voxflow-filter-bench-{}.csv", std::process::id()));
        write_csv(&rows, &path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(text.lines().count(), 9);
        assert!(text.starts_with("filter,case,"));
    }
}
