//! Filters in a project: a threshold's mask and measurements against the analytic sphere.

use crate::common::*;

/// A sphere SDF (radius 0.6 on [−1, 1]³, `n`³ samples) → `filter.threshold` with `bounds` →
/// the mask saved as NRRD and its surface at 0.5 measured.
fn project(n: usize, bounds: &str) -> String {
    format!(
        r#"Project(
    format_version: 1,
    nodes: [
        Node(id: 1, name: "sphere", type_id: "source.analytic", type_version: 1, pos: (0, 0),
             params: (shape: Sphere(centre: (0.0, 0.0, 0.0), radius: 0.6), dims: ({n}, {n}, {n}))),
        Node(id: 2, name: "median", type_id: "filter.median", type_version: 1, pos: (0, 0),
             params: ()),
        Node(id: 3, name: "inside", type_id: "filter.threshold", type_version: 1, pos: (0, 0),
             params: ({bounds})),
        Node(id: 4, name: "save", type_id: "io.save_field", type_version: 1, pos: (0, 0),
             params: (path: "mask.nrrd", gzip: false)),
        Node(id: 5, name: "iso", type_id: "surface.isosurface", type_version: 1, pos: (0, 0),
             params: (isovalue: 0.5, facing: Lower)),
        Node(id: 6, name: "measure", type_id: "surface.measure", type_version: 1, pos: (0, 0),
             params: (path: "mask.csv")),
    ],
    links: [
        Link(from: (1, "field"), to: (2, "field")),
        Link(from: (2, "field"), to: (3, "field")),
        Link(from: (3, "field"), to: (4, "field")),
        Link(from: (3, "field"), to: (5, "field")),
        Link(from: (5, "mesh"), to: (6, "mesh")),
    ],
)"#
    )
}

fn node<'a>(report: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    report["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["name"] == name)
        .unwrap_or_else(|| panic!("no node {name}"))
}

#[test]
fn a_thresholded_sphere_measures_its_analytic_volume() {
    let n = 64;
    let (out, report) = run_text(&project(n, "upper: Some(0.0)"), "threshold-sphere");
    assert_eq!(report["status"], "ok", "{report}");
    let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.6f64.powi(3);
    let inside = info(&report, "inside");
    let (voxels, volume) = (
        inside["inside_voxels"].as_f64().unwrap(),
        inside["inside_volume"].as_f64().unwrap(),
    );
    // Counting voxel centres inside a sphere 19 voxels in radius: the count's error is a
    // fraction of the surface voxels (≈ 4500 of 27 000), far under 1 %.
    let h = 2.0 / (n as f64 - 1.0);
    assert!((volume - voxels * h * h * h).abs() < 1e-9 * volume);
    assert!((volume / exact - 1.0).abs() < 0.01, "{volume} vs {exact}");
    assert!(
        (inside["inside_fraction"].as_f64().unwrap() - voxels / (n * n * n) as f64).abs() < 1e-12
    );
    assert_eq!(inside["volume_unit"], "world units³");
    let notes = &node(&report, "inside")["notes"];
    assert!(notes.as_array().is_none_or(|a| a.is_empty()), "{notes}");
    // The mask's surface is closed and encloses about the same volume.
    let m = info(&report, "measure");
    assert_eq!(m["boundary_edges"], 0);
    assert_eq!(m["components"], 1);
    let enclosed = m["volume"].as_f64().unwrap();
    assert!(
        (enclosed / exact - 1.0).abs() < 0.02,
        "{enclosed} vs {exact}"
    );
    // The saved mask is u8, 0 and 1 only, with as many ones as counted.
    let text = std::fs::read(out.join("mask.nrrd")).unwrap();
    let header_end = text.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
    let header = String::from_utf8_lossy(&text[..header_end]);
    assert!(
        header.contains("type: uint8") || header.contains("type: unsigned char"),
        "{header}"
    );
    let data = &text[header_end..];
    assert_eq!(data.len(), n * n * n, "{header}");
    assert!(data.iter().all(|&b| b <= 1));
    assert_eq!(data.iter().filter(|&&b| b == 1).count() as f64, voxels);
}

#[test]
fn a_threshold_that_keeps_nothing_says_so() {
    let (_, report) = run_text(&project(24, "lower: Some(5.0)"), "threshold-empty");
    let inside = node(&report, "inside");
    assert_eq!(inside["info"]["inside_voxels"], 0);
    let notes = inside["notes"].as_array().unwrap();
    assert!(
        notes
            .iter()
            .any(|s| s.as_str().unwrap().starts_with("no voxel is inside [5, ∞]")),
        "{notes:?}"
    );
}
