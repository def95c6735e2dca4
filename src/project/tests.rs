//! One test per class of load error, each checking file:line:col and the message; plus the
//! load → save → load identity.

use std::sync::Arc;

use super::*;

fn reg() -> Arc<Registry> {
    Arc::new(Registry::builtin())
}

const GOOD: &str = r#"Project(
    format_version: 1,
    nodes: [
        Node(id: 1, name: "field", type_id: "source.analytic", type_version: 1, pos: (0, 0),
             params: (dims: (8, 8, 8))),
        Node(id: 2, name: "colors", type_id: "color.colormap", type_version: 1, pos: (0, 0),
             params: (preset: "gray")),
        Node(id: 3, name: "axial", type_id: "slice.ortho", type_version: 1, pos: (0, 0),
             params: (axis: Z, position: 0.0)),
        Node(id: 4, name: "view", type_id: "view.viewer", type_version: 1, pos: (0, 0),
             params: (size: (64, 64))),
    ],
    links: [
        Link(from: (1, "field"), to: (2, "field")),
        Link(from: (1, "field"), to: (3, "field")),
        Link(from: (2, "colormap"), to: (3, "colormap")),
        Link(from: (3, "slice"), to: (4, "scene")),
    ],
)
"#;

fn err(text: &str) -> ProjectError {
    match load_str(text, "p.ron", reg()) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e,
    }
}

/// Line and column (1-based) of the first occurrence of `needle` in `text`.
fn pos_of(text: &str, needle: &str) -> (usize, usize) {
    line_col(text, text.find(needle).expect("needle in text"))
}

#[test]
fn good_project_loads() {
    let net = load_str(GOOD, "p.ron", reg()).unwrap();
    assert_eq!(net.nodes().count(), 4);
    assert_eq!(net.links().count(), 4);
}

#[test]
fn syntax_error_has_line_and_column() {
    let bad = GOOD.replace("(axis: Z, position: 0.0)", "(axis: Z position: 0.0)");
    let e = err(&bad);
    assert_eq!(e.file, "p.ron");
    assert_eq!(e.line, pos_of(&bad, "position: 0.0").0, "{e}");
    assert!(e.col > 1, "{e}");
    assert!(
        e.to_string().starts_with(&format!("p.ron:{}:", e.line)),
        "{e}"
    );
}

#[test]
fn truncated_file_is_a_syntax_error() {
    let bad = &GOOD[..GOOD.len() / 2];
    let e = err(bad);
    assert!(e.line >= 1);
    assert!(!e.message.is_empty());
}

#[test]
fn unknown_module_loads_as_a_placeholder_with_a_located_warning() {
    let text = GOOD.replace("\"slice.ortho\"", "\"slice.orthogonal\"");
    let loaded = load_str_report(&text, "p.ron", reg()).unwrap();
    assert_eq!(loaded.warnings.len(), 1);
    let w = &loaded.warnings[0];
    assert_eq!(
        (w.line, w.col),
        pos_of(&text, "type_id: \"slice.orthogonal\""),
        "{w}"
    );
    assert!(
        w.message
            .contains("unknown module type \"slice.orthogonal\""),
        "{w}"
    );
    assert!(w.message.contains("saved by a newer voxflow?"), "{w}");
    // The nearest known type is named first ("slice.orthogonal" is 5 edits from it).
    assert!(w.message.contains("did you mean \"slice.ortho\"?"), "{w}");
    // The known types are listed, for the typo case.
    assert!(
        w.message.contains("slice.ortho,") || w.message.contains("slice.ortho "),
        "{w}"
    );
    assert!(
        w.context
            .as_deref()
            .unwrap_or("")
            .contains("node 3 \"axial\""),
        "{w}"
    );
    let net = loaded.network;
    let n = net.node(3).unwrap();
    assert_eq!(n.type_id, "slice.orthogonal");
    assert_eq!(n.name, "axial");
    let ph = n.placeholder().expect("a placeholder");
    assert_eq!(ph.type_version, 1);
    assert_eq!(ph.text, "(axis: Z, position: 0.0)");
    // Its links are kept by port name: 1.field → 3.field, 2.colormap → 3.colormap,
    // 3.slice → 4.scene.
    assert_eq!(net.links().count(), 4);
    assert_eq!(
        net.links().filter(|l| l.from.0 == 3 || l.to.0 == 3).count(),
        3
    );
    // Loading without a report gives the same network.
    assert_eq!(
        to_string(&load_str(&text, "p.ron", reg()).unwrap()),
        to_string(&net)
    );
}

/// A project from "a newer voxflow": a module type this build lacks, at type_version 3,
/// with params in a shape no module here would write (comments, odd spacing, several lines).
const NEWER: &str = r#"Project(
    format_version: 1,
    nodes: [
        Node(id: 1, name: "field", type_id: "source.analytic", type_version: 1, pos: (0, 0),
             params: (dims: (8, 8, 8))),
        Node(id: 2, name: "denoise", type_id: "filter.fancy_denoise", type_version: 3, pos: (10.5, -4),
             params: (
                 strength:   0.7, // tuned on CT
                 mode: Bilateral(radius: 2, sigma_range: 30.0),
                 tags: ["a", "b"],
             )),
        Node(id: 3, name: "save", type_id: "io.save_field", type_version: 1, pos: (0, 0),
             params: (path: "denoised.nrrd")),
    ],
    links: [
        Link(from: (1, "field"), to: (2, "volume")),
        Link(from: (2, "denoised"), to: (3, "field")),
    ],
)
"#;

const NEWER_PARAMS: &str = r#"(
                 strength:   0.7, // tuned on CT
                 mode: Bilateral(radius: 2, sigma_range: 30.0),
                 tags: ["a", "b"],
             )"#;

/// A node may leave out `params` (every param its default, as `params: ()`) and `pos`; a
/// placeholder without params saves back as `()`; a missing required field is named, and the
/// hint says which fields are required.
#[test]
fn params_and_pos_may_be_left_out() {
    let text = GOOD
        .replace(
            "type_version: 1, pos: (0, 0),\n             params: (size: (64, 64))",
            "type_version: 1",
        )
        .replace(
            "type_id: \"slice.ortho\", type_version: 1, pos: (0, 0),\n             params: (axis: Z, position: 0.0)",
            "type_id: \"slice.ortho\", type_version: 1, pos: (3, 4)",
        );
    assert!(!text.contains("size: (64, 64)") && !text.contains("position: 0.0"));
    let net = load_str(&text, "p.ron", reg()).unwrap();
    let saved = to_string(&net);
    let back = load_str(&saved, "p.ron", reg()).unwrap();
    assert_eq!(to_string(&back), saved);
    // The viewer saves as one written with `params: ()`.
    let explicit = to_string(
        &load_str(
            &GOOD.replace("params: (size: (64, 64))", "params: ()"),
            "p.ron",
            reg(),
        )
        .unwrap(),
    );
    let viewer = |t: &str| t[t.find("name: \"view\"").unwrap()..].to_string();
    assert_eq!(viewer(&saved), viewer(&explicit));
    // A placeholder (unknown type) without params is saved back with `params: ()`.
    let ph = text.replace("\"slice.ortho\"", "\"slice.orthogonal\"");
    let net = load_str(&ph, "p.ron", reg()).unwrap();
    assert_eq!(net.node(3).unwrap().placeholder().unwrap().text, "()");
    assert!(load_str(&to_string(&net), "p.ron", reg()).is_ok());
    // `name` is required, and the hint no longer lists pos among the required fields.
    let e = err(&GOOD.replace("name: \"view\", ", ""));
    assert!(e.message.contains("`name`"), "{e}");
    assert!(e.message.contains("pos and params may be left out"), "{e}");
}

/// A variant missing a field says which, plainly (ron: "Unexpected missing field named …").
#[test]
fn a_missing_field_of_a_variant_is_named() {
    let bad = NEWER.replace(
        "params: (dims: (8, 8, 8))",
        "params: (dims: (8, 8, 8), shape: Torus(major: 0.6))",
    );
    let e = err(&bad);
    assert!(
        e.message
            .contains("`Torus` needs its field `minor`, which is missing"),
        "{e}"
    );
}

/// A CRLF project's placeholder is saved with LF line ends, as the rest of the file (it had
/// kept its \r\n inside an otherwise LF file).
#[test]
fn a_crlf_placeholder_is_saved_with_the_file_s_line_ends() {
    let crlf = NEWER.replace('\n', "\r\n");
    let net = load_str(&crlf, "newer.ron", reg()).unwrap();
    assert_eq!(
        net.node(2).unwrap().placeholder().map(|p| p.text.as_str()),
        Some(NEWER_PARAMS)
    );
    assert!(!to_string(&net).contains('\r'));
}

#[test]
fn placeholder_saves_back_its_params_byte_for_byte() {
    let net = load_str(NEWER, "newer.ron", reg()).unwrap();
    let n = net.node(2).unwrap();
    assert_eq!(n.placeholder().map(|p| p.text.as_str()), Some(NEWER_PARAMS));
    assert_eq!(n.pos, [10.5, -4.0]);
    let saved = to_string(&net);
    assert!(
        saved.contains(&format!("params: {NEWER_PARAMS},")),
        "{saved}"
    );
    assert!(
        saved.contains("type_id: \"filter.fancy_denoise\",\n            type_version: 3,"),
        "{saved}"
    );
    assert!(
        saved.contains("Link(from: (1, \"field\"), to: (2, \"volume\"))"),
        "{saved}"
    );
    assert!(
        saved.contains("Link(from: (2, \"denoised\"), to: (3, \"field\"))"),
        "{saved}"
    );
    // The port names its links use are the pins an editor can draw.
    assert_eq!(
        net.placeholder_ports(2),
        Some((vec!["volume".to_string()], vec!["denoised".to_string()]))
    );
    assert_eq!(net.placeholder_ports(1), None);
    // load → save → load → save is the identity.
    let again = to_string(&load_str(&saved, "saved.ron", reg()).unwrap());
    assert_eq!(again, saved);
}

#[test]
fn links_to_a_placeholder_still_check_the_known_end() {
    // The known end's port must exist...
    let bad = NEWER.replace("to: (3, \"field\")", "to: (3, \"fieldz\")");
    let e = err(&bad);
    assert!(e.message.contains("no input port `fieldz`"), "{e}");
    assert_eq!(e.line, pos_of(&bad, "to: (3, \"fieldz\")").0, "{e}");
    // ...and its fan-in holds.
    let bad = NEWER.replace(
        "Link(from: (2, \"denoised\"), to: (3, \"field\")),",
        "Link(from: (2, \"denoised\"), to: (3, \"field\")),\n        Link(from: (2, \"other\"), to: (3, \"field\")),",
    );
    let e = err(&bad);
    assert!(e.message.contains("already connected"), "{e}");
    // A cycle through a placeholder is refused.
    let bad = NEWER.replace(
        "Link(from: (1, \"field\"), to: (2, \"volume\")),",
        "Link(from: (1, \"field\"), to: (2, \"volume\")),\n        Link(from: (2, \"x\"), to: (2, \"y\")),",
    );
    assert!(err(&bad).message.contains("cycle"));
}

#[test]
fn placeholder_params_cannot_be_edited() {
    let mut net = load_str(NEWER, "newer.ron", reg()).unwrap();
    let p = reg().get("io.save_field").unwrap().default_params();
    assert!(net.set_params(2, p).is_err());
    assert!(net.node(2).unwrap().placeholder().is_some());
    // A placeholder stands for unknown types only.
    assert!(net
        .insert_placeholder(9, "slice.ortho", 1, "x", "()", [0.0, 0.0])
        .is_err());
}

#[test]
fn unknown_param_is_reported_at_its_position() {
    let bad = GOOD.replace("(axis: Z, position: 0.0)", "(axis: Z, positoin: 0.0)");
    let e = err(&bad);
    assert_eq!(e.line, pos_of(&bad, "positoin").0, "{e}");
    assert!(e.message.contains("positoin"), "{e}");
    assert!(
        e.message.contains("position"),
        "expected fields are listed: {e}"
    );
    assert!(
        e.context.as_deref().unwrap_or("").contains("slice.ortho"),
        "{e}"
    );
}

#[test]
fn wrong_param_type_is_reported() {
    let bad = GOOD.replace("(axis: Z, position: 0.0)", "(axis: W, position: 0.0)");
    let e = err(&bad);
    assert_eq!(e.line, pos_of(&bad, "axis: W").0, "{e}");
}

#[test]
fn out_of_range_param_names_the_field() {
    let bad = GOOD.replace("params: (dims: (8, 8, 8))", "params: (dims: (8, 1, 8))");
    let e = err(&bad);
    assert_eq!((e.line, e.col), pos_of(&bad, "dims: (8, 1, 8)"), "{e}");
    assert!(
        e.message.contains("dims") && e.message.contains("≥ 2"),
        "{e}"
    );
    assert!(
        e.context
            .as_deref()
            .unwrap_or("")
            .contains("node 1 \"field\""),
        "{e}"
    );
}

#[test]
fn unknown_port_lists_the_ports() {
    let bad = GOOD.replace("to: (3, \"colormap\")", "to: (3, \"colours\")");
    let e = err(&bad);
    assert_eq!(e.line, pos_of(&bad, "\"colours\"").0, "{e}");
    assert!(e.message.contains("no input port `colours`"), "{e}");
    assert!(e.message.contains("field, colormap"), "{e}");
}

#[test]
fn type_mismatched_link_is_rejected() {
    let bad = GOOD.replace(
        "Link(from: (2, \"colormap\"), to: (3, \"colormap\")),",
        "Link(from: (2, \"colormap\"), to: (3, \"field\")),",
    );
    let e = err(&bad);
    assert_eq!(
        e.line,
        pos_of(&bad, "Link(from: (2, \"colormap\"), to: (3, \"field\"))").0,
        "{e}"
    );
    assert!(
        e.message.contains("port types differ") || e.message.contains("already connected"),
        "{e}"
    );
    // A clean mismatch: a field into a colormap input that is otherwise free.
    let bad = GOOD.replace(
        "Link(from: (2, \"colormap\"), to: (3, \"colormap\")),",
        "Link(from: (1, \"field\"), to: (3, \"colormap\")),",
    );
    let e = err(&bad);
    assert!(
        e.message
            .contains("Field output `field` to Colormap input `colormap`"),
        "{e}"
    );
}

#[test]
fn cycle_is_rejected() {
    // Two smoothing filters feeding each other.
    let text = r#"Project(
    format_version: 1,
    nodes: [
        Node(id: 1, name: "a", type_id: "filter.smooth", type_version: 1, pos: (0, 0), params: ()),
        Node(id: 2, name: "b", type_id: "filter.smooth", type_version: 1, pos: (0, 0), params: ()),
    ],
    links: [
        Link(from: (1, "field"), to: (2, "field")),
        Link(from: (2, "field"), to: (1, "field")),
    ],
)"#;
    let e = err(text);
    // Named as on screen, not by ids alone.
    assert!(
        e.message
            .contains("linking node 2 \"b\" to node 1 \"a\" would make a cycle"),
        "{e}"
    );
    assert_eq!(e.line, pos_of(text, "Link(from: (2").0, "{e}");
    assert!(
        e.context.as_deref().unwrap_or("").contains("link #2"),
        "{e}"
    );
    // A self-link is a cycle too.
    let e = err(&text
        .replace("to: (1, \"field\")", "to: (2, \"field\")")
        .replace("Link(from: (1, \"field\"), to: (2, \"field\")),", ""));
    assert!(e.message.contains("cycle"), "{e}");
}

#[test]
fn duplicate_node_id_is_rejected() {
    let bad = GOOD.replace("Node(id: 4,", "Node(id: 3,");
    let e = err(&bad);
    assert!(e.message.contains("duplicate node id 3"), "{e}");
    assert_eq!(e.line, pos_of(&bad, "Node(id: 3, name: \"view\"").0, "{e}");
}

#[test]
fn link_to_missing_node_is_rejected() {
    let bad = GOOD.replace("to: (4, \"scene\")", "to: (9, \"scene\")");
    let e = err(&bad);
    assert!(e.message.contains("no node with id 9"), "{e}");
}

#[test]
fn newer_format_version_is_rejected() {
    let bad = GOOD.replace("format_version: 1", "format_version: 7");
    let e = err(&bad);
    assert_eq!((e.line, e.col), (2, 5), "{e}");
    assert!(e.message.contains("newer voxflow"), "{e}");
}

/// A known module's node written by a newer voxflow (a newer `type_version`) loads as a
/// placeholder, as an unknown type does: a located warning, params kept byte for byte and
/// saved back unchanged, its downstream blocked (review17 D4: one such node had made the
/// whole project unreadable). An older version with no migration is still an error.
#[test]
fn newer_type_version_loads_as_a_placeholder() {
    let newer = GOOD.replace(
        "type_id: \"slice.ortho\", type_version: 1, pos: (0, 0),\n             params: (axis: Z, position: 0.0)",
        "type_id: \"slice.ortho\", type_version: 9, pos: (0, 0),\n             params: (axis: Z, position: 0.0, thickness: 2.0 /* new */)",
    );
    assert_ne!(newer, GOOD);
    let loaded = load_str_report(&newer, "p.ron", reg()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loaded.warnings.len(), 1);
    let w = &loaded.warnings[0];
    assert_eq!((w.line, w.col), pos_of(&newer, "type_version: 9"), "{w}");
    assert!(
        w.message.starts_with(
            "params are type_version 9, newer than this voxflow's 1; kept as a placeholder"
        ),
        "{w}"
    );
    assert_eq!(w.context.as_deref(), Some("node 3 \"axial\" (slice.ortho)"));
    let net = loaded.network;
    let ph = net.node(3).unwrap().placeholder().expect("a placeholder");
    assert_eq!(ph.type_version, 9);
    assert_eq!(
        ph.text,
        "(axis: Z, position: 0.0, thickness: 2.0 /* new */)"
    );
    assert_eq!(
        net.links().filter(|l| l.from.0 == 3 || l.to.0 == 3).count(),
        3
    );
    // Saved back unchanged, and load → save is stable.
    let saved = to_string(&net);
    assert!(
        saved.contains(
            "type_id: \"slice.ortho\",\n            type_version: 9,\n            pos: (0, 0),\n            params: (axis: Z, position: 0.0, thickness: 2.0 /* new */),"
        ),
        "{saved}"
    );
    assert_eq!(to_string(&load_str(&saved, "s.ron", reg()).unwrap()), saved);
    // It never runs, and the viewer it feeds is blocked, saying why.
    let mut eval = crate::graph::Evaluator::default();
    let st = eval.evaluate(&net, &[4]);
    assert!(
        matches!(&eval.status(3), crate::graph::NodeStatus::Failed(m)
            if m.contains("type_version 9, newer than this voxflow's 1")),
        "{:?}",
        eval.status(3)
    );
    assert!(
        matches!(&st[0].1, crate::graph::NodeStatus::Blocked(m) if m.contains("newer")),
        "{st:?}"
    );
    // An older version with no migration is still an error, at its type_version.
    let older = GOOD.replace(
        "type_id: \"slice.ortho\", type_version: 1",
        "type_id: \"slice.ortho\", type_version: 0",
    );
    let e = err(&older);
    assert!(
        e.message.contains("no migration from type_version 0 to 1"),
        "{e}"
    );
    assert_eq!((e.line, e.col), pos_of(&older, "type_version: 0"), "{e}");
}

#[test]
fn load_save_load_is_identity() {
    let net = load_str(GOOD, "p.ron", reg()).unwrap();
    let text = to_string(&net);
    let again = load_str(&text, "saved.ron", reg()).unwrap();
    assert_eq!(to_string(&again), text, "save is deterministic and stable");
    for (a, b) in net.nodes().zip(again.nodes()) {
        assert_eq!(
            (a.id, &a.name, &a.type_id, a.pos),
            (b.id, &b.name, &b.type_id, b.pos)
        );
        assert!(
            a.params.eq_dyn(b.params.as_ref()),
            "params of node {}",
            a.id
        );
    }
    assert_eq!(
        net.links().collect::<Vec<_>>(),
        again.links().collect::<Vec<_>>()
    );
    // Params are written in full: defaults appear in the saved text.
    assert!(text.contains("voxel_type: F32"), "{text}");
    assert!(text.contains("camera: ("), "{text}");
}

#[test]
fn save_is_atomic_and_leaves_no_temp_file() {
    let dir = std::env::temp_dir().join(format!("voxflow-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("p.ron");
    let net = load_str(GOOD, "p.ron", reg()).unwrap();
    save(&net, &path).unwrap();
    save(&net, &path).unwrap();
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    let back = load(&path, reg()).unwrap();
    assert_eq!(to_string(&back), to_string(&net));
    std::fs::remove_dir_all(&dir).unwrap();
}

mod migration {
    //! A module at type_version 2 that renamed `size` to `edge` converts version-1 files.
    use super::*;
    use crate::graph::{
        Inputs, ModuleInfo, NodeError, NodeModule, Outputs, ParamRules, RunContext,
    };
    use serde::{Deserialize, Serialize};

    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
    #[serde(default, deny_unknown_fields)]
    struct P {
        edge: f64,
    }
    impl ParamRules for P {}
    struct M;
    impl NodeModule for M {
        type Params = P;
        fn info() -> ModuleInfo {
            ModuleInfo {
                type_id: "test.renamed",
                name: "t",
                type_version: 2,
                doc: "",
                inputs: vec![],
                outputs: vec![],
                sink: false,
            }
        }
        fn run(_: &P, _: &Inputs, _: &RunContext) -> Result<Outputs, NodeError> {
            Ok(Outputs::new())
        }
        fn migrate(from: u32, text: &str) -> Result<String, String> {
            match from {
                1 => Ok(text.replace("size:", "edge:")),
                2 => Ok(text.to_string()),
                v => Err(format!("no migration from type_version {v}")),
            }
        }
    }

    #[test]
    fn old_type_version_is_migrated_and_saved_as_current() {
        let mut r = Registry::new();
        r.register::<M>();
        let r = Arc::new(r);
        let old = r#"Project(format_version: 1, nodes: [
            Node(id: 1, name: "a", type_id: "test.renamed", type_version: 1, pos: (0, 0), params: (size: 2.5)),
        ], links: [])"#;
        let net = load_str(old, "old.ron", r.clone()).unwrap();
        assert_eq!(
            net.node(1).unwrap().params_as::<P>(),
            Some(&P { edge: 2.5 })
        );
        let saved = to_string(&net);
        assert!(
            saved.contains("type_version: 2") && saved.contains("edge: 2.5"),
            "{saved}"
        );
        let Err(e) = load_str(
            &old.replace("type_version: 1", "type_version: 0"),
            "old.ron",
            r,
        ) else {
            panic!("expected an error")
        };
        assert!(
            e.message.contains("no migration from type_version 0"),
            "{e}"
        );
        assert_eq!(e.line, 2, "{e}");
    }
}

#[test]
fn param_of_the_wrong_type_is_named_with_what_was_found() {
    let bad = GOOD.replace("(axis: Z, position: 0.0)", "(axis: Z, position: \"50\")");
    let e = err(&bad);
    assert_eq!((e.line, e.col), pos_of(&bad, "\"50\""), "{e}");
    assert!(e.message.contains("param `position`"), "{e}");
    assert!(e.message.contains("found `\"50\"`"), "{e}");
    // A nested field names the param that holds it.
    let bad = GOOD.replace("params: (size: (64, 64))", "params: (size: (64, x))");
    let e = err(&bad);
    assert!(e.message.contains("param `size`"), "{e}");
    assert!(e.message.contains("found `x`"), "{e}");
}

#[test]
fn an_unterminated_string_is_reported_where_it_opens() {
    let text = GOOD.replace("preset: \"gray\"", "preset: \"gray");
    let e = err(&text);
    assert_eq!((e.line, e.col), pos_of(&text, "\"gray"), "{e}");
    assert!(e.message.starts_with("unterminated string"), "{e}");
    assert_eq!(
        e.context.as_deref(),
        Some("node 2 \"colors\" (color.colormap)")
    );
    // A closed string with a quote escaped inside, a comment and a raw string are no such.
    let fine = GOOD
        .replace("name: \"field\"", "name: \"fi\\\"eld\" /* \" */")
        .replace("name: \"axial\"", "name: r#\"ax\"ial\"#")
        .replace("position: 0.0)", "position: 0.0 // \"\n)");
    assert!(load_str(&fine, "p.ron", reg()).is_ok());
    // Any later syntax error is left where ron puts it.
    let later = fine.replace("(64, 64)", "(64 64)");
    assert_eq!(err(&later).line, pos_of(&later, "(64 64)").0);
    // A string over two lines is valid RON: a later error is not blamed on it.
    let two_lines = GOOD.replace("name: \"field\"", "name: \"fi\neld\"");
    assert!(load_str(&two_lines, "p.ron", reg()).is_ok());
    let later = two_lines.replace("(64, 64)", "(64 64)");
    let e = err(&later);
    assert_eq!(e.line, pos_of(&later, "(64 64)").0, "{e}");
    assert!(!e.message.starts_with("unterminated"), "{e}");
}

#[test]
fn a_node_named_in_a_comment_is_not_the_node_an_error_is_in() {
    let text = GOOD.replace(
        "links: [\n",
        "links: [\n        // Node(id: 9, name: \"ghost\", type_id: \"x.y\")\n",
    );
    assert!(load_str(&text, "p.ron", reg()).is_ok());
    let bad = text.replace("to: (4, \"scene\")", "to: (4 \"scene\")");
    let e = err(&bad);
    assert!(!format!("{e}").contains("ghost"), "{e}");
    // Nor one in a string: the error in node 3 is node 3's.
    let bad = text
        .replace("name: \"colors\"", "name: \"Node(id: 7, name: x\"")
        .replace("axis: Z, position", "axis: Z position");
    assert_eq!(
        err(&bad).context.as_deref(),
        Some("node 3 \"axial\" (slice.ortho)")
    );
}

#[test]
fn a_syntax_error_inside_a_node_names_the_node_not_the_project_form() {
    let text = GOOD.replace("axis: Z, position", "axis: Z position");
    let e = err(&text);
    assert_eq!(
        e.context.as_deref(),
        Some("node 3 \"axial\" (slice.ortho)"),
        "{e}"
    );
    assert!(!e.message.contains("Project("), "{e}");
    // Outside any node the form of a project is the hint.
    let e = err(&GOOD.replace("format_version: 1,", "format_version: 1"));
    assert!(e.context.is_none() && e.message.contains("Project("), "{e}");
    // Nesting deeper than ron reads is said in words, located in the node.
    let deep = GOOD.replace(
        "(dims: (8, 8, 8))",
        &format!("(dims: {}8{})", "(".repeat(200), ")".repeat(200)),
    );
    let e = err(&deep);
    assert!(e.message.contains("nested too deeply"), "{e}");
    assert_eq!(
        e.context.as_deref(),
        Some("node 1 \"field\" (source.analytic)")
    );
}

#[test]
fn a_byte_order_mark_is_skipped_and_bad_utf8_is_located() {
    let dir = std::env::temp_dir().join(format!("voxflow-bom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bom = dir.join("bom.ron");
    std::fs::write(&bom, [b"\xEF\xBB\xBF".as_slice(), GOOD.as_bytes()].concat()).unwrap();
    assert!(load(&bom, reg()).is_ok());
    let bad = dir.join("bad.ron");
    let mut bytes = GOOD.as_bytes().to_vec();
    let at_axial = GOOD.find("axial").unwrap();
    bytes[at_axial + 2] = 0xFF;
    std::fs::write(&bad, &bytes).unwrap();
    let Err(e) = load(&bad, reg()) else {
        panic!("bad UTF-8 loaded")
    };
    let (line, col) = pos_of(GOOD, "axial");
    assert_eq!((e.line, e.col), (line, col + 2), "{e}");
    assert!(
        e.message.contains("0xFF") && e.message.contains(&format!("byte offset {}", at_axial + 2)),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// review37: a file from classic Mac OS (lines ended by CR alone) had failed at 1:3 with
/// "expected `(`", its first `//` comment having swallowed the rest.
#[test]
fn lines_ended_by_cr_alone_are_read_as_lines() {
    let dir = std::env::temp_dir().join(format!("voxflow-cr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("mac.ron");
    let text = format!("// from an old Mac\n{GOOD}");
    std::fs::write(&p, text.replace('\n', "\r")).unwrap();
    let loaded = load_report(&p, reg()).unwrap();
    assert_eq!(
        to_string(&loaded.network),
        to_string(&load_str(&text, "p.ron", reg()).unwrap())
    );
    assert!(
        loaded.warnings[0].message.contains("CR alone"),
        "{:?}",
        loaded.warnings
    );
    // An error in such a file is located on its line as an editor shows it.
    let bad = text.replace("(axis: Z, position: 0.0)", "(axis: Z position: 0.0)");
    std::fs::write(&p, bad.replace('\n', "\r")).unwrap();
    let Err(e) = load(&p, reg()) else {
        panic!("a malformed project loaded")
    };
    let Err(want) = load_str(&bad, "p.ron", reg()) else {
        panic!("a malformed project loaded")
    };
    assert_eq!(
        (e.line, e.col, &e.message),
        (want.line, want.col, &want.message)
    );
    // One CR alone after a comment in an LF file ends that comment (review41); CRLF is kept.
    let one = text
        .replacen('\n', "\r", 1)
        .replace("\n    nodes", "\r\n    nodes");
    std::fs::write(&p, &one).unwrap();
    let loaded = load_report(&p, reg()).unwrap();
    assert_eq!(
        to_string(&loaded.network),
        to_string(&load_str(&text, "p.ron", reg()).unwrap())
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn node_locations_point_at_a_node_and_its_params() {
    let loaded = load_str_report(GOOD, "p.ron", reg()).unwrap();
    let (l, c) = pos_of(GOOD, "Node(id: 3");
    assert_eq!(loaded.locations.at(3, None), format!("p.ron:{l}:{c}"));
    let (l, c) = pos_of(GOOD, "position: 0.0");
    assert_eq!(
        loaded.locations.at(3, Some("position")),
        format!("p.ron:{l}:{c}")
    );
    // A key the node does not have: the node; a node not in the text: the file.
    let (l, c) = pos_of(GOOD, "Node(id: 3");
    assert_eq!(
        loaded.locations.at(3, Some("path")),
        format!("p.ron:{l}:{c}")
    );
    assert_eq!(loaded.locations.at(99, None), "p.ron");
}

/// A node's `pos` is where the editor draws it: a huge one (1e37) had panicked the editor
/// (egui-snarl) although `check` and `run` took it, and NaN or inf were saved back as they
/// were (review17 D5). It is refused at load, located at the pos.
#[test]
fn a_pos_that_is_not_finite_or_far_out_is_refused_where_it_is() {
    for bad_pos in [
        "(0.0, 1e37)",
        "(NaN, 0.0)",
        "(inf, 0)",
        "(-1000001, 0)",
        "(0, 1e39)",
    ] {
        let bad = GOOD.replace(
            "type_id: \"color.colormap\", type_version: 1, pos: (0, 0)",
            &format!("type_id: \"color.colormap\", type_version: 1, pos: {bad_pos}"),
        );
        assert_ne!(bad, GOOD);
        let e = err(&bad);
        assert_eq!(
            (e.line, e.col),
            pos_of(&bad, &format!("pos: {bad_pos}")),
            "{bad_pos}: {e}"
        );
        assert_eq!(
            e.context.as_deref(),
            Some("node 2 \"colors\" (color.colormap)"),
            "{e}"
        );
        assert!(
            e.message.contains("finite") && e.message.contains("1000000"),
            "{bad_pos}: {e}"
        );
    }
    // The edge of the range, and an unknown type's node, load (the latter is checked too).
    let edge = GOOD.replace(
        "type_id: \"color.colormap\", type_version: 1, pos: (0, 0)",
        "type_id: \"color.colormap\", type_version: 1, pos: (-1e6, 1000000.0)",
    );
    assert!(load_str(&edge, "p.ron", reg()).is_ok());
    let unknown = NEWER.replace("pos: (10.5, -4)", "pos: (10.5, inf)");
    assert_ne!(unknown, NEWER);
    assert!(err(&unknown).message.contains("finite"));
}

/// A block comment never closed is reported where it opens, and only named after a node when
/// it opens inside one (review17 D8: one before `links:` had been blamed on the last node,
/// where ron stopped).
#[test]
fn an_unclosed_block_comment_is_reported_where_it_opens() {
    let between = GOOD.replace("    links: [", "    /* oops\n    links: [");
    let e = err(&between);
    assert_eq!((e.line, e.col), pos_of(&between, "/* oops"), "{e}");
    assert!(e.message.starts_with("unclosed block comment"), "{e}");
    assert_eq!(e.context, None, "{e}");
    // Nested: the outer one is unclosed.
    let nested = GOOD.replace("    links: [", "    /* a /* b */\n    links: [");
    let e = err(&nested);
    assert_eq!((e.line, e.col), pos_of(&nested, "/* a"), "{e}");
    // Inside a node: that node.
    let inside = GOOD.replace("(axis: Z, position: 0.0)", "(axis: Z, /* position: 0.0)");
    let e = err(&inside);
    assert_eq!((e.line, e.col), pos_of(&inside, "/* position"), "{e}");
    assert_eq!(e.context.as_deref(), Some("node 3 \"axial\" (slice.ortho)"));
    // A closed one is a comment like any other.
    let closed = GOOD.replace("    links: [", "    /* fine */\n    links: [");
    assert!(load_str(&closed, "p.ron", reg()).is_ok());
}

/// A negative or too large integer is named, at the number (ron had said "Integer is out of
/// bounds", naming neither).
#[test]
fn an_integer_out_of_range_is_named() {
    let bad = GOOD.replace("dims: (8, 8, 8)", "dims: (8, -16, 8)");
    let e = err(&bad);
    assert_eq!((e.line, e.col), pos_of(&bad, "-16"), "{e}");
    assert!(
        e.message
            .starts_with("param `dims`: expected a whole number ≥ 0, found `-16`"),
        "{e}"
    );
    let bad = GOOD.replace("dims: (8, 8, 8)", "dims: (8, 8, 99999999999999999999)");
    let e = err(&bad);
    assert_eq!((e.line, e.col), pos_of(&bad, "99999999999999999999"), "{e}");
    assert!(
        e.message
            .contains("integer `99999999999999999999` is too large"),
        "{e}"
    );
}

/// `48.0` where an integer goes is said as such, at the number: ron reads `48` and stops at
/// `.0` ("Expected comma, found .0", review17 D8).
#[test]
fn a_float_where_an_integer_goes_is_named() {
    let bad = GOOD.replace("dims: (8, 8, 8)", "dims: (48.0, 8, 8)");
    let e = err(&bad);
    assert_eq!((e.line, e.col), pos_of(&bad, "48.0"), "{e}");
    assert!(
        e.message
            .starts_with("param `dims`: expected an integer, found `48.0`"),
        "{e}"
    );
    // The last element, and a node field.
    let bad = GOOD.replace("dims: (8, 8, 8)", "dims: (8, 8, 8.5)");
    assert!(err(&bad).message.contains("found `8.5`"), "{}", err(&bad));
    let bad = GOOD.replace("Node(id: 3,", "Node(id: 3.0,");
    let e = err(&bad);
    assert_eq!((e.line, e.col), pos_of(&bad, "3.0"), "{e}");
    assert!(
        e.message.starts_with("expected an integer, found `3.0`"),
        "{e}"
    );
    // A float where a float goes is fine, and other errors keep ron's words.
    assert!(load_str(
        &GOOD.replace("position: 0.0", "position: 48.0"),
        "p.ron",
        reg()
    )
    .is_ok());
    let bad = GOOD.replace("dims: (8, 8, 8)", "dims: (8, 8 8)");
    assert!(
        err(&bad).message.contains("Expected comma"),
        "{}",
        err(&bad)
    );
}

/// Every shipped project saves back with one control point per line, whole-unit node
/// positions, and the same network when read again.
#[test]
fn shipped_projects_save_readably_and_read_back_the_same() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("projects");
    let mut with_points = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("ron") {
            continue;
        }
        let mut net = crate::project::load(&path, reg()).unwrap();
        // A dragged node lands between whole units.
        let first = net.nodes().next().map(|n| n.id);
        if let Some(id) = first {
            net.set_pos(id, [12.625, -0.25]).unwrap();
        }
        let text = to_string(&net);
        let back = load_str(&text, "saved.ron", reg()).unwrap();
        assert_eq!(to_string(&back), text, "{}", path.display());
        for (a, b) in net.nodes().zip(back.nodes()) {
            assert!(a.params.eq_dyn(b.params.as_ref()), "{}", path.display());
        }
        assert!(text.contains("pos: (13, 0)"), "{text}");
        for line in text.lines() {
            assert!(
                line.matches("(x: ").count() <= 1,
                "{}: {line}",
                path.display()
            );
        }
        if text.contains("points: [\n") {
            with_points += 1;
        }
    }
    assert!(
        with_points >= 2,
        "{with_points} projects with control points"
    );
}

/// Two nodes of one name load (the names are labels), with a warning at the second's name.
#[test]
fn a_name_two_nodes_share_is_a_located_warning() {
    let text = GOOD.replace("name: \"colors\"", "name: \"axial\"");
    let loaded = load_str_report(&text, "p.ron", reg()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loaded.warnings.len(), 1, "{:?}", loaded.warnings);
    let w = &loaded.warnings[0];
    assert_eq!(
        (w.line, w.col),
        pos_of(&text, "name: \"axial\", type_id: \"slice.ortho\"")
    );
    assert!(w.message.starts_with("node 2 has this name too"), "{w}");
    assert!(load_str_report(GOOD, "p.ron", reg())
        .unwrap()
        .warnings
        .is_empty());
}

/// A name missing its closing quote swallows the next keys up to the next quote: the error
/// says so, at the quote that opens it.
#[test]
fn a_string_missing_its_closing_quote_is_pointed_at() {
    let text = GOOD.replace("name: \"view\",", "name: \"view,");
    let e = err(&text);
    assert!(e.message.contains("is its closing quote missing?"), "{e}");
    assert_eq!((e.line, e.col), pos_of(&text, "\"view,"), "{e}");
    // A string that merely holds a comma and a colon is not taken for one.
    let ok = GOOD.replace("name: \"view\"", "name: \"view, left: MIP\"");
    assert!(load_str(&ok, "p.ron", reg()).is_ok());
    let later = ok.replace("(64, 64)", "(64 64)");
    let e = err(&later);
    assert!(!e.message.contains("closing quote"), "{e}");
    assert_eq!(e.line, pos_of(&later, "(64 64)").0, "{e}");
    // Nor when the error is later on the string's own line (review32).
    let same_line = ok.replace(
        "pos: (0, 0),\n             params: (size",
        "pos: (0 0), params: (size",
    );
    assert_ne!(same_line, ok);
    let e = err(&same_line);
    assert!(!e.message.contains("closing quote"), "{e}");
}

#[test]
fn a_misspelled_type_names_the_one_it_is_nearest_and_a_tie_none() {
    let known = [
        "slice.ortho",
        "slice.oblique",
        "surface.isosurface",
        "surface.connectivity",
    ];
    assert_eq!(near_type("slice.orth", &known), Some("slice.ortho"));
    assert_eq!(
        near_type("surface.isosurfce", &known),
        Some("surface.isosurface")
    );
    assert_eq!(near_type("slice.orthogonal", &known), Some("slice.ortho"));
    // As near several: none is named.
    assert_eq!(near_type("surface", &known), None);
    assert_eq!(near_type("volume.render", &known), None);
}
