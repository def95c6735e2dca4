//! Run time against error for volume rendering (`voxflow bench volume`).
//!
//! For each scene (Marschner–Lobb 256³, fm 6, α 0.25 on [−1, 1]³ at 512² with a banded and a
//! step-edge transfer function; the MNI152 brain when `VOXFLOW_DATA` is set) and each method
//! (raycaster: `post`, `pre-class`, `preint`, `adaptive`, the other modes; texture slicing:
//! `slicing3d`, `slicing2d` through `voxflow::render::slicing`), over steps, skipping and
//! blending precision: the median frame time (render + readback, after a warm-up frame), the
//! RMSE and largest error in RGBA 0–1 against the CPU f64 reference (`render_reference`, which
//! integrates from the transfer function's control points), and the number of field samples
//! the rays took (read from a per-pixel count target; the raycaster's methods only). Writes
//! `volume.csv` and `volume.png` (error against time).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use voxflow::data::{
    Classification, ControlPoint, Filtering, Image, Renderable, Sampling, ScalarField,
    TransferFunction, VolumeMode, VolumeRenderable, VolumeStyle,
};
use voxflow::render::slicing::{render_volume_slicing, BlendTarget, SlicingMethod, SlicingOptions};
use voxflow::render::{
    render_reference, render_scene, render_scene_counted, CameraParams, RenderContext,
};

/// One row of `volume.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchRow {
    pub scene: String,
    pub method: String,
    pub mode: String,
    pub step: f64,
    pub blend_bits: u32,
    pub skipping: bool,
    pub width: u32,
    pub height: u32,
    /// Median frame time, milliseconds.
    pub ms: f64,
    pub rmse: f64,
    pub max_err: f64,
    /// Field samples over all rays (0 where not counted).
    pub samples: u64,
    /// Adaptive tolerance (0 for fixed steps).
    pub tolerance: f64,
    pub frames: usize,
    /// Mean process CPU time per frame (all threads), milliseconds; 0 where not measured.
    pub cpu_ms: f64,
    /// RMSE over the RGB of the pixels either image draws (not pure background): `rmse`
    /// averages over every pixel and the alpha channel too, which the background and an
    /// opaque alpha make look about twice as good as the colour error where the volume is.
    pub rmse_fg: f64,
}

/// CSV header; the first 11 columns are the contract of issue 7.
pub const HEADER: &str =
    "scene,method,step,blend_bits,skipping,width,height,ms,rmse,max_err,samples,mode,tolerance,frames,cpu_ms,rmse_fg";

impl BenchRow {
    pub fn csv(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{:.3},{:.6},{:.6},{},{},{},{},{:.0},{:.6}",
            self.scene,
            self.method,
            self.step,
            self.blend_bits,
            self.skipping,
            self.width,
            self.height,
            self.ms,
            self.rmse,
            self.max_err,
            self.samples,
            self.mode,
            self.tolerance,
            self.frames,
            self.cpu_ms,
            self.rmse_fg
        )
    }
}

/// RMSE over the RGB channels (0–1) of the pixels where `a` or `b` is not `background`.
pub fn foreground_rmse(a: &Image, b: &Image, background: [u8; 3]) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        if p[..3] == background && q[..3] == background {
            continue;
        }
        for c in 0..3 {
            let d = (p[c] as f64 - q[c] as f64) / 255.0;
            sum += d * d;
        }
        n += 3;
    }
    (sum / n.max(1) as f64).sqrt()
}

/// RMSE and largest per-channel error in RGBA 0–1, over every pixel.
pub fn image_error(a: &Image, b: &Image) -> (f64, f64) {
    let (mut sum, mut max) = (0.0f64, 0.0f64);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..4 {
            let d = (p[c] as f64 - q[c] as f64) / 255.0;
            sum += d * d;
            max = max.max(d.abs());
        }
    }
    let n = (a.pixels.len() * 4).max(1) as f64;
    ((sum / n).sqrt(), max)
}

fn marschner_lobb(n: usize) -> Result<Arc<ScalarField>, String> {
    let p = crate::modules::source::analytic::AnalyticParams {
        dims: [n; 3],
        ..Default::default()
    };
    crate::modules::source::analytic::generate(&p).map(Arc::new)
}

fn tf(
    range: (f64, f64),
    pts: &[(f64, [f32; 3], f32)],
    unit: f64,
) -> Result<Arc<TransferFunction>, String> {
    let points = pts
        .iter()
        .map(|&(x, rgb, opacity)| ControlPoint { x, rgb, opacity })
        .collect();
    TransferFunction::new(range, points, unit).map(Arc::new)
}

/// A smooth band around the Marschner–Lobb mid-level (opacity per 0.05 world units).
fn band_tf() -> Result<Arc<TransferFunction>, String> {
    tf(
        (0.0, 1.0),
        &[
            (0.0, [0.1, 0.2, 0.6], 0.0),
            (0.35, [0.1, 0.4, 0.9], 0.0),
            (0.5, [0.3, 0.7, 0.9], 0.12),
            (0.65, [0.95, 0.6, 0.2], 0.02),
            (1.0, [1.0, 0.9, 0.6], 0.02),
        ],
        0.05,
    )
}

/// A step edge at 0.6: transparent below, 0.1 per 0.05 world units above.
fn edge_tf() -> Result<Arc<TransferFunction>, String> {
    tf(
        (0.0, 1.0),
        &[
            (0.0, [0.2, 0.4, 0.9], 0.0),
            (0.6, [0.2, 0.4, 0.9], 0.0),
            (0.6, [1.0, 0.8, 0.4], 0.1),
            (1.0, [1.0, 0.8, 0.4], 0.1),
        ],
        0.05,
    )
}

/// Skin and brain on the MNI T1 template (as `projects/mri_volume.ron`).
fn brain_tf() -> Result<Arc<TransferFunction>, String> {
    tf(
        (0.0, 255.0),
        &[
            (0.0, [0.0; 3], 0.0),
            (0.1, [0.9, 0.7, 0.55], 0.0),
            (0.2, [0.9, 0.7, 0.55], 0.02),
            (0.3, [0.9, 0.7, 0.55], 0.0),
            (0.45, [0.8, 0.5, 0.45], 0.0),
            (0.6, [0.95, 0.8, 0.75], 0.25),
            (1.0, [1.0; 3], 0.6),
        ],
        1.0,
    )
}

/// The piecewise-linear function through the 256-entry LUT of `t` (what a 256-entry table
/// read with linear interpolation evaluates).
fn lut256(t: &TransferFunction) -> Result<Arc<TransferFunction>, String> {
    let lut = t.lut();
    let n = lut.len();
    let points = lut
        .iter()
        .enumerate()
        .map(|(i, c)| ControlPoint {
            x: i as f64 / (n - 1) as f64,
            rgb: [c[0], c[1], c[2]],
            opacity: c[3],
        })
        .collect();
    TransferFunction::new(t.range(), points, t.unit_length()).map(Arc::new)
}

struct Scene {
    name: String,
    field: Arc<ScalarField>,
    tf: Arc<TransferFunction>,
    camera: CameraParams,
    size: u32,
}

struct Case {
    method: &'static str,
    style: VolumeStyle,
    slicing: Option<SlicingOptions>,
}

fn case(method: &'static str, style: VolumeStyle) -> Case {
    Case {
        method,
        style,
        slicing: None,
    }
}

fn fixed(step: f64, cls: Classification) -> VolumeStyle {
    VolumeStyle {
        step,
        classification: cls,
        ..VolumeStyle::default()
    }
}

fn cases(quick: bool, with_modes: bool, with_adaptive: bool) -> Vec<Case> {
    let steps: &[f64] = if quick {
        &[0.5, 1.0, 2.0]
    } else {
        &[0.25, 0.5, 1.0, 2.0, 4.0]
    };
    let mut v = Vec::new();
    for &s in steps {
        v.push(case("post", fixed(s, Classification::Post)));
        v.push(case("preint", fixed(s, Classification::PreIntegrated)));
        v.push(case("pre-class", fixed(s, Classification::Pre)));
    }
    // The trilinear reconstruction and table reads in the shader instead of the texture
    // unit (the default `Filtering::Hardware`).
    for (m, cls) in [
        ("post-shaderfilter", Classification::Post),
        ("preint-shaderfilter", Classification::PreIntegrated),
    ] {
        v.push(case(
            m,
            VolumeStyle {
                filtering: Filtering::Shader,
                ..fixed(1.0, cls)
            },
        ));
    }
    v.push(case(
        "post",
        VolumeStyle {
            skipping: false,
            ..fixed(1.0, Classification::Post)
        },
    ));
    v.push(case(
        "post-noet",
        VolumeStyle {
            skipping: false,
            early_termination: 1.0,
            ..fixed(1.0, Classification::Post)
        },
    ));
    v.push(case("post-lut256", fixed(1.0, Classification::Post)));
    v.push(case("post-lut256", fixed(0.25, Classification::Post)));
    v.push(case(
        "post-jitter",
        VolumeStyle {
            jitter: true,
            ..fixed(1.0, Classification::Post)
        },
    ));
    v.push(case(
        "post-shaded",
        VolumeStyle {
            shading: true,
            ..fixed(1.0, Classification::Post)
        },
    ));
    for bits in [16, 8] {
        v.push(case(
            "post",
            VolumeStyle {
                blend_bits: bits,
                ..fixed(1.0, Classification::Post)
            },
        ));
    }
    if with_adaptive {
        let tols: &[f64] = if quick {
            &[1e-2, 2e-3]
        } else {
            &[3e-2, 1e-2, 3e-3, 1e-3]
        };
        for &tolerance in tols {
            v.push(case(
                "adaptive",
                VolumeStyle {
                    sampling: Sampling::Adaptive { tolerance },
                    ..fixed(1.0, Classification::Post)
                },
            ));
        }
    }
    if with_modes {
        for (m, mode) in [
            ("mip-post", VolumeMode::Mip),
            ("minip-post", VolumeMode::MinIp),
            ("average-post", VolumeMode::Average),
            ("iso-post", VolumeMode::Isosurface),
        ] {
            v.push(case(
                m,
                VolumeStyle {
                    mode,
                    isovalue: 0.5,
                    ..fixed(1.0, Classification::Post)
                },
            ));
        }
    }
    for (method, m) in [
        ("slicing3d", SlicingMethod::Slicing3d),
        ("slicing2d", SlicingMethod::Slicing2d),
    ] {
        for (bits, target) in [
            (32, BlendTarget::Rgba32Float),
            (16, BlendTarget::Rgba16Float),
            (8, BlendTarget::Rgba8Unorm),
        ] {
            if quick && bits != 32 {
                continue;
            }
            v.push(Case {
                method,
                style: VolumeStyle {
                    blend_bits: bits,
                    skipping: false,
                    ..fixed(1.0, Classification::Post)
                },
                slicing: Some(SlicingOptions {
                    method: m,
                    target,
                    step: 1.0,
                }),
            });
        }
    }
    v
}

/// CPU time of this process (all threads, lavapipe's included) in milliseconds
/// ([`crate::util::process_cpu_ns`]). On a shared machine it tracks the work a frame takes
/// better than wall time does.
fn process_cpu_ms() -> Option<f64> {
    crate::util::process_cpu_ns().map(|n| n as f64 / 1e6)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn mode_name(m: VolumeMode) -> &'static str {
    match m {
        VolumeMode::Emission => "emission",
        VolumeMode::Mip => "mip",
        VolumeMode::MinIp => "minip",
        VolumeMode::Average => "average",
        VolumeMode::Isosurface => "isosurface",
    }
}

/// Runs the benchmark; `out` receives `volume.csv` (the plot is written by the caller).
pub fn run_bench(quick: bool, out: &Path) -> Result<Vec<BenchRow>, String> {
    let ctx = RenderContext::headless()?;
    eprintln!("volume bench on {}", ctx.describe());
    let frames = std::env::var("VOXFLOW_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(3);
    let mut scenes = Vec::new();
    let camera = CameraParams {
        azimuth: 30.0,
        elevation: 25.0,
        ..CameraParams::default()
    };
    let (n, size) = if quick { (64, 128) } else { (256, 512) };
    let ml = marschner_lobb(n)?;
    let ml_name = format!("ml{n}");
    scenes.push(Scene {
        name: ml_name.clone(),
        field: ml.clone(),
        tf: band_tf()?,
        camera: camera.clone(),
        size,
    });
    scenes.push(Scene {
        name: format!("{ml_name}-edge"),
        field: ml,
        tf: edge_tf()?,
        camera: camera.clone(),
        size,
    });
    match std::env::var_os("VOXFLOW_DATA") {
        Some(dir) if !quick => {
            let path = Path::new(&dir).join("mni152_t1_1mm.nii.gz");
            let opts = crate::modules::io::formats::LoadOptions::default();
            let field = crate::modules::io::formats::load(&path, &opts)
                .map_err(|e| e.to_string())?
                .field;
            scenes.push(Scene {
                name: "mni152".into(),
                field: Arc::new(field),
                tf: brain_tf()?,
                camera: CameraParams {
                    azimuth: 225.0,
                    elevation: 20.0,
                    zoom: 1.1,
                    ..CameraParams::default()
                },
                size: 512,
            });
        }
        Some(_) => eprintln!("--quick: the MNI scene is left out"),
        None => eprintln!("VOXFLOW_DATA is not set: the MNI scene is left out"),
    }
    // `VOXFLOW_BENCH_SCENES` / `VOXFLOW_BENCH_METHODS` / `VOXFLOW_BENCH_STEPS`:
    // comma-separated names (steps as written, `1`, `0.5`) to keep (all when unset), for
    // timing a few rows back to back.
    let keep = |var: &str, name: &str| {
        std::env::var(var).map_or(true, |v| v.split(',').any(|s| s.trim() == name))
    };
    let mut rows = Vec::new();
    let mut slicing_note = false;
    for (si, sc) in scenes.iter().enumerate() {
        if !keep("VOXFLOW_BENCH_SCENES", &sc.name) {
            continue;
        }
        let first = si == 0;
        let list = cases(quick, first, sc.name.ends_with("-edge") || !quick);
        let list: Vec<Case> = list
            .into_iter()
            .filter(|c| keep("VOXFLOW_BENCH_METHODS", c.method))
            .filter(|c| keep("VOXFLOW_BENCH_STEPS", &c.style.step.to_string()))
            .collect();
        // One reference per mode (the reference integrates from the control points in f64).
        let mut refs: Vec<((VolumeMode, bool), Image)> = Vec::new();
        for c in list {
            let item = VolumeRenderable {
                field: sc.field.clone(),
                transfer: sc.tf.clone(),
                style: c.style.clone(),
            };
            // The reference depends on the mode and shading (and the scene) only.
            let key = (c.style.mode, c.style.shading);
            let reference = match refs.iter().find(|(k, _)| *k == key) {
                Some((_, img)) => img.clone(),
                None => {
                    let t = Instant::now();
                    let img = render_reference(
                        &[Arc::new(Renderable::Volume(item.clone()))],
                        &sc.camera,
                        sc.size,
                        sc.size,
                        [0.0; 3],
                    );
                    eprintln!(
                        "reference {} {}{}: {:.1} s",
                        sc.name,
                        mode_name(c.style.mode),
                        if c.style.shading { " shaded" } else { "" },
                        t.elapsed().as_secs_f64()
                    );
                    if key == (VolumeMode::Emission, false) {
                        // For side-by-side comparisons (benches/compare_vtk_volume.py).
                        let path = out.join(format!("reference-{}.png", sc.name));
                        img.save_png(&path)
                            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
                    }
                    refs.push((key, img.clone()));
                    img
                }
            };
            // `post-lut256`: the same transfer function as the 256-entry LUT slices use (its
            // baked entries as control points), to measure what a 256-entry table costs.
            let item = if c.method == "post-lut256" {
                VolumeRenderable {
                    transfer: lut256(&sc.tf)?,
                    ..item
                }
            } else {
                item
            };
            let items = [Arc::new(Renderable::Volume(item.clone()))];
            let (img, ms, samples, cpu_ms) = if let Some(opt) = &c.slicing {
                let draw = || {
                    render_volume_slicing(
                        &ctx,
                        &item,
                        &[],
                        &sc.camera,
                        sc.size,
                        sc.size,
                        [0.0; 3],
                        opt,
                    )
                };
                match draw() {
                    Ok(_) => {}
                    Err(e) => {
                        if !slicing_note {
                            eprintln!("{} rows left out: {e}", c.method);
                            slicing_note = true;
                        }
                        continue;
                    }
                }
                let mut times = Vec::new();
                let mut last = None;
                let c0 = process_cpu_ms();
                for _ in 0..frames {
                    let t = Instant::now();
                    last = Some(draw()?);
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                }
                let cpu = c0
                    .zip(process_cpu_ms())
                    .map_or(0.0, |(a, b)| (b - a) / frames as f64);
                (last.ok_or("no frame")?, median(times), 0, cpu)
            } else {
                let (img, counts) =
                    render_scene_counted(&ctx, &items, &sc.camera, sc.size, sc.size, [0.0; 3])?;
                let samples = counts.samples;
                // The counting frame builds a pipeline of its own: one uncounted frame first,
                // so the timed frames do not pay for their pipeline's shader compilation
                // (the median hid it, the CPU time's mean had not: up to 12× the frame).
                render_scene(&ctx, &items, &sc.camera, sc.size, sc.size, [0.0; 3])?;
                let mut times = Vec::new();
                let c0 = process_cpu_ms();
                for _ in 0..frames {
                    let t = Instant::now();
                    render_scene(&ctx, &items, &sc.camera, sc.size, sc.size, [0.0; 3])?;
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                }
                let cpu = c0
                    .zip(process_cpu_ms())
                    .map_or(0.0, |(a, b)| (b - a) / frames as f64);
                (img, median(times), samples, cpu)
            };
            let (rmse, max_err) = image_error(&img, &reference);
            let rmse_fg = foreground_rmse(&img, &reference, [0, 0, 0]);
            if c.method == "post"
                && c.style.step == 1.0
                && c.style.skipping
                && c.style.blend_bits == 32
            {
                // Beside reference-*.png, for benches/compare_vtk_volume.py --ours.
                let path = out.join(format!("{}-post-1.png", sc.name));
                img.save_png(&path)
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            }
            let row = BenchRow {
                scene: sc.name.clone(),
                method: c.method.to_string(),
                mode: mode_name(c.style.mode).to_string(),
                step: c.style.step,
                blend_bits: c.style.blend_bits,
                skipping: c.style.skipping,
                width: sc.size,
                height: sc.size,
                ms,
                rmse,
                max_err,
                samples,
                tolerance: match c.style.sampling {
                    Sampling::Adaptive { tolerance } => tolerance,
                    Sampling::Fixed => 0.0,
                },
                frames,
                cpu_ms,
                rmse_fg,
            };
            eprintln!("{}", row.csv());
            rows.push(row);
        }
    }
    write_csv(&rows, &out.join("volume.csv"))?;
    Ok(rows)
}

pub fn write_csv(rows: &[BenchRow], path: &Path) -> Result<(), String> {
    let mut s = String::from(HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(&r.csv());
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// RMSE against time: one series per scene × method × blending (emission mode).
pub fn plot(rows: &[BenchRow]) -> Image {
    use voxflow::plot::{add_point, render, PlotSpec, Series};
    let mut series: Vec<Series> = Vec::new();
    for r in rows.iter().filter(|r| r.mode == "emission" && r.rmse > 0.0) {
        let name = format!(
            "{} {} {}b{}",
            r.scene,
            r.method,
            r.blend_bits,
            if r.skipping { "" } else { " noskip" }
        );
        let label = if r.tolerance > 0.0 {
            format!("tol {}", r.tolerance)
        } else {
            format!("{}", r.step)
        };
        add_point(&mut series, &name, (r.ms, r.rmse), label);
    }
    render(&PlotSpec {
        title: "volume rendering, emission rows (MIP/MinIP/average/isosurface: volume.csv): time against error (labels = step in voxels)".into(),
        x_label: "median frame time [ms]".into(),
        y_label: "RMSE vs f64 reference [RGBA 0-1, every pixel]".into(),
        x_log: true,
        y_log: true,
        series,
        width: 1000,
        height: 700,
    })
}
