//! Every `projects/*.ron` runs headless; each viewer's image is compared with the CPU
//! reference renderer on the same scene (tolerances in `common`).

use std::sync::Arc;

use voxflow::graph::{Evaluator, Value};
use voxflow::modules::view::viewer::ViewerParams;
use voxflow::render::render_reference;

use crate::common::*;

fn project_files() -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(repo().join("projects"))
        .expect("projects/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_project_matches_the_cpu_reference() {
    let Some(gpu) = provider() else { return };
    let files = project_files();
    assert!(
        files.len() >= 2,
        "expected the quickstart and height-field projects"
    );
    let mut ran = 0;
    for path in files {
        let stem = path.file_stem().unwrap().to_string_lossy().to_string();
        let mut net = voxflow::project::load(&path, registry()).unwrap_or_else(|e| panic!("{e}"));
        if !data_present(&net, &path) {
            continue;
        }
        let out = temp_dir(&format!("proj-{stem}"));
        let mut eval = Evaluator::new(gpu.clone_provider());
        let report = voxflow::cli::run_project(&mut net, &path, &out, None, &mut eval)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(!report.images.is_empty(), "{stem}: no image written");
        ran += 1;
        for sink in net.sinks() {
            let node = net.node(sink).unwrap();
            let Some(vp) = node.params_as::<ViewerParams>() else {
                continue;
            };
            let Some(Value::Image(img)) = eval.output(sink, "image") else {
                panic!("{stem}: viewer {} has no image", node.name)
            };
            let scene: Vec<_> = net
                .links_into(sink, "scene")
                .filter_map(|l| match eval.output(l.from.0, &l.from.1) {
                    Some(Value::Scene(s)) => Some(Arc::clone(s)),
                    _ => None,
                })
                .collect();
            assert!(!scene.is_empty());
            let reference =
                render_reference(&scene, &vp.camera, vp.size.0, vp.size.1, vp.background);
            let d = assert_close(img, &reference, &format!("{stem}-{}", node.name), &out);
            let any = voxflow::data::diff_images(img, &reference, 0).unwrap();
            eprintln!(
                "{stem}/{}: {:.3} % pixels over {TOL_CHANNEL}/255, {:.3} % differ at all, max {}, mean {:.4}/255",
                node.name,
                d.frac_over * 100.0,
                any.frac_over * 100.0,
                d.max,
                d.mean
            );
            let _ = reference.save_png(&out.join(format!("{}-ref.png", node.name)));
            // The picture is not empty: most of it is not background.
            let bg = reference.pixels[0];
            let covered = img.pixels.iter().filter(|p| **p != bg).count();
            assert!(
                covered * 10 > img.pixels.len(),
                "{stem}: image is almost all background"
            );
        }
    }
    assert!(ran >= 2);
}

#[test]
fn every_project_survives_load_save_load() {
    for path in project_files() {
        let net = voxflow::project::load(&path, registry()).unwrap_or_else(|e| panic!("{e}"));
        let text = voxflow::project::to_string(&net);
        let again = voxflow::project::load_str(&text, "saved.ron", registry())
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            voxflow::project::to_string(&again),
            text,
            "{}",
            path.display()
        );
    }
}

/// Whether every file an `io.load` node reads exists. Projects on the real volumes of
/// ../shared/data (not in the repository) are skipped with a message when the data is absent
/// and `VOXFLOW_DATA` is unset; when `VOXFLOW_DATA` is set (as in CI) they must run.
fn data_present(net: &voxflow::graph::Network, project: &std::path::Path) -> bool {
    let dir = project.parent().unwrap();
    for n in net.nodes() {
        if let Some(p) = n.params_as::<voxflow::modules::io::node::LoadParams>() {
            let file = dir.join(&p.path);
            if !file.exists() {
                if std::env::var_os("VOXFLOW_DATA").is_some() {
                    panic!(
                        "{}: {} is missing although VOXFLOW_DATA is set",
                        project.display(),
                        file.display()
                    );
                }
                eprintln!(
                    "skipped {}: {} not found (set VOXFLOW_DATA and provide ../shared/data to run it)",
                    project.display(),
                    file.display()
                );
                return false;
            }
        }
    }
    true
}

/// Gives each test its own provider over the one shared device.
trait CloneProvider {
    fn clone_provider(&self) -> voxflow::graph::GpuProvider;
}
impl CloneProvider for voxflow::graph::GpuProvider {
    fn clone_provider(&self) -> voxflow::graph::GpuProvider {
        match self.created() {
            Some(c) => voxflow::graph::GpuProvider::with_context(c),
            None => voxflow::graph::GpuProvider::default(),
        }
    }
}

#[test]
fn exported_meshes_are_watertight_and_oriented() {
    use voxflow::modules::surface::topology;
    if gpu().is_none() {
        return;
    }
    let path = repo().join("projects/mesh_export.ron");
    let mut net = voxflow::project::load(&path, registry()).unwrap();
    let out = temp_dir("mesh-export");
    let mut eval = Evaluator::new(provider().unwrap());
    voxflow::cli::run_project(&mut net, &path, &out, None, &mut eval).unwrap();
    // Parse the binary PLY back independently of the writer.
    let bytes = std::fs::read(out.join("torus.ply")).unwrap();
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    let count = |key: &str| -> usize {
        header
            .lines()
            .find(|l| l.starts_with(key))
            .unwrap()
            .rsplit(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let (nv, nf) = (count("element vertex"), count("element face"));
    let floats = header.matches("property float").count();
    let mut m = voxflow::data::Mesh::default();
    let f32_at = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    for i in 0..nv {
        let o = end + i * floats * 4;
        m.positions.push([f32_at(o), f32_at(o + 4), f32_at(o + 8)]);
    }
    let faces = end + nv * floats * 4;
    for t in 0..nf {
        let o = faces + t * 13;
        assert_eq!(bytes[o], 3);
        for k in 0..3 {
            m.indices.push(i32::from_le_bytes(
                bytes[o + 1 + 4 * k..o + 5 + 4 * k].try_into().unwrap(),
            ) as u32);
        }
    }
    assert_eq!(faces + nf * 13, bytes.len());
    let rep = topology::check(&m);
    assert!(rep.is_closed_manifold(), "{rep:?}");
    assert_eq!(rep.euler, 0, "a torus has Euler characteristic 0");
    assert!(topology::signed_volume(&m) > 0.0, "outward orientation");
    // Torus volume 2π²Rr² = 2π²·0.6·0.25² ≈ 0.7402; the mesh is inscribed, within 2 %.
    let v = topology::signed_volume(&m);
    assert!((v - 0.740_220).abs() < 0.02 * 0.740_220, "volume {v}");
    // OBJ and STL describe the same triangles.
    let obj = std::fs::read_to_string(out.join("torus.obj")).unwrap();
    assert_eq!(obj.lines().filter(|l| l.starts_with("f ")).count(), nf);
    let stl = std::fs::read(out.join("torus.stl")).unwrap();
    assert_eq!(
        u32::from_le_bytes(stl[80..84].try_into().unwrap()) as usize,
        nf
    );
    assert_eq!(stl.len(), 84 + 50 * nf);
}
