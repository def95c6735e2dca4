//! The `voxflow` binary as a user runs it: exit codes, messages, files written.

use std::process::Command;

use crate::common::*;

fn voxflow(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_voxflow"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("run voxflow");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn check_accepts_every_project() {
    for p in ["projects/quickstart.ron", "projects/height_field.ron"] {
        let (code, stdout, stderr) = voxflow(&["check", p]);
        assert_eq!(code, 0, "{p}: {stderr}");
        assert!(stdout.contains("ok"), "{stdout}");
    }
}

#[test]
fn check_reports_broken_files_with_line_and_column_and_never_panics() {
    let dir = temp_dir("cli-broken");
    let good = std::fs::read_to_string(repo().join("projects/quickstart.ron")).unwrap();
    let cases = [
        (
            "syntax",
            good.replace("(axis: Z, position: 0.0)", "(axis: Z position: 0.0)"),
        ),
        (
            "unknown-type",
            good.replace("\"slice.oblique\"", "\"slice.obliq\""),
        ),
        (
            "unknown-param",
            good.replace("(axis: Z, position: 0.0)", "(axis: Z, pos: 0.0)"),
        ),
        (
            "out-of-range",
            good.replace("size: (512, 512)", "size: (0, 512)"),
        ),
        (
            "unknown-port",
            good.replace("to: (7, \"scene\")", "to: (7, \"scenery\")"),
        ),
        (
            "type-mismatch",
            good.replace(
                "Link(from: (2, \"colormap\"), to: (3, \"colormap\"))",
                "Link(from: (3, \"slice\"), to: (2, \"field\"))",
            ),
        ),
        ("truncated", good[..good.len() / 3].to_string()),
        ("empty", String::new()),
        ("binary", "\u{0}\u{1}\u{2}garbage".to_string()),
    ];
    for (name, text) in cases {
        let path = dir.join(format!("{name}.ron"));
        std::fs::write(&path, &text).unwrap();
        let p = path.to_string_lossy().to_string();
        let (code, _, stderr) = voxflow(&["check", &p]);
        assert_eq!(code, 2, "{name}: exit code, stderr: {stderr}");
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        let prefix = format!("error: {p}:");
        assert!(
            stderr.contains(&prefix),
            "{name}: no file:line:col in {stderr}"
        );
        let rest = &stderr[stderr.find(&prefix).unwrap() + prefix.len()..];
        let mut parts = rest.splitn(3, ':');
        let line: usize = parts
            .next()
            .unwrap()
            .parse()
            .unwrap_or_else(|_| panic!("{name}: {stderr}"));
        let col: usize = parts
            .next()
            .unwrap()
            .parse()
            .unwrap_or_else(|_| panic!("{name}: {stderr}"));
        assert!(line >= 1 && col >= 1, "{name}: {stderr}");
    }
    let (code, _, stderr) = voxflow(&["check", "no/such/file.ron"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("cannot read"), "{stderr}");
}

#[test]
fn run_with_orbit_renders_frames_and_runs_upstream_once() {
    if gpu().is_none() {
        return;
    }
    let out = temp_dir("cli-orbit");
    let o = out.to_string_lossy().to_string();
    let (code, stdout, stderr) = voxflow(&[
        "run",
        "projects/quickstart.ron",
        "--out",
        &o,
        "--orbit",
        "4",
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    for i in 0..4 {
        assert!(out.join(format!("view-{i:03}.png")).is_file(), "frame {i}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let nodes = report["nodes"].as_array().unwrap();
    let get = |name: &str| nodes.iter().find(|n| n["name"] == name).unwrap().clone();
    assert_eq!(get("field")["runs"], 1);
    assert_eq!(get("field")["cache_hits"], 3);
    assert_eq!(get("axial")["runs"], 1);
    assert_eq!(get("view")["runs"], 4);
    assert_eq!(report["gpu"]["volume_uploads"], 1);
    // Frames differ: the camera moved.
    let a = std::fs::read(out.join("view-000.png")).unwrap();
    let b = std::fs::read(out.join("view-001.png")).unwrap();
    assert_ne!(a, b);
}

#[test]
fn run_writes_one_png_per_viewer_and_a_report() {
    if gpu().is_none() {
        return;
    }
    let out = temp_dir("cli-run");
    let o = out.to_string_lossy().to_string();
    let (code, stdout, stderr) = voxflow(&["run", "projects/height_field.ron", "--out", &o]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let img = voxflow::data::Image::load_png(&out.join("view.png")).unwrap();
    assert_eq!((img.width, img.height), (512, 400));
    assert!(out.join("report.json").is_file());
}

#[test]
fn modules_lists_every_type_with_ports_and_params() {
    let (code, stdout, _) = voxflow(&["modules"]);
    assert_eq!(code, 0);
    for t in voxflow::graph::Registry::builtin().type_ids() {
        assert!(stdout.contains(t), "{t} missing");
    }
    assert!(stdout.contains("in  field"));
    let (code, json, _) = voxflow(&["modules", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert!(v
        .as_array()
        .unwrap()
        .iter()
        .any(|m| m["type_id"] == "view.viewer" && m["sink"] == true));
}
