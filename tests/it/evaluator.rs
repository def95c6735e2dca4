//! The evaluator skips what a scene does not need, and the counters prove it.

use voxflow::graph::{Evaluator, Network, NodeStatus};
use voxflow::modules::color::colormap::ColormapParams;
use voxflow::modules::slice::ortho::OrthoParams;
use voxflow::modules::source::analytic::AnalyticParams;
use voxflow::modules::view::viewer::ViewerParams;

use crate::common::*;

struct Net {
    net: Network,
    field: u64,
    colors: u64,
    slice: u64,
    view: u64,
    orphan_field: u64,
    orphan_slice: u64,
}

fn build() -> Net {
    let mut net = Network::new(registry());
    let field = net.add_node("source.analytic", "field").unwrap();
    net.edit_params::<AnalyticParams>(field, |p| p.dims = [24, 24, 24])
        .unwrap();
    let colors = net.add_node("color.colormap", "colors").unwrap();
    let slice = net.add_node("slice.ortho", "slice").unwrap();
    let view = net.add_node("view.viewer", "view").unwrap();
    net.edit_params::<ViewerParams>(view, |p| p.size = (64, 64))
        .unwrap();
    net.connect(field, "field", colors, "field").unwrap();
    net.connect(field, "field", slice, "field").unwrap();
    net.connect(colors, "colormap", slice, "colormap").unwrap();
    net.connect(slice, "slice", view, "scene").unwrap();
    // A branch that feeds nothing.
    let orphan_field = net.add_node("source.analytic", "orphan").unwrap();
    let orphan_slice = net.add_node("slice.ortho", "orphan slice").unwrap();
    net.connect(orphan_field, "field", orphan_slice, "field")
        .unwrap();
    net.connect(colors, "colormap", orphan_slice, "colormap")
        .unwrap();
    Net {
        net,
        field,
        colors,
        slice,
        view,
        orphan_field,
        orphan_slice,
    }
}

fn runs(e: &Evaluator, id: u64) -> u64 {
    e.node_stats(id).runs
}

#[test]
fn demand_driven_caching_and_invalidation() {
    let Some(gpu) = fresh_provider() else { return };
    let mut n = build();
    let mut e = Evaluator::new(gpu);
    let sinks = n.net.sinks();
    assert_eq!(sinks, vec![n.view]);

    let st = e.evaluate(&n.net, &sinks);
    assert_eq!(st, vec![(n.view, NodeStatus::Ready)]);
    for id in [n.field, n.colors, n.slice, n.view] {
        assert_eq!(runs(&e, id), 1, "node {id}");
    }
    // The unconnected branch never runs.
    assert_eq!(runs(&e, n.orphan_field), 0);
    assert_eq!(runs(&e, n.orphan_slice), 0);
    assert_eq!(e.status(n.orphan_slice), NodeStatus::NotNeeded);
    let gpu_ctx = e.gpu.created().expect("viewer created the device");
    let c0 = gpu_ctx.counts();
    assert_eq!(c0.volume_uploads, 1);

    // Nothing changed: everything is a cache hit.
    e.evaluate(&n.net, &sinks);
    for id in [n.field, n.colors, n.slice, n.view] {
        assert_eq!(
            (runs(&e, id), e.node_stats(id).cache_hits),
            (1, 1),
            "node {id}"
        );
    }

    // A camera change re-renders and runs nothing upstream.
    n.net
        .edit_params::<ViewerParams>(n.view, |p| p.camera.azimuth += 40.0)
        .unwrap();
    e.evaluate(&n.net, &sinks);
    assert_eq!(runs(&e, n.view), 2);
    for id in [n.field, n.colors, n.slice] {
        assert_eq!(runs(&e, id), 1, "node {id} re-ran on a camera change");
    }

    // Setting equal params invalidates nothing.
    n.net.edit_params::<ViewerParams>(n.view, |_| {}).unwrap();
    e.evaluate(&n.net, &sinks);
    assert_eq!(runs(&e, n.view), 2);

    // A colour-map change re-runs exactly its downstream cone, without re-uploading the volume.
    n.net
        .edit_params::<ColormapParams>(n.colors, |p| p.preset = "magma".into())
        .unwrap();
    e.evaluate(&n.net, &sinks);
    assert_eq!(
        [n.field, n.colors, n.slice, n.view].map(|id| runs(&e, id)),
        [1, 2, 2, 3]
    );
    let c1 = gpu_ctx.counts();
    assert_eq!(
        c1.volume_uploads, c0.volume_uploads,
        "a colour change re-uploaded the volume"
    );
    assert_eq!(c1.lut_uploads, c0.lut_uploads + 1);

    // A source change re-runs everything downstream of it and uploads the new field once.
    n.net
        .edit_params::<AnalyticParams>(n.field, |p| p.dims = [20, 20, 20])
        .unwrap();
    e.evaluate(&n.net, &sinks);
    assert_eq!(
        [n.field, n.colors, n.slice, n.view].map(|id| runs(&e, id)),
        [2, 3, 3, 4]
    );
    assert_eq!(gpu_ctx.counts().volume_uploads, c0.volume_uploads + 1);
    assert_eq!(runs(&e, n.orphan_field), 0);
}

#[test]
fn a_failure_blocks_only_its_downstream_and_is_not_retried() {
    let Some(gpu) = provider() else { return };
    let mut n = build();
    // A second viewer fed by the healthy slice.
    let view2 = n.net.add_node("view.viewer", "view2").unwrap();
    n.net
        .edit_params::<ViewerParams>(view2, |p| p.size = (32, 32))
        .unwrap();
    n.net.connect(n.slice, "slice", view2, "scene").unwrap();
    // A failing slice (outside the field) feeding the first viewer.
    let bad = n.net.add_node("slice.ortho", "bad").unwrap();
    n.net
        .edit_params::<OrthoParams>(bad, |p| p.position = 5.0)
        .unwrap();
    n.net.connect(n.field, "field", bad, "field").unwrap();
    n.net
        .connect(n.colors, "colormap", bad, "colormap")
        .unwrap();
    n.net.connect(bad, "slice", n.view, "scene").unwrap();

    let mut e = Evaluator::new(gpu);
    let sinks = n.net.sinks();
    e.evaluate(&n.net, &sinks);
    match e.status(bad) {
        NodeStatus::Failed(m) => assert!(m.contains("outside the field"), "{m}"),
        s => panic!("bad slice: {s:?}"),
    }
    // A viewer's scene takes what is ready: the first viewer draws the healthy slice and
    // says which it drew without.
    assert_eq!(e.status(n.view), NodeStatus::Ready);
    assert_eq!(runs(&e, n.view), 1);
    let notes = e.notes(n.view).join(" | ");
    assert!(
        notes.contains("drawn without node") && notes.contains("\"bad\" failed"),
        "{notes}"
    );
    assert_eq!(
        e.status(view2),
        NodeStatus::Ready,
        "the rest of the network still runs"
    );
    assert!(e.notes(view2).is_empty());

    // Not retried while nothing changed.
    e.evaluate(&n.net, &sinks);
    assert_eq!(runs(&e, bad), 1);
    assert_eq!(runs(&e, n.view), 1);
    // Failing otherwise is another note: the viewer runs again and says the new reason.
    n.net
        .edit_params::<OrthoParams>(bad, |p| p.position = 7.0)
        .unwrap();
    e.evaluate(&n.net, &sinks);
    assert_eq!(runs(&e, n.view), 2);
    assert!(
        e.notes(n.view).join(" ").contains("position 7"),
        "{:?}",
        e.notes(n.view)
    );
    // Fixing the param re-runs it, and the viewer draws it too.
    n.net
        .edit_params::<OrthoParams>(bad, |p| p.position = 0.5)
        .unwrap();
    e.evaluate(&n.net, &sinks);
    assert_eq!(runs(&e, bad), 3);
    assert_eq!(e.status(n.view), NodeStatus::Ready);
    assert_eq!(runs(&e, n.view), 3);
    assert!(e.notes(n.view).is_empty(), "{:?}", e.notes(n.view));
    // A viewer whose only scene input failed has nothing to draw: blocked, saying why.
    let view3 = n.net.add_node("view.viewer", "view3").unwrap();
    n.net
        .edit_params::<OrthoParams>(bad, |p| p.position = 5.0)
        .unwrap();
    n.net.connect(bad, "slice", view3, "scene").unwrap();
    e.evaluate(&n.net, &n.net.sinks());
    match e.status(view3) {
        NodeStatus::Blocked(m) => assert!(m.contains("\"bad\" failed"), "{m}"),
        s => panic!("view3: {s:?}"),
    }
}

#[test]
fn a_node_blocked_by_a_failed_load_reports_no_info_of_its_earlier_run() {
    let dir = temp_dir("blocked-info");
    let file = dir.join("ramp.nrrd");
    let mut b =
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nendian: little\n\n"
            .to_vec();
    for v in 0..8 {
        b.extend_from_slice(&(v as f32).to_le_bytes());
    }
    std::fs::write(&file, b).unwrap();
    let mut net = Network::new(registry());
    let load = net.add_node("io.load", "load").unwrap();
    net.edit_params::<voxflow::modules::io::node::LoadParams>(load, |p| {
        p.path = "ramp.nrrd".into()
    })
    .unwrap();
    let iso = net.add_node("surface.isosurface", "iso").unwrap();
    net.edit_params::<voxflow::modules::surface::isosurface::IsosurfaceParams>(iso, |p| {
        p.isovalue = 3.5
    })
    .unwrap();
    let export = net.add_node("io.export_mesh", "export").unwrap();
    net.connect(load, "field", iso, "field").unwrap();
    net.connect(iso, "mesh", export, "mesh").unwrap();
    let mut e = Evaluator::default();
    e.base_dir = dir.clone();
    e.out_dir = Some(dir.join("out"));
    e.evaluate(&net, &[export]);
    assert_eq!(e.status(iso), NodeStatus::Ready);
    let info = e
        .info(iso)
        .expect("the isosurface reports what it extracted");
    assert!(info.contains_key("value_range"), "{info:?}");
    // The file gone: the load fails, the isosurface is blocked, and its info of the
    // earlier extraction is not shown as if it were the current one.
    std::fs::remove_file(&file).unwrap();
    e.evaluate(&net, &[export]);
    assert!(matches!(e.status(load), NodeStatus::Failed(_)));
    assert!(matches!(e.status(iso), NodeStatus::Blocked(_)));
    assert!(e.info(iso).is_none(), "{:?}", e.info(iso));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_required_input_blocks_with_a_reason() {
    let mut net = Network::new(registry());
    let slice = net.add_node("slice.ortho", "s").unwrap();
    let view = net.add_node("view.viewer", "v").unwrap();
    net.connect(slice, "slice", view, "scene").unwrap();
    // No GPU needed: the viewer never runs because its input is blocked.
    let mut e = Evaluator::default();
    e.evaluate(&net, &[view]);
    match e.status(slice) {
        NodeStatus::Blocked(m) => assert!(m.contains("input `field` is not connected"), "{m}"),
        s => panic!("{s:?}"),
    }
    assert!(matches!(e.status(view), NodeStatus::Blocked(_)));
}

#[test]
fn links_are_checked_when_made() {
    let mut net = Network::new(registry());
    let f = net.add_node("source.analytic", "f").unwrap();
    let c = net.add_node("color.colormap", "c").unwrap();
    let s = net.add_node("slice.ortho", "s").unwrap();
    assert!(net
        .connect(f, "field", s, "colormap")
        .unwrap_err()
        .to_string()
        .contains("port types differ"));
    assert!(net
        .connect(f, "nope", s, "field")
        .unwrap_err()
        .to_string()
        .contains("no output port `nope`"));
    net.connect(f, "field", s, "field").unwrap();
    assert!(net.connect(f, "field", s, "field").is_err());
    let f2 = net.add_node("source.analytic", "f2").unwrap();
    assert!(net
        .connect(f2, "field", s, "field")
        .unwrap_err()
        .to_string()
        .contains("already connected"));
    net.connect(f, "field", c, "field").unwrap();
    assert!(net
        .add_node("slice.nope", "x")
        .unwrap_err()
        .to_string()
        .contains("known types"));
    // Ids are never reused.
    net.remove_node(f2).unwrap();
    let f3 = net.add_node("source.analytic", "f3").unwrap();
    assert!(f3 > f2);
}

#[test]
fn minus_zero_is_a_change_of_params() {
    use voxflow::modules::surface::isosurface::IsosurfaceParams;
    let mut net = Network::new(registry());
    let iso = net.add_node("surface.isosurface", "iso").unwrap();
    net.edit_params::<IsosurfaceParams>(iso, |p| p.isovalue = 0.0)
        .unwrap();
    let rev = net.node(iso).unwrap().params_rev();
    // The same value again keeps the revision (no re-run)...
    net.edit_params::<IsosurfaceParams>(iso, |p| p.isovalue = 0.0)
        .unwrap();
    assert_eq!(net.node(iso).unwrap().params_rev(), rev);
    // ...but −0.0 is another isovalue at tied voxels (and 0.0 after it again).
    net.edit_params::<IsosurfaceParams>(iso, |p| p.isovalue = -0.0)
        .unwrap();
    let p = net
        .node(iso)
        .unwrap()
        .params_as::<IsosurfaceParams>()
        .unwrap();
    assert!(p.isovalue.is_sign_negative());
    let rev2 = net.node(iso).unwrap().params_rev();
    assert!(rev2 > rev);
    net.edit_params::<IsosurfaceParams>(iso, |p| p.isovalue = 0.0)
        .unwrap();
    assert!(net.node(iso).unwrap().params_rev() > rev2);
}

#[test]
fn isovalue_changes_reuse_the_span_index_and_skip_the_source() {
    use voxflow::modules::surface::isosurface::{IsosurfaceParams, SPAN_INDEXES};
    let mut net = Network::new(registry());
    let field = net.add_node("source.analytic", "field").unwrap();
    net.edit_params::<AnalyticParams>(field, |p| p.dims = [40, 40, 40])
        .unwrap();
    let iso = net.add_node("surface.isosurface", "iso").unwrap();
    let export = net.add_node("io.export_mesh", "export").unwrap();
    net.connect(field, "field", iso, "field").unwrap();
    net.connect(iso, "mesh", export, "mesh").unwrap();
    let out = temp_dir("iso-index");
    let mut e = Evaluator::default();
    e.out_dir = Some(out.clone());
    e.evaluate(&net, &[export]);
    assert_eq!(e.status(export), NodeStatus::Ready);
    let tris = |e: &Evaluator| match e.output(iso, "mesh") {
        Some(voxflow::graph::Value::Mesh(m)) => m.triangle_count(),
        _ => panic!("no mesh"),
    };
    let t0 = tris(&e);
    let field_value = |e: &Evaluator| match e.output(field, "field") {
        Some(voxflow::graph::Value::Field(f)) => f.clone(),
        _ => panic!("no field"),
    };
    // A one-off extraction does not build the index: it pays from the second one on.
    assert!(SPAN_INDEXES.get(&field_value(&e)).is_none());
    for v in [0.3, 0.4, 0.6] {
        net.edit_params::<IsosurfaceParams>(iso, |p| p.isovalue = v)
            .unwrap();
        e.evaluate(&net, &[export]);
        assert_ne!(tris(&e), t0);
    }
    assert_eq!(
        runs(&e, field),
        1,
        "the source re-ran on an isovalue change"
    );
    assert_eq!(runs(&e, iso), 4);
    assert_eq!(runs(&e, export), 4);
    // The index built on the second run is still the cached one for this field: asking for it
    // again must not build (the closure would fail the test).
    let f = field_value(&e);
    let _ = SPAN_INDEXES.get_or_build(&f, || panic!("span index was rebuilt or never cached"));
    assert!(out.join("mesh.ply").is_file());
}

#[test]
fn long_kernels_report_progress_and_can_be_cancelled() {
    use std::sync::atomic::Ordering;
    use std::sync::{Arc, Mutex};
    let mut net = Network::new(registry());
    let field = net.add_node("source.analytic", "field").unwrap();
    net.edit_params::<AnalyticParams>(field, |p| p.dims = [48, 48, 48])
        .unwrap();
    let iso = net.add_node("surface.isosurface", "iso").unwrap();
    net.connect(field, "field", iso, "field").unwrap();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let mut e = Evaluator::default();
    let s2 = seen.clone();
    e.on_progress = Some(Box::new(move |id, f| s2.lock().unwrap().push((id, f))));
    // Cancelled before it starts: the node fails with "cancelled" and nothing is cached.
    e.cancel.store(true, Ordering::Relaxed);
    e.evaluate(&net, &[iso]);
    assert_eq!(e.status(iso), NodeStatus::Failed("cancelled".into()));
    e.cancel.store(false, Ordering::Relaxed);
    seen.lock().unwrap().clear();
    e.evaluate(&net, &[iso]);
    assert_eq!(
        e.status(iso),
        NodeStatus::Ready,
        "a cancelled run is retried"
    );
    let seen = seen.lock().unwrap();
    assert!(seen.iter().all(|(id, _)| *id == iso));
    let last = seen.iter().map(|(_, f)| *f).fold(0.0, f32::max);
    assert!(
        seen.len() > 10 && (last - 1.0).abs() < 1e-6,
        "{} reports, max {last}",
        seen.len()
    );
}

#[test]
fn a_placeholder_never_runs_blocks_its_downstream_and_the_rest_evaluates() {
    let text = r#"Project(
    format_version: 1,
    nodes: [
        Node(id: 1, name: "field", type_id: "source.analytic", type_version: 1, pos: (0, 0),
             params: (dims: (6, 6, 6))),
        Node(id: 2, name: "future", type_id: "filter.from_the_future", type_version: 7, pos: (0, 0),
             params: (knob: 11)),
        Node(id: 3, name: "save future", type_id: "io.save_field", type_version: 1, pos: (0, 0),
             params: (path: "future.nrrd", gzip: false)),
        Node(id: 4, name: "save field", type_id: "io.save_field", type_version: 1, pos: (0, 0),
             params: (path: "field.nrrd", gzip: false)),
    ],
    links: [
        Link(from: (1, "field"), to: (2, "input")),
        Link(from: (2, "output"), to: (3, "field")),
        Link(from: (1, "field"), to: (4, "field")),
    ],
)"#;
    let loaded = voxflow::project::load_str_report(text, "future.ron", registry()).unwrap();
    assert_eq!(loaded.warnings.len(), 1, "{:?}", loaded.warnings);
    let net = loaded.network;
    let out = temp_dir("placeholder-eval");
    let mut e = Evaluator::default();
    e.out_dir = Some(out.clone());
    let sinks = net.sinks();
    assert_eq!(sinks, vec![3, 4], "a placeholder is not a sink");
    let st = e.evaluate(&net, &sinks);
    let reason = "unknown module type `filter.from_the_future` (saved by a newer voxflow?)";
    assert_eq!(e.status(2), NodeStatus::Failed(reason.into()));
    match &st[0] {
        (3, NodeStatus::Blocked(m)) => {
            assert!(m.contains(reason) && m.contains("\"future\""), "{m}")
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(st[1], (4, NodeStatus::Ready));
    assert!(out.join("field.nrrd").is_file());
    assert!(!out.join("future.nrrd").exists());
    assert_eq!(runs(&e, 1), 1);
    assert_eq!(runs(&e, 2), 0, "a placeholder never runs");
    assert_eq!(runs(&e, 3), 0);
    // Evaluating again runs nothing new.
    e.evaluate(&net, &sinks);
    assert_eq!(runs(&e, 1), 1);
    assert_eq!(runs(&e, 4), 1);
    let _ = std::fs::remove_dir_all(&out);
}

/// A 2×2×2 float NRRD whose voxels are all `v` (attached, raw, little-endian).
fn write_nrrd(path: &std::path::Path, v: f32, extra_voxels: usize) {
    let n = 8 + extra_voxels;
    let mut b = format!(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 {}\nencoding: raw\nendian: little\n\n",
        n / 4
    )
    .into_bytes();
    for _ in 0..n {
        b.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, b).expect("write test volume");
}

#[test]
fn a_changed_file_is_read_again_and_an_unchanged_one_is_a_cache_hit() {
    let dir = temp_dir("external-key");
    let file = dir.join("vol.nrrd");
    write_nrrd(&file, 1.0, 0);
    let mut net = Network::new(registry());
    let load = net.add_node("io.load", "load").unwrap();
    net.edit_params::<voxflow::modules::io::node::LoadParams>(load, |p| p.path = "vol.nrrd".into())
        .unwrap();
    let save = net.add_node("io.save_field", "save").unwrap();
    net.connect(load, "field", save, "field").unwrap();
    let mut e = Evaluator::default();
    e.base_dir = dir.clone();
    e.out_dir = Some(dir.join("out"));
    let range = |e: &Evaluator| match e.output(load, "field") {
        Some(voxflow::graph::Value::Field(f)) => (f.value_range(), f.dims()),
        other => panic!("no field: {other:?}"),
    };

    assert_eq!(e.evaluate(&net, &[save]), vec![(save, NodeStatus::Ready)]);
    assert_eq!(range(&e), ((1.0, 1.0), [2, 2, 2]));
    assert_eq!((runs(&e, load), runs(&e, save)), (1, 1));
    assert!(e.stale_external(&net).is_empty());

    // Unchanged file: a cache hit all the way down.
    e.evaluate(&net, &[save]);
    assert_eq!((runs(&e, load), runs(&e, save)), (1, 1));
    assert_eq!(e.node_stats(load).cache_hits, 1);
    assert!(e.stale_external(&net).is_empty());

    // Rewritten with other values and size: stale, then re-read with the new values, and
    // the downstream re-runs.
    write_nrrd(&file, 5.0, 4);
    assert_eq!(e.stale_external(&net), vec![load]);
    e.evaluate(&net, &[save]);
    assert_eq!(range(&e), ((5.0, 5.0), [2, 2, 3]));
    assert_eq!((runs(&e, load), runs(&e, save)), (2, 2));
    assert!(e.stale_external(&net).is_empty());

    // Same size, other values (mtime/ctime and content change; size does not).
    std::thread::sleep(std::time::Duration::from_millis(20));
    write_nrrd(&file, 7.0, 4);
    assert_eq!(e.stale_external(&net), vec![load]);
    e.evaluate(&net, &[save]);
    assert_eq!(range(&e).0, (7.0, 7.0));
    assert_eq!(runs(&e, load), 3);

    // A removed file fails the node; once it is back, the node runs again (not retried
    // while nothing changed).
    std::fs::remove_file(&file).unwrap();
    assert_eq!(e.stale_external(&net), vec![load]);
    e.evaluate(&net, &[save]);
    assert!(
        matches!(e.status(load), NodeStatus::Failed(_)),
        "{:?}",
        e.status(load)
    );
    e.evaluate(&net, &[save]);
    assert_eq!(
        runs(&e, load),
        4,
        "a failure is not retried while the file stays absent"
    );
    write_nrrd(&file, 2.0, 0);
    assert_eq!(e.stale_external(&net), vec![load]);
    e.evaluate(&net, &[save]);
    assert_eq!(e.status(save), NodeStatus::Ready);
    assert_eq!(range(&e).0, (2.0, 2.0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every `(node, fraction)` report of one evaluation, per node.
fn progress_of(net: &Network, dir: &std::path::Path, sink: u64) -> Vec<(u64, f32)> {
    use std::sync::{Arc, Mutex};
    let seen = Arc::new(Mutex::new(Vec::new()));
    let mut e = Evaluator::default();
    e.base_dir = dir.to_path_buf();
    e.out_dir = Some(dir.join("out"));
    let s2 = seen.clone();
    e.on_progress = Some(Box::new(move |id, f| s2.lock().unwrap().push((id, f))));
    assert_eq!(e.evaluate(net, &[sink]), vec![(sink, NodeStatus::Ready)]);
    let v = seen.lock().unwrap().clone();
    v
}

#[test]
fn loads_report_progress_monotonically_to_completion() {
    use voxflow::data::{ScalarField, Voxels};
    use voxflow::modules::io::node::LoadParams;
    let dir = temp_dir("load-progress");
    // 96 × 80 × 200 u16 = 3 MiB decoded: several 1 MiB chunks for the stream readers.
    let dims = [96usize, 80, 200];
    let n = dims[0] * dims[1] * dims[2];
    let v: Vec<u16> = (0..n).map(|i| ((i * 7919) % 4001) as u16).collect();
    let f = ScalarField::new(dims, [1.0; 3], [0.0; 3], Voxels::U16(v.clone())).unwrap();
    voxflow::modules::io::save_nrrd(&f, &dir.join("g.nrrd"), true).unwrap();
    voxflow::modules::io::save_nrrd(&f, &dir.join("r.nrrd"), false).unwrap();
    voxflow::modules::io::save_nifti(&f, &dir.join("n.nii.gz"), true).unwrap();
    // A 200-page TIFF and a folder of 200 PNG slices.
    {
        let file = std::fs::File::create(dir.join("t.tif")).unwrap();
        let mut enc = tiff::encoder::TiffEncoder::new(std::io::BufWriter::new(file)).unwrap();
        let page = dims[0] * dims[1];
        for z in 0..dims[2] {
            enc.write_image::<tiff::encoder::colortype::Gray16>(
                dims[0] as u32,
                dims[1] as u32,
                &v[z * page..(z + 1) * page],
            )
            .unwrap();
        }
        std::fs::create_dir_all(dir.join("png")).unwrap();
        for z in 0..dims[2] {
            let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
                dims[0] as u32,
                dims[1] as u32,
                v[z * page..(z + 1) * page].to_vec(),
            )
            .unwrap();
            img.save(dir.join("png").join(format!("s{z}.png"))).unwrap();
        }
    }
    for file in ["g.nrrd", "r.nrrd", "n.nii.gz", "t.tif", "png"] {
        let mut net = Network::new(registry());
        let load = net.add_node("io.load", "load").unwrap();
        net.edit_params::<LoadParams>(load, |p| p.path = file.into())
            .unwrap();
        let save = net.add_node("io.save_field", "save").unwrap();
        net.connect(load, "field", save, "field").unwrap();
        let seen = progress_of(&net, &dir, save);
        let fr: Vec<f32> = seen
            .iter()
            .filter(|(id, _)| *id == load)
            .map(|(_, f)| *f)
            .collect();
        assert!(fr.len() >= 3, "{file}: {} reports: {fr:?}", fr.len());
        assert!(
            fr.windows(2).all(|w| w[0] <= w[1]) && fr.iter().all(|f| (0.0..=1.0).contains(f)),
            "{file}: not monotonic in 0..=1: {fr:?}"
        );
        assert_eq!(fr.last().copied(), Some(1.0), "{file}: does not reach 1");
    }
}
