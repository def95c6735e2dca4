//! Run-time-against-error benchmark of the filter kernels (the data behind
//! `voxflow bench filters`).
//!
//! Each filter runs on a CT-like u16 field of N³ voxels (spacing 1 × 1 × 1.5, a smooth
//! function plus hash noise), N = 128 and 256 (quick: 64 and 128). Each case runs once to warm
//! up, then repeatedly until it has at least 3 runs and 0.3 s (quick: 0.1 s) of samples, at most
//! 15 runs; the row reports the median wall time and the throughput in output voxels per second
//! (for every filter but resample and crop, output = input voxels). Threads: rayon's global pool.
//!
//! # Error
//! Every row also reports the accuracy of the kernel's output against the straightforward f64
//! implementation of [`super::reference`] on the same input: `max_abs_error` and `rms_error`
//! of `output − reference` in the output's data units, over all output voxels (`reference =
//! full`) or, where the reference is too slow for the size, over every K-th output voxel in
//! linear order (`subset/K`; K = 7 is coprime to every power of two, so the subset visits every
//! x, y and z and includes faces). Integer outputs are compared as stored, against the ideal
//! value saturated to the type's range, so their error includes the rounding (≤ 0.5).
//! `output_min`/`output_max` are the output's finite value range, to read the error relatively.
//!
//! `reference_ms` is the median time of the reference on the same thread pool, sampled like the
//! kernel but stopped after three times the sampling time (so a slow reference may have a single
//! run, `reference_runs`), for the voxels it evaluates: a `subset/K` reference of the whole
//! field would take about K times as long. Only the cubic resampling reference (≈ 0.4 µs per
//! voxel on two cores) and the median's use a subset. The references:
//! resample = per-voxel trilinear ([`ScalarField::sample_index`]) or Catmull-Rom (Hermite form)
//! at the output voxel centres mapped through world space; smooth = three direct 1-D
//! convolutions in f64 (equal to the direct 3-D convolution, see the reference tests);
//! gradient = central/one-sided differences in f64; crop = the box test per input voxel;
//! window, combine and threshold = the per-voxel formulas in f64; median = the sorted window
//! in f64 (a subset above 2²² output voxels for radius 1, above 2¹⁹ for radius 2).

use std::fmt;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use voxflow::data::{Image, ScalarField, VoxelType};
use voxflow::plot::{render, PlotSpec, Series};

use super::reference as r;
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
    pub output_type: VoxelType,
    pub threads: usize,
    pub runs: usize,
    pub median_ms: f64,
    /// Output voxels per second, in millions.
    pub mvoxels_per_s: f64,
    /// Largest `|output − reference|` over the compared voxels, in output data units (NaN when
    /// exactly one of the two is NaN somewhere, ∞ when the reference has another voxel count).
    pub max_abs_error: f64,
    /// Root mean square of `output − reference` over the compared voxels.
    pub rms_error: f64,
    /// The output's finite value range.
    pub output_min: f64,
    pub output_max: f64,
    /// Which output voxels the reference covers: `full`, or `subset/K` (every K-th voxel).
    pub reference: String,
    pub reference_runs: usize,
    /// Median wall time of the reference (for the voxels it covers).
    pub reference_ms: f64,
}

impl FilterBenchRow {
    /// `max_abs_error` relative to the output's value range (absolute when the range is 0).
    pub fn relative_max_error(&self) -> f64 {
        let range = self.output_max - self.output_min;
        if range > 0.0 {
            self.max_abs_error / range
        } else {
            self.max_abs_error
        }
    }
}

fn dims_str(d: [usize; 3]) -> String {
    format!("{}x{}x{}", d[0], d[1], d[2])
}

impl fmt::Display for FilterBenchRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<26} {:<32} {} {:>12} -> {:<12} {:<3} {:>8.2} ms {:>7.1} Mvox/s | err max {:.2e} \
             rms {:.2e} (rel {:.1e}) | ref {:>8.1} ms {} | {} runs, {} threads",
            self.filter,
            self.case,
            self.input_type.name(),
            dims_str(self.input_dims),
            dims_str(self.output_dims),
            self.output_type.name(),
            self.median_ms,
            self.mvoxels_per_s,
            self.max_abs_error,
            self.rms_error,
            self.relative_max_error(),
            self.reference_ms,
            self.reference,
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

/// Samples `op` (already warmed up by the caller) until it has `min_runs` runs and `min_s`
/// seconds, or `max_s` seconds and one run, or 15 runs; returns `(runs, median ms, last result)`.
fn sample<R>(
    min_runs: usize,
    min_s: f64,
    max_s: f64,
    mut op: impl FnMut() -> R,
) -> (usize, f64, R) {
    let mut samples = Vec::new();
    let start = Instant::now();
    let mut last;
    loop {
        let t = Instant::now();
        last = op();
        samples.push(t.elapsed().as_secs_f64() * 1e3);
        let el = start.elapsed().as_secs_f64();
        let enough = (samples.len() >= min_runs && el >= min_s) || el >= max_s;
        if samples.len() >= 15 || enough {
            break;
        }
    }
    samples.sort_by(|a, b| a.total_cmp(b));
    let m = samples.len();
    let median = if m % 2 == 1 {
        samples[m / 2]
    } else {
        0.5 * (samples[m / 2 - 1] + samples[m / 2])
    };
    (m, median, last)
}

/// Reference values at the output voxels of linear index `0, step, 2·step, …`.
struct RefValues {
    step: usize,
    values: Vec<f64>,
}

impl RefValues {
    fn label(&self) -> String {
        if self.step == 1 {
            "full".into()
        } else {
            format!("subset/{}", self.step)
        }
    }
}

/// References slower than a few ns per voxel use a subset above this many output voxels.
const REF_SUBSET_ABOVE: usize = 1 << 22;
/// The subset step (coprime to the power-of-two row lengths of the bench).
const REF_SUBSET_STEP: usize = 7;

/// `(max |out − ref|, rms)` over the reference's voxels (see [`FilterBenchRow::max_abs_error`]).
fn errors(out: &ScalarField, rv: &RefValues) -> (f64, f64) {
    let step = rv.step.max(1);
    if rv.values.len() != out.len().div_ceil(step) {
        return (f64::INFINITY, f64::INFINITY);
    }
    let ty = out.voxel_type();
    let (lo, hi) = r::type_range(ty);
    let (mut max, mut sum2, mut nan) = (0f64, 0f64, false);
    for (q, &want) in rv.values.iter().enumerate() {
        let got = out.voxels().get_f64(q * step);
        // Integer outputs saturate by definition; compare with the saturated ideal value.
        let want = if ty == VoxelType::F32 {
            want
        } else {
            want.clamp(lo, hi)
        };
        if got.is_nan() || want.is_nan() {
            nan |= got.is_nan() != want.is_nan();
            continue;
        }
        let e = (got - want).abs();
        max = max.max(e);
        sum2 += e * e;
    }
    if nan {
        return (f64::NAN, f64::NAN);
    }
    (max, (sum2 / rv.values.len().max(1) as f64).sqrt())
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
        type Op<'a> = Box<dyn Fn() -> Result<ScalarField, FilterError> + 'a>;
        type Ref<'a> = Box<dyn Fn(&ScalarField) -> RefValues + 'a>;
        let (f, g) = (&f, &g);
        let full = |values: Vec<f64>| RefValues { step: 1, values };
        let resample_case = |interp: Interpolation, subset: bool| -> (Op, Ref) {
            let p = ResampleParams {
                target: ResampleTarget::Spacing([1.0; 3]),
                interpolation: interp,
                output_type: OutputType::F32,
            };
            (
                Box::new(move || resample(f, &p)),
                Box::new(move |out: &ScalarField| {
                    let step = if subset && out.len() > REF_SUBSET_ABOVE {
                        REF_SUBSET_STEP
                    } else {
                        1
                    };
                    let values =
                        r::per_voxel(out.dims(), step, |ijk| r::resample_at(f, out, interp, ijk));
                    RefValues { step, values }
                }),
            )
        };
        let smooth_case = |sigma: f64| -> (Op, Ref) {
            let p = SmoothParams {
                sigma: [sigma; 3],
                ..Default::default()
            };
            let q = p.clone();
            (
                Box::new(move || smooth(f, &p)),
                Box::new(move |_: &ScalarField| full(r::smooth_separable(f, &q))),
            )
        };
        let q = n as f64;
        let crop_p = CropParams {
            units: Units::Index,
            min: [q / 4.0; 3],
            max: [3.0 * q / 4.0 - 1.0; 3],
        };
        let wl = WindowMode::WindowLevel {
            window: 2000.0,
            level: 1500.0,
            to: OutputRange::TypeRange,
        };
        let (ca, cb) = (0.5, 0.5);
        let median5 = MedianParams {
            radius: [2; 3],
            ..Default::default()
        };
        let thr = ThresholdParams {
            lower: Some(1000.0),
            upper: Some(3000.0),
            ..Default::default()
        };
        let (median5, thr) = (&median5, &thr);
        let (lin_op, lin_ref) = resample_case(Interpolation::Linear, false);
        let (cub_op, cub_ref) = resample_case(Interpolation::Cubic, true);
        let (s15_op, s15_ref) = smooth_case(1.5);
        let (s4_op, s4_ref) = smooth_case(4.0);
        let cases: Vec<(&str, String, Op, Ref)> = vec![
            (
                "filter.resample",
                "Linear, to isotropic spacing 1".into(),
                lin_op,
                lin_ref,
            ),
            (
                "filter.resample",
                "Cubic, to isotropic spacing 1".into(),
                cub_op,
                cub_ref,
            ),
            (
                "filter.smooth",
                "sigma 1.5 (world), Clamp".into(),
                s15_op,
                s15_ref,
            ),
            (
                "filter.smooth",
                "sigma 4 (world), Clamp".into(),
                s4_op,
                s4_ref,
            ),
            (
                "filter.gradient_magnitude",
                "central differences, f32 out".into(),
                Box::new(move || gradient_magnitude(f, &GradientParams::default())),
                Box::new(move |out: &ScalarField| {
                    full(r::per_voxel(out.dims(), 1, |ijk| r::gradient_at(f, ijk)))
                }),
            ),
            (
                "filter.crop",
                "central half box (index)".into(),
                Box::new({
                    let p = crop_p.clone();
                    move || crop(f, &p)
                }),
                Box::new(move |_: &ScalarField| full(r::crop_values(f, &crop_p))),
            ),
            (
                "filter.window",
                "WindowLevel 2000/1500 to u8".into(),
                Box::new(move || {
                    window(
                        f,
                        &WindowParams {
                            mode: wl,
                            output_type: OutputType::U8,
                        },
                    )
                }),
                Box::new(move |out: &ScalarField| {
                    let range = f.value_range();
                    full(r::per_voxel(out.dims(), 1, |[i, j, k]| {
                        r::window_value(&wl, range, VoxelType::U8, f.value(i, j, k))
                    }))
                }),
            ),
            (
                "filter.combine",
                "0.5 u16 + 0.5 f32, f32 out".into(),
                Box::new(move || {
                    combine(
                        f,
                        g,
                        &CombineParams {
                            a: ca,
                            b: cb,
                            ..Default::default()
                        },
                    )
                }),
                Box::new(move |out: &ScalarField| {
                    full(r::per_voxel(out.dims(), 1, |[i, j, k]| {
                        r::combine_value(ca, cb, f.value(i, j, k), g.value(i, j, k))
                    }))
                }),
            ),
            (
                "filter.median",
                "radius 1 (3×3×3), Clamp, u16 out".into(),
                Box::new(move || median(f, &MedianParams::default())),
                Box::new(move |out: &ScalarField| {
                    let step = if out.len() > REF_SUBSET_ABOVE {
                        REF_SUBSET_STEP
                    } else {
                        1
                    };
                    let p = MedianParams::default();
                    let values = r::per_voxel(out.dims(), step, |ijk| r::median_at(f, &p, ijk));
                    RefValues { step, values }
                }),
            ),
            (
                "filter.median",
                "radius 2 (5×5×5), Clamp, u16 out".into(),
                Box::new(move || median(f, median5)),
                Box::new(move |out: &ScalarField| {
                    let step = if out.len() > REF_SUBSET_ABOVE / 8 {
                        REF_SUBSET_STEP
                    } else {
                        1
                    };
                    let values =
                        r::per_voxel(out.dims(), step, |ijk| r::median_at(f, median5, ijk));
                    RefValues { step, values }
                }),
            ),
            (
                "filter.threshold",
                "[1000, 3000] to u8 mask".into(),
                Box::new(move || threshold(f, thr).map(|t| t.field)),
                Box::new(move |out: &ScalarField| {
                    full(r::per_voxel(out.dims(), 1, |[i, j, k]| {
                        r::threshold_value(thr, f.value(i, j, k))
                    }))
                }),
            ),
        ];
        for (filter, case, op, reference) in cases {
            // A filter that fails here would make its row meaningless: skip it, keep the rest.
            // This first run is also the warm-up.
            let Ok(out) = op() else { continue };
            let (runs, ms, _) = sample(3, min_s, f64::INFINITY, &op);
            let (ref_runs, ref_ms, rv) = sample(3, min_s, 3.0 * min_s, || reference(&out));
            let (max_abs_error, rms_error) = errors(&out, &rv);
            let (output_min, output_max) = out.value_range();
            rows.push(FilterBenchRow {
                filter: filter.to_string(),
                case,
                input_type: f.voxel_type(),
                input_dims: f.dims(),
                output_dims: out.dims(),
                output_type: out.voxel_type(),
                threads,
                runs,
                median_ms: ms,
                mvoxels_per_s: out.len() as f64 / (ms * 1e-3) / 1e6,
                max_abs_error,
                rms_error,
                output_min,
                output_max,
                reference: rv.label(),
                reference_runs: ref_runs,
                reference_ms: ref_ms,
            });
        }
    }
    rows
}

/// The benchmark: N = 128, 256 (quick: 64, 128).
pub fn run_bench(quick: bool) -> Vec<FilterBenchRow> {
    if quick {
        run_bench_sizes(&[64, 128], 0.1)
    } else {
        run_bench_sizes(&[128, 256], 0.3)
    }
}

/// The CSV header line of [`write_csv`] (without the newline).
pub const CSV_HEADER: &str = "filter,case,input_type,input_dims,output_dims,threads,runs,\
median_ms,mvoxels_per_s,output_type,output_min,output_max,max_abs_error,rms_error,reference,\
reference_runs,reference_ms";

/// Writes the rows as CSV (one header line, `.` decimal separator; errors in `{:e}` notation).
pub fn write_csv(rows: &[FilterBenchRow], path: &Path) -> std::io::Result<()> {
    let mut s = format!("{CSV_HEADER}\n");
    for r in rows {
        s.push_str(&format!(
            "{},\"{}\",{},{},{},{},{},{:.4},{:.3},{},{},{},{:.6e},{:.6e},{},{},{:.4}\n",
            r.filter,
            r.case.replace('"', "'"),
            r.input_type.name(),
            dims_str(r.input_dims),
            dims_str(r.output_dims),
            r.threads,
            r.runs,
            r.median_ms,
            r.mvoxels_per_s,
            r.output_type.name(),
            r.output_min,
            r.output_max,
            r.max_abs_error,
            r.rms_error,
            r.reference,
            r.reference_runs,
            r.reference_ms
        ));
    }
    let mut file = std::fs::File::create(path)?;
    file.write_all(s.as_bytes())
}

/// Errors below this (relative to the output's value range) are drawn at it on the log axis.
pub const PLOT_ERROR_FLOOR: f64 = 1e-9;

/// Run time against error: x = median ms (log), y = `max_abs_error` relative to the output's
/// value range (log, exact results drawn at [`PLOT_ERROR_FLOOR`]), one series per filter case,
/// points labelled by the size N.
pub fn plot(rows: &[FilterBenchRow]) -> Image {
    let mut series: Vec<Series> = Vec::new();
    for r in rows {
        let name = format!("{} | {}", r.filter, r.case);
        // NaN (a broken kernel) stays NaN: the plot skips the point rather than hiding it.
        let y = r.relative_max_error();
        let y = if y.is_nan() {
            y
        } else {
            y.max(PLOT_ERROR_FLOOR)
        };
        voxflow::plot::add_point(
            &mut series,
            &name,
            (r.median_ms, y),
            r.input_dims[0].to_string(),
        );
    }
    // Legend: `smooth sigma 1.5 (world)` (short filter id, the case up to its first comma
    // outside brackets),
    // unless that makes two series alike.
    let short = |full: &str| {
        let (filter, case) = full.split_once(" | ").unwrap_or((full, ""));
        let filter = filter.trim_start_matches("filter.");
        let filter = filter.strip_suffix("_magnitude").unwrap_or(filter);
        // The first comma outside brackets: "threshold [1000, 3000]" had read "threshold [1000".
        let mut depth = 0i32;
        let cut = case
            .char_indices()
            .find(|&(_, c)| {
                match c {
                    '[' | '(' => depth += 1,
                    ']' | ')' => depth -= 1,
                    _ => {}
                }
                c == ',' && depth == 0
            })
            .map_or(case.len(), |(i, _)| i);
        format!("{filter} {}", &case[..cut])
    };
    let names: Vec<String> = series.iter().map(|s| short(&s.name)).collect();
    let unique = (0..names.len()).all(|i| !names[..i].contains(&names[i]));
    for (s, n) in series.iter_mut().zip(names) {
        s.name = if unique {
            n
        } else {
            s.name.replacen(" | ", " ", 1)
        };
    }
    let threads = rows.first().map_or(0, |r| r.threads);
    render(&PlotSpec {
        title: format!(
            "filters: run time against error vs f64 reference ({threads} threads, labels = N)"
        ),
        x_label: "median kernel time [ms]".into(),
        y_label: format!("max |error| / output value range (0 drawn at {PLOT_ERROR_FLOOR:e})"),
        x_log: true,
        y_log: true,
        series,
        width: 1000,
        height: 680,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_runs_every_filter_and_writes_csv() {
        let rows = run_bench_sizes(&[12], 0.0);
        assert_eq!(rows.len(), 11);
        assert!(rows
            .iter()
            .all(|r| r.median_ms >= 0.0 && r.runs >= 3 && r.mvoxels_per_s > 0.0));
        assert!(rows
            .iter()
            .all(|r| r.reference == "full" && r.reference_runs >= 1));
        let path =
            std::env::temp_dir().join(format!("voxflow-filter-bench-{}.csv", std::process::id()));
        write_csv(&rows, &path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(text.lines().count(), 12);
        assert!(text.starts_with("filter,case,"));
        let cols = CSV_HEADER.split(',').count();
        // Every row has the header's columns (commas inside the quoted `case` do not count).
        let fields = |l: &str| {
            l.split('"')
                .step_by(2)
                .map(|s| s.matches(',').count())
                .sum::<usize>()
                + 1
        };
        assert!(text.lines().all(|l| fields(l) == cols), "{text}");
        let img = plot(&rows);
        assert_eq!(img.pixels.len(), (img.width * img.height) as usize);
        if let Some(p) = std::env::var_os("VOXFLOW_FILTER_PLOT") {
            img.save_png(Path::new(&p)).unwrap();
        }
    }

    #[test]
    fn errors_are_within_the_kernels_precision() {
        // f32 kernels: round-off of f32 weights and accumulation, ≤ 1e-5 of the value range
        // (values ≤ ~4100); crop is a copy; u8 window: rounding only.
        for r in run_bench_sizes(&[20], 0.0) {
            let bound = match (r.filter.as_str(), r.output_type) {
                ("filter.crop" | "filter.median" | "filter.threshold", _) => 0.0,
                (_, VoxelType::F32) => 1e-5 * (r.output_max - r.output_min).max(1.0),
                _ => 0.5 + 1e-9,
            };
            assert!(
                r.max_abs_error <= bound && r.rms_error <= r.max_abs_error,
                "{r}: bound {bound}"
            );
        }
    }

    #[test]
    fn errors_count_nan_and_length_mismatches() {
        let f = ScalarField::new(
            [3, 1, 1],
            [1.0; 3],
            [0.0; 3],
            voxflow::data::Voxels::F32(vec![1.0, f32::NAN, 3.0]),
        )
        .unwrap();
        let rv = |step, values| RefValues { step, values };
        assert_eq!(
            errors(&f, &rv(1, vec![1.5, f64::NAN, 3.0])),
            (0.5, (0.25f64 / 3.0).sqrt())
        );
        assert!(errors(&f, &rv(1, vec![1.0, 2.0, 3.0])).0.is_nan());
        assert_eq!(errors(&f, &rv(1, vec![1.0])).0, f64::INFINITY);
        assert_eq!(errors(&f, &rv(2, vec![1.0, 4.0])), (1.0, 0.5f64.sqrt()));
    }
}
