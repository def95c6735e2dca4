//! The mesh tools after extraction (issue 9 §3) in a network run headless: two Gaussian blobs →
//! isosurface → connectivity (largest) → smooth → simplify → PLY export, with measures before
//! and after; checks the nodes' info in report.json, the measure CSV, and the exported mesh
//! re-read independently of the writer (closed manifold, one component, χ = 2).

use voxflow::modules::surface::topology;

use crate::common::*;

/// The network: the blobs → isosurface (`iso_params`) → connectivity → smooth → simplify →
/// PLY, with measures before and after.
fn project(iso_params: &str) -> String {
    let blobs = two_blobs_node(64);
    format!(
        r#"Project(
    format_version: 1,
    nodes: [
        {blobs}
        Node(id: 2, name: "iso", type_id: "surface.isosurface", type_version: 1, pos: (0, 0),
             params: ({iso_params})),
        Node(id: 3, name: "largest", type_id: "surface.connectivity", type_version: 1, pos: (0, 0),
             params: (keep: Largest)),
        Node(id: 4, name: "smooth", type_id: "surface.smooth", type_version: 1, pos: (0, 0),
             params: ()),
        Node(id: 5, name: "simplify", type_id: "surface.simplify", type_version: 1, pos: (0, 0),
             params: (target: Ratio(0.25))),
        Node(id: 6, name: "ply", type_id: "io.export_mesh", type_version: 1, pos: (0, 0),
             params: (path: "blob.ply")),
        Node(id: 7, name: "measure_raw", type_id: "surface.measure", type_version: 1, pos: (0, 0),
             params: (path: "raw.csv")),
        Node(id: 8, name: "measure", type_id: "surface.measure", type_version: 1, pos: (0, 0),
             params: (path: "final.csv")),
    ],
    links: [
        Link(from: (1, "field"), to: (2, "field")),
        Link(from: (2, "mesh"), to: (3, "mesh")),
        Link(from: (3, "mesh"), to: (4, "mesh")),
        Link(from: (4, "mesh"), to: (5, "mesh")),
        Link(from: (5, "mesh"), to: (6, "mesh")),
        Link(from: (2, "mesh"), to: (7, "mesh")),
        Link(from: (5, "mesh"), to: (8, "mesh")),
    ],
)"#
    )
}

/// Positions and triangles of a binary little-endian PLY with float properties.
fn read_ply(bytes: &[u8]) -> voxflow::data::Mesh {
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("header")
        + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    let count = |key: &str| -> usize {
        let l = header.lines().find(|l| l.starts_with(key)).unwrap();
        l.rsplit(' ').next().unwrap().parse().unwrap()
    };
    let (nv, nf) = (count("element vertex"), count("element face"));
    let floats = header.matches("property float").count();
    let f = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let mut m = voxflow::data::Mesh::default();
    for i in 0..nv {
        let o = end + i * floats * 4;
        m.positions.push([f(o), f(o + 4), f(o + 8)]);
    }
    let faces = end + nv * floats * 4;
    for t in 0..nf {
        let o = faces + t * 13;
        assert_eq!(bytes[o], 3);
        for k in 0..3 {
            let s = o + 1 + 4 * k;
            m.indices
                .push(i32::from_le_bytes(bytes[s..s + 4].try_into().unwrap()) as u32);
        }
    }
    assert_eq!(faces + nf * 13, bytes.len());
    m
}

#[test]
fn mesh_tools_pipeline_reports_and_exports_a_closed_manifold() {
    let (out, report) = run_text(&project("isovalue: 0.5"), "mesh-tools");
    let num = |name: &str, key: &str| {
        info(&report, name)[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{name}.{key} missing: {report}"))
    };
    // Two blobs before connectivity, one after.
    assert_eq!(num("measure_raw", "components"), 2.0);
    assert_eq!(num("largest", "components"), 2.0);
    assert_eq!(num("largest", "kept"), 1.0);
    // Smoothing keeps the volume; simplification reaches its target and stays close.
    assert!(num("smooth", "volume_change").abs() < 0.005);
    let (tin, tout) = (
        num("simplify", "input_triangles"),
        num("simplify", "triangles"),
    );
    assert!(
        tout <= 0.25 * tin + 1.0 && tout >= 0.24 * tin,
        "{tin} → {tout}"
    );
    let h = 2.0 / 63.0;
    let haus = num("simplify", "hausdorff");
    assert!(haus > 0.0 && haus < 0.5 * h, "Hausdorff {haus}");
    assert!(num("simplify", "mean_distance") < haus);
    // The final measure: one closed component, sphere-like.
    assert_eq!(num("measure", "components"), 1.0);
    assert_eq!(num("measure", "closed_components"), 1.0);
    assert_eq!(num("measure", "boundary_edges"), 0.0);
    assert_eq!(num("measure", "non_manifold_edges"), 0.0);
    assert_eq!(num("measure", "euler"), 2.0);
    // The big blob's level set is nearly a sphere of radius σ·√(2 ln 2) ≈ 0.2355 (the small
    // blob's tail adds < 1e-3 to the field there); volume within 3 %.
    let r = 0.2 * (2.0 * std::f64::consts::LN_2).sqrt();
    let v = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let vol = num("measure", "volume");
    assert!((vol - v).abs() < 0.03 * v, "volume {vol} vs {v}");
    // The CSV's total row agrees with the info.
    let csv = std::fs::read_to_string(out.join("final.csv")).unwrap();
    let total = csv.lines().last().unwrap();
    assert!(total.starts_with("total,"), "{csv}");
    let col = |i: usize| -> f64 { total.split(',').nth(i).unwrap().parse().unwrap() };
    assert_eq!(col(1), tout);
    // Area and volume with every digit: the same f64 as in the info (`{:.6}` had cut a
    // micrometre particle in mm to 0.000000).
    assert_eq!((col(4), col(5)), (num("measure", "area"), vol));
    assert_eq!(
        std::fs::read_to_string(out.join("raw.csv"))
            .unwrap()
            .lines()
            .count(),
        4
    );
    // The exported mesh, re-read: closed, manifold, consistently oriented, χ = 2; marching
    // cubes faces toward higher values, inward for a bright blob: negative signed volume.
    let m = read_ply(&std::fs::read(out.join("blob.ply")).unwrap());
    let t = topology::check(&m);
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!((t.components, t.euler, t.triangles), (1, 2, tout as usize));
    let sv = topology::signed_volume(&m);
    assert!(sv < 0.0 && (sv + vol).abs() < 1e-3 * vol, "{sv} vs {vol}");
    assert!((num("measure", "signed_volume") + vol).abs() < 1e-9 * vol);
}

#[test]
fn facing_lower_exports_a_bright_blob_facing_outward() {
    // The same network with the isosurface facing smaller values (VTK's convention): the
    // exported blob is the same closed manifold, wound the other way, positive volume.
    let (out, report) = run_text(&project("isovalue: 0.5, facing: Lower"), "mesh-tools-lower");
    let m = read_ply(&std::fs::read(out.join("blob.ply")).unwrap());
    let t = topology::check(&m);
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!((t.components, t.euler), (1, 2));
    let measure = info(&report, "measure");
    let vol = measure["volume"].as_f64().unwrap();
    let sv = topology::signed_volume(&m);
    assert!(sv > 0.0 && (sv - vol).abs() < 1e-3 * vol, "{sv} vs {vol}");
    assert!((measure["signed_volume"].as_f64().unwrap() - vol).abs() < 1e-9 * vol);
}

#[test]
fn mesh_tool_params_fail_with_the_field_named() {
    let text = project("isovalue: 0.5");
    let bad = text.replace("target: Ratio(0.25)", "target: Ratio(1.5)");
    let e = voxflow::project::load_str(&bad, "bad.ron", registry())
        .err()
        .expect("a ratio above 1 must not load")
        .to_string();
    assert!(e.contains("target") && e.contains("Ratio"), "{e}");
    let bad = text.replace("keep: Largest", "keep: LargestN(0)");
    let e = voxflow::project::load_str(&bad, "bad.ron", registry())
        .err()
        .expect("LargestN(0) must not load")
        .to_string();
    assert!(e.contains("keep") && e.contains("at least 1"), "{e}");
}
