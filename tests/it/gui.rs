//! The editor driven headless with egui_kittest, by AccessKit label: building a pipeline
//! from the palette, connecting, tuning, undo/redo, save and reopen, refused links, broken
//! projects, and the counters that prove what an edit re-runs. GPU tests: without an
//! adapter they fail unless `VOXFLOW_EXPECT_NO_GPU=1`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui::accesskit::Role;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use voxflow::data::{diff_images, Image};
use voxflow::graph::{Evaluator, NodeId, Value};
use voxflow::gui::testing::viewer_id;
use voxflow::gui::{EditorApp, Options};
use voxflow::modules::view::viewer::ViewerParams;

use crate::common::*;

fn harness(name: &str, project: Option<&Path>) -> Option<Harness<'static, EditorApp>> {
    gpu()?;
    let opts = Options {
        project: project.map(Path::to_path_buf),
        config_dir: Some(temp_dir(&format!("gui-config-{name}"))),
        ignore_recent: true,
    };
    let setup = voxflow::gui::with_adapter_limits(egui_kittest::wgpu::default_wgpu_setup());
    Some(
        Harness::builder()
            .with_size([1600.0, 1000.0])
            .wgpu_setup(setup)
            .build_eframe(move |cc| EditorApp::new(cc, opts)),
    )
}

/// Steps frames until `ready` has held for `calm` frames in a row (180 s at most).
fn step_until(
    h: &mut Harness<'_, EditorApp>,
    calm: usize,
    ready: fn(&EditorApp) -> bool,
    what: &str,
) {
    let t0 = Instant::now();
    let mut held = 0;
    while held < calm {
        h.step();
        if ready(h.state()) {
            held += 1;
        } else {
            held = 0;
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(t0.elapsed() < Duration::from_secs(180), "{what}");
    }
}

/// Steps frames until the worker has evaluated the newest edit and the UI has shown it.
fn settle(h: &mut Harness<'_, EditorApp>) {
    step_until(h, 3, EditorApp::settled, "the worker did not settle");
}

/// Steps frames until no evaluation is in flight (at once when none is): a worker result
/// re-lays the panels out (badges, statuses, the status bar's own Cancel button).
fn idle(h: &mut Harness<'_, EditorApp>) {
    step_until(h, 2, EditorApp::idle, "the worker did not finish");
}

/// Clicks the widget labelled `label` once the worker is idle ([`idle`]).
fn click(h: &mut Harness<'_, EditorApp>, label: &str) {
    idle(h);
    click_now(h, label);
}

/// Clicks the widget labelled `label` at once, the worker busy or not.
fn click_now(h: &mut Harness<'_, EditorApp>, label: &str) {
    h.get_by_label(label).scroll_to_me();
    h.step();
    let r = h.get_by_label(label).rect();
    click_rect(h, r);
    eprintln!(
        "clicked {label}: {} nodes",
        h.state().doc.net.nodes().count()
    );
}

/// A click at the centre of `r`, a widget's rect in the last frame: move, press and release in
/// one frame, so that all three are hit-tested against that frame's layout. (kittest's
/// `click()` sends them in three frames; when a frame in between re-laid the window out (a
/// result, a viewer's first image), the press went to another widget or to none, in about
/// one run in forty of the editor tests.)
fn click_rect(h: &mut Harness<'_, EditorApp>, r: egui::Rect) {
    let pos = r.center();
    let events = &mut h.input_mut().events;
    events.push(egui::Event::PointerMoved(pos));
    for pressed in [true, false] {
        events.push(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::default(),
        });
    }
    h.step();
    h.step();
}

/// Opens the combo box showing `value` (combo boxes carry their text as a value).
fn click_combo(h: &mut Harness<'_, EditorApp>, value: &str) {
    idle(h);
    let r = h
        .get(
            egui_kittest::kittest::by()
                .role(Role::ComboBox)
                .value(value),
        )
        .rect();
    click_rect(h, r);
}

fn viewer_image(app: &EditorApp, v: NodeId) -> Image {
    let ctx = app.render_context().expect("eframe's device");
    let tex = app.viewers.texture(v).expect("the viewer rendered");
    voxflow::gui::viewers::read_texture(ctx, tex).expect("readback")
}

/// Headless render of a saved project's viewer through the evaluator (what `voxflow run` does).
fn headless(path: &Path, viewer: NodeId) -> Image {
    let net = voxflow::project::load(path, registry()).unwrap_or_else(|e| panic!("{e}"));
    let mut ev = Evaluator::new(provider().expect("gpu"));
    ev.base_dir = path.parent().unwrap().to_path_buf();
    ev.evaluate(&net, &[viewer]);
    match ev.output(viewer, "image") {
        Some(Value::Image(i)) => (**i).clone(),
        other => panic!("no image: {other:?} / {:?}", ev.status(viewer)),
    }
}

fn assert_same(a: &Image, b: &Image, what: &str) {
    let d = diff_images(a, b, TOL_CHANNEL).expect("same size");
    assert!(
        d.frac_over <= TOL_FRAC && d.mean <= TOL_MEAN,
        "{what}: {:.3} % of pixels over {TOL_CHANNEL}/255, mean {:.3}",
        d.frac_over * 100.0,
        d.mean
    );
}

fn not_flat(img: &Image) -> bool {
    let first = img.pixels[0];
    img.pixels.iter().filter(|p| **p != first).count() > img.pixels.len() / 20
}

/// Sets the viewer to a size that shows 1:1 in the test window.
fn small_viewer(h: &mut Harness<'_, EditorApp>, v: NodeId) {
    let app = h.state_mut();
    let p = app
        .doc
        .net
        .node(v)
        .unwrap()
        .params_as::<ViewerParams>()
        .unwrap()
        .clone();
    let p = ViewerParams {
        size: (256, 256),
        ..p
    };
    assert!(app.set_params(v, Box::new(p), None));
}

/// The number input on the inspector row labelled `label`.
fn number_input_near(h: &Harness<'_, EditorApp>, label: &str) -> egui::Rect {
    let l = h.get_by_label(label).rect();
    h.query_all(egui_kittest::kittest::by().role(Role::SpinButton))
        .map(|n| n.rect())
        .min_by(|a, b| {
            (a.center().y - l.center().y)
                .abs()
                .total_cmp(&(b.center().y - l.center().y).abs())
        })
        .expect("a number input")
}

/// Selects the first node `which` picks (its inspector shown) and returns its id.
fn select(h: &mut Harness<'_, EditorApp>, which: impl Fn(&voxflow::graph::Node) -> bool) -> NodeId {
    let id = h
        .state()
        .doc
        .net
        .nodes()
        .find(|n| which(n))
        .map(|n| n.id)
        .expect("a node to select");
    h.state_mut().selected = Some(id);
    h.step();
    h.step();
    id
}

#[test]
fn build_tune_undo_save_and_reopen_by_labels() {
    let Some(mut h) = harness("build", None) else {
        return;
    };
    settle(&mut h);
    // File → New: an empty network.
    click(&mut h, "File");
    click(&mut h, "New");
    assert_eq!(h.state().doc.net.nodes().count(), 0);
    // From the palette; each new node is wired to the selected one.
    click(&mut h, "Analytic field");
    click(&mut h, "Ortho slice");
    h.state_mut().selected = Some(1);
    click(&mut h, "Colormap");
    h.state_mut().selected = Some(2);
    click(&mut h, "Viewer");
    {
        let net = &h.state().doc.net;
        assert_eq!(net.nodes().count(), 4, "{:?}", h.state().message);
        let links: Vec<_> = net
            .links()
            .map(|l| format!("{}.{}>{}.{}", l.from.0, l.from.1, l.to.0, l.to.1))
            .collect();
        assert_eq!(
            links,
            ["1.field>2.field", "1.field>3.field", "2.slice>4.scene"]
        );
    }
    // Connect the colour map through the inspector's input picker.
    h.state_mut().selected = Some(2);
    h.step();
    click_combo(&mut h, "connect colormap");
    click(&mut h, "colormap.colormap");
    assert!(h
        .state()
        .doc
        .net
        .links()
        .any(|l| l.from == (3, "colormap".into()) && l.to == (2, "colormap".into())));
    small_viewer(&mut h, 4);
    settle(&mut h);
    let first = viewer_image(h.state(), 4);
    assert!(not_flat(&first), "the viewer shows the slice");

    // Tune: drag the slice position over 20 frames: one undo step.
    let undo0 = h.state().doc.history.undo_len();
    let r = number_input_near(&h, "Position");
    h.drag_at(r.center());
    h.step();
    for i in 1..=20 {
        h.hover_at(r.center() + egui::vec2(i as f32 * 2.0, 0.0));
        h.step();
    }
    h.drop_at(r.center() + egui::vec2(40.0, 0.0));
    h.step();
    settle(&mut h);
    assert_eq!(
        h.state().doc.history.undo_len(),
        undo0 + 1,
        "a drag is one step"
    );
    let moved = h.state().doc.net.node(2).unwrap().params.to_json()["position"]
        .as_f64()
        .unwrap();
    assert!(moved != 0.0, "the drag moved the slice");
    let tuned = viewer_image(h.state(), 4);
    assert!(
        diff_images(&tuned, &first, 0).unwrap().max > 0,
        "the viewer follows"
    );

    // Undo and redo with the keyboard.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    settle(&mut h);
    let p = h.state().doc.net.node(2).unwrap().params.to_json()["position"]
        .as_f64()
        .unwrap();
    assert_eq!(p, 0.0);
    assert_same(&viewer_image(h.state(), 4), &first, "after undo");
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::Z,
    );
    settle(&mut h);
    let p = h.state().doc.net.node(2).unwrap().params.to_json()["position"]
        .as_f64()
        .unwrap();
    assert_eq!(p, moved);
    let shown = viewer_image(h.state(), 4);
    assert_same(&shown, &tuned, "after redo");

    // Save, and the title loses its unsaved marker.
    assert!(h.state().doc.is_dirty());
    let dir = temp_dir("gui-build");
    let path = dir.join("built.ron");
    assert!(h.state_mut().save_as(&path));
    h.step();
    assert!(!h.state().doc.is_dirty());
    h.get_by_label("built.ron — voxflow");
    let saved_text = std::fs::read_to_string(&path).unwrap();

    // The saved project renders headless to what the editor shows.
    assert_same(&headless(&path, 4), &shown, "headless vs editor texture");
    // And what reaches the screen is that image (no sRGB double conversion on the way).
    let rect = h.state().viewer_rects[&4];
    let screen = h.render().expect("render");
    let mut crop = Image::new(256, 256, [0; 4]);
    for y in 0..256u32 {
        for x in 0..256u32 {
            let p = screen
                .get_pixel(rect.min.x as u32 + x, rect.min.y as u32 + y)
                .0;
            crop.pixels[(y * 256 + x) as usize] = [p[0], p[1], p[2], 255];
        }
    }
    assert_same(&crop, &shown, "screen vs viewer texture");

    // Reopen in a fresh editor: same network, same image.
    drop(h);
    let mut h = harness("reopen", Some(&path)).unwrap();
    settle(&mut h);
    assert_eq!(voxflow::project::to_string(&h.state().doc.net), saved_text);
    assert_same(&viewer_image(h.state(), 4), &shown, "after reopening");
}

#[test]
fn an_incompatible_connection_is_refused_with_its_reason() {
    let Some(mut h) = harness("refuse", None) else {
        return;
    };
    h.step();
    click(&mut h, "File");
    click(&mut h, "New");
    click(&mut h, "Analytic field");
    h.state_mut().selected = None;
    click(&mut h, "Viewer");
    assert_eq!(h.state().doc.net.links().count(), 0);
    click_combo(&mut h, "connect scene");
    click(&mut h, "analytic.field (Field)");
    assert_eq!(h.state().doc.net.links().count(), 0, "refused");
    let msg = h.state().message.clone().expect("a message");
    assert!(
        msg.error && msg.text.contains("port types differ"),
        "{}",
        msg.text
    );
    h.get_by_label_contains("port types differ");
    // The refusal is not an undo step.
    assert_eq!(h.state().doc.history.undo_len(), 2);
}

#[test]
fn a_broken_project_opens_with_its_error() {
    let dir = temp_dir("gui-broken");
    let path = dir.join("broken.ron");
    std::fs::write(
        &path,
        "Project(\n    format_version: 1,\n    nodes: [\n        Node(id: 1, name: \"a\", type_id: \"source.analytic\", type_version: 1,\n             params: (dims: (0, 4, 4))),\n    ],\n)\n",
    )
    .unwrap();
    let Some(mut h) = harness("broken", Some(&path)) else {
        return;
    };
    h.step();
    let err = h.state().load_error.clone().expect("the error is kept");
    assert!(
        err.starts_with(&format!("{}:5:", path.display())),
        "FILE:LINE:COL first: {err}"
    );
    assert!(h.get_all_by_label(&err).count() >= 1, "the error is shown");
    h.get_by_label("Could not open the project");
    // The editor still works on the quickstart.
    assert!(h.state().doc.net.nodes().count() > 0);
    click(&mut h, "OK");
    assert!(h.state().load_error.is_none());
}

#[test]
fn editing_the_transfer_function_reruns_nothing_upstream() {
    let Some(mut h) = harness("tf", None) else {
        return;
    };
    settle(&mut h);
    let ctx = h.state().render_context().unwrap().clone();
    let before = h.state().outcome.as_ref().unwrap().stats.clone();
    let uploads = ctx.counts().volume_uploads;
    let renders = h.state().viewers.renders;
    h.state_mut().selected = Some(2);
    h.step();
    h.step();
    // The histogram is on a log scale unless unchecked.
    let log = egui_kittest::kittest::NodeT::accesskit_node(&h.get_by_label("log")).toggled();
    assert_eq!(log, Some(egui::accesskit::Toggled::True));
    // The plot's x axis is the map's range, with the input's values beside it (here the map
    // takes its range from the data: the two agree).
    let caption: Vec<String> = h
        .query_all(egui_kittest::kittest::by())
        .filter_map(|n| {
            let a = egui_kittest::kittest::NodeT::accesskit_node(&n);
            a.value().or(a.label())
        })
        .filter(|l| l.starts_with("x: the map's range"))
        .collect();
    let range = h.state().last_infos[&2]["range"].clone();
    let (lo, hi) = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
    let want = format!("x: the map's range {lo:.4} – {hi:.4} · input {lo:.4} – {hi:.4}");
    assert!(caption.contains(&want), "{caption:?}");
    click(&mut h, "Presets");
    click(&mut h, "magma");
    settle(&mut h);
    let app = h.state();
    let p = app.doc.net.node(2).unwrap().params.to_json();
    assert_eq!(p["preset"], "magma");
    let after = &app.outcome.as_ref().unwrap().stats;
    assert_eq!(after[&1].runs, before[&1].runs, "the field does not re-run");
    assert_eq!(
        after[&2].runs,
        before[&2].runs + 1,
        "the colour map re-runs"
    );
    for s in 3..=6 {
        assert_eq!(after[&s].runs, before[&s].runs + 1, "slice {s} restyles");
    }
    assert_eq!(ctx.counts().volume_uploads, uploads, "no volume upload");
    assert!(app.viewers.renders > renders, "the viewer re-rendered");
}

#[test]
fn a_camera_drag_reruns_nothing_and_is_one_step() {
    let Some(mut h) = harness("camera", None) else {
        return;
    };
    settle(&mut h);
    let v = viewer_id(h.state());
    let requests = h.state().worker.requests;
    let runs = h.state().total_runs();
    let undo = h.state().doc.history.undo_len();
    let renders = h.state().viewers.renders;
    let az0 = h
        .state()
        .doc
        .net
        .node(v)
        .unwrap()
        .params_as::<ViewerParams>()
        .unwrap()
        .camera
        .azimuth;
    let c = h.state().viewer_rects[&v].center();
    h.drag_at(c);
    h.step();
    for i in 1..=30 {
        h.hover_at(c + egui::vec2(i as f32 * 3.0, i as f32));
        h.step();
    }
    h.drop_at(c + egui::vec2(90.0, 30.0));
    for _ in 0..5 {
        h.step();
    }
    let app = h.state();
    let cam = &app
        .doc
        .net
        .node(v)
        .unwrap()
        .params_as::<ViewerParams>()
        .unwrap()
        .camera;
    assert!((cam.azimuth - az0).abs() > 1.0, "the camera turned");
    assert_eq!(app.worker.requests, requests, "no evaluation requested");
    assert_eq!(app.total_runs(), runs, "nothing re-ran");
    assert_eq!(app.doc.history.undo_len(), undo + 1, "one undo step");
    assert!(
        app.viewers.renders >= renders + 10,
        "re-rendered while dragging"
    );
}

#[test]
fn a_slider_drag_over_60_frames_evaluates_at_most_60_times() {
    let Some(mut h) = harness("slider", None) else {
        return;
    };
    settle(&mut h);
    h.state_mut().selected = Some(3);
    h.step();
    h.step();
    let requests = h.state().worker.requests;
    let runs = h.state().outcome.as_ref().unwrap().stats[&3].runs;
    let undo = h.state().doc.history.undo_len();
    let r = number_input_near(&h, "Position");
    h.drag_at(r.center());
    h.step();
    for i in 1..=60 {
        h.hover_at(r.center() + egui::vec2(i as f32, 0.0));
        h.step();
    }
    h.drop_at(r.center() + egui::vec2(60.0, 0.0));
    settle(&mut h);
    let app = h.state();
    let sent = app.worker.requests - requests;
    let ran = app.outcome.as_ref().unwrap().stats[&3].runs - runs;
    // 62 frames stepped (press, 60 moves, release): at most one request each.
    assert!((1..=62).contains(&sent), "requests: {sent}");
    assert!((1..=60).contains(&ran), "runs of the slice: {ran}");
    assert_eq!(app.doc.history.undo_len(), undo + 1, "one undo step");
}

#[test]
fn without_a_display_the_editor_says_so_and_points_to_run() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_voxflow"))
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run voxflow");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no display") && err.contains("voxflow run"),
        "{err}"
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_voxflow"))
        .args(["open", "projects/quickstart.ron"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run voxflow open");
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn a_placeholder_node_survives_open_edit_undo_and_save_byte_for_byte() {
    let dir = temp_dir("gui-placeholder");
    let path = dir.join("future.ron");
    let text = "Project(\n    format_version: 1,\n    nodes: [\n        Node(id: 1, name: \"field\", type_id: \"source.analytic\", type_version: 1, pos: (0, 0),\n             params: (dims: (6, 6, 6))),\n        Node(id: 2, name: \"future\", type_id: \"filter.from_the_future\", type_version: 7, pos: (200, 0),\n             params: (knob: 11, list: [1, 2,   3], nested: Some((a: \"x\")))),\n    ],\n    links: [\n        Link(from: (1, \"field\"), to: (2, \"input\")),\n    ],\n)\n";
    std::fs::write(&path, text).unwrap();
    // The file as this voxflow writes it (canonical layout), to compare the editor's save with.
    let canonical = voxflow::project::to_string(
        &voxflow::project::load(&path, registry()).unwrap_or_else(|e| panic!("{e}")),
    );
    assert!(canonical.contains("(knob: 11, list: [1, 2,   3], nested: Some((a: \"x\")))"));
    let Some(mut h) = harness("placeholder", Some(&path)) else {
        return;
    };
    settle(&mut h);
    let msg = h.state().message.clone().unwrap();
    assert!(msg.text.contains("warning"), "{}", msg.text);
    // Its pins come from its links; selecting it says what it is.
    h.state_mut().selected = Some(2);
    h.step();
    h.step();
    h.get_by_label_contains("Unknown module type");
    // Delete it and undo: it comes back as it was.
    h.key_press(egui::Key::Delete);
    h.step();
    assert!(h.state().doc.net.node(2).is_none());
    assert_eq!(h.state().doc.net.links().count(), 0);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    let out = dir.join("saved.ron");
    assert!(h.state_mut().save_as(&out));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), canonical);
}

/// A node of a known type whose params a newer voxflow wrote (type_version 9) is a
/// placeholder in the editor too: it says so, its params cannot be edited (an edit had
/// replaced the newer params with this build's), and delete + undo brings it back as it was.
#[test]
fn a_node_of_a_newer_type_version_is_kept_and_not_edited() {
    let dir = temp_dir("gui-newer");
    let path = dir.join("newer.ron");
    let text = "Project(\n    format_version: 1,\n    nodes: [\n        Node(id: 1, name: \"field\", type_id: \"source.analytic\", type_version: 1, pos: (0, 0),\n             params: (dims: (6, 6, 6))),\n        Node(id: 2, name: \"newer\", type_id: \"slice.ortho\", type_version: 9, pos: (200, 0),\n             params: (axis: Z, thickness: 2.5)),\n    ],\n    links: [\n        Link(from: (1, \"field\"), to: (2, \"field\")),\n    ],\n)\n";
    std::fs::write(&path, text).unwrap();
    let canonical = voxflow::project::to_string(
        &voxflow::project::load(&path, registry()).unwrap_or_else(|e| panic!("{e}")),
    );
    assert!(canonical.contains("type_version: 9") && canonical.contains("thickness: 2.5"));
    let Some(mut h) = harness("newer", Some(&path)) else {
        return;
    };
    settle(&mut h);
    h.state_mut().selected = Some(2);
    h.step();
    h.step();
    h.get_by_label_contains("Params of a newer voxflow (type_version 9");
    // An edit through the params path is refused.
    let p = voxflow::modules::slice::ortho::OrthoParams::default();
    assert!(!h.state_mut().set_params(2, Box::new(p), None));
    assert!(h.state().doc.net.node(2).unwrap().placeholder().is_some());
    // Delete it and undo: it comes back as it was.
    h.key_press(egui::Key::Delete);
    h.step();
    assert!(h.state().doc.net.node(2).is_none());
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.step();
    assert!(h
        .state()
        .doc
        .net
        .node(2)
        .is_some_and(|n| n.placeholder().is_some()));
    let out = dir.join("saved.ron");
    assert!(h.state_mut().save_as(&out));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), canonical);
}

#[test]
fn a_changed_input_file_is_offered_for_reload() {
    let dir = temp_dir("gui-changed");
    let vol = dir.join("vol.nrrd");
    let nrrd = |v: f32| {
        let mut b =
            b"NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4 4\nencoding: raw\nendian: little\n\n"
                .to_vec();
        for i in 0..64 {
            b.extend_from_slice(&(v + i as f32).to_le_bytes());
        }
        std::fs::write(&vol, b).unwrap();
    };
    nrrd(0.0);
    let path = dir.join("load.ron");
    std::fs::write(
        &path,
        "Project(format_version: 1, nodes: [\n Node(id: 1, name: \"load\", type_id: \"io.load\", type_version: 1, pos: (0, 0), params: (path: \"vol.nrrd\")),\n Node(id: 2, name: \"colors\", type_id: \"color.colormap\", type_version: 1, pos: (0, 100), params: ()),\n Node(id: 3, name: \"axial\", type_id: \"slice.ortho\", type_version: 1, pos: (200, 0), params: ()),\n Node(id: 4, name: \"view\", type_id: \"view.viewer\", type_version: 1, pos: (400, 0), params: (size: (128, 128))),\n], links: [\n Link(from: (1, \"field\"), to: (2, \"field\")),\n Link(from: (1, \"field\"), to: (3, \"field\")),\n Link(from: (2, \"colormap\"), to: (3, \"colormap\")),\n Link(from: (3, \"slice\"), to: (4, \"scene\")),\n])\n",
    )
    .unwrap();
    let Some(mut h) = harness("changed", Some(&path)) else {
        return;
    };
    settle(&mut h);
    assert_eq!(h.state().status(3), Some(voxflow::graph::NodeStatus::Ready));
    let runs = h.state().outcome.as_ref().unwrap().stats[&1].runs;
    std::thread::sleep(Duration::from_millis(20));
    nrrd(100.0);
    // The worker notices within a few seconds (it polls file metadata when idle).
    let t0 = Instant::now();
    while h.state().worker.stale.is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(20), "change not noticed");
        std::thread::sleep(Duration::from_millis(50));
        h.step();
    }
    h.step();
    h.get_by_label_contains("Files changed on disk");
    click(&mut h, "Reload");
    settle(&mut h);
    let app = h.state();
    assert_eq!(
        app.outcome.as_ref().unwrap().stats[&1].runs,
        runs + 1,
        "re-read"
    );
    assert!(app.worker.stale.is_empty());
    let msg = app.message.as_ref().expect("a status message");
    assert!(
        msg.text.starts_with("reloaded changed files"),
        "{}",
        msg.text
    );
    let hist = app.outcome.as_ref().unwrap().colormaps[&2]
        .1
        .clone()
        .unwrap();
    assert_eq!(hist.min, 100.0, "the new values are in use");
}

#[test]
fn an_invalid_value_shows_its_error_and_is_not_applied() {
    let Some(mut h) = harness("invalid", None) else {
        return;
    };
    settle(&mut h);
    h.state_mut().selected = Some(2);
    h.step();
    h.step();
    click_combo(&mut h, "FromData");
    click(&mut h, "Fixed");
    let range = |h: &Harness<'_, EditorApp>| {
        let j = h.state().doc.net.node(2).unwrap().params.to_json();
        let a = j["range"]["Fixed"]
            .as_array()
            .cloned()
            .expect("Fixed range");
        (a[0].as_f64().unwrap(), a[1].as_f64().unwrap())
    };
    assert_eq!(range(&h), (0.0, 1.0));
    // Drag the minimum far past the maximum.
    let label = h.get_by_label("Range").rect();
    let min = h
        .get_all_by_role(Role::SpinButton)
        .map(|n| n.rect())
        .filter(|r| (r.center().y - label.center().y).abs() < 8.0)
        .min_by(|a, b| a.left().total_cmp(&b.left()))
        .expect("the min input");
    h.drag_at(min.center());
    h.step();
    for i in 1..=30 {
        h.hover_at(min.center() + egui::vec2(i as f32 * 8.0, 0.0));
        h.step();
    }
    h.drop_at(min.center() + egui::vec2(240.0, 0.0));
    h.step();
    let (lo, hi) = range(&h);
    assert!(
        lo <= hi && hi == 1.0,
        "only valid values were applied: ({lo}, {hi})"
    );
    let msg = h.state().message.clone().unwrap();
    assert!(
        msg.error && msg.text.contains("not applied"),
        "{}",
        msg.text
    );
    assert!(
        h.get_all_by_label_contains("min ≤ max").count() >= 1,
        "the error is shown"
    );
    // It belongs to that edit: gone once another node is selected, and not back with this one.
    h.state_mut().selected = Some(3);
    h.step();
    h.state_mut().selected = Some(2);
    h.step();
    h.step();
    assert!(h.query_by_label_contains("min ≤ max").is_none());
    // A viewer with nothing connected says what it waits for; the quickstart's does not.
    let v = viewer_id(h.state());
    assert_eq!(h.state().viewer_note(v), None);
    let empty = h
        .state_mut()
        .add_node("view.viewer", Some([0.0, 600.0]))
        .unwrap();
    h.step();
    let note = h.state().viewer_note(empty).unwrap_or_default();
    assert!(
        note.starts_with("nothing to show: connect a scene"),
        "{note}"
    );
    // "undone" is about the undo: the next edit ends it.
    h.state_mut().undo();
    h.step();
    assert_eq!(
        h.state().message.as_ref().map(|m| m.text.as_str()),
        Some("undone")
    );
    assert!(h
        .state_mut()
        .add_node("view.viewer", Some([0.0, 800.0]))
        .is_some());
    h.step();
    assert!(h.state().message.is_none(), "{:?}", h.state().message);
}

#[test]
fn copy_paste_and_the_unsaved_changes_prompt() {
    let Some(mut h) = harness("prompt", None) else {
        return;
    };
    settle(&mut h);
    let n0 = h.state().doc.net.nodes().count();
    // Copy the axial slice and paste it: a new node with a new id, one undo step. The window
    // system turns Ctrl+C into a copy event, and Ctrl+V into a paste of the system
    // clipboard's text only, with no key event (egui-winit); so the copy puts the nodes'
    // text on the clipboard and the paste of that text pastes them.
    h.state_mut().selected = Some(3);
    h.step();
    h.event(egui::Event::Copy);
    h.step();
    let copied = h
        .output()
        .platform_output
        .commands
        .iter()
        .find_map(|c| match c {
            egui::OutputCommand::CopyText(t) => Some(t.clone()),
            _ => None,
        })
        .expect("the copy put text on the system clipboard");
    assert!(
        copied.contains("name: \"axial\"") && copied.contains("slice.ortho"),
        "{copied}"
    );
    // Text copied elsewhere pastes no nodes.
    h.event(egui::Event::Paste("/data/scan.nii.gz".into()));
    h.step();
    assert_eq!(h.state().doc.net.nodes().count(), n0);
    h.event(egui::Event::Paste(copied));
    h.step();
    let app = h.state();
    assert_eq!(app.doc.net.nodes().count(), n0 + 1);
    let copy = app
        .doc
        .net
        .node_by_name("axial copy")
        .expect("the pasted node");
    assert_eq!(copy.type_id, "slice.ortho");
    assert!(app.doc.is_dirty());
    h.get_by_label_contains("•");
    // New asks first; Cancel keeps the work, Discard drops it.
    click(&mut h, "File");
    click(&mut h, "New");
    h.get_by_label("Unsaved changes");
    click(&mut h, "Cancel");
    assert_eq!(h.state().doc.net.nodes().count(), n0 + 1);
    click(&mut h, "File");
    click(&mut h, "New");
    click(&mut h, "Discard");
    assert_eq!(h.state().doc.net.nodes().count(), 0);
    assert!(!h.state().doc.is_dirty());
    // Save on an untitled project goes through Save As, and then the New goes on (it had
    // been dropped: the work was saved, the New forgotten).
    click(&mut h, "Analytic field");
    assert!(h.state().doc.is_dirty());
    // (Its inspector has a Name field too.)
    h.state_mut().selected = None;
    h.step();
    let target = temp_dir("gui-prompt-save-as").join("kept.ron");
    click(&mut h, "File");
    click(&mut h, "New");
    click(&mut h, "Save");
    h.get_by_label("Save project as");
    h.get_by_label("Name").focus();
    h.step();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("Name").type_text(&target.to_string_lossy());
    h.step();
    click(&mut h, "Save");
    assert!(target.is_file(), "saved");
    assert!(h.state().doc.path.is_none(), "then the New went on");
    assert_eq!(h.state().doc.net.nodes().count(), 0);
}

#[test]
fn a_long_isosurface_shows_progress_and_can_be_cancelled() {
    let Some(mut h) = harness("cancel", None) else {
        return;
    };
    settle(&mut h);
    click(&mut h, "File");
    click(&mut h, "New");
    click(&mut h, "Analytic field");
    {
        let app = h.state_mut();
        let m = app.registry().get("source.analytic").unwrap().clone();
        let p = voxflow::gui::inspector::with_value(
            m.as_ref(),
            app.doc.net.node(1).unwrap().params.as_ref(),
            "dims",
            serde_json::json!([320, 320, 320]),
        )
        .unwrap();
        assert!(app.set_params(1, p, None));
    }
    click(&mut h, "Isosurface");
    click(&mut h, "Viewer");
    // Wait until the isosurface reports progress, then cancel from the status bar.
    let t0 = Instant::now();
    loop {
        h.step();
        let p = h
            .state()
            .worker
            .progress
            .lock()
            .unwrap()
            .nodes
            .get(&2)
            .copied();
        if p.is_some() {
            break;
        }
        assert_ne!(
            h.state().status(2),
            Some(voxflow::graph::NodeStatus::Ready),
            "finished before it could be cancelled"
        );
        assert!(t0.elapsed() < Duration::from_secs(120));
        std::thread::sleep(Duration::from_millis(2));
    }
    h.get_by_label("evaluating…");
    click_now(&mut h, "Cancel");
    settle(&mut h);
    assert_eq!(
        h.state().status(2),
        Some(voxflow::graph::NodeStatus::Failed("cancelled".into()))
    );
    // It can be run again from the status bar.
    click(&mut h, "Run again");
    settle(&mut h);
    assert_eq!(h.state().status(2), Some(voxflow::graph::NodeStatus::Ready));
}

#[test]
fn save_as_and_open_through_the_in_app_file_dialog() {
    let dir = temp_dir("gui-dialog");
    let start = dir.join("start.ron");
    std::fs::copy(repo().join("projects/quickstart.ron"), &start).unwrap();
    let Some(mut h) = harness("dialog", Some(&start)) else {
        return;
    };
    settle(&mut h);
    click(&mut h, "File");
    click(&mut h, "Save As…");
    h.get_by_label("Save project as");
    h.get_by_label("Name").focus();
    h.step();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.get_by_label("Name").type_text("copy.ron");
    h.step();
    click(&mut h, "Save");
    let saved = dir.join("copy.ron");
    assert!(saved.is_file(), "saved through the dialog");
    assert_eq!(h.state().doc.name, "copy.ron");
    // Save As into a folder made in the dialog, with a name typed without `.ron`.
    let type_name = |h: &mut Harness<'_, EditorApp>, text: &str| {
        h.get_by_label("Name").focus();
        h.step();
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
        h.get_by_label("Name").type_text(text);
        h.step();
    };
    click(&mut h, "File");
    click(&mut h, "Save As…");
    type_name(&mut h, "sub");
    click(&mut h, "New folder");
    assert!(dir.join("sub").is_dir(), "the folder was made");
    type_name(&mut h, "nested");
    click(&mut h, "Save");
    assert!(
        dir.join("sub/nested.ron").is_file(),
        "saved in it as nested.ron"
    );
    assert_eq!(h.state().doc.name, "nested.ron");
    // A save that fails keeps the dialog open with the reason (it had closed).
    click(&mut h, "File");
    click(&mut h, "Save As…");
    type_name(&mut h, "no/such/folder/x.ron");
    click(&mut h, "Save");
    h.get_by_label("Save project as");
    assert!(
        h.query_all_by_label_contains("could not save")
            .next()
            .is_some(),
        "the reason is in the dialog"
    );
    type_name(&mut h, "../copy.ron");
    click(&mut h, "Save");
    assert!(
        h.query_by_label("Save project as").is_none(),
        "closed once saved"
    );
    assert_eq!(h.state().doc.name, "copy.ron");
    // Open: the folder lists project files; pick one and open it.
    click(&mut h, "File");
    click(&mut h, "Open…");
    click(&mut h, "start.ron");
    // Enter in the name field opens, as the Open button does.
    h.get_by_label("Name").focus();
    h.step();
    h.key_press(egui::Key::Enter);
    h.step();
    h.step();
    assert_eq!(h.state().doc.name, "start.ron");
    assert!(h.state().load_error.is_none());
}

#[test]
fn a_volume_restyle_uploads_no_volume_and_matches_the_headless_render() {
    let path = repo().join("projects/volume.ron");
    let Some(mut h) = harness("volume", Some(&path)) else {
        return;
    };
    settle(&mut h);
    let v = viewer_id(h.state());
    for id in [4, 5, 6] {
        assert_eq!(
            h.state().status(id),
            Some(voxflow::graph::NodeStatus::Ready),
            "node {id}"
        );
    }
    assert!(
        h.state().viewers.error(v).is_none(),
        "{:?}",
        h.state().viewers.error(v)
    );
    // The editor's viewer shows what `voxflow run` renders.
    assert_same(
        &headless(&path, v),
        &viewer_image(h.state(), v),
        "volume project",
    );
    let ctx = h.state().render_context().unwrap().clone();
    let uploads = ctx.counts().volume_uploads;
    let before = h.state().outcome.as_ref().unwrap().stats.clone();
    h.state_mut().selected = Some(3);
    h.step();
    h.step();
    click(&mut h, "Presets");
    click(&mut h, "hot");
    settle(&mut h);
    let after = h.state().outcome.as_ref().unwrap().stats.clone();
    assert_eq!(after[&1].runs, before[&1].runs, "the field does not re-run");
    assert_eq!(
        after[&5].runs, before[&5].runs,
        "the isosurface does not re-run"
    );
    assert_eq!(after[&4].runs, before[&4].runs + 1, "the volume restyles");
    assert_eq!(ctx.counts().volume_uploads, uploads, "no volume upload");
}

#[test]
fn the_inspector_shows_what_a_node_measured() {
    let dir = temp_dir("gui-info");
    let path = dir.join("blobs.ron");
    let blobs = two_blobs_node(32);
    std::fs::write(
        &path,
        format!(
            r#"Project(
    format_version: 1,
    nodes: [
        {blobs}
        Node(id: 2, name: "iso", type_id: "surface.isosurface", type_version: 1, pos: (0, 100),
             params: (isovalue: 0.5)),
        Node(id: 3, name: "largest", type_id: "surface.connectivity", type_version: 1, pos: (200, 100),
             params: (keep: Largest)),
        Node(id: 4, name: "surface", type_id: "surface.view", type_version: 1, pos: (400, 100),
             params: ()),
        Node(id: 5, name: "view", type_id: "view.viewer", type_version: 1, pos: (600, 100),
             params: (size: (128, 128))),
    ],
    links: [
        Link(from: (1, "field"), to: (2, "field")),
        Link(from: (2, "mesh"), to: (3, "mesh")),
        Link(from: (3, "mesh"), to: (4, "mesh")),
        Link(from: (4, "surface"), to: (5, "scene")),
    ],
)"#
        ),
    )
    .unwrap();
    let Some(mut h) = harness("info", Some(&path)) else {
        return;
    };
    settle(&mut h);
    let info = h
        .state()
        .outcome
        .as_ref()
        .and_then(|o| o.infos.get(&3).cloned())
        .expect("the connectivity node's info reached the editor");
    assert_eq!(info["components"], 2, "two blobs: {info:?}");
    h.state_mut().selected = Some(3);
    h.step();
    h.step();
    h.get_by_label("components: 2");
    h.get_by_label("kept: 1");
    assert!(
        h.query_by_label_contains("last run ").is_some(),
        "the last run's time is shown"
    );
    // The isosurface's own measurements (triangles, …) show when it is selected instead.
    h.state_mut().selected = Some(2);
    h.step();
    h.step();
    assert!(h.query_by_label("components: 2").is_none());
    assert!(h.query_by_label_contains("triangles: ").is_some());
}

/// Opening another project shows that project's results, not cached ones of the last: node
/// ids and param revisions restart in every network, and the isosurface project's slice (a
/// node with the quickstart's id) had come up as the quickstart's.
#[test]
fn opening_another_project_shows_its_own_results() {
    let Some(mut h) = harness("reopen", None) else {
        return;
    };
    settle(&mut h);
    let path = repo().join("projects/isosurface.ron");
    assert!(h.state_mut().open(&path));
    settle(&mut h);
    let v = viewer_id(h.state());
    // Every node the viewer needs ran in this project (none was a cache hit of the last).
    let o = h.state().outcome.as_ref().unwrap();
    for (id, st) in &o.stats {
        assert!(st.runs >= 1 && st.cache_hits == 0, "node {id}: {st:?}");
    }
    assert_same(
        &headless(&path, v),
        &viewer_image(h.state(), v),
        "isosurface project after the quickstart",
    );
}

/// A viewer whose scene input failed shows no stale picture and says it is blocked: the
/// cache had kept the failed loader's last field, and its slice stayed on screen as ready.
#[test]
fn a_failed_input_clears_the_viewer_and_blocks_it() {
    let dir = temp_dir("gui-failed-input");
    let vol = dir.join("vol.nrrd");
    let mut b =
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4 4\nencoding: raw\nendian: little\n\n"
            .to_vec();
    for i in 0..64 {
        b.extend_from_slice(&(i as f32).to_le_bytes());
    }
    std::fs::write(&vol, &b).unwrap();
    let path = dir.join("load.ron");
    std::fs::write(
        &path,
        "Project(format_version: 1, nodes: [\n Node(id: 1, name: \"load\", type_id: \"io.load\", type_version: 1, pos: (0, 0), params: (path: \"vol.nrrd\")),\n Node(id: 2, name: \"colors\", type_id: \"color.colormap\", type_version: 1, pos: (0, 100), params: ()),\n Node(id: 3, name: \"axial\", type_id: \"slice.ortho\", type_version: 1, pos: (200, 0), params: ()),\n Node(id: 4, name: \"view\", type_id: \"view.viewer\", type_version: 1, pos: (400, 0), params: (size: (128, 128))),\n], links: [\n Link(from: (1, \"field\"), to: (2, \"field\")),\n Link(from: (1, \"field\"), to: (3, \"field\")),\n Link(from: (2, \"colormap\"), to: (3, \"colormap\")),\n Link(from: (3, \"slice\"), to: (4, \"scene\")),\n])\n",
    )
    .unwrap();
    let Some(mut h) = harness("failed-input", Some(&path)) else {
        return;
    };
    settle(&mut h);
    assert_eq!(h.state().outcome.as_ref().unwrap().scenes[&4].len(), 1);
    // The file is cut short: the loader fails on reload.
    std::thread::sleep(Duration::from_millis(20));
    std::fs::write(&vol, &b[..b.len() - 40]).unwrap();
    let t0 = Instant::now();
    while h.state().worker.stale.is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(20), "change not noticed");
        std::thread::sleep(Duration::from_millis(50));
        h.step();
    }
    h.step();
    click(&mut h, "Reload");
    settle(&mut h);
    let app = h.state();
    assert!(
        matches!(app.status(1), Some(voxflow::graph::NodeStatus::Failed(_))),
        "{:?}",
        app.status(1)
    );
    let o = app.outcome.as_ref().unwrap();
    assert!(
        o.scenes[&4].is_empty(),
        "the failed field's slice is not shown"
    );
    assert!(o.colormaps[&2].0.is_none(), "nor its colour map");
    // The viewer's badge names the node in its way and why; so does its inspector, which
    // had said "not needed by any viewer".
    let why = "scene input \"axial\" is blocked: input `field`";
    assert!(h.query_all_by_label_contains(why).next().is_some());
    h.state_mut().selected = Some(4);
    h.step();
    h.step();
    assert!(h.query_all_by_label_contains("not needed").next().is_none());
    assert!(
        h.query_all_by_label_contains(&format!("blocked: {why}"))
            .count()
            >= 2
    );
}

/// A path typed key by key into a text param is applied once, on Enter: applying each
/// keystroke had refused the prefixes ("cannot tell the mesh format of o") and put the old
/// text back under the cursor, so the field ended as a mix of old and new.
#[test]
fn a_path_typed_key_by_key_is_applied_on_enter() {
    let path = repo().join("projects/mesh_export.ron");
    let Some(mut h) = harness("typing", Some(&path)) else {
        return;
    };
    settle(&mut h);
    h.state_mut().selected = Some(3);
    h.step();
    h.step();
    let file = |h: &Harness<'_, EditorApp>| {
        h.state().doc.net.node(3).unwrap().params.to_json()["path"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let before = file(&h);
    // The inspector's "File" (the menu bar's is above it).
    let label = h
        .get_all_by_label("File")
        .map(|n| n.rect())
        .max_by(|a, b| a.top().total_cmp(&b.top()))
        .expect("the File label");
    let field = h
        .get_all_by_role(Role::TextInput)
        .map(|n| n.rect())
        .filter(|r| (r.center().y - label.center().y).abs() < 8.0)
        .min_by(|a, b| a.left().total_cmp(&b.left()))
        .expect("the File field");
    click_rect(&mut h, field);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.step();
    for c in "typed.ply".chars() {
        h.event(egui::Event::Text(c.to_string()));
        h.step();
    }
    assert_eq!(file(&h), before, "nothing applied while typing");
    h.key_press(egui::Key::Enter);
    h.step();
    h.step();
    assert_eq!(file(&h), "typed.ply");
}

/// File → Run exports says in the status bar what it wrote (it had run without a word).
#[test]
fn run_exports_reports_what_it_wrote() {
    let dir = temp_dir("gui-run-exports");
    let path = dir.join("mesh_export.ron");
    std::fs::copy(repo().join("projects/mesh_export.ron"), &path).unwrap();
    let Some(mut h) = harness("run-exports", Some(&path)) else {
        return;
    };
    settle(&mut h);
    // The exports say when they run (they had read "idle (feeds no viewer)").
    let export = select(&mut h, |n| n.type_id == "io.export_mesh");
    assert!(h.state().doc.net.node(export).is_some());
    assert!(h
        .query_all_by_label_contains("File › Run exports runs it")
        .next()
        .is_some());
    h.state_mut().selected = None;
    h.step();
    h.state_mut().export_root = dir.join("out");
    click(&mut h, "File");
    click(&mut h, "Run exports");
    settle(&mut h);
    // Into out/<project name>/, where `voxflow run` writes, and said (review39: into the
    // project's folder, and only "3 written").
    let out = dir.join("out").join("mesh_export");
    let msg = h.state().message.clone().expect("a status message");
    assert!(
        !msg.error
            && msg.text.contains("3 written")
            && msg.text.contains(&out.display().to_string()),
        "{}",
        msg.text
    );
    for f in ["torus.ply", "torus.obj", "torus.stl"] {
        assert!(out.join(f).exists(), "{f}");
        assert!(!dir.join(f).exists(), "{f}");
    }
    // Asked again with nothing changed, the exports write again.
    std::fs::remove_file(out.join("torus.stl")).unwrap();
    click(&mut h, "File");
    click(&mut h, "Run exports");
    settle(&mut h);
    assert!(out.join("torus.stl").exists());
    // Two exports onto one file are refused, as `voxflow run` refuses them (review41).
    let (obj, module) = {
        let n = h
            .state()
            .doc
            .net
            .nodes()
            .find(|n| n.params.to_json()["path"] == "torus.obj")
            .unwrap()
            .clone();
        (
            n,
            h.state().registry().get("io.export_mesh").unwrap().clone(),
        )
    };
    let mut p = obj.params.to_json();
    p["path"] = "torus.ply".into();
    assert!(h
        .state_mut()
        .set_params(obj.id, module.params_from_json(p).unwrap(), None));
    settle(&mut h);
    click(&mut h, "File");
    click(&mut h, "Run exports");
    settle(&mut h);
    let msg = h.state().message.clone().expect("a status message");
    assert!(
        msg.error && msg.text.contains("Run exports refused") && msg.text.contains("torus.ply"),
        "{}",
        msg.text
    );
}

/// File → Run exports refuses an export onto a file the network reads (a scan saved under
/// its own name had replaced it).
#[test]
fn run_exports_refuses_to_write_over_an_input() {
    let dir = temp_dir("gui-run-exports-input");
    let mut scan = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n".to_vec();
    scan.extend(1u8..=8);
    std::fs::write(dir.join("scan.nrrd"), &scan).unwrap();
    let path = dir.join("own.ron");
    std::fs::write(
        &path,
        r#"Project(format_version: 1, nodes: [
    Node(id: 1, name: "load", type_id: "io.load", type_version: 1, params: (path: "scan.nrrd")),
    Node(id: 2, name: "save", type_id: "io.save_field", type_version: 1, params: (path: "../../scan.nrrd")),
], links: [
    Link(from: (1, "field"), to: (2, "field")),
])"#,
    )
    .unwrap();
    let Some(mut h) = harness("run-exports-input", Some(&path)) else {
        return;
    };
    settle(&mut h);
    // out/own/../../scan.nrrd is the scan.
    h.state_mut().export_root = dir.join("out");
    click(&mut h, "File");
    click(&mut h, "Run exports");
    settle(&mut h);
    let msg = h.state().message.clone().expect("a status message");
    assert!(
        msg.error
            && msg.text.contains("Run exports refused")
            && msg.text.contains("would replace its own input"),
        "{}",
        msg.text
    );
    assert_eq!(std::fs::read(dir.join("scan.nrrd")).unwrap(), scan);
}

#[test]
fn the_menus_show_their_shortcuts() {
    let Some(mut h) = harness("menu-shortcuts", None) else {
        return;
    };
    settle(&mut h);
    click(&mut h, "Edit");
    let labels: Vec<String> = h
        .query_all(egui_kittest::kittest::by().role(Role::Button))
        .filter_map(|n| egui_kittest::kittest::NodeT::accesskit_node(&n).label())
        .collect();
    for want in ["Undo", "Redo", "Copy", "Paste", "Delete", "Frame all"] {
        assert!(
            labels.iter().any(|l| l.starts_with(want)),
            "{want}: {labels:?}"
        );
    }
    // The shortcuts are drawn beside the entries and are their keyboard-shortcut property
    // (the entries' accessible names stay plain).
    let shortcut = |label: &str| {
        egui_kittest::kittest::NodeT::accesskit_node(&h.get_by_label(label))
            .data()
            .keyboard_shortcut()
            .map(str::to_string)
    };
    let shown = |key: &str| {
        ["Undo", "Redo", "Copy", "Paste", "Delete"]
            .iter()
            .any(|l| shortcut(l).as_deref() == Some(key))
    };
    assert!(
        shown("Ctrl+Z") && shown("Ctrl+Shift+Z") && shown("Ctrl+C") && shown("Delete"),
        "{labels:?}"
    );
}

/// With explicit control points a colour map's preset, reverse and opacity do nothing: the
/// inspector shows them disabled (a click on Reverse changes nothing), and enabled without.
#[test]
fn params_that_control_points_override_are_disabled() {
    let Some(mut h) = harness("tf-disabled", None) else {
        return;
    };
    settle(&mut h);
    let id = select(&mut h, |n| n.type_id == "color.colormap");
    let params = |h: &Harness<'_, EditorApp>| h.state().doc.net.node(id).unwrap().params.to_ron();
    // Without points (the quickstart's preset map) Reverse works.
    let before = params(&h);
    assert!(before.contains("points: []"), "{before}");
    let reverse_box = |h: &Harness<'_, EditorApp>| {
        h.get(
            egui_kittest::kittest::by()
                .role(Role::CheckBox)
                .label("Reverse"),
        )
        .rect()
    };
    let r = reverse_box(&h);
    click_rect(&mut h, r);
    settle(&mut h);
    assert!(params(&h).contains("reverse: true"), "{}", params(&h));
    // With points, the same click does nothing.
    let p = voxflow::data::ControlPoint {
        x: 0.0,
        rgb: [1.0; 3],
        opacity: 0.5,
    };
    let q = voxflow::data::ControlPoint { x: 1.0, ..p };
    assert!(voxflow::gui::testing::set_param(
        h.state_mut(),
        id,
        "points",
        serde_json::to_value([p, q]).unwrap()
    ));
    settle(&mut h);
    let with_points = params(&h);
    let r = reverse_box(&h);
    click_rect(&mut h, r);
    settle(&mut h);
    assert_eq!(params(&h), with_points);
}

/// A number typed outside a slider's range is not clamped into it without a word: it is
/// validated, and here refused with the reason shown.
#[test]
fn a_typed_number_out_of_range_is_refused_not_clamped() {
    let Some(mut h) = harness("typed-range", None) else {
        return;
    };
    settle(&mut h);
    let v = select(&mut h, |n| n.type_id == "view.viewer");
    let size = |h: &Harness<'_, EditorApp>| {
        h.state()
            .doc
            .net
            .node(v)
            .unwrap()
            .params_as::<ViewerParams>()
            .unwrap()
            .size
    };
    let before = size(&h);
    // Types `text` over the image width and presses Enter.
    let type_width = |h: &mut Harness<'_, EditorApp>, text: &str| {
        let r = number_input_near(h, "Image size");
        click_rect(h, r);
        h.step();
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
        h.input_mut().events.push(egui::Event::Text(text.into()));
        h.step();
        h.key_press(egui::Key::Enter);
        h.step();
        h.step();
    };
    type_width(&mut h, "9000");
    assert_eq!(size(&h), before, "9000 is over the 8192 limit");
    assert!(
        h.query_all_by_label_contains("got (9000, ")
            .next()
            .is_some(),
        "the reason is shown"
    );
    // In range, a typed value applies as typed.
    type_width(&mut h, "300");
    assert_eq!(size(&h).0, 300);
    // Text that is not a number keeps the value, and says so (it had been dropped silently).
    type_width(&mut h, "abc");
    assert_eq!(size(&h).0, 300);
    let msg = h.state().message.clone().expect("a message");
    assert!(
        msg.error && msg.text.contains("\"abc\" is not a number"),
        "{}",
        msg.text
    );
    assert!(
        h.query_all_by_label_contains("is not a number")
            .next()
            .is_some(),
        "the inspector shows it"
    );
    // A valid edit clears it.
    type_width(&mut h, "320");
    assert_eq!(size(&h).0, 320);
    assert!(h
        .query_all_by_label_contains("is not a number")
        .next()
        .is_none());
}

/// Save As into another folder rewrites relative input paths to name the same files from
/// there (they had kept resolving against the new folder: every node after the load failed).
#[test]
fn save_as_elsewhere_keeps_relative_files_found() {
    let dir = temp_dir("gui-rebase");
    std::fs::create_dir_all(dir.join("data")).unwrap();
    std::fs::copy(
        repo().join("tests/data/sitk_gzip_i16.nrrd"),
        dir.join("data/v.nrrd"),
    )
    .unwrap();
    let start = dir.join("start.ron");
    std::fs::write(
        &start,
        r#"Project(format_version: 1, nodes: [
    Node(id: 1, name: "in", type_id: "io.load", type_version: 1, params: (path: "data/v.nrrd")),
    Node(id: 2, name: "colors", type_id: "color.colormap", type_version: 1, params: ()),
    Node(id: 3, name: "axial", type_id: "slice.ortho", type_version: 1, params: (axis: Z, position: 103.0)),
    Node(id: 4, name: "view", type_id: "view.viewer", type_version: 1, params: (size: (64, 64))),
], links: [
    Link(from: (1, "field"), to: (2, "field")), Link(from: (1, "field"), to: (3, "field")),
    Link(from: (2, "colormap"), to: (3, "colormap")), Link(from: (3, "slice"), to: (4, "scene")),
])"#,
    )
    .unwrap();
    let Some(mut h) = harness("rebase", Some(&start)) else {
        return;
    };
    settle(&mut h);
    assert!(h.state().load_error.is_none());
    let sub = dir.join("projects").join("deeper");
    std::fs::create_dir_all(&sub).unwrap();
    assert!(h.state_mut().save_as(&sub.join("moved.ron")));
    let text = std::fs::read_to_string(sub.join("moved.ron")).unwrap();
    assert!(text.contains("path: \"../../data/v.nrrd\""), "{text}");
    // The open document reads the same file still, and the saved one loads it too.
    settle(&mut h);
    let path = h.state().doc.net.node(1).unwrap().params.to_json()["path"].clone();
    assert_eq!(path, "../../data/v.nrrd");
    let (code, _, stderr) = {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_voxflow"))
            .args(["check", &sub.join("moved.ron").to_string_lossy()])
            .output()
            .unwrap();
        (
            out.status.code(),
            (),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    assert_eq!(code, Some(0), "{stderr}");
    // Saved in the same folder again, nothing changes.
    assert!(h.state_mut().save_as(&sub.join("again.ron")));
    let again = std::fs::read_to_string(sub.join("again.ron")).unwrap();
    assert!(again.contains("path: \"../../data/v.nrrd\""), "{again}");
}

/// review39: after Save As into another folder, undo and redo bring back the same files (the
/// history had kept the old relative text, now read from the new folder: a missing file, and
/// a title that said saved); nodes pasted into a project in another folder read the files
/// they read where they were copied.
#[test]
fn undo_after_save_as_elsewhere_and_paste_elsewhere_keep_the_same_files() {
    let dir = temp_dir("gui-rebase-history");
    std::fs::create_dir_all(dir.join("data")).unwrap();
    for f in ["v.nrrd", "w.nrrd"] {
        std::fs::copy(
            repo().join("tests/data/sitk_gzip_i16.nrrd"),
            dir.join("data").join(f),
        )
        .unwrap();
    }
    let start = dir.join("start.ron");
    std::fs::write(
        &start,
        r#"Project(format_version: 1, nodes: [
    Node(id: 1, name: "in", type_id: "io.load", type_version: 1, params: (path: "data/v.nrrd")),
    Node(id: 2, name: "other", type_id: "io.load", type_version: 1, params: (path: "data/w.nrrd")),
    Node(id: 3, name: "view", type_id: "view.viewer", type_version: 1, params: (size: (64, 64))),
], links: [])"#,
    )
    .unwrap();
    let Some(mut h) = harness("rebase-history", Some(&start)) else {
        return;
    };
    settle(&mut h);
    let path = |h: &Harness<'_, EditorApp>, id| {
        h.state()
            .doc
            .net
            .node(id)
            .map(|n| n.params.to_json()["path"].clone())
    };
    // An edit of the path, and a deletion, before the Save As.
    let mut p = h.state().doc.net.node(1).unwrap().params.to_json();
    p["path"] = "data/w.nrrd".into();
    let module = h.state().registry().get("io.load").unwrap().clone();
    let params = module.params_from_json(p).unwrap();
    assert!(h.state_mut().set_params(1, params, None));
    h.state_mut().delete(&[2]);
    let sub = dir.join("projects").join("deeper");
    std::fs::create_dir_all(&sub).unwrap();
    assert!(h.state_mut().save_as(&sub.join("moved.ron")));
    assert_eq!(path(&h, 1), Some("../../data/w.nrrd".into()));
    // Undo the deletion and the edit: the same files, named from the new folder.
    h.state_mut().undo();
    assert_eq!(path(&h, 2), Some("../../data/w.nrrd".into()));
    h.state_mut().undo();
    assert_eq!(path(&h, 1), Some("../../data/v.nrrd".into()));
    assert!(h.state().doc.is_dirty());
    // Redo both: back to what was saved, and the title says so truly.
    h.state_mut().redo();
    h.state_mut().redo();
    assert_eq!(path(&h, 1), Some("../../data/w.nrrd".into()));
    assert!(!h.state().doc.is_dirty());
    let saved = std::fs::read_to_string(sub.join("moved.ron")).unwrap();
    assert!(saved.contains("path: \"../../data/w.nrrd\""), "{saved}");
    // Copy here, open the project in the first folder, paste: the pasted node reads data/w.nrrd.
    h.state_mut().copy(&[1]);
    assert!(h.state_mut().open(&start));
    let before: Vec<u64> = h.state().doc.net.nodes().map(|n| n.id).collect();
    h.state_mut().paste();
    let pasted = h
        .state()
        .doc
        .net
        .nodes()
        .map(|n| n.id)
        .find(|id| !before.contains(id))
        .unwrap();
    assert_eq!(path(&h, pasted), Some("data/w.nrrd".into()));
}

/// An ortho slice's position and an isovalue, unbounded numbers, get a slider over what the
/// data allow (the slice's extent, the field's values) from the node's last info; dragging
/// an unbounded value had crawled near 0 and raced far from it.
#[test]
fn a_slice_position_slides_over_the_fields_extent() {
    let Some(mut h) = harness("range-hint", None) else {
        return;
    };
    settle(&mut h);
    let axial = select(&mut h, |n| n.name == "axial");
    let sliders: Vec<(f64, f64)> = h
        .query_all(egui_kittest::kittest::by().role(Role::Slider))
        .filter_map(|n| {
            let d = egui_kittest::kittest::NodeT::accesskit_node(&n)
                .data()
                .clone();
            Some((d.min_numeric_value()?, d.max_numeric_value()?))
        })
        .collect();
    assert!(sliders.contains(&(-1.0, 1.0)), "{sliders:?}");
    // Dragging the slider end to end sweeps the field: the position reaches its far side.
    let pos = |h: &Harness<'_, EditorApp>| {
        h.state().doc.net.node(axial).unwrap().params.to_json()["position"]
            .as_f64()
            .unwrap()
    };
    let r = h
        .query_all(egui_kittest::kittest::by().role(Role::Slider))
        .find(|n| {
            egui_kittest::kittest::NodeT::accesskit_node(n)
                .data()
                .max_numeric_value()
                == Some(1.0)
        })
        .map(|n| n.rect())
        .unwrap();
    h.drag_at(r.center());
    h.step();
    for i in 1..=20 {
        h.hover_at(r.center() + egui::vec2(i as f32 * 20.0, 0.0));
        h.step();
    }
    h.drop_at(r.center() + egui::vec2(400.0, 0.0));
    h.step();
    settle(&mut h);
    assert!((pos(&h) - 1.0).abs() < 1e-9, "position {}", pos(&h));
}

/// An error in the status bar (a refused link) is cleared by the next edit that succeeds.
#[test]
fn an_old_error_goes_with_the_next_successful_edit() {
    let Some(mut h) = harness("stale-error", None) else {
        return;
    };
    settle(&mut h);
    let v = viewer_id(h.state());
    // The viewer's image into the field's input: types differ, refused.
    let bad = voxflow::graph::Link {
        from: (v, "image".into()),
        to: (3, "field".into()),
    };
    assert!(h.state_mut().connect(bad).is_err());
    h.step();
    assert!(h.state().message.as_ref().is_some_and(|m| m.error));
    assert!(h
        .state_mut()
        .add_node("filter.smooth", Some([0.0, 0.0]))
        .is_some());
    h.step();
    assert!(
        !h.state().message.as_ref().is_some_and(|m| m.error),
        "{:?}",
        h.state().message.as_ref().map(|m| m.text.clone())
    );
}

/// `row.ron` in `dir`: `n` small analytic fields in a row, 260 apart, at height `y`.
fn row_project(dir: &Path, n: u64, y: f64) -> PathBuf {
    let nodes: String = (1..=n)
        .map(|i| {
            format!(
                "Node(id: {i}, name: \"f{i}\", type_id: \"source.analytic\", type_version: 1, \
                 pos: ({}, {y}), params: (dims: (8, 8, 8))),\n",
                (i - 1) * 260
            )
        })
        .collect();
    let path = dir.join("row.ron");
    std::fs::write(
        &path,
        format!("Project(format_version: 1, nodes: [{nodes}], links: [])"),
    )
    .unwrap();
    path
}

/// A node added with nothing selected lands in view, clear of the others (it had gone below
/// the last node, out of sight on a wide network).
#[test]
fn a_node_added_with_nothing_selected_lands_in_view() {
    let dir = temp_dir("gui-place");
    let path = row_project(&dir, 6, 0.0);
    let Some(mut h) = harness("place", Some(&path)) else {
        return;
    };
    settle(&mut h);
    h.state_mut().selected = None;
    h.step();
    let [x0, y0, x1, y1] = h.state().visible_graph_area().expect("the graph was shown");
    for k in 0..3 {
        let id = h.state_mut().add_node("slice.ortho", None).unwrap();
        h.state_mut().selected = None;
        h.step();
        let p = h.state().doc.net.node(id).unwrap().pos;
        assert!(
            p[0] >= x0 && p[0] + 160.0 <= x1 && p[1] >= y0 && p[1] + 90.0 <= y1,
            "new node {k} at {p:?}, view {:?}",
            [x0, y0, x1, y1]
        );
        for n in h.state().doc.net.nodes().filter(|n| n.id != id) {
            let d = [(n.pos[0] - p[0]).abs(), (n.pos[1] - p[1]).abs()];
            assert!(d[0] >= 200.0 || d[1] >= 90.0, "{p:?} overlaps {:?}", n.pos);
        }
    }
}

/// A save does not silently overwrite what another program changed in the project file since
/// it was opened (a hand edit, a `git pull`): it asks, and Cancel keeps the file, Overwrite
/// writes, Reload reads the file's version.
#[test]
fn a_save_asks_before_overwriting_a_file_changed_on_disk() {
    let dir = temp_dir("gui-disk");
    let path = dir.join("p.ron");
    let text = "Project(format_version: 1, nodes: [Node(id: 1, name: \"field\", \
        type_id: \"source.analytic\", type_version: 1, pos: (0, 0), params: (dims: (6, 6, 6)))], \
        links: [])\n";
    std::fs::write(&path, text).unwrap();
    let Some(mut h) = harness("disk", Some(&path)) else {
        return;
    };
    settle(&mut h);
    // Unchanged on disk: a save writes at once.
    h.state_mut().save();
    h.step();
    assert!(h.state().overwrite_confirm.is_none());
    let edited = format!(
        "// tuned by hand\n{}",
        std::fs::read_to_string(&path).unwrap()
    );
    std::fs::write(&path, &edited).unwrap();
    h.state_mut().save();
    h.step();
    h.step();
    h.get_by_label("The file changed on disk");
    click(&mut h, "Cancel");
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        edited,
        "cancel keeps the file"
    );
    h.state_mut().save();
    h.step();
    h.step();
    click(&mut h, "Reload from disk");
    settle(&mut h);
    assert!(h.state().overwrite_confirm.is_none());
    // Reloaded: what is on disk is what the editor has; a save now writes without asking.
    h.state_mut().save();
    h.step();
    assert!(h.state().overwrite_confirm.is_none());
    std::fs::write(&path, &edited).unwrap();
    h.state_mut().save();
    h.step();
    h.step();
    click(&mut h, "Overwrite");
    let saved = std::fs::read_to_string(&path).unwrap();
    assert!(
        !saved.contains("tuned by hand") && saved.contains("source.analytic"),
        "{saved}"
    );
    // File › New with unsaved work, Save, and the file changed on disk: once the overwrite
    // is confirmed and saved, the New goes on (it had been dropped).
    let id = h.state().doc.net.nodes().next().map(|n| n.id).unwrap();
    assert!(h.state_mut().apply(
        voxflow::gui::commands::Edit::Rename {
            id,
            before: "field".into(),
            after: "renamed".into()
        },
        None
    ));
    std::fs::write(&path, &edited).unwrap();
    click(&mut h, "File");
    click(&mut h, "New");
    click(&mut h, "Save");
    h.get_by_label("The file changed on disk");
    click(&mut h, "Overwrite");
    let saved = std::fs::read_to_string(&path).unwrap();
    assert!(saved.contains("\"renamed\""), "{saved}");
    assert!(h.state().doc.path.is_none(), "the New went on");
    assert_eq!(h.state().doc.net.nodes().count(), 0);
}

/// An input's connect picker lists what can be linked: not the link it has, and the nodes
/// fed by this one greyed out (a link from them makes a cycle; both had been listed, and
/// picking them gave an error or a duplicate). Menus act on the node they show: a
/// right-click selects, and Edit's items are greyed out when they have nothing to act on.
#[test]
fn the_connect_picker_leaves_out_existing_links_and_greys_out_cycles() {
    let dir = temp_dir("gui-picker");
    let path = dir.join("p.ron");
    let text = "Project(format_version: 1, nodes: [\
        Node(id: 1, name: \"field\", type_id: \"source.analytic\", type_version: 1, pos: (0, 150), params: (dims: (6, 6, 6))),\
        Node(id: 2, name: \"iso\", type_id: \"surface.isosurface\", type_version: 1, pos: (200, 150), params: ()),\
        Node(id: 3, name: \"smooth\", type_id: \"surface.smooth\", type_version: 1, pos: (400, 150), params: ()),\
        Node(id: 4, name: \"simp\", type_id: \"surface.simplify\", type_version: 1, pos: (600, 150), params: ())],\
        links: [Link(from: (1, \"field\"), to: (2, \"field\")), Link(from: (2, \"mesh\"), to: (3, \"mesh\")),\
        Link(from: (3, \"mesh\"), to: (4, \"mesh\"))])\n";
    std::fs::write(&path, text).unwrap();
    let Some(mut h) = harness("picker", Some(&path)) else {
        return;
    };
    settle(&mut h);
    assert!(h.state().load_error.is_none(), "{:?}", h.state().load_error);
    // Nothing copied yet, nothing selected: Edit's Paste, Copy and Delete are greyed out.
    click(&mut h, "Edit");
    for item in ["Paste", "Copy", "Delete"] {
        let n = h.get_by_label(item);
        assert!(
            egui_kittest::kittest::NodeT::accesskit_node(&n).is_disabled(),
            "{item} is disabled"
        );
    }
    h.key_press(egui::Key::Escape);
    idle(&mut h);
    select(&mut h, |n| n.id == 3);
    click_combo(&mut h, "connect mesh");
    assert!(
        h.query_by_label("iso.mesh").is_none(),
        "the existing link is not offered again"
    );
    let simp = h.get_by_label("simp.mesh");
    assert!(
        egui_kittest::kittest::NodeT::accesskit_node(&simp).is_disabled(),
        "a cycle is greyed out"
    );
    let field = h.get_by_label("field.field (Field)");
    assert!(!egui_kittest::kittest::NodeT::accesskit_node(&field).is_disabled());
    // Clicking the greyed-out entry links nothing.
    click(&mut h, "simp.mesh");
    assert_eq!(h.state().doc.net.links().count(), 3);
    h.key_press(egui::Key::Escape);
    idle(&mut h);
    // A right-click on a node selects it as well as opening its menu (the menu had acted on
    // a node the inspector did not show).
    let r = h.state().node_screen_rect(4).expect("node 4 drawn");
    let at = r.center_top() + egui::vec2(0.0, 12.0);
    h.event(egui::Event::PointerMoved(at));
    for pressed in [true, false] {
        h.event(egui::Event::PointerButton {
            pos: at,
            button: egui::PointerButton::Secondary,
            pressed,
            modifiers: egui::Modifiers::default(),
        });
        h.step();
    }
    h.step();
    assert_eq!(h.state().selected, Some(4));
    assert!(
        h.query_all_by_label("Delete node").next().is_some(),
        "its menu is open"
    );
}

/// An isovalue outside the values of its field (a default 0.5 on 0–255 data gives no surface)
/// is pointed out under the param, with a button that sets it to the middle of the data.
#[test]
fn an_isovalue_outside_the_data_is_pointed_out_with_a_way_back() {
    let dir = temp_dir("gui-outside");
    let path = dir.join("p.ron");
    let text = "Project(format_version: 1, nodes: [\
        Node(id: 1, name: \"field\", type_id: \"source.analytic\", type_version: 1, pos: (0, 150), params: (dims: (12, 12, 12))),\
        Node(id: 2, name: \"iso\", type_id: \"surface.isosurface\", type_version: 1, pos: (200, 150), params: (isovalue: 50.0)),\
        Node(id: 3, name: \"view\", type_id: \"view.viewer\", type_version: 1, pos: (400, 150), params: (size: (64, 64)))],\
        links: [Link(from: (1, \"field\"), to: (2, \"field\")), Link(from: (2, \"surface\"), to: (3, \"scene\"))])\n";
    std::fs::write(&path, text).unwrap();
    let Some(mut h) = harness("outside", Some(&path)) else {
        return;
    };
    settle(&mut h);
    select(&mut h, |n| n.id == 2);
    settle(&mut h);
    let range = h.state().last_infos[&2]["value_range"].clone();
    let (lo, hi) = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
    assert!(hi < 50.0, "{range}");
    h.get_by_label_contains("is outside the data");
    // Below the params, which may be scrolled out of the inspector.
    h.get_by_label("to the middle").scroll_to_me();
    h.step();
    h.step();
    click(&mut h, "to the middle");
    settle(&mut h);
    let j = h.state().doc.net.node(2).unwrap().params.to_json();
    let iso = j["isovalue"].as_f64().unwrap();
    // Near the middle, in few digits (a saved project reads it).
    assert!(
        (iso - 0.5 * (lo + hi)).abs() <= 1e-3 * (hi - lo),
        "{iso} vs [{lo}, {hi}]"
    );
    assert!(iso.to_string().len() <= 6, "{iso}");
    assert!(h.query_by_label_contains("is outside the data").is_none());
}

/// Lengths read in the data's unit when its loader says it: "µm" rather than "world units"
/// (the field carries its unit; the inspector had said "world units" for every file).
#[test]
fn lengths_read_in_the_unit_the_file_gives() {
    let dir = temp_dir("gui-units");
    let vol = dir.join("cells.nrrd");
    let mut b = b"NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4 4\nspacings: 0.5 0.5 0.5\n\
        space units: \"um\" \"um\" \"um\"\nencoding: raw\nendian: little\n\n"
        .to_vec();
    for i in 0..64u32 {
        b.extend_from_slice(&(i as f32).to_le_bytes());
    }
    std::fs::write(&vol, b).unwrap();
    let path = dir.join("p.ron");
    let text = format!(
        "Project(format_version: 1, nodes: [\
        Node(id: 1, name: \"load\", type_id: \"io.load\", type_version: 1, pos: (0, 150), params: (path: {vol:?})),\
        Node(id: 2, name: \"cut\", type_id: \"slice.ortho\", type_version: 1, pos: (200, 150), params: ()),\
        Node(id: 3, name: \"view\", type_id: \"view.viewer\", type_version: 1, pos: (400, 150), params: (size: (64, 64))),\
        Node(id: 4, name: \"gray\", type_id: \"color.colormap\", type_version: 1, pos: (0, 300), params: ())],\
        links: [Link(from: (1, \"field\"), to: (2, \"field\")), Link(from: (2, \"slice\"), to: (3, \"scene\")),\
        Link(from: (1, \"field\"), to: (4, \"field\")), Link(from: (4, \"colormap\"), to: (2, \"colormap\"))])\n"
    );
    std::fs::write(&path, text).unwrap();
    let Some(mut h) = harness("units", Some(&path)) else {
        return;
    };
    settle(&mut h);
    assert_eq!(
        h.state().last_infos[&1]["unit"],
        "µm",
        "{:?}",
        h.state().last_infos.get(&1)
    );
    select(&mut h, |n| n.id == 2);
    settle(&mut h);
    assert!(h.state().last_infos[&2].contains_key("position_range"));
    // Every label and value of the inspector (a slider's unit is its label, a number box's
    // is in its value: "0.00 µm").
    let shown: Vec<String> = h
        .query_all(egui_kittest::kittest::by())
        .filter_map(|n| {
            let a = egui_kittest::kittest::NodeT::accesskit_node(&n);
            a.value().or(a.label())
        })
        .collect();
    assert!(
        shown.iter().any(|t| t == "µm" || t.ends_with(" µm")),
        "the position is in µm: {shown:?}"
    );
    assert!(
        !shown.iter().any(|t| t.contains("world units")),
        "{shown:?}"
    );
}

/// The slices' new params in the inspector: a `Grid` plane shows its grid axis and index,
/// and `interpolation` is a choice whose `Nearest` applies (and renders).
#[test]
fn a_grid_plane_and_nearest_interpolation_are_edited_in_the_inspector() {
    let Some(mut h) = harness("grid-plane", None) else {
        return;
    };
    settle(&mut h);
    let id = select(&mut h, |n| n.type_id == "slice.oblique");
    assert!(voxflow::gui::testing::set_param(
        h.state_mut(),
        id,
        "plane",
        serde_json::json!({"Grid": {"axis": "K", "index": 12.0}})
    ));
    settle(&mut h);
    h.step();
    // (Labels of a variant's fields are indented.)
    assert!(h.query_by_label_contains("Grid axis").is_some());
    assert!(h.query_by_label_contains("Index").is_some());
    let params = |h: &Harness<'_, EditorApp>| h.state().doc.net.node(id).unwrap().params.to_ron();
    assert!(
        params(&h).contains("Grid(axis: K, index: 12.0)"),
        "{}",
        params(&h)
    );
    assert!(
        params(&h).contains("interpolation: Linear"),
        "{}",
        params(&h)
    );
    click_combo(&mut h, "Linear");
    click(&mut h, "Nearest");
    settle(&mut h);
    assert!(
        params(&h).contains("interpolation: Nearest"),
        "{}",
        params(&h)
    );
    let status = h
        .state()
        .outcome
        .as_ref()
        .and_then(|o| o.statuses.get(&id).cloned());
    assert!(
        matches!(status, Some(voxflow::graph::NodeStatus::Ready)),
        "the grid slice runs: {status:?}"
    );
}

/// review39: a node whose type is misspelled can be made the type it most likely means, its
/// params and links kept, in one undo step; a name two nodes share is said in the inspector
/// and on save.
#[test]
fn a_misspelled_type_is_repaired_and_a_shared_name_is_said() {
    let dir = temp_dir("gui-retype");
    let text = std::fs::read_to_string(repo().join("projects/isosurface.ron"))
        .unwrap()
        .replace("\"surface.isosurface\"", "\"surface.isosurfce\"")
        .replace("dims: (128, 128, 128)", "dims: (24, 24, 24)")
        .replace("size: (512, 512)", "size: (64, 64)");
    let p = dir.join("typo.ron");
    std::fs::write(&p, &text).unwrap();
    let Some(mut h) = harness("retype", Some(&p)) else {
        return;
    };
    settle(&mut h);
    let id = select(&mut h, |n| n.name == "surface");
    assert!(h.query_by_label_contains("isovalue: 0.5").is_some());
    assert!(h
        .query_by_label("Did you mean \"surface.isosurface\"?")
        .is_some());
    click(&mut h, "Make it surface.isosurface");
    settle(&mut h);
    let node = h.state().doc.net.node(id).unwrap().clone();
    assert_eq!(node.type_id, "surface.isosurface");
    assert!(node.placeholder().is_none());
    assert_eq!(node.params.to_json()["isovalue"], 0.5);
    let links = |h: &Harness<'_, EditorApp>| {
        h.state()
            .doc
            .net
            .links()
            .filter(|l| l.from.0 == id || l.to.0 == id)
            .count()
    };
    assert_eq!(links(&h), 2);
    // One undo step back to the placeholder, text and links as they were.
    h.state_mut().undo();
    let back = h.state().doc.net.node(id).unwrap().clone();
    assert_eq!(back.type_id, "surface.isosurfce");
    assert!(back
        .placeholder()
        .is_some_and(|p| p.text.contains("isovalue: 0.5")));
    assert_eq!(links(&h), 2);
    // A shared name: said beside the name, and when saving.
    let axial = select(&mut h, |n| n.name == "axial");
    let rename = voxflow::gui::commands::Edit::Rename {
        id: axial,
        before: "axial".into(),
        after: "colors".into(),
    };
    assert!(h.state_mut().apply(rename, None));
    h.step();
    h.step();
    assert!(h
        .query_by_label_contains("is named \"colors\" too")
        .is_some());
    assert!(h.state_mut().save_as(&dir.join("shared.ron")));
    let m = h.state().message.clone().expect("a message");
    assert!(
        m.text.contains("two nodes are named \"colors\"") && m.error,
        "{}",
        m.text
    );
}

/// review39: a viewer size typed digit by digit (800 passes through 8) had shrunk the viewer
/// panel for good, and the 800×300 image was then drawn at a third of its width.
#[test]
fn a_viewer_size_typed_digit_by_digit_keeps_the_panel_wide() {
    let Some(mut h) = harness("viewer-width", None) else {
        return;
    };
    settle(&mut h);
    let view = select(&mut h, |n| n.type_id == "view.viewer");
    let width = |h: &Harness<'_, EditorApp>| h.state().viewer_rects[&view].width();
    let module = h.state().registry().get("view.viewer").unwrap().clone();
    let size = |h: &mut Harness<'_, EditorApp>, w: u32, ht: u32| {
        let mut p = h.state().doc.net.node(view).unwrap().params.to_json();
        p["size"] = serde_json::json!([w, ht]);
        let params = module.params_from_json(p).unwrap();
        assert!(h.state_mut().set_params(view, params, None));
        for _ in 0..4 {
            h.step();
        }
    };
    size(&mut h, 800, 300);
    settle(&mut h);
    let wide = width(&h);
    size(&mut h, 8, 300);
    size(&mut h, 80, 300);
    size(&mut h, 800, 300);
    settle(&mut h);
    assert!(width(&h) >= wide * 0.98, "{} against {wide}", width(&h));
}

/// review28/39: a wide network opens at a readable scale, its left end (where the data come
/// in) in view; F frames it whole, smaller.
#[test]
fn a_wide_network_opens_readable_and_f_frames_it_whole() {
    let dir = temp_dir("gui-readable");
    let p = row_project(&dir, 14, 40.0);
    let Some(mut h) = harness("readable", Some(&p)) else {
        return;
    };
    settle(&mut h);
    let opened = h.state().graph.visible_area().unwrap();
    assert!(opened[0] <= 0.0, "{opened:?}");
    assert!(opened[2] < 260.0 * 13.0, "it all fits: {opened:?}");
    h.state_mut().graph.request_frame_all();
    h.step();
    h.step();
    let whole = h.state().graph.visible_area().unwrap();
    assert!(
        whole[0] <= 40.0 && whole[2] >= 40.0 + 260.0 * 13.0,
        "{whole:?}"
    );
    assert!(
        (opened[2] - opened[0]) * 1.5 < whole[2] - whole[0],
        "{opened:?} {whole:?}"
    );
}
