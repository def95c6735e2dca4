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

/// `check` fails where `run` would without running anything: a required input with no link,
/// an input file that does not exist.
#[test]
fn check_fails_on_a_required_input_left_open_and_a_missing_file() {
    let dir = temp_dir("cli-unrunnable");
    let good = std::fs::read_to_string(repo().join("projects/quickstart.ron")).unwrap();
    let open = good.replace("Link(from: (1, \"field\"), to: (3, \"field\")),", "");
    assert_ne!(open, good);
    let p = dir.join("open.ron");
    std::fs::write(&p, &open).unwrap();
    let (code, _, stderr) = voxflow(&["check", p.to_str().unwrap()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("node 3 \"axial\" (slice.ortho): input `field`")
            && stderr.contains("required"),
        "{stderr}"
    );
    let missing = good.replace(
        "type_id: \"source.analytic\", type_version: 1, pos: (40, 80),\n             params: (shape: MarschnerLobb(fm: 6.0, alpha: 0.25), dims: (96, 96, 96))",
        "type_id: \"io.load\", type_version: 1, pos: (40, 80),\n             params: (path: \"nope.nii.gz\")",
    );
    assert_ne!(missing, good);
    let p = dir.join("missing.ron");
    std::fs::write(&p, &missing).unwrap();
    let (code, _, stderr) = voxflow(&["check", p.to_str().unwrap()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("`nope.nii.gz` does not exist"), "{stderr}");
    // A header that is there but names a data file that is not: check reads the header.
    std::fs::write(
        dir.join("h.nhdr"),
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nendian: little\ndata file: gone.raw\n",
    )
    .unwrap();
    let hdr = missing.replace("nope.nii.gz", "h.nhdr");
    let p2 = dir.join("hdr.ron");
    std::fs::write(&p2, &hdr).unwrap();
    let (code, _, stderr) = voxflow(&["check", p2.to_str().unwrap()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("h.nhdr: line 7: `data file: gone.raw`"),
        "{stderr}"
    );
    // Data the file cannot hold, as run would find it: raw 64³ in 1000 bytes, and a gzip
    // payload of a few bytes claiming 10¹² voxels (the memory cap or the inflate bound).
    // A header that is whole still checks.
    let nrrd = |sizes: &str, enc: &str, body: &[u8]| {
        let mut b =
            format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: {sizes}\nencoding: {enc}\n\n")
                .into_bytes();
        b.extend_from_slice(body);
        b
    };
    for (name, bytes, says) in [
        (
            "short.nrrd",
            nrrd("64 64 64", "raw", &[0; 1000]),
            Some("truncated: expected 64×64×64"),
        ),
        (
            "huge.nrrd",
            nrrd("10000 10000 10000", "gzip", &[0x1f, 0x8b, 8, 0]),
            Some("bytes"),
        ),
        ("whole.nrrd", nrrd("4 4 4", "raw", &[7; 64]), None),
    ] {
        std::fs::write(dir.join(name), bytes).unwrap();
        let text = missing.replace("nope.nii.gz", name);
        let p3 = dir.join(format!("{name}.ron"));
        std::fs::write(&p3, &text).unwrap();
        let (code, _, stderr) = voxflow(&["check", p3.to_str().unwrap()]);
        match says {
            Some(w) => {
                assert_eq!(code, 1, "{name}: {stderr}");
                assert!(
                    stderr.contains(name) && stderr.contains(w),
                    "{name}: {stderr}"
                );
            }
            None => assert_eq!(code, 0, "{name}: {stderr}"),
        }
    }
    // A colour map whose range comes from a field it is not given.
    let fromdata = good.replace("Link(from: (1, \"field\"), to: (2, \"field\")),", "");
    assert_ne!(fromdata, good);
    let q = dir.join("fromdata.ron");
    std::fs::write(&q, &fromdata).unwrap();
    let (code, _, stderr) = voxflow(&["check", q.to_str().unwrap()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("(color.colormap): range is FromData but no field"),
        "{stderr}"
    );
    // `run` fails too, and leads with the node that failed, then the viewer it blocked.
    let out = dir.join("out");
    let (code, _, stderr) = voxflow(&["run", p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1, "{stderr}");
    let first = stderr
        .lines()
        .find(|l| l.starts_with("error:"))
        .unwrap_or_default();
    let (l, c) = voxflow::util::line_col(&missing, missing.find("Node(id: 1,").unwrap());
    assert!(
        first.contains(&format!(
            "missing.ron:{l}:{c}: node 1 \"field\" (io.load) failed:"
        )) && first.contains("nope.nii.gz"),
        "{stderr}"
    );
    // …saying where it looked and how to point elsewhere.
    assert!(
        first.contains("no such file (`path` is \"nope.nii.gz\", relative to the project's folder); `--set field.path=FILE` points a run elsewhere"),
        "{stderr}"
    );
    assert!(stderr.contains("node 7 \"view\": blocked"), "{stderr}");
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
        (
            "cycle",
            "Project(format_version: 1, nodes: [\n  Node(id: 1, name: \"a\", type_id: \"filter.smooth\", type_version: 1, pos: (0, 0), params: ()),\n  Node(id: 2, name: \"b\", type_id: \"filter.smooth\", type_version: 1, pos: (0, 0), params: ()),\n], links: [\n  Link(from: (1, \"field\"), to: (2, \"field\")),\n  Link(from: (2, \"field\"), to: (1, \"field\")),\n])".to_string(),
        ),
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
    // No made-up position in a file that could not be read.
    assert!(stderr.contains("no/such/file.ron: cannot read"), "{stderr}");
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
fn an_unknown_module_type_is_a_warning_for_check_and_run_runs_the_rest() {
    let dir = temp_dir("cli-placeholder");
    let good = std::fs::read_to_string(repo().join("projects/quickstart.ron")).unwrap();
    let text = good.replace("\"slice.oblique\"", "\"slice.obliq\"");
    let path = dir.join("newer.ron");
    std::fs::write(&path, &text).unwrap();
    let p = path.to_string_lossy().to_string();
    let (code, _, stderr) = voxflow(&["check", &p]);
    let (line, col) =
        voxflow::util::line_col(&text, text.find("type_id: \"slice.obliq\"").unwrap());
    assert!(
        stderr.contains(&format!(
            "warning: {p}:{line}:{col}: node 6 \"oblique\" (slice.obliq): unknown module type"
        )),
        "{stderr}"
    );
    // The viewer needs it, so a run cannot render that viewer: `check` fails, at the node.
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains(&format!(
            "error: {p}:{line}:{col}: node 6 \"oblique\" (slice.obliq): unknown module type"
        )) && stderr.contains("the nodes after it cannot"),
        "{stderr}"
    );
    // Read by no node, it may be a viewer or an export itself: an error too.
    let unused = text.replace("Link(from: (6, \"slice\"), to: (7, \"scene\")),", "");
    assert_ne!(unused, text);
    let q = dir.join("unused.ron");
    std::fs::write(&q, &unused).unwrap();
    let (code, _, stderr) = voxflow(&["check", &q.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("no node reads from it"), "{stderr}");
    // `run` says it at the same place as `check` (review37: at the node, not its type_id).
    let (line, col) =
        voxflow::util::line_col(&unused, unused.find("type_id: \"slice.obliq\"").unwrap());
    let at = format!("error: {}:{line}:{col}: node 6", q.display());
    assert!(stderr.contains(&at), "{stderr}");
    let uo = dir.join("unused-out");
    let (code, _, stderr) = voxflow(&["run", &q.to_string_lossy(), "--out", &uo.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains(&format!(
            "{at} \"oblique\" (slice.obliq): unknown module type"
        )),
        "{stderr}"
    );
    // `run` evaluates the rest; the viewer fed by the placeholder reports why it is blocked.
    let out = dir.join("out");
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("(saved by a newer voxflow?)"), "{stderr}");
    // Its failure is located where `check` locates it: at its type_id.
    assert!(
        stderr.contains(&format!(
            "error: {p}:{line}:{col}: node 6 \"oblique\" (slice.obliq) failed: unknown module type"
        )),
        "{stderr}"
    );
    let report = std::fs::read_to_string(out.join("report.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    let node = |id: u64| {
        report["nodes"]
            .as_array()
            .and_then(|a| a.iter().find(|n| n["id"] == id))
            .cloned()
            .unwrap_or_default()
    };
    // The field and the three ortho slices ran; the placeholder did not.
    for id in [1, 3, 4, 5] {
        assert_eq!(node(id)["runs"], 1, "node {id}: {report}");
    }
    assert_eq!(node(6)["runs"], 0, "{report}");
    assert_eq!(node(6)["status"], "failed", "{report}");
    assert!(
        node(6)["error"]
            .as_str()
            .unwrap_or("")
            .contains("unknown module type"),
        "{report}"
    );
    // The viewer draws the slices it has, as the editor does, and says what it left out; the
    // run is still a failure.
    assert_eq!(report["status"], "failed", "{report}");
    assert_eq!(node(7)["status"], "ok", "{report}");
    let notes = node(7)["notes"].to_string();
    assert!(
        notes.contains("drawn without node 6 \\\"oblique\\\""),
        "{notes}"
    );
    assert!(out.join("view.png").is_file(), "{report}");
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

#[test]
fn modules_json_has_param_metadata_for_every_module() {
    let (code, json, stderr) = voxflow(&["modules", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&json).expect("valid JSON");
    let list = v.as_array().expect("a list of modules");
    let ids: Vec<&str> = voxflow::graph::Registry::builtin().type_ids().collect();
    assert_eq!(list.len(), ids.len());
    for m in list {
        let id = m["type_id"].as_str().expect("type_id");
        assert!(ids.contains(&id), "{id}");
        let meta = m["meta"].as_array().expect("meta is a list");
        assert!(!meta.is_empty(), "{id}: empty meta");
        for p in meta {
            let path = p["path"].as_str().expect("path");
            assert!(p["kind"]["kind"].is_string(), "{id} {path}: {p}");
            // The first path element names a field of the default params.
            let field = path.split('.').next().unwrap_or_default();
            assert!(
                m["default_params_json"].get(field).is_some(),
                "{id}: `{path}` is not a field of {}",
                m["default_params_json"]
            );
        }
    }
    // A typed kind as the editor reads it.
    let viewer = list
        .iter()
        .find(|m| m["type_id"] == "view.viewer")
        .expect("viewer");
    let fov = viewer["meta"]
        .as_array()
        .and_then(|a| a.iter().find(|p| p["path"] == "camera.fov_deg"))
        .expect("camera.fov_deg");
    assert_eq!(fov["kind"]["kind"], "number");
    assert_eq!(fov["kind"]["unit"], "°");
}

/// The real volumes' folder, or `None` (with a message) when it is absent and not required.
fn data_dir() -> Option<std::path::PathBuf> {
    match std::env::var_os("VOXFLOW_DATA") {
        Some(d) => Some(std::path::PathBuf::from(d)),
        None => {
            let d = repo().join("../shared/data");
            if d.is_dir() {
                Some(d)
            } else {
                eprintln!("skipped: VOXFLOW_DATA not set and ../shared/data missing");
                None
            }
        }
    }
}

#[test]
fn bench_isosurface_times_a_volume_file_with_thread_counts_side_by_side() {
    let Some(dir) = data_dir() else { return };
    let vol = dir.join("nibabel_anatomical.nii");
    let out = temp_dir("bench-volume");
    let run = |iso: &str| {
        Command::new(env!("CARGO_BIN_EXE_voxflow"))
            .args(["bench", "isosurface", "--out"])
            .arg(&out)
            .env("VOXFLOW_BENCH_FIELDS", "none")
            .env("VOXFLOW_BENCH_VOLUME", &vol)
            .env("VOXFLOW_BENCH_VOLUME_ISO", iso)
            .env("VOXFLOW_BENCH_THREADS", "1,2")
            .env_remove("VOXFLOW_BENCH_SERVE")
            .output()
            .expect("run voxflow")
    };
    let o = run("1000,8401");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let csv = std::fs::read_to_string(out.join("isosurface.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    // Two isovalues × (mc, mc+index) × two thread counts, all named after the file, and the
    // same mesh whatever the thread count or index.
    assert_eq!(rows.len(), 8, "{csv}");
    for iso in ["1000", "8401"] {
        let of_iso: Vec<_> = rows.iter().filter(|r| r[3] == iso).collect();
        assert_eq!(of_iso.len(), 4, "{csv}");
        for r in &of_iso {
            assert_eq!(r[1], "nibabel_anatomical", "{r:?}");
            assert_eq!((r[6], r[7]), (of_iso[0][6], of_iso[0][7]), "{csv}");
            assert!(r[5].parse::<f64>().unwrap() > 0.0, "{r:?}");
        }
        assert!(of_iso[0][6].parse::<usize>().unwrap() > 1000, "{csv}");
    }
    // Isovalues are required with a volume, and must be numbers.
    for bad in ["", "12,abc"] {
        let o = run(bad);
        assert!(!o.status.success());
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("VOXFLOW_BENCH_VOLUME_ISO") && !e.contains("panicked"),
            "{e}"
        );
    }
}

#[test]
fn bench_isosurface_serves_one_extraction_per_line() {
    use std::io::Write;
    let out = temp_dir("bench-serve");
    let mut child = Command::new(env!("CARGO_BIN_EXE_voxflow"))
        .args(["bench", "isosurface", "--out"])
        .arg(&out)
        .env("VOXFLOW_BENCH_SERVE", "1")
        .env("VOXFLOW_BENCH_FIELDS", "sphere")
        .env("VOXFLOW_BENCH_SIZES", "48")
        .env_remove("VOXFLOW_BENCH_VOLUME")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run voxflow");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"0 1\n0 2\n0.2 1\n0 pair\n0.2 two\n0.5 1\n")
        .unwrap();
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines[0], "ready [48, 48, 48]", "{stdout}");
    let answers: Vec<Vec<&str>> = lines[1..].iter().map(|l| l.split(' ').collect()).collect();
    // Four answers (ms, cpu ms, triangles, vertices; the fourth of two one-thread
    // extractions at once), then the bad line stops the server with its line number; the
    // line after it is never answered.
    assert_eq!(answers.len(), 4, "{stdout}");
    assert!(answers.iter().all(|a| a.len() == 4), "{stdout}");
    assert!(answers[0][0].parse::<f64>().unwrap() > 0.0);
    assert_eq!(
        answers[0][2..],
        answers[1][2..],
        "threads change nothing: {stdout}"
    );
    assert_eq!(answers[3][2..], answers[0][2..], "a pair: {stdout}");
    let tris = |a: &Vec<&str>| a[2].parse::<usize>().unwrap();
    // The sphere SDF's isovalue 0.2 is a larger sphere: more triangles.
    assert!(
        tris(&answers[2]) > tris(&answers[0]) && tris(&answers[0]) > 1000,
        "{stdout}"
    );
    assert!(!o.status.success());
    assert!(
        stderr.contains("stdin line 5")
            && stderr.contains("'pair'")
            && !stderr.contains("panicked"),
        "{stderr}"
    );
}

#[test]
fn info_reads_the_real_volumes_as_the_reference_reader_does() {
    let Some(dir) = data_dir() else { return };
    // Values read with nibabel 5.5 (../shared/data/README.md).
    let cases = [
        (
            "mni152_t1_1mm.nii.gz",
            vec![197, 233, 189],
            "uint8",
            [1.0, 1.0, 1.0],
            0.0,
            255.0,
            38.4389,
        ),
        (
            "nibabel_example4d.nii.gz",
            vec![128, 96, 24, 2],
            "int16",
            [2.0, 2.0, 2.2],
            0.0,
            1162.0,
            172.9081,
        ),
        (
            "nibabel_anatomical.nii",
            vec![33, 41, 25],
            "int16",
            [2.0, 2.0, 2.0],
            -610.0,
            30393.0,
            8401.0667,
        ),
    ];
    for (file, dims, ty, spacing, min, max, mean) in cases {
        let p = dir.join(file).to_string_lossy().to_string();
        let (code, stdout, stderr) = voxflow(&["info", "--json", &p]);
        assert_eq!(code, 0, "{file}: {stderr}");
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        let got_dims: Vec<usize> = v["dims"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(got_dims, dims, "{file}");
        assert_eq!(v["type"], ty, "{file}");
        for a in 0..3 {
            assert!(
                (v["spacing"][a].as_f64().unwrap() - spacing[a]).abs() < 1e-5,
                "{file}"
            );
        }
        assert_eq!(v["min"].as_f64().unwrap(), min, "{file}");
        assert_eq!(v["max"].as_f64().unwrap(), max, "{file}");
        assert!(
            (v["mean"].as_f64().unwrap() - mean).abs() < 1e-4,
            "{file}: mean {}",
            v["mean"]
        );
        for key in ["format", "origin"] {
            assert!(!v[key].is_null(), "{file}: {key}");
        }
    }
    let (_, text, _) = voxflow(&["info", &dir.join("mni152_t1_1mm.nii.gz").to_string_lossy()]);
    assert!(
        text.contains("197×233×189") && text.contains("-98 -134 -72"),
        "{text}"
    );
}

#[test]
fn info_on_a_bad_file_fails_cleanly() {
    let dir = temp_dir("info-bad");
    let nii = dir.join("bad.nii");
    std::fs::write(&nii, [0u8; 100]).unwrap();
    let (code, _, stderr) = voxflow(&["info", &nii.to_string_lossy()]);
    assert_ne!(code, 0);
    assert!(
        stderr.contains("bad.nii") && !stderr.contains("panicked"),
        "{stderr}"
    );
    let nrrd = dir.join("lying.nrrd");
    std::fs::write(
        &nrrd,
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\nabc",
    )
    .unwrap();
    let (code, _, stderr) = voxflow(&["info", &nrrd.to_string_lossy()]);
    assert_ne!(code, 0);
    assert!(
        stderr.contains("lying.nrrd") && !stderr.contains("panicked"),
        "{stderr}"
    );
}

#[test]
fn bench_isosurface_quick_writes_csv_and_plot() {
    let out = temp_dir("bench-iso");
    let o = out.to_string_lossy().to_string();
    let (code, _, stderr) = voxflow(&["bench", "isosurface", "--quick", "--out", &o]);
    assert_eq!(code, 0, "{stderr}");
    let csv = std::fs::read_to_string(out.join("isosurface.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let required = [
        "method",
        "field",
        "n",
        "isovalue",
        "threads",
        "ms",
        "triangles",
        "vertices",
        "mean_dist",
        "max_dist",
    ];
    assert_eq!(&header[..10], &required[..]);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    for method in ["mc", "mt"] {
        for field in ["sphere", "torus", "marschner_lobb"] {
            for n in ["64", "128"] {
                let r = rows
                    .iter()
                    .find(|r| r[0] == method && r[1] == field && r[2] == n && r[4] == "1")
                    .unwrap_or_else(|| panic!("no row {method} {field} {n}"));
                let ms: f64 = r[5].parse().unwrap();
                let tris: usize = r[6].parse().unwrap();
                let mean: f64 = r[8].parse().unwrap();
                assert!(ms > 0.0 && tris > 1000 && mean.is_finite(), "{r:?}");
                if field == "sphere" {
                    // O(h²) edge interpolation: well under a hundredth of a voxel here.
                    assert!(mean < 0.01, "{r:?}");
                }
            }
        }
    }
    let png = voxflow::data::Image::load_png(&out.join("isosurface.png")).unwrap();
    assert!(png.width >= 400 && png.height >= 300);
}

#[test]
fn bench_filters_quick_reports_time_and_error() {
    let out = temp_dir("bench-filters");
    let o = out.to_string_lossy().to_string();
    let (code, _, stderr) = voxflow(&["bench", "filters", "--quick", "--out", &o]);
    assert_eq!(code, 0, "{stderr}");
    let csv = std::fs::read_to_string(out.join("filters.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for col in [
        "filter",
        "median_ms",
        "mvoxels_per_s",
        "max_abs_error",
        "rms_error",
        "reference_ms",
    ] {
        assert!(header.contains(&col), "{col} missing from {header:?}");
    }
    let err_col = header.iter().position(|c| *c == "max_abs_error").unwrap();
    let filters: std::collections::BTreeSet<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    for f in [
        "filter.resample",
        "filter.smooth",
        "filter.gradient_magnitude",
        "filter.crop",
        "filter.window",
        "filter.combine",
    ] {
        assert!(filters.contains(f), "{f} missing");
    }
    // The quoted case text may contain commas: read the error column from the end instead.
    let from_end = header.len() - err_col;
    for l in csv.lines().skip(1) {
        let cells: Vec<&str> = l.split(',').collect();
        let e: f64 = cells[cells.len() - from_end]
            .parse()
            .unwrap_or_else(|_| panic!("{l}"));
        assert!(e.is_finite() && e <= 0.5, "error too large in {l}");
    }
    assert!(out.join("filters.png").is_file());
}

/// One project over many files, as a batch script runs it: `--set` picks the input and the
/// output of each run; both outputs hold their own input's voxels.
#[test]
fn run_with_set_runs_one_project_over_two_inputs() {
    use voxflow::data::{ScalarField, Voxels};
    let dir = temp_dir("cli-set");
    let project = dir.join("batch.ron");
    std::fs::write(
        &project,
        "Project(format_version: 1, nodes: [\n\
         Node(id: 1, name: \"input\", type_id: \"io.load\", type_version: 1, params: (path: \"none.nrrd\")),\n\
         Node(id: 2, name: \"save\", type_id: \"io.save_field\", type_version: 1, params: (path: \"out.nrrd\", gzip: true)),\n\
         ], links: [Link(from: (1, \"field\"), to: (2, \"field\"))])\n",
    )
    .unwrap();
    let inputs = [
        ScalarField::new(
            [3, 2, 2],
            [1.0, 2.0, 3.0],
            [0.0; 3],
            Voxels::U8((0..12).collect()),
        )
        .unwrap(),
        ScalarField::new(
            [2, 2, 5],
            [0.5, 0.5, 0.5],
            [1.0, 2.0, 3.0],
            Voxels::I16((0..20).map(|i| i * 100 - 1000).collect()),
        )
        .unwrap(),
    ];
    for (k, f) in inputs.iter().enumerate() {
        voxflow::modules::io::save_nrrd(f, &dir.join(format!("sub-{k}.nrrd")), false).unwrap();
    }
    let p = project.to_string_lossy().to_string();
    // check validates the overrides as project params are validated.
    let (code, _, stderr) = voxflow(&["check", &p, "--set", "input.path=\"sub-0.nrrd\""]);
    assert_eq!(code, 0, "{stderr}");
    for (k, input) in inputs.iter().enumerate() {
        let out = dir.join(format!("out-{k}"));
        let (code, stdout, stderr) = voxflow(&[
            "run",
            &p,
            "--out",
            &out.to_string_lossy(),
            "--set",
            &format!("input.path=\"sub-{k}.nrrd\""),
            "--set",
            &format!("2.path=\"sub-{k}.nii.gz\""),
        ]);
        assert_eq!(code, 0, "{stdout}\n{stderr}");
        let l = voxflow::modules::io::load(
            &out.join(format!("sub-{k}.nii.gz")),
            &voxflow::modules::io::LoadOptions::default(),
        )
        .unwrap();
        assert_eq!(l.field.dims(), input.dims());
        assert_eq!(l.field.spacing(), input.spacing());
        assert_eq!(l.field.origin(), input.origin());
        assert_eq!(l.field.voxels(), input.voxels());
    }
    // Errors name the node, the param and what was expected.
    let bad = [
        (
            "input.pth=\"a\"",
            &["node 1 \"input\" (io.load)", "no param `pth`", "path"][..],
        ),
        ("save.gzip=7", &["node 2 \"save\"", "`gzip`"][..]),
        ("save.path=\"x.png\"", &["param `path`", ".nii.gz"][..]),
        ("nobody.path=\"a\"", &["no node", "1 \"input\""][..]),
        ("input.path", &["NODE.PARAM=VALUE"][..]),
    ];
    for (arg, words) in bad {
        let (code, _, stderr) = voxflow(&["check", &p, "--set", arg]);
        assert_eq!(code, 2, "{arg}: {stderr}");
        for w in words {
            assert!(stderr.contains(w), "{arg}: `{w}` missing in {stderr}");
        }
    }
}

#[test]
fn piped_info_and_run_print_no_progress_escapes() {
    use voxflow::data::{ScalarField, Voxels};
    let dir = temp_dir("info-piped");
    let dims = [128usize, 128, 96];
    let v: Vec<u16> = (0..dims.iter().product::<usize>())
        .map(|i| ((i * 31) % 3001) as u16)
        .collect();
    let f = ScalarField::new(dims, [1.0; 3], [0.0; 3], Voxels::U16(v)).unwrap();
    let file = dir.join("big.nrrd");
    voxflow::modules::io::save_nrrd(&f, &file, true).unwrap();
    let (code, stdout, stderr) = voxflow(&["info", &file.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("range:       0 .. 3000"), "{stdout}");
    let project = dir.join("p.ron");
    std::fs::write(
        &project,
        "Project(format_version: 1, nodes: [\n Node(id: 1, name: \"in\", type_id: \"io.load\", type_version: 1, pos: (0, 0), params: (path: \"big.nrrd\")),\n Node(id: 2, name: \"out\", type_id: \"io.save_field\", type_version: 1, pos: (0, 0), params: (path: \"copy.nrrd\", gzip: false)),\n], links: [\n Link(from: (1, \"field\"), to: (2, \"field\")),\n])\n",
    )
    .unwrap();
    let out = dir.join("out");
    let (code, rout, rerr) = voxflow(&[
        "run",
        &project.to_string_lossy(),
        "--out",
        &out.to_string_lossy(),
    ]);
    assert_eq!(code, 0, "{rerr}");
    assert!(out.join("copy.nrrd").is_file());
    for (what, text) in [
        ("info stdout", &stdout),
        ("info stderr", &stderr),
        ("run stdout", &rout),
        ("run stderr", &rerr),
    ] {
        assert!(
            !text.contains('\x1b') && !text.contains('\r'),
            "{what} has terminal control characters: {text:?}"
        );
    }
}

/// OME-Zarr stores written by ome-zarr-py / zarr-python (tests/data/make_zarr_fixtures.py):
/// `info --json` gives the writer's dims, spacing, origin, unit and numpy's statistics, the
/// levels and the chunk count.
#[test]
fn info_reads_ome_zarr_fixtures_as_numpy_says() {
    let data = repo().join("tests/data");
    let exp: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data.join("zarr_expected.json")).unwrap()).unwrap();
    for (name, e) in exp.as_object().unwrap() {
        let p = data.join(name).to_string_lossy().to_string();
        let (code, stdout, stderr) = voxflow(&["info", "--json", &p]);
        assert_eq!(code, 0, "{name}: {stderr}");
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(v["format"], "OME-Zarr", "{name}");
        assert_eq!(v["dims"], e["dims"], "{name}");
        assert_eq!(v["type"], e["type"], "{name}");
        // The file's word (`micrometer`), named as every reader names units (`µm`).
        let unit = e["unit"].as_str().map(|u| {
            voxflow::data::LengthUnit::parse(u).map_or(u.to_string(), |k| k.symbol().to_string())
        });
        assert_eq!(v["unit"].as_str().map(String::from), unit, "{name}");
        for k in ["spacing", "origin"] {
            for a in 0..3 {
                let (g, w) = (v[k][a].as_f64().unwrap(), e[k][a].as_f64().unwrap());
                assert!((g - w).abs() < 1e-12, "{name} {k}[{a}]: {g} vs {w}");
            }
        }
        assert_eq!(v["min"], e["min"], "{name}");
        assert_eq!(v["max"], e["max"], "{name}");
        let (g, w) = (v["mean"].as_f64().unwrap(), e["mean"].as_f64().unwrap());
        assert!(
            (g - w).abs() <= 1e-9 * w.abs().max(1.0),
            "{name}: mean {g} vs {w}"
        );
        let levels = v["levels"].as_array().unwrap();
        assert_eq!(
            levels.len(),
            e["levels"].as_array().unwrap().len(),
            "{name}"
        );
        for (l, le) in levels.iter().zip(e["levels"].as_array().unwrap()) {
            assert_eq!(l["dims"], le["dims"], "{name}");
            assert_eq!(l["path"], le["path"], "{name}");
            assert!(l["chunk_grid"].as_array().is_some_and(|g| !g.is_empty()));
        }
        assert_eq!(v["chunks"]["total"], e["chunks"], "{name}");
        assert_eq!(v["chunks"]["absent"], e["absent"], "{name}");
    }
    let p = data.join("ngff04_zyx_u16.ome.zarr");
    let (code, text, _) = voxflow(&["info", &p.to_string_lossy()]);
    assert_eq!(code, 0);
    assert!(
        text.contains("9 of 27 chunks absent, read as fill value 0")
            && text.contains("*0 `s0`: 24×20×12")
            && text.contains("1 `s1`: 12×10×12"),
        "{text}"
    );
}

/// `io.load` on an OME-Zarr store: the node's notes (stdout and report.json) say how many
/// chunks are absent; `zarr.absent_chunks: Fail` refuses the store; a memory budget picks the
/// finest level that fits.
#[test]
fn run_reports_absent_zarr_chunks_and_picks_the_level_by_budget() {
    use voxflow::modules::io::{load, LoadOptions};
    let dir = temp_dir("cli-zarr");
    let project = dir.join("zarr.ron");
    let store = repo().join("tests/data/ngff04_zyx_u16.ome.zarr");
    std::fs::write(
        &project,
        format!(
            "Project(format_version: 1, nodes: [\n\
             Node(id: 1, name: \"input\", type_id: \"io.load\", type_version: 1, params: (path: {:?})),\n\
             Node(id: 2, name: \"save\", type_id: \"io.save_field\", type_version: 1, params: (path: \"out.nrrd\", gzip: false)),\n\
             ], links: [Link(from: (1, \"field\"), to: (2, \"field\"))])\n",
            store.to_string_lossy()
        ),
    )
    .unwrap();
    let p = project.to_string_lossy().to_string();
    let out = dir.join("out");
    let (code, stdout, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("note: 9 of 27 chunks absent, read as fill value 0"),
        "{stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let notes = report["nodes"][0]["notes"].as_array().unwrap();
    assert!(notes
        .iter()
        .any(|n| n == "9 of 27 chunks absent, read as fill value 0"));
    // The node's info names the type as `voxflow info --json` does (the file's, numpy-style),
    // and the type it is held in beside it.
    let (code, info, stderr) = voxflow(&["info", "--json", &store.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    let info: serde_json::Value = serde_json::from_str(&info).unwrap();
    let node = &report["nodes"][0]["info"];
    assert_eq!(node["type"], info["type"], "{node}");
    assert_eq!(node["type"], "uint16");
    assert_eq!(node["voxel_type"], info["voxel_type"], "{node}");
    let saved = load(&out.join("out.nrrd"), &LoadOptions::default()).unwrap();
    assert_eq!(saved.field.dims(), [24, 20, 12]);
    // Absent chunks as an error.
    let (code, _, stderr) = voxflow(&[
        "run",
        &p,
        "--out",
        &dir.join("out-fail").to_string_lossy(),
        "--set",
        "input.zarr.absent_chunks=Fail",
    ]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("9 of 27 chunks absent") && stderr.contains("Fail"),
        "{stderr}"
    );
    // Level 0 is 24×20×12 u16 = 11520 bytes, level 1 12×10×12 = 2880 bytes.
    for (budget, dims) in [(11520u64, [24, 20, 12]), (11519, [12, 10, 12])] {
        let o = dir.join(format!("out-{budget}"));
        let (code, _, stderr) = voxflow(&[
            "run",
            &p,
            "--out",
            &o.to_string_lossy(),
            "--set",
            &format!("input.zarr.max_level_bytes=Some({budget})"),
        ]);
        assert_eq!(code, 0, "{stderr}");
        let f = load(&o.join("out.nrrd"), &LoadOptions::default())
            .unwrap()
            .field;
        assert_eq!(f.dims(), dims, "budget {budget}");
    }
}

/// A volume step so small that rays would be cut at the raycaster's sample limit fails the
/// node with the step that would do, instead of rendering truncated rays.
#[test]
fn volume_step_beyond_the_sample_limit_fails_with_the_step_that_would_do() {
    let dir = temp_dir("cli-tiny-step");
    let project = repo().join("projects/volume.ron");
    let out = dir.join("out");
    let (code, _, stderr) = voxflow(&[
        "run",
        project.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "volume.step=0.00001",
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("step 1e-5 is too small") && stderr.contains("use step ≥"),
        "{stderr}"
    );
}

/// A small project: a field, an isosurface, a viewer of it, and `extra` nodes (ids ≥ 10)
/// and links, in `dir/NAME.ron`; returns its path.
fn small_project(
    dir: &std::path::Path,
    name: &str,
    extra_nodes: &str,
    extra_links: &str,
) -> String {
    let text = format!(
        r#"Project(format_version: 1, nodes: [
    Node(id: 1, name: "field", type_id: "source.analytic", type_version: 1, params: (dims: (12, 12, 12))),
    Node(id: 2, name: "iso", type_id: "surface.isosurface", type_version: 1, params: (isovalue: 0.5)),
    Node(id: 3, name: "surf", type_id: "surface.view", type_version: 1, params: ()),
    Node(id: 4, name: "view", type_id: "view.viewer", type_version: 1, params: (size: (32, 32))),
{extra_nodes}
], links: [
    Link(from: (1, "field"), to: (2, "field")),
    Link(from: (2, "mesh"), to: (3, "mesh")),
    Link(from: (3, "surface"), to: (4, "scene")),
{extra_links}
])"#
    );
    let path = dir.join(format!("{name}.ron"));
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

fn report_of(out: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("report.json")).expect("report.json")).unwrap()
}

#[test]
fn outputs_that_would_overwrite_each_other_are_refused_before_running() {
    let dir = temp_dir("cli-clash");
    let p = small_project(
        &dir,
        "clash",
        r#"    Node(id: 10, name: "view", type_id: "view.viewer", type_version: 1, params: (size: (16, 16))),
    Node(id: 11, name: "ply", type_id: "io.export_mesh", type_version: 1, params: (path: "report.json", format: Ply))"#,
        r#"    Link(from: (3, "surface"), to: (10, "scene")),
    Link(from: (2, "mesh"), to: (11, "mesh")),"#,
    );
    let text = std::fs::read_to_string(&p).unwrap();
    let (code, _, stderr) = voxflow(&["check", &p]);
    assert_eq!(code, 1, "{stderr}");
    let (l, c) = voxflow::util::line_col(&text, text.find("Node(id: 10").unwrap());
    assert!(
        stderr.contains(&format!(
            "{p}:{l}:{c}: node 10 \"view\" (view.viewer): writes `view.png`, as node 4 \"view\""
        )),
        "{stderr}"
    );
    let (l, c) = voxflow::util::line_col(&text, text.find("path: \"report.json\"").unwrap());
    assert!(
        stderr.contains(&format!("{p}:{l}:{c}: node 11 \"ply\" (io.export_mesh): writes `report.json`, as the run's report")),
        "{stderr}"
    );
    // `run` writes nothing but the report, which says why.
    let out = dir.join("out");
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(!out.join("view.png").exists());
    let r = report_of(&out);
    assert!(
        r["error"]
            .as_str()
            .unwrap_or("")
            .contains("writes `view.png`"),
        "{r}"
    );
    assert_eq!(r["nodes"].as_array().map(Vec::len), Some(0), "{r}");
}

/// An export that names the file an `io.load` reads (a smoothed scan saved under the scan's
/// own name, or through another spelling of its path) is refused by `check` and `run`, and
/// the scan is left as it was (review37 lost one that way).
#[test]
fn an_export_over_its_own_input_is_refused_and_the_input_kept() {
    let dir = temp_dir("cli-own-input");
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    let mut scan = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n".to_vec();
    scan.extend(1u8..=8);
    std::fs::write(dir.join("scan.nrrd"), &scan).unwrap();
    for save in ["scan.nrrd", "./sub/../scan.nrrd"] {
        let text = format!(
            r#"Project(format_version: 1, nodes: [
    Node(id: 1, name: "load", type_id: "io.load", type_version: 1, params: (path: "scan.nrrd")),
    Node(id: 2, name: "smooth", type_id: "filter.smooth", type_version: 1),
    Node(id: 3, name: "save", type_id: "io.save_field", type_version: 1, params: (path: "{save}")),
], links: [
    Link(from: (1, "field"), to: (2, "field")),
    Link(from: (2, "field"), to: (3, "field")),
])"#
        );
        let p = dir.join("own.ron");
        std::fs::write(&p, &text).unwrap();
        let p = p.to_string_lossy().into_owned();
        // (Into its default folder the run would not: `check` is told where it will go.)
        let (code, _, stderr) = voxflow(&["check", &p]);
        assert_eq!(code, 0, "{save}: {stderr}");
        let (code, _, stderr) = voxflow(&["check", &p, "--out", &dir.to_string_lossy()]);
        assert_eq!(code, 1, "{save}: {stderr}");
        let at = text.rfind(&format!("path: \"{save}\"")).unwrap();
        let (l, c) = voxflow::util::line_col(&text, at);
        assert!(
            stderr.contains(&format!("{p}:{l}:{c}: ")),
            "{save}: {stderr}"
        );
        assert!(
            stderr.contains("node 3 \"save\" (io.save_field): writes `scan.nrrd`, which node 1 \"load\" (io.load) reads: the run would replace its own input"),
            "{save}: {stderr}"
        );
        let (code, _, stderr) = voxflow(&["run", &p, "--out", &dir.to_string_lossy()]);
        assert_eq!(code, 1, "{save}: {stderr}");
        assert!(
            stderr.contains("would replace its own input"),
            "{save}: {stderr}"
        );
        assert_eq!(
            std::fs::read(dir.join("scan.nrrd")).unwrap(),
            scan,
            "{save}"
        );
        assert_eq!(report_of(&dir)["status"], "stopped", "{save}");
    }
}

/// The same through the files a header names and through a link: a detached NRRD's data
/// file, and `link/../scan.nrrd` where `link` points into another folder (`..` is the OS's,
/// not the path text's) (review38 overwrote both).
#[test]
fn an_export_over_a_header_s_data_file_or_through_a_link_is_refused() {
    let dir = temp_dir("cli-own-data");
    std::fs::create_dir_all(dir.join("deep/sub")).unwrap();
    let header =
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: d.raw\n\n";
    std::fs::write(dir.join("vol.nhdr"), header).unwrap();
    let data: Vec<u8> = (1u8..=8).collect();
    std::fs::write(dir.join("d.raw"), &data).unwrap();
    std::fs::write(dir.join("deep/d.raw"), &data).unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(dir.join("deep/sub"), dir.join("link")).unwrap();
    let mut cases = vec![("vol.nhdr", "d.raw", dir.join("d.raw"))];
    if cfg!(unix) {
        // `link/../d.raw` is deep/d.raw to the OS; the text says d.raw in the project's folder.
        std::fs::write(dir.join("deep/vol.nhdr"), header).unwrap();
        cases.push(("deep/vol.nhdr", "link/../d.raw", dir.join("deep/d.raw")));
    }
    for (load, save, victim) in cases {
        let text = format!(
            r#"Project(format_version: 1, nodes: [
    Node(id: 1, name: "load", type_id: "io.load", type_version: 1, params: (path: "{load}")),
    Node(id: 2, name: "iso", type_id: "surface.isosurface", type_version: 1, params: (isovalue: 4.5)),
    Node(id: 3, name: "save", type_id: "io.export_mesh", type_version: 1, params: (path: "{save}", format: Ply)),
], links: [
    Link(from: (1, "field"), to: (2, "field")),
    Link(from: (2, "mesh"), to: (3, "mesh")),
])"#
        );
        let p = dir.join("own.ron");
        std::fs::write(&p, &text).unwrap();
        let p = p.to_string_lossy().into_owned();
        let out = dir.to_string_lossy().into_owned();
        let (code, _, stderr) = voxflow(&["check", &p, "--out", &out]);
        assert_eq!(code, 1, "{save}: {stderr}");
        assert!(
            stderr.contains("would replace its own input"),
            "{save}: {stderr}"
        );
        let (code, _, stderr) = voxflow(&["run", &p, "--out", &out]);
        assert_eq!(code, 1, "{save}: {stderr}");
        assert_eq!(std::fs::read(&victim).unwrap(), data, "{save}");
    }
}

#[test]
fn a_viewer_name_is_a_label_not_a_path() {
    let dir = temp_dir("cli-names");
    let p = small_project(
        &dir,
        "names",
        r#"    Node(id: 10, name: "../../escaped", type_id: "view.viewer", type_version: 1, params: (size: (16, 16))),
    Node(id: 11, name: "sub/view", type_id: "view.viewer", type_version: 1, params: (size: (16, 16))),
    Node(id: 12, name: "", type_id: "view.viewer", type_version: 1, params: (size: (16, 16)))"#,
        r#"    Link(from: (3, "surface"), to: (10, "scene")),
    Link(from: (3, "surface"), to: (11, "scene")),
    Link(from: (3, "surface"), to: (12, "scene")),"#,
    );
    let out = dir.join("a").join("out");
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    let mut files: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "_.._escaped.png",
            "report.json",
            "sub_view.png",
            "view.png",
            "viewer-12.png"
        ]
    );
    assert!(!dir.join("escaped.png").exists());
    assert_eq!(
        voxflow::cli::image_stem("a\\b:c*?\"<>|\u{7}", 1),
        "a_b_c_______"
    );
}

#[test]
fn an_unknown_type_that_nothing_reads_fails_the_run() {
    let dir = temp_dir("cli-unknown-end");
    let p = small_project(
        &dir,
        "end",
        r#"    Node(id: 10, name: "vtk", type_id: "io.export_vtp", type_version: 1, params: (path: "mesh.vtp"))"#,
        r#"    Link(from: (2, "mesh"), to: (10, "mesh")),"#,
    );
    let (code, _, stderr) = voxflow(&["check", &p]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("node 10 \"vtk\" (io.export_vtp): unknown module type")
            && stderr.contains("no node reads"),
        "{stderr}"
    );
    let out = dir.join("out");
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    // The rest ran; the report says the placeholder failed.
    assert!(out.join("view.png").exists());
    let r = report_of(&out);
    let vtk = r["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == 10)
        .unwrap();
    assert_eq!(vtk["status"], "failed", "{r}");
    assert!(
        vtk["error"]
            .as_str()
            .unwrap()
            .starts_with("unknown module type"),
        "{r}"
    );
}

#[test]
fn check_fails_what_run_refuses_at_once() {
    let dir = temp_dir("cli-check-more");
    // No sink.
    let p = dir.join("nosink.ron");
    std::fs::write(&p, r#"Project(format_version: 1, nodes: [
    Node(id: 1, name: "field", type_id: "source.analytic", type_version: 1, params: ())], links: [])"#).unwrap();
    let (code, _, stderr) = voxflow(&["check", &p.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("no viewer or export node"), "{stderr}");
    // An io.load with no file chosen, located at its path.
    let p = small_project(
        &dir,
        "empty-path",
        r#"    Node(id: 10, name: "in", type_id: "io.load", type_version: 1, params: (path: "")),
    Node(id: 11, name: "iso2", type_id: "surface.isosurface", type_version: 1, params: ()),
    Node(id: 12, name: "ply", type_id: "io.export_mesh", type_version: 1, params: (path: "m.ply"))"#,
        r#"    Link(from: (10, "field"), to: (11, "field")),
    Link(from: (11, "mesh"), to: (12, "mesh")),"#,
    );
    let text = std::fs::read_to_string(&p).unwrap();
    let (code, _, stderr) = voxflow(&["check", &p]);
    assert_eq!(code, 1, "{stderr}");
    let (l, c) = voxflow::util::line_col(&text, text.find("path: \"\"").unwrap());
    assert!(
        stderr.contains(&format!(
            "{p}:{l}:{c}: node 10 \"in\" (io.load): no file chosen"
        )),
        "{stderr}"
    );
}

/// Files whose failure is known without decoding a sample: `check` fails them (exit 1) as
/// `run` does, with run's words (review29 #2, #3, #5; review30 #2: check had said ok).
#[test]
fn check_agrees_with_run_on_files_known_bad_from_header_name_and_size() {
    let dir = temp_dir("cli-check-files");
    let nrrd = |dirs: &str| {
        format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: RAS\nspace directions: {dirs}\nspace origin: (0,0,0)\nencoding: raw\n\n")
            .into_bytes()
            .into_iter()
            .chain([7u8; 8])
            .collect::<Vec<u8>>()
    };
    std::fs::write(dir.join("ok.nrrd"), nrrd("(1,0,0) (0,1,0) (0,0,1)")).unwrap();
    std::fs::write(dir.join("singular.nrrd"), nrrd("(1,0,0) (2,0,0) (0,0,1)")).unwrap();
    std::fs::write(dir.join("notes.xyz"), "just some text\n").unwrap();
    std::fs::write(dir.join("data.raw"), [0u8; 240]).unwrap();
    std::fs::create_dir_all(dir.join("folder.nii")).unwrap();
    std::fs::write(dir.join("folder.nii/readme.txt"), "no images here").unwrap();
    // A gzip payload cut short, as an interrupted copy leaves it (its size is plausible for
    // the header's, so only the stream itself tells).
    let mut z = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let noise: Vec<u8> = (0..64u32 * 64 * 64)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    std::io::Write::write_all(&mut z, &noise).unwrap();
    let gz = z.finish().unwrap();
    let head = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 64 64 64\nencoding: gzip\n\n";
    let whole: Vec<u8> = head.bytes().chain(gz.iter().copied()).collect();
    std::fs::write(dir.join("whole.nrrd"), &whole).unwrap();
    std::fs::write(
        dir.join("cut.nrrd"),
        &whole[..head.len() + gz.len() * 2 / 3],
    )
    .unwrap();
    let mut cases = vec![
        ("singular.nrrd", "is not finite and invertible"),
        ("notes.xyz", "unknown file type"),
        ("data.raw", "a .raw file has no header"),
        ("folder.nii", "no volume in this folder"),
        ("cut.nrrd", "the file ends inside the gzip stream"),
    ];
    #[cfg(unix)]
    {
        let fifo = dir.join("pipe.nrrd");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            cases.push(("pipe.nrrd", "pipe or socket"));
        }
    }
    for (file, why) in cases
        .into_iter()
        .chain([("ok.nrrd", ""), ("whole.nrrd", "")])
    {
        let name = file.replace('.', "_");
        let p = dir.join(format!("{name}.ron"));
        std::fs::write(
            &p,
            format!(
                "Project(format_version: 1, nodes: [\n    Node(id: 1, name: \"in\", type_id: \"io.load\", type_version: 1, params: (path: \"{file}\")),\n    Node(id: 2, name: \"save\", type_id: \"io.save_field\", type_version: 1, params: (path: \"o.nrrd\")),\n], links: [Link(from: (1, \"field\"), to: (2, \"field\"))])"
            ),
        )
        .unwrap();
        let p = p.to_string_lossy().into_owned();
        let (check, _, check_err) = voxflow(&["check", &p]);
        let out = dir.join(format!("out-{name}"));
        let (run, _, run_err) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
        if why.is_empty() {
            assert_eq!((check, run), (0, 0), "{file}: {check_err} {run_err}");
            continue;
        }
        assert_eq!((check, run), (1, 1), "{file}: {check_err} / {run_err}");
        assert!(check_err.contains(why), "{file}: {check_err}");
        assert!(run_err.contains(why), "{file}: {run_err}");
    }
}

/// A value given with `--set` is located at its param in the file, and said to be --set's.
#[test]
fn a_bad_value_from_set_is_said_to_come_from_set() {
    let dir = temp_dir("cli-set-note");
    std::fs::write(dir.join("v.nrrd"), b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n\x01\x02\x03\x04\x05\x06\x07\x08").unwrap();
    let p = dir.join("p.ron");
    std::fs::write(
        &p,
        "Project(format_version: 1, nodes: [\n    Node(id: 1, name: \"in\", type_id: \"io.load\", type_version: 1, params: (path: \"v.nrrd\")),\n    Node(id: 2, name: \"save\", type_id: \"io.save_field\", type_version: 1, params: (path: \"o.nrrd\")),\n], links: [Link(from: (1, \"field\"), to: (2, \"field\"))])",
    )
    .unwrap();
    let p = p.to_string_lossy().into_owned();
    let (code, _, stderr) = voxflow(&["check", &p]);
    assert_eq!(code, 0, "{stderr}");
    let (code, _, stderr) = voxflow(&["check", &p, "--set", "in.path=nope.nrrd"]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("p.ron:2:75: node 1 \"in\" (io.load): `nope.nrrd` does not exist (")
            && stderr.contains(", relative to the project's folder) (the value given with --set)"),
        "{stderr}"
    );
}

/// A shorter `--orbit` into a folder of a longer one says which frames are not its own
/// (nothing is deleted; `ffmpeg -i view-%03d.png` would take them all).
#[test]
fn frames_an_earlier_longer_orbit_left_are_pointed_out() {
    let dir = temp_dir("cli-stale-frames");
    let p = small_project(&dir, "orbit", "", "");
    let out = dir.join("out").to_string_lossy().into_owned();
    let (code, stdout, stderr) = voxflow(&["run", &p, "--orbit", "4", "--out", &out]);
    assert_eq!(code, 0, "{stderr}");
    assert!(!stdout.contains("from an earlier run"), "{stdout}");
    let (code, stdout, stderr) = voxflow(&["run", &p, "--orbit", "2", "--out", &out]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("note: 2 frame(s) of \"view\" from an earlier run remain in")
            && stdout.contains("(view-002.png … view-003.png): this run wrote 2"),
        "{stdout}"
    );
}

#[test]
fn reports_tell_the_truth_after_failures_and_orbits() {
    let dir = temp_dir("cli-report-truth");
    let p = small_project(
        &dir,
        "orbit",
        r#"    Node(id: 10, name: "bad", type_id: "io.export_mesh", type_version: 1, params: (path: "/proc/voxflow-no/x.ply"))"#,
        r#"    Link(from: (2, "mesh"), to: (10, "mesh")),"#,
    );
    let out = dir.join("out");
    let (code, _, stderr) = voxflow(&["run", &p, "--orbit", "3", "--out", &out.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    // The export's failure does not stop the viewer's frames; it is said once.
    for f in 0..3 {
        assert!(
            out.join(format!("view-{f:03}.png")).exists(),
            "frame {f}: {stderr}"
        );
    }
    assert_eq!(stderr.matches("node 10 \"bad\"").count(), 1, "{stderr}");
    // Located at the node in the project file.
    let text = std::fs::read_to_string(&p).unwrap();
    let (l, c) = voxflow::util::line_col(&text, text.find("Node(id: 10").unwrap());
    assert!(
        stderr.contains(&format!("error: {p}:{l}:{c}: node 10 \"bad\"")),
        "{stderr}"
    );
    let r = report_of(&out);
    assert_eq!(r["frames"], 3, "{r}");
    // The device is made before the first node: its time is the report's, not the viewer's.
    assert!(r["gpu_init_ms"].as_f64().is_some(), "{r}");
    // A rerun that does not load replaces the report with one that says why.
    let (code, _, _) = voxflow(&[
        "run",
        &p,
        "--out",
        &out.to_string_lossy(),
        "--set",
        "view.size=(0, 0)",
    ]);
    assert_eq!(code, 2);
    let r = report_of(&out);
    assert!(r["error"].as_str().unwrap_or("").contains("size"), "{r}");
    assert!(r["nodes"].as_array().unwrap().is_empty(), "{r}");
}

#[test]
fn a_closed_pipe_ends_the_listing_quietly() {
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_voxflow"))
        .args(["modules", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run voxflow");
    let mut head = [0u8; 16];
    child.stdout.take().unwrap().read_exact(&mut head).unwrap();
    // stdout dropped: the pipe is closed with most of the listing unwritten.
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_ne!(status.code(), Some(101), "{stderr}");
}

/// Without XDG_RUNTIME_DIR the Vulkan drivers printed "XDG_RUNTIME_DIR is invalid" twice
/// before any real message of a headless run.
#[test]
fn a_headless_run_without_a_runtime_dir_prints_no_driver_noise() {
    let dir = temp_dir("cli-xdg");
    let p = small_project(&dir, "xdg", "", "");
    let out = Command::new(env!("CARGO_BIN_EXE_voxflow"))
        .args(["run", &p, "--out", &dir.join("out").to_string_lossy()])
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .expect("run voxflow");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
}

/// Outputs meet however the paths are spelled: `--out` with `./` and `..`, an export's
/// absolute path onto a viewer's image; names too long for a file system are cut.
#[test]
fn outputs_meet_however_their_paths_are_spelled() {
    let dir = temp_dir("cli-clash-spelled");
    let out = dir.join("a").join("..").join("out");
    let abs = dir.join("out").join("view.png");
    let p = small_project(
        &dir,
        "spelled",
        &format!(
            r#"    Node(id: 10, name: "stl", type_id: "io.export_mesh", type_version: 1, params: (path: "{}", format: Stl))"#,
            abs.display()
        ),
        r#"    Link(from: (2, "mesh"), to: (10, "mesh")),"#,
    );
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("writes `view.png`"), "{stderr}");
    // A 300-byte name makes a file name of at most 200 bytes (+ .png).
    let long = "é".repeat(150);
    let stem = voxflow::cli::image_stem(&long, 3);
    assert!(
        stem.len() <= 200 && stem.chars().all(|c| c == 'é'),
        "{}",
        stem.len()
    );
}

/// While a run is under way its folder's report.json says so, so that a run killed halfway
/// leaves no earlier run's "ok" beside the files it did rewrite (review17 D3); the finished
/// report lists every file the run wrote (images and exports), and only those.
#[test]
fn a_run_under_way_replaces_the_old_report_and_the_final_one_lists_its_files() {
    let dir = temp_dir("cli-report-running");
    let p = small_project(
        &dir,
        "running",
        r#"    Node(id: 10, name: "ply", type_id: "io.export_mesh", type_version: 1, params: (path: "sub/mesh.ply", format: Ply))"#,
        r#"    Link(from: (2, "mesh"), to: (10, "mesh")),"#,
    );
    let out = dir.join("out");
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    let r = report_of(&out);
    assert_eq!(r["status"], "ok", "{r}");
    assert!(r.get("error").is_none(), "{r}");
    assert_eq!(r["images"], serde_json::json!(["view.png"]), "{r}");
    assert_eq!(
        r["files"],
        serde_json::json!(["view.png", "sub/mesh.ply"]),
        "{r}"
    );
    // Run again, reading the report while the isosurface runs.
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::<serde_json::Value>::new()));
    let text = std::fs::read_to_string(&p).unwrap();
    let mut net = voxflow::project::load_str(&text, &p, registry()).unwrap();
    let mut eval = voxflow::graph::Evaluator::default();
    let (s, o) = (seen.clone(), out.clone());
    eval.on_progress = Some(Box::new(move |_, _| {
        let mut s = s.lock().unwrap();
        if s.is_empty() {
            s.push(report_of(&o));
        }
    }));
    voxflow::cli::run_project(&mut net, std::path::Path::new(&p), &out, None, &mut eval)
        .unwrap_or_else(|e| panic!("{e}"));
    let seen = seen.lock().unwrap();
    let during = seen.first().expect("the isosurface reported progress");
    assert_eq!(during["status"], "running", "{during}");
    assert!(
        during["error"]
            .as_str()
            .unwrap_or("")
            .contains("not finished"),
        "{during}"
    );
    assert!(during["nodes"].as_array().unwrap().is_empty(), "{during}");
    assert_eq!(report_of(&out)["status"], "ok");
    // A failing export: its file is not the run's (the earlier run's stays, and is not listed).
    let (code, _, stderr) = voxflow(&[
        "run",
        &p,
        "--out",
        &out.to_string_lossy(),
        "--set",
        "ply.path=\"/proc/voxflow-no/x.ply\"",
    ]);
    assert_eq!(code, 1, "{stderr}");
    let r = report_of(&out);
    assert_eq!(r["status"], "failed", "{r}");
    assert_eq!(r["files"], serde_json::json!(["view.png"]), "{r}");
    assert!(out.join("sub/mesh.ply").is_file());
    // The report says which node failed and why, as stderr does (status an enum, `error` why).
    let node = |r: &serde_json::Value, id: u64| {
        r["nodes"]
            .as_array()
            .and_then(|a| a.iter().find(|n| n["id"] == id))
            .cloned()
            .unwrap_or_default()
    };
    assert_eq!(node(&r, 10)["status"], "failed", "{r}");
    let why = node(&r, 10)["error"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(why.contains("/proc/voxflow-no"), "{r}");
    assert!(
        r["error"].as_str().unwrap_or_default().contains(&why),
        "{r}"
    );
    assert_eq!(node(&r, 4)["status"], "ok", "{r}");
    assert!(node(&r, 4).get("error").is_none(), "{r}");
    // A viewer whose PNG cannot be written (a folder in its place) fails, in the report too.
    let blocked = dir.join("png-is-a-folder");
    std::fs::create_dir_all(blocked.join("view.png")).unwrap();
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &blocked.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    let r = report_of(&blocked);
    assert_eq!(r["status"], "failed", "{r}");
    assert_eq!(node(&r, 4)["status"], "failed", "{r}");
    let why = node(&r, 4)["error"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(
        why.starts_with("cannot write") && why.contains("view.png"),
        "{r}"
    );
    assert!(
        r["error"].as_str().unwrap_or_default().contains(&why),
        "{r}"
    );
}

/// A viewer with nothing linked into its scene would draw only its background: `check` and
/// `run` both say so (a project whose links were lost had run "ok" to a blank image).
#[test]
fn a_viewer_with_nothing_connected_is_refused_by_check_and_run() {
    let dir = temp_dir("cli-empty-viewer");
    let p = dir.join("nolinks.ron");
    std::fs::write(
        &p,
        "Project(format_version: 1, nodes: [\n    Node(id: 1, name: \"field\", type_id: \"source.analytic\", type_version: 1, params: (dims: (8, 8, 8))),\n    Node(id: 4, name: \"view\", type_id: \"view.viewer\", type_version: 1, params: (size: (16, 16))),\n], links: [])",
    )
    .unwrap();
    let p = p.to_string_lossy().into_owned();
    let (code, stdout, stderr) = voxflow(&["check", &p]);
    assert_eq!(code, 1, "{stdout}{stderr}");
    assert!(
        stderr.contains("nolinks.ron:3:5: node 4 \"view\" (view.viewer): input `scene` (Scene) is not connected"),
        "{stderr}"
    );
    let out = dir.join("out");
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("input `scene` is not connected"),
        "{stderr}"
    );
    let r = report_of(&out);
    assert_eq!(r["status"], "failed", "{r}");
    assert!(!out.join("view.png").exists());
}

/// An `--out` that cannot be written into is the command line's fault, exit 2 as a bad
/// `--set` is, not 1 ("a node failed", what a batch user would look for), and is named as
/// such (review17 D6): a file, a path under a file, a folder that cannot be written.
#[test]
fn an_unusable_out_folder_exits_2_saying_why() {
    let dir = temp_dir("cli-bad-out");
    let p = small_project(&dir, "p", "", "");
    let file = dir.join("afile");
    std::fs::write(&file, b"mine").unwrap();
    let run = |out: &std::path::Path| voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    let (code, _, stderr) = run(&file);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains(&format!(
            "--out {} exists and is not a folder",
            file.display()
        )),
        "{stderr}"
    );
    let under = file.join("sub");
    let (code, _, stderr) = run(&under);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains(&format!("{} is a file, not a folder", file.display())),
        "{stderr}"
    );
    assert_eq!(std::fs::read(&file).unwrap(), b"mine");
    // A symbolic link to a folder that is gone.
    #[cfg(unix)]
    {
        let link = dir.join("dangling");
        std::os::unix::fs::symlink(dir.join("gone"), &link).unwrap();
        let (code, _, stderr) = run(&link);
        assert_eq!(code, 2, "{stderr}");
        assert!(
            stderr.contains("is a symbolic link to") && stderr.contains("which does not exist"),
            "{stderr}"
        );
    }
    // A folder no one may write into (not even root: /proc/self); a read-only one where the
    // tests do not run as root.
    let mut unwritable = Vec::new();
    if cfg!(target_os = "linux") {
        unwritable.push(std::path::PathBuf::from("/proc/self"));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let ro = dir.join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        if std::fs::write(ro.join("probe"), b"").is_err() {
            unwritable.push(ro);
        }
    }
    for out in unwritable {
        let (code, _, stderr) = run(&out);
        assert_eq!(code, 2, "{}: {stderr}", out.display());
        assert!(
            stderr.contains(&format!("--out {} is not writable", out.display())),
            "{stderr}"
        );
    }
}

/// A node name with a line break or a tab (legal RON escapes) is printed escaped in the run's
/// node table, one line per node, rather than breaking the table (review17 D8).
#[test]
fn control_characters_in_names_are_escaped_in_the_node_table() {
    let dir = temp_dir("cli-name-escapes");
    let p = small_project(
        &dir,
        "escapes",
        r#"    Node(id: 10, name: "two\nlines\tand a tab", type_id: "view.viewer", type_version: 1, params: (size: (16, 16)))"#,
        r#"    Link(from: (3, "surface"), to: (10, "scene")),"#,
    );
    let out = dir.join("out");
    let (code, stdout, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains(r"two\nlines\tand a tab"), "{stdout}");
    assert!(!stdout.contains('\t'), "{stdout}");
    // Five nodes, then the summary.
    assert_eq!(stdout.lines().count(), 6, "{stdout}");
    // The image's name is the file-safe one.
    assert!(out.join("two_lines_and a tab.png").is_file());
}

/// The run's last line counts the exported files beside the images; an export whose folder
/// is blocked by a file says so (the OS said only "File exists"); two exports onto one file
/// are told to change a path, not to rename a viewer (review21 #7).
#[test]
fn exports_are_counted_blocked_folders_named_and_clashes_hinted() {
    let dir = temp_dir("cli-exports-said");
    let p = small_project(
        &dir,
        "ex",
        r#"    Node(id: 10, name: "stl", type_id: "io.export_mesh", type_version: 1, params: (path: "m.stl", format: Stl)),"#,
        r#"    Link(from: (2, "mesh"), to: (10, "mesh")),"#,
    );
    let out = dir.join("out");
    let (code, stdout, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("wrote 1 image(s), 1 exported file(s) and report.json"),
        "{stdout}"
    );
    std::fs::write(out.join("blocker"), b"x").unwrap();
    let p = small_project(
        &dir,
        "blocked",
        r#"    Node(id: 10, name: "stl", type_id: "io.export_mesh", type_version: 1, params: (path: "blocker/m.stl", format: Stl)),"#,
        r#"    Link(from: (2, "mesh"), to: (10, "mesh")),"#,
    );
    let (code, _, stderr) = voxflow(&["run", &p, "--out", &out.to_string_lossy()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("blocker is a file, not a folder"),
        "{stderr}"
    );
    let p = small_project(
        &dir,
        "twice",
        r#"    Node(id: 10, name: "a", type_id: "io.export_mesh", type_version: 1, params: (path: "m.stl", format: Stl)),
    Node(id: 11, name: "b", type_id: "io.export_mesh", type_version: 1, params: (path: "m.stl", format: Stl)),"#,
        r#"    Link(from: (2, "mesh"), to: (10, "mesh")),
    Link(from: (2, "mesh"), to: (11, "mesh")),"#,
    );
    let (code, _, stderr) = voxflow(&["check", &p]);
    assert_ne!(code, 0, "{stderr}");
    assert!(
        stderr.contains("(change one of the exports' paths)") && !stderr.contains("viewer"),
        "{stderr}"
    );
}
