//! Micro-benchmarks of the pure kernels (`cargo bench`). The user-facing run-time-vs-error
//! benchmarks are `voxflow bench isosurface|filters`, which also measure accuracy.

use voxflow::data::ScalarField;
use voxflow::modules::export::mesh::{encode, MeshFormat};
use voxflow::modules::filter::{gradient_magnitude, smooth, GradientParams, SmoothParams};
use voxflow::modules::slice::height_field::height_field;
use voxflow::modules::slice::plane::{Axis, PlaneSpec};
use voxflow::modules::source::analytic::{generate, AnalyticParams, Shape};
use voxflow::modules::surface::{extract, IsoOptions, Method, SpanIndex};

fn main() {
    divan::main();
}

fn ml(n: usize) -> ScalarField {
    generate(&AnalyticParams {
        shape: Shape::MarschnerLobb {
            fm: 6.0,
            alpha: 0.25,
        },
        dims: [n; 3],
        ..Default::default()
    })
    .expect("valid params")
}

#[divan::bench(args = [64, 128, 256])]
fn marching_cubes(bencher: divan::Bencher, n: usize) {
    let f = ml(n);
    let opts = IsoOptions {
        threads: Some(1),
        ..Default::default()
    };
    bencher.bench(|| extract(&f, 0.5, &opts, None, &|| false).map(|o| o.mesh.triangle_count()));
}

#[divan::bench(args = [64, 128])]
fn marching_tetrahedra(bencher: divan::Bencher, n: usize) {
    let f = ml(n);
    let opts = IsoOptions {
        method: Method::MarchingTetrahedra,
        threads: Some(1),
        ..Default::default()
    };
    bencher.bench(|| extract(&f, 0.5, &opts, None, &|| false).map(|o| o.mesh.triangle_count()));
}

#[divan::bench(args = [128, 256])]
fn isovalue_scrub_with_span_index(bencher: divan::Bencher, n: usize) {
    let f = ml(n);
    let index = SpanIndex::build(&f);
    let opts = IsoOptions {
        threads: Some(1),
        ..Default::default()
    };
    // An isovalue near the top of the range touches few blocks.
    bencher.bench(|| {
        extract(&f, 0.95, &opts, Some(&index), &|| false).map(|o| o.mesh.triangle_count())
    });
}

#[divan::bench(args = [128])]
fn gaussian_smooth(bencher: divan::Bencher, n: usize) {
    let f = ml(n);
    let p = SmoothParams {
        sigma: [0.03; 3],
        ..Default::default()
    };
    bencher.bench(|| smooth(&f, &p).map(|g| g.len()));
}

#[divan::bench(args = [128])]
fn gradient(bencher: divan::Bencher, n: usize) {
    let f = ml(n);
    bencher.bench(|| gradient_magnitude(&f, &GradientParams::default()).map(|g| g.len()));
}

#[divan::bench]
fn height_field_256(bencher: divan::Bencher) {
    let f = ml(128);
    let plane = PlaneSpec::Ortho {
        axis: Axis::Z,
        position: 0.0,
    }
    .resolve(&f)
    .expect("inside");
    bencher.bench(|| height_field(&f, &plane, [256, 256], 0.2).triangle_count());
}

/// Binary PLY encoding of the Marschner–Lobb isosurface (in memory; `io.export_mesh` then
/// writes and syncs the bytes).
#[divan::bench(args = [256])]
fn ply_encode(bencher: divan::Bencher, n: usize) {
    let f = ml(n);
    let opts = IsoOptions {
        threads: Some(1),
        ..Default::default()
    };
    let mesh = extract(&f, 0.5, &opts, None, &|| false)
        .expect("extracts")
        .mesh;
    bencher.bench(|| encode(&mesh, MeshFormat::Ply).map(|b| b.len()));
}
