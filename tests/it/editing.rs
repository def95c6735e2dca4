//! The `Network` editing helpers the editor builds its commands on: duplicate, copy/paste
//! through the clipboard text, removal with undo, snapshots.

use voxflow::graph::{Evaluator, Link, Network, NodeStatus};
use voxflow::modules::slice::ortho::OrthoParams;
use voxflow::modules::source::analytic::AnalyticParams;

use crate::common::*;

/// field → colors → slice, field → slice; plus a save of the field.
fn small() -> (Network, [u64; 4]) {
    let mut net = Network::new(registry());
    let f = net.add_node("source.analytic", "field").unwrap();
    net.edit_params::<AnalyticParams>(f, |p| p.dims = [6, 6, 6])
        .unwrap();
    let c = net.add_node("color.colormap", "colors").unwrap();
    let s = net.add_node("slice.ortho", "slice").unwrap();
    net.edit_params::<OrthoParams>(s, |p| p.position = 0.25)
        .unwrap();
    let save = net.add_node("io.save_field", "save").unwrap();
    net.set_pos(s, [100.0, 50.0]).unwrap();
    net.connect(f, "field", c, "field").unwrap();
    net.connect(f, "field", s, "field").unwrap();
    net.connect(c, "colormap", s, "colormap").unwrap();
    net.connect(f, "field", save, "field").unwrap();
    (net, [f, c, s, save])
}

fn links_of(net: &Network) -> Vec<Link> {
    net.links().cloned().collect()
}

#[test]
fn duplicate_copies_nodes_and_the_links_between_them_with_fresh_ids() {
    let (mut net, [f, c, s, save]) = small();
    let before = links_of(&net);
    let map = net.duplicate(&[c, s], [20.0, 30.0]).unwrap();
    assert_eq!(map.len(), 2);
    let (c2, s2) = (map[&c], map[&s]);
    // Fresh ids, above every id used so far.
    assert!(c2 > save && s2 > save && c2 != s2);
    let copy = net.node(s2).unwrap();
    assert_eq!(copy.type_id, "slice.ortho");
    assert_eq!(copy.name, "slice");
    assert_eq!(copy.pos, [120.0, 80.0]);
    assert_eq!(
        copy.params_as::<OrthoParams>().map(|p| p.position),
        Some(0.25)
    );
    // The link inside the selection is copied; those from the outside (field → …) are not.
    let after = links_of(&net);
    assert_eq!(after.len(), before.len() + 1, "{after:?}");
    assert!(after.contains(&Link {
        from: (c2, "colormap".into()),
        to: (s2, "colormap".into()),
    }));
    assert!(!after
        .iter()
        .any(|l| l.from.0 == f && (l.to.0 == c2 || l.to.0 == s2)));
    // The originals are untouched.
    assert!(before.iter().all(|l| after.contains(l)));
    // An unknown id changes nothing.
    let n = net.nodes().count();
    assert!(net.duplicate(&[c, 999], [0.0, 0.0]).is_err());
    assert_eq!(net.nodes().count(), n);
}

#[test]
fn copy_and_paste_through_clipboard_text() {
    let (src, [f, c, s, _]) = small();
    // Copy: the selection as project text.
    let clip = voxflow::project::to_string(&src.subnetwork(&[f, c, s]).unwrap());
    // Paste into another network that already has nodes.
    let (mut dst, _) = small();
    let n0 = dst.nodes().count();
    let l0 = dst.links().count();
    let pasted = voxflow::project::load_str(&clip, "clipboard", registry()).unwrap();
    let map = dst.merge(&pasted, [0.0, 200.0]).unwrap();
    assert_eq!(dst.nodes().count(), n0 + 3);
    assert_eq!(dst.links().count(), l0 + 3);
    assert!(map.values().all(|&id| id > 4));
    // The pasted part evaluates like the original.
    let mut e = Evaluator::default();
    let save = dst.add_node("io.save_field", "save pasted").unwrap();
    dst.connect(map[&f], "field", save, "field").unwrap();
    let out = temp_dir("paste");
    e.out_dir = Some(out.clone());
    assert_eq!(e.evaluate(&dst, &[save]), vec![(save, NodeStatus::Ready)]);
    assert!(out.join("field.nrrd").is_file());
    // A paste that cannot be linked here leaves the network unchanged.
    let bad = clip.replace("to: (3, \"colormap\")", "to: (3, \"colourmap\")");
    assert!(voxflow::project::load_str(&bad, "clipboard", registry()).is_err());
    // All or nothing: into a registry that knows the field's type but not the slice's, the
    // field (inserted first) does not stay behind.
    let sub = src.subnetwork(&[f, s]).unwrap();
    assert_eq!(sub.links().count(), 1, "only the link inside the selection");
    let mut only_sources = voxflow::graph::Registry::new();
    only_sources.register::<voxflow::modules::source::analytic::Analytic>();
    let mut other = Network::new(std::sync::Arc::new(only_sources));
    other.add_node("source.analytic", "mine").unwrap();
    let e = other.merge(&sub, [0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("slice.ortho"), "{e}");
    assert_eq!(other.nodes().count(), 1);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn remove_nodes_and_restore_is_an_undo() {
    let (mut net, [f, c, s, save]) = small();
    let text = voxflow::project::to_string(&net);
    let removed = net.remove_nodes(&[c, f]).unwrap();
    assert_eq!(net.nodes().count(), 2);
    assert_eq!(net.links().count(), 0, "every link touched field or colors");
    assert_eq!(removed.links.len(), 4);
    // An unknown id removes nothing.
    assert!(net.remove_nodes(&[s, 999]).is_err());
    assert_eq!(net.nodes().count(), 2);
    net.restore(removed.clone()).unwrap();
    assert_eq!(voxflow::project::to_string(&net), text);
    // Restoring twice is refused and changes nothing.
    assert!(net.restore(removed).is_err());
    assert_eq!(voxflow::project::to_string(&net), text);
    // Ids stay unique after an undo.
    let new = net.add_node("source.analytic", "new").unwrap();
    assert!(new > save);
}

#[test]
fn a_snapshot_is_independent_of_later_edits() {
    let (mut net, [f, _, s, _]) = small();
    let snap = net.snapshot();
    net.edit_params::<OrthoParams>(s, |p| p.position = -0.5)
        .unwrap();
    net.remove_node(f).unwrap();
    assert_eq!(
        snap.node(s)
            .and_then(|n| n.params_as::<OrthoParams>())
            .map(|p| p.position),
        Some(0.25)
    );
    assert!(snap.node(f).is_some());
    assert_eq!(snap.links().count(), 4);
    assert!(std::sync::Arc::ptr_eq(snap.registry(), net.registry()));
}
