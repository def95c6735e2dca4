//! Tests of the speed paths of [`super`]: the SIMD row classifiers against the scalar
//! reference, the work-balanced slab split, and thread-count independence on integer volumes.

use super::test_util::*;
use super::*;
use voxflow::data::Voxels;

/// `v ≥ iso` (in f32) bit by bit: the definition every classifier must match.
fn reference_bits<T: Voxel>(row: &[T], nw: usize, iso: f32) -> Vec<u64> {
    let mut b = vec![0u64; nw];
    for (i, x) in row.iter().enumerate() {
        if x.to_f32() >= iso {
            b[i / 64] |= 1 << (i % 64);
        }
    }
    b
}

fn check_rows<T: Voxel>(rows: &[Vec<T>], isos: &[f32], what: &str) {
    let paths = [RowPath::detect::<T>(), RowPath::Generic];
    for row in rows {
        let nx = row.len();
        let nw = nx.div_ceil(64) + 1;
        // Masks: every voxel; every other word; a span inside each word (as the span index
        // asks for); the last voxel only.
        let mut full = vec![0u64; nw];
        set_range(&mut full, 0, nx);
        let mut alternate = full.clone();
        for w in (1..nw).step_by(2) {
            alternate[w] = 0;
        }
        let mut spans = vec![0u64; nw];
        for w in 0..nw - 1 {
            set_range(&mut spans, (w * 64 + 5).min(nx), (w * 64 + 40).min(nx));
        }
        let mut last = vec![0u64; nw];
        set_range(&mut last, nx - 1, nx);
        for &iso in isos {
            let want = reference_bits(row, nw, iso);
            for mask in [&full, &alternate, &spans, &last] {
                for path in paths {
                    // Stale bits in words the mask skips must stay as they were.
                    let mut got = vec![0xdead_beef_u64; nw];
                    let mut bad = vec![0u64; nw];
                    let (read, any_bad) = classify_row(path, row, mask, &mut got, &mut bad, iso);
                    assert!(!any_bad && bad.iter().all(|&b| b == 0));
                    assert!(read as usize <= nx);
                    for w in 0..nw - 1 {
                        if mask[w] == 0 {
                            assert_eq!(got[w], 0xdead_beef, "{what} {path:?}: word {w} written");
                        } else {
                            assert_eq!(
                                got[w] & mask[w],
                                want[w] & mask[w],
                                "{what} {path:?} nx {nx} iso {iso} word {w}"
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn integer_row_classification_equals_the_scalar_reference() {
    let mut rng = Lcg(17);
    let lens = [1usize, 63, 64, 65, 128, 150, 197, 256];
    // u8: random values and runs of the value 120 (ties), isovalues on, between and outside
    // the values.
    let rows: Vec<Vec<u8>> = lens
        .iter()
        .map(|&n| {
            (0..n)
                .map(|i| {
                    if i % 7 < 2 {
                        120
                    } else {
                        (rng.next() * 256.0) as u8
                    }
                })
                .collect()
        })
        .collect();
    let isos = [
        -1e30,
        -3.0,
        0.0,
        0.5,
        1.0,
        119.5,
        120.0,
        120.25,
        170.0,
        254.5,
        255.0,
        255.5,
        256.0,
        1e30,
        f32::INFINITY,
        f32::NEG_INFINITY,
    ];
    check_rows(&rows, &isos, "u8");
    let rows: Vec<Vec<u16>> = lens
        .iter()
        .map(|&n| {
            (0..n)
                .map(|i| match i % 9 {
                    0 => 0,
                    1 => 65535,
                    2 => 1000,
                    _ => (rng.next() * 65536.0) as u16,
                })
                .collect()
        })
        .collect();
    let isos = [
        -5.0, 0.0, 0.5, 999.5, 1000.0, 32767.5, 32768.0, 40000.0, 65534.5, 65535.0, 65536.0,
    ];
    check_rows(&rows, &isos, "u16");
    let rows: Vec<Vec<i16>> = lens
        .iter()
        .map(|&n| {
            (0..n)
                .map(|i| match i % 9 {
                    0 => i16::MIN,
                    1 => i16::MAX,
                    2 => -1,
                    3 => 0,
                    _ => (rng.next() * 65536.0 - 32768.0) as i16,
                })
                .collect()
        })
        .collect();
    let isos = [
        -40000.0, -32768.0, -32767.5, -1.0, -0.5, 0.0, 0.5, 1.0, 32766.5, 32767.0, 32768.0,
    ];
    check_rows(&rows, &isos, "i16");
    // f32 (AVX2 and SSE2/scalar paths), non-finite values flagged.
    let rows: Vec<Vec<f32>> = lens
        .iter()
        .map(|&n| (0..n).map(|_| (rng.next() * 4.0 - 2.0) as f32).collect())
        .collect();
    check_rows(&rows, &[-1.0, 0.0, 0.25, 1.5], "f32");
}

#[test]
fn integer_thresholds_at_the_type_limits() {
    assert_eq!(int_threshold::<u8>(120.0), Some(120));
    assert_eq!(int_threshold::<u8>(119.01), Some(120));
    assert_eq!(int_threshold::<u8>(-7.0), Some(0));
    assert_eq!(int_threshold::<u8>(255.0), Some(255));
    assert_eq!(int_threshold::<u8>(255.5), None);
    assert_eq!(int_threshold::<u16>(65535.0), Some(65535));
    assert_eq!(int_threshold::<u16>(f32::INFINITY), None);
    assert_eq!(int_threshold::<i16>(f32::NEG_INFINITY), Some(-32768));
    assert_eq!(int_threshold::<i16>(-0.5), Some(0));
    assert_eq!(int_threshold::<f32>(0.0), None);
}

/// A u8 volume with a noisy blob (many voxels equal to the isovalues used) in a few z layers.
fn blob_u8(dims: [usize; 3], z: (usize, usize)) -> ScalarField {
    let mut rng = Lcg(5);
    let c = [
        dims[0] as f64 / 2.0,
        dims[1] as f64 / 2.0,
        (z.0 + z.1) as f64 / 2.0,
    ];
    let r = ((z.1 - z.0) as f64 / 2.0).min(dims[0] as f64 / 2.5);
    let mut v = vec![0u8; dims[0] * dims[1] * dims[2]];
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let d = ((i as f64 - c[0]).powi(2)
                    + (j as f64 - c[1]).powi(2)
                    + (k as f64 - c[2]).powi(2))
                .sqrt();
                let x = 200.0 * (1.0 - d / r) + 60.0 * rng.next();
                v[i + dims[0] * (j + dims[1] * k)] = x.clamp(0.0, 255.0).round() as u8;
            }
        }
    }
    ScalarField::new(dims, [1.0; 3], [0.0; 3], Voxels::U8(v)).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn integer_volumes_give_the_same_mesh_for_any_thread_count() {
    let f8 = blob_u8([40, 37, 50], (8, 40));
    let Voxels::U8(v) = f8.voxels().clone() else {
        unreachable!()
    };
    let f16 = ScalarField::new(
        f8.dims(),
        [1.0; 3],
        [0.0; 3],
        Voxels::U16(v.iter().map(|&x| x as u16 * 100).collect()),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let fi = ScalarField::new(
        f8.dims(),
        [1.0; 3],
        [0.0; 3],
        Voxels::I16(v.iter().map(|&x| x as i16 - 128).collect()),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let cases = [
        (&f8, [40.0, 120.0, 120.5, 170.0]),
        (&f16, [4000.0, 12000.0, 12050.0, 17000.0]),
        (&fi, [-88.0, -8.0, -7.5, 42.0]),
    ];
    for (f, isos) in cases {
        let ix = SpanIndex::build(f);
        for iso in isos {
            for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
                let one = extract(f, iso, &opts(method, Some(1)), None, &never)
                    .unwrap_or_else(|e| panic!("{e}"));
                assert!(one.mesh.triangle_count() > 100, "iso {iso}");
                for t in [2, 3] {
                    for index in [None, Some(&ix)] {
                        let o = extract(f, iso, &opts(method, Some(t)), index, &never)
                            .unwrap_or_else(|e| panic!("{e}"));
                        assert!(o.stats.slabs > 1);
                        assert_eq!(
                            o.mesh,
                            one.mesh,
                            "{:?} iso {iso} {method:?} threads {t} index {}",
                            f.voxel_type(),
                            index.is_some()
                        );
                    }
                }
            }
        }
    }
}

fn ctx_for<'a, T: Voxel>(
    vox: &'a [T],
    geo: &'a Geo,
    scheme: &'a Scheme,
    stop: &'a AtomicBool,
    iso: f32,
) -> Ctx<'a, T> {
    Ctx {
        vox,
        geo,
        iso32: iso,
        iso64: iso as f64,
        scheme,
        gradient: true,
        index: None,
        cancel: &never,
        stop,
    }
}

#[test]
fn slabs_follow_the_work_when_the_surface_is_in_a_few_layers() {
    // 120 cell layers, the surface only in layers 50..70.
    let f = blob_u8([48, 48, 121], (50, 70));
    let Voxels::U8(v) = f.voxels() else {
        unreachable!()
    };
    let geo = Geo::new(&f);
    let scheme = Scheme::new(Method::MarchingCubes);
    let stop = AtomicBool::new(false);
    let ctx = ctx_for(v, &geo, &scheme, &stop, 120.0);
    for parallel in [false, true] {
        let est = sample_layers(&ctx, parallel);
        // The per-layer estimate sees the surface where it is (groups of 4 layers sampled
        // at their middle, so the groups 48..52 and 68..72 may count).
        assert_eq!(est.verts(0, 48), 0.0);
        assert_eq!(est.verts(72, 120), 0.0);
        assert!(est.verts(52, 68) > 1000.0, "{}", est.verts(52, 68));
        assert_eq!(est.total(), est.verts(0, 120));
    }
    let est = sample_layers(&ctx, true);
    for nslabs in [2, 3, 8, 120, 500] {
        let r = est.split(0, 120, nslabs);
        assert_eq!(r.len(), nslabs.min(120), "{r:?}");
        assert_eq!(r[0].0, 0);
        assert_eq!(r[r.len() - 1].1, 120);
        for w in r.windows(2) {
            assert_eq!(w[0].1, w[1].0, "{r:?}");
        }
        assert!(r.iter().all(|&(a, b)| a < b), "{r:?}");
        if nslabs == 8 {
            // Equal layer counts would put at most 2 slab boundaries in 50..70.
            let inside = r.iter().filter(|&&(a, _)| (51..70).contains(&a)).count();
            assert!(inside >= 4, "{r:?}");
        }
    }
    // An empty volume splits evenly (base cost only).
    let e = ScalarField::new([20, 20, 41], [1.0; 3], [0.0; 3], Voxels::U8(vec![0; 16400]))
        .unwrap_or_else(|e| panic!("{e}"));
    let Voxels::U8(ev) = e.voxels() else {
        unreachable!()
    };
    let geo = Geo::new(&e);
    let ctx = ctx_for(ev, &geo, &scheme, &stop, 1.0);
    let est = sample_layers(&ctx, true);
    assert_eq!(
        est.split(0, 40, 4),
        vec![(0, 10), (10, 20), (20, 30), (30, 40)]
    );
    assert_eq!(est.total(), 0.0);
    // A part of the layers, as when slab 0 has already taken some: split alike; fewer
    // layers than ranges give a range per layer; no layers, no range.
    assert_eq!(est.split(4, 40, 3), vec![(4, 16), (16, 28), (28, 40)]);
    assert_eq!(est.split(38, 40, 3), vec![(38, 39), (39, 40)]);
    assert_eq!(est.split(40, 40, 3), vec![]);
    assert_eq!(
        est.split(30, 99, 2),
        vec![(30, 35), (35, 40)],
        "clamped to the volume"
    );
}

#[test]
fn compact_drops_unused_vertices_in_order() {
    for parallel in [false, true] {
        let mut m = Mesh {
            positions: (0..6).map(|i| [i as f32, 0.0, 0.0]).collect(),
            normals: (0..6).map(|i| [0.0, i as f32, 0.0]).collect(),
            indices: vec![5, 1, 3, 3, 1, 0],
            scalars: None,
        };
        compact(&mut m, parallel);
        assert_eq!(
            m.positions,
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [3.0, 0.0, 0.0],
                [5.0, 0.0, 0.0]
            ]
        );
        assert_eq!(m.normals[3], [0.0, 5.0, 0.0]);
        assert_eq!(m.indices, vec![3, 1, 2, 2, 1, 0]);
    }
}

/// An empty slab output with `len` vertices (6 indices each) in buffers of `cap` elements.
fn slab_out(len: usize, cap: usize) -> SlabOut {
    fn filled<T: Copy>(len: usize, cap: usize, x: T) -> Vec<T> {
        let mut v = Vec::with_capacity(cap);
        v.resize(len, x);
        v
    }
    SlabOut::new(Bufs {
        positions: filled(len, cap, [0.0f32; 3]),
        normals: filled(len, cap, [0.0f32; 3]),
        indices: filled(6 * len, 6 * cap, 0u32),
    })
}

#[test]
fn buffers_grow_to_what_the_layers_left_are_expected_to_hold() {
    let (len, last) = (100_000usize, 1_000usize);
    // Room for one more layer: the buffers grow.
    let cap = len + last;
    // Nothing expected in the layers left (the surface ended): an eighth more, not the
    // layers done extrapolated over the 100 left (which would be 2.25 times as many).
    let mut o = slab_out(len, cap);
    reserve_ahead(&mut o, 100, 100, Some(0.0), last, 6 * last);
    let want = len + len / 8 + 1024;
    assert_eq!(o.positions.capacity(), want);
    assert_eq!(o.normals.capacity(), want);
    assert_eq!(o.indices.capacity(), 6 * len + 6 * len / 8 + 1024);
    // Expected 400 000 more: room for them and a quarter.
    let mut o = slab_out(len, cap);
    reserve_ahead(&mut o, 100, 100, Some(400_000.0), last, 6 * last);
    assert_eq!(o.positions.capacity(), len + 500_000 + 1024);
    assert_eq!(o.indices.capacity(), 6 * len + 3_000_000 + 1024);
    // No estimate: the layers done extrapolated.
    let mut o = slab_out(len, cap);
    reserve_ahead(&mut o, 100, 50, None, last, 6 * last);
    assert_eq!(o.positions.capacity(), len + 62_500 + 1024);
    // Room enough for two more layers, or no layer left: left alone.
    for (cap, left) in [(len + 2 * last, 100), (len + last, 0)] {
        let mut o = slab_out(len, cap);
        reserve_ahead(&mut o, 100, left, Some(1e6), last, 0);
        assert_eq!(o.positions.capacity(), cap);
    }
    // The estimate of the layers left is scaled by how the layers done compared with theirs.
    let e = LayerEstimate::new(&[0.0, 2000.0, 2000.0, 1000.0, 0.0]);
    assert_eq!(e.verts(1, 3), 4000.0);
    assert_eq!(e.verts(3, 99), 1000.0);
    assert_eq!(e.expect_more(0, 3, 5, 8000), Some(2000.0));
    assert_eq!(
        e.expect_more(0, 3, 5, 80_000),
        Some(4000.0),
        "ratio at most 4"
    );
    assert_eq!(
        e.expect_more(3, 5, 5, 10),
        None,
        "too little estimated to trust"
    );
}

#[test]
fn a_claim_gives_every_layer_to_one_slab_under_concurrent_splits() {
    let c = Claim::new(10, 30);
    assert_eq!((c.left(), c.end()), (19, 30));
    assert_eq!(c.take(), Some(11));
    // 12..30 left: the upper half goes, the slab now ends at 21.
    assert_eq!(c.split(8), Some((21, 30)));
    assert_eq!(c.end(), 21);
    assert_eq!(c.split(10), None);
    let taken: Vec<usize> = std::iter::from_fn(|| c.take()).collect();
    assert_eq!(taken, (12..21).collect::<Vec<_>>());
    // A one-layer slab owns its layer and has nothing to give.
    let one = Claim::new(5, 6);
    assert_eq!((one.take(), one.split(1)), (None, None));
    // A cut where the caller says, from the layers not yet claimed as they stand; one that
    // would leave the slab no layer, or lies past its end, is refused.
    let c = Claim::new(0, 40);
    assert_eq!(c.take(), Some(1));
    assert_eq!(c.cut(|_, end| Some(end + 5)), None);
    assert_eq!(c.cut(|next, _| Some(next)), None);
    assert_eq!(c.cut(|_, _| None), None);
    let at = |next: usize, end: usize| (next == 2 && end == 40).then_some(10);
    assert_eq!(c.cut(at), Some((2, 10, 40)));
    assert_eq!((c.end(), c.take()), (10, Some(2)));
    // One thread takes layers while others split off parts and take theirs: every layer of
    // 1..5000 is claimed exactly once.
    for _ in 0..20 {
        let root = Arc::new(Claim::new(0, 5000));
        let parts = Mutex::new(vec![(0usize, root.clone())]);
        let seen: Vec<AtomicU64> = (0..5000).map(|_| AtomicU64::new(0)).collect();
        let run = |c: &Claim| {
            while let Some(k) = c.take() {
                seen[k].fetch_add(1, Ordering::Relaxed);
            }
        };
        std::thread::scope(|s| {
            s.spawn(|| run(&root));
            for _ in 0..2 {
                s.spawn(|| loop {
                    let victim = {
                        let p = parts.lock().unwrap_or_else(|e| e.into_inner());
                        p.iter().map(|(_, c)| c.clone()).max_by_key(|c| c.left())
                    };
                    let Some((mid, end)) = victim.and_then(|v| v.split(2)) else {
                        break;
                    };
                    let c = Arc::new(Claim::new(mid, end));
                    parts
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .push((mid, c.clone()));
                    seen[mid].fetch_add(1, Ordering::Relaxed);
                    run(&c);
                });
            }
        });
        seen[0].fetch_add(1, Ordering::Relaxed); // the root's own first layer
        assert!(seen.iter().all(|n| n.load(Ordering::Relaxed) == 1));
    }
}

/// The 48×48×121 blob (its surface in layers 10..110) at iso 120: calls `f` with a sweep
/// context on it for `method` and the one-thread extraction to compare with.
fn on_blob(method: Method, f: impl FnOnce(&Ctx<'_, u8>, &IsoOutput)) {
    let field = blob_u8([48, 48, 121], (10, 110));
    let Voxels::U8(v) = field.voxels() else {
        unreachable!()
    };
    let geo = Geo::new(&field);
    let stop = AtomicBool::new(false);
    let scheme = Scheme::new(method);
    let ctx = ctx_for(v, &geo, &scheme, &stop, 120.0);
    let one = extract(&field, 120.0, &opts(method, Some(1)), None, &never)
        .unwrap_or_else(|e| panic!("{e}"));
    f(&ctx, &one)
}

fn pool_of(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Sweeps the layers `k0..k1` as one slab.
fn sweep_slab(ctx: &Ctx<'_, u8>, est: &OnceLock<LayerEstimate>, k0: usize, k1: usize) -> SlabOut {
    let c = Claim::new(k0, k1);
    with_id_planes(|ids| run_slab(ctx, k0, &c, Hint::Verts(0), est, ids, Bufs::default()))
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn an_idle_thread_takes_half_of_a_slab_and_the_mesh_stays_the_same() {
    // The estimate puts one layer in slab 0 and the rest in slab 1: the thread done with
    // slab 0 splits slab 1, perhaps again and again.
    let pool = pool_of(2);
    for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
        on_blob(method, |ctx, one| {
            let mut split = false;
            // A deliberately poor estimate: all the work in the next layer slab 0 takes, so
            // that slab 0 ends right there and its thread then splits the other slab. The
            // output must not depend on it.
            let poor = || {
                let mut per_layer = [0.0; 120];
                per_layer[1] = 1e6;
                LayerEstimate::new(&per_layer)
            };
            for _ in 0..20 {
                let mut stats = IsoStats::default();
                let mesh = pool
                    .install(|| run_slabs(ctx, 2, &poor, true, &mut stats))
                    .unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(mesh.positions, one.mesh.positions, "{method:?}");
                assert_eq!(mesh.normals, one.mesh.normals, "{method:?}");
                assert_eq!(mesh.indices, one.mesh.indices, "{method:?}");
                assert_eq!(stats.cells_active, one.stats.cells_active);
                assert_eq!(stats.tie_vertices, one.stats.tie_vertices);
                split |= stats.slabs > 2;
                if split {
                    break;
                }
            }
            assert!(split, "{method:?}: no slab was ever split");
        });
    }
}

#[test]
fn with_no_other_thread_slab_0_sweeps_every_layer_without_a_sample() {
    // A pool of one thread: the cut would run only after slab 0 is done, so slab 0 takes
    // every layer and the sample is never taken.
    let pool = pool_of(1);
    on_blob(Method::MarchingCubes, |ctx, one| {
        let sampled = AtomicBool::new(false);
        let sample = || {
            sampled.store(true, Ordering::Relaxed);
            sample_layers(ctx, false)
        };
        let mut stats = IsoStats::default();
        let mesh = pool
            .install(|| run_slabs(ctx, 2, &sample, false, &mut stats))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(stats.slabs, 1);
        assert!(!sampled.load(Ordering::Relaxed));
        assert_eq!(mesh.positions, one.mesh.positions);
        assert_eq!(mesh.normals, one.mesh.normals);
        assert_eq!(mesh.indices, one.mesh.indices);
    });
}

#[test]
fn absorbing_the_next_slabs_gives_the_one_slab_mesh() {
    for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
        on_blob(method, |ctx, one| {
            let est = OnceLock::from(sample_layers(ctx, false));
            // Slabs of one layer, of many, the last one: each copied behind the ones before.
            let mut a = sweep_slab(ctx, &est, 0, 40);
            for (k0, k1) in [(40, 41), (41, 90), (90, 120)] {
                let b = sweep_slab(ctx, &est, k0, k1);
                let bufs = absorb(&mut a, b, true).unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(bufs.positions.len(), bufs.normals.len());
            }
            assert_eq!(a.positions, one.mesh.positions, "{method:?}");
            assert_eq!(a.normals, one.mesh.normals, "{method:?}");
            assert_eq!(a.indices, one.mesh.indices, "{method:?}");
            assert_eq!(a.cells_active, one.stats.cells_active);
            assert_eq!(a.ties, one.stats.tie_vertices);
            // A slab that does not start where `a` ends (its first plane is not `a`'s last):
            // refused with an internal error, not a wrong mesh.
            let mut x = sweep_slab(ctx, &est, 0, 40);
            let y = (41..120)
                .map(|k0| sweep_slab(ctx, &est, k0, k0 + 1))
                .find(|y| y.first_plane != x.last_count)
                .unwrap_or_else(|| panic!("every plane has {} vertices", x.last_count));
            assert!(matches!(
                absorb(&mut x, y, true),
                Err(IsoError::Internal(_))
            ));
        });
    }
}

#[test]
fn handed_in_slabs_are_merged_from_layer_0_on_only_while_others_sweep() {
    on_blob(Method::MarchingCubes, |ctx, one| {
        let est = OnceLock::from(sample_layers(ctx, false));
        let lock = |d: &Mutex<Done>| -> Vec<(usize, usize)> {
            let d = d.lock().unwrap_or_else(|e| e.into_inner());
            let mut r: Vec<(usize, usize)> = d.slabs.iter().map(|s| (s.0, s.1)).collect();
            r.sort();
            r
        };
        // Handed in out of order while another thread sweeps: nothing to merge until slab 0
        // is in, then everything that follows it without a gap.
        let done = Mutex::new(Done::default());
        let others = || true;
        for (k0, k1) in [(80, 120), (30, 60)] {
            hand_in(&done, k0, k1, sweep_slab(ctx, &est, k0, k1), &others, true);
        }
        assert_eq!(lock(&done), vec![(30, 60), (80, 120)]);
        hand_in(&done, 0, 30, sweep_slab(ctx, &est, 0, 30), &others, true);
        assert_eq!(lock(&done), vec![(0, 60), (80, 120)]);
        hand_in(&done, 60, 80, sweep_slab(ctx, &est, 60, 80), &others, true);
        assert_eq!(lock(&done), vec![(0, 120)]);
        let d = done.into_inner().unwrap_or_else(|e| e.into_inner());
        assert_eq!(d.swept, 4);
        assert!(d.err.is_none());
        assert_eq!(d.slabs[0].2.positions, one.mesh.positions);
        assert_eq!(d.slabs[0].2.indices, one.mesh.indices);
        // The last thread to finish leaves the copy to the join (all threads then copy).
        let done = Mutex::new(Done::default());
        for (k0, k1) in [(0, 30), (30, 120)] {
            hand_in(
                &done,
                k0,
                k1,
                sweep_slab(ctx, &est, k0, k1),
                &|| false,
                true,
            );
        }
        assert_eq!(lock(&done), vec![(0, 30), (30, 120)]);
    });
}

#[test]
fn slab_0_is_cut_short_of_its_share_by_the_copy_its_thread_will_do() {
    // 100 layers of equal work, 1000 vertices each (base 0): two slabs would split at 50;
    // slab 0's thread will copy the first 85 % of the other slab's vertices, 0.1 of a sweep
    // each: 50 − 0.1 · 0.85 · 50 000 / 2 / 1000 ≈ 47.9, so the cut is at layer 48.
    let e = LayerEstimate::new(&[1000.0; 100]);
    assert_eq!(e.work(0, 100), 100_000.0);
    assert_eq!(e.first_cut(0, 100, 2), Some(48));
    // From where slab 0 has got to; never at or before its next layer, never at the end.
    assert_eq!(e.first_cut(40, 100, 2), Some(69));
    assert_eq!(e.first_cut(98, 100, 2), Some(99));
    assert_eq!(e.first_cut(99, 100, 2), None);
    assert_eq!(e.cut_at(10, 20, 0.0), Some(11));
    assert_eq!(e.cut_at(10, 20, 1e9), Some(19));
    assert_eq!(e.cut_at(10, 11, 5.0), None);
}

#[test]
fn a_thread_outside_rayon_joins_a_pool_of_its_own_and_gets_the_same_mesh() {
    // A thread in no pool asking for as many threads as rayon's global pool becomes worker 0
    // of a pool of its own on the first call; later calls run there. Every call gives the
    // one-thread mesh, and the thread's later rayon work still runs (and ends).
    let (f, _) = torus(45, 0.5, 0.3);
    let never = || false;
    let one = extract(
        &f,
        0.01,
        &opts(Method::MarchingCubes, Some(1)),
        None,
        &never,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    std::thread::spawn(move || {
        let n = rayon::current_num_threads();
        assert_eq!(rayon::current_thread_index(), None);
        for call in 0..3 {
            let o = extract(
                &f,
                0.01,
                &opts(Method::MarchingCubes, Some(n)),
                None,
                &never,
            )
            .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(o.mesh, one.mesh, "call {call}");
            assert_eq!(o.stats.threads, n);
            if n > 1 {
                assert_eq!(rayon::current_thread_index(), Some(0), "call {call}");
                assert_eq!(rayon::current_num_threads(), n);
            }
        }
        // Another count from the same thread: a pool of that many, the same mesh.
        let o = extract(
            &f,
            0.01,
            &opts(Method::MarchingCubes, Some(n + 1)),
            None,
            &never,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(o.mesh, one.mesh);
        use rayon::prelude::*;
        let s: u64 = (0..10_000u64).into_par_iter().sum();
        assert_eq!(s, 49_995_000);
    })
    .join()
    .unwrap_or_else(|_| panic!("the extracting thread panicked"));
}

#[test]
fn the_sample_estimates_the_vertices_of_either_method() {
    // The buffers are sized from this estimate (plus a quarter): tetrahedra's three times
    // as many vertices must be in it, or their buffers grow by copies into fresh memory.
    for method in [Method::MarchingCubes, Method::MarchingTetrahedra] {
        on_blob(method, |ctx, one| {
            let est = sample_layers(ctx, false).total();
            let n = one.mesh.vertex_count() as f64;
            assert!(n > 1000.0, "{method:?}: {n} vertices");
            let r = est / n;
            // (Here MC 1.03, MT 1.30: this blob's tetrahedra have 2.4 times the cubes'
            // vertices, MNI's and Marschner–Lobb's 3.0–3.1. Too high only reserves address
            // space.)
            assert!(
                (0.75..1.5).contains(&r),
                "{method:?}: estimate {est} for {n} vertices"
            );
        });
    }
}
