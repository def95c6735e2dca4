//! Helpers shared by the editor's kittest-driven tests (`tests/it/gui.rs`) and its
//! responsiveness benchmark (`benches/editor.rs`): nothing here depends on egui_kittest.

use crate::graph::NodeId;

use super::{EditorApp, Options};

/// Options for a headless editor: the built-in quickstart, no settings read or written.
pub fn options() -> Options {
    Options {
        project: None,
        config_dir: None,
        ignore_recent: true,
    }
}

/// The first `view.viewer` node of the open network.
pub fn viewer_id(app: &EditorApp) -> NodeId {
    app.doc
        .net
        .nodes()
        .find(|n| n.type_id == "view.viewer")
        .map(|n| n.id)
        .expect("a viewer")
}

/// Sets one param of node `id` by its JSON path through the inspector's typed metadata;
/// `false` when the node, the path or the value is refused.
pub fn set_param(app: &mut EditorApp, id: NodeId, path: &str, value: serde_json::Value) -> bool {
    let Some(node) = app.doc.net.node(id) else {
        return false;
    };
    let Some(m) = app.registry().get(&node.type_id).cloned() else {
        return false;
    };
    match super::inspector::with_value(m.as_ref(), node.params.as_ref(), path, value) {
        Ok(p) => app.set_params(id, p, None),
        Err(_) => false,
    }
}

/// Median and worst of a sample (sorts it in place).
pub fn median_worst(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[v.len() - 1])
}
