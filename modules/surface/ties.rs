//! Manifold at ties (issue 9 §2): marching cubes and tetrahedra on integer volumes at
//! isovalues equal to voxel values. Every mesh is judged by [`census`], a count made here from
//! the index buffer and the positions alone (not the kernel's stats, not `topology::check`):
//! triangles per undirected edge, boundary edges off the volume's border, repeated-index,
//! zero-area and duplicate triangles, and distinct vertices at the same point.
//!
//! The MNI tests read `mni152_t1_1mm.nii.gz` through `VOXFLOW_DATA` with the project's
//! convention (`io::common::data_file`): a set `VOXFLOW_DATA` without the file fails; with
//! neither it nor `../shared/data` they say so and return. The synthetic tests need no data.

use voxflow::data::{Mesh, ScalarField, Voxels};

use super::mc::test_util::{canon_tris, never, Lcg};
use super::mc::{extract, IsoOptions, IsoOutput, Method, Normals, EDGE_MARGIN};
use super::span::SpanIndex;

/// What [`census`] counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Census {
    triangles: usize,
    /// Undirected edges with more than two triangles.
    non_manifold_edges: usize,
    /// Edges with one triangle (allowed only on the volume's border).
    boundary_edges: usize,
    /// Boundary edges whose two ends do not lie on one face of the volume's box.
    inner_boundary_edges: usize,
    /// Two-triangle edges traversed in the same direction by both.
    misoriented_edges: usize,
    /// Triangles with a repeated index.
    repeated_index: usize,
    /// Triangles whose f64 cross product of the f32 positions is zero.
    zero_area: usize,
    /// Triangles with the vertex set of an earlier one (either orientation).
    duplicates: usize,
    /// Vertices at exactly the position of another vertex.
    coincident_vertices: usize,
}

impl Census {
    fn defects(&self) -> usize {
        self.non_manifold_edges
            + self.inner_boundary_edges
            + self.misoriented_edges
            + self.repeated_index
            + self.zero_area
            + self.duplicates
            + self.coincident_vertices
    }
}

/// Counts the defects of `m`, a mesh of `f` in world coordinates.
fn census(m: &Mesh, f: &ScalarField) -> Census {
    let (d, o, h) = (f.dims(), f.origin(), f.spacing());
    let hi: [f64; 3] = std::array::from_fn(|a| o[a] + (d[a] - 1) as f64 * h[a]);
    let on_face = |p: [f32; 3], a: usize, side: f64| (p[a] as f64 - side).abs() <= 1e-4 * h[a];
    let mut c = Census {
        triangles: m.indices.len() / 3,
        ..Default::default()
    };
    // (undirected edge key, traversed from its lower index) per triangle side.
    let mut edges: Vec<(u64, bool)> = Vec::with_capacity(m.indices.len());
    let mut sets: Vec<[u32; 3]> = Vec::with_capacity(c.triangles);
    for t in m.indices.chunks_exact(3) {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            c.repeated_index += 1;
            continue;
        }
        let p = |i: u32| m.positions[i as usize].map(|x| x as f64);
        let (a, b, q) = (p(t[0]), p(t[1]), p(t[2]));
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [q[0] - a[0], q[1] - a[1], q[2] - a[2]];
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        if n == [0.0; 3] {
            c.zero_area += 1;
        }
        let mut s = [t[0], t[1], t[2]];
        s.sort_unstable();
        sets.push(s);
        for k in 0..3 {
            let (x, y) = (t[k], t[(k + 1) % 3]);
            edges.push((((x.min(y) as u64) << 32) | x.max(y) as u64, x < y));
        }
    }
    sets.sort_unstable();
    c.duplicates = sets.windows(2).filter(|w| w[0] == w[1]).count();
    edges.sort_unstable();
    let mut g = 0;
    while g < edges.len() {
        let key = edges[g].0;
        let mut h = g;
        while h < edges.len() && edges[h].0 == key {
            h += 1;
        }
        match h - g {
            1 => {
                c.boundary_edges += 1;
                let (pa, pb) = (
                    m.positions[(key >> 32) as usize],
                    m.positions[(key & 0xffff_ffff) as usize],
                );
                let border = (0..3).any(|a| {
                    (on_face(pa, a, o[a]) && on_face(pb, a, o[a]))
                        || (on_face(pa, a, hi[a]) && on_face(pb, a, hi[a]))
                });
                if !border {
                    c.inner_boundary_edges += 1;
                }
            }
            2 => {
                if edges[g].1 == edges[g + 1].1 {
                    c.misoriented_edges += 1;
                }
            }
            _ => c.non_manifold_edges += 1,
        }
        g = h;
    }
    // `+ 0.0` maps −0.0 to +0.0 so that equal points have equal bits.
    let mut pts: Vec<[u32; 3]> = m
        .positions
        .iter()
        .map(|p| p.map(|x| (x + 0.0).to_bits()))
        .collect();
    pts.sort_unstable();
    c.coincident_vertices = pts.windows(2).filter(|w| w[0] == w[1]).count();
    c
}

fn iso_opts(method: Method, threads: usize) -> IsoOptions {
    IsoOptions {
        method,
        normals: Normals::Gradient,
        threads: Some(threads),
    }
}

fn run(f: &ScalarField, iso: f64, o: &IsoOptions, ix: Option<&SpanIndex>) -> IsoOutput {
    extract(f, iso, o, ix, &never).unwrap_or_else(|e| panic!("extract failed: {e}"))
}

/// `f` and `g = −f` at `iso` and `−iso`: same positions, same triangles reversed, normals
/// negated, same tie count.
fn assert_sign_inversion(f: &ScalarField, g: &ScalarField, iso: f64, method: Method, what: &str) {
    let o = iso_opts(method, 2);
    let a = run(f, iso, &o, None);
    let b = run(g, -iso, &o, None);
    assert_eq!(a.mesh.positions, b.mesh.positions, "{what}: positions");
    assert_eq!(
        canon_tris(&a.mesh, false),
        canon_tris(&b.mesh, true),
        "{what}: triangles"
    );
    assert_eq!(a.mesh.normals.len(), b.mesh.normals.len());
    for (x, y) in a.mesh.normals.iter().zip(&b.mesh.normals) {
        assert_eq!(*x, y.map(|q| -q), "{what}: normals");
    }
    assert_eq!(a.stats.tie_vertices, b.stats.tie_vertices, "{what}");
}

/// A random u8 volume with values in `0..levels`: iid voxels (every configuration, ambiguous
/// faces with ties) or constant 2×2×2 blocks (plateaus equal to the isovalue), and, when
/// `pad`, a border of zeros (so the surfaces at positive isovalues are closed).
pub(super) fn few_valued(
    rng: &mut Lcg,
    dims: [usize; 3],
    levels: u8,
    blocky: bool,
    pad: bool,
) -> Vec<u8> {
    let n = dims[0] * dims[1] * dims[2];
    let raw: Vec<u8> = (0..n).map(|_| (rng.next() * levels as f64) as u8).collect();
    let mut v = vec![0u8; n];
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let q = i + dims[0] * (j + dims[1] * k);
                let border = [i, j, k]
                    .iter()
                    .zip(&dims)
                    .any(|(&x, &m)| x == 0 || x + 1 == m);
                v[q] = if pad && border {
                    0
                } else if blocky {
                    raw[(i & !1) + dims[0] * ((j & !1) + dims[1] * (k & !1))]
                } else {
                    raw[q]
                };
            }
        }
    }
    v
}

fn field(dims: [usize; 3], v: Voxels) -> ScalarField {
    ScalarField::new(dims, [1.0, 0.75, 1.5], [-3.0, 2.0, 0.5], v).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn few_valued_u8_volumes_are_manifold_at_every_isovalue() {
    let mut rng = Lcg(41);
    let mut ties = 0u64;
    for case in 0..48 {
        let dims = [
            5 + (rng.next() * 8.0) as usize,
            5 + (rng.next() * 8.0) as usize,
            5 + (rng.next() * 8.0) as usize,
        ];
        let levels = 2 + (case % 4) as u8;
        let (blocky, pad) = (case % 3 == 1, case % 2 == 0);
        let v = few_valued(&mut rng, dims, levels, blocky, pad);
        let f = field(dims, Voxels::U8(v.clone()));
        let ix = SpanIndex::build(&f);
        // Every level (ties) and the midpoints between them (none).
        let isos: Vec<f64> = (0..2 * levels as usize + 1)
            .map(|q| q as f64 / 2.0)
            .collect();
        for &iso in &isos {
            for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
                let what =
                    format!("case {case} dims {dims:?} levels {levels} iso {iso} {method:?}");
                let one = run(&f, iso, &iso_opts(method, 1), None);
                let c = census(&one.mesh, &f);
                assert_eq!(c.defects(), 0, "{what}: {c:?}");
                if pad && iso > 0.0 {
                    assert_eq!(c.boundary_edges, 0, "{what}: not closed: {c:?}");
                }
                if iso.fract() == 0.0 && iso > 0.0 {
                    ties += one.stats.tie_vertices;
                }
                if iso.fract() != 0.0 {
                    assert_eq!(one.stats.tie_vertices, 0, "{what}: no voxel equals {iso}");
                }
                // Slabs and the span index give the same mesh.
                let three = run(&f, iso, &iso_opts(method, 3), Some(&ix));
                assert_eq!(
                    one.mesh, three.mesh,
                    "{what}: threads/index changed the mesh"
                );
                assert_eq!(one.stats.tie_vertices, three.stats.tie_vertices, "{what}");
                let used = {
                    let mut u = vec![false; one.mesh.positions.len()];
                    one.mesh.indices.iter().for_each(|&i| u[i as usize] = true);
                    u.iter().all(|&x| x)
                };
                assert!(used, "{what}: unreferenced vertices");
            }
        }
    }
    assert!(
        ties > 1000,
        "the volumes must exercise ties ({ties} tie vertices)"
    );
}

#[test]
fn sign_inversion_is_exact_with_ties() {
    let mut rng = Lcg(77);
    for case in 0..24 {
        let dims = [6 + case % 5, 7, 5 + case % 3];
        let v = few_valued(
            &mut rng,
            dims,
            3 + (case % 2) as u8,
            case % 3 == 2,
            case % 4 == 0,
        );
        let f = field(dims, Voxels::U8(v.clone()));
        let g16 = field(dims, Voxels::I16(v.iter().map(|&x| -(x as i16)).collect()));
        let g32 = field(dims, Voxels::F32(v.iter().map(|&x| -(x as f32)).collect()));
        for iso in [1.0, 1.5, 2.0, 3.0] {
            for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
                let what = format!("case {case} iso {iso} {method:?}");
                assert_sign_inversion(&f, &g16, iso, method, &format!("{what} i16"));
                assert_sign_inversion(&f, &g32, iso, method, &format!("{what} f32"));
            }
        }
        // Isovalue 0 on a signed field with zeros: `+0.0` (zeros above) against `−0.0` (zeros
        // below) of the negated field.
        let s: Vec<f32> = v.iter().map(|&x| x as f32 - 1.0).collect();
        let fs = field(dims, Voxels::F32(s.clone()));
        let gs = field(dims, Voxels::F32(s.iter().map(|x| -x).collect()));
        for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
            assert_sign_inversion(&fs, &gs, 0.0, method, &format!("case {case} iso 0"));
            let m = run(&fs, 0.0, &iso_opts(method, 1), None);
            assert_eq!(census(&m.mesh, &fs).defects(), 0);
            let m = run(&fs, -0.0, &iso_opts(method, 1), None);
            assert_eq!(census(&m.mesh, &fs).defects(), 0);
        }
    }
}

const _: () = assert!(EDGE_MARGIN < 1e-3);

/// Every marching-cubes vertex lies on a grid edge, within [`EDGE_MARGIN`] (in edge lengths)
/// of the linear interpolation of its ends, and at least that far from both ends.
#[test]
fn tie_vertices_are_displaced_at_most_the_edge_margin() {
    let mut rng = Lcg(5);
    let dims = [9, 8, 7];
    let v = few_valued(&mut rng, dims, 3, false, false);
    // Also f32 near-ties, which would round onto the voxel in f32 without the margin.
    let near: Vec<f32> = v
        .iter()
        .map(|&x| x as f32 + [0.0, 1e-6, -1e-6, 1e-9][(rng.next() * 4.0) as usize])
        .collect();
    let (mut moved, mut on_edge) = (0, 0);
    for f in [field(dims, Voxels::U8(v)), field(dims, Voxels::F32(near))] {
        let (o, h) = (f.origin(), f.spacing());
        let val = |i: [usize; 3]| match f.voxels() {
            Voxels::U8(x) => x[i[0] + dims[0] * (i[1] + dims[1] * i[2])] as f64,
            Voxels::F32(x) => x[i[0] + dims[0] * (i[1] + dims[1] * i[2])] as f64,
            _ => unreachable!(),
        };
        for iso in [1.0, 2.0] {
            let m = run(&f, iso, &iso_opts(Method::MarchingCubes, 1), None);
            assert_eq!(census(&m.mesh, &f).defects(), 0);
            for p in &m.mesh.positions {
                let x: [f64; 3] = std::array::from_fn(|a| (p[a] as f64 - o[a]) / h[a]);
                let frac: Vec<usize> = (0..3)
                    .filter(|&a| (x[a] - x[a].round()).abs() > 1e-5)
                    .collect();
                if frac.len() != 1 {
                    continue; // a centroid vertex of a cell (not on an edge)
                }
                on_edge += 1;
                let a = frac[0];
                let lo: [usize; 3] = std::array::from_fn(|b| {
                    if b == a {
                        x[b].floor() as usize
                    } else {
                        x[b].round() as usize
                    }
                });
                let mut up = lo;
                up[a] += 1;
                let (fa, fb) = (val(lo), val(up));
                let exact = (((iso as f32) as f64 - fa) / (fb - fa)).clamp(0.0, 1.0);
                let t = x[a] - lo[a] as f64;
                assert!(
                    (t - exact).abs() <= EDGE_MARGIN + 1e-5,
                    "vertex {p:?}: t {t} vs {exact}"
                );
                assert!(
                    (EDGE_MARGIN - 1e-5..=1.0 - EDGE_MARGIN + 1e-5).contains(&t),
                    "vertex {p:?}: t {t}"
                );
                if (t - exact).abs() > 1e-4 {
                    moved += 1;
                }
            }
        }
    }
    assert!(moved > 50 && on_edge > moved, "{moved} moved of {on_edge}");
}

pub(super) fn mni() -> Option<ScalarField> {
    let p = crate::modules::io::data_file("mni152_t1_1mm.nii.gz")?;
    let l = crate::modules::io::load(&p, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
    Some(l.field)
}

/// The 40³ crop at voxel (80, 150, 40) of the MNI T1: values 0 – 255, 210 distinct ones.
pub(super) fn mni_crop(f: &ScalarField) -> ScalarField {
    let (d, lo, n) = (f.dims(), [80usize, 150, 40], 40usize);
    let Voxels::U8(v) = f.voxels() else {
        panic!("the MNI template is u8")
    };
    let mut c = Vec::with_capacity(n * n * n);
    for k in lo[2]..lo[2] + n {
        for j in lo[1]..lo[1] + n {
            let r = lo[0] + d[0] * (j + d[1] * k);
            c.extend_from_slice(&v[r..r + n]);
        }
    }
    let (o, h) = (f.origin(), f.spacing());
    let org = std::array::from_fn(|a| o[a] + lo[a] as f64 * h[a]);
    ScalarField::new([n; 3], h, org, Voxels::U8(c)).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn mni_crop_is_manifold_at_every_isovalue_1_to_254() {
    let Some(full) = mni() else { return };
    let f = mni_crop(&full);
    let ix = SpanIndex::build(&f);
    let (mut with_ties, mut nonempty) = (0, 0);
    for iso in 1..=254 {
        let iso = iso as f64;
        let o = run(&f, iso, &iso_opts(Method::MarchingCubes, 2), Some(&ix));
        let c = census(&o.mesh, &f);
        assert_eq!(c.defects(), 0, "iso {iso}: {c:?}");
        // Vertex-manifold too (one fan per vertex), by the shared checker.
        let r = super::topology::check(&o.mesh);
        assert!(r.is_manifold_with_boundary(), "iso {iso}: {r:?}");
        nonempty += (c.triangles > 0) as usize;
        with_ties += (o.stats.tie_vertices > 0) as usize;
        if (iso as usize).is_multiple_of(9) {
            let t = run(&f, iso, &iso_opts(Method::MarchingTetrahedra, 1), None);
            let c = census(&t.mesh, &f);
            assert_eq!(c.defects(), 0, "MT iso {iso}: {c:?}");
        }
    }
    assert!(nonempty > 240 && with_ties > 200, "{nonempty} {with_ties}");
    let neg = Voxels::I16(match f.voxels() {
        Voxels::U8(v) => v.iter().map(|&x| -(x as i16)).collect(),
        _ => unreachable!(),
    });
    let g =
        ScalarField::new(f.dims(), f.spacing(), f.origin(), neg).unwrap_or_else(|e| panic!("{e}"));
    for iso in [1.0, 60.0, 120.0, 170.0, 254.0] {
        assert_sign_inversion(
            &f,
            &g,
            iso,
            Method::MarchingCubes,
            &format!("crop iso {iso}"),
        );
    }
}

#[test]
fn mni_full_volume_is_closed_and_manifold_at_120_and_170() {
    let Some(f) = mni() else { return };
    let ix = SpanIndex::build(&f);
    for iso in [120.0, 170.0] {
        let o = run(&f, iso, &IsoOptions::default(), Some(&ix));
        let c = census(&o.mesh, &f);
        eprintln!(
            "MNI iso {iso}: {c:?}, {} tie vertices",
            o.stats.tie_vertices
        );
        assert_eq!(c.defects(), 0, "iso {iso}: {c:?}");
        // The head does not touch the volume's border: the surface is closed.
        assert_eq!(c.boundary_edges, 0, "iso {iso}: {c:?}");
        assert!(
            o.stats.tie_vertices > 1000 && c.triangles > 100_000,
            "{c:?}"
        );
    }
}

/// The checker itself finds what it counts.
#[test]
fn census_detects_each_defect() {
    let f = field([3, 3, 3], Voxels::U8(vec![0; 27]));
    let (o, h) = (f.origin(), f.spacing());
    let p = |x: f64, y: f64, z: f64| {
        [
            (o[0] + x * h[0]) as f32,
            (o[1] + y * h[1]) as f32,
            (o[2] + z * h[2]) as f32,
        ]
    };
    // A closed tetrahedron inside the box.
    let tet = Mesh {
        positions: vec![
            p(0.5, 0.5, 0.5),
            p(1.5, 0.5, 0.5),
            p(0.5, 1.5, 0.5),
            p(0.5, 0.5, 1.5),
        ],
        normals: vec![],
        indices: vec![0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3],
        scalars: None,
    };
    assert_eq!(census(&tet, &f).defects(), 0);
    let with = |extra: &[u32]| {
        let mut m = tet.clone();
        m.indices.extend_from_slice(extra);
        census(&m, &f)
    };
    let c = with(&[0, 1, 2]);
    assert_eq!((c.duplicates, c.non_manifold_edges), (1, 3));
    assert_eq!(with(&[0, 0, 1]).repeated_index, 1);
    let mut m = tet.clone();
    m.indices.truncate(9);
    assert_eq!(census(&m, &f).inner_boundary_edges, 3);
    m.indices[0..3].copy_from_slice(&[0, 1, 2]);
    assert!(census(&m, &f).misoriented_edges > 0);
    let mut m = tet.clone();
    m.positions.push(m.positions[1]);
    m.positions.push(p(1.0, 0.5, 0.5));
    m.indices.extend_from_slice(&[4, 5, 0]);
    let c = census(&m, &f);
    assert_eq!((c.coincident_vertices, c.zero_area), (1, 1));
    // A boundary on a face of the box is allowed.
    let flat = Mesh {
        positions: vec![p(0.0, 0.5, 0.5), p(0.0, 1.5, 0.5), p(0.0, 0.5, 1.5)],
        normals: vec![],
        indices: vec![0, 1, 2],
        scalars: None,
    };
    let c = census(&flat, &f);
    assert_eq!((c.boundary_edges, c.inner_boundary_edges), (3, 0));
}
