//! Texture slicing (src/render/slicing.rs) against the closed form of emission–absorption
//! on constant fields, the 8-bit banding as a number, step convergence, the 2D-stack
//! variant, opaque geometry, and bad input.
//!
//! Closed form: a constant field of colour `c` and opacity `α_u` per unit length `ℓ` has
//! extinction `κ = −ln(1 − α_u)/ℓ`; a ray of length `L` through it gives
//! `c·(1 − e^{−κL}) + e^{−κL}·behind`.
//!
//! Tolerances (per channel, in 1/255):
//! - f32 target: blending in f32 (relative 6e-8 a slice) and `pow` (absolute error of
//!   `log2` ~2⁻²¹, relative 1e-4 of α at α_u = 0.3) stay far below 1/255 over ≤ 256 slices;
//!   the 8-bit conversion at the end rounds by ≤ ½, and an implementation may pick either
//!   neighbour: **1**.
//! - 8-bit target: the composite is rounded to 8 bits after every slice (≤ 1 each, ½ with
//!   round-to-nearest), and an error made before slice j is damped by the `(1 − α)` of every
//!   later slice: `|e| ≤ Σ_{j<N} (1 − α)^j = (1 − (1 − α)^N)/α`.

use std::sync::Arc;

use glam::DVec3;
use voxflow::data::{
    Classification, ControlPoint, Image, Renderable, ScalarField, SliceRenderable,
    TransferFunction, VolumeMode, VolumeRenderable, VolumeStyle,
};
use voxflow::render::slicing::{render_volume_slicing, BlendTarget, SlicingMethod, SlicingOptions};
use voxflow::render::{CameraParams, Projection, RenderContext};

use crate::common::{gpu, temp_dir};

const W: u32 = 96;
const H: u32 = 96;

fn tf(rgb: [f32; 3], opacity: f32, unit_length: f64) -> Arc<TransferFunction> {
    let p = ControlPoint {
        x: 0.0,
        rgb,
        opacity,
    };
    Arc::new(TransferFunction::new((0.0, 1.0), vec![p], unit_length).unwrap())
}

fn constant(dims: [usize; 3], spacing: [f64; 3]) -> Arc<ScalarField> {
    Arc::new(ScalarField::from_fn::<f32>(dims, spacing, [0.0; 3], |_| 0.5).unwrap())
}

fn volume(field: &Arc<ScalarField>, transfer: &Arc<TransferFunction>) -> VolumeRenderable {
    VolumeRenderable {
        field: field.clone(),
        transfer: transfer.clone(),
        style: VolumeStyle::default(),
    }
}

fn ortho(azimuth: f64, elevation: f64) -> CameraParams {
    CameraParams {
        azimuth,
        elevation,
        zoom: 1.0,
        projection: Projection::Orthographic,
        ..CameraParams::default()
    }
}

fn opts(method: SlicingMethod, target: BlendTarget, step: f64) -> SlicingOptions {
    SlicingOptions {
        method,
        target,
        step,
    }
}

/// Ray–box intersection: the segment length inside the field's voxel-centre box and the
/// axes of the faces it enters and leaves through (`None` on a miss).
fn segment(field: &ScalarField, o: DVec3, d: DVec3) -> Option<(f64, usize, usize)> {
    let (lo, hi) = field.bounds();
    let (mut t0, mut t1, mut a0, mut a1) = (f64::NEG_INFINITY, f64::INFINITY, 0, 0);
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return None;
            }
            continue;
        }
        let (p, q) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
        let (n, f) = (p.min(q), p.max(q));
        if n > t0 {
            (t0, a0) = (n, a);
        }
        if f < t1 {
            (t1, a1) = (f, a);
        }
    }
    (t1 > t0).then_some((t1 - t0, a0, a1))
}

/// Closed form for a ray of length `l`.
fn closed_form(rgb: [f32; 3], opacity: f32, unit: f64, l: f64, behind: [f32; 3]) -> [f64; 3] {
    let kappa = -(1.0 - opacity as f64).ln() / unit;
    let t = (-kappa * l).exp();
    [0, 1, 2].map(|c| rgb[c] as f64 * (1.0 - t) + t * behind[c] as f64)
}

struct Error {
    max: f64,
    mean: f64,
    tested: usize,
}

/// Compares `img` with `expected(L, entry axis, exit axis)` (in 0 – 1) at every pixel whose
/// ray and the rays one pixel to each side all hit (or all miss) the box, so that
/// rasterisation at the silhouette is not what is measured; `want(…)` = None skips a pixel.
fn compare(
    img: &Image,
    field: &ScalarField,
    camera: &CameraParams,
    mut expected: impl FnMut(Option<(f64, usize, usize)>) -> Option<[f64; 3]>,
) -> Error {
    let cam = camera.resolve(field.bounds(), W as f64 / H as f64);
    let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0usize);
    for y in 0..H {
        for x in 0..W {
            let hit = |dx: f64, dy: f64| {
                let (o, d) = cam.pixel_ray(x as f64 + dx, y as f64 + dy, W, H);
                segment(field, o, d)
            };
            let centre = hit(0.0, 0.0);
            let same = [(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)]
                .iter()
                .all(|&(dx, dy)| hit(dx, dy).is_some() == centre.is_some());
            if !same {
                continue;
            }
            let Some(want) = expected(centre) else {
                continue;
            };
            let got = img.get(x, y);
            for c in 0..3 {
                let e = (got[c] as f64 - want[c] * 255.0).abs();
                max = max.max(e);
                sum += e;
                n += 1;
            }
        }
    }
    assert!(n > 300, "too few pixels tested ({n})");
    Error {
        max,
        mean: sum / n as f64,
        tested: n / 3,
    }
}

/// Bound on the 8-bit target's accumulated rounding (see the module header).
fn bound_8bit(alpha_slice: f64, n: usize) -> f64 {
    (1.0 - (1.0 - alpha_slice).powi(n as i32)) / alpha_slice
}

const RGB: [f32; 3] = [0.9, 0.6, 0.3];
const BG: [f32; 3] = [0.1, 0.2, 0.4];

#[test]
fn slicing3d_constant_field_matches_the_closed_form_on_every_target() {
    let Some(ctx) = gpu() else { return };
    let out = temp_dir("slicing-constant");
    // Anisotropic spacing: along y the box is 16·0.5 = 8 long, Δ = min spacing = 0.5,
    // 16 slabs; looking along +y (azimuth 0, elevation 0).
    let field = constant([9, 17, 5], [1.0, 0.5, 2.0]);
    let (opacity, unit) = (0.3f32, 1.0);
    let v = volume(&field, &tf(RGB, opacity, unit));
    let cam = ortho(0.0, 0.0);
    let alpha_slice = 1.0 - (1.0 - opacity as f64).powf(0.5 / unit);
    for target in BlendTarget::ALL {
        let o = opts(SlicingMethod::Slicing3d, target, 1.0);
        let img = render_volume_slicing(&ctx, &v, &[], &cam, W, H, BG, &o).unwrap();
        img.save_png(&out.join(format!("{target:?}.png"))).unwrap();
        let e = compare(&img, &field, &cam, |hit| {
            Some(match hit {
                Some((l, _, _)) => closed_form(RGB, opacity, unit, l, BG),
                None => BG.map(|c| c as f64),
            })
        });
        let tol = match target {
            BlendTarget::Rgba8Unorm => bound_8bit(alpha_slice, 16),
            // 11-bit mantissa: ≤ 2⁻¹¹ relative a slice, damped as for 8 bits, plus the final
            // rounding.
            BlendTarget::Rgba16Float => 1.0 + 255.0 * bound_8bit(alpha_slice, 16) / 2048.0,
            BlendTarget::Rgba32Float => 1.0,
        };
        eprintln!(
            "slicing3d constant {target:?}: max {:.2}/255, mean {:.3}/255 over {} px (tol {tol:.2})",
            e.max, e.mean, e.tested
        );
        assert!(
            e.max <= tol + 1e-9,
            "{target:?}: max error {} > {tol}",
            e.max
        );
    }
}

#[test]
fn rgba32f_beats_rgba8_on_a_long_low_opacity_ray() {
    let Some(ctx) = gpu() else { return };
    // 256 slabs of α = 0.001 each, white over black: every 8-bit blend adds 0.255/255 and
    // rounds it away (thesis Fig. 3.13), while the closed form is 1 − 0.999²⁵⁶ ≈ 57.7/255.
    let field = constant([17, 257, 17], [4.0, 1.0, 4.0]);
    let (opacity, unit) = (0.001f32, 1.0);
    let v = volume(&field, &tf([1.0; 3], opacity, unit));
    let cam = ortho(0.0, 0.0);
    let mut err = Vec::new();
    for target in BlendTarget::ALL {
        let o = opts(SlicingMethod::Slicing3d, target, 1.0);
        let img = render_volume_slicing(&ctx, &v, &[], &cam, W, H, [0.0; 3], &o).unwrap();
        let e = compare(&img, &field, &cam, |hit| {
            hit.map(|(l, _, _)| closed_form([1.0; 3], opacity, unit, l, [0.0; 3]))
        });
        eprintln!(
            "long ray {target:?}: max {:.2}/255, mean {:.3}/255",
            e.max, e.mean
        );
        err.push(e.max);
    }
    let (e8, e32) = (err[0], err[2]);
    assert!(e32 <= 1.0, "f32 target error {e32}/255");
    assert!(e8 >= 20.0 * e32.max(1.0), "8-bit {e8}/255 vs f32 {e32}/255");
}

fn marschner_lobb(n: usize) -> Arc<ScalarField> {
    let h = 2.0 / (n - 1) as f64;
    Arc::new(
        ScalarField::from_fn::<f32>([n; 3], [h; 3], [-1.0; 3], |p| {
            voxflow::modules::source::analytic::marschner_lobb(p, 6.0, 0.25)
        })
        .unwrap(),
    )
}

fn ml_transfer() -> Arc<TransferFunction> {
    // A soft shell around the classic isovalue 0.5 (the ripples of Marschner & Lobb 1994).
    let pts = [
        (0.0, [0.1, 0.2, 0.8], 0.0),
        (0.4, [0.2, 0.6, 0.9], 0.02),
        (0.5, [1.0, 0.8, 0.3], 0.5),
        (0.6, [1.0, 0.3, 0.1], 0.05),
        (1.0, [1.0, 0.2, 0.1], 0.1),
    ]
    .map(|(x, rgb, opacity)| ControlPoint { x, rgb, opacity });
    Arc::new(TransferFunction::new((0.0, 1.0), pts.to_vec(), 0.1).unwrap())
}

/// Mean absolute channel difference (1/255) and the fraction of pixels with a channel off
/// by more than 8/255.
fn mean_abs_diff(a: &Image, b: &Image) -> (f64, f64) {
    let (mut sum, mut over) = (0u64, 0usize);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let d = [0, 1, 2].map(|c| p[c].abs_diff(q[c]));
        sum += d.iter().map(|&v| v as u64).sum::<u64>();
        over += usize::from(d.iter().any(|&v| v > 8));
    }
    (
        sum as f64 / (a.pixels.len() * 3) as f64,
        over as f64 / a.pixels.len() as f64,
    )
}

#[test]
fn halving_the_step_changes_a_32bit_image_little() {
    let Some(ctx) = gpu() else { return };
    let out = temp_dir("slicing-step");
    let field = marschner_lobb(48);
    let v = volume(&field, &ml_transfer());
    let cam = CameraParams::default();
    let render = |method, step| {
        let o = opts(method, BlendTarget::Rgba32Float, step);
        render_volume_slicing(&ctx, &v, &[], &cam, 200, 200, BG, &o).unwrap()
    };
    let full = render(SlicingMethod::Slicing3d, 1.0);
    let half = render(SlicingMethod::Slicing3d, 0.5);
    let quarter = render(SlicingMethod::Slicing3d, 0.25);
    full.save_png(&out.join("ml-step1.png")).unwrap();
    half.save_png(&out.join("ml-step0.5.png")).unwrap();
    render(SlicingMethod::Slicing2d, 1.0)
        .save_png(&out.join("ml-2d.png"))
        .unwrap();
    let (m1, x1) = mean_abs_diff(&full, &half);
    let (m2, x2) = mean_abs_diff(&half, &quarter);
    eprintln!(
        "step 1 vs 0.5: mean {m1:.3}/255, {:.3} % px over 8/255; 0.5 vs 0.25: mean {m2:.3}/255, {:.3} % (in {})",
        x1 * 100.0,
        x2 * 100.0,
        out.display()
    );
    // Opacity correction makes the image independent of the step up to the quadrature error
    // of post-classification, which shrinks with the step. Measured on lavapipe: step 1 vs
    // 0.5 mean 0.79/255 with 3.3 % of pixels over 8/255 (the thin shell of this transfer
    // function, undersampled at one voxel, and the box silhouette), 0.5 vs 0.25 mean
    // 0.28/255, 0.25 %.
    assert!(m1 < 1.5 && x1 < 0.06, "step 1 vs 0.5: mean {m1}, over {x1}");
    assert!(
        m2 < 0.6 * m1 && x2 < 0.5 * x1,
        "no convergence: mean {m1} then {m2}, over {x1} then {x2}"
    );
}

#[test]
fn slicing2d_constant_field_matches_the_closed_form() {
    let Some(_) = gpu() else { return };
    // A context of its own, so the upload counters are this test's.
    let ctx = RenderContext::headless().unwrap();
    let field = constant([9, 17, 5], [1.0, 0.5, 2.0]);
    let (opacity, unit) = (0.3f32, 1.0);
    let v = volume(&field, &tf(RGB, opacity, unit));
    let out = temp_dir("slicing-2d");
    // Along the y axis, then oblique (the y stack still faces the viewer): rays that enter
    // and leave through the faces across y cross every slice, each weighted by the true
    // distance between slices along the ray, so they integrate their exact length.
    for (az, el) in [(0.0, 0.0), (25.0, 15.0)] {
        let cam = ortho(az, el);
        let o = opts(SlicingMethod::Slicing2d, BlendTarget::Rgba32Float, 1.0);
        let img = render_volume_slicing(&ctx, &v, &[], &cam, W, H, BG, &o).unwrap();
        img.save_png(&out.join(format!("2d-{az}-{el}.png")))
            .unwrap();
        let e = compare(&img, &field, &cam, |hit| match hit {
            Some((l, 1, 1)) => Some(closed_form(RGB, opacity, unit, l, BG)),
            Some(_) => None,
            None => Some(BG.map(|c| c as f64)),
        });
        eprintln!(
            "slicing2d constant az {az} el {el}: max {:.2}/255, mean {:.3}/255 over {} px",
            e.max, e.mean, e.tested
        );
        assert!(e.max <= 1.0, "az {az}: max error {}", e.max);
    }
    // The stacks were uploaded once for both frames.
    assert_eq!(ctx.counts().stack_uploads, 1);
    assert_eq!(ctx.counts().frames, 2);
}

/// In perspective the view-aligned planes are Δ apart along the view axis but Δ / cos θ
/// apart along a ray at angle θ to it, while every fragment is corrected for Δ: the 3D
/// method integrates the optical depth of `L·cos θ` (the documented error, kept), the 2D
/// method corrects each fragment for its own ray and integrates `L`.
#[test]
fn perspective_off_axis_error_of_3d_slicing_is_the_documented_one() {
    let Some(ctx) = gpu() else { return };
    let field = constant([9, 17, 5], [1.0, 0.5, 2.0]);
    // κ·L = 1 on the axis, where an error in the optical depth shows most.
    let (opacity, unit) = ((1.0 - (-0.125f64).exp()) as f32, 1.0);
    let v = volume(&field, &tf(RGB, opacity, unit));
    let camera = CameraParams {
        azimuth: 0.0,
        elevation: 0.0,
        fov_deg: 60.0,
        ..CameraParams::default()
    };
    for method in [SlicingMethod::Slicing3d, SlicingMethod::Slicing2d] {
        let o = opts(method, BlendTarget::Rgba32Float, 1.0);
        let img = render_volume_slicing(&ctx, &v, &[], &camera, W, H, BG, &o).unwrap();
        let mut worst_vs_exact = 0.0f64;
        let e = compare(&img, &field, &camera, |hit| match hit {
            // Through the faces across the view axis only: the ray crosses every plane.
            Some((l, 1, 1)) => {
                // Entering and leaving through the faces across y: the box depth 8 is l·cos θ.
                let cos = 8.0 / l;
                let exact = closed_form(RGB, opacity, unit, l, BG);
                let model = match method {
                    SlicingMethod::Slicing3d => closed_form(RGB, opacity, unit, l * cos, BG),
                    SlicingMethod::Slicing2d => exact,
                };
                for c in 0..3 {
                    worst_vs_exact = worst_vs_exact.max((model[c] - exact[c]).abs() * 255.0);
                }
                Some(model)
            }
            Some(_) => None,
            None => Some(BG.map(|c| c as f64)),
        });
        eprintln!(
            "perspective {method:?}: max {:.2}/255 from its model; the model is up to {:.2}/255 \
             from the exact integral",
            e.max, worst_vs_exact
        );
        assert!(e.max <= 1.0, "{method:?}: max error {}", e.max);
        if method == SlicingMethod::Slicing3d {
            // Measured: 3.5/255 at the widest tested angle (about 20°), against ≤ 0.5 from the model.
            assert!(worst_vs_exact > 2.0, "the off-axis error should show");
        }
    }
}

#[test]
fn opaque_geometry_stops_the_slices() {
    let Some(ctx) = gpu() else { return };
    // An opaque slice across the middle of the box (y = 4 of 0 – 8): half the volume lies in
    // front of it, and that half is composited over the slice's colour.
    let field = constant([9, 17, 5], [1.0, 0.5, 2.0]);
    let (opacity, unit) = (0.3f32, 1.0);
    let v = volume(&field, &tf(RGB, opacity, unit));
    let colour = [0.2f32, 0.9, 0.1];
    let slice = Arc::new(Renderable::Slice(SliceRenderable {
        field: field.clone(),
        colormap: tf(colour, 1.0, 1.0),
        a: [0.0, 4.0, 0.0],
        v1: [8.0, 0.0, 0.0],
        v2: [0.0, 0.0, 8.0],
        transparent_below: None,
        interpolation: voxflow::data::Interpolation::Linear,
    }));
    let cam = ortho(0.0, 0.0);
    for target in [BlendTarget::Rgba8Unorm, BlendTarget::Rgba32Float] {
        let o = opts(SlicingMethod::Slicing3d, target, 1.0);
        let img = render_volume_slicing(&ctx, &v, std::slice::from_ref(&slice), &cam, W, H, BG, &o)
            .unwrap();
        // The slice is stored as 8 bits before the volume is blended over it.
        let behind = colour.map(|c| (c * 255.0).round() / 255.0);
        let alpha_slice = 1.0 - (1.0 - opacity as f64).powf(0.5);
        let tol = match target {
            BlendTarget::Rgba8Unorm => bound_8bit(alpha_slice, 8),
            _ => 1.0,
        };
        let e = compare(&img, &field, &cam, |hit| {
            Some(match hit {
                Some((l, _, _)) => closed_form(RGB, opacity, unit, l / 2.0, behind),
                None => BG.map(|c| c as f64),
            })
        });
        eprintln!("geometry {target:?}: max {:.2}/255 (tol {tol:.2})", e.max);
        assert!(e.max <= tol + 1e-9, "{target:?}: max error {}", e.max);
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let Some(ctx) = gpu() else { return };
    let field = constant([4, 4, 4], [1.0; 3]);
    let transfer = tf(RGB, 0.5, 1.0);
    let cam = CameraParams::default();
    let o = SlicingOptions::default();
    for mode in [
        VolumeMode::Mip,
        VolumeMode::MinIp,
        VolumeMode::Average,
        VolumeMode::Isosurface,
    ] {
        let mut v = volume(&field, &transfer);
        v.style.mode = mode;
        let e = render_volume_slicing(&ctx, &v, &[], &cam, 16, 16, BG, &o).unwrap_err();
        assert!(e.contains("emission"), "{mode:?}: {e}");
    }
    let mut v = volume(&field, &transfer);
    v.style.classification = Classification::PreIntegrated;
    assert!(render_volume_slicing(&ctx, &v, &[], &cam, 16, 16, BG, &o).is_err());
    let v = volume(&field, &transfer);
    for step in [0.0, -1.0, f64::NAN, 1e-9] {
        let o = SlicingOptions {
            step,
            ..SlicingOptions::default()
        };
        let e = render_volume_slicing(&ctx, &v, &[], &cam, 16, 16, BG, &o).unwrap_err();
        assert!(e.contains("step"), "step {step}: {e}");
    }
    let e = render_volume_slicing(&ctx, &v, &[], &cam, 0, 16, BG, &o).unwrap_err();
    assert!(e.contains("image size"), "{e}");
    // A camera inside the volume: planes behind the eye are clipped, the 2D stack is drawn
    // from both sides towards the eye.
    let inside = CameraParams {
        zoom: 6.0,
        ..CameraParams::default()
    };
    for method in [SlicingMethod::Slicing3d, SlicingMethod::Slicing2d] {
        let o = opts(method, BlendTarget::Rgba32Float, 1.0);
        let img = render_volume_slicing(&ctx, &v, &[], &inside, 16, 16, BG, &o).unwrap();
        let bg = BG.map(|c| (c * 255.0).round() as u8);
        assert!(
            img.pixels.iter().all(|p| p[..3] != bg[..]),
            "{method:?}: every ray starts inside the volume"
        );
    }
    // A single-voxel layer is a valid (thin) volume in both methods.
    let thin = constant([6, 1, 6], [1.0; 3]);
    for method in [SlicingMethod::Slicing3d, SlicingMethod::Slicing2d] {
        let o = opts(method, BlendTarget::Rgba16Float, 1.0);
        render_volume_slicing(&ctx, &volume(&thin, &transfer), &[], &cam, 16, 16, BG, &o).unwrap();
    }
}

/// The 2D variant switches stacks where two grid axes face the viewer equally (azimuth 45°
/// here): the image jumps there, while the 3D variant's planes turn with the camera.
#[test]
fn slicing2d_jumps_at_a_stack_switch() {
    let Some(ctx) = gpu() else { return };
    let out = temp_dir("slicing-switch");
    let field = marschner_lobb(48);
    let v = volume(&field, &ml_transfer());
    let render = |method, azimuth: f64| {
        let cam = CameraParams {
            azimuth,
            ..CameraParams::default()
        };
        let o = opts(method, BlendTarget::Rgba32Float, 1.0);
        render_volume_slicing(&ctx, &v, &[], &cam, 160, 160, BG, &o).unwrap()
    };
    let mut jump = Vec::new();
    for method in [SlicingMethod::Slicing3d, SlicingMethod::Slicing2d] {
        let (a, b) = (render(method, 44.5), render(method, 45.5));
        a.save_png(&out.join(format!("{method:?}-44.5.png")))
            .unwrap();
        b.save_png(&out.join(format!("{method:?}-45.5.png")))
            .unwrap();
        let (mean, over) = mean_abs_diff(&a, &b);
        eprintln!(
            "azimuth 44.5° → 45.5° {method:?}: mean {mean:.3}/255, {:.2} % px over 8/255",
            over * 100.0
        );
        jump.push(mean);
    }
    // Measured on lavapipe: 3D mean 0.87/255 (3.9 % of pixels over 8/255, the plain change
    // of view), 2D 2.39/255 (15.3 %).
    assert!(jump[1] > 1.5 * jump[0], "2D {} vs 3D {}", jump[1], jump[0]);
}

/// A device without FLOAT32_BLENDABLE (as WebGPU-core devices are) composites the
/// Rgba32Float target in the shader, one pass per slice: the same image as the blending
/// units give, and the same closed form.
#[test]
fn rgba32f_without_float_blending_composites_in_the_shader() {
    let Some(shared) = gpu() else { return };
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .expect("the adapter the shared context found");
    let limits = adapter.limits();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("no float blending"),
        required_features: wgpu::Features::empty(),
        required_limits: limits.clone(),
        experimental_features: wgpu::ExperimentalFeatures::disabled(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: wgpu::Trace::Off,
    }))
    .expect("a device without optional features");
    let plain = RenderContext::from_device(device, queue, adapter.get_info(), limits);
    assert!(!plain
        .device
        .features()
        .contains(wgpu::Features::FLOAT32_BLENDABLE));
    let field = constant([9, 17, 5], [1.0, 0.5, 2.0]);
    let (opacity, unit) = (0.3f32, 1.0);
    let v = volume(&field, &tf(RGB, opacity, unit));
    let slice = Arc::new(Renderable::Slice(SliceRenderable {
        field: field.clone(),
        colormap: tf([0.2, 0.9, 0.1], 1.0, 1.0),
        a: [0.0, 4.0, 0.0],
        v1: [8.0, 0.0, 0.0],
        v2: [0.0, 0.0, 3.0],
        transparent_below: None,
        interpolation: voxflow::data::Interpolation::Linear,
    }));
    for (method, cam) in [
        (SlicingMethod::Slicing3d, ortho(0.0, 0.0)),
        (SlicingMethod::Slicing3d, CameraParams::default()),
        (SlicingMethod::Slicing2d, CameraParams::default()),
    ] {
        let o = opts(method, BlendTarget::Rgba32Float, 1.0);
        let geometry = std::slice::from_ref(&slice);
        let manual = render_volume_slicing(&plain, &v, geometry, &cam, W, H, BG, &o).unwrap();
        let blended = render_volume_slicing(&shared, &v, geometry, &cam, W, H, BG, &o).unwrap();
        let (mean, over) = mean_abs_diff(&manual, &blended);
        let max = manual
            .pixels
            .iter()
            .zip(&blended.pixels)
            .flat_map(|(p, q)| (0..3).map(move |c| p[c].abs_diff(q[c])))
            .max()
            .unwrap_or(0);
        eprintln!("shader vs blending units, {method:?}: mean {mean:.4}/255, max {max}");
        assert!(max <= 1 && over == 0.0, "{method:?}: max {max}");
    }
}
