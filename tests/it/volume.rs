//! The GPU raycaster against closed forms (constant fields through the box: `1 − e^{−κL}`;
//! MIP / MinIP / average of a Gaussian; the first hit of a sphere), invariances (skipping,
//! opacity correction, early termination), depth mixing with a slice and a mesh, upload
//! counters, and stress cases (opaque, tiny opacity over a 2048-voxel ray, camera inside,
//! NaN and constant fields, a one-voxel-thick volume, a step-edge transfer function).

use std::sync::Arc;

use voxflow::data::{
    diff_images, Classification, ControlPoint, Filtering, Image, Mesh, Renderable, Sampling,
    ScalarField, SliceRenderable, SurfaceColoring, SurfaceRenderable, TransferFunction, VolumeMode,
    VolumeRenderable, VolumeStyle, Voxels,
};
use voxflow::render::{
    render_scene, render_scene_counted, CameraParams, Projection, RenderContext,
};

use crate::common::*;

const N: u32 = 65;
const C: u32 = N / 2;

fn tf(range: (f64, f64), pts: &[(f64, [f32; 3], f32)], unit: f64) -> Arc<TransferFunction> {
    let points = pts
        .iter()
        .map(|&(x, rgb, opacity)| ControlPoint { x, rgb, opacity })
        .collect();
    Arc::new(TransferFunction::new(range, points, unit).unwrap())
}

fn constant_tf(rgb: [f32; 3], opacity: f32) -> Arc<TransferFunction> {
    tf((0.0, 1.0), &[(0.0, rgb, opacity)], 1.0)
}

/// `f` sampled on `dims` voxels over [−1, 1]³ (f32).
fn field(dims: [usize; 3], f: impl Fn([f64; 3]) -> f64 + Sync) -> Arc<ScalarField> {
    let spacing = [0, 1, 2].map(|a| 2.0 / (dims[a] as f64 - 1.0).max(1.0));
    Arc::new(ScalarField::from_fn::<f32>(dims, spacing, [-1.0; 3], f).unwrap())
}

fn volume(f: &Arc<ScalarField>, t: &Arc<TransferFunction>, style: VolumeStyle) -> Arc<Renderable> {
    Arc::new(Renderable::Volume(VolumeRenderable {
        field: f.clone(),
        transfer: t.clone(),
        style,
    }))
}

fn style() -> VolumeStyle {
    VolumeStyle {
        early_termination: 1.0,
        ..VolumeStyle::default()
    }
}

/// Orthographic, looking down −Z.
fn top() -> CameraParams {
    CameraParams {
        azimuth: 0.0,
        elevation: 90.0,
        projection: Projection::Orthographic,
        ..CameraParams::default()
    }
}

fn render(ctx: &RenderContext, items: &[Arc<Renderable>], cam: &CameraParams) -> Image {
    render_scene(ctx, items, cam, N, N, [0.0; 3]).unwrap_or_else(|e| panic!("{e}"))
}

fn centre(img: &Image) -> [u8; 4] {
    img.get(C, C)
}

fn to_u8(v: f64) -> i32 {
    (v.clamp(0.0, 1.0) * 255.0).round() as i32
}

fn assert_px(img: &Image, want: f64, tol: i32, what: &str) {
    let p = centre(img);
    for c in 0..3 {
        assert!(
            (p[c] as i32 - to_u8(want)).abs() <= tol,
            "{what}: centre {p:?}, want {} (±{tol})",
            to_u8(want)
        );
    }
}

fn ea_box(alpha: f64, length: f64) -> f64 {
    1.0 - (1.0 - alpha).powf(length)
}

#[test]
fn volume_constant_field_matches_the_closed_form() {
    let Some(ctx) = gpu() else { return };
    let f = field([33, 33, 33], |_| 0.5);
    let t = constant_tf([1.0; 3], 0.3);
    let want = ea_box(0.3, 2.0);
    let variants: Vec<(&str, VolumeStyle, i32)> = vec![
        ("post step 1", style(), 1),
        (
            "post step 0.5",
            VolumeStyle {
                step: 0.5,
                ..style()
            },
            1,
        ),
        (
            "post step 3.7",
            VolumeStyle {
                step: 3.7,
                ..style()
            },
            1,
        ),
        (
            "pre-class",
            VolumeStyle {
                classification: Classification::Pre,
                ..style()
            },
            1,
        ),
        (
            "preint",
            VolumeStyle {
                classification: Classification::PreIntegrated,
                ..style()
            },
            1,
        ),
        (
            "preint jitter",
            VolumeStyle {
                classification: Classification::PreIntegrated,
                jitter: true,
                ..style()
            },
            1,
        ),
        (
            "adaptive",
            VolumeStyle {
                sampling: Sampling::Adaptive { tolerance: 1e-3 },
                ..style()
            },
            1,
        ),
        (
            "jitter",
            VolumeStyle {
                jitter: true,
                ..style()
            },
            1,
        ),
        (
            "shading",
            VolumeStyle {
                shading: true,
                ..style()
            },
            1,
        ),
        (
            "blend 16",
            VolumeStyle {
                blend_bits: 16,
                ..style()
            },
            1,
        ),
        (
            "blend 8",
            VolumeStyle {
                blend_bits: 8,
                ..style()
            },
            20,
        ),
    ];
    for (what, st, tol) in variants {
        let img = render(&ctx, &[volume(&f, &t, st)], &top());
        assert_px(&img, want, tol, what);
        // Outside the box nothing changes.
        assert_eq!(img.get(0, 0), [0, 0, 0, 255], "{what}");
    }
    // Opacity 1: κΔs = ∞, the box is opaque white and nothing is NaN.
    let img = render(
        &ctx,
        &[volume(&f, &constant_tf([1.0; 3], 1.0), style())],
        &top(),
    );
    assert_px(&img, 1.0, 0, "opaque");
    let img = render(
        &ctx,
        &[volume(
            &f,
            &constant_tf([1.0; 3], 1.0),
            VolumeStyle {
                classification: Classification::PreIntegrated,
                ..style()
            },
        )],
        &top(),
    );
    assert_px(&img, 1.0, 0, "opaque preint");
}

#[test]
fn volume_tiny_opacity_along_a_2048_voxel_axis_does_not_drift() {
    let Some(ctx) = gpu() else { return };
    let f = Arc::new(
        ScalarField::new(
            [2048, 3, 3],
            [1.0; 3],
            [0.0, -1.0, -1.0],
            Voxels::F32(vec![0.5; 2048 * 9]),
        )
        .unwrap(),
    );
    let t = constant_tf([1.0; 3], 1e-4);
    // Looking along −X (azimuth 90°).
    let cam = CameraParams {
        azimuth: 90.0,
        elevation: 0.0,
        projection: Projection::Orthographic,
        ..CameraParams::default()
    };
    for step in [0.25, 1.0, 4.0] {
        let img = render(
            &ctx,
            &[volume(&f, &t, VolumeStyle { step, ..style() })],
            &cam,
        );
        assert_px(&img, ea_box(1e-4, 2047.0), 1, &format!("step {step}"));
    }
}

#[test]
fn volume_camera_inside_starts_at_the_near_plane() {
    let Some(ctx) = gpu() else { return };
    let f = field([33, 33, 33], |_| 0.5);
    let t = constant_tf([1.0; 3], 0.2);
    let cam = CameraParams {
        azimuth: 0.0,
        elevation: 0.0,
        zoom: 10.0,
        ..CameraParams::default()
    };
    let resolved = cam.resolve(f.bounds(), 1.0);
    let (o, d) = resolved.pixel_ray(C as f64, C as f64, N, N);
    assert!(
        o.y > -1.0,
        "the near plane must lie inside the box for this test"
    );
    // Exit through y = 1.
    let len = (1.0 - o.y) / d.y;
    let img = render(&ctx, &[volume(&f, &t, style())], &cam);
    assert_px(&img, ea_box(0.2, len), 1, "inside");
}

fn gaussian(p: [f64; 3]) -> f64 {
    0.8 * (-(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) / (2.0 * 0.09)).exp()
}

#[test]
fn volume_projections_of_a_gaussian() {
    let Some(ctx) = gpu() else { return };
    let f = field([65, 65, 65], gaussian);
    // Colour = value, opacity 1: the pixel is the projected value itself.
    let t = tf(
        (0.0, 1.0),
        &[(0.0, [0.0; 3], 1.0), (1.0, [1.0; 3], 1.0)],
        1.0,
    );
    let st = |mode| VolumeStyle {
        mode,
        step: 0.25,
        ..style()
    };
    let img = render(&ctx, &[volume(&f, &t, st(VolumeMode::Mip))], &top());
    assert_px(&img, 0.8, 1, "mip");
    let img = render(&ctx, &[volume(&f, &t, st(VolumeMode::MinIp))], &top());
    assert_px(&img, gaussian([0.0, 0.0, 1.0]), 1, "minip");
    // (1/2)∫₋₁¹ 0.8·exp(−z²/0.18) dz = 0.4·σ√(2π)·erf(1/(σ√2)), σ = 0.3.
    let avg = 0.4 * 0.3 * (2.0 * std::f64::consts::PI).sqrt() * 0.999_143;
    let img = render(&ctx, &[volume(&f, &t, st(VolumeMode::Average))], &top());
    assert_px(&img, avg, 1, "average");
    // Opacity as a weight: colour 1, opacity = value over a grey background.
    let t2 = tf(
        (0.0, 1.0),
        &[(0.0, [1.0; 3], 0.0), (1.0, [1.0; 3], 1.0)],
        1.0,
    );
    let img = render_scene(
        &ctx,
        &[volume(&f, &t2, st(VolumeMode::Mip))],
        &top(),
        N,
        N,
        [0.5; 3],
    )
    .unwrap();
    assert_px(&img, 0.8 + 0.2 * 0.5, 1, "mip over background");
}

#[test]
fn volume_isosurface_first_hit_of_a_sphere() {
    let Some(ctx) = gpu() else { return };
    let f = field([65, 65, 65], |p| {
        (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.6
    });
    let t = tf((-1.0, 1.0), &[(0.0, [0.5; 3], 1.0)], 1.0);
    let st = VolumeStyle {
        mode: VolumeMode::Isosurface,
        isovalue: 0.0,
        step: 2.0,
        shading: true,
        ..style()
    };
    let img = render(&ctx, &[volume(&f, &t, st)], &top());
    // Normal (0, 0, 1) facing the headlight: base·0.9 + 0.25.
    assert_px(&img, 0.5 * 0.9 + 0.25, 2, "sphere top");
    assert_eq!(img.get(2, C), [0, 0, 0, 255], "outside the sphere");
}

#[test]
fn volume_mixes_with_a_slice_and_a_mesh_by_depth() {
    let Some(ctx) = gpu() else { return };
    let f = field([33, 33, 33], |_| 0.5);
    let t = constant_tf([1.0; 3], 0.3);
    let gray = tf(
        (0.0, 1.0),
        &[(0.0, [0.0; 3], 1.0), (1.0, [1.0; 3], 1.0)],
        1.0,
    );
    let slice = Arc::new(Renderable::Slice(SliceRenderable {
        field: f.clone(),
        colormap: gray,
        a: [-1.0, -1.0, 0.0],
        v1: [2.0, 0.0, 0.0],
        v2: [0.0, 2.0, 0.0],
        transparent_below: None,
        interpolation: voxflow::data::Interpolation::Linear,
    }));
    // A square at z = 0.5 over x > 0.
    let mesh = Mesh {
        positions: vec![
            [0.0, -1.0, 0.5],
            [1.0, -1.0, 0.5],
            [1.0, 1.0, 0.5],
            [0.0, 1.0, 0.5],
        ],
        normals: vec![[0.0, 0.0, 1.0]; 4],
        indices: vec![0, 1, 2, 0, 2, 3],
        scalars: None,
    };
    let surface = Arc::new(Renderable::Surface(SurfaceRenderable {
        mesh: Arc::new(mesh),
        coloring: SurfaceColoring::Solid([0.4; 3]),
        two_sided: false,
    }));
    let items = [volume(&f, &t, style()), slice, surface];
    let img = render(&ctx, &items, &top());
    // Left of centre: volume over z ∈ [0, 1] in front of the slice (grey 0.5).
    let left = img.get(C - 6, C);
    let want = to_u8(ea_box(0.3, 1.0) + (1.0 - 0.3) * 0.5);
    assert!((left[0] as i32 - want).abs() <= 1, "{left:?} vs {want}");
    // Right: volume over z ∈ [0.5, 1] in front of the lit square (0.4·0.9 + 0.25).
    let right = img.get(C + 6, C);
    let want = to_u8(ea_box(0.3, 0.5) + 0.7f64.sqrt() * (0.4 * 0.9 + 0.25));
    assert!((right[0] as i32 - want).abs() <= 1, "{right:?} vs {want}");
}

fn ml(p: [f64; 3]) -> f64 {
    let (fm, a) = (6.0, 0.25);
    let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
    let rho = (2.0 * std::f64::consts::PI * fm * (std::f64::consts::PI * r / 2.0).cos()).cos();
    (1.0 - (std::f64::consts::PI * p[2] / 2.0).sin() + a * (1.0 + rho)) / (2.0 * (1.0 + a))
}

fn band_tf() -> Arc<TransferFunction> {
    tf(
        (0.0, 1.0),
        &[
            (0.0, [0.2, 0.3, 0.9], 0.0),
            (0.55, [0.2, 0.5, 0.9], 0.0),
            (0.65, [0.9, 0.6, 0.2], 0.6),
            (0.8, [1.0, 0.9, 0.5], 0.0),
        ],
        0.1,
    )
}

fn perspective() -> CameraParams {
    CameraParams {
        azimuth: 30.0,
        elevation: 25.0,
        ..CameraParams::default()
    }
}

#[test]
fn volume_skipping_changes_nothing_but_the_work() {
    let Some(ctx) = gpu() else { return };
    let f = field([64, 64, 64], ml);
    let t = band_tf();
    for (what, st) in [
        ("post", style()),
        (
            "preint",
            VolumeStyle {
                classification: Classification::PreIntegrated,
                ..style()
            },
        ),
        (
            "pre jitter shading",
            VolumeStyle {
                classification: Classification::Pre,
                jitter: true,
                shading: true,
                ..style()
            },
        ),
    ] {
        let on = VolumeStyle {
            skipping: true,
            ..st.clone()
        };
        let off = VolumeStyle {
            skipping: false,
            ..st
        };
        let (a, na) = render_scene_counted(
            &ctx,
            &[volume(&f, &t, on)],
            &perspective(),
            128,
            128,
            [0.0; 3],
        )
        .unwrap();
        let (b, nb) = render_scene_counted(
            &ctx,
            &[volume(&f, &t, off)],
            &perspective(),
            128,
            128,
            [0.0; 3],
        )
        .unwrap();
        let d = diff_images(&a, &b, 1).unwrap();
        assert!(
            d.max <= 1,
            "{what}: skipping changed the image by {}",
            d.max
        );
        let (na, nb) = (na.samples, nb.samples);
        assert!(na < nb, "{what}: skipping took {na} samples, without {nb}");
        assert!(a.pixels.iter().any(|p| p[0] > 20), "{what}: empty image");
    }
}

#[test]
fn volume_opacity_correction_and_early_termination() {
    let Some(ctx) = gpu() else { return };
    let f = field([64, 64, 64], ml);
    let t = band_tf();
    let at = |st: VolumeStyle| {
        render_scene(
            &ctx,
            &[volume(&f, &t, st)],
            &perspective(),
            128,
            128,
            [0.0; 3],
        )
        .unwrap()
    };
    for cls in [Classification::Post, Classification::PreIntegrated] {
        let fine = at(VolumeStyle {
            step: 0.25,
            classification: cls,
            ..style()
        });
        let half = at(VolumeStyle {
            step: 0.5,
            classification: cls,
            ..style()
        });
        let d = diff_images(&fine, &half, 4).unwrap();
        assert!(
            d.mean < 0.5 && d.frac_over < 0.002,
            "{cls:?}: halving the step changed the image: {d:?}"
        );
    }
    let off = at(style());
    let on = at(VolumeStyle {
        early_termination: 0.99,
        ..style()
    });
    let d = diff_images(&off, &on, 3).unwrap();
    assert_eq!(d.frac_over, 0.0, "early termination at 0.99: {d:?}");
}

#[test]
fn volume_counters_camera_and_transfer_function_changes() {
    let Some(p) = fresh_provider() else { return };
    let ctx = p.get().unwrap();
    let f = field([40, 40, 40], ml);
    let t = band_tf();
    let st = VolumeStyle {
        classification: Classification::PreIntegrated,
        ..VolumeStyle::default()
    };
    let draw = |t: &Arc<TransferFunction>, st: &VolumeStyle, cam: &CameraParams| {
        render_scene(&ctx, &[volume(&f, t, st.clone())], cam, 32, 32, [0.0; 3]).unwrap()
    };
    draw(&t, &st, &perspective());
    let c0 = ctx.counts();
    assert_eq!(
        (
            c0.volume_uploads,
            c0.volume_tf_uploads,
            c0.preint_uploads,
            c0.skip_uploads,
            c0.minmax_builds
        ),
        (1, 1, 1, 1, 1)
    );
    draw(&t, &st, &perspective().orbited(40.0));
    draw(&t, &st, &top());
    let c1 = ctx.counts();
    assert_eq!(c1.frames, c0.frames + 2);
    assert_eq!(
        (
            c1.volume_uploads,
            c1.volume_tf_uploads,
            c1.preint_uploads,
            c1.skip_uploads
        ),
        (1, 1, 1, 1)
    );
    // A new transfer function: new tables, no volume upload, no new min–max grid.
    let t2 = tf(
        (0.0, 1.0),
        &[(0.0, [1.0; 3], 0.0), (1.0, [1.0; 3], 0.2)],
        0.1,
    );
    draw(&t2, &st, &perspective());
    let c2 = ctx.counts();
    assert_eq!(
        (
            c2.volume_uploads,
            c2.volume_tf_uploads,
            c2.preint_uploads,
            c2.skip_uploads,
            c2.minmax_builds
        ),
        (1, 2, 2, 2, 1)
    );
    // A new step: only a new pre-integration table.
    draw(
        &t2,
        &VolumeStyle {
            step: 0.5,
            ..st.clone()
        },
        &perspective(),
    );
    let c3 = ctx.counts();
    assert_eq!(
        (
            c3.volume_uploads,
            c3.volume_tf_uploads,
            c3.preint_uploads,
            c3.skip_uploads
        ),
        (1, 2, 3, 2)
    );
}

#[test]
fn volume_corrected_table_once_per_transfer_function_and_step() {
    let Some(p) = fresh_provider() else { return };
    let ctx = p.get().unwrap();
    let f = field([40, 40, 40], ml);
    let t = band_tf();
    let st = VolumeStyle::default();
    assert_eq!(st.classification, Classification::Post);
    let draw = |st: &VolumeStyle, cam: &CameraParams| {
        render_scene(&ctx, &[volume(&f, &t, st.clone())], cam, 32, 32, [0.0; 3]).unwrap()
    };
    draw(&st, &perspective());
    draw(&st, &perspective().orbited(40.0));
    let c0 = ctx.counts();
    // Fixed-step post-classification reads the step-corrected table, not the plain one.
    assert_eq!((c0.corrected_tf_uploads, c0.volume_tf_uploads), (1, 0));
    let half = VolumeStyle {
        step: 0.5,
        ..st.clone()
    };
    draw(&half, &perspective());
    draw(&half, &top());
    let c1 = ctx.counts();
    assert_eq!((c1.corrected_tf_uploads, c1.volume_tf_uploads), (2, 0));
}

#[test]
fn volume_stress_nan_constant_thin_and_step_edge() {
    let Some(ctx) = gpu() else { return };
    // NaN voxels: classified as the bottom of the range (transparent here), ignored by MIP.
    let f = field([33, 33, 33], |p| if p[0] > 0.5 { f64::NAN } else { 0.5 });
    let t = tf(
        (0.0, 1.0),
        &[
            (0.0, [1.0; 3], 0.0),
            (0.4, [1.0; 3], 0.0),
            (0.5, [1.0; 3], 0.3),
        ],
        1.0,
    );
    for mode in [
        VolumeMode::Emission,
        VolumeMode::Mip,
        VolumeMode::MinIp,
        VolumeMode::Average,
        VolumeMode::Isosurface,
    ] {
        for cls in [
            Classification::Post,
            Classification::Pre,
            Classification::PreIntegrated,
        ] {
            let st = VolumeStyle {
                mode,
                classification: cls,
                shading: true,
                isovalue: 0.25,
                ..style()
            };
            let img = render(&ctx, &[volume(&f, &t, st)], &top());
            if mode == VolumeMode::Emission {
                assert_px(&img, ea_box(0.3, 2.0), 1, &format!("NaN field {cls:?}"));
                // Over the NaN part: transparent.
                assert_eq!(img.get(N - 12, C), [0, 0, 0, 255]);
            }
        }
    }
    // Constant field with shading: the gradient vanishes, the colour stays unshaded.
    let f = field([17, 17, 17], |_| 0.5);
    let t = constant_tf([0.6; 3], 0.3);
    let img = render(
        &ctx,
        &[volume(
            &f,
            &t,
            VolumeStyle {
                shading: true,
                ..style()
            },
        )],
        &top(),
    );
    assert_px(&img, 0.6 * ea_box(0.3, 2.0), 1, "constant shaded");
    // A one-voxel-thick volume spans ±½ voxel: visible from above and from the side.
    let f = Arc::new(
        ScalarField::new(
            [16, 16, 1],
            [0.1; 3],
            [-0.75, -0.75, 0.0],
            Voxels::F32(vec![0.5; 256]),
        )
        .unwrap(),
    );
    let t = constant_tf([1.0; 3], 0.5);
    let img = render(&ctx, &[volume(&f, &t, style())], &top());
    assert_px(&img, ea_box(0.5, 0.1), 1, "thin from above");
    // Step-edge transfer function on a ramp in z: opaque 0.5 per unit above f = 0.5 (z > 0).
    let f = field([33, 33, 33], |p| (p[2] + 1.0) / 2.0);
    let t = tf(
        (0.0, 1.0),
        &[
            (0.0, [1.0; 3], 0.0),
            (0.5, [1.0; 3], 0.0),
            (0.5, [1.0; 3], 0.5),
            (1.0, [1.0; 3], 0.5),
        ],
        1.0,
    );
    for (what, cls, step) in [
        ("post 1", Classification::Post, 1.0),
        ("post 0.3", Classification::Post, 0.3),
        ("preint 1", Classification::PreIntegrated, 1.0),
        ("pre 1", Classification::Pre, 1.0),
    ] {
        let img = render(
            &ctx,
            &[volume(
                &f,
                &t,
                VolumeStyle {
                    classification: cls,
                    step,
                    ..style()
                },
            )],
            &top(),
        );
        assert_px(&img, ea_box(0.5, 1.0), 3, &format!("step edge {what}"));
    }
}

/// RMSE and largest channel error (RGB, 0–1) of a GPU image against the reference.
fn error(a: &Image, b: &Image) -> (f64, f64) {
    let (mut sum, mut max) = (0.0f64, 0.0f64);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let d = (p[c] as f64 - q[c] as f64) / 255.0;
            sum += d * d;
            max = max.max(d.abs());
        }
    }
    ((sum / (a.pixels.len() * 3) as f64).sqrt(), max)
}

#[test]
fn volume_every_mode_matches_the_cpu_reference() {
    use voxflow::render::render_reference;
    let Some(ctx) = gpu() else { return };
    let f = field([48, 48, 48], ml);
    let band = band_tf();
    let gray = tf(
        (0.0, 1.0),
        &[(0.0, [0.0; 3], 0.0), (1.0, [1.0; 3], 1.0)],
        1.0,
    );
    let iso = tf((0.0, 1.0), &[(0.0, [0.9, 0.6, 0.3], 1.0)], 1.0);
    let cam = perspective();
    let size = 96;
    let out = temp_dir("volume-reference");
    let base = VolumeStyle::default();
    // (what, transfer function, style, RMSE bound in RGB 0–1). Bounds are 1.5–2× what
    // lavapipe measured (post: 0.00086 / 0.0021 / 0.0076 / 0.019 at steps ¼, ½, 1, 2, the
    // midpoint rule's h²); the reference integrates to ~1e-4, so this is the GPU's own
    // discretisation. Isosurface errors are silhouette pixels where a step misses a thin
    // crossing the reference's ⅛-voxel scan finds.
    let cases: Vec<(&str, &Arc<TransferFunction>, VolumeStyle, f64)> = vec![
        (
            "post 0.25",
            &band,
            VolumeStyle {
                step: 0.25,
                ..base.clone()
            },
            0.002,
        ),
        (
            "post 0.5",
            &band,
            VolumeStyle {
                step: 0.5,
                ..base.clone()
            },
            0.004,
        ),
        ("post 1", &band, base.clone(), 0.012),
        (
            "post 2",
            &band,
            VolumeStyle {
                step: 2.0,
                ..base.clone()
            },
            0.03,
        ),
        (
            "post 1 noskip",
            &band,
            VolumeStyle {
                skipping: false,
                ..base.clone()
            },
            0.012,
        ),
        (
            "post 1 jitter",
            &band,
            VolumeStyle {
                jitter: true,
                ..base.clone()
            },
            0.015,
        ),
        (
            "post 1 shading",
            &band,
            VolumeStyle {
                shading: true,
                ..base.clone()
            },
            0.02,
        ),
        (
            "post 0.5 shading",
            &band,
            VolumeStyle {
                step: 0.5,
                shading: true,
                ..base.clone()
            },
            0.007,
        ),
        (
            "preint 1",
            &band,
            VolumeStyle {
                classification: Classification::PreIntegrated,
                ..base.clone()
            },
            0.016,
        ),
        (
            "preint 2",
            &band,
            VolumeStyle {
                step: 2.0,
                classification: Classification::PreIntegrated,
                ..base.clone()
            },
            0.03,
        ),
        (
            "preint 1 jitter shading",
            &band,
            VolumeStyle {
                classification: Classification::PreIntegrated,
                jitter: true,
                shading: true,
                ..base.clone()
            },
            0.02,
        ),
        (
            "adaptive 1e-3",
            &band,
            VolumeStyle {
                sampling: Sampling::Adaptive { tolerance: 1e-3 },
                ..base.clone()
            },
            0.004,
        ),
        (
            "mip",
            &gray,
            VolumeStyle {
                mode: VolumeMode::Mip,
                ..base.clone()
            },
            0.01,
        ),
        (
            "minip",
            &gray,
            VolumeStyle {
                mode: VolumeMode::MinIp,
                ..base.clone()
            },
            0.01,
        ),
        (
            "average",
            &gray,
            VolumeStyle {
                mode: VolumeMode::Average,
                ..base.clone()
            },
            0.004,
        ),
        (
            "isosurface",
            &iso,
            VolumeStyle {
                mode: VolumeMode::Isosurface,
                isovalue: 0.5,
                step: 0.5,
                ..base.clone()
            },
            0.04,
        ),
        (
            "isosurface shaded",
            &iso,
            VolumeStyle {
                mode: VolumeMode::Isosurface,
                isovalue: 0.5,
                step: 0.5,
                shading: true,
                ..base.clone()
            },
            0.045,
        ),
    ];
    let mut failures = Vec::new();
    let mut refs: Vec<(String, Image)> = Vec::new();
    for (what, t, st, bound) in cases {
        // The reference depends on the mode, the transfer function and shading only.
        let key = format!("{:?} {:p} {}", st.mode, Arc::as_ptr(t), st.shading);
        let items = [volume(&f, t, st.clone())];
        let reference = match refs.iter().find(|(k, _)| *k == key) {
            Some((_, r)) => r.clone(),
            None => {
                let r = render_reference(&items, &cam, size, size, [0.0; 3]);
                refs.push((key, r.clone()));
                r
            }
        };
        let img = render_scene(&ctx, &items, &cam, size, size, [0.0; 3]).unwrap();
        let (rmse, max) = error(&img, &reference);
        eprintln!("{what}: RMSE {rmse:.5}, max {max:.4} (bound {bound})");
        if rmse > bound {
            let _ = img.save_png(&out.join(format!("{what}-gpu.png")));
            let _ = reference.save_png(&out.join(format!("{what}-ref.png")));
            failures.push(format!("{what}: RMSE {rmse:.5} > {bound}"));
        }
    }
    assert!(
        failures.is_empty(),
        "{failures:?} (images in {})",
        out.display()
    );
}

#[test]
fn volume_grazing_rays_along_a_face_are_all_or_nothing() {
    let Some(ctx) = gpu() else { return };
    let f = field([33, 33, 33], |_| 0.5);
    let t = constant_tf([1.0; 3], 0.3);
    // Orthographic along −X; the zoom puts pixel row 16's centre exactly on the face z = 1
    // (ndc 1 − 33/65 = 1/h with h = √3 / zoom), so its rays run inside the face plane.
    let cam = CameraParams {
        azimuth: 90.0,
        elevation: 0.0,
        projection: Projection::Orthographic,
        zoom: 3f64.sqrt() / (65.0 / 32.0),
        ..CameraParams::default()
    };
    let want = to_u8(ea_box(0.3, 2.0));
    for st in [
        style(),
        VolumeStyle {
            classification: Classification::PreIntegrated,
            ..style()
        },
        VolumeStyle {
            mode: VolumeMode::Mip,
            ..style()
        },
    ] {
        let img = render(&ctx, &[volume(&f, &t, st.clone())], &cam);
        let want = if st.mode == VolumeMode::Mip {
            to_u8(0.3)
        } else {
            want
        };
        for y in [15, 16, 17] {
            for x in 20..45 {
                let p = img.get(x, y)[0] as i32;
                assert!(
                    p == 0 || (p - want).abs() <= 1,
                    "{:?} row {y}, column {x}: {p} is neither background nor {want}",
                    st.mode
                );
            }
        }
        // Inside the face the full box depth is integrated.
        assert!((img.get(32, 20)[0] as i32 - want).abs() <= 1);
    }
}

/// `Filtering::Hardware` (the texture unit's linear filtering on R32Float, the default) and
/// `Filtering::Shader` (eight loads in the stored type) evaluate the same reconstruction: on
/// every mode and classification, on an f32 and a u8 field, they agree to rounding, and both
/// stay within the post-classified bound of the reference test; the u8 field's f32 copy is
/// uploaded once and only for the hardware path.
#[test]
fn volume_hardware_and_shader_filtering_agree() {
    use voxflow::render::render_reference;
    // Its own device, so the upload counters are this test's alone.
    let Some(p) = fresh_provider() else { return };
    let ctx = p.get().unwrap();
    if ctx.adapter_info.name.contains("llvmpipe") {
        // lavapipe filters f32 textures: the hardware path really runs here.
        assert!(ctx.filters_f32(), "llvmpipe without FLOAT32_FILTERABLE");
    }
    let f32_field = field([40, 40, 40], ml);
    let u8_field = Arc::new(
        ScalarField::from_fn::<u8>([40, 40, 40], [2.0 / 39.0; 3], [-1.0; 3], |p| {
            (ml(p) * 255.0).round()
        })
        .unwrap(),
    );
    let band = band_tf();
    let band255 = tf(
        (0.0, 255.0),
        &[
            (0.0, [0.1, 0.2, 0.6], 0.0),
            (0.35, [0.1, 0.4, 0.9], 0.0),
            (0.5, [0.3, 0.7, 0.9], 0.12),
            (0.65, [0.95, 0.6, 0.2], 0.02),
            (1.0, [1.0, 0.9, 0.6], 0.02),
        ],
        0.05,
    );
    let cam = perspective();
    let size = 80;
    let base = VolumeStyle::default();
    let styles: Vec<(&str, VolumeStyle)> = vec![
        ("post", base.clone()),
        (
            "post 0.5 shaded jitter",
            VolumeStyle {
                step: 0.5,
                shading: true,
                jitter: true,
                ..base.clone()
            },
        ),
        (
            "preint",
            VolumeStyle {
                classification: Classification::PreIntegrated,
                ..base.clone()
            },
        ),
        (
            "pre",
            VolumeStyle {
                classification: Classification::Pre,
                ..base.clone()
            },
        ),
        (
            "adaptive",
            VolumeStyle {
                sampling: Sampling::Adaptive { tolerance: 0.01 },
                ..base.clone()
            },
        ),
        (
            "mip",
            VolumeStyle {
                mode: VolumeMode::Mip,
                ..base.clone()
            },
        ),
        (
            "average",
            VolumeStyle {
                mode: VolumeMode::Average,
                ..base.clone()
            },
        ),
        (
            "isosurface shaded",
            VolumeStyle {
                mode: VolumeMode::Isosurface,
                isovalue: 0.5,
                shading: true,
                ..base.clone()
            },
        ),
    ];
    let before = ctx.counts().volume_uploads;
    for (fname, f, t) in [("f32", &f32_field, &band), ("u8", &u8_field, &band255)] {
        let post_ref = render_reference(&[volume(f, t, base.clone())], &cam, size, size, [0.0; 3]);
        for (what, st) in &styles {
            let mut st = st.clone();
            if fname == "u8" && st.mode == VolumeMode::Isosurface {
                st.isovalue = 127.5;
            }
            let hw = VolumeStyle {
                filtering: Filtering::Hardware,
                ..st.clone()
            };
            let sh = VolumeStyle {
                filtering: Filtering::Shader,
                ..st.clone()
            };
            let a = render_scene(&ctx, &[volume(f, t, hw)], &cam, size, size, [0.0; 3]).unwrap();
            let b = render_scene(&ctx, &[volume(f, t, sh)], &cam, size, size, [0.0; 3]).unwrap();
            assert!(
                a.pixels.iter().any(|p| p[3] > 20),
                "{fname} {what}: empty image"
            );
            let d = diff_images(&a, &b, 1).unwrap();
            // Rounding only: the isosurface's first hit may move by a bisection step on a
            // silhouette pixel, nothing else by more than 1/255.
            let (max, frac) = if st.mode == VolumeMode::Isosurface {
                (255, 0.01)
            } else {
                (2, 0.002)
            };
            assert!(
                d.max <= max && d.frac_over <= frac,
                "{fname} {what}: hardware vs shader filtering differ by up to {} ({:.4} of \
                 pixels over 1)",
                d.max,
                d.frac_over
            );
            if *what == "post" {
                for (name, img) in [("hardware", &a), ("shader", &b)] {
                    let (rmse, _) = error(img, &post_ref);
                    assert!(
                        rmse < 0.012,
                        "{fname} post {name}: RMSE {rmse} vs the reference"
                    );
                }
            }
        }
    }
    // The f32 field's texture serves both paths; the u8 field has its own and an f32 copy.
    let uploads = ctx.counts().volume_uploads - before;
    let want = if ctx.filters_f32() { 3 } else { 2 };
    assert_eq!(uploads, want, "volume uploads");
}

/// Orthographic, looking along +Y (image x = world x, image up = world z).
fn front() -> CameraParams {
    CameraParams {
        azimuth: 0.0,
        elevation: 0.0,
        projection: Projection::Orthographic,
        ..CameraParams::default()
    }
}

/// `dims` voxels at unit spacing from the origin, value `f(i, j, k)`.
fn grid(dims: [usize; 3], f: impl Fn(usize, usize, usize) -> f32) -> Arc<ScalarField> {
    let mut v = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                v.push(f(i, j, k));
            }
        }
    }
    Arc::new(ScalarField::new(dims, [1.0; 3], [0.0; 3], Voxels::F32(v)).unwrap())
}

fn gray_opaque(range: (f64, f64)) -> Arc<TransferFunction> {
    tf(range, &[(0.0, [0.0; 3], 1.0), (1.0, [1.0; 3], 1.0)], 1.0)
}

/// MIP / MinIP see a feature one voxel thin along the ray in front of a broad plateau: the
/// samples sit where the ray crosses voxel-centre planes (fixed midpoint samples had read the
/// vessel as 0.5, under the plateau's 0.6, and refined the plateau).
#[test]
fn volume_mip_and_minip_keep_a_one_voxel_vessel() {
    let Some(ctx) = gpu() else { return };
    let vessel = |i: usize, j: usize, k: usize, on: f32, plateau: f32, off: f32| {
        if j == 10 && (4..28).contains(&i) && (14..18).contains(&k) {
            on
        } else if (20..26).contains(&j) {
            plateau
        } else {
            off
        }
    };
    let t = gray_opaque((0.0, 1.0));
    for (mode, f, want) in [
        (
            VolumeMode::Mip,
            grid([32; 3], |i, j, k| vessel(i, j, k, 1.0, 0.6, 0.0)),
            1.0,
        ),
        (
            VolumeMode::MinIp,
            grid([32; 3], |i, j, k| vessel(i, j, k, 0.0, 0.4, 1.0)),
            0.0,
        ),
    ] {
        for step in [1.0, 2.5] {
            let st = VolumeStyle {
                mode,
                step,
                ..style()
            };
            let img = render(&ctx, &[volume(&f, &t, st)], &front());
            assert_px(&img, want, 2, &format!("{mode:?} step {step} vessel"));
        }
    }
}

/// Average intensity of values far from 0 keeps the range's width: a constant 1e6 + 0.5 in a
/// range 1e6 … 1e6 + 1 is mid-grey (the f32 sum of the values had lost it); and a constant
/// field at a range of no width shows what MIP shows.
#[test]
fn volume_average_of_values_far_from_zero() {
    let Some(ctx) = gpu() else { return };
    let f = grid([32; 3], |_, _, _| 1_000_000.5);
    let t = gray_opaque((1e6, 1e6 + 1.0));
    for filtering in [Filtering::Hardware, Filtering::Shader] {
        let avg = VolumeStyle {
            mode: VolumeMode::Average,
            filtering,
            ..style()
        };
        let img = render(&ctx, &[volume(&f, &t, avg.clone())], &front());
        assert_px(
            &img,
            0.5,
            2,
            &format!("average of 1e6 + 0.5, {filtering:?}"),
        );
        let flat = grid([8; 3], |_, _, _| 5.0);
        let t5 = gray_opaque((5.0, 5.0));
        let a = render(&ctx, &[volume(&flat, &t5, avg)], &front());
        let mip = VolumeStyle {
            mode: VolumeMode::Mip,
            filtering,
            ..style()
        };
        let m = render(&ctx, &[volume(&flat, &t5, mip)], &front());
        assert_eq!(
            centre(&a),
            centre(&m),
            "average and MIP of a constant, {filtering:?}"
        );
    }
}

/// An 8³ core of +Inf inside a block of 50 reads +Inf (the top of the range) with either
/// filtering: the texture unit's filter makes NaN of an Inf neighbour even at weight 0 (MIP
/// had shown the core orange, the isosurface nothing), so such a field is filtered in the
/// shader, whose rules keep it.
#[test]
fn volume_an_inf_core_reads_as_the_top_with_either_filtering() {
    let Some(ctx) = gpu() else { return };
    let f = grid([32; 3], |i, j, k| {
        let inside = |lo: usize, hi: usize| [i, j, k].iter().all(|&c| (lo..hi).contains(&c));
        if inside(12, 20) {
            f32::INFINITY
        } else if inside(4, 28) {
            50.0
        } else {
            0.0
        }
    });
    let t = gray_opaque((0.0, 100.0));
    for filtering in [Filtering::Hardware, Filtering::Shader] {
        let mip = VolumeStyle {
            mode: VolumeMode::Mip,
            filtering,
            ..style()
        };
        let img = render(&ctx, &[volume(&f, &t, mip)], &front());
        assert_px(&img, 1.0, 2, &format!("MIP of the core, {filtering:?}"));
        let iso = VolumeStyle {
            mode: VolumeMode::Isosurface,
            isovalue: 75.0,
            filtering,
            ..style()
        };
        let img = render(&ctx, &[volume(&f, &t, iso)], &front());
        assert_eq!(
            centre(&img)[3],
            255,
            "isosurface around the core, {filtering:?}"
        );
    }
}

/// NaN voxels are ignored by the average and by the isosurface (no surface at a NaN sheet),
/// and a ray with no finite sample leaves the background; a region at exactly the isovalue
/// has no surface (marching cubes' tie rule). WGSL may fold `v != v`: these had rendered
/// black and a solid NaN sheet.
#[test]
fn volume_nan_sheets_and_isovalue_ties() {
    let Some(ctx) = gpu() else { return };
    let blue = [0.0, 0.0, 1.0];
    let shot = |f: &Arc<ScalarField>, t: &Arc<TransferFunction>, st: VolumeStyle| {
        render_scene(&ctx, &[volume(f, t, st)], &front(), N, N, blue).unwrap()
    };
    // Pixel columns over world x = 8 (left), 24 and 28 (right): the box is framed by its
    // bounding sphere, radius √3·15.5.
    let px =
        |x: f64| (C as f64 + 0.5 + (x - 15.5) * (N as f64 * 0.5) / (3f64.sqrt() * 15.5)) as u32;
    let f = grid([32; 3], |i, j, _| {
        if (8..10).contains(&j) || i >= 20 {
            f32::NAN
        } else {
            0.5
        }
    });
    let img = shot(
        &f,
        &gray_opaque((0.0, 1.0)),
        VolumeStyle {
            mode: VolumeMode::Average,
            ..style()
        },
    );
    let p = img.get(px(8.0), C);
    assert!(
        (p[0] as i32 - 128).abs() <= 2 && p[2] == p[0],
        "average through NaN: {p:?}"
    );
    assert_eq!(
        img.get(px(28.0), C),
        [0, 0, 255, 255],
        "all-NaN ray keeps the background"
    );
    // A NaN sheet in front of a cube that covers the left half only.
    let cube = |i: usize, j: usize| {
        if (15..21).contains(&j) && i <= 15 {
            100.0
        } else {
            0.0
        }
    };
    let f = grid([32; 3], |i, j, _| {
        if (8..10).contains(&j) {
            f32::NAN
        } else {
            cube(i, j)
        }
    });
    let iso = |v: f64| VolumeStyle {
        mode: VolumeMode::Isosurface,
        isovalue: v,
        ..style()
    };
    let t = gray_opaque((0.0, 100.0));
    let img = shot(&f, &t, iso(50.0));
    let p = img.get(px(8.0), C);
    assert!(
        (p[0] as i32 - 128).abs() <= 2 && p[2] == p[0],
        "cube behind NaN: {p:?}"
    );
    assert_eq!(
        img.get(px(24.0), C),
        [0, 0, 255, 255],
        "NaN sheet is no surface"
    );
    // Ties: the background equals the isovalue 0, the cube is above it: all on one side.
    let f = grid([32; 3], |i, j, _| cube(i, j));
    let img = shot(&f, &t, iso(0.0));
    for x in [8.0, 15.5, 24.0] {
        assert_eq!(
            img.get(px(x), C),
            [0, 0, 255, 255],
            "iso at the background, x {x}"
        );
    }
    // …while −0.0 puts the tied background below it: the cube's front face at x = 8.
    let img = shot(&f, &t, iso(-0.0));
    assert_ne!(
        img.get(px(8.0), C),
        [0, 0, 255, 255],
        "iso −0.0 sees the cube"
    );
}

/// Pre-classification interpolates opacity-weighted colour: the colour of a transparent
/// voxel never shows (it had bled blue into the red material next to it).
#[test]
fn volume_pre_classification_shows_no_transparent_colour() {
    let Some(ctx) = gpu() else { return };
    let f = field([48, 48, 48], ml);
    let t = tf(
        (0.0, 1.0),
        &[
            (0.0, [0.0, 0.0, 1.0], 0.0),
            (0.5, [0.0, 0.0, 1.0], 0.0),
            (0.5, [1.0, 0.0, 0.0], 0.5),
            (1.0, [1.0, 0.0, 0.0], 0.5),
        ],
        1.0,
    );
    let st = VolumeStyle {
        classification: Classification::Pre,
        ..style()
    };
    let img = render(&ctx, &[volume(&f, &t, st)], &perspective());
    let red = img.pixels.iter().filter(|p| p[0] > 50).count();
    let blue = img.pixels.iter().map(|p| p[2]).max().unwrap_or(0);
    assert!(
        red > 100 && blue <= 1,
        "{red} red pixels, blue up to {blue}"
    );
}

/// Two volumes whose depth ranges do not overlap composite in depth order, also where the
/// nearer one's centre is farther from the eye (a small box in front of a wide slab).
#[test]
fn volume_two_volumes_in_depth_order() {
    let Some(ctx) = gpu() else { return };
    let slab = Arc::new(
        ScalarField::new(
            [64, 2, 8],
            [3.0, 1.0, 1.0],
            [-96.0, 0.0, -3.5],
            Voxels::F32(vec![1.0; 1024]),
        )
        .unwrap(),
    );
    let small = Arc::new(
        ScalarField::new(
            [4, 2, 4],
            [1.0; 3],
            [60.0, -3.0, -1.5],
            Voxels::F32(vec![1.0; 32]),
        )
        .unwrap(),
    );
    let red = constant_tf([1.0, 0.0, 0.0], 0.99);
    let blue = constant_tf([0.0, 0.0, 1.0], 0.5);
    let cam = CameraParams {
        zoom: 1.9,
        ..front()
    };
    let items = [volume(&small, &red, style()), volume(&slab, &blue, style())];
    for order in [[0, 1], [1, 0]] {
        let list = [items[order[0]].clone(), items[order[1]].clone()];
        let img = render_scene(&ctx, &list, &cam, 400, 100, [0.0; 3]).unwrap();
        let reds: Vec<_> = img.pixels.iter().filter(|p| p[0] > 50).collect();
        assert!(!reds.is_empty(), "the small box is in view");
        // In front: 0.99 of red, then 0.01 of the slab's 0.5 blue behind it.
        for p in reds {
            assert!(p[0] >= 250 && p[2] <= 3, "{order:?}: {p:?}");
        }
    }
}

/// Adaptive sampling shades with `shading` (it had ignored it: the image was unshaded and
/// unlike its reference), and an opaque sample is opaque at any `unit_length` (a clamp had
/// left opacity 1 half transparent at unit_length 100).
#[test]
fn volume_adaptive_shades_and_keeps_opaque_opaque() {
    use voxflow::render::render_reference;
    let Some(ctx) = gpu() else { return };
    let f = field([33, 33, 33], |p| (p[0] + 1.0) / 2.0);
    let t = tf(
        (0.0, 1.0),
        &[(0.0, [0.8; 3], 0.3), (1.0, [0.8; 3], 0.3)],
        1.0,
    );
    let cam = perspective();
    let adaptive = |shading| VolumeStyle {
        sampling: Sampling::Adaptive { tolerance: 0.001 },
        shading,
        ..style()
    };
    let items = [volume(&f, &t, adaptive(true))];
    let gpu_img = render_scene(&ctx, &items, &cam, N, N, [0.0; 3]).unwrap();
    let reference = render_reference(&items, &cam, N, N, [0.0; 3]);
    let (rmse, max) = error(&gpu_img, &reference);
    assert!(
        rmse < 0.004 && max < 0.02,
        "adaptive shaded vs reference: {rmse} {max}"
    );
    let flat = render(&ctx, &[volume(&f, &t, adaptive(false))], &cam);
    assert!(
        error(&gpu_img, &flat).1 > 0.05,
        "shading changes the adaptive image"
    );
    // Opacity 1 per 100 units through a box 2 units deep: opaque.
    let opaque = Arc::new(
        TransferFunction::new(
            (0.0, 1.0),
            vec![ControlPoint {
                x: 0.0,
                rgb: [1.0; 3],
                opacity: 1.0,
            }],
            100.0,
        )
        .unwrap(),
    );
    let f = field([17, 17, 17], |_| 0.5);
    let img = render(&ctx, &[volume(&f, &opaque, adaptive(false))], &top());
    assert_px(&img, 1.0, 1, "adaptive, opacity 1 at unit_length 100");
}

/// Pre-integration of segments whose values leave a `Fixed` range narrower than the data (a
/// CT window): the parts beyond the range take the transfer function's end value, as the
/// reference does (both ends clamped before the lookup had lost them: 0.04 for 0.6 at step 4).
#[test]
fn volume_preintegration_beyond_a_narrow_range_matches_the_reference() {
    use voxflow::render::render_reference;
    let Some(ctx) = gpu() else { return };
    // A tent along z peaking at 2.5, above the range 0 – 1 for |z| < 0.3; opaque only near
    // the range's top (0.5 per unit at 1), so what lies above the range is most of the image.
    let f = field([33, 33, 33], |p| 2.5 * (1.0 - 2.0 * p[2].abs()));
    let t = tf(
        (0.0, 1.0),
        &[
            (0.0, [1.0; 3], 0.0),
            (0.95, [1.0; 3], 0.0),
            (1.0, [1.0; 3], 0.5),
        ],
        1.0,
    );
    for step in [1.0, 4.0] {
        let st = VolumeStyle {
            classification: Classification::PreIntegrated,
            step,
            ..style()
        };
        let items = [volume(&f, &t, st)];
        let gpu_img = render_scene(&ctx, &items, &top(), N, N, [0.0; 3]).unwrap();
        let reference = render_reference(&items, &top(), N, N, [0.0; 3]);
        let (rmse, max) = error(&gpu_img, &reference);
        assert!(rmse < 0.01 && max < 0.03, "step {step}: {rmse} {max}");
    }
}

/// Pre-integration converges as the step shrinks, also where the transfer function has an
/// opacity peak narrower than a cell of its table (review40: a tent 0.003 of the range wide,
/// read bilinearly from the 256² table near its diagonal, came out 30 % too dark at step
/// 1/16 and worse than at step 1). Here a shell of such a tent, spread over a few voxels by a
/// gentle gradient, so the reference resolves it.
#[test]
fn volume_preintegration_of_a_narrow_peak_converges_to_the_reference() {
    use voxflow::render::render_reference;
    let Some(ctx) = gpu() else { return };
    let peak = 0.5039;
    let f = field([33, 33, 33], |p| {
        peak + 0.05 * (0.6 - (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
    });
    let t = tf(
        (0.0, 1.0),
        &[
            (0.0, [1.0; 3], 0.0),
            (peak - 0.0015, [1.0; 3], 0.0),
            (peak, [1.0, 0.8, 0.3], 0.99),
            (peak + 0.0015, [1.0; 3], 0.0),
            (1.0, [1.0; 3], 0.0),
        ],
        0.1,
    );
    let mut errors = Vec::new();
    for step in [1.0, 0.25, 0.0625] {
        let st = VolumeStyle {
            classification: Classification::PreIntegrated,
            step,
            ..style()
        };
        let items = [volume(&f, &t, st)];
        let gpu_img = render_scene(&ctx, &items, &perspective(), N, N, [0.0; 3]).unwrap();
        let reference = render_reference(&items, &perspective(), N, N, [0.0; 3]);
        errors.push(error(&gpu_img, &reference));
    }
    // Measured on lavapipe: RMSE 0.0064, 0.0046, 0.0042 (the table alone: 0.065, 0.091,
    // 0.093, growing). Bounds: twice that, and no worse at a finer step.
    let (e1, e4, e16) = (errors[0].0, errors[1].0, errors[2].0);
    assert!(e1 < 0.013 && e4 < 0.009 && e16 < 0.0085, "{errors:?}");
    assert!(e16 <= e4 * 1.1 && e4 <= e1 * 1.1, "{errors:?}");
}

/// A field far from the world origin renders as the same field near it (the camera frames
/// both alike): the raycaster works relative to the field's origin, so f32 keeps its
/// precision there (in absolute coordinates at 10⁶ the image's edges had been scrambled).
#[test]
fn volume_far_from_the_origin_renders_as_near_it() {
    let Some(ctx) = gpu() else { return };
    let at = |o: f64| {
        Arc::new(
            ScalarField::from_fn::<f32>([40, 40, 40], [1.0; 3], [o; 3], |p| {
                ml([0, 1, 2].map(|a| (p[a] - o) / 19.5 - 1.0))
            })
            .unwrap(),
        )
    };
    let t = gray_opaque((0.0, 1.0));
    for mode in [VolumeMode::Mip, VolumeMode::Isosurface] {
        let st = VolumeStyle {
            mode,
            isovalue: 0.5,
            ..style()
        };
        let near = render(&ctx, &[volume(&at(0.0), &t, st.clone())], &perspective());
        let far = render(&ctx, &[volume(&at(1e6), &t, st)], &perspective());
        let (rmse, max) = error(&near, &far);
        assert!(rmse < 0.01 && max < 0.1, "{mode:?}: {rmse} {max}");
    }
}

/// `report.json` shows what the raycaster did: the viewer's samples and rays, and the skip
/// grid's empty blocks, so that skipping's saving is visible in a headless run.
#[test]
fn volume_counters_in_the_report() {
    if gpu().is_none() {
        return;
    }
    let project = |skipping: bool| {
        format!(
            r#"Project(format_version: 1, nodes: [
    Node(id: 1, name: "f", type_id: "source.analytic", type_version: 1, pos: (0, 0),
         params: (shape: MarschnerLobb(fm: 6.0, alpha: 0.25), dims: (48, 48, 48))),
    Node(id: 2, name: "tf", type_id: "color.colormap", type_version: 1, pos: (0, 0),
         params: (range: Fixed(0.0, 1.0), unit_length: 0.05, points: [
             (x: 0.0, rgb: (1.0, 1.0, 1.0), opacity: 0.0), (x: 0.85, rgb: (1.0, 1.0, 1.0), opacity: 0.0),
             (x: 0.9, rgb: (1.0, 0.5, 0.2), opacity: 0.5), (x: 1.0, rgb: (1.0, 0.5, 0.2), opacity: 0.5)])),
    Node(id: 3, name: "vol", type_id: "volume.render", type_version: 1, pos: (0, 0),
         params: (step: 0.5, skipping: {skipping})),
    Node(id: 4, name: "view", type_id: "view.viewer", type_version: 1, pos: (0, 0),
         params: (size: (64, 48))),
    Node(id: 5, name: "slice", type_id: "slice.ortho", type_version: 1, pos: (0, 0), params: ()),
    Node(id: 6, name: "flat", type_id: "view.viewer", type_version: 1, pos: (0, 0),
         params: (size: (32, 32))),
], links: [
    Link(from: (1, "field"), to: (3, "field")), Link(from: (2, "colormap"), to: (3, "colormap")),
    Link(from: (3, "scene"), to: (4, "scene")),
    Link(from: (1, "field"), to: (5, "field")), Link(from: (2, "colormap"), to: (5, "colormap")),
    Link(from: (5, "slice"), to: (6, "scene")),
])"#
        )
    };
    let run = |skipping: bool| {
        let name = format!("vol-counters-{skipping}");
        let path = repo().join(format!("{name}.ron"));
        let mut net =
            voxflow::project::load_str(&project(skipping), &format!("{name}.ron"), registry())
                .unwrap_or_else(|e| panic!("{e}"));
        let out = temp_dir(&name);
        let mut eval = voxflow::graph::Evaluator::new(provider().expect("the shared device"));
        voxflow::cli::run_project(&mut net, &path, &out, None, &mut eval)
            .unwrap_or_else(|e| panic!("{e}"));
        let text = std::fs::read(out.join("report.json")).unwrap();
        serde_json::from_slice::<serde_json::Value>(&text).unwrap()
    };
    let (on, off) = (run(true), run(false));
    let num = |r: &serde_json::Value, node: &str, key: &str| {
        info(r, node)[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{node}.{key} missing: {}", info(r, node)))
    };
    // The volume node: a step of half a voxel of the 2/47 spacing, and the diagonal's samples.
    let h = 0.5 * 2.0 / 47.0;
    assert!((num(&on, "vol", "world_step") - h).abs() < 1e-12);
    assert_eq!(
        num(&on, "vol", "diagonal_samples"),
        (12f64.sqrt() / h).ceil()
    );
    for r in [&on, &off] {
        assert_eq!(num(r, "view", "volumes"), 1.0);
        let rays = num(r, "view", "volume_rays");
        assert!(rays > 0.0 && rays < 64.0 * 48.0, "rays {rays}");
        let per_ray = num(r, "view", "samples_per_ray");
        assert!(
            (num(r, "view", "volume_samples") / rays - per_ray).abs() < 1e-9,
            "{per_ray}"
        );
        // A slice-only viewer ran no ray.
        assert!(info(r, "flat").get("volume_samples").is_none());
    }
    // Without skipping every ray samples its whole chord of the box (up to ~94 half-voxel
    // steps along the central rays), about 58 on average here.
    // The box covers about 1200 of the 64×48 pixels at zoom 1.
    assert!(num(&off, "view", "volume_rays") > 800.0);
    assert!(num(&off, "view", "samples_per_ray") > 40.0);
    assert!(info(&off, "view").get("skip_blocks").is_none());
    // With skipping: only values above 0.85 are visible, so most 8³ blocks are empty and
    // the rays take a fraction of the samples.
    let (blocks, empty) = (
        num(&on, "view", "skip_blocks"),
        num(&on, "view", "skip_blocks_empty"),
    );
    assert_eq!(blocks, 6.0 * 6.0 * 6.0);
    assert!(empty > 0.0 && empty < blocks, "{empty} of {blocks}");
    let (s_on, s_off) = (
        num(&on, "view", "volume_samples"),
        num(&off, "view", "volume_samples"),
    );
    assert!(
        s_on < 0.8 * s_off,
        "skipping took {s_on} samples, without {s_off}"
    );
    // A ray that crosses only empty blocks takes no sample.
    assert!(num(&on, "view", "volume_rays") < num(&off, "view", "volume_rays"));
}

/// Isosurface mode's error against the f64 reference is the step's: at one voxel a ray
/// crossing a feature thinner than the step between two samples misses it (the reference
/// scans at ⅛ voxel), so the bench's `iso-post` at step 1 on Marschner–Lobb 64³ shows a
/// large RMSE; at ⅛ voxel the two agree.
#[test]
fn volume_isosurface_error_is_the_steps() {
    let Some(ctx) = gpu() else { return };
    let f = field([64, 64, 64], ml);
    let t = band_tf();
    let cam = perspective();
    let at = |step: f64| {
        let st = VolumeStyle {
            mode: voxflow::data::VolumeMode::Isosurface,
            isovalue: 0.5,
            step,
            ..style()
        };
        let items = [volume(&f, &t, st)];
        let img = render_scene(&ctx, &items, &cam, 96, 96, [0.0; 3]).unwrap();
        let reference = voxflow::render::render_reference(&items, &cam, 96, 96, [0.0; 3]);
        let n = img.pixels.len() as f64 * 4.0;
        let sq: f64 = img
            .pixels
            .iter()
            .zip(&reference.pixels)
            .flat_map(|(a, b)| (0..4).map(move |c| (a[c] as f64 - b[c] as f64) / 255.0))
            .map(|d| d * d)
            .sum();
        (sq / n).sqrt()
    };
    let (coarse, fine) = (at(1.0), at(0.125));
    eprintln!("isosurface RMSE vs reference: step 1 {coarse:.4}, step 1/8 {fine:.4}");
    assert!(fine < 0.015, "step 1/8: RMSE {fine}");
    assert!(fine < coarse / 2.5, "step 1 {coarse} against 1/8 {fine}");
}

/// A volume 1000 times longer than it is wide is a needle thinner than a pixel from the
/// default camera: no ray meets it, and the viewer says so (it had been a blank image with
/// nothing said); zoomed in on it, rays meet it again and the note goes.
#[test]
fn volume_that_no_ray_meets_is_noted() {
    if gpu().is_none() {
        return;
    }
    let text = |zoom: f64, opacity: f64, long: f64| {
        format!(
            "Project(format_version: 1, nodes: [\
        Node(id: 1, name: \"field\", type_id: \"source.analytic\", type_version: 1, params: (dims: (8, 8, 8), bounds: ((0.0, 0.0, 0.0), ({long:?}, 1.0, 1.0)))),\
        Node(id: 2, name: \"colors\", type_id: \"color.colormap\", type_version: 1, params: (opacity: Constant({opacity:?}))),\
        Node(id: 3, name: \"vol\", type_id: \"volume.render\", type_version: 2, params: ()),\
        Node(id: 4, name: \"view\", type_id: \"view.viewer\", type_version: 1, params: (size: (64, 64), camera: (azimuth: 0.0, elevation: 90.0, zoom: {zoom:?})))],\
        links: [Link(from: (1, \"field\"), to: (2, \"field\")), Link(from: (1, \"field\"), to: (3, \"field\")),\
        Link(from: (2, \"colormap\"), to: (3, \"colormap\")), Link(from: (3, \"scene\"), to: (4, \"scene\"))])"
        )
    };
    let notes = |r: &serde_json::Value| {
        r["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["name"] == "view")
            .map(|n| n["notes"].to_string())
            .unwrap_or_default()
    };
    let (_, r) = run_text(&text(1.0, 1.0, 1000.0), "needle");
    assert_eq!(info(&r, "view")["volume_rays"], 0, "{r}");
    assert!(notes(&r).contains("no ray met the volume"), "{r}");
    let (_, r) = run_text(&text(200.0, 1.0, 1000.0), "needle-zoomed");
    assert!(
        info(&r, "view")["volume_rays"].as_u64().unwrap_or(0) > 0,
        "{r}"
    );
    assert!(!notes(&r).contains("no ray met"), "{r}");
    // A transparent map over a volume in full view: skipping ends every ray before a sample
    // (none counted), which is not this case (review32).
    let (_, r) = run_text(&text(1.0, 0.0, 1.0), "transparent");
    assert_eq!(info(&r, "view")["volume_rays"], 0, "{r}");
    assert!(!notes(&r).contains("no ray met"), "{r}");
}
