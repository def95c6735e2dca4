//! Editor responsiveness, driven headless with egui_kittest (`cargo bench --bench editor`):
//! (1) UI frame times (egui pass + wgpu render of the whole 1600×1000 window) while a 512³
//! isosurface runs on the worker; (2) frames/s of a camera drag in the quickstart with its
//! 512² viewer. Prints both and writes `out/bench-editor/editor.csv`.

use std::time::{Duration, Instant};

use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use voxflow::gui::testing::{median_worst, options, set_param, viewer_id};
use voxflow::gui::EditorApp;
use voxflow::render::RenderContext;

fn harness() -> Harness<'static, EditorApp> {
    let opts = options();
    let setup = voxflow::gui::with_adapter_limits(egui_kittest::wgpu::default_wgpu_setup());
    Harness::builder()
        .with_size([1600.0, 1000.0])
        .wgpu_setup(setup)
        .build_eframe(move |cc| EditorApp::new(cc, opts))
}

/// Steps frames until the worker has evaluated the newest edit and the UI has shown it.
fn settle(h: &mut Harness<'_, EditorApp>) {
    let t0 = Instant::now();
    let mut calm = 0;
    while calm < 3 {
        h.step();
        if h.state().settled() {
            calm += 1;
        } else {
            calm = 0;
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(
            t0.elapsed() < Duration::from_secs(180),
            "the worker did not settle"
        );
    }
}

fn click(h: &mut Harness<'_, EditorApp>, label: &str) {
    h.get_by_label(label).scroll_to_me();
    h.step();
    h.get_by_label(label).click();
    h.step();
    h.step();
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` runs benches as tests: skip then.
    if !std::env::args().any(|a| a == "--bench") {
        println!("editor bench: run with `cargo bench --bench editor`");
        return;
    }
    if let Err(e) = RenderContext::headless() {
        println!("editor bench not run: no GPU adapter ({e})");
        return;
    }
    let mut h = harness();
    h.set_render_every_step(true);
    settle(&mut h);

    // (2) camera drag in the quickstart at 512².
    let v = viewer_id(h.state());
    let c = h.state().viewer_rects[&v].center();
    let renders0 = h.state().viewers.renders;
    let mut drag = vec![];
    h.drag_at(c);
    h.step();
    let t_all = Instant::now();
    for i in 1..=120 {
        h.hover_at(c + egui::vec2((i % 60) as f32 * 2.0, 0.0));
        let t = Instant::now();
        h.step();
        drag.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let fps = 120.0 / t_all.elapsed().as_secs_f64();
    h.drop_at(c);
    h.step();
    let renders = h.state().viewers.renders - renders0;
    let (dm, dw) = median_worst(&mut drag);

    // (1) a 512³ isosurface on the worker.
    click(&mut h, "File");
    click(&mut h, "New");
    click(&mut h, "Analytic field");
    assert!(set_param(
        h.state_mut(),
        1,
        "dims",
        serde_json::json!([512, 512, 512])
    ));
    click(&mut h, "Isosurface");
    click(&mut h, "Viewer");
    let mut frames = vec![];
    let t0 = Instant::now();
    // Frames while the worker is busy (the UI never waits for it).
    loop {
        let t = Instant::now();
        h.step();
        frames.push(t.elapsed().as_secs_f64() * 1e3);
        if h.state().settled() || t0.elapsed() > Duration::from_secs(600) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let eval_s = t0.elapsed().as_secs_f64();
    let n = frames.len();
    let (fm, fw) = median_worst(&mut frames);
    let status = format!("{:?}", h.state().status(2));
    let adapter = h.state().render_context().unwrap().describe();
    println!("adapter: {adapter}");
    println!(
        "isosurface 512³ on the worker: {eval_s:.1} s, {n} UI frames meanwhile: median {fm:.1} ms, worst {fw:.1} ms (status {status})"
    );
    println!(
        "camera drag, quickstart 512² viewer: {fps:.1} frames/s over 120 frames ({renders} renders), frame median {dm:.1} ms, worst {dw:.1} ms"
    );
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("out/bench-editor");
    let _ = std::fs::create_dir_all(&out);
    let csv = format!(
        "case,frames,median_ms,worst_ms,fps,adapter\nui_during_iso512,{n},{fm:.3},{fw:.3},,{adapter}\ncamera_drag_512,120,{dm:.3},{dw:.3},{fps:.2},{adapter}\n"
    );
    let _ = std::fs::write(out.join("editor.csv"), csv);
}
