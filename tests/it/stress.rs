//! Stress and bad-input cases: NaN/Inf voxels, constant fields, isovalues equal to voxel
//! values, a camera inside the volume, fields beyond the GPU's limits.

use std::sync::Arc;

use voxflow::data::{Renderable, ScalarField, SliceRenderable, Voxels};
use voxflow::graph::{Evaluator, Network, NodeStatus};
use voxflow::modules::color::colormap::{build, ColormapParams};
use voxflow::modules::surface::{extract, topology, IsoOptions};
use voxflow::render::{render_reference, render_scene, CameraParams};

use crate::common::*;

fn slice_of(field: ScalarField, range: (f64, f64)) -> Arc<Renderable> {
    let field = Arc::new(field);
    let (lo, hi) = field.bounds();
    let tf = Arc::new(build(&ColormapParams::default(), range).unwrap());
    Arc::new(Renderable::Slice(SliceRenderable {
        field,
        colormap: tf,
        a: [lo[0], lo[1], (lo[2] + hi[2]) / 2.0],
        v1: [hi[0] - lo[0], 0.0, 0.0],
        v2: [0.0, hi[1] - lo[1], 0.0],
        transparent_below: None,
        interpolation: voxflow::data::Interpolation::Linear,
    }))
}

#[test]
fn nan_and_inf_voxels_render_like_the_reference() {
    let Some(gpu) = gpu() else { return };
    let mut v: Vec<f32> = (0..16 * 16 * 4).map(|i| (i % 16) as f32 / 15.0).collect();
    v[5] = f32::NAN;
    v[16 * 16 + 40] = f32::NAN;
    v[16 * 16 * 2 + 77] = f32::INFINITY;
    v[16 * 16 * 2 + 78] = f32::NEG_INFINITY;
    let f = ScalarField::new([16, 16, 4], [1.0; 3], [0.0; 3], Voxels::F32(v)).unwrap();
    assert_eq!(f.stats().non_finite, 4);
    let scene = vec![slice_of(f.clone(), f.value_range())];
    let cam = CameraParams {
        elevation: 90.0,
        ..Default::default()
    };
    let img = render_scene(&gpu, &scene, &cam, 96, 96, [0.0; 3]).unwrap();
    let reference = render_reference(&scene, &cam, 96, 96, [0.0; 3]);
    assert_close(&img, &reference, "nan-slice", &temp_dir("nan"));
    // Isosurfaces skip cells touching a non-finite voxel and stay clean.
    let out = extract(&f, 0.5, &IsoOptions::default(), None, &|| false).unwrap();
    assert!(out.stats.cells_nonfinite > 0);
    assert!(out.mesh.positions.iter().flatten().all(|c| c.is_finite()));
    assert!(topology::check(&out.mesh).is_clean());
}

/// ±Inf voxels in a slice take the colour map's end colours where they have a weight, on
/// the GPU as in the CPU reference; the trilinear `mix` had turned them and their neighbours
/// into NaN (the bottom colour), even at weight 0.
#[test]
fn infinite_voxels_take_the_end_colours_in_a_slice() {
    let Some(gpu) = gpu() else { return };
    let (nx, ny, nz) = (21, 6, 3);
    let mut v = Vec::with_capacity(nx * ny * nz);
    for _ in 0..ny * nz {
        for i in 0..nx {
            v.push(match i {
                4 => f32::NEG_INFINITY,
                10 => f32::INFINITY,
                16 => f32::NAN,
                _ => 5.0 + 0.5 * i as f32,
            });
        }
    }
    let f = ScalarField::new([nx, ny, nz], [1.0; 3], [0.0; 3], Voxels::F32(v)).unwrap();
    // Range 0 – 20: finite values stay below 15 (grey 191), so white is +Inf only.
    let cam = CameraParams {
        azimuth: 0.0,
        elevation: 90.0,
        projection: voxflow::render::Projection::Orthographic,
        ..Default::default()
    };
    let bg = [1.0, 0.0, 1.0];
    let white = |img: &voxflow::data::Image| {
        img.pixels
            .iter()
            .filter(|p| p[0] == 255 && p[1] == 255 && p[2] == 255)
            .count()
    };
    let black = |img: &voxflow::data::Image| {
        img.pixels
            .iter()
            .filter(|p| p[0] == 0 && p[1] == 0 && p[2] == 0)
            .count()
    };
    let out = temp_dir("inf-slice");
    // On a plane of voxel centres (z = 1: the z weights are 0 and 1) and between two.
    for z in [1.0, 0.75] {
        let gray = ColormapParams {
            preset: "gray".into(),
            ..Default::default()
        };
        let scene = vec![Arc::new(Renderable::Slice(SliceRenderable {
            field: Arc::new(f.clone()),
            colormap: Arc::new(build(&gray, (0.0, 20.0)).unwrap()),
            a: [0.0, 0.0, z],
            v1: [20.0, 0.0, 0.0],
            v2: [0.0, 5.0, 0.0],
            transparent_below: None,
            interpolation: voxflow::data::Interpolation::Linear,
        }))];
        let img = render_scene(&gpu, &scene, &cam, 200, 100, bg).unwrap();
        let reference = render_reference(&scene, &cam, 200, 100, bg);
        let _ = img.save_png(&out.join(format!("z{z}-gpu.png")));
        let (w, wr) = (white(&img), white(&reference));
        let (b, br) = (black(&img), black(&reference));
        // The +Inf column reads +Inf over (9, 11) in x: 2 of the 20 voxel widths.
        let slice_px = img
            .pixels
            .iter()
            .filter(|p| p[..3] != [255, 0, 255])
            .count();
        assert!(
            wr as f64 > 0.08 * slice_px as f64,
            "z {z}: reference white {wr} of {slice_px}"
        );
        assert!(
            (w as f64 - wr as f64).abs() <= 0.05 * wr as f64 + 10.0,
            "z {z}: white pixels: GPU {w}, reference {wr}"
        );
        // −Inf and NaN columns: the bottom colour over 2 voxel widths each.
        assert!(
            (b as f64 - br as f64).abs() <= 0.05 * br as f64 + 10.0,
            "z {z}: black pixels: GPU {b}, reference {br}"
        );
        assert!(br as f64 > 0.16 * slice_px as f64 && (br as f64) < 0.24 * slice_px as f64);
        assert_close(&img, &reference, &format!("inf-slice-z{z}"), &out);
    }
}

/// A slice of a field at 10⁶ (spacing 0.1) renders as the same field at the origin, in
/// perspective and orthographic views: the slice shader had worked in absolute f32 world
/// coordinates (grain 0.06 at 10⁶), which gave ragged edges and a quad off by ¾ voxel.
#[test]
fn slice_far_from_the_origin_renders_as_near_it() {
    let Some(gpu) = gpu() else { return };
    let (nx, ny, nz) = (40, 30, 20);
    let at = |o: [f64; 3]| {
        // Stripes 3 voxels wide and a bright marker in one corner: edges that show any shift.
        let mut v = Vec::with_capacity(nx * ny * nz);
        for _k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let stripe = if (i / 3 + j / 5) % 2 == 0 { 0.2 } else { 0.6 };
                    v.push(if i < 6 && j >= ny - 5 { 1.0 } else { stripe });
                }
            }
        }
        ScalarField::new([nx, ny, nz], [0.1; 3], o, Voxels::F32(v)).unwrap()
    };
    let gray = ColormapParams {
        preset: "gray".into(),
        ..Default::default()
    };
    let slice = |f: ScalarField| {
        let o = f.origin();
        Arc::new(Renderable::Slice(SliceRenderable {
            field: Arc::new(f),
            colormap: Arc::new(build(&gray, (0.0, 1.0)).unwrap()),
            a: [o[0], o[1], o[2] + 0.55],
            v1: [3.9, 0.0, 0.0],
            v2: [0.0, 2.9, 0.0],
            transparent_below: None,
            interpolation: voxflow::data::Interpolation::Linear,
        }))
    };
    let near = vec![slice(at([0.0; 3]))];
    let far = vec![slice(at([1e6, 1e6, 0.0]))];
    let out = temp_dir("far-slice");
    let cams = [
        CameraParams {
            azimuth: 30.0,
            elevation: 30.0,
            ..Default::default()
        },
        CameraParams {
            azimuth: 0.0,
            elevation: 90.0,
            projection: voxflow::render::Projection::Orthographic,
            ..Default::default()
        },
    ];
    let bg = [1.0, 0.0, 1.0];
    for (n, cam) in cams.iter().enumerate() {
        let a = render_scene(&gpu, &near, cam, 200, 200, bg).unwrap();
        let b = render_scene(&gpu, &far, cam, 200, 200, bg).unwrap();
        let _ = a.save_png(&out.join(format!("near{n}.png")));
        let _ = b.save_png(&out.join(format!("far{n}.png")));
        let over = a
            .pixels
            .iter()
            .zip(&b.pixels)
            .filter(|(p, q)| (0..3).any(|c| (p[c] as i32 - q[c] as i32).abs() > 8))
            .count();
        let drawn = a.pixels.iter().filter(|p| p[..3] != [255, 0, 255]).count();
        assert!(drawn > 5_000, "camera {n}: {drawn} slice pixels");
        // Rasterisation may decide a few edge pixels differently after f32 rounding.
        assert!(
            over as f64 <= 0.002 * drawn as f64,
            "camera {n}: {over} of {drawn} pixels differ by more than 8/255 (images in {})",
            out.display()
        );
        let reference = render_reference(&far, cam, 200, 200, bg);
        assert_close(&b, &reference, &format!("far-slice-{n}"), &out);
    }
}

#[test]
fn constant_field_renders_and_gives_an_empty_or_clean_surface() {
    let Some(gpu) = gpu() else { return };
    let f = ScalarField::new([8, 8, 8], [1.0; 3], [0.0; 3], Voxels::U8(vec![7; 512])).unwrap();
    assert_eq!(f.value_range(), (7.0, 7.0));
    let scene = vec![slice_of(f.clone(), f.value_range())];
    let cam = CameraParams::default();
    let img = render_scene(&gpu, &scene, &cam, 64, 64, [0.0; 3]).unwrap();
    let reference = render_reference(&scene, &cam, 64, 64, [0.0; 3]);
    assert_close(&img, &reference, "constant", &temp_dir("const"));
    // A constant f32 field, seen at an angle: every drawn pixel the map's bottom colour
    // (trilinear sums land an ulp off the value, and the step of a range of no width had
    // given some the top colour: review 34's speckle).
    for c in [0.3f32, 3.0, -1e6] {
        let g = ScalarField::new([9, 7, 5], [1.0; 3], [0.0; 3], Voxels::F32(vec![c; 315])).unwrap();
        let scene = vec![slice_of(g.clone(), g.value_range())];
        let img = render_scene(&gpu, &scene, &cam, 96, 96, [0.0; 3]).unwrap();
        let mut colours: Vec<[u8; 4]> = img
            .pixels
            .iter()
            .copied()
            .filter(|p| p[..3] != [0; 3])
            .collect();
        colours.sort();
        colours.dedup();
        assert_eq!(colours.len(), 1, "constant {c}: {colours:?}");
    }
    for iso in [6.0, 7.0, 8.0] {
        let m = extract(&f, iso, &IsoOptions::default(), None, &|| false)
            .unwrap()
            .mesh;
        let rep = topology::check(&m);
        assert!(rep.is_clean(), "iso {iso}: {rep:?}");
        assert!(m.positions.iter().flatten().all(|c| c.is_finite()));
    }
}

#[test]
fn isovalue_equal_to_voxel_values_on_real_integer_data() {
    // An int16 scan: integer isovalues equal to sample values occur all over it.
    let Some(dir) = std::env::var_os("VOXFLOW_DATA")
        .map(std::path::PathBuf::from)
        .or_else(|| Some(repo().join("../shared/data")).filter(|d| d.is_dir()))
    else {
        eprintln!("skipped: VOXFLOW_DATA not set and ../shared/data missing");
        return;
    };
    let path = dir.join("nibabel_anatomical.nii");
    let l =
        voxflow::modules::io::load(&path, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
    for iso in [0.0, 3000.0, 8000.0] {
        let m = extract(&l.field, iso, &IsoOptions::default(), None, &|| false)
            .unwrap()
            .mesh;
        let rep = topology::check(&m);
        assert!(rep.is_clean(), "iso {iso}: {rep:?}");
        assert!(rep.triangles > 0);
    }
}

#[test]
fn camera_inside_the_volume_does_not_break_rendering() {
    let Some(gpu) = gpu() else { return };
    let f =
        ScalarField::from_fn::<f32>([16, 16, 16], [0.1; 3], [-0.75; 3], |p| p[0] + p[1]).unwrap();
    let scene = vec![slice_of(f.clone(), f.value_range())];
    for zoom in [3.0, 30.0, 1e4] {
        let cam = CameraParams {
            zoom,
            ..Default::default()
        };
        let img = render_scene(&gpu, &scene, &cam, 48, 48, [0.0; 3]).unwrap();
        assert_eq!(img.pixels.len(), 48 * 48);
    }
}

#[test]
fn a_field_beyond_the_gpu_limit_is_refused_with_a_message() {
    let Some(gpu) = gpu() else { return };
    let max = gpu.limits.max_texture_dimension_3d as usize;
    let f = ScalarField::new(
        [max + 1, 2, 2],
        [1.0; 3],
        [0.0; 3],
        Voxels::U8(vec![0; (max + 1) * 4]),
    )
    .unwrap();
    let scene = vec![slice_of(f, (0.0, 1.0))];
    let e = render_scene(&gpu, &scene, &CameraParams::default(), 32, 32, [0.0; 3]).unwrap_err();
    assert!(e.contains("3D-texture limit"), "{e}");
    let e = render_scene(&gpu, &[], &CameraParams::default(), 0, 32, [0.0; 3]).unwrap_err();
    assert!(e.contains("image size"), "{e}");
}

#[test]
fn huge_dims_in_a_project_are_a_load_error_not_an_allocation() {
    let mut net = Network::new(registry());
    let id = net.add_node("source.analytic", "f").unwrap();
    let e = net
        .edit_params::<voxflow::modules::source::analytic::AnalyticParams>(id, |p| {
            p.dims = [1 << 20, 1 << 20, 1 << 20]
        })
        .unwrap_err();
    assert!(e.to_string().contains("exceeds"), "{e}");
    // And a failing node does not take the network down.
    let mut e = Evaluator::default();
    e.evaluate(&net, &[id]);
    assert_eq!(e.status(id), NodeStatus::Ready);
}

/// A slice of `field` at the middle z, grey over `range`, with its threshold and sampling.
fn slice_with(
    field: &Arc<ScalarField>,
    range: (f64, f64),
    transparent_below: Option<f64>,
    interpolation: voxflow::data::Interpolation,
) -> Arc<Renderable> {
    let Renderable::Slice(s) = slice_of((**field).clone(), range).as_ref().clone() else {
        unreachable!()
    };
    let gray = ColormapParams {
        preset: "gray".into(),
        ..Default::default()
    };
    Arc::new(Renderable::Slice(SliceRenderable {
        field: field.clone(),
        colormap: Arc::new(build(&gray, range).unwrap()),
        transparent_below,
        interpolation,
        ..s
    }))
}

fn top_down() -> CameraParams {
    CameraParams {
        elevation: 90.0,
        ..Default::default()
    }
}

/// Two slices in one plane (an overlay over its anatomy): the one later in the scene is
/// drawn, on the GPU as in the reference, in either order (review 33: the first had hidden
/// the second whatever the order, so a mask in its anatomy's plane vanished).
#[test]
fn the_later_of_two_coplanar_slices_is_drawn_over_the_first() {
    use voxflow::data::Interpolation::Linear;
    let Some(gpu) = gpu() else { return };
    let dims = [24, 24, 3];
    let anatomy = Arc::new(
        ScalarField::from_fn::<f32>(dims, [1.0; 3], [0.0; 3], |p| 0.2 + 0.01 * p[0]).unwrap(),
    );
    let mask = Arc::new(
        ScalarField::from_fn::<f32>(dims, [1.0; 3], [0.0; 3], |p| {
            (p[0] > 6.0 && p[0] < 14.0 && p[1] > 6.0 && p[1] < 14.0) as u8 as f64
        })
        .unwrap(),
    );
    let a = slice_with(&anatomy, (0.0, 1.0), None, Linear);
    let m = slice_with(&mask, (0.0, 1.0), Some(0.5), Linear);
    let white = |img: &voxflow::data::Image| {
        img.pixels
            .iter()
            .filter(|p| p[0] > 250 && p[1] > 250)
            .count()
    };
    let dir = temp_dir("coplanar");
    for (scene, want_mask) in [(vec![a.clone(), m.clone()], true), (vec![m, a], false)] {
        let img = render_scene(&gpu, &scene, &top_down(), 96, 96, [0.0; 3]).unwrap();
        let reference = render_reference(&scene, &top_down(), 96, 96, [0.0; 3]);
        assert_close(&img, &reference, "coplanar", &dir);
        let (w, wr) = (white(&img), white(&reference));
        if want_mask {
            // The mask's square is 7 of the slice's 23 voxels wide: ~1/11 of its pixels
            // (the slice covers about a third of the image).
            assert!(
                w > 150 && wr > 150,
                "mask over anatomy: {w} white pixels, reference {wr}"
            );
        } else {
            assert!(
                w == 0 && wr == 0,
                "anatomy over mask: {w} white pixels, reference {wr}"
            );
        }
    }
}

/// Where a threshold is set, NaN voxels are not drawn (a statistics map masked with NaN, as
/// SPM and FSL write them), on the GPU as in the reference; without one they take the bottom
/// colour, as documented.
#[test]
fn nan_is_not_drawn_where_a_threshold_is_set() {
    use voxflow::data::Interpolation::Linear;
    let Some(gpu) = gpu() else { return };
    let f = Arc::new(
        ScalarField::from_fn::<f32>([24, 24, 3], [1.0; 3], [0.0; 3], |p| {
            if p[0] < 12.0 {
                f64::NAN
            } else {
                0.5 + 0.02 * p[1]
            }
        })
        .unwrap(),
    );
    let blue = [0.0, 0.0, 1.0];
    let bluish =
        |img: &voxflow::data::Image| img.pixels.iter().filter(|p| p[2] > 250 && p[0] < 5).count();
    let dir = temp_dir("nan-threshold");
    let mut counts = Vec::new();
    for t in [None, Some(0.1)] {
        let scene = vec![slice_with(&f, (0.0, 1.0), t, Linear)];
        let img = render_scene(&gpu, &scene, &top_down(), 96, 96, blue).unwrap();
        let reference = render_reference(&scene, &top_down(), 96, 96, blue);
        assert_close(&img, &reference, "nan-threshold", &dir);
        counts.push((bluish(&img), bluish(&reference)));
    }
    // With the threshold, the NaN half shows the background: about half the slice more.
    let ((b0, r0), (b1, r1)) = (counts[0], counts[1]);
    assert!(b1 > b0 + 1500 && r1 > r0 + 1500, "{counts:?}");
}

/// `Nearest` shows only the values the voxels hold: a label volume of 1s and 9s has no pixel
/// of the colours between (trilinear draws a band of 2…8 along their border), on the GPU as
/// in the reference.
#[test]
fn nearest_interpolation_shows_only_the_labels_held() {
    use voxflow::data::Interpolation::{Linear, Nearest};
    let Some(gpu) = gpu() else { return };
    let f = Arc::new(
        ScalarField::from_fn::<u8>([12, 12, 3], [1.0; 3], [0.0; 3], |p| {
            if (p[0] + p[1]) < 11.0 {
                1.0
            } else {
                9.0
            }
        })
        .unwrap(),
    );
    let dir = temp_dir("nearest");
    let between = |img: &voxflow::data::Image| {
        // Grey over 0…10: label 1 is 25.5, label 9 is 229.5; the background is black.
        img.pixels
            .iter()
            .filter(|p| p[0] > 40 && p[0] < 215)
            .count()
    };
    let mut counts = Vec::new();
    for interpolation in [Linear, Nearest] {
        let scene = vec![slice_with(&f, (0.0, 10.0), None, interpolation)];
        let img = render_scene(&gpu, &scene, &top_down(), 96, 96, [0.0; 3]).unwrap();
        let reference = render_reference(&scene, &top_down(), 96, 96, [0.0; 3]);
        let d = assert_close(&img, &reference, "nearest", &dir);
        counts.push((between(&img), between(&reference), d.frac_over));
    }
    let ((l, lr, _), (n, nr, _)) = (counts[0], counts[1]);
    assert!(l > 200 && lr > 200, "trilinear band: {counts:?}");
    assert!(n == 0 && nr == 0, "nearest: {counts:?}");
    // A slice exactly half-way between two layers shows the higher one on every pixel (f32
    // rounding had striped it with both: review 35).
    let layers = Arc::new(
        ScalarField::from_fn::<u8>([16, 16, 9], [1.0; 3], [-8.0, -8.0, -72.0], |p| {
            (p[2] + 72.0) * 20.0
        })
        .unwrap(),
    );
    let Renderable::Slice(s) = slice_with(&layers, (0.0, 255.0), None, Nearest)
        .as_ref()
        .clone()
    else {
        unreachable!()
    };
    let half = Arc::new(Renderable::Slice(SliceRenderable {
        a: [s.a[0], s.a[1], -67.5],
        ..s
    }));
    let scene = vec![half];
    let cam = CameraParams {
        azimuth: 20.0,
        elevation: 50.0,
        ..Default::default()
    };
    let img = render_scene(&gpu, &scene, &cam, 128, 128, [0.0; 3]).unwrap();
    let reference = render_reference(&scene, &cam, 128, 128, [0.0; 3]);
    assert_close(&img, &reference, "nearest-half", &dir);
    let mut greys: Vec<u8> = img.pixels.iter().map(|p| p[0]).filter(|&g| g > 0).collect();
    greys.sort();
    greys.dedup();
    assert_eq!(
        greys,
        vec![100],
        "layer 5 (value 100) everywhere: {greys:?}"
    );
}
