//! Shared helpers: the GPU policy and image comparison against the CPU reference.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use voxflow::data::{diff_images, Image, ImageDiff};
use voxflow::graph::{GpuProvider, Registry};
use voxflow::render::RenderContext;

/// `VOXFLOW_EXPECT_NO_GPU=1` declares that this environment has no adapter; only then may a
/// GPU test end early (and it says so). Otherwise a missing adapter fails the test.
pub fn no_gpu_expected() -> bool {
    std::env::var("VOXFLOW_EXPECT_NO_GPU").is_ok_and(|v| v == "1")
}

/// The shared headless context, or `None` when the environment says no GPU is expected.
/// Panics (fails the test) when an adapter is expected but missing.
pub fn gpu() -> Option<Arc<RenderContext>> {
    static CTX: OnceLock<Result<Arc<RenderContext>, String>> = OnceLock::new();
    match CTX.get_or_init(|| RenderContext::headless().map(Arc::new)) {
        Ok(c) => Some(c.clone()),
        Err(e) if no_gpu_expected() => {
            eprintln!("GPU test not run: VOXFLOW_EXPECT_NO_GPU=1 and {e}");
            None
        }
        Err(e) => panic!("no GPU adapter, and VOXFLOW_EXPECT_NO_GPU is not set: {e}"),
    }
}

/// A provider with a device of its own, for tests that assert on GPU upload counters
/// (the shared device's counters move with every test running in parallel).
pub fn fresh_provider() -> Option<GpuProvider> {
    gpu()?;
    Some(GpuProvider::with_context(Arc::new(
        RenderContext::headless().expect("second device on the same adapter"),
    )))
}

/// A provider handing out the shared context (so tests create one device only).
pub fn provider() -> Option<GpuProvider> {
    gpu().map(GpuProvider::with_context)
}

pub fn registry() -> Arc<Registry> {
    Arc::new(Registry::builtin())
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("voxflow-it-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create temp dir");
    d
}

/// GPU vs CPU reference tolerance. Inside a surface the two differ by f32 vs f64 rounding,
/// which moves a channel by at most 1/255 except where a colour-map stop is crossed exactly;
/// along silhouettes and slice intersections the rasteriser's coverage rule decides a pixel
/// differently from the reference's exact ray test. So: no more than 0.5 % of pixels may
/// differ by more than 8/255, and the mean absolute difference stays under 0.5/255.
/// (Measured on lavapipe: ≤ 0.004 % of pixels differ at all, mean ≤ 0.0003/255.)
/// Node 1 of a project: two Gaussian blobs (σ 0.2 and 0.12, apart along x) sampled `n³` on
/// [−1, 1]³ by `source.analytic`; at level 0.5 they give two closed surfaces.
pub fn two_blobs_node(n: usize) -> String {
    format!(
        r#"Node(id: 1, name: "blobs", type_id: "source.analytic", type_version: 1, pos: (0, 0),
             params: (shape: Gaussians([
                 (centre: (-0.4, 0.0, 0.0), sigma: 0.2, amplitude: 1.0),
                 (centre: (0.5, 0.1, 0.0), sigma: 0.12, amplitude: 1.0),
             ]), dims: ({n}, {n}, {n}), bounds: ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)))),"#
    )
}

pub const TOL_CHANNEL: u8 = 8;
pub const TOL_FRAC: f64 = 0.005;
pub const TOL_MEAN: f64 = 0.5;

pub fn assert_close(
    gpu: &Image,
    reference: &Image,
    what: &str,
    out: &std::path::Path,
) -> ImageDiff {
    let d = diff_images(gpu, reference, TOL_CHANNEL).expect("same size");
    if d.frac_over > TOL_FRAC || d.mean > TOL_MEAN {
        let _ = gpu.save_png(&out.join(format!("{what}-gpu.png")));
        let _ = reference.save_png(&out.join(format!("{what}-ref.png")));
        panic!(
            "{what}: GPU image differs from the CPU reference: {:.3} % of pixels over {TOL_CHANNEL}/255, mean {:.3}/255, max {} (images in {})",
            d.frac_over * 100.0,
            d.mean,
            d.max,
            out.display()
        );
    }
    d
}

/// Runs `text` headless into a fresh temp dir; returns the dir and its report.json.
pub fn run_text(text: &str, name: &str) -> (std::path::PathBuf, serde_json::Value) {
    let path = repo().join(format!("{name}.ron"));
    let mut net = voxflow::project::load_str(text, &format!("{name}.ron"), registry())
        .unwrap_or_else(|e| panic!("{e}"));
    let out = temp_dir(name);
    let mut eval = voxflow::graph::Evaluator::default();
    voxflow::cli::run_project(&mut net, &path, &out, None, &mut eval)
        .unwrap_or_else(|e| panic!("{e}"));
    let report = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    (out, report)
}

/// The `info` of node `name` in a report.
pub fn info<'a>(report: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    let node = report["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["name"] == name)
        .unwrap_or_else(|| panic!("no node {name}"));
    &node["info"]
}
